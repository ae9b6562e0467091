"""velocity_observer as a process: joints picked by name out of a larger JointState; bad input.

One observer process for the module (``model_free``, ``realtime``: a best-effort sensor-data
subscription, header stamps as the time base) and one rclpy peer of the test on the module's own
ROS domain. The peer publishes rclpy ``JointState`` objects (rclpy's serializer, not the
package's encoder) and reads the estimates back through rclpy's deserializer.

The stream is a ramp ``q_i(t) = q0_i + c_i t`` on 7 arm joints with distinct slopes ``c_i``, in
a message of 9 names (2 fingers besides). The model-free observer (super-twisting, implicit step)
recovers ``p̂2_i = c_i`` and ``p̂1_i = q_i`` to round-off in finite time, and stays there as long
as it only sees ramp samples. So once converged, any later output off the ramp shows a message
that was used when it should have been ignored, or joints matched by index instead of by name.
"""
from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Callable, Iterator

import numpy as np
import pytest
import yaml
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from ftc_testing.node_harness import NodeRig, joint_state, module_rig, stamp_of

pytestmark = pytest.mark.slow

ARM = [f"panda_joint{i}" for i in range(1, 8)]
FINGERS = ["panda_finger_joint1", "panda_finger_joint2"]
ALL9 = ARM[:3] + FINGERS[:1] + ARM[3:] + FINGERS[1:]    # fingers among the arm joints
ASKED = ["panda_joint3", "panda_joint1", "panda_joint7", "panda_joint5", "panda_joint2",
         "panda_joint6", "panda_joint4"]
SLOPE = dict(zip(ARM, [0.3, -0.5, 0.7, 1.1, -1.3, 0.2, 0.9]))          # c_i (rad/s)
OFFSET = dict(zip(ARM, [0.1, -0.2, 0.3, -0.4, 0.5, -0.6, 0.7]))        # q0_i (rad)
FINGER_POS = 0.04                                                       # m, constant
T0_NS = 1_000 * 10**9            # stream origin (stamps are never 0: 0 means "use receive time")
PERIOD_NS = 10_000_000           # 100 Hz
MAX_GAP = 0.2                    # s
CONVERGE = 80                    # samples: the ramp is recovered exactly after ~50 (0.5 s)
QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
TOL = 1e-9

PARAMS = f"""\
velocity_observer:
  ros__parameters:
    joints: {ASKED}
    observer_type: model_free
    timing_mode: realtime
    beta1: 0.5
    beta2: 0.0
    accel_bound: {[20.0] * 7}
    max_gap: {MAX_GAP}
"""


def ramp(stamp_ns: int, names: list[str]) -> list[float]:
    """Positions of ``names`` at ``stamp_ns`` on the test's ramp (fingers constant)."""
    t = (stamp_ns - T0_NS) * 1e-9
    return [OFFSET[n] + SLOPE[n] * t if n in SLOPE else FINGER_POS for n in names]


