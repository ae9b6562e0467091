"""``trajectory_msgs/msg/JointTrajectory`` <-> :class:`~ftc_control.core.control.trajectory.TrajectoryCommand`.

Four sources give the same command:

* a message object, duck-typed: rclpy's generated class or a ``rosbags`` message (the fields
  ``header.stamp.sec/nanosec``, ``joint_names``, ``points[i].positions/velocities/
  accelerations/effort``, ``points[i].time_from_start.sec/nanosec``): :func:`from_message`;
* serialized CDR bytes (a raw subscription, a bag record), decoded by the ``rosbags`` type
  store of ROS 2 Jazzy: :func:`from_cdr` (and :func:`to_cdr` the other way);
* a YAML file with the message's fields, times in seconds (docs/trajectories.md):
  :func:`load_yaml`, :func:`from_yaml_doc`, :func:`to_yaml_doc`.

Sizes and values are not checked here beyond what is needed to build arrays: the controller's
acceptance (:func:`ftc_control.core.control.trajectory.accept`) checks them and names the field
and the point. Structural errors (a point that is not a mapping, a number that is not a
number) raise :class:`~ftc_control.errors.FtcTrajectoryError` naming the field.
"""
from __future__ import annotations

import math
from functools import lru_cache
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import yaml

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


def from_cdr(data: bytes | memoryview) -> TrajectoryCommand:
    """The command of serialized CDR bytes (encapsulation header included).

    Trailing bytes after the message are ignored (rmw serializers may over-allocate).

    Raises
    ------
    FtcTrajectoryError
        If the bytes are not a JointTrajectory.
    """
    store = _store()
    raw = bytes(data)
    if len(raw) < 4 or raw[:2] not in (b"\x00\x00", b"\x00\x01"):
        raise FtcTrajectoryError("message", f"not a CDR message ({len(raw)} bytes)")
    msgdef = store.get_msgdef(MSGTYPE)
    func = msgdef.deserialize_cdr_le if raw[1] else msgdef.deserialize_cdr_be
    try:
        msg, _pos = func(raw[4:], 0, msgdef.cls, store)
    except Exception as exc:  # noqa: BLE001 - rosbags raises assorted errors on bad data
        raise FtcTrajectoryError("message", f"cannot decode a JointTrajectory from "
                                            f"{len(raw)} bytes: {exc}") from None
    return from_message(msg)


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
