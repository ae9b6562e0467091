"""The three control nodes as lifecycle nodes, driven from another process.

Each node process starts with ``autostart: false``; the test's peer (its own context, its own
ROS domain) drives it with ``lifecycle_msgs`` service calls
(:class:`ftc_control.nodes.lifecycle_client.LifecycleClient`) and watches what goes out in
each state. The closed-loop tests run the real plant (lockstep: a sample waits for its torque,
so nothing here depends on the machine's speed) with the controller of (17) on the measured
velocity, following trajectories (``reference_type: trajectory``).
"""
from __future__ import annotations

import time
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from lifecycle_msgs.msg import TransitionEvent
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from ftc_testing.lifecycle_rig import JOINTS, QOS, Peer
from ftc_testing.node_harness import joint_state, stamp_of

pytestmark = pytest.mark.slow

#: what each node publishes when it works
OUTPUT = {"plant_simulator": "/joint_states",
          "velocity_observer": "/velocity_observer/joint_states",
          "ftc_controller": "/ftc_controller/torque"}
COMMANDS = "/effort_controller/commands"
CONTROLLER = {"law": "ftc_state", "velocity_source": "measured",
              "reference_type": "trajectory"}


@pytest.fixture
def peer(ros_domain: int, tmp_path: Path) -> Iterator[Peer]:
    p = Peer(ros_domain, tmp_path)
    try:
        yield p
    finally:
        p.close()


def _feed(peer: Peer, node: str) -> Callable[[int], None]:
    """What makes ``node`` work: its inputs (the plant needs none)."""
    if node == "plant_simulator":
        return lambda k: None
    pub = peer.node.create_publisher(JointState, "/joint_states", QOS)
    return lambda k: pub.publish(joint_state(k * 1_000_000, JOINTS, [0.1, 0.2], [0.0, 0.0]))


