"""``trajectory_msgs/msg/JointTrajectory`` <-> :class:`~ftc_control.core.control.trajectory.TrajectoryCommand`.

Four sources give the same command:

* a message object, duck-typed: rclpy's generated class or a ``rosbags`` message (the fields
  ``header.stamp.sec/nanosec``, ``joint_names``, ``points[i].positions/velocities/
  accelerations/effort``, ``points[i].time_from_start.sec/nanosec``): :func:`from_message`;
* serialized CDR bytes (a raw subscription, a bag record): :func:`from_cdr`, a decoder of
  its own (below: rosbags' is ten times slower for long trajectories), and :func:`to_cdr`
  the other way, by the ``rosbags`` type store of ROS 2 Jazzy;
* a YAML file with the message's fields, times in seconds (docs/trajectories.md):
  :func:`load_yaml`, :func:`from_yaml_doc`, :func:`to_yaml_doc`.

Sizes and values are not checked here beyond what is needed to build arrays: the controller's
acceptance (:func:`ftc_control.core.control.trajectory.accept`) checks them and names the field
and the point. Structural errors (a point that is not a mapping, a number that is not a
number) raise :class:`~ftc_control.errors.FtcTrajectoryError` naming the field.
"""
from __future__ import annotations

import math
import struct
from functools import lru_cache
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import yaml
from numba import njit

from ftc_control.core.control.trajectory import TrajectoryCommand, TrajectoryPoint
from ftc_control.errors import FtcTrajectoryError

MSGTYPE = "trajectory_msgs/msg/JointTrajectory"
NS = 1_000_000_000
_FIELDS = ("positions", "velocities", "accelerations", "effort")
_EMPTY = np.zeros(0)
_EMPTY.flags.writeable = False


def _ns(sec: Any, nanosec: Any) -> int:
    return int(sec) * NS + int(nanosec)


def from_message(msg: Any) -> TrajectoryCommand:
    """The command of a JointTrajectory message object (rclpy's or rosbags')."""
    stamp = _ns(msg.header.stamp.sec, msg.header.stamp.nanosec)
    points = tuple(
        TrajectoryPoint(*(np.asarray(getattr(p, f), dtype=float) if len(getattr(p, f))
                          else _EMPTY for f in _FIELDS),
                        time_from_start_ns=_ns(p.time_from_start.sec, p.time_from_start.nanosec))
        for p in msg.points)
    return TrajectoryCommand(tuple(str(n) for n in msg.joint_names), points, stamp)


@lru_cache(maxsize=1)
def _store() -> Any:
    from rosbags.typesys import Stores, get_typestore
    return get_typestore(Stores.ROS2_JAZZY)


# --------------------------------------------------------------------------- CDR decoding
#
# Own code, where it measurably must be: rosbags' generated decoder (pure Python) took 9-14 ms
# for a 1,000-point message of 7 joints on the 2-core development VM, and rclpy's C conversion
# 10-17 ms holding the GIL; this one takes about 1 ms (bench/bench_trajectory.py) and gives
# the same arrays (tested against rosbags and rclpy on random messages). The layout is plain
# CDR (XCDR1) as in messages/joint_state.py: alignment counted from the byte after the
# 4-byte encapsulation header, sequences a uint32 count, float64 data aligned to 8 only when
# the sequence is not empty (as Fast CDR writes and rosbags reads it), strings a uint32 length
# with the NUL. Every count is checked against the bytes that remain.

_BAD_SEQUENCE = 1
_BAD_END = 2


@njit(cache=True)
def _u32(buf: np.ndarray, pos: int, little: bool) -> int:
    if little:
        return (int(buf[pos]) | (int(buf[pos + 1]) << 8) | (int(buf[pos + 2]) << 16)
                | (int(buf[pos + 3]) << 24))
    return (int(buf[pos + 3]) | (int(buf[pos + 2]) << 8) | (int(buf[pos + 1]) << 16)
            | (int(buf[pos]) << 24))