class Rig(NodeRig):
    """The observer process, the test's peer node, and the stream's clock."""

    def __init__(self, domain: int, workdir: Path, params_text: str = PARAMS,
                 names: list[str] = ALL9, prime: bool = True) -> None:
        params = workdir / "observer.yaml"
        params.write_text(params_text)
        self.start_node(domain, workdir, "velocity_observer", ["--params-file", str(params)])
        self.start_peer(domain, "observer_test_peer")
        self.outputs: list[JointState] = []
        self.pub = self.node.create_publisher(JointState, "/joint_states", QOS)
        self.torque_pub = self.node.create_publisher(JointState, "/ftc_controller/torque", QOS)
        self.sub = self.node.create_subscription(
            JointState, "/velocity_observer/joint_states", self.outputs.append, QOS)
        self.k = 0                      # index of the next ramp sample
        ok = self.wait_up(lambda: self.pub.get_subscription_count() > 0
                          and self.sub.get_publisher_count() > 0)
        assert ok and self.proc.poll() is None, f"observer did not come up:\n{self.log()}"
        if not prime:
            return
        # best effort: the very first samples may be lost while matching completes
        first = len(self.outputs)
        deadline = time.monotonic() + 10.0
        while len(self.outputs) == first:
            assert time.monotonic() < deadline, f"no estimate:\n{self.log()}"
            self.send(self.sample(names))
            self.spin_until(lambda: len(self.outputs) > first, 0.2)

    # -- plumbing --------------------------------------------------------------------------
    def send(self, msg: JointState) -> None:
        self.pub.publish(msg)

    def answer(self, stamp_ns: int, after: int, timeout: float = 5.0) -> JointState:
        """The first estimate stamped ``stamp_ns`` among outputs[after:]."""
        def found() -> JointState | None:
            return next((m for m in self.outputs[after:] if stamp_of(m) == stamp_ns), None)
        ok = self.spin_until(lambda: found() is not None, timeout)
        assert ok, f"no estimate for stamp {stamp_ns}:\n{self.log()[-3000:]}"
        return found()

    # -- the stream ------------------------------------------------------------------------
    def stamp(self, k: int | None = None) -> int:
        return T0_NS + (self.k if k is None else k) * PERIOD_NS

    def sample(self, names: list[str] = ALL9) -> JointState:
        """The next ramp sample (advances the stream)."""
        s = self.stamp()
        self.k += 1
        return joint_state(s, names, ramp(s, names))

    def good(self, n: int = 1, names: list[str] = ALL9) -> JointState:
        """Send ``n`` ramp samples one at a time, each answered; the last estimate."""
        out = None
        for _ in range(n):
            before = len(self.outputs)
            msg = self.sample(names)
            self.send(msg)
            out = self.answer(stamp_of(msg), before)
        assert out is not None
        return out


@pytest.fixture(scope="module")
def rig(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Rig]:
    with module_rig(Rig, tmp_path_factory, "velocity_observer") as r:
        yield r


@pytest.fixture(autouse=True)
def nothing_non_finite_goes_out(rig: Rig) -> Iterator[None]:
    start = len(rig.outputs)
    yield
    rig.settle()
    for msg in rig.outputs[start:]:
        values = np.concatenate([msg.position, msg.velocity, msg.effort])
        assert np.all(np.isfinite(values)), f"non-finite estimate published: {msg}"
        assert list(msg.name) == ASKED


def assert_on_ramp(msg: JointState, stamp_ns: int) -> None:
    """The estimate is the converged one: p̂1 = q, p̂2 = c, in the asked order."""
    assert stamp_of(msg) == stamp_ns
    assert list(msg.name) == ASKED
    np.testing.assert_allclose(msg.velocity, [SLOPE[n] for n in ASKED], rtol=0, atol=TOL)
    np.testing.assert_allclose(msg.position, ramp(stamp_ns, ASKED), rtol=0, atol=TOL)


def assert_reset(msg: JointState, stamp_ns: int) -> None:
    """The estimator restarted at this sample: p̂1 = q, p̂2 = 0."""
    assert stamp_of(msg) == stamp_ns
    np.testing.assert_array_equal(msg.position, ramp(stamp_ns, ASKED))
    np.testing.assert_array_equal(msg.velocity, np.zeros(len(ASKED)))


# --------------------------------------------------------------------------- selection


def test_seven_of_nine_joints_in_the_asked_order(rig: Rig) -> None:
    """Issue 6: 9 names (7 arm joints, 2 fingers), the observer asked for the 7 in another
    order: the output carries the 7 asked names in the asked order, values matched by name."""
    rig.good(CONVERGE)
    for _ in range(5):
        s = rig.stamp()
        assert_on_ramp(rig.good(), s)
    # a NaN on a finger (an interface the observer was not asked for) does not matter
    s = rig.stamp()
    rig.k += 1
    before = len(rig.outputs)
    rig.send(joint_state(s, ALL9, [math.nan if n in FINGERS else q
                                   for n, q in zip(ALL9, ramp(s, ALL9))]))
    assert_on_ramp(rig.answer(s, before), s)


def test_names_in_any_order_and_extra_joints_match_by_name(rig: Rig) -> None:
    rig.good(CONVERGE)
    rng = np.random.default_rng(3)
    extra = ["base_wheel_left", "base_wheel_right"]
    for i in range(12):
        names = list(ALL9 + extra if i % 2 else ALL9)
        rng.shuffle(names)
        s = rig.stamp()
        assert_on_ramp(rig.good(names=names), s)


