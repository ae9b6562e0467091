"""Runs from a bag: the contract's topics, at the root or under one namespace per scenario.

``ftc demo --scenario all`` records each scenario under its own namespace (``/oftc1/...``);
a single run, ``ftc sim``, or a replayed bag has them at the root. A run is found wherever
``<prefix>/plant/ground_truth`` and ``<prefix>/ftc_controller/reference`` both exist.

Alignment: every signal is keyed by its ``header.stamp``, which the contract defines as the
stamp of the measurement it answers; the last message of a stamp wins (the lockstep plant
re-sends its first sample until it is answered). The applied torque over ``[t_k, t_k+1)`` is the
ground truth's effort at ``t_k+1`` (the plant reports the torque that brought it there); the last
sample takes the controller's torque of its stamp (the first one: at shutdown the controller
publishes zero torque with the last stamp again).
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ftc_control.bags.reader import BagReader
from ftc_control.errors import FtcBagError
from ftc_control.messages.joint_state import decode_joint_state
from ftc_control.report.data import RunData

GT = "/plant/ground_truth"
REF = "/ftc_controller/reference"
EST = "/velocity_observer/joint_states"
TAU = "/ftc_controller/torque"
LAT = "/plant/loop_latency"


def find_runs(topics: list[str]) -> list[str]:
    """Namespace prefixes ('' for the root) that hold a run's topics."""
    have = set(topics)
    out = []
    for t in sorted(have):
        if t.endswith(GT):
            prefix = t[: -len(GT)]
            if prefix + REF in have:
                out.append(prefix)
    return out


def _by_stamp(reader: BagReader, topic: str, joints: list[str] | None, *, first: bool = False
              ) -> tuple[list[str], dict[int, Any]]:
    """Decoded messages of ``topic`` keyed by header stamp (the last one wins, or the first)."""
    out: dict[int, Any] = {}
    names: list[str] | None = joints
    for _t, _ty, _log, data in reader.messages([topic]):
        msg = decode_joint_state(data)
        if names is None:
            names = list(msg.names)
        if list(msg.names) != names:
            index = [msg.names.index(n) for n in names]
            msg = msg._replace(names=tuple(names),
                               position=msg.position[index] if msg.position.size else msg.position,
                               velocity=msg.velocity[index] if msg.velocity.size else msg.velocity,
                               effort=msg.effort[index] if msg.effort.size else msg.effort)
        if not (first and msg.stamp_ns in out):
            out[msg.stamp_ns] = msg
    return names or [], out


def _field(msgs: dict[int, Any], stamps: np.ndarray, field: str, n: int) -> np.ndarray:
    arr = np.full((stamps.size, n), np.nan)
    for i, s in enumerate(stamps):
        m = msgs.get(int(s))
        if m is not None:
            values = getattr(m, field)
            if values.size == n:
                arr[i] = values
    return arr


def latency_of(reader: BagReader, prefix: str) -> dict[str, float] | None:
    """The last loop-latency report of a realtime plant, in ms and a share."""
    topic = prefix + LAT
    if topic not in {t.topic for t in reader.topics}:
        return None
    last = None
    for _t, msgtype, _log, data in reader.messages([topic]):
        last = reader.deserialize(data, msgtype)
    if last is None or len(last.data) < 4:
        return None
    p50, p99, late, count = (float(x) for x in last.data[:4])
    return {"p50_ms": 1e3 * p50, "p99_ms": 1e3 * p99, "late_share": late, "count": count}


def runs_from_bag(path: str | Path, *, labels: dict[str, str] | None = None
                  ) -> tuple[list[RunData], dict[str, dict[str, float]]]:
    """Every run in a bag, and the realtime loop latency of those that report it.

    Parameters
    ----------
    path : str or Path
        A rosbag2 bag directory (or .mcap file).
    labels : dict prefix -> scenario label, optional
        Default: the namespace without its slash, or the bag folder's name for the root.

    Raises
    ------
    FtcBagError
        If the bag has no run (naming the topics it has and the ones needed).
    """
    with BagReader(path) as reader:
        return _runs(reader, path, labels)


def _runs(reader: BagReader, path: str | Path, labels: dict[str, str] | None
          ) -> tuple[list[RunData], dict[str, dict[str, float]]]:
    topics = [t.topic for t in reader.topics]
    prefixes = find_runs(topics)
    if not prefixes:
        raise FtcBagError(
            f"{path}: no run found: need {GT} and {REF} (at the root or under a namespace), "
            f"and {EST} for the velocity estimate; the bag has {', '.join(sorted(topics)) or 'no topics'}")
    runs = []
    latency = {}
    for prefix in prefixes:
        label = (labels or {}).get(prefix) or (prefix.strip("/") or Path(path).resolve().parent.name
                                               if Path(path).name == "bag" else
                                               prefix.strip("/") or Path(path).name)
        joints, gt = _by_stamp(reader, prefix + GT, None)
        _, ref = _by_stamp(reader, prefix + REF, joints)
        est: dict[int, Any] = {}
        if prefix + EST in topics:
            _, est = _by_stamp(reader, prefix + EST, joints)
        tau_cmd: dict[int, Any] = {}
        if prefix + TAU in topics:
            # the first per stamp: the controller's zero torque at shutdown repeats the last one
            _, tau_cmd = _by_stamp(reader, prefix + TAU, joints, first=True)
        stamps = np.array(sorted(set(gt) & set(ref)), dtype=np.int64)
        if stamps.size < 2:
            raise FtcBagError(f"{path}: run {prefix or '/'} has {stamps.size} samples with "
                              f"both ground truth and reference; need at least 2")
        n = len(joints)
        q = _field(gt, stamps, "position", n)
        v = _field(gt, stamps, "velocity", n)
        qd = _field(ref, stamps, "position", n)
        vd = _field(ref, stamps, "velocity", n)
        p2 = _field(est, stamps, "velocity", n)
        applied = _field(gt, stamps, "effort", n)
        tau = np.empty_like(applied)
        tau[:-1] = applied[1:]
        tau[-1] = _field(tau_cmd, stamps[-1:], "effort", n)[0] if tau_cmd else applied[-1]
        tau = np.where(np.isfinite(tau), tau, 0.0)
        runs.append(RunData(stamps * 1e-9, q, v, qd, vd, p2, tau, joints, label, str(path)))
        lat = latency_of(reader, prefix)
        if lat is not None:
            latency[label] = lat
    return runs, latency
