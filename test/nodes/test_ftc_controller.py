"""ftc_controller as a process: the torque it publishes, bad input, live gains, shutdown.

One controller process for the module (law ``ftc_state`` (17) with the measured velocity,
``realtime``: best-effort sensor-data subscriptions, a ``command_topic``, per-joint
``max_effort``) and one rclpy peer of the test on the module's own ROS domain. The peer sends
rclpy ``JointState`` objects and reads the answers through rclpy's deserializer. The expected
torque comes from :mod:`ftc_control.core` (the law, the nominal model and the reference built
from the same parameters), so these tests check the node around the law: selection by name,
stamps, clipping, what is ignored, what is published.
"""
from __future__ import annotations

import math
import signal
import time
from pathlib import Path
from typing import Any, Iterator

import numpy as np
import pytest
import yaml
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from ftc_control.core.control.laws import Controller
from ftc_control.core.simulation.scenario import build_node_objects, validate_node
from ftc_control.core.spec import flatten
from ftc_control.core.simulation.closed_loop import stamp_seconds
from ftc_testing.node_harness import NodeRig, joint_state, module_rig, stamp_of

pytestmark = pytest.mark.slow

JOINTS = ["joint1", "joint2"]
COMMAND_TOPIC = "/arm_effort_controller/commands"
MAX_EFFORT = [20.0, 8.0]
PARAMS: dict[str, Any] = {
    "/**": {"ros__parameters": {"joints": JOINTS, "timing_mode": "realtime"}},
    "ftc_controller": {"ros__parameters": {
        "law": "ftc_state", "velocity_source": "measured", "command_topic": COMMAND_TOPIC,
        "max_effort": MAX_EFFORT}},
}
QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
TOL = 1e-12


def node_params(**changes: Any) -> dict[str, Any]:
    """The controller's checked parameter set (as the node sees it), with ``changes``."""
    flat = flatten(PARAMS["/**"]["ros__parameters"])
    flat.update(flatten(PARAMS["ftc_controller"]["ros__parameters"]))
    flat.update(changes)
    return validate_node("ftc_controller", flat)


def expected_torque(stamp_ns: int, q: list[float], v: list[float], **changes: Any) -> np.ndarray:
    """τ of (17) from the core for this sample, clipped to max_effort as the node must."""
    objs = build_node_objects("ftc_controller", node_params(**changes))
    qd, vd, ad = objs["reference"](stamp_seconds(stamp_ns))
    tau, _ = Controller(objs["controller"], objs["nominal"]).compute(
        np.asarray(q, float), np.asarray(v, float), qd, vd, ad)
    return tau


def near_reference(stamp_ns: int, dq: list[float], dv: list[float]) -> tuple[list[float],
                                                                           list[float]]:
    """A measurement close to the reference at this stamp (torques well inside max_effort)."""
    qd, vd, _ = build_node_objects("ftc_controller", node_params())["reference"](
        stamp_seconds(stamp_ns))
    return (qd + np.asarray(dq)).tolist(), (vd + np.asarray(dv)).tolist()


