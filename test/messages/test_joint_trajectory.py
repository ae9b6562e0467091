"""messages/joint_trajectory.py: JointTrajectory from CDR bytes, message objects and YAML.

The decoder is checked against two independent ones (rclpy's serializer writes the bytes,
rosbags' decoder reads them) on random messages, and against malformed bytes; the YAML reader
against a table of bad files.
"""
from __future__ import annotations

import math
import struct

import numpy as np
import pytest
import yaml
from rclpy.serialization import deserialize_message, serialize_message
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from ftc_control.errors import FtcTrajectoryError
from ftc_control.messages.joint_trajectory import (MSGTYPE, _store, from_cdr, from_message,
                                                   from_yaml_doc, load_yaml, to_cdr,
                                                   to_yaml_doc)

FIELDS = ("positions", "velocities", "accelerations", "effort")


def random_message(rng: np.random.Generator) -> JointTrajectory:
    m = JointTrajectory()
    m.header.stamp.sec = int(rng.integers(0, 2**31 - 1))
    m.header.stamp.nanosec = int(rng.integers(0, 10**9))
    m.header.frame_id = "f" * int(rng.integers(0, 7))
    m.joint_names = ["j" * int(rng.integers(1, 9)) for _ in range(int(rng.integers(0, 5)))]
    for _ in range(int(rng.integers(0, 6))):
        p = JointTrajectoryPoint()
        for f in FIELDS:
            if rng.random() < 0.6:
                setattr(p, f, list(rng.normal(size=int(rng.integers(0, 5)))))
        p.time_from_start.sec = int(rng.integers(-5, 100))
        p.time_from_start.nanosec = int(rng.integers(0, 10**9))
        m.points.append(p)
    return m


def same(a, b) -> None:
    assert a.joint_names == b.joint_names and a.stamp_ns == b.stamp_ns
    assert len(a.points) == len(b.points)
    for p, q in zip(a.points, b.points):
        for f in FIELDS:
            np.testing.assert_array_equal(getattr(p, f), getattr(q, f))
        assert p.time_from_start_ns == q.time_from_start_ns


@pytest.mark.parametrize("seed", range(3))
def test_decoder_matches_rclpy_and_rosbags(seed: int) -> None:
    rng = np.random.default_rng(seed)
    store = _store()
    for _ in range(100):
        msg = random_message(rng)
        data = serialize_message(msg)                         # rclpy's (Fast CDR) bytes
        ours = from_cdr(data)
        same(ours, from_message(msg))                         # what was serialized
        same(ours, from_message(store.deserialize_cdr(to_cdr(ours), MSGTYPE)))  # rosbags'
        back = deserialize_message(to_cdr(ours), JointTrajectory)     # and the other way
        same(from_message(back), ours)


def test_time_from_start_keeps_negative_seconds() -> None:
    m = JointTrajectory()
    m.joint_names = ["a"]
    p = JointTrajectoryPoint()
    p.positions = [0.0]
    p.time_from_start.sec = -2
    p.time_from_start.nanosec = 5
    m.points = [p]
    assert from_cdr(serialize_message(m)).points[0].time_from_start_ns == -2 * 10**9 + 5


def _good() -> bytes:
    m = JointTrajectory()
    m.joint_names = ["a", "b"]
    p = JointTrajectoryPoint()
    p.positions = [0.1, 0.2]
    p.velocities = [0.0, 0.0]
    p.time_from_start.sec = 1
    m.points = [p, p]
    return to_cdr(from_message(m))


MALFORMED = [
    ("empty", b"", "not CDR"),
    ("not CDR", b"\x07\x07\x00\x00" + b"\x00" * 40, "not CDR"),
    ("truncated in the points", _good()[:-20], "points["),
    ("truncated in the names", _good()[:22], "joint_names"),
    ("huge point count", None, "cannot fit"),
    ("huge sequence", None, "points[0]"),
]


def _huge_points() -> bytes:
    data = bytearray(_good())
    # the point count follows the names: find it after "b\0" and its padding
    i = data.index(b"b\x00") + 2
    i = 4 + ((i - 4 + 3) & ~3)
    data[i:i + 4] = struct.pack("<I", 10**9)
    return bytes(data)


