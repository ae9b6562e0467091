"""ftc_controller following trajectory_msgs/JointTrajectory on ~/joint_trajectory.

One controller process per timing mode (``reference_type: trajectory``, law ``ftc_state``
with the measured velocity, the two-link arm as a URDF with position and velocity limits) and
an rclpy peer on the module's own ROS domain. The expected reference comes from the core
(:func:`ftc_control.core.control.trajectory.follow` replayed with the same commands at the same
stamps), so these tests check the node around it: what it takes in when, what it logs, that a
refused command changes nothing, that nothing non-finite goes out.
"""
from __future__ import annotations

import math
import re
import time
from pathlib import Path
from typing import Any, Iterator

import numpy as np
import pytest
import yaml
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from ftc_control.core.control.trajectory import (FollowerState, TrajectoryCommand,
                                                 TrajectoryPoint, follow, sample)
from ftc_control.core.simulation.scenario import build_node_objects, config_dir, validate_node
from ftc_control.core.spec import flatten
from ftc_control.messages.joint_trajectory import to_cdr
from ftc_testing.node_harness import NodeRig, joint_state, module_rig, stamp_of

pytestmark = pytest.mark.slow

JOINTS = ["joint1", "joint2"]
QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
MS = 1_000_000
S = 1_000_000_000
LIMITS = {"lower": -1.0, "upper": 1.0, "velocity": 2.0}


def limited_urdf() -> str:
    """The two-link arm of (49) with revolute joints limited to ±1 rad and 2 rad/s."""
    text = (config_dir() / "two_link.urdf").read_text()
    text = text.replace('type="continuous"', 'type="revolute"')
    return text.replace('<limit effort="100.0" velocity="0.0"/>',
                        f'<limit effort="100.0" velocity="{LIMITS["velocity"]}" '
                        f'lower="{LIMITS["lower"]}" upper="{LIMITS["upper"]}"/>')


def params(mode: str) -> dict[str, Any]:
    return {
        "/**": {"ros__parameters": {"joints": JOINTS, "timing_mode": mode,
                                    "robot_description": limited_urdf()}},
        "ftc_controller": {"ros__parameters": {
            "law": "ftc_state", "velocity_source": "measured", "reference_type": "trajectory",
            "max_effort": [50.0, 50.0]}},
    }


def config(mode: str) -> Any:
    p = params(mode)
    flat = flatten(p["/**"]["ros__parameters"])
    flat.update(flatten(p["ftc_controller"]["ros__parameters"]))
    return build_node_objects("ftc_controller", validate_node("ftc_controller", flat))[
        "trajectory"]


def pt(p, t_ns, v=(), a=()) -> TrajectoryPoint:
    return TrajectoryPoint(np.asarray(p, float), np.asarray(v, float), np.asarray(a, float),
                           np.zeros(0), int(t_ns))


def command(points, names=JOINTS, stamp=0) -> TrajectoryCommand:
    return TrajectoryCommand(tuple(names), tuple(points), int(stamp))


class Rig(NodeRig):
    """A controller process, the peer's publishers and the references it answers with."""

    def __init__(self, domain: int, workdir: Path, mode: str) -> None:
        path = workdir / "controller.yaml"
        path.write_text(yaml.safe_dump(params(mode)))
        self.mode = mode
        self.start_node(domain, workdir, "ftc_controller", ["--params-file", str(path)])
        self.start_peer(domain, f"trajectory_test_peer_{mode}")
        self.refs: list[JointState] = []
        self.torques: list[JointState] = []
        self.pub = self.node.create_publisher(JointState, "/joint_states", QOS)
        self.traj = self.node.create_publisher(JointTrajectory,
                                               "/ftc_controller/joint_trajectory", QOS)
        subs = [self.node.create_subscription(JointState, "/ftc_controller/reference",
                                              self.refs.append, QOS),
                self.node.create_subscription(JointState, "/ftc_controller/torque",
                                              self.torques.append, QOS)]
        ok = self.wait_up(lambda: self.pub.get_subscription_count() > 0
                          and self.traj.get_subscription_count() > 0
                          and all(s.get_publisher_count() > 0 for s in subs))
        assert ok and self.proc.poll() is None, f"controller did not come up:\n{self.log()}"
        self.expected = FollowerState()      # the core's follower, fed what the node is fed
        self.cfg = config(mode)
        self.stamp = 0
        # best effort in realtime: the first measurements may be lost while matching completes
        deadline = time.monotonic() + 10.0
        while not self.refs:
            assert time.monotonic() < deadline, f"no reference:\n{self.log()}"
            self.pub.publish(joint_state(self.stamp, JOINTS, [0.0, 0.0], [0.0, 0.0]))
            self.spin_until(lambda: bool(self.refs), 0.2)
        self.expected = follow(self.expected, self.stamp, np.zeros(2), [], self.cfg).state

    def step(self, q=(0.0, 0.0), timeout: float = 5.0) -> JointState:
        """The next measurement (1 ms later); the reference answering it."""
        self.stamp += MS
        s = self.stamp
        n = len(self.refs)
        self.pub.publish(joint_state(s, JOINTS, list(q), [0.0, 0.0]))
        ok = self.spin_until(lambda: any(stamp_of(m) == s for m in self.refs[n:]), timeout)
        assert ok, f"no reference for {s}:\n{self.log()[-3000:]}"
        return next(m for m in self.refs[n:] if stamp_of(m) == s)

    def send(self, cmd: TrajectoryCommand | bytes) -> None:
        """Publish a command and give the controller a moment to take it from its queue: the
        next measurement then finds it waiting. (Not wait_for_all_acked: the acknowledgement
        comes with Fast DDS's next heartbeat, 2-3 s later.)"""
        self.traj.publish(cmd if isinstance(cmd, bytes) else to_cdr(cmd))
        time.sleep(0.3)

    def next_matches(self, commands: list[TrajectoryCommand]) -> JointState:
        """The next measurement's reference, checked against the core's after ``commands``."""
        step = self.expect(commands)
        ref = self.step()
        check(ref, step)
        return ref

    def expect(self, commands: list[TrajectoryCommand]) -> Any:
        """The core's reference at the next stamp after these commands (and its outcomes)."""
        step = follow(self.expected, self.stamp + MS, np.zeros(2), commands, self.cfg)
        self.expected = step.state
        return step


