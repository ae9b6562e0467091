"""plant_simulator on MuJoCo behind ros2_control's topic interface, as a process.

The plant (engine mujoco, an MJCF with a gripper finger, a servo and a keyframe) takes
std_msgs/Float64MultiArray on ``/effort_controller/commands`` as
effort_controllers/JointGroupEffortController does and publishes ``/joint_states`` as
joint_state_broadcaster does: every joint of the hardware in the file's order, the held finger
included, with position, velocity and effort. Lockstep: each command answers the sample the
plant waits on, so every command moves it one step; the test steps its own core
:class:`Plant` beside it and compares every sample to 1e-12. Bad commands (wrong length,
NaN, bytes that are no message) are refused, each kind logged once, and the last good command
is held for that period: the step matches the core plant stepped with that command.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Iterator

import numpy as np
import pytest
import yaml
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from ftc_control.core.simulation.closed_loop import Plant, PlantState
from ftc_control.core.simulation.scenario import validate_node
from ftc_control.core.spec import flatten
from ftc_testing.node_harness import NodeRig, module_rig, stamp_of

pytestmark = pytest.mark.slow

PEER = "ros2_control_test_peer"
QOS = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE)
TOPIC = "/effort_controller/commands"
TOL = 1e-12

ARM = """<mujoco model="arm">
  <compiler angle="radian" autolimits="true"/>
  <default><joint type="hinge" axis="0 0 1" damping="0.2" armature="0.05"/></default>
  <worldbody>
    <body name="l1">
      <inertial mass="1" pos="0.1 0 0" diaginertia="0.001 0.01 0.01"/>
      <joint name="j1" range="-2 2"/>
      <body name="l2" pos="0.2 0 0">
        <inertial mass="0.5" pos="0.1 0 0" diaginertia="0.0005 0.005 0.005"/>
        <joint name="j2"/>
        <body name="finger" pos="0.2 0 0">
          <inertial mass="0.05" pos="0 0 0" diaginertia="1e-5 1e-5 1e-5"/>
          <joint name="finger_joint" type="slide" axis="1 0 0" range="0 0.04"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator><position name="grip" joint="finger_joint" kp="50"/></actuator>
  <keyframe><key qpos="0.3 -0.2 0.02"/></keyframe>
</mujoco>
"""


def params(workdir: Path) -> dict[str, Any]:
    (workdir / "arm.xml").write_text(ARM)
    return {"/**": {"ros__parameters": {"joints": ["j1", "j2"]}},
            "plant_simulator": {"ros__parameters": {
                "engine": "mujoco", "mjcf_path": "arm.xml", "command_topic": TOPIC,
                "initial_position": [0.3, -0.2], "initial_velocity": [0.0, 0.0],
                "disturbance": {"amplitude": [0.0, 0.0]}, "substeps": 4,
                "wait_for_nodes": [PEER]}}}


def core_plant(doc: dict[str, Any], workdir: Path) -> Plant:
    flat = flatten(doc["/**"]["ros__parameters"])
    flat.update(flatten(doc["plant_simulator"]["ros__parameters"]))
    return Plant.from_params(validate_node("plant_simulator", flat, (workdir,)))


def command(values: list[float], labelled: bool = False) -> Float64MultiArray:
    msg = Float64MultiArray()
    if labelled:   # a layout, as some publishers fill it: the plant reads past it
        msg.layout.dim = [MultiArrayDimension(label="joints", size=len(values), stride=1)]
    msg.data = [float(v) for v in values]
    return msg


class Rig(NodeRig):
    spin_step = 0.005

    def __init__(self, domain: int, workdir: Path) -> None:
        self.doc = params(workdir)
        path = workdir / "plant.yaml"
        path.write_text(yaml.safe_dump(self.doc))
        self.workdir = workdir
        self.start_peer(domain, PEER)
        self.truth: list[JointState] = []
        self.measured: list[JointState] = []
        self.pub = self.node.create_publisher(Float64MultiArray, TOPIC, QOS)
        self.node.create_subscription(JointState, "/plant/ground_truth", self.truth.append, QOS)
        self.node.create_subscription(JointState, "/joint_states", self.measured.append, QOS)
        self.node.create_subscription(Clock, "/clock", lambda _: None, QOS)
        self.start_node(domain, workdir, "plant_simulator", ["--params-file", str(path)])


class Loop:
    """The node and the test's copy of the plant."""

    def __init__(self, rig: Rig) -> None:
        self.rig = rig
        self.plant = core_plant(rig.doc, rig.workdir)
        self.state: PlantState = self.plant.init()
        assert rig.wait_up(lambda: bool(rig.truth)), f"no sample 0:\n{rig.log()}"

    def step(self, publish: Any, applied: list[float]) -> JointState:
        s = self.state.stamp_ns
        n_before = len(self.rig.truth)
        publish()
        self.state = self.plant.step(self.state, np.asarray(applied, float))
        nxt = self.state.stamp_ns
        ok = self.rig.spin_until(lambda: any(stamp_of(m) == nxt for m in self.rig.measured)
                                 and any(stamp_of(m) == nxt for m in self.rig.truth), 10.0)
        assert ok, f"no step from {s}:\n{self.rig.log()[-2000:]}"
        assert len(self.rig.truth) == n_before + 1      # exactly one step per command
        gt = next(m for m in self.rig.truth if stamp_of(m) == nxt)
        np.testing.assert_allclose(gt.position, self.state.q, rtol=0, atol=TOL)
        np.testing.assert_allclose(gt.velocity, self.state.v, rtol=0, atol=TOL)
        np.testing.assert_array_equal(gt.effort, applied)
        return next(m for m in self.rig.measured if stamp_of(m) == nxt)