class Rig(NodeRig):
    """A controller process and the test's peer node (publisher, recorders, param client)."""

    def __init__(self, domain: int, workdir: Path, extra: list[str] = ()) -> None:
        params = workdir / "controller.yaml"
        params.write_text(yaml.safe_dump(PARAMS))
        self.start_node(domain, workdir, "ftc_controller", ["--params-file", str(params), *extra])
        self.start_peer(domain, "controller_test_peer")
        self.torques: list[tuple[float, JointState]] = []     # (receive time, message)
        self.commands: list[tuple[float, Float64MultiArray]] = []
        self.pub = self.node.create_publisher(JointState, "/joint_states", QOS)
        subs = [
            self.node.create_subscription(
                JointState, "/ftc_controller/torque",
                lambda m: self.torques.append((time.monotonic(), m)), QOS),
            self.node.create_subscription(
                Float64MultiArray, COMMAND_TOPIC,
                lambda m: self.commands.append((time.monotonic(), m)), QOS)]
        self.params = AsyncParameterClient(self.node, "ftc_controller")
        ok = self.wait_up(lambda: self.pub.get_subscription_count() > 0
                          and all(s.get_publisher_count() > 0 for s in subs))
        assert ok and self.proc.poll() is None, f"controller did not come up:\n{self.log()}"
        # best effort: the very first messages may be lost while matching completes
        deadline = time.monotonic() + 10.0
        while not self.torques:
            assert time.monotonic() < deadline, f"no torque:\n{self.log()}"
            self.pub.publish(joint_state(1, JOINTS, [0.0, 0.0], [0.0, 0.0]))
            self.spin_until(lambda: bool(self.torques), 0.2)
        self.spin_until(lambda: False, 0.3)        # the answers to the other tries
        assert len(self.torques) == len(self.commands)

    def ask(self, msg: JointState, timeout: float = 5.0) -> tuple[JointState, Float64MultiArray]:
        """Send one measurement; the torque answering it and the command that came with it."""
        n_tau = len(self.torques)
        self.pub.publish(msg)

        def answer() -> int | None:
            return next((i for i in range(n_tau, len(self.torques))
                         if stamp_of(self.torques[i][1]) == stamp_of(msg)), None)
        # each torque comes with one command, published right after it
        ok = self.spin_until(lambda: answer() is not None
                             and len(self.commands) > answer(), timeout)
        assert ok, f"no answer to stamp {stamp_of(msg)}:\n{self.log()[-3000:]}"
        i = answer()
        return self.torques[i][1], self.commands[i][1]

    def call(self, future: Any) -> Any:
        assert self.spin_until(future.done, 10.0), "parameter service did not answer"
        return future.result()

@pytest.fixture(scope="module")
def rig(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Rig]:
    with module_rig(Rig, tmp_path_factory, "ftc_controller") as r:
        yield r


@pytest.fixture(autouse=True)
def nothing_non_finite_goes_out(request: pytest.FixtureRequest) -> Iterator[None]:
    if "rig" not in request.fixturenames:
        yield
        return
    rig = request.getfixturevalue("rig")
    n_tau, n_cmd = len(rig.torques), len(rig.commands)
    yield
    rig.settle()
    for _, m in rig.torques[n_tau:]:
        assert list(m.name) == JOINTS and len(m.effort) == 2 and not m.position
        assert np.all(np.isfinite(m.effort)), f"non-finite torque published: {m}"
        assert np.all(np.abs(m.effort) <= MAX_EFFORT), f"torque beyond max_effort: {m}"
    for _, m in rig.commands[n_cmd:]:
        assert np.all(np.isfinite(m.data)), f"non-finite command published: {m}"


class Stamps:
    """Increasing measurement stamps shared by the module's tests (1 ms apart)."""

    next_ns = 2 * 10**9

    @classmethod
    def take(cls) -> int:
        cls.next_ns += 1_000_000
        return cls.next_ns


# --------------------------------------------------------------------------- the torque


def test_torque_is_the_law_and_the_command_topic_mirrors_it(rig: Rig) -> None:
    for dq, dv in [([0.0, 0.0], [0.0, 0.0]), ([0.01, -0.02], [-0.1, 0.05]),
                   ([-0.02, 0.005], [0.2, -0.1])]:
        s = Stamps.take()
        q, v = near_reference(s, dq, dv)
        tau, cmd = rig.ask(joint_state(s, JOINTS, q, v))
        assert list(tau.name) == JOINTS and stamp_of(tau) == s
        want = expected_torque(s, q, v)
        assert np.all(np.abs(want) < MAX_EFFORT), want              # not clipped
        np.testing.assert_allclose(tau.effort, want, rtol=0, atol=TOL)
        assert list(cmd.data) == list(tau.effort)      # ordered by `joints`, same values


def test_names_are_matched_by_name(rig: Rig) -> None:
    """Reordered names, or extra joints around ours, give the ordered message's torque."""
    s = Stamps.take()
    q, v = [0.3, -0.4], [0.5, -0.6]
    ordered, _ = rig.ask(joint_state(s, JOINTS, q, v))
    reordered, cmd = rig.ask(joint_state(s, ["joint2", "joint1"], q[::-1], v[::-1]))
    assert list(reordered.effort) == list(ordered.effort) == list(cmd.data)
    names = ["gripper", "joint2", "wrist", "joint1"]
    extra, _ = rig.ask(joint_state(s, names, [9.0, q[1], 7.0, q[0]], [9.0, v[1], 7.0, v[0]]))
    assert list(extra.effort) == list(ordered.effort)


