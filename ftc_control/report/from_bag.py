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

import struct
from pathlib import Path
from typing import Any

import numpy as np

from ftc_control.bags.reader import BagReader
from ftc_control.errors import FtcBagError
from ftc_control.core.control.trajectory import TrajectoryCommand
from ftc_control.errors import FtcTrajectoryError
from ftc_control.messages.joint_state import decode_joint_state
from ftc_control.messages.joint_trajectory import MSGTYPE as TRAJ_TYPE, from_cdr
from ftc_control.report.data import RunData

GT = "/plant/ground_truth"
REF = "/ftc_controller/reference"
EST = "/velocity_observer/joint_states"
TAU = "/ftc_controller/torque"
LAT = "/plant/loop_latency"
TRAJ = "/ftc_controller/joint_trajectory"
CLOCK = "/clock"
DESC = "/robot_description"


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


class _Messages:
    """The messages of some topics, read in one pass over the bag (each pass of rosbags over
    an MCAP file reads every chunk, whatever the topics asked for: a pass per topic made the
    report of ``ftc demo``'s bag read it 28 times)."""

    def __init__(self, reader: BagReader, topics: list[str]) -> None:
        self._by_topic: dict[str, list[tuple[int, str, int, bytes]]] = {t: [] for t in topics}
        i = 0
        for names, logs, datas in reader.batches(topics):
            for name, log, data in zip(names, logs, datas):
                self._by_topic[name].append((i, name, log, data))
                i += 1

    def of(self, *topics: str) -> list[tuple[str, int, bytes]]:
        """``(topic, log time, data)`` of these topics, in log-time order."""
        rows = sorted(r for t in topics for r in self._by_topic.get(t, ()))
        return [(name, log, data) for _i, name, log, data in rows]


def _by_stamp(rows: list[tuple[str, int, bytes]], joints: list[str] | None, *,
              first: bool = False) -> tuple[list[str], dict[int, Any]]:
    """Decoded JointStates keyed by header stamp (the last one wins, or the first)."""
    out: dict[int, Any] = {}
    names: list[str] | None = joints
    for _t, _log, data in rows:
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


def latency_of(reader: BagReader, prefix: str, rows: list[tuple[str, int, bytes]] | None = None
               ) -> dict[str, float] | None:
    """The last loop-latency report of a realtime plant, in ms and a share (``rows``: the
    topic's messages when they were read already)."""
    topic = prefix + LAT
    info = {t.topic: t.msgtype for t in reader.topics}
    if topic not in info:
        return None
    if rows is None:
        rows = [(t, log, data) for t, _ty, log, data in reader.messages([topic])]
    last = None
    for _t, _log, data in rows:
        last = reader.deserialize(data, info[topic])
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
    have = set(topics)
    msgs = _Messages(reader, [p + t for p in prefixes for t in (GT, REF, EST, TAU, LAT, TRAJ, DESC)
                              if p + t in have] + [c for c in (CLOCK, *(p + CLOCK for p in prefixes))
                                                   if c in have])
    for prefix in prefixes:
        label = (labels or {}).get(prefix) or (prefix.strip("/") or Path(path).resolve().parent.name
                                               if Path(path).name == "bag" else
                                               prefix.strip("/") or Path(path).name)
        joints, gt = _by_stamp(msgs.of(prefix + GT), None)
        _, ref = _by_stamp(msgs.of(prefix + REF), joints)
        est: dict[int, Any] = {}
        if prefix + EST in topics:
            _, est = _by_stamp(msgs.of(prefix + EST), joints)
        tau_cmd: dict[int, Any] = {}
        if prefix + TAU in topics:
            # the first per stamp: the controller's zero torque at shutdown repeats the last one
            _, tau_cmd = _by_stamp(msgs.of(prefix + TAU), joints, first=True)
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
        wt, wq = _waypoints(reader, prefix, stamps, joints, qd, vd, msgs)
        desc = msgs.of(prefix + DESC)
        runs.append(RunData(stamps * 1e-9, q, v, qd, vd, p2, tau, joints, label, str(path),
                            waypoint_t=wt, waypoints=wq,
                            robot_description=_description(reader, desc)))
        lat = latency_of(reader, prefix, msgs.of(prefix + LAT))
        if lat is not None:
            latency[label] = lat
    return runs, latency


def _description(reader: BagReader, rows: list[tuple[str, int, bytes]]) -> str:
    """The URDF text of a run's ``/robot_description`` (its last message), "" if none."""
    if not rows:
        return ""
    try:
        return str(reader.deserialize(rows[-1][2], "std_msgs/msg/String").data)
    except FtcBagError:
        return ""


def trajectory_topics(reader: BagReader) -> list[str]:
    """The bag's topics of trajectory_msgs/msg/JointTrajectory."""
    return [t.topic for t in reader.topics if t.msgtype == TRAJ_TYPE]


def _clock_ns(data: bytes) -> int:
    """The time of a rosgraph_msgs/Clock in CDR (little or big endian)."""
    sec, nsec = struct.unpack_from("<iI" if data[1] else ">iI", data, 4)
    return int(sec) * 1_000_000_000 + int(nsec)