# --------------------------------------------------------------------------- bad input


def _with(names: list[str], **changes: float) -> Callable[[int], JointState]:
    """A sample at a stamp with some positions replaced."""
    def build(s: int) -> JointState:
        q = [changes.get(n, v) for n, v in zip(names, ramp(s, names))]
        return joint_state(s, names, q)
    return build


def _wrong_length(s: int) -> JointState:
    return joint_state(s, ALL9, ramp(s, ALL9)[:-1])


def _no_positions(s: int) -> JointState:
    return joint_state(s, ALL9, [], velocity=[0.0] * len(ALL9))


# (case, message builder, stamped like the last good sample?, text the warning must contain)
BAD_INPUT = [
    ("nan_and_inf_position", _with(ALL9, panda_joint2=math.nan, panda_joint5=math.inf), False,
     "non-finite position"),
    ("wrong_length", _wrong_length, False, "JointState.position has 8 values for 9 names"),
    ("missing_joint", _with([n for n in ALL9 if n != "panda_joint4"]), 1,
     "lacks joints ['panda_joint4']"),
    ("duplicate_name", _with([n if n != FINGERS[0] else "panda_joint2" for n in ALL9]), 1,
     "duplicate joint names ['panda_joint2']"),
    ("no_positions", _no_positions, False, "no positions"),
    ("same_stamp_other_values", _with(ALL9, panda_joint1=0.5, panda_joint6=-0.5), True,
     "same stamp, different values"),
]


@pytest.mark.parametrize("build, same_stamp, text", [c[1:] for c in BAD_INPUT],
                         ids=[c[0] for c in BAD_INPUT])
def test_bad_input_is_ignored_with_a_warning(rig: Rig, build: Callable[[int], JointState],
                                             same_stamp: bool, text: str) -> None:
    """Each kind of bad /joint_states message: a warning that names the problem, no estimate
    for it, the estimator not disturbed (the next good sample is still on the ramp)."""
    rig.good(CONVERGE)
    rig.fresh_warning(text)
    mark = rig.mark()
    if same_stamp:
        bad_stamp = rig.stamp(rig.k - 1)            # the last good sample's stamp
    else:
        bad_stamp = rig.stamp()
        rig.k += 1
    answers_before = sum(stamp_of(m) == bad_stamp for m in rig.outputs)
    rig.send(build(bad_stamp))
    line = rig.wait_log(text, mark)
    assert "WARN" in line, line
    s = rig.stamp()
    assert_on_ramp(rig.good(), s)                   # still running, and undisturbed
    assert sum(stamp_of(m) == bad_stamp for m in rig.outputs) == answers_before


def test_exact_duplicate_gets_no_estimate(rig: Rig) -> None:
    """A repeated message (same stamp, same positions) is no new information: in realtime it
    gets no estimate (nothing is invented: one estimate per sample with news), a warning,
    and no step. (In lockstep the plant's re-sent samples are answered: see
    test_lockstep_repeat_is_answered_before_its_torque.)"""
    rig.good(CONVERGE)
    rig.fresh_warning("duplicate sample")
    s = rig.stamp(rig.k - 1)
    answers = sum(stamp_of(m) == s for m in rig.outputs)
    mark = rig.mark()
    rig.send(joint_state(s, ALL9, ramp(s, ALL9)))
    assert "WARN" in rig.wait_log("duplicate sample", mark)
    s2 = rig.stamp()
    assert_on_ramp(rig.good(), s2)
    assert sum(stamp_of(m) == s for m in rig.outputs) == answers


# --------------------------------------------------------------------------- resets


def test_gap_longer_than_max_gap_resets_with_a_warning(rig: Rig) -> None:
    rig.good(CONVERGE)
    rig.k += int(MAX_GAP * 1e9 / PERIOD_NS) + 5     # a dropout of 0.25 s > max_gap
    mark = rig.mark()
    s = rig.stamp()
    assert_reset(rig.good(), s)
    assert "WARN" in rig.wait_log("gap longer than max_gap", mark)
    rig.good(CONVERGE)
    s = rig.stamp()
    assert_on_ramp(rig.good(), s)


