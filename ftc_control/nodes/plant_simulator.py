"""plant_simulator: the two-link arm of eq. (49), integrated in time, as a ROS 2 node.

Publishes ``/joint_states`` (measured position; velocity and effort only when asked),
``/plant/ground_truth`` (true position, velocity, and in ``effort`` the torque applied over the
period that ended at this stamp) and, in lockstep mode,
``/clock``; subscribes to ``/ftc_controller/torque``.

Timing modes (parameter ``timing_mode``):

lockstep
    The plant publishes sample ``k`` and integrates to ``k + 1`` only when the torque whose
    ``header.stamp`` equals sample ``k``'s stamp has arrived. Nothing waits on the wall clock,
    so the trajectory equals ``ftc sim`` for the same file. Until the first answer arrives,
    sample 0 is re-sent every ``0.2 s`` (the other nodes may start later), and later any
    sample that has waited ``0.2 s`` for its torque (the controller's and the plant's inputs
    are best effort: see :mod:`ftc_control.nodes.common`); the observer and the controller
    answer repeats idempotently.
realtime
    Sample 0 is re-sent every ``0.2 s`` until a torque answers it (``wait_for_controller``;
    discovery between processes can take a second or more); from that answer on, a
    wall-clock timer at ``rate_hz`` advances the plant one period per tick, applying the
    newest torque (zero-order hold). A torque that answers sample ``k`` takes effect from the
    moment it arrived within the period ``[t_k, t_k+1)`` (the period is split there), so the
    measured loop latency acts on the plant as it would on hardware. A command older than
    ``command_timeout`` is replaced by a safe stop (``timeout_behavior``: hold the position
    where the commands stopped, brake to rest, or zero torque; see
    :func:`ftc_control.core.simulation.closed_loop.safe_stop_torque`), said once per outage; the newest
    command takes over again when commands come back. Loop latency statistics are
    published on ``/plant/loop_latency`` (std_msgs/Float64MultiArray: p50 s, p99 s, share of
    late periods, count) once a second and logged at exit.

``command_delay = d`` (lockstep only) applies the torque answering sample ``k`` from sample
``k + d`` on (zero torque before), as ``ftc sim`` does: a plant whose commands arrive ``d``
periods late.
"""
from __future__ import annotations

import math
import sys
import time
from collections import deque
from typing import Any, Sequence

import numpy as np
from rclpy.context import Context
from rclpy.duration import Duration
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from ftc_control.core.simulation.scenario import hardware_joints, validate_node, wait_for_nodes
from ftc_control.core.simulation.closed_loop import (Plant, PlantState, safe_stop_torque,
                                                     stamp_seconds)
from ftc_control.errors import FtcInputError
from ftc_control.nodes.common import (PUBLISH, Throttle, all_finite, bind_parameters,
                                      loop_input_qos, params_file_dirs)
from ftc_control.messages.joint_state import (JointSelector, JointStateEncoder,
                                              decode_float64_multi_array, decode_joint_state,
                                              encode_clock, encode_float64_multi_array)
from ftc_control.nodes.lifecycle import ManagedNode
from ftc_control.nodes.runtime import STOP_DEADLINE, run_node
from ftc_control.core import diagnostics as dg

RESEND_PERIOD = 0.2
#: Seconds the nodes to wait for must stay connected before the first sample goes out.
SETTLE = 0.1


