"""TF messages: CDR round trip through rosbags, the rate, the roles of topics, one run's TF."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ftc_control.core.dynamics.kinematics import Kinematics
from ftc_control.errors import FtcInputError, FtcParameterError
from ftc_control.messages import tf
from ftc_control.messages.joint_state import encode_joint_state

TWO_LINK = (Path(__file__).resolve().parents[2] / "config" / "two_link.urdf").read_text()


def test_tf_round_trip_through_the_jazzy_typestore():
    kin = Kinematics(TWO_LINK)
    q = np.array([[0.3, -1.2], [2.0, 0.5]])
    blobs = tf.encode_tf(kin.moving_transforms(q), [5, 1_500_000_007], "reference/")
    assert blobs[0][:4] == b"\x00\x01\x00\x00"
    m = tf.decode(blobs[1])
    assert [(t.header.frame_id, t.child_frame_id) for t in m.transforms] == [
        ("reference/base_link", "reference/link1"), ("reference/link1", "reference/link2")]
    t = m.transforms[0]
    assert (t.header.stamp.sec, t.header.stamp.nanosec) == (1, 500_000_007)
    assert np.isclose(t.transform.rotation.z, np.sin(1.0)) and \
        np.isclose(t.transform.rotation.w, np.cos(1.0))
    assert tf.decode(tf.encode_string("<robot/>"), tf.STRING_TYPE).data == "<robot/>"


def test_static_message_joins_the_reference_root_to_the_plant_root():
    kin = Kinematics(TWO_LINK)
    m = tf.decode(tf.static_message(kin, 7, "/oftc1"))
    pairs = [(t.header.frame_id, t.child_frame_id) for t in m.transforms]
    assert pairs == [("oftc1/link2", "oftc1/link2_tip"),
                     ("oftc1/base_link", "oftc1/reference/base_link"),
                     ("oftc1/reference/link2", "oftc1/reference/link2_tip")]
    ident = m.transforms[1].transform
    assert (ident.translation.x, ident.rotation.w) == (0.0, 1.0)


@pytest.mark.parametrize("topic, role", [
    ("/plant/ground_truth", ("", "truth", 0)),
    ("/joint_states", ("", "truth", 1)),
    ("/oftc1/ftc_controller/reference", ("/oftc1", "reference", 0)),
    ("/velocity_observer/joint_states", None),
    ("/oftc2/velocity_observer/joint_states", None),
    ("/ftc_controller/torque", None),
])
def test_roles_of_topics(topic, role):
    assert tf.role_of(topic) == role


def test_thin_keeps_one_sample_per_period():
    stamps = np.arange(1001) * 1_000_000          # 1 kHz for 1 s
    keep = tf.thin(stamps, 50.0)
    assert keep.tolist() == list(range(0, 1001, 20))
    jitter = stamps + np.where(np.arange(1001) % 3 == 0, 300_000, 0)
    assert np.all(np.diff(jitter[tf.thin(jitter, 50.0)]) >= 20_000_000)


@pytest.mark.parametrize("rate", [0.0, -1.0, float("nan"), "fast"])
def test_bad_rates(rate):
    with pytest.raises(FtcParameterError, match="tf_rate_hz"):
        tf.check_rate(rate)


def test_run_tf_opens_once_and_follows_the_rate():
    kin = Kinematics(TWO_LINK)
    run = tf.RunTf(kin, "", 100.0)
    out = []
    for k in range(50):                                   # 1 kHz truth, 50 ms
        data = encode_joint_state(k * 1_000_000, "", ["joint2", "joint1"], [0.1 * k, -0.2], [], [])
        out += run.messages("truth", data)
    topics = [t for t, _ in out]
    assert topics[:2] == ["/tf_static", "/robot_description"]
    assert topics.count("/tf") == 5 and topics.count("/tf_static") == 1
    last = tf.decode(out[-1][1])
    # joints matched by name: joint1 = -0.2 whatever the message's order
    assert np.isclose(2 * np.arctan2(last.transforms[0].transform.rotation.z,
                                     last.transforms[0].transform.rotation.w), -0.2)
    bad = encode_joint_state(10**9, "", ["a", "b"], [0.0, 0.0], [], [])
    with pytest.raises(FtcInputError, match="not in it: \\['a', 'b'\\]"):
        run.messages("reference", bad)