@pytest.fixture(scope="module")
def loop(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Loop]:
    with module_rig(Rig, tmp_path_factory, "plant_ros2_control") as rig:
        yield Loop(rig)
        for msg in rig.truth + rig.measured:
            assert np.all(np.isfinite(np.concatenate([msg.position, msg.velocity,
                                                      msg.effort]))), msg


def test_commands_drive_the_mujoco_plant_one_step_each(loop: Loop) -> None:
    """Each Float64MultiArray (in the order of joints; a layout is read past) moves the plant
    one period with that torque, as the core plant computes it; the log says how the file was
    read."""
    for tau in ([0.5, -0.2], [1.0, 0.3], [-0.4, 0.0]):
        loop.step(lambda t=tau: loop.rig.pub.publish(command(t)), tau)
    loop.step(lambda: loop.rig.pub.publish(command([0.2, 0.1], labelled=True)), [0.2, 0.1])
    log = loop.rig.log()
    assert "held joints (not in joints): finger_joint at 0.02" in log
    assert "actuators (position/velocity servos) are switched off" in log
    assert f"Float64MultiArray commands on {TOPIC}" in log


def test_joint_states_are_the_hardware_s_as_joint_state_broadcaster_publishes(loop: Loop
                                                                             ) -> None:
    """Every joint of the file in its order (the held finger at the keyframe's 0.02 m, at
    rest), with position, velocity and effort; the arm's joints equal the ground truth."""
    js = loop.step(lambda: loop.rig.pub.publish(command([0.3, 0.3])), [0.3, 0.3])
    assert list(js.name) == ["j1", "j2", "finger_joint"]
    assert len(js.position) == len(js.velocity) == len(js.effort) == 3
    np.testing.assert_allclose(js.position[:2], loop.state.q, rtol=0, atol=TOL)
    np.testing.assert_allclose(js.velocity[:2], loop.state.v, rtol=0, atol=TOL)
    assert js.position[2] == pytest.approx(0.02) and js.velocity[2] == 0.0
    np.testing.assert_array_equal(js.effort, [0.3, 0.3, 0.0])


BAD = [
    ("wrong_length", lambda: command([1.0, 2.0, 3.0]), "a command of 3 values (expected 2"),
    ("nan", lambda: command([math.nan, 1.0]), "non-finite values"),
]


