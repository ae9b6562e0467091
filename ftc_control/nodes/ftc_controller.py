"""ftc_controller: the finite-time tracking controllers (17), (22)/(42) and FIDC (50) as a node.

Subscribes to ``/joint_states`` and, when ``velocity_source`` is ``observer``, to
``/velocity_observer/joint_states``; pairs the measurement and the estimate of the same stamp,
computes the torque with :class:`ftc_control.core.control.laws.Controller`, and publishes

* ``/ftc_controller/torque`` (JointState, torques in ``effort``, stamp of the measurement),
* ``/ftc_controller/reference`` (q_d in ``position``, q̇_d in ``velocity``, same stamp),
* optionally std_msgs/Float64MultiArray on ``command_topic``, ordered by ``joints``, for a
  ros2_control effort ``forward_command_controller``.

It is event-driven (no timers): one torque per measurement. Gains change live with
``ros2 param set`` (the whole new set is validated first); on shutdown it publishes zero
torque once. Nothing non-finite is ever published: a non-finite torque becomes zero, with an
error in the log. Warnings and errors about input are throttled (one per kind every 2 s).
"""
from __future__ import annotations

import sys
from collections import OrderedDict
from typing import Any, Sequence

import numpy as np
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from ftc_control.core.control.laws import Controller
from ftc_control.core.simulation.scenario import build_node_objects
from ftc_control.core.simulation.closed_loop import stamp_seconds
from ftc_control.errors import FtcInputError
from ftc_control.nodes.common import (PUBLISH, Throttle, all_finite, bind_parameters,
                                      decode_positions, finite_or_zero, loop_input_qos)
from ftc_control.messages.joint_state import (JointSelector, JointStateEncoder, decode_joint_state,
                                           encode_float64_multi_array)
from ftc_control.nodes.runtime import STOP_DEADLINE, run_node

PAIR_BUFFER = 32


class Law:
    """The controller and its reference for one parameter set."""

    def __init__(self, p: dict[str, Any]) -> None:
        objs = build_node_objects("ftc_controller", p)
        self.controller = Controller(objs["controller"], objs["nominal"])
        self.reference = objs["reference"]
        self.measured = p["velocity_source"] == "measured"

    def warm_up(self, n: int) -> None:
        """Evaluate the reference and the law once for ``n`` joints, results discarded
        (numba's first call loads or compiles the kernels; see the observer's warm_up)."""
        qd, vd, ad = self.reference(0.0)
        _tau, _u, state = self.controller.step(None, np.zeros(n), np.zeros(n), qd, vd, ad)
        self.controller.step(state, np.zeros(n), np.zeros(n), qd, vd, ad)  # with its state


class FtcControllerNode(Node):
    """The controller node; the control law is :class:`ftc_control.core.control.laws.Controller`."""

    def __init__(self, *, context: Context | None = None, cli_args: Sequence[str] | None = None
                 ) -> None:
        super().__init__("ftc_controller", context=context, cli_args=cli_args)
        self.params = bind_parameters(self, "ftc_controller", Law, self._apply,
                                      cli_args=cli_args)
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
        self.get_logger().info(
            f"ftc_controller: law {p['law']}, velocity {p['velocity_source']}, joints "
            f"{self.joints}, {p['timing_mode']}")

    def _apply(self, law: Law) -> None:
        self.law = law
        self.ctl_state = self.ctl_state_before = None   # new gains: a new estimate
        self.get_logger().info("ftc_controller: new gains applied")

    # --- inputs ---------------------------------------------------------------------------
    def _on_joint_states(self, data: bytes) -> None:
        try:
            msg, q, v = decode_positions(data, self.selector, need_velocity=self.law.measured)
        except FtcInputError as exc:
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
        try:
            msg = decode_joint_state(data)
            v = self.selector.select(msg, "velocity")
            if v is None or not all_finite(v):
                raise FtcInputError("estimate without finite velocities")
        except FtcInputError as exc:
            self.warn.warn("estimate", f"ignoring velocity estimate: {exc}")
            return
        stamp = msg.stamp_ns
        v = np.array(v, dtype=float)
        got = self.q_by_stamp.pop(stamp, None)
        if got is not None:
            self._control(stamp, got[0], v)
        else:
            self._remember(self.v_by_stamp, stamp, v)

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
        self.last_stamp = stamp
        self.last_dt = dt
        t = stamp_seconds(stamp)
        qd, vd, ad = self.law.reference(t)
        self.ctl_state_before = self.ctl_state
        tau, _u, self.ctl_state = self.law.controller.step(self.ctl_state, q, v, qd, vd, ad, dt)
        tau, ok = finite_or_zero(tau)
        if not ok:
            self.warn.warn("nonfinite", f"non-finite torque at t = {t:.6f} s (q = {q.tolist()}, "
                                        f"v = {v.tolist()}): publishing zero torque", error=True)
        self._publish_torque(stamp, tau)      # first: the plant waits for it
        self.pub_ref.publish(self.encoder.encode(stamp, qd, vd))

    def _publish_torque(self, stamp: int, tau: np.ndarray) -> None:
        self.pub_tau.publish(self.encoder.encode(stamp, self.empty, self.empty, tau))
        if self.pub_cmd is not None:
            self.pub_cmd.publish(encode_float64_multi_array(tau))

    def before_shutdown(self) -> None:
        """Publish zero torque once, stamped with the last measurement's stamp."""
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