def test_torque_is_clipped_to_max_effort_per_joint(rig: Rig) -> None:
    s = Stamps.take()
    q, v = [2.0, -2.5], [0.0, 0.0]
    free = expected_torque(s, q, v, max_effort=[1e9, 1e9])
    assert np.all(np.abs(free) > MAX_EFFORT), free           # the law asks for more
    tau, cmd = rig.ask(joint_state(s, JOINTS, q, v))
    np.testing.assert_array_equal(tau.effort, np.sign(free) * MAX_EFFORT)
    assert list(cmd.data) == list(tau.effort)


def test_overflowing_input_still_gives_a_finite_torque(rig: Rig) -> None:
    """Finite but absurd measurements overflow the law: an infinite torque is clipped to
    max_effort; a NaN one (inf - inf) becomes zero torque with an error, throttled."""
    s = Stamps.take()
    q, v = [1e300, -1e300], [1e300, 1e300]
    free = expected_torque(s, q, v, max_effort=[1e300, 1e300])
    assert np.all(np.abs(free) >= 1e300), free
    tau, _ = rig.ask(joint_state(s, JOINTS, q, v))
    np.testing.assert_array_equal(tau.effort, np.sign(free) * MAX_EFFORT)
    rig.fresh_warning("non-finite torque")
    mark = rig.mark()
    for _ in range(5):
        s = Stamps.take()
        assert np.all(np.isnan(expected_torque(s, [0.1, 0.2], [1e308, -1e308])))
        tau, _ = rig.ask(joint_state(s, JOINTS, [0.1, 0.2], [1e308, -1e308]))
        assert list(tau.effort) == [0.0, 0.0]
    lines = [ln for ln in rig.log(mark).splitlines() if "non-finite torque" in ln]
    assert len(lines) == 1 and "ERROR" in lines[0], lines          # once per 2 s
    s = Stamps.take()
    tau, _ = rig.ask(joint_state(s, JOINTS, [0.1, 0.2], [0.0, 0.0]))
    np.testing.assert_allclose(tau.effort, expected_torque(s, [0.1, 0.2], [0.0, 0.0]),
                               rtol=0, atol=TOL)


# --------------------------------------------------------------------------- bad input

GOOD_Q, GOOD_V = [0.1, -0.1], [0.2, 0.0]
BAD_INPUT = [
    ("nan_position", JOINTS, [math.nan, 0.1], GOOD_V, "non-finite positions [nan, 0.1]"),
    ("inf_velocity", JOINTS, GOOD_Q, [0.0, math.inf], "non-finite velocities [0.0, inf]"),
    ("no_velocity", JOINTS, GOOD_Q, [], "has no velocities"),
    ("position_too_short", JOINTS, [0.1], GOOD_V, "JointState.position has 1 values for 2 names"),
    ("velocity_too_long", JOINTS, GOOD_Q, [0.0, 0.1, 0.2],
     "JointState.velocity has 3 values for 2 names"),
    ("missing_joint", ["joint1"], [0.1], [0.2], "lacks joints ['joint2']"),
    ("duplicate_name", ["joint1", "joint1", "joint2"], [0.1, 0.1, -0.1], [0.2, 0.2, 0.0],
     "duplicate joint names ['joint1']"),
]


@pytest.mark.parametrize("names, q, v, text", [c[1:] for c in BAD_INPUT],
                         ids=[c[0] for c in BAD_INPUT])
def test_bad_input_is_ignored_with_a_warning(rig: Rig, names: list[str], q: list[float],
                                             v: list[float], text: str) -> None:
    """A warning that names the problem, no torque for that stamp, the next one answered."""
    rig.fresh_warning(text)
    mark, n_tau = rig.mark(), len(rig.torques)
    bad = Stamps.take()
    rig.pub.publish(joint_state(bad, names, q, v))
    line = rig.wait_log(text, mark)
    assert "WARN" in line and "ignoring /joint_states" in line, line
    s = Stamps.take()
    tau, _ = rig.ask(joint_state(s, JOINTS, GOOD_Q, GOOD_V))
    np.testing.assert_allclose(tau.effort, expected_torque(s, GOOD_Q, GOOD_V), rtol=0, atol=TOL)
    assert not any(stamp_of(m) == bad for _, m in rig.torques[n_tau:])


