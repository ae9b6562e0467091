"""velocity_observer: joint velocities from joint positions, as a ROS 2 node.

Subscribes to ``/joint_states`` (any robot's: the ``joints`` parameter picks and orders the
joints by name out of a larger message) and, for the model-based observers, to
``/ftc_controller/torque``; publishes ``/velocity_observer/joint_states`` with the selected
names, the measurement's stamp, the estimated positions p̂1 and velocities p̂2.

Observers (``observer_type``):

finite_time
    (27) with F̂ = U = M0(q)^-1 (τ - h0(q, p̂2)) from the torque command and the nominal model.
sliding_mode
    (43), likewise.
model_free
    F̂ = 0 for any robot, any number of joints: :mod:`ftc_control.core.observers.differentiator`.
kalman
    A Kalman filter per joint (:mod:`ftc_control.core.observers.kalman`); with ``kalman.model_input``
    the same F̂ = U as (27)/(43) is its input, from the same torque path.

The torque reaches the observer in one place, :meth:`VelocityObserverNode._set_input`
(F̂ = U = M0(q)^-1 (τ - h0(q, p̂2)) from the nominal model); which observers take it is
:attr:`Estimator.uses_torque`.

Time base (:mod:`ftc_control.core.observers.timebase`): the step is taken from header stamps (receive
time when a stamp is zero), or, for a host-stamped source, from the recovered tick clock
(``clock_recovery``). A repeat of the last sample (same stamp, same positions) re-sends the
last estimate (the lockstep plant re-sends sample 0 until it is answered; in realtime mode
with a warning); the same stamp with other positions is skipped with a warning, and so are the
same positions under a new stamp (``repeated_samples: skip``, the default in realtime: no new
information, no estimate). Lockstep, with the torque: a sample waits until the torque
answering the previous one has come (it carries U); a torque that will not come (one for a
later sample came first, or the plant sent the waiting sample two more times) is warned about
and the previous U held. A stamp that goes backwards (a bag that loops, a simulator reset) or a
gap longer than ``max_gap`` (default: ``gap_periods`` observed periods) resets the estimator
with a warning; a non-finite position is skipped. Warnings are throttled (one per kind every
2 s). What was skipped, repaired and reset is logged per joint every ``stats_period`` seconds
(when it changed) and at shutdown.
"""
from __future__ import annotations

import sys
import time
from collections import deque
from typing import Any, Sequence

import numpy as np
from rclpy.context import Context
from sensor_msgs.msg import JointState

from ftc_control.core.observers import differentiator as dif
from ftc_control.core.observers import timebase as tb
from ftc_control.core.observers.kalman import KalmanObserver
from ftc_control.core.observers.model_based import VelocityObserver, commanded_acceleration
from ftc_control.core.simulation.scenario import build_node_objects
from ftc_control.errors import FtcInputError
from ftc_control.nodes.common import (PUBLISH, Throttle, all_finite, bind_parameters,
                                      input_qos)
from ftc_control.messages.joint_state import (JointSelector, JointStateEncoder, decode_joint_state,
                                           peek_stamp)
from ftc_control.nodes.lifecycle import ManagedNode
from ftc_control.nodes.runtime import STOP_DEADLINE, run_node
from ftc_control.core import diagnostics as dg


class Estimator:
    """The node's core objects for one parameter set (model-based or model-free)."""

    def __init__(self, p: dict[str, Any]) -> None:
        objs = build_node_objects("velocity_observer", p)
        self.p = p
        self.model_free = "differentiator" in objs
        self.diff: dif.DifferentiatorConfig | None = objs.get("differentiator")
        self.observer: Any = None   # VelocityObserver or KalmanObserver: init/step/with_input
        if "observer" in objs:
            self.observer = VelocityObserver(objs["observer"])
        elif "kalman" in objs:
            self.observer = KalmanObserver(objs["kalman"])
        self.nominal = objs.get("nominal")
        #: the observers with the model's input take each sample's torque from its effort field
        self.effort = self.uses_torque and p["torque_source"] == "effort"
        self.timebase: tb.TimebaseConfig = objs["timebase"]

    @property
    def uses_torque(self) -> bool:
        """The observer takes F̂ = U from the torque command (nominal model given)."""
        return self.nominal is not None

    def warm_up(self, n: int) -> None:
        """Run each kernel once on made-up data for ``n`` joints and discard the results.

        numba loads (or compiles) a kernel on its first call: about 0.4 s that would otherwise
        hold up the first real sample, and in realtime mode cost the plant that long without
        a torque command.
        """
        q = np.zeros(n)
        state, _ = tb.advance(self.timebase, tb.initial(), 0.0, 0.0, q)
        tb.advance(self.timebase, state, 1e-3, 0.0, q)
        if self.diff is not None:
            dif.step(self.diff, dif.initial_state(q, self.diff.order), 1e-3, q)
        elif self.observer is not None:
            st = self.observer.step(self.observer.init(0.0, q), 1e-3, q)
            if self.nominal is not None:
                self.observer.with_input(st, commanded_acceleration(self.nominal, st.q, st.p2,
                                                                    q))


