"""plant_simulator as a process: the torque input (by name, bad messages) and command_timeout.

Lockstep (module process): the plant (holding its first sample until the test's peer has
subscribed, ``wait_for_nodes``) publishes sample k and steps only when a torque stamped k
arrives, so every torque message the test sends either moves the plant exactly one step or is
ignored. The test keeps its own :class:`ftc_control.core.simulation.closed_loop.Plant` beside it and checks
each ground-truth sample against it: a bad torque that was used, or efforts matched by index
instead of by name, would show as a wrong step.

Realtime (own process): a command older than ``command_timeout`` makes the plant apply zero
torque and warn; /plant/ground_truth reports the torque actually applied.
"""
from __future__ import annotations

import math
import signal
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np
import pytest
import yaml
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from ftc_control.core.simulation.scenario import validate_node
from ftc_control.core.simulation.closed_loop import Plant, PlantState
from ftc_control.core.spec import flatten
from ftc_testing.node_harness import THROTTLE_S, NodeRig, joint_state, module_rig, stamp_of

pytestmark = pytest.mark.slow

JOINTS = ["joint1", "joint2"]
PEER = "plant_test_peer"
QOS = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE)
NEWEST = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
TOL = 1e-12


def params(**changes: Any) -> dict[str, Any]:
    return {"/**": {"ros__parameters": {"joints": JOINTS}},
            "plant_simulator": {"ros__parameters": {
                "publish_effort": True, "wait_for_nodes": [PEER], **changes}}}


def core_plant(doc: dict[str, Any]) -> Plant:
    flat = flatten(doc["/**"]["ros__parameters"])
    flat.update(flatten(doc["plant_simulator"]["ros__parameters"]))
    return Plant.from_params(validate_node("plant_simulator", flat))


def torque(stamp_ns: int, names: list[str], effort: list[float]) -> JointState:
    return joint_state(stamp_ns, names, [], effort=effort)


class Rig(NodeRig):
    """A plant process and the test's peer (torque publisher, state recorders)."""

    spin_step = 0.005
    spin_while_waiting = True       # the peer answers measurements (realtime) while it waits

    def __init__(self, domain: int, workdir: Path, doc: dict[str, Any],
                 on_measurement: Callable[[JointState], None] | None = None) -> None:
        path = workdir / "plant.yaml"
        path.write_text(yaml.safe_dump(doc))
        self.start_peer(domain, PEER)
        self.truth: list[JointState] = []
        self.measured: list[JointState] = []
        self.pub = self.node.create_publisher(JointState, "/ftc_controller/torque", QOS)
        self.node.create_subscription(JointState, "/plant/ground_truth", self.truth.append, QOS)
        self.node.create_subscription(JointState, "/joint_states", self.measured.append, QOS)
        self.node.create_subscription(Clock, "/clock", lambda _: None, QOS)
        if on_measurement is not None:
            self.node.create_subscription(JointState, "/joint_states", on_measurement, NEWEST)
        self.start_node(domain, workdir, "plant_simulator", ["--params-file", str(path)])

    def newest(self) -> int:
        return max(stamp_of(m) for m in self.truth)


def assert_all_finite(rig: Rig) -> None:
    for msg in rig.truth + rig.measured:
        values = np.concatenate([msg.position, msg.velocity, msg.effort])
        assert np.all(np.isfinite(values)), f"non-finite state published: {msg}"


# --------------------------------------------------------------------------- lockstep

LOCKSTEP = params()


class Lockstep:
    """The lockstep plant and the test's copy of its state."""

    def __init__(self, rig: Rig) -> None:
        self.rig = rig
        self.plant = core_plant(LOCKSTEP)
        self.state: PlantState = self.plant.init()
        ok = rig.wait_up(lambda: bool(rig.truth))   # sample 0 is re-sent until answered
        assert ok, f"no sample 0 from the plant:\n{rig.log()}"

    def step(self, names: list[str], effort: list[float], tau: list[float]) -> JointState:
        """Answer the current sample with (names, effort); the plant's next ground truth,
        checked against the core plant stepped with ``tau`` (the efforts in JOINTS order)."""
        k, s = self.state.k, self.state.stamp_ns
        assert self.rig.newest() == s
        self.rig.pub.publish(torque(s, names, effort))
        self.state = self.plant.step(self.state, np.asarray(tau, float))
        nxt = self.state.stamp_ns
        ok = self.rig.spin_until(lambda: any(stamp_of(m) == nxt for m in self.rig.truth)
                                 and any(stamp_of(m) == nxt for m in self.rig.measured), 5.0)
        assert ok, f"the plant did not step from sample {k}:\n{self.rig.log()[-2000:]}"
        gt = next(m for m in self.rig.truth if stamp_of(m) == nxt)
        assert list(gt.name) == JOINTS
        np.testing.assert_array_equal(gt.effort, tau)
        np.testing.assert_allclose(gt.position, self.state.q, rtol=0, atol=TOL)
        np.testing.assert_allclose(gt.velocity, self.state.v, rtol=0, atol=TOL)
        js = next(m for m in self.rig.measured if stamp_of(m) == nxt)
        np.testing.assert_array_equal(js.position, gt.position)       # no sensor model here
        np.testing.assert_array_equal(js.effort, tau)                 # publish_effort: true
        return gt