@pytest.fixture(scope="module")
def rig(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Rig]:
    with module_rig(lambda d, w: Rig(d, w, "lockstep"), tmp_path_factory,
                    "ftc_controller_trajectory") as r:
        yield r


@pytest.fixture(autouse=True)
def nothing_non_finite_goes_out(request: pytest.FixtureRequest) -> Iterator[None]:
    if "rig" not in request.fixturenames:
        yield
        return
    rig = request.getfixturevalue("rig")
    n_ref, n_tau = len(rig.refs), len(rig.torques)
    yield
    rig.settle()
    for m in rig.refs[n_ref:]:
        assert np.all(np.isfinite(m.position)) and np.all(np.isfinite(m.velocity)), m
    for m in rig.torques[n_tau:]:
        assert np.all(np.isfinite(m.effort)), m


def check(ref: JointState, step: Any) -> None:
    np.testing.assert_allclose(ref.position, step.qd, rtol=0, atol=1e-12)
    np.testing.assert_allclose(ref.velocity, step.vd, rtol=0, atol=1e-12)


# --------------------------------------------------------------------------- lockstep


def test_holds_the_measured_start_then_follows_what_it_is_sent(rig: Rig) -> None:
    """Before any command: the hold at the first measured position, whatever comes later.
    A command is taken in at the next measurement, with now = its stamp, as the core does;
    the reference then passes the points at their times."""
    rig.expect([])
    ref = rig.step(q=(0.3, -0.3))
    assert list(ref.position) == [0.0, 0.0] and list(ref.velocity) == [0.0, 0.0]
    cmd = command([pt([0.4, -0.2], 500 * MS), pt([0.1, 0.3], 1000 * MS, [0.0, 0.5])])
    mark = rig.mark()
    rig.send(cmd)
    step = rig.expect([cmd])
    assert step.outcomes[0].error is None
    check(rig.step(), step)
    assert "accepted a trajectory (2 joints, 2 points, start now)" in rig.wait_log(
        "accepted", mark)
    due = rig.stamp + 500 * MS
    for _ in range(500):
        step = rig.expect([])
        ref = rig.step()
        check(ref, step)
    assert rig.stamp == due
    np.testing.assert_allclose(ref.position, [0.4, -0.2], rtol=0, atol=1e-12)


REFUSALS = [
    ("unknown joint", command([pt([0.1, 0.1], S)], names=["joint1", "elbow"]),
     "joint_names[1]: unknown joint 'elbow'"),
    ("duplicate joint", command([pt([0.1, 0.1], S)], names=["joint1", "joint1"]),
     "joint_names[1]: joint 'joint1' is named twice"),
    ("size mismatch", command([pt([0.1, 0.1], S), pt([0.2], 2 * S)]),
     "points[1].positions: expected 2 values"),
    ("non-finite", command([pt([0.1, math.nan], S)]), "points[0].positions[1]"),
    ("times not increasing", command([pt([0.1, 0.1], S), pt([0.2, 0.2], S)]),
     "points[1].time_from_start"),
    ("start in the past", command([pt([0.1, 0.1], MS)], stamp=1), "header.stamp"),
    ("outside the URDF limits", command([pt([0.1, 1.5], S)]),
     "points[0].positions[1]: joint joint2: 1.5 rad is outside the joint limits [-1, 1]"),
    ("above the velocity limit", command([pt([0.9, 0.0], 100 * MS)]),
     "above the velocity limit 2 rad/s"),
    ("not a JointTrajectory", b"\x00\x01\x00\x00" + b"\xff" * 7, "cannot decode"),
]


