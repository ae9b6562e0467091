"""The nodes' health from a bag's ``/diagnostics``: the worst level each status reached.

The control nodes publish ``diagnostic_msgs/msg/DiagnosticArray`` at 1 Hz
(:mod:`ftc_control.core.diagnostics` says what each level means); ``ftc report`` and ``ftc
demo`` show one row per status name (a node, with its namespace): how many reports of each
level, the worst, when it first came and what it said then.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

from ftc_control.bags.reader import BagReader
from ftc_control.core import diagnostics as dg

__all__ = ["DIAGNOSTICS", "HealthRow", "health_rows", "health_from_bag", "health_table",
           "decode_diagnostics"]

DIAGNOSTICS = "/diagnostics"
MSGTYPE = "diagnostic_msgs/msg/DiagnosticArray"


@dataclass
class HealthRow:
    """One status name over a bag.

    Attributes
    ----------
    name : str
        The status name (the node's fully qualified name).
    counts : dict level -> int
        Reports of each level.
    worst : int
        The worst level (:func:`ftc_control.core.diagnostics.worst`).
    worst_t : float
        When it first came (s after the bag's first /diagnostics message).
    message : str
        What that report said.
    states : list of str
        The lifecycle states reported, in order, without repeats in a row.
    """

    name: str
    counts: dict[int, int] = field(default_factory=dict)
    worst: int = dg.OK
    worst_t: float = 0.0
    message: str = ""
    states: list[str] = field(default_factory=list)


def decode_diagnostics(data: bytes) -> Any:
    """A DiagnosticArray from its CDR bytes (rosbags' deserializer, the Jazzy type store)."""
    from rosbags.typesys import Stores, get_typestore
    return get_typestore(Stores.ROS2_JAZZY).deserialize_cdr(data, MSGTYPE)


def health_rows(messages: Iterable[tuple[int, bytes]]) -> list[HealthRow]:
    """Rows from ``(log time ns, CDR bytes)`` of /diagnostics, in log-time order."""
    rows: dict[str, HealthRow] = {}
    t0: int | None = None
    for log_ns, data in messages:
        t0 = log_ns if t0 is None else t0
        for st in decode_diagnostics(data).status:
            level = int(st.level)
            row = rows.setdefault(st.name, HealthRow(st.name))
            row.counts[level] = row.counts.get(level, 0) + 1
            if sum(row.counts.values()) == 1 or dg.worst([row.worst, level]) != row.worst:
                row.worst, row.worst_t, row.message = level, (log_ns - t0) * 1e-9, st.message
            state = next((kv.value for kv in st.values if kv.key == "lifecycle_state"), "")
            if state and (not row.states or row.states[-1] != state):
                row.states.append(state)
    return [rows[k] for k in sorted(rows)]


def health_from_bag(path: str | Path) -> list[HealthRow]:
    """:func:`health_rows` of a bag's /diagnostics ([] when it has none)."""
    with BagReader(path) as reader:
        if DIAGNOSTICS not in {t.topic for t in reader.topics}:
            return []
        out: list[tuple[int, bytes]] = []
        for names, logs, datas in reader.batches([DIAGNOSTICS]):
            out += [(int(log), bytes(data)) for log, data in zip(logs, datas)]
    return health_rows(sorted(out, key=lambda r: r[0]))


def health_table(rows: list[HealthRow]) -> list[str]:
    """Markdown lines: the worst level per node and the reports of each level."""
    if not rows:
        return []
    names = dg.LEVEL_NAMES
    lines = ["## Health (/diagnostics)", "",
             "Each control node reports at 1 Hz (thresholds: ftc_control/core/diagnostics.py). "
             "Worst level per node, when it first came (s after the first report) and what it "
             "said; reports of each level; the lifecycle states in order.", "",
             "| node | worst | at (s) | message | " + " | ".join(names) + " | states |",
             "|---|---|---|---|" + "---|" * len(names) + "---|"]
    for r in rows:
        counts = " | ".join(str(r.counts.get(i, 0)) for i in range(len(names)))
        lines.append(f"| {r.name} | {names[r.worst] if r.worst < len(names) else r.worst} | "
                     f"{r.worst_t:.1f} | {r.message} | {counts} | {' → '.join(r.states)} |")
    lines.append("")
    return lines