@pytest.fixture(scope="module")
def lockstep(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Lockstep]:
    with module_rig(lambda domain, work: Rig(domain, work, LOCKSTEP), tmp_path_factory,
                    "plant_lockstep") as rig:
        yield Lockstep(rig)
        assert_all_finite(rig)


def test_torque_is_applied_by_joint_name(lockstep: Lockstep) -> None:
    lockstep.step(JOINTS, [0.5, -0.25], [0.5, -0.25])
    lockstep.step(["joint2", "joint1"], [0.3, -0.6], [-0.6, 0.3])            # reordered
    lockstep.step(["gripper", "joint2", "wheel", "joint1"], [9.0, 0.1, 8.0, 0.2],
                  [0.2, 0.1])                                                  # extra joints


BAD_TORQUE = [
    ("unknown_joints", ["elbow", "wrist"], [1.0, 2.0], "lacks joints ['joint1', 'joint2']"),
    ("nan_and_inf", JOINTS, [math.nan, math.inf], "without finite efforts"),
    ("wrong_length", JOINTS, [1.0], "JointState.effort has 1 values for 2 names"),
    ("duplicate_name", ["joint1", "joint1", "joint2"], [1.0, 1.0, 2.0],
     "duplicate joint names ['joint1']"),
]


@pytest.mark.parametrize("names, effort, text", [c[1:] for c in BAD_TORQUE],
                         ids=[c[0] for c in BAD_TORQUE])
def test_bad_torque_is_ignored_with_a_warning(lockstep: Lockstep, names: list[str],
                                              effort: list[float], text: str) -> None:
    """The bad torque answers the current sample but must not move the plant: the good one
    sent after it does (if the bad one had been used, the good one would come too late)."""
    rig = lockstep.rig
    rig.fresh_warning(text.split(" [")[0])
    mark = rig.mark()
    rig.pub.publish(torque(lockstep.state.stamp_ns, names, effort))
    line = rig.wait_log(text, mark)
    assert "WARN" in line and "ignoring torque" in line, line
    lockstep.step(JOINTS, [0.1, 0.2], [0.1, 0.2])


def test_torque_for_a_sample_not_published_yet_is_ignored(lockstep: Lockstep) -> None:
    rig = lockstep.rig
    mark = rig.mark()
    rig.pub.publish(torque(lockstep.state.stamp_ns + 10**9, JOINTS, [5.0, 5.0]))
    assert "WARN" in rig.wait_log("answers no sample published yet", mark)
    lockstep.step(JOINTS, [0.1, -0.2], [0.1, -0.2])


def test_unanswered_sample_is_sent_again(lockstep: Lockstep) -> None:
    """The watchdog: a sample without an answer for RESEND_PERIOD goes out again on
    /joint_states, unchanged (the controller takes it best effort, so a message can be lost);
    nothing else is re-published, and answering it steps the plant as usual."""
    from ftc_control.nodes.plant_simulator import RESEND_PERIOD
    rig = lockstep.rig
    lockstep.step(JOINTS, [0.1, 0.1], [0.1, 0.1])   # past sample 0 (re-sent whole until answered)
    s = lockstep.state.stamp_ns
    mark = rig.mark()
    rig.spin_until(lambda: False, 4 * RESEND_PERIOD + 0.2)   # re-sends come 0.2-0.4 s apart
    copies = [m for m in rig.measured if stamp_of(m) == s]
    assert len(copies) >= 3, len(copies)                 # the original and >= 2 re-sends
    assert all(list(m.position) == list(copies[0].position) for m in copies)
    assert sum(stamp_of(m) == s for m in rig.truth) == 1  # ground truth once
    line = rig.wait_log("sent it again", mark)
    assert "WARN" in line and f"t = {s * 1e-9:.9g} s" in line, line
    lockstep.step(JOINTS, [0.2, -0.1], [0.2, -0.1])