@pytest.mark.parametrize("cmd, text", [r[1:] for r in REFUSALS], ids=[r[0] for r in REFUSALS])
def test_each_refusal_is_logged_once_and_the_motion_goes_on(rig: Rig, cmd: Any,
                                                            text: str) -> None:
    """One error line naming the field and the point; the reference the same as without it."""
    going = command([pt([0.5, 0.5], 800 * MS), pt([-0.3, 0.2], 1600 * MS)])
    rig.send(going)
    rig.next_matches([going])
    for _ in range(5):
        rig.next_matches([])
    mark = rig.mark()
    rig.send(cmd)
    if isinstance(cmd, TrajectoryCommand):
        step = rig.expect([cmd])
        assert step.outcomes[0].error is not None and text in str(step.outcomes[0].error)
    else:
        step = rig.expect([])
    check(rig.step(), step)
    for _ in range(5):
        rig.next_matches([])
    line = rig.wait_log("refused", mark)
    assert "ERROR" in line and text in line, line
    assert "the motion goes on unchanged" in line
    assert sum("refused" in ln for ln in rig.log(mark).splitlines()) == 1


def test_an_empty_command_stops_and_holds(rig: Rig) -> None:
    going = command([pt([0.9, -0.9], 1200 * MS)])
    rig.send(going)
    rig.next_matches([going])
    for _ in range(300):
        rig.next_matches([])
    stop = command([], names=[])     # moving at about 0.8 rad/s: a stop of 0.24 s
    rig.send(stop)
    step = rig.expect([stop])
    check(rig.step(), step)
    refs = []
    for _ in range(400):
        refs.append(rig.next_matches([]))
    v = np.array([m.velocity for m in refs])
    assert np.abs(v[0]).max() > 0.2 and not np.any(v[-100:])


# --------------------------------------------------------------------------- realtime


@pytest.fixture(scope="module")
def rt_rig(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Rig]:
    with module_rig(lambda d, w: Rig(d, w, "realtime"), tmp_path_factory,
                    "ftc_controller_trajectory_rt") as r:
        yield r


@pytest.mark.wallclock
def test_realtime_prepares_off_the_control_path(rt_rig: Rig) -> None:
    """In realtime a worker thread prepares a 1,000-point command and the control callback
    swaps it in at a period boundary: logged with the preparation time, the reference
    continuous across the swap, the last point held at the end; a refusal from the worker is
    logged once and changes nothing."""
    rig = rt_rig
    for _ in range(5):
        rig.step()
    n = 1000
    t = (np.arange(n) + 1) * 2 * MS
    q = 0.3 * np.sin(np.linspace(0.0, 3.0, n))
    big = command([pt([x, -x], ti) for x, ti in zip(q, t)])
    mark = rig.mark()
    rig.traj.publish(to_cdr(big))
    refs = [rig.step()]
    while "accepted a trajectory" not in rig.log(mark):
        assert len(refs) < 5000, rig.log(mark)
        refs.append(rig.step())
    line = rig.wait_log("accepted a trajectory", mark)
    assert "(2 joints, 1000 points" in line and "prepared in" in line, line
    got = re.search(r"follows it from ([0-9.e+-]+) s, points due [0-9.e+-]+ \.\. "
                    r"([0-9.e+-]+) s", line)
    assert got, line
    # the splice lies a little ahead of the stamp it was prepared at (a lead of a few periods)
    assert float(got.group(1)) - stamp_of(refs[0]) * 1e-9 < 0.5, line
    while rig.stamp * 1e-9 < float(got.group(2)) + 0.2:
        refs.append(rig.step())
    pos = np.array([m.position for m in refs])
    vel = np.array([m.velocity for m in refs])
    acc = np.diff(vel, axis=0) / 1e-3
    # no jump: the velocity changes per period by about the acceleration (no step anywhere)
    assert np.abs(np.diff(vel, axis=0)).max() <= 1e-3 * (np.abs(acc).max() + 1.0)
    np.testing.assert_allclose(pos[-1], [q[-1], -q[-1]], rtol=0, atol=1e-12)
    mark = rig.mark()
    rig.traj.publish(to_cdr(command([pt([0.1, 5.0], S)])))
    before = rig.step()
    for _ in range(50):
        after = rig.step()
    line = rig.wait_log("refused", mark)
    assert "points[0].positions[1]" in line and "outside the joint limits" in line, line
    assert list(after.position) == list(before.position) == [q[-1], -q[-1]]
