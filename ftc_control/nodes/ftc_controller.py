"""ftc_controller: the finite-time tracking controllers (17), (22)/(42) and FIDC (50) as a node.

Subscribes to ``/joint_states`` and, when ``velocity_source`` is ``observer``, to
``/velocity_observer/joint_states``; pairs the measurement and the estimate of the same stamp,
computes the torque with :class:`ftc_control.core.control.laws.Controller`, and publishes

* ``/ftc_controller/torque`` (JointState, torques in ``effort``, stamp of the measurement),
* ``/ftc_controller/reference`` (q_d in ``position``, q̇_d in ``velocity``, same stamp),
* optionally std_msgs/Float64MultiArray on ``command_topic``, ordered by ``joints``, for a
  ros2_control effort ``forward_command_controller``.

With ``reference_type: trajectory`` it holds the measured position it starts at and follows
trajectory_msgs/JointTrajectory commands on ``~/joint_trajectory`` (reliable, depth 10), with
joint_trajectory_controller's semantics (:mod:`ftc_control.core.control.trajectory`,
docs/trajectories.md). In lockstep a command is taken in at the next measurement, with now =
its stamp (as ``ftc sim --trajectory``); in realtime a worker thread prepares it off the control
path and the callback swaps it in at a period boundary (:mod:`ftc_control.nodes.
trajectory_worker`). Every command is logged once: accepted, or refused with the field and
the point, the motion going on unchanged.

It is event-driven (no timers): one torque per measurement. Gains change live with
``ros2 param set`` (the whole new set is validated first); on shutdown it publishes zero
torque once. Nothing non-finite is ever published: a non-finite torque becomes zero, with an
error in the log. Warnings and errors about input are throttled (one per kind every 2 s).
"""
from __future__ import annotations

import math
import sys
import time
from collections import OrderedDict, deque
from typing import Any, Sequence

import numpy as np
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory

from ftc_control.core.control.laws import Controller
from ftc_control.core.control.trajectory import (FollowerState, Outcome, TrajectoryCommand,
                                                 TrajectoryPoint, follow)
from ftc_control.core.simulation.scenario import build_node_objects
from ftc_control.core.simulation.closed_loop import safe_stop_torque, stamp_seconds
from ftc_control.errors import FtcInputError, FtcTrajectoryError
from ftc_control.nodes.common import (PUBLISH, Throttle, all_finite, bind_parameters,
                                      decode_positions, finite_or_zero, loop_input_qos)
from ftc_control.messages.joint_state import (JointSelector, JointStateEncoder, decode_joint_state,
                                           encode_float64_multi_array)
from ftc_control.messages.joint_trajectory import from_cdr, to_cdr
from ftc_control.nodes.lifecycle import ManagedNode
from ftc_control.nodes.runtime import STOP_DEADLINE, run_node
from ftc_control.core import diagnostics as dg
from ftc_control.nodes.trajectory_worker import TrajectoryPreparer

PAIR_BUFFER = 32
#: Realtime: at most one "accepted a trajectory" line per this many seconds (refusals: each).
ACCEPT_LOG_PERIOD = 2.0
#: ``~/joint_trajectory``: reliable and volatile, as joint_trajectory_controller subscribes.
TRAJECTORY_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                            reliability=ReliabilityPolicy.RELIABLE,
                            durability=DurabilityPolicy.VOLATILE)


class Law:
    """The controller and its reference for one parameter set."""

    def __init__(self, p: dict[str, Any]) -> None:
        objs = build_node_objects("ftc_controller", p)
        self.controller = Controller(objs["controller"], objs["nominal"])
        self.nominal = objs["nominal"]
        self.reference = objs["reference"]
        self.trajectory = objs["trajectory"]
        self.follows = p["reference_type"] == "trajectory"
        self.measured = p["velocity_source"] == "measured"

    def warm_up(self, n: int) -> None:
        """Evaluate the reference and the law once for ``n`` joints, results discarded
        (numba's first call loads or compiles the kernels; see the observer's warm_up)."""
        qd, vd, ad = self.reference(0.0)
        if self.follows:   # the trajectory kernels: accept a two-point command, sample it
            cfg = self.trajectory
            q0 = np.clip(np.zeros(n), cfg.lower, cfg.upper)
            pt = [TrajectoryPoint(q0, np.zeros(0), np.zeros(0), np.zeros(0), t)
                  for t in (100_000_000, 200_000_000)]
            cmd = from_cdr(to_cdr(TrajectoryCommand(cfg.joints, tuple(pt))))  # + the decoder
            step = follow(FollowerState(), 0, q0, [cmd], cfg)
            qd, vd, ad = step.qd, step.vd, step.ad
        _tau, _u, state = self.controller.step(None, np.zeros(n), np.zeros(n), qd, vd, ad)
        self.controller.step(state, np.zeros(n), np.zeros(n), qd, vd, ad)  # with its state