# --------------------------------------------------------------------------- realtime

RATE_HZ = 200.0
TIMEOUT = 0.1


@pytest.mark.wallclock
@pytest.mark.parametrize("behavior", ["zero", "hold", "damp"])
def test_realtime_command_timeout_applies_the_safe_stop(ros_domain: int, tmp_path: Path,
                                                        behavior: str) -> None:
    """A controller that answers for a while, then stops: the plant holds the last torque for
    command_timeout, then applies (and reports once) its timeout_behavior: zero torque, or the
    hold / damp torque of the core's safe_stop_torque at each period's state. A torque stamped
    for a sample not published yet is ignored; answers to the current samples are taken again."""
    from ftc_control.core.simulation.closed_loop import safe_stop_torque
    answer: dict[str, Any] = {"effort": None, "last": None}
    rig: Rig

    def on_measurement(msg: JointState) -> None:
        if answer["effort"] is not None:
            rig.pub.publish(torque(stamp_of(msg), JOINTS, answer["effort"]))
            answer["last"] = stamp_of(msg)

    doc = params(timing_mode="realtime", rate_hz=RATE_HZ, command_timeout=TIMEOUT,
                 timeout_behavior=behavior)
    rig = Rig(ros_domain, tmp_path, doc, on_measurement)
    period = int(round(1e9 / RATE_HZ))
    text = {"zero": "applying zero torque", "hold": "holding the position",
            "damp": "braking to rest"}[behavior]
    try:
        tau0 = [1.5, -0.7]
        answer["effort"] = tau0
        assert rig.spin_until(lambda: len(rig.truth) > 80, 30.0), rig.log()
        # a warning before the outage (the peer slower than command_timeout while starting)
        # would hold the one under test back: answer until the throttle has let go of it
        if "no torque command" in rig.log():
            rig.spin_until(lambda: False, THROTTLE_S)
        answer["effort"] = None
        s_last = answer["last"]
        mark = rig.mark()
        assert rig.spin_until(lambda: rig.newest() > s_last + 3 * TIMEOUT * 1e9, 10.0)
        line = rig.wait_log("no torque command for", mark)
        assert "WARN" in line and text in line, line
        eff = {stamp_of(m): list(m.effort) for m in rig.truth}
        held = [s for s in eff if s_last + period < s <= s_last + TIMEOUT * 1e9 - period]
        stop = [s for s in eff if s > s_last + TIMEOUT * 1e9 + 2 * period]
        assert len(held) >= 10 and len(stop) >= 20, (len(held), len(stop))
        assert all(eff[s] == tau0 for s in held), [eff[s] for s in held]   # zero-order hold
        # each stopped period applies the core's safe-stop torque at the state it began with
        by_stamp = {stamp_of(m): m for m in rig.truth}
        stamps = sorted(by_stamp)
        first = next(s for s in stamps if s > s_last and list(by_stamp[s].effort) != tau0)
        begin = stamps[stamps.index(first) - 1]
        hold_q = np.array(by_stamp[begin].position)
        plant = core_plant(doc)
        for s in stop:
            prev = by_stamp[stamps[stamps.index(s) - 1]]
            want = safe_stop_torque(plant.arm, np.array(prev.position), np.array(prev.velocity),
                                    hold_q, behavior, 20.0)
            np.testing.assert_allclose(eff[s], want, rtol=0, atol=1e-9)
        assert rig.log(mark).count("no torque command for") == 1    # once per outage

        mark = rig.mark()
        future = rig.newest() + 10**9
        n = len(rig.truth)
        rig.pub.publish(torque(future, JOINTS, [5.0, 5.0]))
        assert rig.spin_until(lambda: len(rig.truth) > n + 40, 5.0)
        assert all(list(m.effort) != [5.0, 5.0] for m in rig.truth[n:]), rig.truth[-1]
        assert "WARN" in rig.wait_log("answers no sample published yet", mark)

        tau1 = [-1.0, 1.0]
        answer["effort"] = tau1                        # the controller is back
        # the plant takes the answers again once they are fresher than command_timeout; on a
        # slow machine this process may answer from a backlog first (seen in CI: still
        # holding 40 periods on), so wait for the torque itself, not for a number of periods
        assert rig.spin_until(lambda: any(list(m.effort) == tau1 for m in rig.truth), 20.0), \
            (rig.truth[-1], rig.log(mark)[-2000:])
        assert "commands are back after" in rig.wait_log("commands are back after", mark)
        answer["effort"] = None
        assert_all_finite(rig)
        rig.proc.send_signal(signal.SIGINT)
        assert rig.proc.wait(timeout=2.0) == 0
        assert "loop latency p50" in rig.log()
    finally:
        rig.close()