def _huge_sequence() -> bytes:
    data = bytearray(_good())
    i = data.index(b"b\x00") + 2
    i = 4 + ((i - 4 + 3) & ~3) + 4
    data[i:i + 4] = struct.pack("<I", 10**8)        # the first point's positions count
    return bytes(data)


@pytest.mark.parametrize("what, data, words", MALFORMED, ids=[m[0] for m in MALFORMED])
def test_malformed_bytes_are_refused(what: str, data: bytes | None, words: str) -> None:
    if what == "huge point count":
        data = _huge_points()
    elif what == "huge sequence":
        data = _huge_sequence()
    assert data is not None
    with pytest.raises(FtcTrajectoryError, match=None) as err:
        from_cdr(data)
    assert words in str(err.value)


def test_random_bytes_never_crash() -> None:
    """Whatever comes, a command or an FtcTrajectoryError (never another exception)."""
    rng = np.random.default_rng(4)
    good = _good()
    for _ in range(500):
        data = bytearray(good)
        for _ in range(int(rng.integers(1, 6))):
            data[int(rng.integers(4, len(data)))] = int(rng.integers(0, 256))
        data = bytes(data[: int(rng.integers(4, len(data) + 1))])
        try:
            from_cdr(data)
        except FtcTrajectoryError:
            pass


# --------------------------------------------------------------------------- YAML


def test_yaml_fields_and_times() -> None:
    doc = yaml.safe_load("""
header: {stamp: 2.5}
joint_names: [a, b]
points:
  - {positions: [0.1, 0.2], time_from_start: 0.5}
  - {positions: [0.3, 0.4], velocities: [0, 1], accelerations: [0.0, 0.0],
     time_from_start: {sec: 1, nanosec: 250000000}}
""")
    cmd = from_yaml_doc(doc)
    assert cmd.stamp_ns == 2_500_000_000 and cmd.joint_names == ("a", "b")
    assert [p.time_from_start_ns for p in cmd.points] == [500_000_000, 1_250_000_000]
    np.testing.assert_array_equal(cmd.points[1].velocities, [0.0, 1.0])
    assert cmd.points[0].velocities.size == 0
    same(from_yaml_doc(to_yaml_doc(cmd)), cmd)
    nan = from_yaml_doc({"joint_names": ["a"], "points": [
        {"positions": [".nan"], "time_from_start": 1}]})
    assert math.isnan(nan.points[0].positions[0])           # kept: acceptance names it


BAD_YAML = [
    ("not a mapping", [1, 2], "expected a mapping"),
    ("unknown field", {"joint_names": [], "points": [], "speed": 1}, "speed"),
    ("names not strings", {"joint_names": [1, 2], "points": []}, "joint_names"),
    ("points not a list", {"joint_names": ["a"], "points": {"x": 1}}, "points"),
    ("point not a mapping", {"joint_names": ["a"], "points": [[0.1]]}, "points[0]"),
    ("no time", {"joint_names": ["a"], "points": [{"positions": [0.1]}]},
     "points[0].time_from_start: missing"),
    ("bad time", {"joint_names": ["a"], "points": [{"positions": [0.1],
                                                    "time_from_start": "soon"}]},
     "points[0].time_from_start"),
    ("not a number", {"joint_names": ["a"], "points": [{"positions": ["x"],
                                                        "time_from_start": 1}]},
     "points[0].positions[0]"),
    ("unknown point field", {"joint_names": ["a"], "points": [{"positions": [0.1],
                                                               "torque": [1],
                                                               "time_from_start": 1}]},
     "points[0].torque"),
    ("bad header", {"header": {"stamp": "now"}, "joint_names": [], "points": []},
     "header.stamp"),
]


@pytest.mark.parametrize("what, doc, words", BAD_YAML, ids=[b[0] for b in BAD_YAML])
def test_bad_trajectory_files_name_the_field(what: str, doc, words: str) -> None:
    with pytest.raises(FtcTrajectoryError) as err:
        from_yaml_doc(doc, "traj.yaml")
    assert words in str(err.value) and str(err.value).startswith("traj.yaml")


def test_load_yaml_names_the_file(tmp_path) -> None:
    with pytest.raises(FtcTrajectoryError, match="cannot read"):
        load_yaml(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("joint_names: [a\n")
    with pytest.raises(FtcTrajectoryError, match="not valid YAML"):
        load_yaml(bad)