@njit(cache=True)
def _scan_points(buf: np.ndarray, pos: int, m: int, little: bool
                 ) -> tuple[int, int, int, np.ndarray, np.ndarray, np.ndarray]:
    """Walk ``m`` JointTrajectoryPoints from byte ``pos``: (error, point, end, counts (m, 4),
    data offsets (m, 4), time_from_start (m, 2) as sec, nanosec)."""
    size = buf.shape[0]
    counts = np.zeros((m, 4), dtype=np.int64)
    offs = np.zeros((m, 4), dtype=np.int64)
    tfs = np.zeros((m, 2), dtype=np.int64)
    for i in range(m):
        for f in range(4):
            pos = 4 + ((pos - 4 + 3) & ~3)
            if pos + 4 > size:
                return _BAD_END, i, pos, counts, offs, tfs
            c = _u32(buf, pos, little)
            pos += 4
            if c:
                pos = 4 + ((pos - 4 + 7) & ~7)
            if c > (size - pos) // 8:
                return _BAD_SEQUENCE, i, pos, counts, offs, tfs
            counts[i, f] = c
            offs[i, f] = pos
            pos += 8 * c
        pos = 4 + ((pos - 4 + 3) & ~3)
        if pos + 8 > size:
            return _BAD_END, i, pos, counts, offs, tfs
        sec = _u32(buf, pos, little)
        tfs[i, 0] = sec - (1 << 32) if sec >= (1 << 31) else sec      # int32
        tfs[i, 1] = _u32(buf, pos + 4, little)
        pos += 8
    return 0, -1, pos, counts, offs, tfs


def _strings(raw: bytes, pos: int, count: int, fmt: str, what: str) -> tuple[list[str], int]:
    out = []
    for i in range(count):
        pos = 4 + ((pos - 4 + 3) & ~3)
        if pos + 4 > len(raw):
            raise FtcTrajectoryError(what, f"the message ends inside {what}[{i}]")
        (n,) = struct.unpack_from(fmt + "I", raw, pos)
        pos += 4
        if n < 1 or n > len(raw) - pos or raw[pos + n - 1] != 0:
            raise FtcTrajectoryError(what, f"{what}[{i}]: a string of {n} bytes does not fit "
                                           f"or lacks its NUL")
        out.append(raw[pos:pos + n - 1].decode("utf-8", errors="replace"))
        pos += n
    return out, pos


def from_cdr(data: bytes | memoryview) -> TrajectoryCommand:
    """The command of serialized CDR bytes (encapsulation header included).

    Trailing bytes after the message are ignored (rmw serializers may over-allocate).

    Raises
    ------
    FtcTrajectoryError
        If the bytes are not a JointTrajectory (truncated, a count larger than the bytes
        left ...): "cannot decode ...", naming the field where decoding stopped.
    """
    raw = bytes(data)
    try:
        return _decode(raw)
    except FtcTrajectoryError as exc:
        text = str(exc)[len(exc.field) + 2:]
        if text.startswith("cannot decode"):
            raise
        raise FtcTrajectoryError(exc.field, f"cannot decode a JointTrajectory of {len(raw)} "
                                            f"bytes: {text}") from None


