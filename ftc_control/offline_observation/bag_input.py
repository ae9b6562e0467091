"""Joint logs from bags: the JointStates of one topic (and the torque commands) as arrays.

Messages are decoded in vectorized batches: messages of one layout (same length,
names and frame id, which is what every driver sends) are stacked into one byte
matrix and their stamps and arrays are read as columns; other messages go through
:func:`ftc_control.messages.joint_state.decode_joint_state` one by one.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from ftc_control.errors import FtcBagError, FtcInputError
from ftc_control.messages.joint_state import view_offset
from ftc_control.offline_observation.log import JointLog

__all__ = ["JOINT_STATE", "TORQUE_TOPIC", "decode_joint_states", "read_bag"]

#: The controller's torque commands (CONTRACT.md), read for model-based observers.
TORQUE_TOPIC = "/ftc_controller/torque"
JOINT_STATE = "sensor_msgs/msg/JointState"

_BATCH = 50_000        # messages decoded per batch
_MAX_TEMPLATES = 8     # layouts tried per message length before decoding one by one


def _columns_f64(block: np.ndarray, start: int, count: int) -> np.ndarray:
    """float64 columns ``count`` wide at byte ``start`` of every row of a uint8 matrix."""
    return np.ascontiguousarray(block[:, start:start + 8 * count]).view("<f8")


def decode_joint_states(datas: Sequence[bytes], joints: Sequence[str],
                        fields: tuple[str, ...] = ("position", "velocity"),
                        what: str = "JointState") -> tuple[np.ndarray, list[np.ndarray]]:
    """Decode many serialized JointStates into arrays of the wanted joints.

    Parameters
    ----------
    datas : sequence of bytes, length K
        CDR messages.
    joints : sequence of str, length n
        Joints to extract, in this order (matched by name).
    fields : tuple of str
        Which of ``position``, ``velocity``, ``effort`` to return.
    what : str
        Names the stream in error messages.

    Returns
    -------
    stamp_ns : numpy.ndarray of int64, shape (K,)
        ``header.stamp`` [ns].
    arrays : list of numpy.ndarray, shape (K, n) each
        One per field; NaN rows where a message leaves the field empty.

    Raises
    ------
    FtcInputError
        A malformed message, or one that lacks a wanted joint (the message lists the
        names it has).
    """
    from ftc_control.messages.joint_state import JointSelector, decode_joint_state

    sel = JointSelector(joints)
    n = len(sel.wanted)
    k_all = len(datas)
    stamp = np.zeros(k_all, dtype=np.int64)
    out = [np.full((k_all, n), np.nan) for _ in fields]

    def one(i: int) -> None:
        try:
            msg = decode_joint_state(datas[i])
            stamp[i] = msg.stamp_ns
            for f, arr in zip(fields, out):
                vals = sel.select(msg, f)
                if vals is not None:
                    arr[i] = vals
        except FtcInputError as exc:
            raise FtcInputError(f"{what}, message {i}: {exc}") from None

    lengths = np.fromiter(map(len, datas), dtype=np.int64, count=k_all)
    for length in np.unique(lengths):
        rows = np.flatnonzero(lengths == length)
        block = np.frombuffer(b"".join([datas[i] for i in rows.tolist()]), np.uint8).reshape(
            rows.size, int(length))
        todo = np.arange(rows.size)
        for _ in range(_MAX_TEMPLATES):
            if not todo.size:
                break
            r0 = int(todo[0])
            buf = datas[int(rows[r0])]
            one(int(rows[r0]))  # validates the template fully (and fills its row)
            msg = decode_joint_state(buf)
            idx = sel.index(msg.names)
            fixed = np.ones(int(length), dtype=bool)
            fixed[4:12] = False  # the stamp
            spans = {}
            for f in ("position", "velocity", "effort"):
                arr = getattr(msg, f)
                if arr.size:
                    off = view_offset(arr, buf)
                    fixed[off:off + 8 * arr.size] = False
                    spans[f] = (off, arr.size)
            sub = block[todo]
            same = (sub[:, fixed] == block[r0, fixed]).all(axis=1)
            members = rows[todo[same]]
            sub = sub[same]
            stamp[members] = (np.ascontiguousarray(sub[:, 4:8]).view("<i4")[:, 0].astype(np.int64)
                              * 1_000_000_000
                              + np.ascontiguousarray(sub[:, 8:12]).view("<u4")[:, 0])
            for f, arr in zip(fields, out):
                if f in spans:
                    cols = _columns_f64(sub, *spans[f])
                    arr[members] = cols if idx is None else cols[:, idx]
            todo = todo[~same]
        for r in todo:  # many layouts of one length: one by one
            one(int(rows[r]))
    return stamp, out


#: Bags with at least this many messages to read are read in two halves at once.
PARALLEL_ABOVE = 40_000

_Parts = list[tuple[np.ndarray, np.ndarray, list[np.ndarray]]]


class _Span:
    """Reading the joint states (and torques) of a bag between two log times, decoded."""

    def __init__(self, path: Path, topic: str, joints: tuple[str, ...], use_tau: bool) -> None:
        self.path, self.topic, self.joints, self.use_tau = path, topic, joints, use_tau

    def read(self, start_ns: int | None, stop_ns: int | None,
             progress: Callable[[float], None] | None, total: int) -> tuple[_Parts, _Parts]:
        """(joint-state parts, torque parts) of the messages with ``start_ns <= log time <
        stop_ns``: per batch (log times, stamps, arrays of position, velocity, effort)."""
        from ftc_control.bags.reader import BagReader

        topic, joints = self.topic, self.joints
        wanted = [topic] + ([TORQUE_TOPIC] if self.use_tau else [])
        parts: _Parts = []
        tau_parts: _Parts = []
        seen = 0
        with BagReader(self.path) as bag:
            for names, log_times, batch in bag.batches(wanted, _BATCH, start_ns=start_ns,
                                                      stop_ns=stop_ns):
                if self.use_tau:
                    mine = [name == topic for name in names]
                    out = ((True, parts, topic, ("position", "velocity", "effort")),
                           (False, tau_parts, TORQUE_TOPIC, ("effort",)))
                else:
                    mine = None
                    out = ((True, parts, topic, ("position", "velocity", "effort")),)
                for keep, into, name, fields in out:
                    datas = batch if mine is None else [d for d, m in zip(batch, mine)
                                                        if m is keep]
                    logs = log_times if mine is None else [lt for lt, m in zip(log_times, mine)
                                                           if m is keep]
                    if datas:
                        st, arrs = decode_joint_states(datas, joints, fields,
                                                       what=f"topic {name}")
                        into.append((np.array(logs, dtype=np.int64), st, arrs))
                seen += len(batch)
                if progress is not None and total:
                    progress(min(1.0, seen / total))
        return parts, tau_parts


def read_bag(path: str | Path, topic: str, joints: Sequence[str], *, torque: bool = False,
             progress: Callable[[float], None] | None = None) -> JointLog:
    """Read the joint states of ``topic`` (and the torques, if asked) from a bag.

    Parameters
    ----------
    path : str or Path
        Bag directory, or a ``.mcap`` / ``.db3`` file.
    topic : str
        JointState topic of the measurements.
    joints : sequence of str, length n
        Joints to read, in this order (matched by name).
    torque : bool
        Also read ``/ftc_controller/torque`` (its ``effort``), when the bag has it.
    progress : callable, optional
        Called with the fraction read, in [0, 1].

    Returns
    -------
    JointLog
        Positions, and velocities and efforts where the messages have them. Instants are
        the header stamps; when every stamp of ``topic`` is zero (a driver that sets none)
        the log times instead, for the torques too (``zero_stamps`` counts them).

    Raises
    ------
    FtcBagError
        Unreadable bag, missing topic (the message lists the bag's topics) or a topic of
        another type.
    FtcInputError
        No messages, malformed ones, or missing joints.
    """
    from ftc_control.bags.reader import BagReader

    path = Path(path)
    with BagReader(path) as bag:
        info = {t.topic: t for t in bag.topics}
        if topic not in info:
            listing = ", ".join(f"{t.topic} ({t.msgtype})" for t in bag.topics) or "none"
            raise FtcBagError(f"bag '{path}' has no topic '{topic}' (choose one with "
                              f"--topic; its topics: {listing})")
        if info[topic].msgtype != JOINT_STATE:
            raise FtcBagError(f"bag '{path}': topic '{topic}' is {info[topic].msgtype}, "
                              f"expected {JOINT_STATE}")
        use_tau = torque and TORQUE_TOPIC in info and info[TORQUE_TOPIC].msgtype == JOINT_STATE
        total = info[topic].count + (info[TORQUE_TOPIC].count if use_tau else 0)
        # a large bag of one rosbag2 storage file: a forked child reads its second half
        mid = (bag.start_ns + bag.end_ns) // 2 \
            if (total >= PARALLEL_ABOVE and bag.spans_by_time and (os.cpu_count() or 1) > 1) \
            else None
    span = _Span(path, topic, tuple(joints), use_tau)
    if mid is None:
        parts, tau_parts = span.read(None, None, progress, total)
    else:
        from ftc_control.processes import Forked

        child = Forked(f"reading the second half of '{path}'", span.read, mid, None, None,
                       total)
        try:
            parts, tau_parts = span.read(None, mid, progress, total)
            more, tau_more = child.result()
        finally:
            child.stop()
        parts += more
        tau_parts += tau_more
        if progress is not None:
            progress(1.0)
    if not parts:
        raise FtcInputError(f"bag '{path}': topic '{topic}' has no messages")
    log_ns = np.concatenate([p[0] for p in parts])
    stamp = np.concatenate([p[1] for p in parts])
    q = np.concatenate([p[2][0] for p in parts])
    v = np.concatenate([p[2][1] for p in parts])
    effort = np.concatenate([p[2][2] for p in parts])
    # stamps all zero: the driver sets none, the log times stand in; else a zero stamp is
    # time 0 (simulated time starts there: ftc sim, ftc demo), as the lockstep node takes it
    unset = not stamp.any()
    if unset:
        stamp = log_ns.copy()
    origin = int(stamp[0])
    tau_t = tau = None
    if tau_parts:
        ts = np.concatenate([p[0] if unset else p[1] for p in tau_parts])
        tau = np.concatenate([p[2][0] for p in tau_parts])
        tau_t = (ts - origin) * 1e-9
    return JointLog(t=(stamp - origin) * 1e-9, stamp_ns=stamp, log_ns=log_ns, q=q,
                    v=v if np.isfinite(v).any() else None,
                    effort=effort if np.isfinite(effort).any() else None,
                    zero_stamps=stamp.size if unset else 0, origin_ns=origin, tau_t=tau_t,
                    tau=tau)