def trajectory_commands(reader: BagReader, topic: str, msgs: _Messages | None = None
                        ) -> list[tuple[int, TrajectoryCommand | FtcTrajectoryError]]:
    """The JointTrajectory messages of ``topic``, with when they arrived in the run's time.

    The arrival is the simulated time of the latest ``/clock`` (of the topic's namespace, or
    the root) recorded *before* the message: the lockstep sample after which it came, so that
    the controller (and ``ftc sim``) takes it in at the next sample; -1 if none came before
    (before the first sample). A bag without a clock maps its own start to -1 and the rest
    by the log times (``log - start - 1`` ns), as ``bag_player`` replays it from the start of
    a run. A message that cannot be decoded comes as its error (in the order it came).
    """
    prefix = topic[: -len(TRAJ)] if topic.endswith(TRAJ) else ""
    names = {t.topic for t in reader.topics}
    clock = prefix + CLOCK if prefix + CLOCK in names else (CLOCK if CLOCK in names else None)
    wanted = [topic] + ([clock] if clock else [])
    out: list[tuple[int, TrajectoryCommand | FtcTrajectoryError]] = []
    cur_log: int | None = None      # the latest clock: its log time and value
    cur_val = -1
    prev_val = -1                   # the latest clock logged before cur_log
    start = reader.start_ns
    rows = msgs.of(*wanted) if msgs is not None else \
        [(t, log, data) for t, _ty, log, data in reader.messages(wanted)]
    for t, log, data in rows:
        if t == clock:
            try:
                value = _clock_ns(data)
            except (struct.error, IndexError):
                continue
            if cur_log is None or log > cur_log:
                prev_val = cur_val
            cur_log, cur_val = log, value
            continue
        if clock is None:
            arrival = log - start - 1
        elif cur_log is None:
            arrival = -1
        else:
            arrival = cur_val if cur_log < log else prev_val
        try:
            out.append((int(arrival), from_cdr(data)))
        except FtcTrajectoryError as exc:
            out.append((int(arrival), exc))
    return out


def _waypoints(reader: BagReader, prefix: str, stamps: np.ndarray, joints: list[str],
               qd: np.ndarray | None = None, vd: np.ndarray | None = None,
               msgs: _Messages | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Waypoint times (s) and positions of the run's recorded trajectory commands.

    A command is taken to start at its stamp, or (stamp 0) at the first sample after its
    arrival; its points due from then on are kept, and a later command drops the earlier
    points due after its own start (as the controller replaces them). The bag does not say
    which commands the controller refused; with the recorded reference (``qd``, ``vd``) a
    command whose first point due inside the run the reference does not pass (within the
    distance its velocity covers to the nearest sample, plus 1e-6 rad) is taken as refused
    and left out.
    """
    topic = prefix + TRAJ
    n = len(joints)
    if topic not in {t.topic for t in reader.topics} or stamps.size == 0:
        return np.zeros(0), np.zeros((0, n))
    times: list[np.ndarray] = []
    pos: list[np.ndarray] = []
    index = {j: i for i, j in enumerate(joints)}
    for arrival, cmd in trajectory_commands(reader, topic, msgs):
        if isinstance(cmd, FtcTrajectoryError) or not cmd.points:
            continue
        later = stamps[stamps > arrival]
        if later.size == 0:
            continue
        now = int(later[0])
        start = cmd.stamp_ns or now
        splice = max(start, now)
        due = np.array([start + p.time_from_start_ns for p in cmd.points], dtype=np.int64)
        q = np.full((due.size, n), np.nan)
        for c, name in enumerate(cmd.joint_names):
            if name in index:
                q[:, index[name]] = [p.positions[c] if len(p.positions) > c else np.nan
                                     for p in cmd.points]
        keep = due >= splice
        if qd is not None and vd is not None and not _passes(stamps, qd, vd, due[keep],
                                                             q[keep]):
            continue
        for i, t in enumerate(times):
            times[i], pos[i] = t[t <= splice], pos[i][t <= splice]
        times.append(due[keep])
        pos.append(q[keep])
    if not times:
        return np.zeros(0), np.zeros((0, n))
    return np.concatenate(times) * 1e-9, np.concatenate(pos)


def _passes(stamps: np.ndarray, qd: np.ndarray, vd: np.ndarray, due: np.ndarray,
            q: np.ndarray) -> bool:
    """Whether the recorded reference passes the first of these points due inside the run
    (True when none is)."""
    inside = np.flatnonzero((due >= stamps[0]) & (due <= stamps[-1]))
    if inside.size == 0:
        return True
    i = int(inside[0])
    k = int(np.argmin(np.abs(stamps - due[i])))
    named = np.isfinite(q[i])
    slack = np.abs(vd[k]) * abs(int(stamps[k]) - int(due[i])) * 1e-9 + 1e-6
    return bool(np.all(np.abs(qd[k] - q[i])[named] <= slack[named]))