def _decode(raw: bytes) -> TrajectoryCommand:
    if len(raw) < 12 or raw[:2] not in (b"\x00\x00", b"\x00\x01"):
        raise FtcTrajectoryError("message", f"cannot decode a JointTrajectory from "
                                            f"{len(raw)} bytes: not CDR")
    little = raw[1] == 1
    fmt = "<" if little else ">"
    sec, nsec = struct.unpack_from(fmt + "iI", raw, 4)
    frame, pos = _strings(raw, 12, 1, fmt, "header.frame_id")
    pos = 4 + ((pos - 4 + 3) & ~3)
    if pos + 4 > len(raw):
        raise FtcTrajectoryError("joint_names", "the message ends before joint_names")
    (n_names,) = struct.unpack_from(fmt + "I", raw, pos)
    if n_names > (len(raw) - pos) // 5:
        raise FtcTrajectoryError("joint_names", f"{n_names} names cannot fit in "
                                                f"{len(raw)} bytes")
    names, pos = _strings(raw, pos + 4, n_names, fmt, "joint_names")
    pos = 4 + ((pos - 4 + 3) & ~3)
    if pos + 4 > len(raw):
        raise FtcTrajectoryError("points", "the message ends before points")
    (m,) = struct.unpack_from(fmt + "I", raw, pos)
    if m > (len(raw) - pos - 4) // 24:  # a point: 4 counts and a time, 24 bytes at least
        raise FtcTrajectoryError("points", f"{m} points cannot fit in {len(raw)} bytes")
    buf = np.frombuffer(raw, dtype=np.uint8)
    err, at, _end, counts, offs, tfs = _scan_points(buf, pos + 4, int(m), little)
    if err:
        raise FtcTrajectoryError(f"points[{at}]", "truncated: a sequence longer than the "
                                                  "bytes left, or the message ends inside "
                                                  "the point")
    view = np.frombuffer(raw, dtype=fmt + "f8", offset=4, count=(len(raw) - 4) // 8)
    if not little:
        view = view.astype(np.float64)
    start = (offs - 4) // 8
    stop = start + counts
    c, st, sp = counts.tolist(), start.tolist(), stop.tolist()
    ns = (tfs[:, 0] * NS + tfs[:, 1]).tolist()
    points = tuple(
        TrajectoryPoint(view[st[i][0]:sp[i][0]] if c[i][0] else _EMPTY,
                        view[st[i][1]:sp[i][1]] if c[i][1] else _EMPTY,
                        view[st[i][2]:sp[i][2]] if c[i][2] else _EMPTY,
                        view[st[i][3]:sp[i][3]] if c[i][3] else _EMPTY, ns[i])
        for i in range(int(m)))
    return TrajectoryCommand(tuple(names), points, int(sec) * NS + int(nsec))


def to_cdr(cmd: TrajectoryCommand, frame_id: str = "") -> bytes:
    """Serialized CDR bytes (little endian, encapsulation header included) of ``cmd``."""
    store = _store()
    Time = store.types["builtin_interfaces/msg/Time"]
    Duration = store.types["builtin_interfaces/msg/Duration"]
    Header = store.types["std_msgs/msg/Header"]
    Point = store.types["trajectory_msgs/msg/JointTrajectoryPoint"]
    Msg = store.types[MSGTYPE]
    sec, nsec = divmod(int(cmd.stamp_ns), NS)
    points = []
    for p in cmd.points:
        ps, pn = divmod(int(p.time_from_start_ns), NS)
        points.append(Point(*(np.asarray(getattr(p, f), dtype=np.float64) for f in _FIELDS),
                            time_from_start=Duration(sec=ps, nanosec=pn)))
    msg = Msg(header=Header(stamp=Time(sec=sec, nanosec=nsec), frame_id=frame_id),
              joint_names=list(cmd.joint_names), points=points)
    return bytes(store.serialize_cdr(msg, MSGTYPE))


# --------------------------------------------------------------------------- YAML


def _seconds_to_ns(value: Any, where: str) -> int:
    """Seconds (a number, or ``{sec, nanosec}``) -> ns."""
    if isinstance(value, Mapping) and set(value) <= {"sec", "nanosec"}:
        try:
            return _ns(value.get("sec", 0), value.get("nanosec", 0))
        except (TypeError, ValueError):
            pass
    elif isinstance(value, (int, float)) and not isinstance(value, bool):
        if math.isfinite(value):
            return int(round(float(value) * NS))
    raise FtcTrajectoryError(where, f"expected a time in seconds (a number, or {{sec: S, "
                                    f"nanosec: N}}), got {value!r}")


def _floats(value: Any, where: str) -> np.ndarray:
    if value is None:
        return _EMPTY
    if not isinstance(value, (list, tuple)):
        raise FtcTrajectoryError(where, f"expected a list of numbers, got {value!r}")
    out = np.empty(len(value))
    for j, x in enumerate(value):
        if isinstance(x, bool) or not isinstance(x, (int, float)):
            if isinstance(x, str) and x.strip().lower().lstrip("+-") in ("nan", "inf", ".nan",
                                                                         ".inf"):
                out[j] = float(x.replace(".", ""))    # kept: acceptance names it
                continue
            raise FtcTrajectoryError(f"{where}[{j}]", f"expected a number, got {x!r}")
        out[j] = float(x)
    return out


def from_yaml_doc(doc: Any, source: str = "trajectory") -> TrajectoryCommand:
    """The command of a parsed trajectory file.

    Format (the fields of trajectory_msgs/JointTrajectory, times in seconds)::

        header: {stamp: 0.0}            # optional; 0 (or absent): start when it arrives
        joint_names: [joint1, joint2]
        points:
          - {positions: [0.1, 0.2], time_from_start: 1.0}
          - {positions: [...], velocities: [...], accelerations: [...], time_from_start: 2.5}

    Raises
    ------
    FtcTrajectoryError
        Naming the file and the field.
    """
    if not isinstance(doc, Mapping):
        raise FtcTrajectoryError(source, f"expected a mapping with joint_names and points, got "
                                         f"{type(doc).__name__}")
    unknown = set(doc) - {"header", "joint_names", "points"}
    if unknown:
        raise FtcTrajectoryError(f"{source}: {sorted(unknown)[0]}",
                                 "unknown field (expected header, joint_names, points)")
    stamp = 0
    header = doc.get("header") or {}
    if not isinstance(header, Mapping) or set(header) - {"stamp", "frame_id"}:
        raise FtcTrajectoryError(f"{source}: header", f"expected {{stamp: SECONDS}}, got "
                                                      f"{header!r}")
    if "stamp" in header:
        stamp = _seconds_to_ns(header["stamp"], f"{source}: header.stamp")
    names = doc.get("joint_names", [])
    if not isinstance(names, (list, tuple)) or not all(isinstance(n, str) for n in names):
        raise FtcTrajectoryError(f"{source}: joint_names", f"expected a list of joint names, "
                                                           f"got {names!r}")
    raw_points = doc.get("points", []) or []
    if not isinstance(raw_points, (list, tuple)):
        raise FtcTrajectoryError(f"{source}: points", f"expected a list of points, got "
                                                      f"{type(raw_points).__name__}")
    points = []
    for i, p in enumerate(raw_points):
        where = f"{source}: points[{i}]"
        if not isinstance(p, Mapping):
            raise FtcTrajectoryError(where, f"expected a mapping, got {p!r}")
        extra = set(p) - set(_FIELDS) - {"time_from_start"}
        if extra:
            raise FtcTrajectoryError(f"{where}.{sorted(extra)[0]}", "unknown field (expected "
                                     "positions, velocities, accelerations, effort, "
                                     "time_from_start)")
        if "time_from_start" not in p:
            raise FtcTrajectoryError(f"{where}.time_from_start", "missing")
        arrays = [_floats(p.get(f), f"{where}.{f}") for f in _FIELDS]
        points.append(TrajectoryPoint(*arrays, time_from_start_ns=_seconds_to_ns(
            p["time_from_start"], f"{where}.time_from_start")))
    return TrajectoryCommand(tuple(names), tuple(points), stamp)


def load_yaml(path: str | Path) -> TrajectoryCommand:
    """Read a trajectory file (:func:`from_yaml_doc`).

    Raises
    ------
    FtcTrajectoryError
        If the file cannot be read, is not YAML, or is not a trajectory.
    """
    path = Path(path)
    try:
        doc = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise FtcTrajectoryError(str(path), f"cannot read it: {exc.strerror}") from None
    except yaml.YAMLError as exc:
        raise FtcTrajectoryError(str(path), f"not valid YAML: {exc}") from None
    return from_yaml_doc(doc, str(path))


def to_yaml_doc(cmd: TrajectoryCommand) -> dict[str, Any]:
    """A trajectory file's document of ``cmd`` (fields left out where empty)."""
    points = []
    for p in cmd.points:
        d: dict[str, Any] = {}
        for f in _FIELDS:
            values = np.asarray(getattr(p, f), dtype=float)
            if values.size:
                d[f] = [float(x) for x in values]
        d["time_from_start"] = p.time_from_start_ns / NS
        points.append(d)
    doc: dict[str, Any] = {}
    if cmd.stamp_ns:
        doc["header"] = {"stamp": cmd.stamp_ns / NS}
    doc["joint_names"] = list(cmd.joint_names)
    doc["points"] = points
    return doc