class VelocityObserverNode(ManagedNode):
    """The observer node; the numerics are in :mod:`ftc_control.core`.

    A lifecycle node (:mod:`ftc_control.nodes.lifecycle`): configure builds the estimator
    and loads its kernels; activate starts it afresh, at the position of the next sample
    (as at start-up); inactive, it ignores its inputs and publishes nothing.
    """

    def __init__(self, *, context: Context | None = None, cli_args: Sequence[str] | None = None
                 ) -> None:
        super().__init__("velocity_observer", context=context, cli_args=cli_args)
        self.params = bind_parameters(self, "velocity_observer", Estimator, self._apply,
                                      cli_args=cli_args, state=self.state_label)
        self.start()

    def configure_node(self) -> None:
        """What the constructor of a plain node did: the estimator, its kernels, entities."""
        self.est: Estimator = self.params.current
        p = self.params.values
        self.joints = list(p["joints"])
        self.lockstep = p["timing_mode"] == "lockstep"
        self.selector = JointSelector(self.joints)
        self.encoder = JointStateEncoder(self.joints)
        self.warn = Throttle(self)
        self.tb_state = tb.initial()
        self.obs_state: Any = None       # ObserverState or differentiator state
        self.last_stamp: int | None = None
        self.last_q: np.ndarray | None = None
        self.last_out: bytes | None = None
        self.u_stamp: int | None = None       # stamp of the torque that gave the held U
        self.queue: deque[bytes] = deque()    # lockstep: samples waiting for that torque
        self.early: dict[int, np.ndarray] = {}  # torques for samples not processed yet
        self.lost_torques = 0
        self.missing_efforts = 0              # torque_source effort: samples without one
        self.head_repeats = 0                 # repeats of the sample at the queue's head
        n = len(self.joints)
        # what the time base did, for the per-joint report (core.timebase.Tally)
        self.by_reason = np.zeros(len(tb.REASONS), dtype=np.int64)
        self.nonfinite = np.zeros(n, dtype=np.int64)
        self.tick_hist = np.zeros(tb.TICK_BINS, dtype=np.int64)
        self.flag_counts = {"repaired": 0, "jitter": 0, "locks": 0}
        self.estimate_resets = 0
        self.samples_seen = 0
        self.last_period = float("nan")
        self.last_max_gap = float("nan")
        self.reported: tuple[int, ...] = ()
        self.gated_before = np.zeros(n, dtype=np.int64)   # gated steps before the last reset
        # the kernels first (numba compiles them on a first run without a cache: seconds),
        # then the subscriptions: a plant that waits for this node (wait_for_nodes) waits
        # until it can answer
        self.est.warm_up(n)
        self.pub = self.create_publisher(JointState, "~/joint_states", PUBLISH)
        self.create_subscription(JointState, "joint_states", self._on_joint_states,
                                 input_qos(p["timing_mode"]), raw=True)
        if self.est.uses_torque and not self.est.effort:
            self.sub_tau = self.create_subscription(
                JointState, "ftc_controller/torque", self._on_torque,
                input_qos(p["timing_mode"]), raw=True)
        if float(p["stats_period"]) > 0:
            self.create_timer(float(p["stats_period"]), self._report)
        tbc = self.est.timebase
        self.get_logger().info(
            f"velocity_observer: {p['observer_type']} for joints {self.joints}, "
            f"{p['timing_mode']}; time base: repeated samples {tbc.repeats}, clock recovery "
            f"{tbc.clock}, max_gap "
            + (f"{tbc.max_gap:g} s" if tbc.max_gap > 0 else f"{tbc.gap_periods:g} periods"))
        self.residual = float("nan")          # max |q - p̂1| since the last report (rad)

    def activate_node(self) -> None:
        """Start afresh: the estimator is initialised at the next sample's position."""
        self.tb_state = tb.initial()
        self.obs_state = None
        self.last_stamp = self.last_q = self.last_out = self.u_stamp = None
        self.queue.clear()
        self.early.clear()
        self.head_repeats = 0
        self.residual = float("nan")

    def health(self) -> dg.Health:
        """Loop rate and periods of the estimates, the residual max |q - p̂1|, torques that
        did not come (the previous U held) and samples skipped."""
        win = self.take_window()
        r, self.residual = self.residual, float("nan")
        p = self.params.values
        return dg.Health(self.state_label(), p["timing_mode"] == "realtime",
                         float(p["rate_hz"]), win, held_commands=self.lost_torques,
                         refused_commands=int(self.samples_seen - self.by_reason[tb.R_OK]),
                         observer_residual=r)

    def _apply(self, est: Estimator) -> None:
        """Live gains: keep the estimate, use the new gains from the next sample on."""
        self.est = est

    def tally(self) -> tb.Tally:
        """What the time base did so far (skipped, repaired, reset), for the report."""
        gated = None
        st = self.obs_state
        if st is not None and getattr(st, "gated", None) is not None:
            gated = np.asarray(st.gated, dtype=np.int64) + self.gated_before
        return tb.Tally(self.samples_seen, self.by_reason.copy(), self.nonfinite.copy(),
                        self.flag_counts["repaired"], self.flag_counts["jitter"],
                        self.flag_counts["locks"], self.tick_hist.copy(),
                        np.zeros(0, dtype=np.int64) if gated is None else gated,
                        self.estimate_resets, self.last_period, self.last_max_gap)

    def _report(self, *, final: bool = False) -> None:
        """Log the per-joint statistics when they changed since the last report."""
        t = self.tally()
        key = (t.samples - int(t.by_reason[tb.R_OK]), t.repaired, t.estimate_resets,
               int(t.gated.sum()) if t.gated.size else 0)
        if not final and key == self.reported:
            return
        if not final and key == (0, 0, 0, 0):
            return
        self.reported = key
        for line in tb.format_tally(self.joints, t):
            self.get_logger().info(f"velocity_observer: {line}")


    def _count(self, d: tb.Decision, q: Any) -> None:
        self.samples_seen += 1
        self.by_reason[d.reason] += 1
        if d.reason == tb.R_NONFINITE:
            self.nonfinite += ~np.isfinite(np.asarray(q, dtype=float))
        if d.flags & tb.F_REPAIRED:
            self.flag_counts["repaired"] += 1
        if d.flags & tb.F_JITTER:
            self.flag_counts["jitter"] += 1
        if d.flags & tb.F_RELOCK:
            self.flag_counts["locks"] += 1
        if d.ticks > 0:
            self.tick_hist[min(d.ticks, tb.TICK_BINS - 1)] += 1
        if d.period == d.period:
            self.last_period = d.period
        self.last_max_gap = d.max_gap

    def _reset(self, t: float, q: np.ndarray) -> None:
        st = self.obs_state
        if st is not None and getattr(st, "gated", None) is not None:
            self.gated_before = self.gated_before + np.asarray(st.gated, dtype=np.int64)
        if self.est.model_free:
            order = self.est.diff.order if self.est.diff is not None else 1
            self.obs_state = dif.initial_state(q, order)
        else:
            assert self.est.observer is not None
            self.obs_state = self.est.observer.init(t, q)

    def _on_joint_states(self, data: bytes) -> None:
        if not self.active:
            return
        if self.lockstep and self.est.uses_torque and not self.est.effort:
            if self._answer_repeat(data):
                return
            if len(self.queue) == 1 and data == self.queue[0]:
                # the plant sent the sample that waits here again: it had the torque this
                # sample waits for (it stepped on it) and has waited 0.2 s for the next one.
                # That torque may be ready in this same wake (after a stall): take it first;
                # and it may still be on its way: lost only at the second repeat (0.4 s)
                self._take_pending_torques()
                if not self.queue:
                    return   # it came: the sample was processed, its estimate just went out
                self.head_repeats += 1
                if self.head_repeats >= 2:
                    self._torque_lost("the plant sent the waiting sample two more times")
            else:
                # lockstep: the torque answering the last sample carries U for the next
                # interval; a later sample can overtake it (other publisher): samples wait
                self.queue.append(data)
            self._drain()
            return
        self._process(data)

    def _answer_repeat(self, data: bytes) -> bool:
        """Lockstep: a repeat of the newest processed sample is answered at once.

        The plant sends a sample again when its torque did not come (a message of the loop
        was lost); the repeat must not wait in the queue for that torque, which is what the
        plant is waiting for.
        """
        if self.last_out is None or self.queue or peek_stamp(data) != self.last_stamp:
            return False
        try:
            msg = decode_joint_state(data)
            q = self.selector.select(msg, "position")
        except FtcInputError:
            return False   # _process reports it
        if q is None or not self._repeats_last(msg.stamp_ns, q):
            return False
        self.pub.publish(self.last_out)
        return True

    def _repeats_last(self, stamp: int, q: Any) -> bool:
        """Same stamp and same positions as the last sample processed (and answered)?"""
        return (stamp == self.last_stamp and self.last_out is not None
                and self.last_q is not None and np.array_equal(q, self.last_q))

    def _drain(self) -> None:
        """Process queued samples while the torque of the previous one is known.

        The controller answers samples in order, over a reliable link: a torque for a later
        sample shows that the awaited one will not come (it was sent before this subscription
        was matched, at start-up).
        """
        while self.queue:
            if self.last_stamp is not None and self.u_stamp != self.last_stamp:
                tau = self.early.pop(self.last_stamp, None)
                if tau is not None:
                    self._set_input(self.last_stamp, tau)
                elif any(s > self.last_stamp for s in self.early):
                    self._torque_lost("a torque for a later sample came first")
                else:
                    return
                continue
            self.head_repeats = 0
            self._process(self.queue.popleft())

    def _take_pending_torques(self) -> None:
        """Take and use the torque messages already delivered to this node."""
        while True:
            info = self.sub_tau.handle.take_message(self.sub_tau.msg_type, True)
            if info is None:
                return
            self._on_torque(info[0])

    def _torque_lost(self, why: str) -> None:
        """Lockstep: the torque answering the last sample will not come; U stays as it was."""
        self.lost_torques += 1
        self.warn.warn("lost", f"velocity_observer: the torque answering the sample at t = "
                               f"{(self.last_stamp or 0) * 1e-9:.9g} s did not come ({why}); "
                               f"the previous commanded acceleration is held "
                               f"({self.lost_torques} so far)")
        self.u_stamp = self.last_stamp

    def _process(self, data: bytes) -> None:
        """One measurement: time base, observer step, publish."""
        stamp_only = self.lockstep  # in lockstep t = 0 is a real stamp, not "unset"
        receive = 0.0 if stamp_only else self.get_clock().now().nanoseconds * 1e-9
        try:
            msg = decode_joint_state(data)
            q = self.selector.select(msg, "position")
            if q is None:
                raise FtcInputError(f"JointState has no positions (names {list(msg.names)})")
        except FtcInputError as exc:
            self.warn.warn("input", f"ignoring /joint_states message: {exc}")
            return
        stamp = msg.stamp_ns
        answer_repeats = self.lockstep or self.est.timebase.repeats == "keep"
        if answer_repeats and (stamp or stamp_only) and self._repeats_last(stamp, q):
            # a repeat: answer it the same way (the lockstep plant re-sends sample 0 until it
            # is answered; in realtime nothing should send a sample twice, and with
            # repeated_samples: skip a repeat is no new information: no estimate)
            if not self.lockstep:
                self.warn.warn("repeat", f"velocity_observer: duplicate sample (same stamp and "
                                         f"positions) at t = {stamp * 1e-9:.9g} s; answered "
                                         "with the previous estimate")
            self.pub.publish(self.last_out)
            return
        self.tb_state, d = tb.advance(self.est.timebase, self.tb_state, stamp * 1e-9, receive, q)
        self._count(d, q)
        if d.action == tb.SKIP:
            self.warn.warn(f"skip{d.reason}", f"velocity_observer: {d.message}")
            return
        q = np.array(q, dtype=float)
        if d.action == tb.RESET or self.obs_state is None:
            self.u_stamp = None
            if self.obs_state is not None:
                self.warn.warn(f"reset{d.reason}", f"velocity_observer: {d.message}")
                self.early.clear()   # torques kept for samples of the run before the reset
            self._reset(d.t, q)
        elif self.est.model_free:
            self.obs_state, _, _ = dif.step(self.est.diff, self.obs_state, d.dt, q)
        else:
            assert self.est.observer is not None
            self.obs_state = self.est.observer.step(self.obs_state, d.t, q)
        p1, p2 = self._estimate()
        if not (all_finite(p1) and all_finite(p2)):
            self.warn.warn("nan", "velocity_observer: estimate is not finite; estimator reset")
            self.estimate_resets += 1
            self._reset(d.t, q)
            p1, p2 = self._estimate()
        self.last_stamp, self.last_q = stamp, q
        self.last_out = self.encoder.encode(stamp, p1, p2)
        self.pub.publish(self.last_out)
        self._loop_times.append(time.perf_counter())
        r = max(map(abs, (q - p1).tolist()))
        if not r <= self.residual:   # nan at the start of a window
            self.residual = r
        if self.est.effort:
            self._effort_input(stamp, msg)

    def _effort_input(self, stamp: int, msg: Any) -> None:
        """torque_source effort: the sample's measured torque gives U for the next interval;
        a sample without a finite one keeps the last U (said once, then counted)."""
        try:
            tau = self.selector.select(msg, "effort")
        except FtcInputError:
            tau = None
        if tau is None or not all_finite(tau):
            self.missing_efforts += 1
            if self.missing_efforts == 1:
                self.get_logger().warning(
                    f"velocity_observer: a sample at t = {stamp * 1e-9:.9g} s has no finite "
                    f"effort for {self.joints}; the last commanded acceleration is held for "
                    "such samples (said once; counted in the log at exit)")
            return
        self._set_input(stamp, np.array(tau, dtype=float))

    def _estimate(self) -> tuple[np.ndarray, np.ndarray]:
        if self.est.model_free:
            return self.obs_state[0], self.obs_state[1]
        return self.obs_state.p1, self.obs_state.p2

    def _on_torque(self, data: bytes) -> None:
        """F̂ = U = M0(q_k)^-1 (τ_k - h0(q_k, p̂2_k)), held until the next sample."""
        if not self.active or not self.est.uses_torque or (self.obs_state is None and not self.lockstep):
            return
        try:
            msg = decode_joint_state(data)
            tau = self.selector.select(msg, "effort")
        except FtcInputError as exc:
            self.warn.warn("torque", f"ignoring torque message: {exc}")
            return
        if tau is None or not all_finite(tau):
            self.warn.warn("torque", "ignoring torque message without finite efforts")
            return
        tau = np.array(tau, dtype=float)
        if self.lockstep:
            if self.last_stamp is None or msg.stamp_ns > self.last_stamp:
                # answers a sample not processed yet (a controller with measured velocity
                # does not wait for the estimate; or its sample is still on the way, from
                # another publisher): keep it for that sample
                self.early[msg.stamp_ns] = tau
                while len(self.early) > 4096:
                    self.early.pop(next(iter(self.early)))
            elif msg.stamp_ns == self.last_stamp:
                self._set_input(msg.stamp_ns, tau)
            self._drain()
            return
        self._set_input(msg.stamp_ns, tau)   # realtime: the newest command is what is applied

    def _set_input(self, stamp: int, tau: np.ndarray) -> None:
        """The one path from a torque to the observer's input: F̂ = U of (26) from the
        nominal model, held over the next step (by (27), (43) and the Kalman filter)."""
        st = self.obs_state
        u = commanded_acceleration(self.est.nominal, st.q, st.p2, tau)
        if all_finite(u):
            self.obs_state = self.est.observer.with_input(st, u)
        else:
            self.warn.warn("u", "velocity_observer: the commanded acceleration is not finite; "
                                "keeping the previous one")
        self.u_stamp = stamp

    def before_shutdown(self) -> None:
        """The per-joint statistics of the whole run, and how many samples came without a
        usable effort (torque_source effort)."""
        if not self.configured:
            return
        if self.samples_seen:
            self._report(final=True)
        if self.est.effort and self.missing_efforts:
            self.get_logger().warning(
                f"velocity_observer: {self.missing_efforts} samples had no finite effort; the "
                "last commanded acceleration was held over them")


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``velocity_observer``."""
    return run_node(lambda ctx: VelocityObserverNode(context=ctx), args,
                    stop_deadline=STOP_DEADLINE)


if __name__ == "__main__":
    sys.exit(main())