@pytest.mark.parametrize("node", list(OUTPUT))
def test_every_transition_from_another_process(peer: Peer, node: str) -> None:
    """unconfigured -> configure -> activate -> deactivate -> activate -> deactivate ->
    cleanup -> configure -> shutdown, by ~/change_state: the states ~/get_state reports,
    the transitions ~/get_available_transitions offers, ~/transition_event in order, the
    node's output only while active, and its /diagnostics state; the process ends with 0."""
    # realtime: the observer answers each sample (in lockstep a sample waits for the torque
    # answering the one before)
    params = CONTROLLER if node == "ftc_controller" else (
        {"timing_mode": "realtime"} if node == "velocity_observer" else {})
    client = peer.start(node, params)
    out = peer.listen(OUTPUT[node], JointState)
    events = peer.listen(f"/{node}/transition_event", TransitionEvent,
                         QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    diags = peer.listen("/diagnostics", DiagnosticArray, 100)
    feed = _feed(peer, node)
    assert client.state() == "unconfigured"
    assert set(client.available()) == {"configure", "shutdown"}
    assert client.change("activate")[0] is False        # not from unconfigured: refused
    assert client.state() == "unconfigured"
    k = 1

    def works(expect: bool, seconds: float = 1.0) -> None:
        nonlocal k
        n0 = len(out)
        end = time.monotonic() + seconds
        while time.monotonic() < end and (not expect or len(out) == n0):
            feed(k)
            k += 1
            peer.spin(0.05)
        if expect:
            assert len(out) > n0, f"{node}: nothing on {OUTPUT[node]} while active\n" \
                                  f"{peer.log(node)}"
        else:
            peer.spin(0.3)      # anything still in flight
            assert len(out) == n0, f"{node}: published {len(out) - n0} messages on " \
                                   f"{OUTPUT[node]} while not active"

    def diag_states() -> set[str]:
        return {kv.value for _, m in diags for st in m.status if st.name == f"/{node}"
                for kv in st.values if kv.key == "lifecycle_state"}

    works(False)
    sequence = [("configure", "inactive", False), ("activate", "active", True),
                ("deactivate", "inactive", False), ("activate", "active", True),
                ("deactivate", "inactive", False), ("cleanup", "unconfigured", False),
                ("configure", "inactive", False)]
    for transition, state, active in sequence:
        ok, seconds = client.change(transition)
        assert ok, f"{transition} failed:\n{peer.log(node)}"
        assert client.state() == state
        if node == "ftc_controller" and transition == "deactivate":
            peer.spin(0.3)     # the one timeout_behavior command it sends on deactivation
        works(active)
        if active and "active" not in diag_states():    # /diagnostics comes at 1 Hz
            assert peer.spin_until(lambda: "active" in diag_states(), 5.0), diag_states()
    assert "activate" in client.available() and "cleanup" in client.available()
    ok, _ = client.change("shutdown")
    assert ok
    assert peer.procs[node].wait(timeout=20) == 0, peer.log(node)
    peer.spin(0.2)
    goals = [m.goal_state.label for _, m in events]
    assert goals == ["configuring", "inactive", "activating", "active", "deactivating",
                     "inactive", "activating", "active", "deactivating", "inactive",
                     "cleaningup", "unconfigured", "configuring", "inactive",
                     "shuttingdown", "finalized"], goals
    assert {"unconfigured", "inactive", "active"} <= diag_states(), diag_states()
    log = peer.log(node)
    assert "lifecycle: configure: unconfigured -> inactive in" in log
    assert "lifecycle: shutdown: inactive -> finalized in" in log


def _trajectory(q: list[float], seconds: float) -> JointTrajectory:
    msg = JointTrajectory()
    msg.joint_names = list(JOINTS)
    pt = JointTrajectoryPoint()
    pt.positions = [float(x) for x in q]
    pt.velocities = [0.0, 0.0]
    pt.time_from_start.sec, pt.time_from_start.nanosec = divmod(int(seconds * 1e9), 10**9)
    msg.points = [pt]
    return msg


def _set(peer: Peer, client: AsyncParameterClient, *params: Parameter) -> Any:
    (result,) = peer.call(client.set_parameters(list(params))).results
    return result


def test_bumpless_activation_gains_and_structure(peer: Peer) -> None:
    """The closed loop (lockstep plant, controller (17) following trajectories):

    * nothing on the torque topic while the controller is inactive (the plant waits);
    * the first torques after activation hold the arm where it is, within 1e-3 rad over the
      next 0.5 s, at a random position, before any trajectory;
    * a structural parameter (``command_topic``) is refused while active and accepted while inactive;
      new gains while inactive; a trajectory received while inactive waits for the
      activation, then the arm follows it (tracking resumes).
    """
    rng = np.random.default_rng()
    q0 = rng.uniform(-1.0, 1.0, 2).round(4).tolist()
    # no disturbance: with the paper's 0.2 sin(10 t) N·m the arm moves about 2e-3 rad under
    # (17) however it is activated (the law's own hold error, not a bump)
    plant = peer.start("plant_simulator", {"initial_position": q0, "publish_velocity": True,
                                           "disturbance.amplitude": [0.0, 0.0]})
    ctl = peer.start("ftc_controller", CONTROLLER)
    truth = peer.listen("/plant/ground_truth", JointState)
    torques = peer.listen("/ftc_controller/torque", JointState)
    commands = peer.listen(COMMANDS, Float64MultiArray)
    traj_pub = peer.node.create_publisher(JointTrajectory, "/ftc_controller/joint_trajectory",
                                          QoSProfile(depth=10,
                                                     reliability=ReliabilityPolicy.RELIABLE))
    params = AsyncParameterClient(peer.node, "ftc_controller")
    assert params.wait_for_services(timeout_sec=30.0)
    for client in (plant, ctl):
        assert client.change("configure")[0]
    assert plant.change("activate")[0]
    assert peer.spin_until(lambda: len(truth) > 0, 30.0), peer.log("plant_simulator")
    peer.spin(1.0)
    assert torques == [], "torque published by an inactive controller"
    assert {stamp_of(m) for _, m in truth} == {0}, "the plant stepped without torques"

    assert ctl.change("activate")[0]
    half = 500_000_000    # 0.5 s of simulated time after the activation
    assert peer.spin_until(lambda: truth and stamp_of(truth[-1][1]) >= half, 60.0), \
        peer.log("plant_simulator")
    q = np.array([m.position for _, m in truth if stamp_of(m) <= half])
    dev = np.max(np.abs(q - np.asarray(q0)))
    assert dev <= 1e-3, f"the arm moved {dev:.3g} rad from {q0} after the activation"

    refused = _set(peer, params, Parameter("command_topic", value=COMMANDS))
    assert not refused.successful and "structural" in refused.reason, refused.reason
    assert _set(peer, params, Parameter("k1", value=[60.0, 60.0])).successful   # live gains

    assert ctl.change("deactivate")[0]
    peer.spin(0.5)
    n_tau = len(torques)
    peer.spin(0.5)
    assert len(torques) == n_tau, "torque published after the deactivation command"
    assert _set(peer, params, Parameter("command_topic", value=COMMANDS)).successful
    assert _set(peer, params, Parameter("k2", value=[60.0, 60.0])).successful
    target = (np.asarray(q0) + [0.3, -0.2]).tolist()
    traj_pub.publish(_trajectory(target, 0.5))
    peer.spin(0.5)
    assert len(torques) == n_tau
    start = stamp_of(truth[-1][1])
    assert ctl.change("activate")[0]
    end = start + 1_500_000_000
    assert peer.spin_until(lambda: stamp_of(truth[-1][1]) >= end, 60.0), \
        peer.log("ftc_controller")
    final = np.asarray(truth[-1][1].position)
    moved = [(stamp_of(m) * 1e-9, list(m.position)) for _, m in truth[-400::50]]
    assert np.max(np.abs(final - target)) < 1e-2, (final, target, moved)
    log = peer.log("ftc_controller")
    assert "configuring again" in log, log
    assert commands, f"nothing on {COMMANDS} (command_topic set while inactive)"
    assert "accepted a trajectory" in log
    codes = peer.close()
    assert codes == {"plant_simulator": 0, "ftc_controller": 0}, codes


def test_configure_with_a_bad_params_file_fails_and_stays_unconfigured(peer: Peer) -> None:
    """A params file with an unknown law: configure answers FAILURE, the node stays
    unconfigured and says why in its log; set right while unconfigured, it configures."""
    client = peer.start("ftc_controller", {**CONTROLLER, "law": "pid"})
    ok, _ = client.change("configure")
    assert not ok
    assert client.state() == "unconfigured"
    log = peer.log("ftc_controller")
    assert "lifecycle: configure failed: parameter 'law'" in log and "'pid'" in log, log
    params = AsyncParameterClient(peer.node, "ftc_controller")
    assert params.wait_for_services(timeout_sec=30.0)
    (result,) = peer.call(params.set_parameters([Parameter("law", value="ftc_state")])).results
    assert result.successful, result.reason
    assert client.change("configure")[0]
    assert client.state() == "inactive"
    assert peer.close() == {"ftc_controller": 0}