def test_stamp_going_backwards_is_followed_with_a_warning(rig: Rig) -> None:
    """A bag that loops or a simulator reset: the controller warns and answers the new time."""
    rig.ask(joint_state(Stamps.take() + 10**9, JOINTS, GOOD_Q, GOOD_V))
    mark = rig.mark()
    s = Stamps.take()                                   # 1 s before the last one
    tau, _ = rig.ask(joint_state(s, JOINTS, GOOD_Q, GOOD_V))
    np.testing.assert_allclose(tau.effort, expected_torque(s, GOOD_Q, GOOD_V), rtol=0, atol=TOL)
    assert "WARN" in rig.wait_log("measurement stamp went backwards", mark)
    Stamps.next_ns += 2 * 10**9                          # later tests go on from the front


# --------------------------------------------------------------------------- live gains


def _set(rig: Rig, *params: Parameter) -> Any:
    (result,) = rig.call(rig.params.set_parameters(list(params))).results
    return result


def _torque_near_reference(rig: Rig) -> tuple[int, Any, Any, Any]:
    """Ask for the torque at a new stamp, close to the reference: (stamp, q, v, torque)."""
    s = Stamps.take()
    q, v = near_reference(s, [0.02, -0.01], [0.1, 0.1])
    tau, _ = rig.ask(joint_state(s, JOINTS, q, v))
    return s, q, v, tau


def _k1(rig: Rig) -> list[float]:
    (value,) = rig.call(rig.params.get_parameters(["k1"])).values
    return list(value.double_array_value)


def test_live_gains_from_another_process(rig: Rig) -> None:
    """set_parameters through /ftc_controller/set_parameters: a good k1 is taken and changes
    the torque; a negative k1 is refused naming k1 and the old gains stay; a read-only
    parameter is refused."""
    assert rig.params.wait_for_services(timeout_sec=10.0)
    try:
        result = _set(rig, Parameter("k1", value=[80.0, 70.0]))
        assert result.successful, result.reason
        assert _k1(rig) == [80.0, 70.0]
        s, q, v, tau = _torque_near_reference(rig)
        np.testing.assert_allclose(tau.effort, expected_torque(s, q, v, k1=[80.0, 70.0]),
                                   rtol=0, atol=TOL)
        assert np.all(np.abs(np.asarray(tau.effort) - expected_torque(s, q, v)) > 1e-6)

        result = _set(rig, Parameter("k1", value=[-1.0, 70.0]))
        assert not result.successful and "k1" in result.reason, result.reason
        result = _set(rig, Parameter("alpha", value=1.0))             # (0, 1) is open
        assert not result.successful and "alpha" in result.reason, result.reason
        assert _k1(rig) == [80.0, 70.0]
        s, q, v, tau = _torque_near_reference(rig)
        np.testing.assert_allclose(tau.effort, expected_torque(s, q, v, k1=[80.0, 70.0]),
                                   rtol=0, atol=TOL)

        result = _set(rig, Parameter("law", value="fidc"))
        assert not result.successful and "law" in result.reason, result.reason
        (law,) = rig.call(rig.params.get_parameters(["law"])).values
        assert law.string_value == "ftc_state"
    finally:
        assert _set(rig, Parameter("k1", value=[50.0, 50.0])).successful


# --------------------------------------------------------------------------- shutdown


def test_sigint_publishes_zero_torque_once(ros_domain: int, tmp_path: Path) -> None:
    rig = Rig(ros_domain, tmp_path)
    try:
        s = Stamps.take()
        tau, _ = rig.ask(joint_state(s, JOINTS, [0.3, 0.3], [0.0, 0.0]))
        assert np.any(np.asarray(tau.effort) != 0)
        t_signal = time.monotonic()
        rig.proc.send_signal(signal.SIGINT)
        # that it ends promptly is test_node_signals' claim (timed, with the machine to
        # itself); here, on a worker beside others, that it ends with status 0 after its one
        # zero torque
        assert rig.proc.wait(timeout=60.0) == 0, rig.log()
        rig.spin_until(lambda: False, 0.3)
        after = [m for t, m in rig.torques if t > t_signal]
        cmds = [m for t, m in rig.commands if t > t_signal]
        assert len(after) == 1 and len(cmds) == 1, (after, cmds)
        assert list(after[0].effort) == [0.0, 0.0] and list(after[0].name) == JOINTS
        assert stamp_of(after[0]) == s                     # the last measurement's stamp
        assert list(cmds[0].data) == [0.0, 0.0]
        assert "published zero torque on shutdown" in rig.log()
    finally:
        rig.close()