@pytest.mark.parametrize("back", ["bag_loop", "out_of_order"])
def test_time_going_backwards_resets_with_a_warning(rig: Rig, back: str) -> None:
    """A bag that loops (or a simulator reset) jumps back to the start; a sample out of order
    lands between two earlier ones. Either way: reset at that sample, a warning, and the
    estimate converges again from there."""
    rig.good(CONVERGE)
    rig.fresh_warning("backwards")
    last = rig.stamp(rig.k - 1)
    s = T0_NS if back == "bag_loop" else last - 3 * PERIOD_NS // 2
    mark, before = rig.mark(), len(rig.outputs)
    rig.send(joint_state(s, ALL9, ramp(s, ALL9)))
    assert_reset(rig.answer(s, before), s)
    line = rig.wait_log("stamp jumped backwards", mark)
    assert "WARN" in line and "reset" in line, line
    if back == "bag_loop":
        rig.k = 1                                    # the loop starts over
    rig.good(CONVERGE)
    s = rig.stamp()
    assert_on_ramp(rig.good(), s)


def test_a_repeated_problem_is_warned_once_per_throttle_period(rig: Rig) -> None:
    """Ten bad messages of one kind in a row: one warning, all ignored."""
    text = "duplicate joint names ['panda_joint2']"
    build = dict((c[0], c[1]) for c in BAD_INPUT)["duplicate_name"]
    rig.good(CONVERGE)
    rig.fresh_warning(text)
    mark = rig.mark()
    for _ in range(10):
        rig.send(build(rig.stamp()))
        rig.k += 1
    s = rig.stamp()
    assert_on_ramp(rig.good(), s)
    rig.wait_log(text, mark)
    assert sum(text in line for line in rig.log(mark).splitlines()) == 1, rig.log(mark)


def test_model_based_observer_ignores_bad_torque_with_a_warning(ros_domain: int,
                                                               tmp_path: Path) -> None:
    """Observer (27) with its nominal model reads the torque command: a torque for joints it
    does not know, or with non-finite efforts, is ignored with a warning; it keeps answering."""
    joints = ["joint1", "joint2"]
    params = ("velocity_observer:\n  ros__parameters:\n    observer_type: finite_time\n"
              "    timing_mode: realtime\n")
    obs = Rig(ros_domain, tmp_path, params, names=joints)
    code = None
    try:
        assert obs.spin_until(lambda: obs.torque_pub.get_subscription_count() > 0, 10.0)
        obs.good(10, names=joints)
        cases = [(["elbow", "wrist"], [1.0, 2.0], "lacks joints ['joint1', 'joint2']"),
                 (joints, [math.nan, math.inf], "without finite efforts")]
        for names, effort, text in cases:
            mark = obs.mark()
            msg = JointState()
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(obs.stamp(obs.k - 1), 10**9)
            msg.name, msg.effort = names, effort
            obs.torque_pub.publish(msg)
            line = obs.wait_log(text, mark)
            assert "WARN" in line and "ignoring torque message" in line, line
            obs.good(5, names=joints)
        obs.settle()
        assert "not finite" not in obs.log()        # no NaN reached U or the estimate
        for out in obs.outputs:
            assert list(out.name) == joints
            assert np.all(np.isfinite(np.concatenate([out.position, out.velocity])))
    finally:
        code = obs.close()
    assert code == 0, obs.log()


LOCKSTEP_27 = ("velocity_observer:\n  ros__parameters:\n    observer_type: finite_time\n"
               "    timing_mode: lockstep\n")
JOINTS2 = ["joint1", "joint2"]


def _lockstep_rig_waiting_for_a_torque(domain: int, workdir: Path) -> tuple[Rig, int]:
    """A lockstep (27) observer that has processed sample k and waits for its torque."""
    obs = Rig(domain, workdir, LOCKSTEP_27, names=JOINTS2)
    assert obs.spin_until(lambda: obs.torque_pub.get_subscription_count() > 0, 10.0)
    done = (max(stamp_of(m) for m in obs.outputs) - T0_NS) // PERIOD_NS
    for j in range(done, obs.k - 1):        # the rig's other samples wait for their torques
        before = len(obs.outputs)
        obs.torque_pub.publish(_torque(obs, j))
        obs.answer(obs.stamp(j + 1), before)
    return obs, obs.k - 1


