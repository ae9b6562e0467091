"""The estimator step of offline observation: accepted samples in, estimates out.

The params file is turned into an :class:`ObserverSettings`; :func:`observe` runs
the time base (:mod:`ftc_control.core.observers.timebase`) over the instants and positions
of a whole log, hands the accepted samples (:class:`Samples`) to one estimator,
and checks what comes back. The decisions and the numbers are those the live
``velocity_observer`` node makes sample by sample.

Estimators
----------
An estimator is a function ``estimate(settings, samples, progress) -> (p1, p2)``
(:data:`Estimator`); :data:`ESTIMATORS` maps each ``observer_type`` to one, and
:func:`register_estimator` adds another (a Kalman filter, an observer on a URDF
model). It gets the accepted samples only, in order, with the resets the time
base decided, the measured efforts beside the positions (JointState ``effort`` or
CSV columns, when the log has them) and the torque commands of the log; it
returns finite estimates, one row per accepted sample. Nothing else changes
when one is added: reading, the time base, the output bag and ``ftc observe``
stay as they are.

``observer_type: model_free``
    The model-free observer of :mod:`ftc_control.core.observers.differentiator`: the paper's
    (27)/(43) with F̂ = 0 (order 1) or Levant's second-order differentiator
    (order 2), implicit discretization on the true steps. It runs in compiled
    batches (:func:`ftc_control.core.observers.differentiator.run_chunk`).
``observer_type: finite_time`` / ``sliding_mode``
    The model-based observers (27) / (43) of :mod:`ftc_control.core.observers.model_based`, with
    F̂ = U = M0(q)^-1 (τ - h0(q, p̂2)) (the paper's (26) when τ comes from (22)/(42)),
    computed from the torque command in effect at each sample
    (:func:`ftc_control.core.observers.model_based.commanded_acceleration`), held over the next
    step. Without torques F̂ = 0 (the caller is told so).
``observer_type: kalman``
    The per-joint Kalman filter of :mod:`ftc_control.core.observers.kalman`: in compiled batches
    (:func:`ftc_control.core.observers.kalman.run_chunk`), or, with ``kalman.model_input``, sample
    by sample with the same F̂ = U input as (27)/(43). It also reports, per joint, the
    steps where its manoeuvre gate acted.

Parameters of ``model_free``
----------------------------
The ``velocity_observer`` table of :mod:`ftc_control.core.simulation.scenario` has the
parameters of the model-free observer too (``order``, ``accel_bound``, ``beta3``,
the wider ranges of ``beta1``/``beta2``, ``l3``). Gains: ``l1``, ``l2`` (and
``l3`` at order 2) as given; at order 1 without ``l1``/``l2``, Levant's rule from
``accel_bound`` (:func:`ftc_control.core.observers.differentiator.gains_for_bound`, see
docs/observer_tuning.md). Exponents not given take the differentiator's defaults
for the order (super-twisting at order 1).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, NamedTuple

import numpy as np

from ftc_control.core.observers import differentiator as D
from ftc_control.core.observers import kalman as KF
from ftc_control.core.simulation import scenario as S
from ftc_control.core.observers import timebase as T
from ftc_control.core.observers.model_based import (ObserverConfig, VelocityObserver,
                                      commanded_acceleration)
from ftc_control.errors import FtcInputError, FtcParameterError

__all__ = ["ObserverSettings", "Estimates", "Samples", "Estimator", "ESTIMATORS",
           "settings_from_values", "load_observer_settings", "observe", "plan_summary",
           "register_estimator", "estimator_for", "model_free", "model_based", "kalman"]

NODE = "velocity_observer"

_TABLE_BY_NAME = {s.name: s for s in S.OBSERVER}


@dataclass(frozen=True, eq=False)
class ObserverSettings:
    """What the observer needs, from a params file.

    Attributes
    ----------
    observer_type : str
        ``finite_time``, ``sliding_mode`` or ``model_free``.
    joints : tuple of str, length n
        Joints to estimate, in this order (matched by name in the input).
    timebase : TimebaseConfig
        The time base (``max_gap``, repeated samples, clock recovery; ``auto`` resolved
        by ``timing_mode``).
    differentiator : DifferentiatorConfig or None
        The model-free observer (``model_free`` only).
    observer : ObserverConfig or None
        Observer (27) or (43) (those types only).
    nominal : RobotModel or None
        The nominal model M0, h0 that turns the torque into F̂ = U ((27), (43), and
        ``kalman`` with ``kalman.model_input``).
    kalman : KalmanConfig or None
        The Kalman filter (``kalman`` only).
    params : dict
        The checked flat parameter values that were given (or defaulted).
    """

    observer_type: str
    joints: tuple[str, ...]
    timebase: T.TimebaseConfig
    differentiator: D.DifferentiatorConfig | None = None
    observer: ObserverConfig | None = None
    nominal: Any = None
    params: dict[str, Any] = field(default_factory=dict)
    kalman: KF.KalmanConfig | None = None

    @property
    def model_based(self) -> bool:
        """True when the observer takes F̂ = U from the torque command (a nominal model:
        (27), (43), the Kalman filter with ``kalman.model_input``)."""
        return self.nominal is not None


def settings_from_values(values: Mapping[str, Any],
                         base_dirs: tuple[Path, ...] = ()) -> ObserverSettings:
    """Validate the flat parameters of ``velocity_observer`` and build its objects.

    Parameters
    ----------
    values : mapping
        ``{dotted_name: value}`` as given (shared ``/**`` keys merged in).
    base_dirs : tuple of Path
        Where a relative ``urdf_path`` is looked for first (the params file's folder).

    Returns
    -------
    ObserverSettings

    Raises
    ------
    FtcParameterError
        Naming the first offending parameter.
    """
    # the very checks and objects of the velocity_observer node (one code path)
    checked = S.validate_node(NODE, values, base_dirs)
    objects = S.build_node_objects(NODE, checked)
    return ObserverSettings(checked["observer_type"], tuple(checked["joints"]),
                            objects["timebase"],
                            differentiator=objects.get("differentiator"),
                            observer=objects.get("observer"), nominal=objects.get("nominal"),
                            params=checked, kalman=objects.get("kalman"))


def load_observer_settings(path: str | Path) -> ObserverSettings:
    """Read the ``velocity_observer`` parameters of a ROS 2 params file.

    Keys under ``/**`` that the observer knows are merged in first; other nodes'
    sections (a whole scenario file) are ignored.

    Parameters
    ----------
    path : str or Path
        Params file, e.g. ``config/ur10e_observer.yaml``.

    Returns
    -------
    ObserverSettings

    Raises
    ------
    FtcParameterError
        Missing or unreadable file, not YAML, no ``velocity_observer`` section, or a
        bad parameter (the message names it).
    """
    p = Path(path)
    doc = S.read_params_file(p)
    if not isinstance(doc, Mapping):
        raise FtcParameterError("params", f"{p}: expected a ROS 2 params file (a mapping of "
                                          f"node names), got {type(doc).__name__}")
    key = S.node_key(doc, NODE)
    if key is None:
        raise FtcParameterError("params", f"{p}: no '{NODE}:' section (sections: "
                                          f"{sorted(map(str, doc))})")
    values = {k: v for k, v in S.node_section(doc, "/**", p).items() if k in _TABLE_BY_NAME}
    values.update(S.node_section(doc, key, p))
    return settings_from_values(values, (p.resolve().parent,))


class Estimates(NamedTuple):
    """Result of :func:`observe` (M accepted samples out of N).

    Attributes
    ----------
    samples : numpy.ndarray of intp, shape (M,)
        Input sample of each estimate (skipped samples have none).
    p1 : numpy.ndarray, shape (M, n)
        Estimated positions p̂1 [rad], finite.
    p2 : numpy.ndarray, shape (M, n)
        Estimated velocities p̂2 [rad/s], finite.
    plan : timebase.Plan
        The time base's decision for every input sample, shape (N,).
    gated : numpy.ndarray of int, shape (n,), or None
        Kalman filter: steps per joint where its manoeuvre gate acted.
    """

    samples: np.ndarray
    p1: np.ndarray
    p2: np.ndarray
    plan: T.Plan
    gated: np.ndarray | None = None

    def tally(self, q: Any) -> T.Tally:
        """What the time base skipped, repaired and reset (``q``: the input positions)."""
        return T.tally_of(self.plan, q, self.gated)


@dataclass(frozen=True, eq=False)
class Samples:
    """What an estimator gets: the M samples the time base accepted, in order.

    Attributes
    ----------
    t : numpy.ndarray, shape (M,)
        Instants the estimator steps on [s], strictly increasing between resets (the
        stamps, or the recovered clock's instants where the time base repaired them).
    q : numpy.ndarray, shape (M, n)
        Measured positions [rad], finite, in the order of ``settings.joints``.
    reset : numpy.ndarray of bool, shape (M,)
        Start afresh at this sample (the first one, a backward jump, a long gap).
    effort : numpy.ndarray, shape (M, n), or None
        Measured joint efforts at the samples [N·m] (JointState ``effort``, CSV
        columns), NaN where a sample has none; None when the log has none.
    tau_t, tau : numpy.ndarray, shapes (K,) and (K, n), or None
        Torque commands [N·m] and their instants [s], ascending and finite (the
        log's ``/ftc_controller/torque``); None when the log has none.
    batch : int
        Samples per batch between progress reports (a hint; results must not
        depend on it).
    """

    t: np.ndarray
    q: np.ndarray
    reset: np.ndarray
    effort: np.ndarray | None = None
    tau_t: np.ndarray | None = None
    tau: np.ndarray | None = None
    batch: int = 65536
    t_raw: np.ndarray | None = None

    @property
    def stamps(self) -> np.ndarray:
        """The samples' own instants (stamps) [s], shape (M,): what torque commands,
        which carry the stamp of the sample they answer, are matched against."""
        return self.t if self.t_raw is None else self.t_raw


#: ``estimate(settings, samples, progress) -> (p1, p2)``, shapes (M, n) each (or
#: ``(p1, p2, info)`` with a dict ``info``; ``info["gated"]``: the Kalman filter's gate
#: count per joint).
Estimator = Callable[[ObserverSettings, Samples, Callable[[float], None] | None],
                     tuple[Any, ...]]


def model_based(settings: ObserverSettings, samples: Samples,
                progress: Callable[[float], None] | None = None
                ) -> tuple[np.ndarray, np.ndarray]:
    """Observer (27) or (43) with F̂ = U of (26) from the torques.

    Parameters
    ----------
    settings : ObserverSettings
        A model-based type (``finite_time``, ``sliding_mode``), or ``kalman`` with
        ``kalman.model_input`` (the same input, to the filter).
    samples : Samples
        The torque of each sample gives F̂ = U = M0(q)^-1 (τ - h0(q, p̂2)) for the next
        step. ``torque_source: topic`` (default): the newest command stamped at or before
        the sample; ``torque_source: effort``: the sample's own measured effort (a robot
        that publishes its joint torques), the last finite one where a sample has none.
        No torque at all: F̂ = 0.
    progress : callable, optional

    Returns
    -------
    p1, p2 : numpy.ndarray, shape (M, n)
        Estimated positions [rad] and velocities [rad/s].
    """
    obs: Any
    if settings.kalman is not None:
        obs = KF.KalmanObserver(settings.kalman)
    elif settings.observer is not None:
        obs = VelocityObserver(settings.observer)
    else:
        raise FtcParameterError("observer_type", f"'{settings.observer_type}' has no "
                                                 "model-based observer configuration")
    t, q, reset, tau_t, tau = samples.t, samples.q, samples.reset, samples.tau_t, samples.tau
    m, n = q.shape
    p1 = np.empty((m, n))
    p2 = np.empty((m, n))
    if settings.params.get("torque_source") == "effort":
        tau, which = _held_efforts(samples.effort, m, n)
    elif tau is not None and tau_t is not None and tau.shape[0]:
        # torque in effect at each sample: the newest command stamped at or before it
        which = np.searchsorted(tau_t, samples.stamps, side="right") - 1
    else:
        which = np.full(m, -1)
    zero = np.zeros(n)
    state = None
    every = max(1, min(samples.batch, m // 100))
    for k in range(m):
        if reset[k] or state is None:
            state = obs.init(t[k], q[k])
        else:
            state = obs.step(state, t[k], q[k])
        p1[k] = state.p1
        p2[k] = state.p2
        j = which[k]
        if j < 0 or tau is None:
            u = zero
        else:  # F̂ = U = M0^-1 (τ - h0(q, p̂2)) of (26), held over the next step
            u = commanded_acceleration(settings.nominal, q[k], state.p2, tau[j])
        state = obs.with_input(state, u)
        if progress is not None and k % every == 0:
            progress(k / m)
    return p1, p2


def _held_efforts(effort: np.ndarray | None, m: int, n: int
                  ) -> tuple[np.ndarray | None, np.ndarray]:
    """torque_source effort: each sample's row of ``effort``, or the last finite one before
    it (index -1: none yet, F̂ = 0); as the node holds U over samples without efforts."""
    if effort is None:
        return None, np.full(m, -1)
    ok = np.isfinite(effort).all(axis=1)
    last = np.where(ok, np.arange(m), -1)
    return effort, np.maximum.accumulate(last) if m else last


def model_free(settings: ObserverSettings, samples: Samples,
               progress: Callable[[float], None] | None = None
               ) -> tuple[np.ndarray, np.ndarray]:
    """The model-free observer (F̂ = 0 in (27)/(43), or order 2), in compiled batches.

    Parameters
    ----------
    settings : ObserverSettings
        ``observer_type: model_free``.
    samples : Samples
        Efforts and torques are not used.
    progress : callable, optional

    Returns
    -------
    p1, p2 : numpy.ndarray, shape (M, n)
        Estimated positions [rad] and velocities [rad/s].
    """
    cfg = settings.differentiator
    if cfg is None:
        raise FtcParameterError("observer_type", f"'{settings.observer_type}' has no "
                                                 "model-free observer configuration")
    tk, qk, rk = samples.t, samples.q, samples.reset
    m, n = qk.shape
    p1 = np.empty((m, n))
    p2 = np.empty((m, n))
    size = max(1, int(samples.batch))
    state = None
    for a in range(0, m, size):
        b = min(m, a + size)
        start = None if state is None else (float(tk[a - 1]), state)
        p1[a:b], p2[a:b], state = D.run_chunk(cfg, tk[a:b], qk[a:b], reset=rk[a:b],
                                              start=start)
        if progress is not None:
            progress(b / m)
    return p1, p2


def kalman(settings: ObserverSettings, samples: Samples,
           progress: Callable[[float], None] | None = None
           ) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
    """The per-joint Kalman filter, in compiled batches (with the model's input: per sample).

    Parameters
    ----------
    settings : ObserverSettings
        ``observer_type: kalman``.
    samples : Samples
        Torques are used with ``kalman.model_input`` (:func:`model_based`'s path).
    progress : callable, optional

    Returns
    -------
    p1, p2 : numpy.ndarray, shape (M, n)
        Estimated positions [rad] and velocities [rad/s].
    info : dict
        ``gated``: steps per joint where the manoeuvre gate acted.
    """
    cfg = settings.kalman
    if cfg is None:
        raise FtcParameterError("observer_type", f"'{settings.observer_type}' has no Kalman "
                                                 "filter configuration")
    if settings.nominal is not None and np.any(cfg.arrays["g"] > 0):
        p1, p2 = model_based(settings, samples, progress)
        return p1, p2, {}
    # no model input, or its gain 0 on every joint (ftc tune-observer found the model's
    # acceleration no help): the compiled batches, the same numbers as stepping with γU = 0
    tk, qk, rk = samples.t, samples.q, samples.reset
    m, n = qk.shape
    p1 = np.empty((m, n))
    p2 = np.empty((m, n))
    gated = np.zeros(n, dtype=np.int64)
    size = max(1, int(samples.batch))
    state = None
    for a in range(0, m, size):
        b = min(m, a + size)
        start = None if state is None else (float(tk[a - 1]), state)
        p1[a:b], p2[a:b], state, g = KF.run_chunk(cfg, tk[a:b], qk[a:b], reset=rk[a:b],
                                                  start=start)
        gated += g
        if progress is not None:
            progress(b / m)
    return p1, p2, {"gated": gated}


#: The estimator of each ``observer_type`` (see :func:`register_estimator`).
ESTIMATORS: dict[str, Estimator] = {
    "model_free": model_free,
    "finite_time": model_based,
    "sliding_mode": model_based,
    "kalman": kalman,
}


def register_estimator(observer_type: str, estimator: Estimator) -> None:
    """Make ``estimator`` the one :func:`observe` runs for ``observer_type``.

    Parameters
    ----------
    observer_type : str
        A value of the ``observer_type`` parameter (the table of
        :mod:`ftc_control.core.simulation.scenario` must accept it, and
        ``scenario.build_node_objects`` build what the estimator needs).
    estimator : Estimator
    """
    ESTIMATORS[observer_type] = estimator


def estimator_for(settings: ObserverSettings) -> Estimator:
    """The estimator registered for ``settings.observer_type``.

    Raises
    ------
    FtcParameterError
        If none is registered (naming the types that have one).
    """
    try:
        return ESTIMATORS[settings.observer_type]
    except KeyError:
        raise FtcParameterError("observer_type", f"no offline estimator for "
                                                 f"'{settings.observer_type}' (have: "
                                                 f"{sorted(ESTIMATORS)})") from None


def _torques(tau_t: Any, tau: Any, n: int) -> tuple[np.ndarray | None, np.ndarray | None]:
    if tau is None:
        return None, None
    tt = np.asarray(tau_t, dtype=np.float64)
    tq = np.asarray(tau, dtype=np.float64)
    if tt.ndim != 1 or tq.shape != (tt.size, n):
        raise FtcInputError(f"tau_t, tau: expected shapes (K,) and (K, {n}), got "
                            f"{tt.shape} and {tq.shape}")
    ok = np.isfinite(tt) & np.isfinite(tq).all(axis=1)
    tt, tq = tt[ok], tq[ok]
    order = np.argsort(tt, kind="stable")
    return tt[order], tq[order]


def observe(settings: ObserverSettings, t: Any, q: Any, *, effort: Any = None,
            tau_t: Any = None, tau: Any = None, chunk: int = 65536,
            progress: Callable[[float], None] | None = None,
            estimator: Estimator | None = None) -> Estimates:
    """Run the time base and an estimator over a whole log.

    Parameters
    ----------
    settings : ObserverSettings
    t : array_like, shape (N,)
        Instant of each sample [s]: its header stamp, or its receive time where the
        stamp is not set (the caller resolves that). Non-finite instants and repeated
        instants (and, with ``repeated_samples: skip``, repeated positions) are skipped,
        backward jumps and gaps longer than ``max_gap`` reset, host stamps are replaced
        by the recovered clock's instants (``clock_recovery``;
        :mod:`ftc_control.core.observers.timebase`).
    q : array_like, shape (N, n)
        Measured positions [rad] in the order of ``settings.joints``; rows with a
        non-finite value are skipped.
    effort : array_like, shape (N, n), optional
        Measured efforts [N·m] beside the positions (NaN where a sample has none);
        passed on to the estimator at the accepted samples.
    tau_t, tau : array_like, shapes (K,) and (K, n), optional
        Torque commands [N·m] and their instants [s]: at each sample the newest
        command stamped at or before it gives F̂ for the next step (model-based
        observers). Without them F̂ = 0.
    chunk : int
        Samples per batch (between progress reports); the result does not depend
        on it.
    progress : callable, optional
        Called with the fraction done, in [0, 1].
    estimator : Estimator, optional
        Default: the one registered for ``settings.observer_type``
        (:data:`ESTIMATORS`).

    Returns
    -------
    Estimates

    Raises
    ------
    FtcInputError
        Wrong shapes, or an estimate that is not finite (a diverging observer: the
        message names the instant and suggests the gains).
    """
    tv = np.ascontiguousarray(np.asarray(t, dtype=np.float64))
    qv = np.ascontiguousarray(np.asarray(q, dtype=np.float64))
    n = len(settings.joints)
    if tv.ndim != 1 or qv.shape != (tv.size, n):
        raise FtcInputError(f"t, q: expected shapes (N,) and (N, {n}) for the joints "
                            f"{list(settings.joints)}, got {tv.shape} and {qv.shape}")
    ev = None
    if effort is not None:
        ev = np.asarray(effort, dtype=np.float64)
        if ev.shape != qv.shape:
            raise FtcInputError(f"effort: expected shape {qv.shape} like q, got {ev.shape}")
    run = estimator_for(settings) if estimator is None else estimator
    # receive_times = t: the caller has already put receive times where stamps are unset
    plan = T.plan(settings.timebase, tv, tv, qv)
    index = np.flatnonzero(plan.action != T.SKIP)
    tt, tq = _torques(tau_t, tau, n)
    samples = Samples(t=plan.t[index], q=np.ascontiguousarray(qv[index]),
                      reset=plan.action[index] == T.RESET,
                      effort=None if ev is None else np.ascontiguousarray(ev[index]),
                      tau_t=tt, tau=tq, batch=max(1, int(chunk)), t_raw=tv[index])
    m = index.size
    result = run(settings, samples, progress)
    p1, p2 = result[0], result[1]
    info = result[2] if len(result) > 2 else {}
    p1 = np.asarray(p1, dtype=np.float64)
    p2 = np.asarray(p2, dtype=np.float64)
    if p1.shape != (m, n) or p2.shape != (m, n):
        raise FtcInputError(f"the {settings.observer_type} estimator returned shapes "
                            f"{p1.shape} and {p2.shape}, expected ({m}, {n}) each")
    bad = ~(np.isfinite(p1).all(axis=1) & np.isfinite(p2).all(axis=1))
    if bad.any():
        k = int(np.argmax(bad))
        raise FtcInputError(f"the {settings.observer_type} observer diverged: non-finite "
                            f"estimate at t = {float(samples.t[k])!r} s (input sample "
                            f"{int(index[k])}); lower the gains or check the input")
    if progress is not None:
        progress(1.0)
    gated = info.get("gated") if isinstance(info, Mapping) else None
    return Estimates(index, p1, p2, plan,
                     None if gated is None else np.asarray(gated, dtype=np.int64))


def plan_summary(plan: T.Plan, *, first: int = 3, origin: float = 0.0) -> list[str]:
    """One line per time-base event kind: count and the first few instants.

    Parameters
    ----------
    plan : timebase.Plan
    first : int
        How many instants to list per kind.
    origin : float
        Subtracted from the instants shown [s].

    Returns
    -------
    list of str
        E.g. ``"stamp jumped backwards: 2 (estimator reset) at t = 1.2, 3.4 s"``;
        empty when every sample was a plain step (the first sample is not listed).
    """
    lines = []
    for code in range(T.R_DUPLICATE, len(T.REASONS)):
        at = np.flatnonzero(plan.reason == code)
        if not at.size:
            continue
        what = "estimator reset" if code in (T.R_BACKWARDS, T.R_GAP) else "skipped"
        t_raw = plan.t if plan.t_raw is None else plan.t_raw
        shown = ", ".join(f"{t_raw[k] - origin:.6f}" for k in at[:first])
        more = ", ..." if at.size > first else ""
        lines.append(f"{T.REASONS[code]}: {at.size} ({what}) at t = {shown}{more} s")
    return lines
