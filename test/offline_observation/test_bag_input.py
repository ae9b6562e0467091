"""offline_observation.bag_input: the batch decoder against rosbags' serializer, and
reading a bag's positions, velocities and efforts by joint name."""
from __future__ import annotations

import numpy as np
from rosbags.typesys import Stores, get_typestore

from ftc_control.bags.writer import BagWriter
from ftc_control.offline_observation import decode_joint_states, read_bag

STORE = get_typestore(Stores.ROS2_JAZZY)
ARM = [f"panda_joint{i}" for i in range(1, 8)]
FINGERS = ["panda_finger_joint1", "panda_finger_joint2"]


def _rosbags_joint_state(stamp: int, frame: str, names: list[str], pos, vel,
                         eff=()) -> bytes:
    """A JointState serialized by rosbags (an encoder independent of ours)."""
    JS = STORE.types["sensor_msgs/msg/JointState"]
    Header = STORE.types["std_msgs/msg/Header"]
    Time = STORE.types["builtin_interfaces/msg/Time"]
    msg = JS(header=Header(stamp=Time(sec=stamp // 10**9, nanosec=stamp % 10**9),
                           frame_id=frame),
             name=names, position=np.asarray(pos, dtype=np.float64),
             velocity=np.asarray(vel, dtype=np.float64),
             effort=np.asarray(eff, dtype=np.float64))
    return bytes(STORE.serialize_cdr(msg, "sensor_msgs/msg/JointState"))


def _wanted() -> list[str]:
    """The 7 arm joints in an order unlike the messages'."""
    return [ARM[i] for i in (3, 0, 6, 2, 5, 1, 4)]


def test_batch_decoder_on_mixed_layouts():
    """Many layouts (frame ids, name orders, with and without velocity) decode by name."""
    rng = np.random.default_rng(3)
    wanted = _wanted()
    datas, want_q, want_v, want_e, want_t = [], [], [], [], []
    for k in range(200):
        order = ARM + FINGERS if k % 3 else [str(x) for x in rng.permutation(ARM + FINGERS)]
        frame = f"f{k % 12}"                     # 12 layouts of one length > _MAX_TEMPLATES
        vals = {nm: rng.standard_normal() for nm in order}
        vels = {nm: rng.standard_normal() for nm in order}
        effs = {nm: rng.standard_normal() for nm in order}
        has_v = k % 5 != 0
        has_e = k % 7 == 0
        stamp = 1_000_000_000 * k + 123 * k
        datas.append(_rosbags_joint_state(stamp, frame, order, [vals[x] for x in order],
                                          [vels[x] for x in order] if has_v else [],
                                          [effs[x] for x in order] if has_e else []))
        want_q.append([vals[w] for w in wanted])
        want_v.append([vels[w] if has_v else np.nan for w in wanted])
        want_e.append([effs[w] if has_e else np.nan for w in wanted])
        want_t.append(stamp)
    stamp, (q, v) = decode_joint_states(datas, wanted)
    np.testing.assert_array_equal(stamp, want_t)
    np.testing.assert_array_equal(q, want_q)
    np.testing.assert_array_equal(v, want_v)
    stamp, (e,) = decode_joint_states(datas, wanted, ("effort",))
    np.testing.assert_array_equal(e, want_e)


def test_read_bag_gives_efforts_beside_positions(tmp_path):
    """A robot's /joint_states with measured torques: effort comes out by joint name."""
    rng = np.random.default_rng(5)
    order = [str(x) for x in rng.permutation(ARM)]
    n = 50
    q = rng.standard_normal((n, 7))
    e = rng.standard_normal((n, 7))
    stamps = 10**9 + np.arange(n) * 1_000_000
    with BagWriter(tmp_path / "bag") as w:
        w.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        for k in range(n):
            w.write("/joint_states", int(stamps[k]) + 5,
                    _rosbags_joint_state(int(stamps[k]), "", order, q[k], [], e[k]))
    wanted = _wanted()
    col = [order.index(nm) for nm in wanted]
    log = read_bag(tmp_path / "bag", "/joint_states", wanted)
    np.testing.assert_array_equal(log.q, q[:, col])
    np.testing.assert_array_equal(log.effort, e[:, col])
    assert log.v is None and log.tau is None
    np.testing.assert_array_equal(log.stamp_ns, stamps)
    np.testing.assert_allclose(log.t, (stamps - stamps[0]) * 1e-9, rtol=0, atol=0)


def _lockstep_bag(path, n: int, bad_at: int | None = None) -> None:
    """/joint_states and /ftc_controller/torque at the same log times, 1 kHz; many messages on
    one log time at the bag's middle (where a parallel read splits)."""
    rng = np.random.default_rng(5)
    with BagWriter(path) as bag:
        bag.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        bag.add_topic("/ftc_controller/torque", "sensor_msgs/msg/JointState")
        for k in range(n):
            log = 10**9 + (min(k, n // 2) if abs(k - n // 2) < 7 else k) * 10**6
            q = rng.standard_normal(7)
            data = _rosbags_joint_state(k * 10**6, "", ARM, q, 2 * q)
            if k == bad_at:
                data = data[:30]                       # cut: malformed
            bag.write("/joint_states", log, data)
            bag.write("/ftc_controller/torque", log,
                      _rosbags_joint_state(k * 10**6, "", ARM, [], [], 3 * q))


def test_a_large_bag_read_in_two_halves_at_once_is_the_bag_read_in_one(tmp_path, monkeypatch):
    """A forked child reads the second half of the log time: every message once, in order,
    the same arrays as one reader, torques included."""
    import ftc_control.offline_observation.bag_input as BI

    path = tmp_path / "lock"
    _lockstep_bag(path, 3001)
    monkeypatch.setattr(BI, "PARALLEL_ABOVE", 10**9)
    one = read_bag(path, "/joint_states", _wanted(), torque=True)
    monkeypatch.setattr(BI, "PARALLEL_ABOVE", 100)
    seen = []
    two = read_bag(path, "/joint_states", _wanted(), torque=True, progress=seen.append)
    assert one.q.shape == (3001, 7) and one.tau.shape == (3001, 7)
    for f in ("t", "stamp_ns", "log_ns", "q", "v", "tau_t", "tau"):
        a, b = getattr(one, f), getattr(two, f)
        assert a.shape == b.shape and a.tobytes() == b.tobytes(), f
    assert seen[-1] == 1.0 and all(x <= y for x, y in zip(seen, seen[1:]))


def test_a_malformed_message_in_the_second_half_is_named(tmp_path, monkeypatch):
    import pytest

    import ftc_control.offline_observation.bag_input as BI
    from ftc_control.errors import FtcError

    path = tmp_path / "bad"
    _lockstep_bag(path, 2001, bad_at=1900)
    monkeypatch.setattr(BI, "PARALLEL_ABOVE", 100)
    with pytest.raises(FtcError, match="reading the second half of .*topic /joint_states"):
        read_bag(path, "/joint_states", _wanted())