def _torque(obs: Rig, k: int) -> JointState:
    return joint_state(obs.stamp(k), JOINTS2, [], effort=[0.3 + 0.01 * k, -0.2])


def test_lockstep_repeat_is_answered_before_its_torque(ros_domain: int, tmp_path: Path) -> None:
    """Lockstep, observer (27): the plant sends a sample again when its torque did not come.
    The observer has processed that sample and waits for its torque before the next one; the
    repeat must be answered at once with the same estimate, not queued behind that torque
    (which would stall the loop for good), and must not disturb what follows."""
    obs, k = _lockstep_rig_waiting_for_a_torque(ros_domain, tmp_path)
    code = None
    try:
        obs.torque_pub.publish(_torque(obs, k))
        first = obs.good(1, names=JOINTS2)    # sample k + 1, processed; its torque not sent yet
        k = obs.k - 1
        mark = obs.mark()
        before = len(obs.outputs)
        obs.send(joint_state(obs.stamp(k), JOINTS2, ramp(obs.stamp(k), JOINTS2)))
        repeat = obs.answer(obs.stamp(k), before, timeout=2.0)
        assert list(repeat.position) == list(first.position)
        assert list(repeat.velocity) == list(first.velocity)
        obs.torque_pub.publish(_torque(obs, k))
        nxt = obs.good(1, names=JOINTS2)      # sample k + 1 goes on as usual
        assert stamp_of(nxt) == obs.stamp(k + 1)
        assert np.all(np.isfinite(np.concatenate([nxt.position, nxt.velocity])))
        log = obs.log(mark)
        assert "reset" not in log and "duplicate" not in log and "did not come" not in log, log
    finally:
        code = obs.close()
    assert code == 0, obs.log()


def test_lockstep_torque_before_the_first_sample_is_kept(ros_domain: int, tmp_path: Path
                                                         ) -> None:
    """The torque answering sample 0 can reach the observer before sample 0 itself (another
    publisher): it is kept for that sample, and sample 1 is estimated with U from it, as the
    core observer computes it."""
    from ftc_control.core.observers.model_based import VelocityObserver, commanded_acceleration
    from ftc_control.core.simulation.scenario import build_node_objects, validate_node
    from ftc_control.core.spec import flatten

    obs = Rig(ros_domain, tmp_path, LOCKSTEP_27, names=JOINTS2, prime=False)
    code = None
    try:
        assert obs.spin_until(lambda: obs.torque_pub.get_subscription_count() > 0, 10.0)
        obs.spin_until(lambda: False, 0.5)           # both ends matched
        tau0 = [2.0, -1.0]
        obs.torque_pub.publish(joint_state(obs.stamp(0), JOINTS2, [], effort=tau0))
        obs.spin_until(lambda: False, 0.3)
        assert not obs.outputs
        first = obs.good(1, names=JOINTS2)
        second = obs.good(1, names=JOINTS2)      # stalls for good if tau0 was dropped
        p = validate_node("velocity_observer", flatten(yaml.safe_load(LOCKSTEP_27)[
            "velocity_observer"]["ros__parameters"]) | {"joints": JOINTS2})
        objs = build_node_objects("velocity_observer", p)
        core = VelocityObserver(objs["observer"])
        t0, t1 = obs.stamp(0) * 1e-9, obs.stamp(1) * 1e-9
        q0, q1 = (np.array(ramp(s, JOINTS2)) for s in (obs.stamp(0), obs.stamp(1)))
        st = core.init(t0, q0)
        np.testing.assert_array_equal(first.velocity, st.p2)
        held_zero = core.step(st, t1, q1)
        st = core.with_input(st, commanded_acceleration(objs["nominal"], st.q, st.p2,
                                                        np.array(tau0)))
        st = core.step(st, t1, q1)
        np.testing.assert_allclose(second.velocity, st.p2, rtol=0, atol=1e-12)
        np.testing.assert_allclose(second.position, st.p1, rtol=0, atol=1e-12)
        assert np.abs(held_zero.p2 - st.p2).max() > 1e-6    # the torque made a difference
    finally:
        code = obs.close()
    assert code == 0, obs.log()


