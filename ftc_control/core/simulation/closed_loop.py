"""Closed-loop simulation without a ROS graph: the same core objects the nodes run.

One control period ``k`` follows the lockstep protocol of the live graph exactly
(docs/architecture.md):

1. the plant is sampled at ``t_k = k T``: ``q_k`` (through the sensor model), ``q̇_k``;
2. the observer advances from ``t_{k-1}`` to ``t_k`` with ``U_{k-1}`` and publishes ``p̂(t_k)``;
3. the controller computes ``τ_k`` from ``q_k``, the velocity it uses and ``q_d(t_k)``;
4. the observer stores ``U_k = M0(q_k)^-1 (τ_k - h0(q_k, p̂2_k))`` for the next interval;
5. the plant integrates to ``t_{k+1}`` with ``τ_k`` held (zero-order hold), ``substeps`` RK4
   steps, and the disturbance ``τ_d(t)`` of Section 5; with ``command_delay = d`` it holds
   ``τ_{k-d}`` instead (zero torque for ``k < d``), as a plant whose commands arrive ``d``
   periods late.

Time stamps are integers in nanoseconds (``t_k = k · period_ns``) and seconds are always
``stamp_ns * 1e-9``, so that the nodes, which exchange nanosecond stamps, compute the same floats.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field as dataclass_field
from typing import Any, Callable, Mapping, NamedTuple, Protocol, Sequence

import numpy as np

from ftc_control.core.control.laws import Controller
from ftc_control.core.observers.kalman import KalmanObserver
from ftc_control.core.dynamics.model import RobotModel
from ftc_control.core.observers.model_based import VelocityObserver, commanded_acceleration
from ftc_control.core.control.reference import SineReference
from ftc_control.core.control.trajectory import FollowerState, TrajectoryCommand, follow
from ftc_control.core.simulation.compiled import run_compiled, unsupported
from ftc_control.core.simulation.scenario import ScenarioFile, build_node_objects
from ftc_control.core.dynamics.sensor import SensorConfig, quantize
from ftc_control.errors import FtcParameterError

NS = 1_000_000_000


def period_ns(rate_hz: float) -> int:
    """Control period in integer nanoseconds."""
    return int(round(NS / float(rate_hz)))


def stamp_seconds(stamp_ns: int) -> float:
    """The one conversion of a stamp to seconds used everywhere (``stamp_ns * 1e-9``)."""
    return stamp_ns * 1e-9


class PlantModel(RobotModel, Protocol):
    """A robot model that can integrate itself over a control period: the two-link arm of
    (49) (:class:`ftc_control.core.dynamics.model.TwoLinkArm`) or a URDF model
    (:class:`ftc_control.core.dynamics.urdf.UrdfModel`)."""

    def integrate(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, t0: float, dt: float,
                  nsub: int, dist_amp: np.ndarray, dist_omega: float
                  ) -> tuple[np.ndarray, np.ndarray]:
        """``nsub`` RK4 steps of ``M q̈ + h = τ + dist_amp sin(dist_omega t)`` from ``t0``
        over ``dt`` with ``τ`` held; returns (q, v) at ``t0 + dt``."""


#: What the plant applies when commands stop coming (``timeout_behavior``).
SAFE_STOPS = ("hold", "damp", "zero")


def safe_stop_torque(model: Any, q: np.ndarray, v: np.ndarray, q_hold: np.ndarray,
                     behavior: str, bandwidth: float) -> np.ndarray:
    """The torque a driver applies when the controller's commands stop (a lost link).

    ``hold`` brings the arm back to ``q_hold`` (where the commands stopped) as a critically
    damped second-order system of natural frequency ω = ``bandwidth``: ``q̈ = ω² (q_hold - q)
    - 2 ω q̇`` (at rest, Coulomb friction may hold it short of ``q_hold``). From a speed ``v0`` the excursion stays below ``|v0| / (e ω)`` per joint (the
    peak of ``v0 t e^(-ω t)``), for any outage. ``damp`` brakes to rest wherever the arm is,
    ``q̈ = -ω q̇``: it stops within ``|v0| / ω``. Both go through the plant's own model (a
    driver knows its arm): ``τ = M(q) q̈ + h(q, q̇)``, friction included (left out, a joint's
    friction would reach the others through M^-1). ``zero`` applies no torque (the arm falls
    or coasts).

    Parameters
    ----------
    model : PlantModel
        The plant's model (its ``inverse`` dynamics).
    q, v, q_hold : ndarray, shape (n,)
        Position (rad), velocity (rad/s), position to hold (rad).
    behavior : {"hold", "damp", "zero"}
    bandwidth : float
        ω (rad/s), > 0.

    Returns
    -------
    ndarray, shape (n,) (N·m)
    """
    if behavior == "zero":
        return np.zeros_like(np.asarray(q, dtype=float))
    if behavior not in SAFE_STOPS:
        raise FtcParameterError("timeout_behavior", f"expected one of {', '.join(SAFE_STOPS)}, "
                                                    f"got {behavior!r}")
    w = float(bandwidth)
    if behavior == "hold":
        a = w * w * (q_hold - q) - 2.0 * w * v
    else:
        a = -w * v
    return model.inverse(q, v, a)


class PlantState(NamedTuple):
    """State of the simulated plant at sample ``k``."""

    k: int
    stamp_ns: int
    q: np.ndarray
    v: np.ndarray


@dataclass(frozen=True, eq=False)
class Plant:
    """The simulated arm with ZOH torque, disturbance and fixed-step RK4.

    Parameters
    ----------
    arm : PlantModel
        The actual arm: the two-link arm of eq. (49), or a URDF model with its changes.
    period_ns : int
        Control period (ns).
    substeps : int
        RK4 steps per period.
    q0, v0 : ndarray, shape (n,)
        Initial state.
    dist_amp : ndarray, shape (n,)
        Disturbance amplitude (N·m); ``τ_d = a sin(ω t)``.
    dist_omega : float
        Disturbance angular frequency ω (rad/s).
    sensor : SensorConfig
        Position quantization, noise and sampling-instant jitter.
    seed : int
        Seed of the sensor's random numbers. Sample ``k`` draws from a generator seeded with
        ``(seed, k)``, so the sequence does not depend on who asks or how often.
    """

    arm: PlantModel
    period_ns: int
    substeps: int
    q0: np.ndarray
    v0: np.ndarray
    dist_amp: np.ndarray
    dist_omega: float
    sensor: SensorConfig = SensorConfig()
    seed: int = 0

    @classmethod
    def from_params(cls, p: Mapping[str, Any]) -> Plant:
        """From a checked plant_simulator parameter set."""
        arm = build_node_objects("plant_simulator", p)["plant"]
        sensor = SensorConfig(int(p["sensor.counts_per_revolution"]), float(p["sensor.noise_std"]),
                              float(p["sensor.stamp_jitter"]))
        per = period_ns(p["rate_hz"])
        if not sensor.stamp_jitter < 0.5 * stamp_seconds(per):
            raise FtcParameterError("sensor.stamp_jitter",
                                    f"expected less than half the period "
                                    f"({0.5 * stamp_seconds(per):g} s), got {sensor.stamp_jitter!r}")
        return cls(arm, per, int(p["substeps"]),
                   np.asarray(p["initial_position"], float), np.asarray(p["initial_velocity"], float),
                   np.asarray(p["disturbance.amplitude"], float), float(p["disturbance.frequency"]),
                   sensor, int(p["sensor.seed"]))

    def stamp_of(self, k: int) -> int:
        """True sampling instant of sample ``k`` (ns): ``k T`` plus the jitter (none at k = 0)."""
        nominal = k * self.period_ns
        if self.sensor.stamp_jitter == 0.0 or k == 0:
            return nominal
        j = np.random.default_rng((self.seed, k, 0)).uniform(-1.0, 1.0)
        return nominal + int(round(j * self.sensor.stamp_jitter * NS))

    def measure(self, k: int, q: np.ndarray) -> np.ndarray:
        """Measured position of sample ``k``: true + noise, then encoder quantization (rad)."""
        s = self.sensor
        if s.noise_std == 0.0 and s.counts_per_rev == 0:
            return q
        if s.noise_std > 0.0:
            q = q + np.random.default_rng((self.seed, k, 1)).normal(0.0, s.noise_std, q.shape)
        return quantize(q, s.counts_per_rev)

    def init(self) -> PlantState:
        """State at k = 0, t = 0."""
        return PlantState(0, 0, self.q0.copy(), self.v0.copy())

    def step(self, state: PlantState, tau: np.ndarray) -> PlantState:
        """Integrate to the next sample with ``tau`` (N·m, shape (n,)) held (ZOH)."""
        nxt = self.stamp_of(state.k + 1)
        return self.advance(state, tau, nxt)

    def advance(self, state: PlantState, tau: np.ndarray, stamp_ns: int, *,
                k: int | None = None) -> PlantState:
        """Integrate from ``state`` to ``stamp_ns`` with ``tau`` held.

        The number of RK4 substeps scales with the length of the interval (at least one), so
        the step stays near ``period / substeps``. ``k`` is the sample index of the result
        (default ``state.k + 1``; a realtime plant splitting a period passes ``state.k``).
        """
        dt_ns = stamp_ns - state.stamp_ns
        if dt_ns <= 0:
            raise FtcParameterError("stamp", f"plant: cannot integrate backwards or by zero "
                                             f"({state.stamp_ns} -> {stamp_ns} ns)")
        nsub = max(1, int(round(self.substeps * dt_ns / self.period_ns)))
        q, v = self.arm.integrate(state.q, state.v, tau, stamp_seconds(state.stamp_ns),
                                  stamp_seconds(dt_ns), nsub, self.dist_amp, self.dist_omega)
        return PlantState(state.k + 1 if k is None else k, stamp_ns, q, v)


@dataclass
class SimResult:
    """Recorded closed-loop signals; every array has one row per sample ``k``.

    Attributes
    ----------
    stamp_ns : ndarray of int64, shape (N,)
    q, v : ndarray, shape (N, n)
        True position and velocity of the plant at the samples.
    q_meas : ndarray, shape (N, n)
        Measured position (after the sensor model).
    p1, p2 : ndarray, shape (N, n)
        Observer estimates at the samples.
    qd, vd, ad : ndarray, shape (N, n)
        Reference.
    tau : ndarray, shape (N, n)
        Torque applied over ``[t_k, t_{k+1})``.
    u : ndarray, shape (N, n)
        Commanded acceleration of the law.
    joints : list of str
    scenario : str
    tau_command : ndarray, shape (N, n), optional
        Torque commanded at sample ``k`` (equals ``tau`` unless the plant has a
        ``command_delay``); ``None`` means the same as ``tau``.
    waypoint_ns : ndarray of int64, shape (K,)
        ``reference_type: trajectory``: when the followed commands' points were due (a point
        a later command replaced before it was due is left out).
    waypoints : ndarray, shape (K, n)
        Their positions (rad), NaN for joints a command did not name.
    commands : list of (int, TrajectoryCommand)
        The trajectory commands given, with the stamp of the sample that took each in (ns).
    outcomes : list of (int, str or None)
        Per command, in order: that stamp, and None (accepted) or the refusal's message.
    """

    stamp_ns: np.ndarray
    q: np.ndarray
    v: np.ndarray
    q_meas: np.ndarray
    p1: np.ndarray
    p2: np.ndarray
    qd: np.ndarray
    vd: np.ndarray
    ad: np.ndarray
    tau: np.ndarray
    u: np.ndarray
    joints: list[str]
    scenario: str
    tau_command: np.ndarray | None = None
    waypoint_ns: np.ndarray = dataclass_field(default_factory=lambda: np.zeros(0, np.int64))
    waypoints: np.ndarray = dataclass_field(default_factory=lambda: np.zeros((0, 0)))
    commands: list[tuple[int, TrajectoryCommand]] = dataclass_field(default_factory=list)
    outcomes: list[tuple[int, str | None]] = dataclass_field(default_factory=list)

    @property
    def t(self) -> np.ndarray:
        """Sample times (s)."""
        return self.stamp_ns * 1e-9


Measure = Callable[[int, int, np.ndarray], np.ndarray]


def sample_count(scenario: ScenarioFile, duration: float) -> int:
    """Samples of :func:`simulate` over ``duration`` seconds: ``round(duration · rate) + 1``."""
    return int(round(duration * scenario.params["plant_simulator"]["rate_hz"])) + 1


#: The loops :func:`simulate` can run (its ``engine``).
ENGINES = ("auto", "compiled", "python")

#: A trajectory command and when it arrives (ns): it is taken in at the first sample stamped
#: later (-1: before the first sample).
TrajectoryEvent = tuple[int, TrajectoryCommand]


def simulate(scenario: ScenarioFile, duration: float, *,
             progress: Callable[[float], None] | None = None,
             measure: Measure | None = None,
             trajectories: Sequence[TrajectoryEvent] = (),
             on_outcome: Callable[[int, TrajectoryCommand, str | None], None] | None = None,
             engine: str = "auto") -> SimResult:
    """Run a scenario for ``duration`` seconds of simulated time.

    Parameters
    ----------
    scenario : ScenarioFile
        Checked parameters of the three nodes.
    duration : float
        Simulated time (s), > 0; ``round(duration * rate) + 1`` samples are recorded.
    progress : callable, optional
        Called with the fraction done, about 100 times.
    measure : callable, optional
        ``measure(k, stamp_ns, q) -> q_meas``, replacing the plant's sensor model
        (:meth:`Plant.measure`, from the ``sensor.*`` parameters).
    trajectories : sequence of (arrival_ns, TrajectoryCommand)
        With ``reference_type: trajectory``: the commands, each taken in at the first sample
        stamped after its arrival, with now = that sample's stamp, exactly as the node takes
        in what arrived between two measurements (:func:`~ftc_control.core.control.
        trajectory.follow`). A file's command arrives at -1 (before the first sample).
    on_outcome : callable, optional
        ``on_outcome(stamp_ns, command, refusal)`` for every command taken in (``refusal``
        None when accepted), e.g. to print what the node would log.
    engine : {"auto", "compiled", "python"}
        Which loop runs it. ``auto`` (the default): the compiled loop
        (:func:`ftc_control.core.simulation.compiled.run_compiled`, one numba kernel for the
        whole run) whenever it takes the simulation, else the Python loop; the cases it does
        not take are those :func:`~ftc_control.core.simulation.compiled.unsupported` names
        (trajectory following, a ``measure`` callback, a model without compiled kernels).
        ``compiled`` refuses those; ``python`` always runs the Python loop, the reference of
        the tests (both give the same numbers: tested to 1e-12 on every shipped scenario).

    Returns
    -------
    SimResult
    """
    if not (np.isfinite(duration) and duration > 0):
        raise FtcParameterError("duration", f"expected a positive number of seconds, got {duration!r}")
    if engine not in ENGINES:
        raise FtcParameterError("engine", f"expected one of {', '.join(ENGINES)}, got {engine!r}")
    parts = loop_parts(scenario)
    if trajectories and not parts.follows:
        raise FtcParameterError("reference_type", "trajectory commands need reference_type "
                                                  "'trajectory', got 'sine'")
    steps = sample_count(scenario, duration)
    if engine != "python":
        why = unsupported(parts.plant, parts.observer, parts.nominal_obs, parts.controller,
                          parts.reference, parts.follows, measure)
        if why is None:
            run = run_compiled(parts.plant, parts.observer, parts.nominal_obs, parts.controller,
                               parts.reference, parts.measured_velocity, parts.command_delay,
                               steps, progress)
            return SimResult(joints=parts.joints, scenario=parts.scenario,
                             waypoints=np.zeros((0, parts.plant.q0.shape[0])), **run._asdict())
        if engine == "compiled":
            raise FtcParameterError("engine", f"the compiled loop does not take {why}")
    return python_loop(parts, steps, progress=progress, measure=measure,
                       trajectories=trajectories, on_outcome=on_outcome)


class LoopParts(NamedTuple):
    """The core objects of one closed loop, built from a scenario as the nodes build theirs."""

    plant: Plant
    observer: Any                  # VelocityObserver or KalmanObserver
    nominal_obs: RobotModel | None  # the observer's model for U (None: kalman without it)
    controller: Controller
    reference: SineReference
    trajectory: Any                # the controller's trajectory configuration
    follows: bool                  # reference_type: trajectory
    measured_velocity: bool
    command_delay: int
    joints: list[str]
    scenario: str


def loop_parts(scenario: ScenarioFile) -> LoopParts:
    """The plant, observer, controller and reference of ``scenario`` (raises
    FtcParameterError for what the offline loop cannot run)."""
    pp = scenario.params["plant_simulator"]
    po = scenario.params["velocity_observer"]
    pc = scenario.params["ftc_controller"]
    plant = Plant.from_params(pp)
    obs_objs = build_node_objects("velocity_observer", po)
    observer: Any
    if "kalman" in obs_objs:
        observer = KalmanObserver(obs_objs["kalman"])
    elif "observer" in obs_objs:
        observer = VelocityObserver(obs_objs["observer"])
    else:
        raise FtcParameterError("observer_type", "the offline simulator runs the observers "
                                                 "(27)/(43) and kalman; got model_free")
    nominal_obs = obs_objs.get("nominal")   # None: kalman without the model's input
    cobj = build_node_objects("ftc_controller", pc)
    controller = Controller(cobj["controller"], cobj["nominal"])
    reference: SineReference = cobj["reference"]
    follows = pc["reference_type"] == "trajectory"
    if plant.period_ns != period_ns(pc["rate_hz"]):
        raise FtcParameterError("rate_hz", "plant and controller disagree on rate_hz")
    return LoopParts(plant, observer, nominal_obs, controller, reference, cobj["trajectory"],
                     follows, pc["velocity_source"] == "measured", int(pp["command_delay"]),
                     list(pp["joints"]), str(pc["scenario"]))


def python_loop(parts: LoopParts, steps: int, *,
                progress: Callable[[float], None] | None = None,
                measure: Measure | None = None,
                trajectories: Sequence[TrajectoryEvent] = (),
                on_outcome: Callable[[int, TrajectoryCommand, str | None], None] | None = None
                ) -> SimResult:
    """The closed loop in Python, one sample at a time: the reference of the compiled loop's
    tests, and what runs what the compiled loop does not take (:func:`simulate`'s
    ``engine``). Arguments as for :func:`simulate`; ``steps`` samples."""
    plant, observer, nominal_obs, controller, reference = parts[:5]
    traj_cfg, follows, measured_velocity = parts.trajectory, parts.follows, \
        parts.measured_velocity
    events = sorted(trajectories, key=lambda e: e[0])
    follower = FollowerState()
    taken = 0
    wp_t: list[np.ndarray] = []
    wp_q: list[np.ndarray] = []
    commands: list[tuple[int, TrajectoryCommand]] = []
    outcomes: list[tuple[int, str | None]] = []

    n = plant.q0.shape[0]
    rec = {key: np.empty((steps, n)) for key in
           ("q", "v", "q_meas", "p1", "p2", "qd", "vd", "ad", "tau", "u")}
    # one local name per record: the loop's bookkeeping is a good part of a step's cost
    r_q, r_v, r_qm, r_p1, r_p2, r_qd, r_vd, r_ad, r_tau, r_u = rec.values()
    stamps = np.empty(steps, dtype=np.int64)
    tau_cmd = np.empty((steps, n))
    state = plant.init()
    obs = None
    ctl_state = None
    pending: deque[np.ndarray] = deque([np.zeros(n)] * parts.command_delay)
    every = max(1, steps // 100)
    t_prev = None
    for k in range(steps):
        t = stamp_seconds(state.stamp_ns)
        qm = plant.measure(k, state.q) if measure is None else measure(k, state.stamp_ns, state.q)
        obs = observer.init(t, qm) if obs is None else observer.step(obs, t, qm)
        if follows:
            batch = []
            while taken < len(events) and events[taken][0] < state.stamp_ns:
                batch.append(events[taken][1])
                taken += 1
            fstep = follow(follower, state.stamp_ns, qm, batch, traj_cfg)
            follower = fstep.state
            qd, vd, ad = fstep.qd, fstep.vd, fstep.ad
            for out in fstep.outcomes:
                commands.append((state.stamp_ns, out.command))
                outcomes.append((state.stamp_ns, None if out.error is None else str(out.error)))
                if out.trajectory is not None:
                    _keep_waypoints(wp_t, wp_q, out.trajectory)
                if on_outcome is not None:
                    on_outcome(state.stamp_ns, out.command,
                               None if out.error is None else str(out.error))
        else:
            qd, vd, ad = reference(t)
        vel = state.v if measured_velocity else obs.p2
        # the implicit law plans over the coming hold interval; the last true step predicts it
        dt: float | None = None if t_prev is None else t - t_prev
        t_prev = t
        tau, u, ctl_state = controller.step(ctl_state, qm, vel, qd, vd, ad, dt)
        if nominal_obs is not None:
            obs = observer.with_input(obs, commanded_acceleration(nominal_obs, qm, obs.p2, tau))
        pending.append(tau)
        applied = pending.popleft()
        tau_cmd[k] = tau
        stamps[k] = state.stamp_ns
        r_q[k] = state.q
        r_v[k] = state.v
        r_qm[k] = qm
        r_p1[k] = obs.p1
        r_p2[k] = obs.p2
        r_qd[k] = qd
        r_vd[k] = vd
        r_ad[k] = ad
        r_tau[k] = applied
        r_u[k] = u
        if k + 1 < steps:
            state = plant.step(state, applied)
        if progress is not None and (k % every == 0 or k + 1 == steps):
            progress((k + 1) / steps)
    return SimResult(stamp_ns=stamps, joints=parts.joints, scenario=parts.scenario,
                     tau_command=tau_cmd,
                     waypoint_ns=np.concatenate(wp_t) if wp_t else np.zeros(0, np.int64),
                     waypoints=np.concatenate(wp_q) if wp_q else np.zeros((0, n)),
                     commands=commands, outcomes=outcomes, **rec)


def _keep_waypoints(times: list[np.ndarray], positions: list[np.ndarray], traj: Any) -> None:
    """Drop the waypoints a newly accepted trajectory replaced (due after its splice
    instant), then add its own."""
    for i, t in enumerate(times):
        keep = t <= traj.splice_ns
        times[i], positions[i] = t[keep], positions[i][keep]
    times.append(np.asarray(traj.waypoint_ns, dtype=np.int64))
    positions.append(np.asarray(traj.waypoints, dtype=float))
