"""bag_player as a real process: play -> record round trip, unknown types, signals, errors."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from ftc_control.bags.reader import BagReader
from ftc_control.bags.writer import BagWriter

from ftc_testing.bagdata import write_ros1_bag

pytestmark = pytest.mark.slow
THING = "int32 a\nstring b\n"  # definition of a type that is not installed


def env(domain: int) -> dict[str, str]:
    return dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
                ROS_DOMAIN_ID=str(domain), PYTHONUNBUFFERED="1")


def run(domain: int, module: str, *args: str, **kw) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", f"ftc_control.nodes.{module}", *args],
                            env=env(domain), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, **kw)


def cdr_thing(i: int) -> bytes:
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(THING, "nope_msgs/msg/Thing"))
    obj = store.types["nope_msgs/msg/Thing"](a=i, b=f"thing {i}")
    return bytes(store.serialize_cdr(obj, "nope_msgs/msg/Thing"))


def source_bag(path: Path, chunk_size: int = 768 * 1024) -> dict[str, list[tuple[int, bytes]]]:
    """3 JointState topics at 400 Hz for 0.75 s, jittered, plus 5 messages of an unknown type."""
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    rng = np.random.default_rng(4)
    out: dict[str, list[tuple[int, bytes]]] = {"/p/a": [], "/p/b": [], "/p/c": [],
                                               "/p/thing": []}
    t0 = 1_600_000_000_000_000_000
    with BagWriter(path, chunk_size=chunk_size) as w:
        for topic in ("/p/a", "/p/b", "/p/c"):
            w.add_topic(topic, "sensor_msgs/msg/JointState")
        w.add_topic("/p/thing", "nope_msgs/msg/Thing", definition=THING, type_hash="")
        rows = []
        for k, topic in enumerate(("/p/a", "/p/b", "/p/c")):
            for i in range(300):
                m = JointState(name=["joint1", "joint2"], position=[float(i), float(k)],
                               velocity=[1.0, 2.0], effort=[0.5, -0.5])
                t = t0 + i * 2_500_000 + int(rng.integers(0, 400_000)) + k * 700_000
                rows.append((t, topic, serialize_message(m)))
        rows += [(t0 + i * 100_000_000, "/p/thing", cdr_thing(i)) for i in range(5)]
        for t, topic, data in sorted(rows):
            w.write(topic, t, data)
            out[topic].append((t, data))
    return out


@pytest.mark.wallclock
def test_play_then_record_gives_same_messages_and_timing(tmp_path, ros_domain):
    src = tmp_path / "src"
    sent = source_bag(src)
    out = tmp_path / "again"
    rec = run(ros_domain, "bag_recorder", "-o", str(out), "--regex", "^/p/",
              "--discovery-period", "0.1")
    time.sleep(0.5)
    player = subprocess.run(
        [sys.executable, "-m", "ftc_control.nodes.bag_player", str(src),
         "--wait-for-subscribers", "15"], env=env(ros_domain), capture_output=True, text=True,
        timeout=60)
    rec.send_signal(signal.SIGINT)
    rec_out, rec_err = rec.communicate(timeout=10)
    assert player.returncode == 0, player.stderr
    assert rec.returncode == 0, rec_err
    assert "nope_msgs/msg/Thing" in player.stderr and "skipping topic '/p/thing'" in player.stderr
    assert "played 900 messages" in player.stderr
    with BagReader(out) as reader:
        got = {t.topic: t.count for t in reader.topics}
        assert got == {"/p/a": 300, "/p/b": 300, "/p/c": 300}
        again = list(reader.messages())
    for topic in ("/p/a", "/p/b", "/p/c"):
        mine = [(lt, d) for tp, _, lt, d in again if tp == topic]
        assert [d for _, d in mine] == [d for _, d in sent[topic]]  # same bytes, same order
    # timing: the recorded offsets match the original ones (receive times, busy machine)
    orig = np.array(sorted(t for topic in ("/p/a", "/p/b", "/p/c") for t, _ in sent[topic]))
    new = np.array([lt for _, _, lt, _ in again])
    shift = np.median(new - orig)  # the replay's start; any single message may be late
    err_ms = np.abs(new - orig - shift) / 1e6
    assert np.median(err_ms) < 1.0, np.percentile(err_ms, [50, 90, 99])
    assert np.percentile(err_ms, 90) < 3.0, np.percentile(err_ms, [50, 90, 99])
    assert abs((new[-1] - new[0]) - (orig[-1] - orig[0])) / 1e6 < 20


@pytest.mark.wallclock
def test_talker_bag_plays_with_remap_and_rate(testbags_dir, tmp_path, ros_domain):
    out = tmp_path / "talker_again"
    rec = run(ros_domain, "bag_recorder", "-o", str(out), "/topic", "/played/rosout",
              "--discovery-period", "0.1")
    time.sleep(0.5)
    player = subprocess.run(
        [sys.executable, "-m", "ftc_control.nodes.bag_player", str(testbags_dir / "talker"),
         "--rate", "5", "--remap", "/rosout:=/played/rosout", "--wait-for-subscribers", "15"],
        env=env(ros_domain), capture_output=True, text=True, timeout=60)
    rec.send_signal(signal.SIGTERM)
    _, rec_err = rec.communicate(timeout=10)
    assert player.returncode == 0 and rec.returncode == 0, (player.stderr, rec_err)
    assert "offered_qos_profiles in metadata.yaml differ" in player.stderr
    with BagReader(out) as reader:
        assert {t.topic: t.count for t in reader.topics} == {"/topic": 10, "/played/rosout": 10}
        texts = [reader.deserialize(d, ty).data for _, ty, _, d in reader.messages(["/topic"])]
        assert texts == [f"Hello, world! {i}" for i in range(10)]
        assert reader.duration_s == pytest.approx(4.531 / 5, abs=0.05)


@pytest.fixture
def testbags_dir(shared_data):
    path = shared_data / "rosbag2-testbags"
    if not path.is_dir():
        pytest.skip(f"rosbag2 test bags not found at {path}")
    return path


@pytest.mark.wallclock
def test_ros1_bag_plays_every_message(tmp_path, ros_domain):
    """A ROS 1 .bag plays directly: every JointState arrives as the ROS 2 message it was
    (read back from the re-recorded bag by rosbags), with its timing; the latched topic is
    offered transient-local."""
    from rosbags.highlevel import AnyReader

    src = tmp_path / "robot.bag"
    sent = write_ros1_bag(src, 200)
    out = tmp_path / "again"
    rec = run(ros_domain, "bag_recorder", "-o", str(out), "/joint_states", "/robot_mode",
              "--discovery-period", "0.1")
    time.sleep(0.5)
    player = subprocess.run(
        [sys.executable, "-m", "ftc_control.nodes.bag_player", str(src),
         "--wait-for-subscribers", "15"], env=env(ros_domain), capture_output=True, text=True,
        timeout=60)
    rec.send_signal(signal.SIGINT)
    _, rec_err = rec.communicate(timeout=10)
    assert player.returncode == 0, player.stderr
    assert rec.returncode == 0, rec_err
    assert "played 201 messages" in player.stderr
    with AnyReader([out]) as reader:
        got = {}
        for c, log, raw in reader.messages():
            got.setdefault(c.topic, []).append((log, reader.deserialize(raw, c.msgtype)))
        (mode,) = [c for c in reader.connections if c.topic == "/robot_mode"]
        assert mode.ext.offered_qos_profiles[0].durability.name == "TRANSIENT_LOCAL"
    assert [m.data for _, m in got["/robot_mode"]] == ["RUNNING"]
    js = got["/joint_states"]
    assert len(js) == len(sent) == 200
    for (_, m), want in zip(js, sent):
        assert m.header.stamp.sec * 10**9 + m.header.stamp.nanosec == want["stamp_ns"]
        assert list(m.name) == want["name"] and m.header.frame_id == "base_link"
        for f in ("position", "velocity", "effort"):
            np.testing.assert_array_equal(getattr(m, f), want[f])
    new = np.array([lt for lt, _ in js])
    orig = np.array([m["log_ns"] for m in sent])
    err_ms = np.abs(new - orig - np.median(new - orig)) / 1e6
    # the first 0.1 s after matching may arrive in a burst on a loaded machine (seen with three
    # test workers beside: 11 messages 65 ms late, then on time): the timing is judged after it
    steady = orig >= orig[0] + 100_000_000
    assert np.median(err_ms) < 1.0 and np.percentile(err_ms[steady], 90) < 3.0, \
        np.percentile(err_ms, [50, 90, 99])
    # and the bag's span is kept: not played as fast as possible
    span_new, span_orig = np.ptp(new[steady]), np.ptp(orig[steady])
    assert abs(span_new - span_orig) < 20_000_000, (span_new, span_orig)



@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_stops_looping_playback(tmp_path, sig, monkeypatch, ros_domain):
    src = tmp_path / "src"
    source_bag(src)
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    context = Context()
    rclpy.init(context=context, domain_id=ros_domain)
    node = Node("clock_listener", context=context)
    clocks = []
    node.create_subscription(Clock, "/clock", lambda m: clocks.append(
        m.clock.sec * 10**9 + m.clock.nanosec), 100)
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(node)
    player = run(ros_domain, "bag_player", str(src), "--loop", "--clock", "--clock-rate", "50")
    try:
        deadline = time.monotonic() + 15
        while len(clocks) < 60 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        player.send_signal(sig)
        t0 = time.monotonic()
        _, err = player.communicate(timeout=10)
        assert time.monotonic() - t0 < 2.0
        assert player.returncode == 0, err
    finally:
        if player.poll() is None:  # never leave it looping
            player.kill()
            player.communicate()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    with BagReader(src) as reader:
        start, end = reader.start_ns, reader.end_ns
    assert len(clocks) >= 60  # more than one loop of 0.75 s at 50 Hz
    assert all(start <= c <= end + 30_000_000 for c in clocks)
    assert any(b < a for a, b in zip(clocks, clocks[1:]))  # it looped back to the start


def _truncated(tmp: Path) -> Path:
    src = tmp / "src"
    source_bag(src, chunk_size=8000)  # many chunks: the first 60 % hold several
    raw = (src / "src_0.mcap").read_bytes()
    bag = tmp / "cut"
    bag.mkdir()
    (bag / "cut_0.mcap").write_bytes(raw[:int(len(raw) * 0.6)])
    return bag


@pytest.mark.parametrize("args, code, text", [
    (lambda tmp: [str(tmp / "missing")], 2, "bag '{tmp}/missing': no such file or directory"),
    (lambda tmp: [str(tmp), "--rate", "0"], 2, "parameter '--rate'"),
    (lambda tmp: [str(tmp), "--remap", "nocolon"], 2, "expected FROM:=TO, got 'nocolon'"),
    (lambda tmp: [str(_truncated(tmp)), "--rate", "20"], 0, "truncated"),  # and plays
])
def test_bad_input(tmp_path, args, code, text, ros_domain):
    proc = subprocess.run([sys.executable, "-m", "ftc_control.nodes.bag_player",
                           *args(tmp_path)], env=env(ros_domain), capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == code, proc.stderr
    assert text.format(tmp=tmp_path) in proc.stderr
    if code == 0:  # the readable part plays
        assert "played " in proc.stderr and "played 0 messages" not in proc.stderr
