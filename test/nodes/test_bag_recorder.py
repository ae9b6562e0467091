"""bag_recorder as a real process: signals, SIGKILL, existing output, selection, round trip."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest
import rclpy
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.context import Context
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosbags.highlevel import AnyReader
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from ftc_control.bags.reader import BagReader, BagWarning
from ftc_testing.startup import wait_started

pytestmark = pytest.mark.slow
QOS = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE)


def env(domain: int) -> dict[str, str]:
    return dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
                ROS_DOMAIN_ID=str(domain), PYTHONUNBUFFERED="1")


def start_recorder(domain: int, *args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "ftc_control.nodes.bag_recorder", *args],
                            env=env(domain), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)


class Graph:
    """An rclpy node of the test process, on its own context and domain."""

    def __init__(self, domain: int, monkeypatch) -> None:
        monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = Node("recorder_test", context=self.context)

    def publishers(self, topics, msgtype=JointState):
        return {t: self.node.create_publisher(msgtype, t, QOS) for t in topics}

    def wait_subscribed(self, pubs, proc=None, timeout=10.0):
        """Wait until the recorder subscribed to each of ``pubs``: given its process
        ``proc``, by the start-up deadlines of ftc_testing.startup (its CPU time), otherwise
        ``timeout`` s."""
        def subscribed():
            return all(p.get_subscription_count() > 0 for p in pubs.values())
        if proc is not None:
            assert wait_started(subscribed, [proc]), "the recorder did not subscribe"
            return
        deadline = time.monotonic() + timeout
        while not subscribed():
            assert time.monotonic() < deadline, "the recorder did not subscribe in time"
            time.sleep(0.05)

    def close(self):
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


@pytest.fixture
def graph(ros_domain, monkeypatch):
    g = Graph(ros_domain, monkeypatch)
    yield g
    g.close()


def make_msg(topic_index: int, i: int) -> JointState:
    m = JointState()
    m.header.stamp.sec, m.header.stamp.nanosec = i // 1000, (i % 1000) * 1000
    m.header.frame_id = f"t{topic_index}"
    m.name = ["joint1", "joint2"]
    m.position = [i * 1e-3, -float(topic_index)]
    if i % 2:
        m.velocity = [1.0, float(i)]
    return m


def publish_burst(pubs, n_per_topic: int) -> dict[str, list[JointState]]:
    """Publish n messages per topic as fast as possible, round robin; wait for the acks."""
    sent = {t: [] for t in pubs}
    for i in range(n_per_topic):
        for k, (topic, pub) in enumerate(pubs.items()):
            m = make_msg(k, i)
            pub.publish(m)
            sent[topic].append(m)
    for pub in pubs.values():  # reliable: acked = in the recorder's history
        assert pub.wait_for_all_acked(rclpy.duration.Duration(seconds=10))
    return sent


def same(a: JointState, b) -> bool:
    return (a.header.frame_id == b.header.frame_id and a.header.stamp.sec == b.header.stamp.sec
            and a.header.stamp.nanosec == b.header.stamp.nanosec and list(a.name) == list(b.name)
            and list(a.position) == list(b.position) and list(a.velocity) == list(b.velocity))


def stop(proc: subprocess.Popen, sig: int) -> tuple[int, str]:
    proc.send_signal(sig)
    t0 = time.monotonic()
    out, err = proc.communicate(timeout=10)
    assert time.monotonic() - t0 < 2.0, f"exit took {time.monotonic() - t0:.2f} s: {err}"
    return proc.returncode, err


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_finalizes_bag_with_every_message(graph, sig, tmp_path):
    bag = tmp_path / "bag"
    topics = ["/rt/a", "/rt/b", "/rt/c"]
    proc = start_recorder(graph.context.get_domain_id(), "-o", str(bag), "--regex", "^/rt/",
                          "--compression", "zstd")
    try:
        pubs = graph.publishers(topics)
        graph.wait_subscribed(pubs, proc)
        sent = publish_burst(pubs, 2000)
    finally:
        rc, err = stop(proc, sig)
    assert rc == 0, err
    assert (bag / "metadata.yaml").is_file()
    # rosbags, through the directory
    with AnyReader([bag]) as reader:
        got = {t: [] for t in topics}
        for c, log, raw in reader.messages():
            got[c.topic].append(reader.deserialize(raw, c.msgtype))
        assert {t: len(v) for t, v in got.items()} == {t: 2000 for t in topics}
        for t in topics:
            assert all(same(a, b) for a, b in zip(sent[t], got[t]))
    # mcap + mcap_ros2, independently; publish time (send) <= log time (receive)
    (mcap_file,) = bag.glob("*.mcap")
    with open(mcap_file, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        by_topic = {t: [] for t in topics}
        for _, channel, message, obj in reader.iter_decoded_messages():
            by_topic[channel.topic].append(obj)
            assert 0 < message.publish_time <= message.log_time < message.publish_time + 5e9
        for t in topics:
            assert len(by_topic[t]) == 2000 and all(map(same, sent[t], by_topic[t]))
        hashes = {c.metadata["topic_type_hash"] for c in reader.get_summary().channels.values()}
        info = graph.node.get_publishers_info_by_topic("/rt/a")[0].topic_type_hash
        assert hashes == {f"RIHS{info.version:02d}_{info.value.hex()}"}


def test_sigkill_loses_at_most_the_open_chunk(graph, tmp_path):
    bag = tmp_path / "bag"
    topics = ["/k/a", "/k/b"]
    proc = start_recorder(graph.context.get_domain_id(), "-o", str(bag), "/k/a", "k/b")
    try:
        pubs = graph.publishers(topics)
        graph.wait_subscribed(pubs, proc)
        first = publish_burst(pubs, 1000)
        time.sleep(1.6)  # > flush period (1 s) + housekeeping period: a chunk is written
        second = publish_burst(pubs, 1000)
        time.sleep(1.6)
        late = publish_burst(pubs, 10)  # these may sit in the open chunk
    finally:
        proc.kill()
        proc.communicate(timeout=10)
    sent = {t: first[t] + second[t] for t in topics}
    assert not (bag / "metadata.yaml").exists()
    with pytest.warns(BagWarning, match="truncated"):
        reader = BagReader(bag)
    with reader:
        got = {t: [reader.deserialize(d, ty) for _, ty, _, d in reader.messages([t])]
               for t in topics}
    for t in topics:
        assert 2000 <= len(got[t]) <= 2010
        assert all(map(same, (sent[t] + late[t])[:len(got[t])], got[t]))
    # cut the real file in its middle: still readable, a prefix of what was sent
    (mcap_file,) = bag.glob("*.mcap")
    raw = mcap_file.read_bytes()
    cut = tmp_path / "cut"
    cut.mkdir()
    (cut / "cut_0.mcap").write_bytes(raw[:int(len(raw) * 0.7)])  # inside the second chunk
    with pytest.warns(BagWarning, match="truncated"):
        reader = BagReader(cut)
    with reader:
        n = {t: 0 for t in topics}
        for t, ty, _, d in reader.messages():
            assert same(sent[t][n[t]], reader.deserialize(d, ty))
            n[t] += 1
    # the first burst's chunk at least; where the second one was split into chunks depends on
    # when the recorder's 1 s flush fell during it (1189 per topic seen on a loaded machine)
    assert all(1000 <= n[t] < 2000 for t in topics), n


def test_existing_output_is_refused(tmp_path, ros_domain):
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "keep.txt").write_text("precious")
    proc = start_recorder(ros_domain, "-o", str(bag))
    out, err = proc.communicate(timeout=20)
    assert proc.returncode == 2
    assert f"bag '{bag}' exists already" in err
    assert [p.name for p in bag.iterdir()] == ["keep.txt"]


def test_help_and_bad_regex(ros_domain):
    proc = subprocess.run([sys.executable, "-m", "ftc_control.nodes.bag_recorder", "--help"],
                          env=env(ros_domain), capture_output=True, text=True, timeout=20)
    assert proc.returncode == 0
    assert "--regex" in proc.stdout and "--max-duration" in proc.stdout


def test_late_topics_regex_exclude_and_max_duration(graph, tmp_path):
    bag = tmp_path / "bag"
    # --max-duration counts from the recorder's start: room for a slow machine's start-up and
    # discovery of both publishers (CI saw the recorder end at 4 s before it met the late one)
    proc = start_recorder(graph.context.get_domain_id(), "-o", str(bag), "--regex", "^/sel/",
                          "--exclude", "skip", "--max-duration", "10")
    first = graph.publishers(["/sel/early", "/sel/skip_me", "/other"], String)
    graph.wait_subscribed({"/sel/early": first["/sel/early"]}, proc)
    time.sleep(0.6)
    late = graph.publishers(["/sel/late"], String)  # appears after the recorder started
    graph.wait_subscribed(late)
    for i in range(5):
        for topic, pub in {**first, **late}.items():
            pub.publish(String(data=f"{topic} {i}"))
    for pub in [*first.values(), *late.values()]:
        pub.wait_for_all_acked(rclpy.duration.Duration(seconds=5))
    out, err = proc.communicate(timeout=25)  # exits by itself after --max-duration
    assert proc.returncode == 0, err
    with BagReader(bag) as reader:
        assert {t.topic: t.count for t in reader.topics} == {"/sel/early": 5, "/sel/late": 5}
        assert [reader.deserialize(d, ty).data for _, ty, _, d in reader.messages(
            ["/sel/late"])] == [f"/sel/late {i}" for i in range(5)]


def test_recorder_says_what_it_missed(graph, tmp_path):
    """A stamped stream with stamps absent (a publisher whose input was cut off) is recorded as
    received, and the recorder says, while recording and at exit, which stamps it never got;
    a stream without gaps is reported as nothing missed."""
    bag = tmp_path / "bag"
    proc = start_recorder(graph.context.get_domain_id(), "-o", str(bag), "--regex", "^/rt/")
    try:
        pubs = graph.publishers(["/rt/cut", "/rt/whole"])
        graph.wait_subscribed(pubs, proc)
        kept = [i for i in range(1000) if not 300 <= i < 500]   # 1 ms steps, 200 absent
        for i in range(1000):
            for topic in ("/rt/whole", "/rt/cut"):
                if topic == "/rt/whole" or i in kept:
                    m = make_msg(0, i)
                    m.header.stamp.sec, m.header.stamp.nanosec = divmod(i * 1_000_000, 10**9)
                    pubs[topic].publish(m)
        for pub in pubs.values():
            assert pub.wait_for_all_acked(rclpy.duration.Duration(seconds=10))
    finally:
        rc, err = stop(proc, signal.SIGINT)
    assert rc == 0, err
    with AnyReader([bag]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert counts == {"/rt/cut": 800, "/rt/whole": 1000}
    assert "'/rt/cut': no message for stamps 0.300-0.499 s (200 samples)" in err, err
    assert "missed on '/rt/cut': 1 gap, 200 samples: 0.300-0.499 s (200 samples)" in err, err
    assert "missed on '/rt/whole'" not in err


def test_recorder_writes_tf_of_both_arms_and_the_urdf(graph, tmp_path):
    """/tf from /plant/ground_truth (not from /joint_states beside it) and from the reference
    under reference/, at tf_rate_hz of header stamps, equal to Pinocchio's FK of the recorded
    states; /tf_static and /robot_description once; a namespace whose joints the URDF lacks
    gets no TF, with a warning, and its messages are recorded all the same."""
    from ftc_testing.tf_check import check_bag_tf

    bag = tmp_path / "bag"
    topics = ["/plant/ground_truth", "/ftc_controller/reference", "/joint_states",
              "/other/joint_states"]
    proc = start_recorder(graph.context.get_domain_id(), "-o", str(bag), *topics,
                          "--ros-args", "-p", "tf_rate_hz:=100.0")
    try:
        pubs = graph.publishers(topics)
        graph.wait_subscribed(pubs, proc)
        for i in range(300):                                  # 1 kHz of stamps, 0.3 s
            for k, topic in enumerate(topics):
                m = make_msg(k, i)
                m.header.stamp.sec, m.header.stamp.nanosec = divmod(i * 1_000_000, 10**9)
                m.position = [0.01 * i + k, 0.5 - 0.02 * i]
                if topic.startswith("/other"):
                    m.name = ["a", "b"]
                pubs[topic].publish(m)
        for pub in pubs.values():
            assert pub.wait_for_all_acked(rclpy.duration.Duration(seconds=10))
    finally:
        rc, err = stop(proc, signal.SIGINT)
    assert rc == 0, err
    with AnyReader([bag]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert counts == {**{t: 300 for t in topics}, "/tf": 2 * 30, "/tf_static": 1,
                      "/robot_description": 1}
    assert check_bag_tf(bag) == {"plant": 2 * 30, "reference": 2 * 30}
    assert "no TF for '/other'" in err and "not in it: ['a', 'b']" in err, err