class PlantSimulator(ManagedNode):
    """The plant node; the numerics are :class:`ftc_control.core.simulation.closed_loop.Plant`.

    A lifecycle node (:mod:`ftc_control.nodes.lifecycle`): configure builds the plant and
    its publishers, activate publishes the first sample; inactive, it neither steps nor
    publishes (its simulated time stands still) and ignores torques.
    """

    def __init__(self, *, context: Context | None = None, cli_args: Sequence[str] | None = None
                 ) -> None:
        self._given_args = list(cli_args or [])     # where relative model paths resolve
        super().__init__("plant_simulator", context=context, cli_args=cli_args)
        self.params = bind_parameters(self, "plant_simulator", self._build, self._apply,
                                      cli_args=cli_args, state=self.state_label)
        self.start()

    def configure_node(self) -> None:
        """What the constructor of a plain node did: the plant, its state, its entities."""
        self.p: dict[str, Any] = dict(self.params.values)
        self.plant: Plant = self.params.current
        self.joints = list(self.p["joints"])
        self.lockstep = self.p["timing_mode"] == "lockstep"
        self.selector = JointSelector(self.joints)
        self.encoder = JointStateEncoder(self.joints)
        self.warn = Throttle(self)
        for note in getattr(self.plant.arm, "notes", ()):   # engine mujoco: what was done
            self.get_logger().info(f"plant_simulator: {note}")
        # ros2_control's topic interface: Float64MultiArray commands, every hardware joint
        # in /joint_states (position, velocity, effort), as joint_state_broadcaster does
        self.command_topic = str(self.p["command_topic"])
        self.refusal_kinds: set[str] = set()          # each kind of bad command logged once
        # the node's values hold the paths as given; the checked set has them resolved
        self.hardware = (hardware_joints(validate_node(
            "plant_simulator", self.p, params_file_dirs(list(sys.argv) + self._given_args)),
            self.plant.arm) if self.command_topic else [(j, None) for j in self.joints])
        self.hw_names = [name for name, _ in self.hardware]
        self.hw_index = np.array([self.hw_names.index(j) for j in self.joints], dtype=np.intp)
        self.hw_position = np.array([0.0 if v is None else v for _, v in self.hardware])
        self.hw_encoder = JointStateEncoder(self.hw_names)
        self.last_good = np.zeros(len(self.joints))
        self.empty = np.empty(0)
        self.state: PlantState = self.plant.init()
        # one step on a copy, discarded: numba loads the integrator now, not at the first torque
        self.plant.step(self.state, np.zeros(len(self.joints)))
        self.tau = np.zeros(len(self.joints))
        self.tau_stamp: int | None = None        # stamp of the command being applied
        self.applied = self.tau                  # torque over the period that ended at state
        # lockstep command_delay: torques answered but not applied yet
        self.delayed: deque[np.ndarray] = deque([np.zeros(len(self.joints))]
                                                * int(self.p["command_delay"]))
        self.max_stamp = (int(round(self.p["max_duration"] * 1e9))
                          if self.p["max_duration"] > 0 else None)
        self.done = False

        self.pub_js = self.create_publisher(JointState, "joint_states", PUBLISH)
        self.pub_gt = self.create_publisher(JointState, "plant/ground_truth", PUBLISH)
        self.pub_clock = self.create_publisher(Clock, "/clock", PUBLISH) if self.lockstep else None
        if self.command_topic:
            self.sub_tau = self.create_subscription(
                Float64MultiArray, self.command_topic, self._on_command,
                loop_input_qos(self.p["timing_mode"]), raw=True)
        else:
            self.sub_tau = self.create_subscription(
                JointState, "ftc_controller/torque", self._on_torque,
                loop_input_qos(self.p["timing_mode"]), raw=True)
        self.wait_for = wait_for_nodes(self.p["wait_for_nodes"])   # read-only parameter
        self.started = False
        self.seen_since: float | None = None
        self.checked_at = -1.0
        self.latencies: list[float] = []
        self.torques_received = 0
        self.timeouts = 0
        self.outages = 0
        self.stop_since: int | None = None        # realtime: stamp the timeout began at
        self.hold_q = self.state.q.copy()
        self.late = 0
        self.periods = 0
        self.pending: tuple[int, np.ndarray, float] | None = None   # realtime: newest answer
        self.published_wall: dict[int, float] = {}
        self.last_js = b""
        self.last_sent = 0.0
        self.resends = 0
        # lockstep always, realtime with wait_for_controller: sample 0 goes out every
        # RESEND_PERIOD until a torque answers it (the other nodes may still be starting or
        # discovering each other); only then does the loop, or the realtime clock, start
        self.answered = not (self.lockstep or self.p["wait_for_controller"])
        self.resend = self.create_timer(RESEND_PERIOD, self._resend)
        if not self.lockstep:
            self.pub_lat = self.create_publisher(Float64MultiArray, "plant/loop_latency", 10)
            self.period_s = stamp_seconds(self.plant.period_ns)
            self.timer = self.create_timer(self.period_s, self._tick)
            self.create_timer(1.0, self._publish_latency)
        self.refused = 0                          # torque messages ignored, commands refused
        self.last_torque_wall: float | None = None
        self._reported = (0, 0)                   # (late, periods) at the last report
        engine = ("MuJoCo" if self.p["engine"] == "mujoco"
                  else f"{self.plant.substeps} RK4 substeps")
        command = (f"Float64MultiArray commands on {self.sub_tau.topic_name} (held between "
                   "commands)" if self.command_topic else "torques on "
                   f"{self.sub_tau.topic_name}")
        self.get_logger().info(
            f"plant_simulator: {self.p['scenario']}, {self.p['timing_mode']} at "
            f"{self.p['rate_hz']:g} Hz, {engine}, joints {self.joints}, {command}")

    def activate_node(self) -> None:
        """Publish the current sample (the first at start-up) when the nodes waited for are
        there; from here on the loop runs."""
        if self._ready():
            self._publish_state()

    def health(self) -> dg.Health:
        """Loop rate and periods of the steps; realtime: late periods (whose torque missed
        them), the newest command's age; held (late) periods and refused torques."""
        win = self.take_window()
        late = None
        if not self.lockstep:
            dl, dp = self.late - self._reported[0], self.periods - self._reported[1]
            self._reported = (self.late, self.periods)
            late = dl / dp if dp else None
        age = None
        if not self.lockstep and self.answered and self.active:
            age = (time.perf_counter() - self.last_torque_wall
                   if self.last_torque_wall is not None else math.inf)
        return dg.Health(self.state_label(), not self.lockstep, float(self.p["rate_hz"]), win,
                         late_share=late, command_age_s=age,
                         command_timeout_s=None if self.lockstep else self.command_timeout,
                         held_commands=self.late, refused_commands=self.refused,
                         waiting=None if self.answered else
                         "waiting for the first torque (sample 0 sent every "
                         f"{RESEND_PERIOD:g} s)")

    def _ready(self) -> bool:
        """Have the nodes of ``wait_for_nodes`` subscribed (each to its topics of the plant),
        and is there a torque publisher?

        The condition must hold for :data:`SETTLE` seconds (announced is not yet matched)
        before the first sample goes out.
        """
        if self.started:
            return True
        wanted = self.wait_for
        if not wanted:
            return True
        now = time.monotonic()
        if now - self.checked_at < 0.02:   # the realtime timer asks every period
            return False
        self.checked_at = now
        pubs = {"joint_states": self.pub_js, "plant/ground_truth": self.pub_gt,
                "clock": self.pub_clock}    # no /clock in realtime mode
        listeners = {t: {i.node_name for i in self.get_subscriptions_info_by_topic(p.topic_name)}
                     for t, p in pubs.items() if p is not None}
        seen = all(name in listeners[t] for name, topics in wanted.items()
                   for t in topics if t in listeners) and self.sub_tau.get_publisher_count() >= 1
        if not seen:
            self.seen_since = None
        elif self.seen_since is None:
            self.seen_since = now
        elif now - self.seen_since >= SETTLE:
            self.started = True
            self.get_logger().info(f"plant_simulator: {', '.join(self.p['wait_for_nodes'])} "
                                   "subscribed: the first sample goes out")
        return self.started

    # --- parameters ---------------------------------------------------------------------
    @staticmethod
    def _build(p: dict[str, Any]) -> Plant:
        return Plant.from_params(p)

    def _apply(self, plant: Plant) -> None:
        """Live change (disturbance, timeouts): keep the state, swap the model object."""
        self.plant = plant
        self.p = dict(self.params.values)

    # --- publishing ---------------------------------------------------------------------
    def _publish_state(self) -> None:
        st = self.state
        s = st.stamp_ns
        q_meas = self.plant.measure(st.k, st.q)
        vel = st.v if self.p["publish_velocity"] else self.empty
        eff = self.applied if self.p["publish_effort"] else self.empty
        self.published_wall[s] = now = time.perf_counter()
        self._loop_times.append(now)
        if len(self.published_wall) > 64:
            self.published_wall.pop(next(iter(self.published_wall)))
        # the measurement first: it starts the critical path of the loop
        if self.command_topic:   # joint_state_broadcaster: every joint, every field
            pos = self.hw_position.copy()
            pos[self.hw_index] = q_meas
            v_all = np.zeros(len(self.hw_names))
            v_all[self.hw_index] = st.v
            e_all = np.zeros(len(self.hw_names))
            e_all[self.hw_index] = self.applied
            self.last_js = self.hw_encoder.encode(s, pos, v_all, e_all)
        else:
            self.last_js = self.encoder.encode(s, q_meas, vel, eff)
        self.last_sent = time.monotonic()
        self.pub_js.publish(self.last_js)
        if self.pub_clock is not None:
            self.pub_clock.publish(encode_clock(s))
        self.pub_gt.publish(self.encoder.encode(s, st.q, st.v, self.applied))

    def _finish_if_done(self) -> bool:
        if self.max_stamp is not None and self.state.stamp_ns >= self.max_stamp:
            if not self.done:
                self.done = True
                rate = ""
                if self.lockstep and self.answered:
                    t0, k0 = self.wall_start
                    wall = time.perf_counter() - t0
                    rate = (f", {(self.state.k - k0) / wall:.0f} steps/s, real-time factor "
                            f"{stamp_seconds(self.state.stamp_ns) / wall:.2f}")
                resent = f", {self.resends} samples sent again" if self.resends else ""
                self.get_logger().info(
                    f"plant_simulator: reached max_duration {self.p['max_duration']:g} s "
                    f"({self.state.k} steps{rate}{resent}); shutting down")
                self.before_shutdown()
                # the process ends next: let reliable subscribers (a recorder) take the last
                # samples before it does
                for pub in (self.pub_js, self.pub_gt, self.pub_clock):
                    if pub is not None:
                        pub.wait_for_all_acked(Duration(seconds=1.0))
                self.context.try_shutdown()
            return True
        return False

    # --- torque -------------------------------------------------------------------------
    def _decode_torque(self, data: bytes) -> tuple[int, np.ndarray] | None:
        try:
            msg = decode_joint_state(data)
            tau = self.selector.select(msg, "effort")
        except FtcInputError as exc:
            self.refused += 1
            self.warn.warn("torque", f"ignoring torque message: {exc}")
            return None
        if tau is None or not all_finite(tau):
            self.refused += 1
            self.warn.warn("torque", f"ignoring torque message without finite efforts for "
                                     f"{self.joints}: {None if tau is None else tau.tolist()}")
            return None
        return msg.stamp_ns, np.array(tau, dtype=float)

    def _decode_command(self, data: bytes) -> np.ndarray:
        """A Float64MultiArray command, or the last good one when it is refused (wrong
        length, not finite, malformed): each kind logged once, as a driver refuses it."""
        n = len(self.joints)
        try:
            tau = decode_float64_multi_array(data)
        except FtcInputError as exc:
            return self._refuse(f"malformed command ({exc})", "malformed")
        if tau.shape[0] != n:
            return self._refuse(f"a command of {tau.shape[0]} values (expected {n}, one per "
                                f"joint in the order of joints)", "length")
        if not all_finite(tau):
            return self._refuse(f"a command with non-finite values ({tau.tolist()})",
                                "non-finite")
        self.last_good = np.array(tau, dtype=float)
        return self.last_good

    def _refuse(self, what: str, kind: str) -> np.ndarray:
        self.refused += 1
        if kind not in self.refusal_kinds:
            self.refusal_kinds.add(kind)
            self.get_logger().warning(f"plant_simulator: refused {what} on "
                                      f"{self.sub_tau.topic_name}: holding the last good "
                                      "command (this kind is logged once)")
        return self.last_good

    def _on_command(self, data: bytes) -> None:
        """ros2_control's interface: a command carries no stamp, so it answers the newest
        sample (lockstep: the one the loop waits on; realtime: applied from its arrival)."""
        if not self.active or self.done:
            return
        tau = self._decode_command(data)
        self._take(self.state.stamp_ns, tau)

    def _on_torque(self, data: bytes) -> None:
        if not self.active:
            return
        got = self._decode_torque(data)
        if got is None or self.done:
            return
        self._take(*got)

    def _take(self, stamp: int, tau: np.ndarray) -> None:
        if stamp > self.state.stamp_ns:
            self.refused += 1
            self.warn.warn("future", f"ignoring torque stamped {stamp * 1e-9:.9g} s: it answers "
                                     f"no sample published yet (newest "
                                     f"{self.state.stamp_ns * 1e-9:.9g} s)")
            return
        self.torques_received += 1
        if self.lockstep:
            if stamp != self.state.stamp_ns:
                return  # an answer to a repeat we already advanced past
            if not self.answered:
                self.answered = True
                self.wall_start = (time.perf_counter(), self.state.k)
            self.delayed.append(tau)
            self.tau = self.applied = self.delayed.popleft()
            self.tau_stamp = stamp
            if self._finish_if_done():
                return
            self.state = self.plant.step(self.state, self.applied)
            self._publish_state()
        else:
            now = self.last_torque_wall = time.perf_counter()
            if not self.answered:
                if stamp != self.state.stamp_ns:
                    return
                # the first answer: the loop is connected both ways. The clock starts now,
                # and period 0 runs under this command from its beginning.
                self.answered = True
                self.published_wall[stamp] = now
                self.pending = (stamp, tau, now)
                self.timer.reset()
                return
            sent = self.published_wall.get(stamp)
            if sent is not None:
                self.latencies.append(now - sent)
                if len(self.latencies) > 200_000:
                    del self.latencies[:100_000]
            if stamp == self.state.stamp_ns:
                self.pending = (stamp, tau, now)
            elif self.tau_stamp is None or stamp > self.tau_stamp:
                self.tau, self.tau_stamp = tau, stamp   # late answer: use it from now on

    def _resend(self) -> None:
        """Lockstep watchdog: send the current sample again when no answer came in time.

        Before the first answer the other nodes may still be starting: sample 0 goes out every
        period. Afterwards the controller and the plant take their inputs best effort, so a
        message of the loop can be lost (rarely: a full queue on an overloaded machine); the
        measurement is then sent again, and the observer and the controller answer a repeat
        the way they answered the original.
        """
        if not self.active:
            return
        if self.answered:
            if not self.lockstep:
                self.resend.cancel()   # realtime: the clock runs, nothing is re-sent
                return
            if self.done or time.monotonic() - self.last_sent < RESEND_PERIOD:
                return
            self.resends += 1
            self.warn.warn("resend", f"plant_simulator: no torque for the sample at t = "
                                     f"{self.state.stamp_ns * 1e-9:.9g} s after "
                                     f"{RESEND_PERIOD:g} s: sent it again (a message was lost, or "
                                     "a node is slow)")
            self.last_sent = time.monotonic()
            self.pub_js.publish(self.last_js)
            return
        if self._ready():
            self._publish_state()
        else:
            self.warn.warn("wait", "plant_simulator: waiting for "
                                   f"{', '.join(self.p['wait_for_nodes'])} to subscribe")

    # --- realtime -----------------------------------------------------------------------
    def _tick(self) -> None:
        if not self.active or self.done or self._finish_if_done():
            return
        if not self.answered:   # wait_for_controller: the clock starts at the first answer
            return
        if not self._ready():   # wait_for_nodes: the clock starts once all are there
            return
        st = self.state
        nxt = self.plant.stamp_of(st.k + 1)
        self.periods += 1
        if self.pending is not None and self.pending[0] == st.stamp_ns:
            _, tau_new, arrived = self.pending
            sent = self.published_wall.get(st.stamp_ns, arrived)
            frac = min(max((arrived - sent) / self.period_s, 0.0), 1.0)
            split = st.stamp_ns + int(round(frac * (nxt - st.stamp_ns)))
            applied = self.tau
            if split > st.stamp_ns:
                applied = self._timed_out_or(self.tau)
                st = self.plant.advance(st, applied, split, k=st.k)
            self.tau, self.tau_stamp = tau_new, self.pending[0]
            if split < nxt:
                applied = self.tau
                st = self.plant.advance(st, self.tau, nxt, k=self.state.k + 1)
            else:
                st = st._replace(k=self.state.k + 1)
        else:
            self.late += 1
            applied = self._timed_out_or(self.tau)
            st = self.plant.advance(st, applied, nxt)
        self.applied = applied
        self.pending = None
        self.state = st
        self._publish_state()

    def _timed_out_or(self, tau: np.ndarray) -> np.ndarray:
        """``tau``, or the ``timeout_behavior`` torque when the newest command is older than
        ``command_timeout`` (a lost link, a dead controller): said once per outage, and once
        more when commands come back."""
        age = (stamp_seconds(self.state.stamp_ns - self.tau_stamp)
               if self.tau_stamp is not None else float("inf"))
        timeout = self.command_timeout
        if age > timeout:
            self.timeouts += 1
            if self.stop_since is None:
                self.stop_since = self.state.stamp_ns
                self.hold_q = self.state.q.copy()
                self.outages += 1
                if self.tau_stamp is not None or \
                        self.state.k * self.period_s > timeout:
                    self.get_logger().warning(
                        f"plant_simulator: no torque command for {age:.3f} s (> "
                        f"command_timeout {timeout:g} s) at t = "
                        f"{stamp_seconds(self.state.stamp_ns):.3f} s: "
                        f"{self.STOP_TEXT[self.p['timeout_behavior']]} until commands come "
                        "back")
            return safe_stop_torque(self.plant.arm, self.state.q, self.state.v, self.hold_q,
                                    self.p["timeout_behavior"], self.p["timeout_bandwidth"])
        if self.stop_since is not None:
            self.get_logger().info(
                f"plant_simulator: commands are back after "
                f"{stamp_seconds(self.state.stamp_ns - self.stop_since):.3f} s of "
                f"{self.p['timeout_behavior']}")
            self.stop_since = None
        return tau

    @property
    def command_timeout(self) -> float:
        """``command_timeout`` (s); 0 means 10 control periods."""
        return self.p["command_timeout"] or 10.0 * stamp_seconds(self.plant.period_ns)

    STOP_TEXT = {"hold": "holding the position where the commands stopped",
                 "damp": "braking to rest", "zero": "applying zero torque"}

    def latency_stats(self) -> dict[str, float]:
        """p50/p99 of state-to-torque latency (s), share of late periods, count."""
        lat = np.asarray(self.latencies)
        if lat.size == 0:
            return {"p50_s": float("nan"), "p99_s": float("nan"),
                    "late_share": float("nan"), "count": 0.0}
        return {"p50_s": float(np.percentile(lat, 50)), "p99_s": float(np.percentile(lat, 99)),
                "late_share": self.late / max(self.periods, 1), "count": float(lat.size)}

    def _publish_latency(self) -> None:
        s = self.latency_stats()
        self.pub_lat.publish(encode_float64_multi_array(
            [s["p50_s"], s["p99_s"], s["late_share"], s["count"]]))

    def before_shutdown(self) -> None:
        """Log the loop statistics of a realtime run (once)."""
        if not self.configured:
            return
        if self.refused and not getattr(self, "_said_refused", False):
            self._said_refused = True
            self.get_logger().info(f"plant_simulator: {self.refused} commands refused (the "
                                   "last good one held each time)")
        if not self.lockstep and not getattr(self, "_logged", False):
            self._logged = True
            s = self.latency_stats()
            self.get_logger().info(
                f"loop latency p50 {1e3 * s['p50_s']:.3f} ms, p99 {1e3 * s['p99_s']:.3f} ms, "
                f"late periods {100 * s['late_share']:.2f} % of {self.periods}; "
                f"{self.torques_received} torque commands received, {self.timeouts} periods "
                f"under timeout_behavior {self.p['timeout_behavior']} after command_timeout "
                f"({self.outages} outages)")


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``plant_simulator``."""
    return run_node(lambda ctx: PlantSimulator(context=ctx), args,
                    stop_deadline=STOP_DEADLINE)


if __name__ == "__main__":
    sys.exit(main())