@pytest.mark.parametrize("how", ["later_torque", "repeat"])
def test_lockstep_lost_torque_holds_u_and_goes_on(ros_domain: int, tmp_path: Path,
                                                  how: str) -> None:
    """A torque sent before the controller matched the observer never comes. The observer
    learns it from a torque for a later sample (the controller answers in order), or, on the
    loop, from the plant sending the waiting sample two more times; it warns, holds U, goes on
    (without this it waited for good: a stalled demo, a deadlocked loop)."""
    obs, k = _lockstep_rig_waiting_for_a_torque(ros_domain, tmp_path)
    code = None
    try:
        mark = obs.mark()
        before = len(obs.outputs)
        nxt = obs.sample(JOINTS2)                         # sample k + 1 waits for torque k
        obs.send(nxt)
        obs.spin_until(lambda: False, 0.3)
        assert not any(stamp_of(m) == obs.stamp(k + 1) for m in obs.outputs[before:])
        if how == "later_torque":
            obs.torque_pub.publish(_torque(obs, k + 1))   # torque k was lost
        else:
            obs.send(nxt)                                 # the plant re-sent sample k + 1:
            obs.spin_until(lambda: False, 0.3)            # torque k may still be on its way
            assert not any(stamp_of(m) == obs.stamp(k + 1) for m in obs.outputs[before:])
            obs.send(nxt)                                 # and again: it is lost
        out = obs.answer(obs.stamp(k + 1), before)
        assert np.all(np.isfinite(np.concatenate([out.position, out.velocity])))
        line = obs.wait_log("did not come", mark)
        assert "WARN" in line and f"t = {obs.stamp(k) * 1e-9:.9g} s" in line, line
        if how == "repeat":
            obs.torque_pub.publish(_torque(obs, k + 1))
        obs.good(1, names=JOINTS2)                        # and the loop goes on
        obs.torque_pub.publish(_torque(obs, k + 2))
        obs.good(1, names=JOINTS2)
        assert sum(stamp_of(m) == obs.stamp(k + 1) for m in obs.outputs[before:]) == 1
    finally:
        code = obs.close()
    assert code == 0, obs.log()


EFFORT_27 = ("velocity_observer:\n  ros__parameters:\n    observer_type: finite_time\n"
             "    timing_mode: realtime\n    torque_source: effort\n")


def test_torques_from_the_effort_field(ros_domain: int, tmp_path: Path) -> None:
    """torque_source effort (a robot that publishes measured joint torques): each sample's
    effort gives U for the next interval, exactly as the core observer computes it; a sample
    without efforts holds the last U, said once. No torque topic is subscribed."""
    from ftc_control.core.observers.model_based import VelocityObserver, commanded_acceleration
    from ftc_control.core.simulation.scenario import build_node_objects, validate_node
    from ftc_control.core.spec import flatten

    obs = Rig(ros_domain, tmp_path, EFFORT_27, names=JOINTS2, prime=False)
    code = None
    try:
        assert obs.torque_pub.get_subscription_count() == 0
        efforts = [[0.5 + 0.1 * k, -0.3 + 0.05 * k] for k in range(12)]
        efforts[6] = []                                       # a sample without torques
        sent, outs = [], []
        for k, eff in enumerate(efforts):
            s = obs.stamp(k)
            msg = joint_state(s, JOINTS2, ramp(s, JOINTS2), effort=eff)
            before = len(obs.outputs)
            deadline = time.monotonic() + 10.0
            while True:   # best effort: the first sample may be lost while matching
                obs.send(msg)
                if obs.spin_until(lambda: any(stamp_of(m) == s for m in obs.outputs[before:]),
                                  0.3):
                    break
                assert k == 0 and time.monotonic() < deadline, obs.log()
            outs.append(obs.answer(s, before))
            sent.append((s, ramp(s, JOINTS2), eff))
        line = obs.wait_log("has no finite effort", 0)
        assert "WARN" in line and line.count("held") + line.count("hold") >= 1, line
        p = validate_node("velocity_observer", flatten(yaml.safe_load(EFFORT_27)[
            "velocity_observer"]["ros__parameters"]) | {"joints": JOINTS2})
        objs = build_node_objects("velocity_observer", p)
        core = VelocityObserver(objs["observer"])
        st = None
        for (s, q, eff), out in zip(sent, outs):
            q = np.array(q)
            st = core.init(s * 1e-9, q) if st is None else core.step(st, s * 1e-9, q)
            np.testing.assert_allclose(out.velocity, st.p2, rtol=0, atol=1e-12)
            if eff:
                st = core.with_input(st, commanded_acceleration(objs["nominal"], st.q, st.p2,
                                                                np.array(eff)))
        assert np.abs(outs[-1].velocity).max() > 1e-3      # the torques made a difference
    finally:
        code = obs.close()
    assert code == 0, obs.log()
    assert obs.log().count("has no finite effort") == 1