@pytest.mark.parametrize("make, text", [c[1:] for c in BAD], ids=[c[0] for c in BAD])
def test_bad_commands_are_refused_and_the_last_good_one_held(loop: Loop, make: Any,
                                                             text: str) -> None:
    """The refused command still answers the sample (the loop goes on, as a driver's does)
    with the last good command: the step equals the core plant's with that command. The
    refusal is logged once per kind: a second bad command of the kind says nothing more."""
    rig = loop.rig
    good = [0.25, -0.15]
    loop.step(lambda: rig.pub.publish(command(good)), good)
    mark = rig.mark()
    loop.step(lambda: rig.pub.publish(make()), good)
    line = rig.wait_log(text, mark)
    assert "WARN" in line and "holding the last good command" in line
    mark = rig.mark()
    loop.step(lambda: rig.pub.publish(make()), good)
    rig.settle()
    assert text not in rig.log(mark)


def test_bytes_that_are_no_message_are_refused(loop: Loop) -> None:
    """A truncated Float64MultiArray (a publisher's bug): refused naming the field."""
    rig = loop.rig
    good = [-0.1, 0.05]
    loop.step(lambda: rig.pub.publish(command(good)), good)
    raw = serialize_message(command([1.0, 2.0]))[:-5]
    mark = rig.mark()
    loop.step(lambda: rig.pub.publish(raw), good)
    line = rig.wait_log("malformed command", mark)
    assert "truncated" in line and "data" in line


@pytest.mark.wallclock
def test_realtime_holds_the_last_command_then_the_timeout_behavior(ros_domain: int,
                                                                   tmp_path: Path) -> None:
    """Realtime at 200 Hz: a command sent every fifth sample is held in between (zero-order
    hold, as hardware does); when commands stop for command_timeout the plant applies its
    timeout_behavior (hold), said once; when they come back it takes them again."""
    doc = params(tmp_path)
    doc["plant_simulator"]["ros__parameters"].update(
        timing_mode="realtime", rate_hz=200.0, command_timeout=0.1, timeout_behavior="hold")
    path = tmp_path / "plant.yaml"
    path.write_text(yaml.safe_dump(doc))
    sent: dict[str, Any] = {"tau": None, "count": 0}

    class RealtimeRig(Rig):
        def __init__(self) -> None:   # the same peer, answering as a controller would
            self.doc, self.workdir = doc, tmp_path
            self.start_peer(ros_domain, PEER)
            self.truth, self.measured = [], []
            self.pub = self.node.create_publisher(Float64MultiArray, TOPIC, QOS)
            self.node.create_subscription(JointState, "/plant/ground_truth", self.truth.append,
                                          QOS)
            self.node.create_subscription(JointState, "/joint_states", self.answer, QOS)
            self.start_node(ros_domain, tmp_path, "plant_simulator",
                            ["--params-file", str(path)])

        def answer(self, msg: JointState) -> None:
            self.measured.append(msg)
            sent["count"] += 1
            if sent["tau"] is not None and (sent["count"] % 5 == 1 or len(self.truth) < 2):
                self.pub.publish(command(sent["tau"]))

    rig = RealtimeRig()
    try:
        sent["tau"] = [0.4, -0.1]
        assert rig.spin_until(lambda: len(rig.truth) > 60, 30.0), rig.log()
        efforts = [list(m.effort) for m in rig.truth[20:60]]
        assert all(e == [0.4, -0.1] for e in efforts), efforts     # held between commands
        sent["tau"] = None
        mark = rig.mark()
        n = len(rig.truth)
        assert rig.spin_until(lambda: len(rig.truth) > n + 60, 10.0)
        line = rig.wait_log("no torque command for", mark)
        assert "WARN" in line and "holding the position" in line
        assert any(list(m.effort) != [0.4, -0.1] for m in rig.truth[n + 30:])
        sent["tau"] = [-0.2, 0.05]
        assert rig.spin_until(lambda: any(list(m.effort) == [-0.2, 0.05] for m in rig.truth),
                              10.0), rig.log(mark)
        assert "commands are back after" in rig.wait_log("commands are back after", mark)
        assert rig.log(mark).count("no torque command for") == 1
        for msg in rig.truth:
            assert np.all(np.isfinite(np.concatenate([msg.position, msg.velocity, msg.effort])))
    finally:
        rig.close()