class FtcControllerNode(ManagedNode):
    """The controller node; the control law is :class:`ftc_control.core.control.laws.Controller`.

    A lifecycle node (:mod:`ftc_control.nodes.lifecycle`). configure builds the law, loads
    its kernels and makes the entities; activate is bumpless: the law's internal states (the
    implicit law's disturbance estimate, the pairing buffers) are reset and the trajectory
    follower holds the position of the first measurement it answers, as
    joint_trajectory_controller holds position on activation (``reference_type:
    trajectory``; a sine reference is a function of time and resumes where time is);
    a trajectory received while inactive waits for the activation. deactivate sends the
    ``timeout_behavior`` command once (hold the last measured position, damp, zero), then
    nothing.
    """

    def __init__(self, *, context: Context | None = None, cli_args: Sequence[str] | None = None
                 ) -> None:
        super().__init__("ftc_controller", context=context, cli_args=cli_args)
        self.params = bind_parameters(self, "ftc_controller", Law, self._apply,
                                      cli_args=cli_args, state=self.state_label)
        self.start()

    def configure_node(self) -> None:
        """What the constructor of a plain node did: the law, its kernels, the entities."""
        self.law: Law = self.params.current
        p = self.params.values
        self.joints = list(p["joints"])
        self.selector = JointSelector(self.joints)
        self.encoder = JointStateEncoder(self.joints)
        self.warn = Throttle(self)
        self.empty = np.empty(0)
        self.q_by_stamp: OrderedDict[int, tuple[np.ndarray, np.ndarray | None]] = OrderedDict()
        self.v_by_stamp: OrderedDict[int, np.ndarray] = OrderedDict()
        self.last_stamp: int | None = None
        # the implicit law's disturbance estimate: the state after the last sample, and the
        # one it started from (a repeated sample is answered from that one, identically)
        self.ctl_state: Any = None
        self.ctl_state_before: Any = None
        self.last_dt: float | None = None
        self.period = 1.0 / float(p["rate_hz"])
        # the trajectory follower: its state, the commands waiting for the next sample
        # (lockstep, or before the first sample), the realtime worker
        self.follower = FollowerState()
        # (a new configuration on activation keeps the ones received while inactive)
        self.pending: list[TrajectoryCommand] = (self.__dict__.pop("_kept", [])
                                                 if self.reconfiguring else [])
        # log lines about trajectories, written after the period's torque (and by a timer
        # when no measurements come); the worker's reader thread adds to it too
        self._later: deque[tuple[bool, str]] = deque()   # (an error?, the line)
        self._accept_log_next = -math.inf
        self._accepts_held = 0
        self.preparer: TrajectoryPreparer | None = None
        if self.law.follows and p["timing_mode"] == "realtime":
            self.preparer = TrajectoryPreparer(int(round(1e9 * self.period)), self._refused)
        qos = loop_input_qos(p["timing_mode"])
        # kernels first: on a fresh checkout numba compiles them for seconds, and a node that
        # is matched but not spinning meanwhile would let a peer send into the void
        self.law.warm_up(len(self.joints))
        self.pub_tau = self.create_publisher(JointState, "~/torque", PUBLISH)
        self.pub_ref = self.create_publisher(JointState, "~/reference", PUBLISH)
        self.pub_cmd = (self.create_publisher(Float64MultiArray, p["command_topic"], 10)
                        if p["command_topic"] else None)
        self.create_subscription(JointState, "joint_states", self._on_joint_states, qos,
                                 raw=True)
        if not self.law.measured:
            self.create_subscription(JointState, "velocity_observer/joint_states",
                                     self._on_estimate, qos, raw=True)
        # serialized: rclpy's own conversion of a 1,000-point message holds the GIL for
        # 10-17 ms; it is decoded where it costs no control period (see _on_trajectory)
        self.create_subscription(JointTrajectory, "~/joint_trajectory", self._on_trajectory,
                                 TRAJECTORY_QOS, raw=True)
        self.create_timer(0.2, lambda: self._later and self._flush_log())
        self.last_qv: tuple[np.ndarray, np.ndarray] | None = None   # the last q, v answered
        self.limit = [float(x) for x in p["max_effort"]]
        self.saturated = 0                 # torques at max_effort since activation
        self.saturated_window = 0          # ... since the last report
        self.refused = 0                   # inputs ignored and trajectories refused
        self.get_logger().info(
            f"ftc_controller: law {p['law']}, velocity {p['velocity_source']}, joints "
            f"{self.joints}, {p['timing_mode']}, reference {p['reference_type']}")

    def activate_node(self) -> None:
        """Bumpless: the law's states reset, the follower holds where the arm is."""
        self.q_by_stamp.clear()
        self.v_by_stamp.clear()
        self.ctl_state = self.ctl_state_before = None
        self.last_stamp = self.last_dt = None
        self.last_qv = None
        self.follower = FollowerState()     # holds the first measured position it answers
        self.saturated = self.saturated_window = 0

    def deactivate_node(self) -> None:
        """The ``timeout_behavior`` command, once, at the last measurement's stamp."""
        p = self.params.values
        if self.last_qv is None or self.last_stamp is None:
            return   # nothing answered since the activation: nothing to stop
        q, v = self.last_qv
        tau = safe_stop_torque(self.law.nominal, q, v, q, p["timeout_behavior"],
                               float(p["timeout_bandwidth"]))
        tau, _ = finite_or_zero(np.clip(tau, -np.asarray(self.limit), np.asarray(self.limit)))
        self._publish_torque(self.last_stamp, tau)
        self.get_logger().info(f"ftc_controller: deactivated: sent the {p['timeout_behavior']} "
                               f"command {np.round(tau, 6).tolist()} once; nothing from here on")

    def cleanup_node(self) -> None:
        if self.reconfiguring:
            self._kept = self.pending     # they wait for the activation that is under way
        if self.preparer is not None:
            self.preparer.close()
            self.preparer = None

    def health(self) -> dg.Health:
        """Loop rate and periods of the torques, saturation, refused inputs."""
        win = self.take_window()
        share = self.saturated_window / win.count if win.count else None
        self.saturated_window = 0
        p = self.params.values
        return dg.Health(self.state_label(), p["timing_mode"] == "realtime",
                         float(p["rate_hz"]), win, refused_commands=self.refused,
                         saturation_count=self.saturated, saturated_share=share)

    def _apply(self, law: Law) -> None:
        self.law = law
        self.ctl_state = self.ctl_state_before = None   # new gains: a new estimate
        self.get_logger().info("ftc_controller: new gains applied")

    # --- inputs ---------------------------------------------------------------------------
    def _on_joint_states(self, data: bytes) -> None:
        if not self.active:
            return
        try:
            msg, q, v = decode_positions(data, self.selector, need_velocity=self.law.measured)
        except FtcInputError as exc:
            self.refused += 1
            self.warn.warn("input", f"ignoring /joint_states message: {exc}")
            return
        stamp = msg.stamp_ns
        if self.law.measured:
            self._control(stamp, q, v)
            return
        est = self.v_by_stamp.pop(stamp, None)
        if est is not None:
            self._control(stamp, q, est)
        else:
            self._remember(self.q_by_stamp, stamp, (q, v))

    def _on_estimate(self, data: bytes) -> None:
        if not self.active:
            return
        try:
            msg = decode_joint_state(data)
            v = self.selector.select(msg, "velocity")
            if v is None or not all_finite(v):
                raise FtcInputError("estimate without finite velocities")
        except FtcInputError as exc:
            self.refused += 1
            self.warn.warn("estimate", f"ignoring velocity estimate: {exc}")
            return
        stamp = msg.stamp_ns
        v = np.array(v, dtype=float)
        got = self.q_by_stamp.pop(stamp, None)
        if got is not None:
            self._control(stamp, got[0], v)
        else:
            self._remember(self.v_by_stamp, stamp, v)

    def _on_trajectory(self, data: bytes) -> None:
        if not self.law.follows:
            self.warn.warn("trajectory", "ignoring a JointTrajectory on ~/joint_trajectory: "
                                         "reference_type is 'sine' (set reference_type: "
                                         "trajectory to follow trajectories)")
            return
        if (self.active and self.preparer is not None and self.follower.trajectory is not None
                and self.last_stamp is not None):
            self.preparer.submit(data, self.last_stamp)   # realtime: off the control path
            return
        try:
            cmd = from_cdr(data)
        except FtcTrajectoryError as exc:
            self._refused(None, exc)
            return
        self.pending.append(cmd)                 # taken in at the next sample

    def _refused(self, cmd: TrajectoryCommand | str | None, exc: FtcTrajectoryError) -> None:
        self.refused += 1
        described = cmd.describe() if isinstance(cmd, TrajectoryCommand) else cmd
        what = "a JointTrajectory" if described is None else f"a trajectory ({described})"
        self._later.append((True, f"refused {what}: {exc}; the motion goes on unchanged"))

    def _accepted(self, stamp: int, cmd: TrajectoryCommand | str, traj: Any, how: str = ""
                  ) -> None:
        due = traj.waypoint_ns
        span = (f", points due {due[0] * 1e-9:.9g} .. {due[-1] * 1e-9:.9g} s" if due.size
                else ", stopping")
        notes = "".join(f"; {n}" for n in traj.notes)
        described = cmd.describe() if isinstance(cmd, TrajectoryCommand) else cmd
        if self.preparer is not None:
            # realtime: one line every ACCEPT_LOG_PERIOD at most, counting the others (a
            # stream of trajectories would otherwise cost a log call per command)
            now = time.monotonic()
            if now < self._accept_log_next:
                self._accepts_held += 1
                return
            if self._accepts_held:
                notes += (f" ({self._accepts_held} more accepted since the last line like "
                          f"this)")
            self._accepts_held = 0
            self._accept_log_next = now + ACCEPT_LOG_PERIOD
        self._later.append((False,
                            f"accepted a trajectory ({described}) at {stamp * 1e-9:.9g} s: "
                            f"follows it from {traj.splice_ns * 1e-9:.9g} s{span}{how}{notes}"))

    def _flush_log(self) -> None:
        """Write the trajectory log lines (after the period's torque: an rclpy log call costs
        0.1-0.3 ms here, which at 1 kHz would make a period late)."""
        log = self.get_logger()
        while self._later:
            error, text = self._later.popleft()
            # two call sites: rclpy's logger refuses one call site with two severities
            if error:
                log.error(text)
            else:
                log.info(text)

    def _log_outcomes(self, stamp: int, outcomes: tuple[Outcome, ...]) -> None:
        for out in outcomes:
            if out.error is not None:
                self._refused(out.command, out.error)
            else:
                self._accepted(stamp, out.command, out.trajectory)

    @staticmethod
    def _remember(buf: OrderedDict, stamp: int, value: Any) -> None:
        buf[stamp] = value
        while len(buf) > PAIR_BUFFER:
            buf.popitem(last=False)

    # --- control --------------------------------------------------------------------------
    def _control(self, stamp: int, q: np.ndarray, v: np.ndarray) -> None:
        dt = None
        if self.last_stamp is not None and stamp < self.last_stamp:
            self.warn.warn("backwards", f"measurement stamp went backwards "
                                        f"({self.last_stamp} -> {stamp} ns): following it")
            self.q_by_stamp.clear()
            self.v_by_stamp.clear()
            self.ctl_state = self.ctl_state_before = None
            self.follower = FollowerState()   # a new run: hold where it now is
        elif self.last_stamp is not None and stamp == self.last_stamp:
            self.ctl_state = self.ctl_state_before      # a repeat: answer it the same way
            dt = self.last_dt
        elif self.last_stamp is not None:
            # the implicit law plans over the coming hold interval: the last step predicts it
            # (a gap, e.g. after a lost message, falls back to the nominal period)
            step = stamp_seconds(stamp - self.last_stamp)
            dt = step if step <= 2.0 * self.period else None
            if dt is None:
                self.ctl_state = None
        answered = self.last_stamp
        self.last_stamp = stamp
        self.last_dt = dt
        t = stamp_seconds(stamp)
        if self.law.follows:
            qd, vd, ad = self._trajectory_reference(stamp, answered, q)
        else:
            qd, vd, ad = self.law.reference(t)
        self.ctl_state_before = self.ctl_state
        tau, _u, self.ctl_state = self.law.controller.step(self.ctl_state, q, v, qd, vd, ad, dt)
        tau, ok = finite_or_zero(tau)
        self.last_qv = (q, v)
        if any(abs(x) >= m for x, m in zip(tau.tolist(), self.limit)):
            self.saturated += 1
            self.saturated_window += 1
        if not ok:
            self.warn.warn("nonfinite", f"non-finite torque at t = {t:.6f} s (q = {q.tolist()}, "
                                        f"v = {v.tolist()}): publishing zero torque", error=True)
        self._publish_torque(stamp, tau)      # first: the plant waits for it
        self.pub_ref.publish(self.encoder.encode(stamp, qd, vd))
        if self._later:
            self._flush_log()

    def _trajectory_reference(self, stamp: int, answered: int | None, q: np.ndarray
                              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q_d, q̇_d, q̈_d at ``stamp``: swap in what the worker prepared (realtime), take in
        what arrived (lockstep), sample."""
        if self.preparer is not None:
            prep = self.preparer.take()
            if prep is not None:
                ok = (prep.base == self.preparer.version
                      and (answered is None or answered <= prep.trajectory.splice_ns))
                self.preparer.answer(prep, ok, answered if answered is not None else stamp)
                if ok:
                    self.follower = FollowerState(prep.trajectory, 0, True)
                    self._accepted(stamp, prep.described, prep.trajectory,
                                   f" (prepared in {1e3 * prep.seconds:.2f} ms)")
        commands, self.pending = self.pending, []
        step = follow(self.follower, stamp, q, commands, self.law.trajectory)
        self.follower = step.state
        if step.outcomes:
            self._log_outcomes(stamp, step.outcomes)
        if self.preparer is not None:
            self.preparer.publish_state(self.follower.trajectory, stamp, self.law.trajectory)
        if not (all_finite(step.qd) and all_finite(step.vd) and all_finite(step.ad)):
            # cannot happen (acceptance checks the interpolation), and must not go out
            self.warn.warn("nonfinite_ref", "non-finite trajectory reference: holding the "
                                            "measured position", error=True)
            self.follower = FollowerState()
            step = follow(self.follower, stamp, q, [], self.law.trajectory)
            self.follower = step.state
        return step.qd, step.vd, step.ad

    def _publish_torque(self, stamp: int, tau: np.ndarray) -> None:
        self.pub_tau.publish(self.encoder.encode(stamp, self.empty, self.empty, tau))
        self._loop_times.append(time.perf_counter())
        if self.pub_cmd is not None:
            self.pub_cmd.publish(encode_float64_multi_array(tau))

    def before_shutdown(self) -> None:
        """Publish zero torque once, stamped with the last measurement's stamp (active only:
        an inactive controller sent its last command when it was deactivated)."""
        if not self.configured:
            return
        if not self.active:
            self.cleanup_node()
            self.get_logger().info("ftc_controller: inactive at shutdown: no command sent")
            return
        if self.preparer is not None:
            self.preparer.close()
        stamp = self.last_stamp if self.last_stamp is not None else 0
        self._publish_torque(stamp, np.zeros(len(self.joints)))
        # the process ends right after this: let the reliable subscribers acknowledge it
        for pub in (self.pub_tau, self.pub_cmd):
            if pub is not None:
                pub.wait_for_all_acked(Duration(seconds=0.5))
        self.get_logger().info("ftc_controller: published zero torque on shutdown")


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``ftc_controller``."""
    return run_node(lambda ctx: FtcControllerNode(context=ctx), args,
                    stop_deadline=STOP_DEADLINE)


if __name__ == "__main__":
    sys.exit(main())