# --------------------------------------------------------------------------- issue 14

KALMAN_7 = f"""\
velocity_observer:
  ros__parameters:
    joints: {ASKED}
    observer_type: kalman
    timing_mode: realtime
    repeated_samples: skip
    stats_period: 0.5
    kalman:
      process_noise: {[1.0] * 7}
      measurement_noise: [{', '.join(['1.0e-6'] * 7)}]
"""


def test_kalman_node_follows_the_ramp_skips_host_repeats_and_reports_per_joint(
        ros_domain: int, tmp_path: Path) -> None:
    """observer_type kalman, no model input: on the ramp the velocity goes to the slopes (a
    constant-acceleration filter is exact on a ramp once its start has died out); with
    repeated_samples: skip a row written again (same positions, a new stamp) gets no
    estimate (auto would answer it here: these stamps are an exact clock, the joints could
    be standing still); what was skipped is logged per joint, periodically and at
    shutdown."""
    obs = Rig(ros_domain, tmp_path, KALMAN_7, prime=True)
    code = None
    try:
        assert obs.torque_pub.get_subscription_count() == 0     # no model input
        out = obs.good(150)
        want = [SLOPE[n] for n in ASKED]
        np.testing.assert_allclose(out.velocity, want, atol=1e-3)
        last = obs.stamp(obs.k - 1)
        again = joint_state(last + PERIOD_NS // 3, ALL9, ramp(last, ALL9))  # a repeated row
        before = len(obs.outputs)
        obs.send(again)
        obs.good(5)
        assert not any(stamp_of(m) == last + PERIOD_NS // 3 for m in obs.outputs[before:])
        line = obs.wait_log("repeated positions 1", 0, timeout=5.0)
        assert "skipped 1" in line or "repeated positions 1" in line
        for name in ASKED:
            obs.wait_log(f"velocity_observer:   {name}", 0)
    finally:
        code = obs.close()
    assert code == 0, obs.log()
    final = obs.log()
    assert final.count("time base:") >= 2, final       # periodic and at shutdown


def test_a_30_hz_stream_runs_without_a_reset_on_the_defaults(ros_domain: int,
                                                             tmp_path: Path) -> None:
    """Republished joint_states at 30 Hz (jittered stamps) with nothing but the joints set:
    every sample answered, no reset (max_gap follows the stream's period: 1.7 s here)."""
    params = ("velocity_observer:\n  ros__parameters:\n    observer_type: model_free\n"
              "    timing_mode: realtime\n"
              f"    joints: {ASKED}\n    accel_bound: {[20.0] * 7}\n")
    obs = Rig(ros_domain, tmp_path, params, prime=False)
    code = None
    rng = np.random.default_rng(4)
    try:
        period = 1_000_000_000 // 30
        answered = 0
        for k in range(45):
            s = T0_NS + k * period + int(rng.integers(-3_000_000, 3_000_000))
            msg = joint_state(s, ALL9, ramp(s, ALL9))
            before = len(obs.outputs)
            deadline = time.monotonic() + 10.0
            while True:
                obs.send(msg)
                if obs.spin_until(lambda: any(stamp_of(m) == s for m in obs.outputs[before:]),
                                  0.3):
                    answered += 1
                    break
                assert k == 0 and time.monotonic() < deadline, obs.log()
        assert answered == 45
        assert "reset" not in obs.log() and "gap longer" not in obs.log(), obs.log()
    finally:
        code = obs.close()
    assert code == 0, obs.log()
