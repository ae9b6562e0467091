"""The velocity observer over a whole recorded log: arrays in, estimates out.

This is the computation behind ``ftc observe`` without any file or command-line
handling: the params file is turned into an :class:`ObserverSettings`, and
:func:`observe` runs the time base (:mod:`ftc_control.core.timebase`) and the
observer over arrays of instants and positions, with the same decisions and the
same numbers as the live ``velocity_observer`` node would make sample by sample.

Observers
---------
``observer_type: model_free``
    The model-free observer of :mod:`ftc_control.core.differentiator`: the paper's
    (27)/(43) with F̂ = 0 (order 1) or Levant's second-order differentiator
    (order 2), implicit discretization on the true steps. It runs in compiled
    batches (:func:`ftc_control.core.differentiator.run_chunk`).
``observer_type: finite_time`` / ``sliding_mode``
    The model-based observers (27) / (43) of :mod:`ftc_control.core.observe`, with
    F̂ = U = M0(q)^-1 (τ - h0(q, p̂2)) (the paper's (26) when τ comes from (22)/(42)),
    computed from the torque command in effect at each sample
    (:func:`ftc_control.core.observe.commanded_acceleration`), held over the next
    step. Without torques F̂ = 0 (the caller is told so).

Parameters of ``model_free``
----------------------------
:data:`MODEL_FREE_ROWS` lists the parameters that the ``velocity_observer`` table
of :mod:`ftc_control.core.scenario` does not have (``order``, ``accel_bound``,
``beta3``) and those whose range is wider for the model-free observer than for
(27)/(43) (``beta1`` in (0, 1], ``beta2`` in [0, 1], ``l3`` as the gain of the
third state at order 2). Gains: ``l1``, ``l2`` (and ``l3`` at order 2) as given;
at order 1 without ``l1``/``l2``, Levant's rule from ``accel_bound``
(:func:`ftc_control.core.differentiator.gains_for_bound`, see
docs/observer_tuning.md). Exponents not given take the differentiator's
defaults for the order (super-twisting at order 1).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, NamedTuple

import numpy as np

from ftc_control.core import differentiator as D
from ftc_control.core import scenario as S
from ftc_control.core import timebase as T
from ftc_control.core.observe import (ObserverConfig, VelocityObserver,
                                      commanded_acceleration)
from ftc_control.errors import FtcInputError, FtcParameterError

__all__ = ["ObserverSettings", "Estimates", "settings_from_values",
           "load_observer_settings", "observe", "plan_summary"]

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
        ``max_gap`` of the time base.
    differentiator : DifferentiatorConfig or None
        The model-free observer (``model_free`` only).
    observer : ObserverConfig or None
        Observer (27) or (43) (model-based types only).
    nominal : RobotModel or None
        The observer's nominal model M0, h0 (model-based types only).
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

    @property
    def model_based(self) -> bool:
        """True for (27)/(43) with the nominal model."""
        return self.observer_type != "model_free"


def settings_from_values(values: Mapping[str, Any]) -> ObserverSettings:
    """Validate the flat parameters of ``velocity_observer`` and build its objects.

    Parameters
    ----------
    values : mapping
        ``{dotted_name: value}`` as given (shared ``/**`` keys merged in).

    Returns
    -------
    ObserverSettings

    Raises
    ------
    FtcParameterError
        Naming the first offending parameter.
    """
    # the very checks and objects of the velocity_observer node (one code path)
    checked = S.validate_node(NODE, values)
    objects = S.build_node_objects(NODE, checked)
    return ObserverSettings(checked["observer_type"], tuple(checked["joints"]),
                            T.TimebaseConfig(max_gap=checked["max_gap"]),
                            differentiator=objects.get("differentiator"),
                            observer=objects.get("observer"), nominal=objects.get("nominal"),
                            params=checked)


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
    if NODE not in doc:
        raise FtcParameterError("params", f"{p}: no '{NODE}:' section (sections: "
                                          f"{sorted(map(str, doc))})")
    values = {k: v for k, v in S.node_section(doc, "/**", p).items() if k in _TABLE_BY_NAME}
    values.update(S.node_section(doc, NODE, p))
    return settings_from_values(values)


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
    """

    samples: np.ndarray
    p1: np.ndarray
    p2: np.ndarray
    plan: T.Plan


def _model_based(settings: ObserverSettings, t: np.ndarray, q: np.ndarray, reset: np.ndarray,
                 tau_t: np.ndarray | None, tau: np.ndarray | None,
                 progress: Callable[[float], None] | None) -> tuple[np.ndarray, np.ndarray]:
    assert settings.observer is not None
    obs = VelocityObserver(settings.observer)
    m, n = q.shape
    p1 = np.empty((m, n))
    p2 = np.empty((m, n))
    if tau is not None and tau_t is not None and tau.shape[0]:
        # torque in effect at each sample: the newest command stamped at or before it
        which = np.searchsorted(tau_t, t, side="right") - 1
    else:
        which = np.full(m, -1)
    zero = np.zeros(n)
    state = None
    every = max(1, m // 100)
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


def observe(settings: ObserverSettings, t: Any, q: Any, *, tau_t: Any = None,
            tau: Any = None, chunk: int = 65536,
            progress: Callable[[float], None] | None = None) -> Estimates:
    """Run the time base and the observer over a whole log.

    Parameters
    ----------
    settings : ObserverSettings
    t : array_like, shape (N,)
        Instant of each sample [s]: its header stamp, or its receive time where the
        stamp is not set (the caller resolves that). Non-finite instants and repeated
        instants are skipped, backward jumps and gaps longer than ``max_gap`` reset
        (:mod:`ftc_control.core.timebase`).
    q : array_like, shape (N, n)
        Measured positions [rad] in the order of ``settings.joints``; rows with a
        non-finite value are skipped.
    tau_t, tau : array_like, shapes (K,) and (K, n), optional
        Torque commands [N·m] and their instants [s] (ascending), model-based
        observers only: at each sample the newest command stamped at or before it
        gives F̂ for the next step. Without them F̂ = 0.
    chunk : int
        Samples per compiled batch of the model-free observer (between progress
        reports); the result does not depend on it.
    progress : callable, optional
        Called with the fraction done, in [0, 1].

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
    # receive_times = t: the caller has already put receive times where stamps are unset
    plan = T.plan(settings.timebase, tv, tv, qv)
    index = np.flatnonzero(plan.action != T.SKIP)
    tk = tv[index]
    qk = np.ascontiguousarray(qv[index])
    rk = plan.action[index] == T.RESET
    m = index.size
    if settings.model_based:
        tt = tq = None
        if tau is not None:
            tt = np.asarray(tau_t, dtype=np.float64)
            tq = np.asarray(tau, dtype=np.float64)
            if tt.ndim != 1 or tq.shape != (tt.size, n):
                raise FtcInputError(f"tau_t, tau: expected shapes (K,) and (K, {n}), got "
                                    f"{tt.shape} and {tq.shape}")
            ok = np.isfinite(tt) & np.isfinite(tq).all(axis=1)
            tt, tq = tt[ok], tq[ok]
            order = np.argsort(tt, kind="stable")
            tt, tq = tt[order], tq[order]
        p1, p2 = _model_based(settings, tk, qk, rk, tt, tq, progress)
    else:
        cfg = settings.differentiator
        assert cfg is not None
        p1 = np.empty((m, n))
        p2 = np.empty((m, n))
        size = max(1, int(chunk))
        state = None
        for a in range(0, m, size):
            b = min(m, a + size)
            start = None if state is None else (float(tk[a - 1]), state)
            p1[a:b], p2[a:b], state = D.run_chunk(cfg, tk[a:b], qk[a:b], reset=rk[a:b],
                                                  start=start)
            if progress is not None:
                progress(b / m)
    bad = ~(np.isfinite(p1).all(axis=1) & np.isfinite(p2).all(axis=1))
    if bad.any():
        k = int(np.argmax(bad))
        raise FtcInputError(f"the {settings.observer_type} observer diverged: non-finite "
                            f"estimate at t = {tk[k]!r} s (input sample {int(index[k])}); "
                            "lower the gains or check the input")
    if progress is not None:
        progress(1.0)
    return Estimates(index, p1, p2, plan)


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
        shown = ", ".join(f"{plan.t[k] - origin:.6f}" for k in at[:first])
        more = ", ..." if at.size > first else ""
        lines.append(f"{T.REASONS[code]}: {at.size} ({what}) at t = {shown}{more} s")
    return lines