@pytest.mark.wallclock
@pytest.mark.parametrize("wait", [True, False])
def test_realtime_clock_starts_at_the_first_answer(ros_domain: int, tmp_path: Path,
                                                   wait: bool) -> None:
    """wait_for_controller: sample 0 is re-sent (unchanged) until a torque answers it; the
    clock then runs, and period 0 runs under that answer. Without it the clock runs at once,
    with zero torque."""
    answer: dict[str, Any] = {"on": False}
    rig: Rig

    def on_measurement(msg: JointState) -> None:
        if answer["on"]:
            rig.pub.publish(torque(stamp_of(msg), JOINTS, [0.5, -0.25]))

    doc = params(timing_mode="realtime", rate_hz=RATE_HZ, command_timeout=TIMEOUT,
                 wait_for_controller=wait, timeout_behavior="zero")   # no command yet: zero
    rig = Rig(ros_domain, tmp_path, doc, on_measurement)
    try:
        assert rig.spin_until(lambda: len(rig.truth) > 0, 30.0), rig.log()
        rig.spin_until(lambda: False, 1.0)
        stamps = {stamp_of(m) for m in rig.truth}
        if wait:
            assert stamps == {0} and len(rig.truth) >= 4, (sorted(stamps)[:5], len(rig.truth))
            answer["on"] = True
            assert rig.spin_until(lambda: len({stamp_of(m) for m in rig.truth}) > 50, 10.0)
            first = sorted(rig.truth, key=stamp_of)
            after0 = [m for m in first if stamp_of(m) > 0]
            assert list(after0[0].effort) == [0.5, -0.25], after0[0]   # period 0: the answer
        else:
            assert len(stamps) > 150, len(stamps)    # 200 Hz
            assert all(list(m.effort) == [0.0, 0.0] for m in rig.truth)
        assert_all_finite(rig)
        rig.proc.send_signal(signal.SIGINT)
        assert rig.proc.wait(timeout=2.0) == 0
    finally:
        rig.close()


class MeasurementOnlyRig(NodeRig):
    """A peer that subscribes to /joint_states only (an observer, not a recorder)."""

    def __init__(self, domain: int, workdir: Path, doc: dict[str, Any]) -> None:
        path = workdir / "plant.yaml"
        path.write_text(yaml.safe_dump(doc))
        self.start_peer(domain, PEER)
        self.measured: list[JointState] = []
        self.pub = self.node.create_publisher(JointState, "/ftc_controller/torque", QOS)
        self.node.create_subscription(JointState, "/joint_states", self.measured.append, QOS)
        self.start_node(domain, workdir, "plant_simulator", ["--params-file", str(path)])


@pytest.mark.parametrize("entries, starts", [([PEER], False), ([f"{PEER}@joint_states"], True),
                                             ([f"{PEER}@joint_states", f"{PEER}@clock"], False)])
def test_wait_for_nodes_names_the_topics_to_wait_for(ros_domain: int, tmp_path: Path,
                                                     entries: list[str], starts: bool) -> None:
    """``NAME`` waits for NAME on every topic of the plant, ``NAME@TOPIC`` on that one only:
    a peer listening to /joint_states alone releases the first sample only in the second
    form."""
    rig = MeasurementOnlyRig(ros_domain, tmp_path, params(wait_for_nodes=entries))
    try:
        if starts:
            assert rig.wait_up(lambda: bool(rig.measured)), rig.log()
            assert stamp_of(rig.measured[0]) == 0
        else:
            # the plant says it waits (after its start-up), and sends nothing meanwhile
            assert rig.wait_up(lambda: "waiting for" in rig.log()), rig.log()
            rig.spin_until(lambda: bool(rig.measured), 1.0)
            assert not rig.measured, rig.log()
        rig.proc.send_signal(signal.SIGTERM)
        assert rig.proc.wait(timeout=60.0) == 0    # promptly: test_node_signals (timed)
    finally:
        rig.close()
