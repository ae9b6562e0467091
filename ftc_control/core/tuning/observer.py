"""Observer gains from a log's positions alone (``ftc tune-observer``): no measured velocity.

Kalman filter (:mod:`ftc_control.core.observers.kalman`)
    For each joint, the process noise ``s`` and the measurement noise ``r`` that maximize
    the likelihood of the filter's innovations (its one-step predictions of the position)
    over the log: ``L(s, r) = -Σ_k ½ (log 2π S_k + y_k² / S_k)`` (prediction-error
    decomposition; Harvey, *Forecasting, Structural Time Series Models and the Kalman
    Filter*, Cambridge 1989, section 3.4). The position is measured at every sample, so
    the innovations see both noises: ``r`` as the part of the prediction error that does
    not grow with the step, ``s`` as the part that does. Search: a grid over ``log10 s``
    and ``log10 r`` (decades around what the log's own differences say), then
    Nelder-Mead from the best point (:func:`scipy.optimize.minimize`).
Manoeuvre gate: held-out one-step prediction
    The gate changes the innovations' variance, so the likelihood cannot judge it fairly.
    For each gate of :data:`GATES`, the noise is tuned on the first half of the log and
    the filter predicts the second half one step ahead; the gate with the smallest
    prediction error (sum over joints of the log mean square) is kept, and the noise
    tuned again on the whole log with it. On the UR10e logs that keeps 5σ (stops); on a
    smooth host-stamped stream it turns the gate off (a timing error looks like a
    manoeuvre to it). The held-out errors are reported beside those of a
    constant-velocity extrapolation (what the backward difference predicts).
Model-free observer (:mod:`ftc_control.core.observers.differentiator`)
    The bound of Levant's rule (docs/observer_tuning.md): the largest |acceleration|
    (order 1) or |jerk| (order 2) over the log, times a margin, common to all joints
    (a joint that hardly moves in the tuning log must not get a bound below the
    others'). The derivative comes from the tuned filter run forwards and then
    backwards over the log (Rauch-Tung-Striebel smoother: the best estimate from the
    positions, using the samples after each instant too), of the constant-acceleration
    model for order 1 and the constant-jerk model for order 2.

Pure functions of arrays; the samples come from the time base
(:func:`ftc_control.core.observers.timebase.plan`), so the tuning sees the instants the observer
will see.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable

import numba
import numpy as np

from ftc_control.core.observers import kalman as K
from ftc_control.errors import FtcInputError

__all__ = ["GATES", "JointFit", "KalmanTuning", "tune_kalman", "smooth", "derivative_bound",
           "constant_velocity_error", "round_up", "residual_bound", "INPUT_GAINS",
           "tune_input_gain"]

#: Manoeuvre gates tried (standard deviations; 0: none).
GATES = (0.0, 5.0, 8.0)


@dataclass(frozen=True)
class JointFit:
    """The noise of one joint and how well it explains the log.

    Attributes
    ----------
    process_noise : float
        PSD of the white jerk (constant acceleration) or snap (constant jerk).
    measurement_noise : float
        Standard deviation of the position [rad].
    nll : float
        Negative log-likelihood of the innovations at the optimum.
    count : int
        Innovations counted.
    rms_innovation : float
        RMS one-step prediction error at the optimum [rad].
    at_bound : bool
        The optimum lies on the edge of the searched range (the likelihood is flat
        there: the log does not determine that noise well).
    """

    process_noise: float
    measurement_noise: float
    nll: float
    count: int
    rms_innovation: float
    at_bound: bool


@dataclass(frozen=True)
class KalmanTuning:
    """The tuned filter, one fit per joint, and how the manoeuvre gate was chosen.

    Attributes
    ----------
    config : KalmanConfig
    joints : tuple of JointFit
    maneuver_gate : float
    held_out : dict
        Gate -> RMS one-step prediction error per joint on the second half of the log
        [rad] of the filter tuned on the first half (empty when the gate was given).
    """

    config: K.KalmanConfig
    joints: tuple[JointFit, ...]
    maneuver_gate: float = 5.0
    held_out: dict = field(default_factory=dict)


def _runs(t: np.ndarray, reset: np.ndarray) -> np.ndarray:
    r = np.array(reset, dtype=bool)
    if r.size:
        r[0] = True
    return r


def _start_point(t: np.ndarray, q: np.ndarray, reset: np.ndarray, order: int
                 ) -> tuple[float, float]:
    """Rough (log10 s, log10 r) from the log itself: the centre of the search.

    r: the median distance of each sample from the line through its neighbours (linear
    interpolation on the true instants: exact for a ramp, so mostly noise and curvature);
    s: the power of the (order + 1)-th divided difference (the top derivative of the
    model) over a step.
    """
    ok = ~(reset | np.roll(reset, -1) | np.roll(reset, -2) | np.roll(reset, -3)
           | np.roll(reset, -4))
    h = np.diff(t)
    hm = float(np.median(h[h > 0])) if np.any(h > 0) else 1e-3
    with np.errstate(divide="ignore", invalid="ignore"):
        a, b = t[2:] - t[1:-1], t[1:-1] - t[:-2]
        lin = (q[:-2] * a + q[2:] * b) / (a + b)
        e = np.abs(q[1:-1] - lin)[ok[: a.size]]
        dd = q.copy()
        for k in range(1, order + 2):   # divided differences: dd -> q[t_i .. t_i+k]
            dd = (dd[1:] - dd[:-1]) / (t[k:] - t[:-k])
        top = np.abs(dd[ok[: dd.size]]) * math.factorial(order + 1)
    e = e[np.isfinite(e)]
    top = top[np.isfinite(top)]
    r = float(np.median(e)) if e.size else 0.0
    d = float(np.median(top)) if top.size else 0.0
    log_r = math.log10(r if r > 0 else 1e-9)
    log_s = math.log10(d * d * hm if d > 0 else 1e-9)
    return log_s, log_r


def _fit(tv: np.ndarray, qv: np.ndarray, rs: np.ndarray, model: str, gate: float,
         progress: Callable[[float], None] | None, u: np.ndarray | None = None,
         start: tuple[JointFit, ...] | None = None) -> tuple[JointFit, ...]:
    """Maximum-likelihood (s, r) per joint for one manoeuvre gate (``u``: the model's
    acceleration per sample, the filter's input, shape (N, n))."""
    from scipy.optimize import minimize

    order = K.MODELS[model]
    n = qv.shape[1]
    fits = []
    grid_s = np.arange(-8.0, 8.01, 2.0)
    grid_r = np.arange(-4.0, 3.01, 1.0)
    for j in range(n):
        col = np.ascontiguousarray(qv[:, [j]])
        uj = None if u is None else np.ascontiguousarray(u[:, [j]])
        s0, r0 = _start_point(tv, col[:, 0], rs, order)
        if start is not None:    # a nearby optimum known: search around it
            s0 = math.log10(start[j].process_noise)
            r0 = math.log10(start[j].measurement_noise)

        def nll(x: np.ndarray) -> float:
            ls, lr = float(x[0]), float(x[1])
            if not (-30.0 < ls < 30.0 and -15.0 < lr < 2.0):
                return 1e300
            cfg = K.KalmanConfig([10.0 ** ls], [10.0 ** lr], model=model,
                                 maneuver_gate=gate)
            val, _, _ = K.log_likelihood(cfg, tv, col, reset=rs, u=uj)
            v = float(val[0])
            return v if math.isfinite(v) else 1e300

        best = (math.inf, s0, r0)
        for ds in (grid_s if start is None else np.array([-2.0, 0.0, 2.0])):
            for dr in (grid_r if start is None else np.array([-1.0, 0.0, 1.0])):
                x = np.array([s0 + ds, r0 + dr])
                v = nll(x)
                if v < best[0]:
                    best = (v, float(x[0]), float(x[1]))
        res = minimize(nll, np.array(best[1:]), method="Nelder-Mead",
                       options={"xatol": 0.01, "fatol": 1e-6 * max(1.0, abs(best[0])),
                                "maxiter": 400})
        ls, lr = (float(res.x[0]), float(res.x[1])) if res.fun <= best[0] else best[1:]
        at_bound = (ls <= s0 + grid_s[0] + 0.5 or ls >= s0 + grid_s[-1] - 0.5
                    or lr <= r0 + grid_r[0] + 0.5 or lr >= r0 + grid_r[-1] - 0.5)
        cfg = K.KalmanConfig([10.0 ** ls], [10.0 ** lr], model=model, maneuver_gate=gate)
        val, cnt, mse = K.log_likelihood(cfg, tv, col, reset=rs, u=uj)
        fits.append(JointFit(10.0 ** ls, 10.0 ** lr, float(val[0]), int(cnt[0]),
                             float(math.sqrt(mse[0])), bool(at_bound)))
        if progress is not None:
            progress((j + 1) / n)
    return tuple(fits)


def _config(fits: tuple[JointFit, ...], model: str, gate: float) -> K.KalmanConfig:
    return K.KalmanConfig([f.process_noise for f in fits], [f.measurement_noise for f in fits],
                          model=model, maneuver_gate=gate)


def _stage(progress: Callable[[float], None] | None, lo: float, hi: float
           ) -> Callable[[float], None] | None:
    if progress is None:
        return None
    return lambda f: progress(lo + (hi - lo) * f)


def tune_kalman(t: Any, q: Any, *, reset: Any = None, model: str = "constant_acceleration",
                maneuver_gate: float | None = None, max_samples: int = 50_000,
                progress: Callable[[float], None] | None = None, u: Any = None
                ) -> KalmanTuning:
    """Noise of the per-joint Kalman filter from positions: likelihood, then held-out check.

    Parameters
    ----------
    t : array_like, shape (N,)
        Instants of the accepted samples [s] (from the time base), increasing between
        resets.
    q : array_like, shape (N, n)
        Positions [rad], finite.
    reset : array_like of bool, shape (N,), optional
        Where a run starts (the time base's resets).
    model : {"constant_acceleration", "constant_jerk"}
    maneuver_gate : float, optional
        As in :class:`ftc_control.core.observers.kalman.KalmanConfig`. None: the one of
        :data:`GATES` whose filter, tuned on the first half, predicts the second half's
        positions best (the sum over joints of the log mean squared one-step prediction
        error: the gate's effect on the likelihood is not a fair measure of it, since the
        gate changes the innovations' variance).
    max_samples : int
        Use at most this many samples (the first ones): the likelihood of a long log
        changes little past that, and each evaluation runs the filter over them.
    progress : callable, optional
        Called with the fraction done.
    u : array_like, shape (N, n), optional
        The model's acceleration F̂ = U at each sample, the filter's known input
        (``kalman.model_input``): the noise is then that of what the model does not
        explain.

    Returns
    -------
    KalmanTuning

    Raises
    ------
    FtcInputError
        Too few samples, or shapes that do not match.
    """
    tv = np.asarray(t, dtype=np.float64)
    qv = np.ascontiguousarray(np.asarray(q, dtype=np.float64))
    if tv.ndim != 1 or qv.ndim != 2 or qv.shape[0] != tv.size:
        raise FtcInputError(f"t, q: expected shapes (N,) and (N, n), got {tv.shape} and "
                            f"{qv.shape}")
    if model not in K.MODELS:
        raise FtcInputError(f"model: expected one of {', '.join(K.MODELS)}, got {model!r}")
    rs = _runs(tv, np.zeros(tv.size, bool) if reset is None else np.asarray(reset, bool))
    uv = None
    if u is not None:
        uv = np.ascontiguousarray(np.asarray(u, dtype=np.float64))
        if uv.shape != qv.shape or not np.isfinite(uv).all():
            raise FtcInputError(f"u: expected finite accelerations of shape {qv.shape}, got "
                                f"{uv.shape}")
    if tv.size > max_samples:
        tv, qv, rs = tv[:max_samples], qv[:max_samples], rs[:max_samples]
        uv = None if uv is None else uv[:max_samples]
    order = K.MODELS[model]
    need = 20 * (order + 2)
    if tv.size < need or not np.isfinite(qv).all() or not np.isfinite(tv).all():
        raise FtcInputError(f"tuning needs at least {need} accepted samples with finite "
                            f"positions, got {tv.size}")
    scores: dict[float, float] = {}
    held_out: dict[float, np.ndarray] = {}
    gates = GATES if maneuver_gate is None else (float(maneuver_gate),)
    if maneuver_gate is None:
        half = tv.size // 2
        r2 = rs[half:].copy()
        r2[0] = True
        for i, g in enumerate(gates):
            fits = _fit(tv[:half], qv[:half], rs[:half], model, g,
                        _stage(progress, 0.6 * i / len(gates), 0.6 * (i + 1) / len(gates)),
                        None if uv is None else uv[:half])
            _, _, mse = K.log_likelihood(_config(fits, model, g), tv[half:], qv[half:],
                                         reset=r2, u=None if uv is None else uv[half:])
            held_out[g] = np.sqrt(mse)
            scores[g] = float(np.sum(np.log(np.maximum(mse, 1e-300))))
        gate = min(gates, key=lambda g: scores[g])
    else:
        gate = gates[0]
    fits = _fit(tv, qv, rs, model, gate, _stage(progress, 0.6 if scores else 0.0, 1.0), uv)
    return KalmanTuning(_config(fits, model, gate), fits, gate, held_out)


#: Input gains γ tried for the Kalman filter with the model's acceleration as input.
INPUT_GAINS = (0.0, 0.25, 0.5, 1.0)


def tune_input_gain(t: Any, q: Any, u: Any, free: KalmanTuning, *, reset: Any = None,
                    gains: tuple[float, ...] = INPUT_GAINS,
                    progress: Callable[[float], None] | None = None
                    ) -> tuple[KalmanTuning, np.ndarray, dict[float, np.ndarray]]:
    """The Kalman filter with the input γ U: γ per joint among ``gains`` by maximum
    likelihood, the noise tuned again for each (starting from the filter without input).

    The likelihood of the position innovations judges what U is worth: a model whose
    acceleration helps predict the next position raises it, one whose acceleration is
    mostly error (sensor offsets, noise amplified by a light link's inverse inertia) lowers
    it. γ = 0 is the filter without input (``free``, tuned on the same samples and gate).

    Parameters
    ----------
    t, q, reset
        The samples ``free`` was tuned on.
    u : array_like, shape (N, n)
        The model's acceleration at the samples.
    free : KalmanTuning
        The filter without input.

    Returns
    -------
    tuning : KalmanTuning
        The chosen noise per joint (γ applied outside: ``kalman.input_gain``).
    gamma : numpy.ndarray, shape (n,)
    nll : dict
        γ -> negative log-likelihood per joint.
    """
    tv = np.asarray(t, dtype=np.float64)
    qv = np.ascontiguousarray(np.asarray(q, dtype=np.float64))
    uv = np.ascontiguousarray(np.asarray(u, dtype=np.float64))
    rs = _runs(tv, np.zeros(tv.size, bool) if reset is None else np.asarray(reset, bool))
    model = free.config.model
    gate = free.maneuver_gate
    table: dict[float, tuple[JointFit, ...]] = {0.0: free.joints}
    rest = [g for g in gains if g > 0]
    for i, g in enumerate(rest):
        table[g] = _fit(tv, qv, rs, model, gate, _stage(progress, i / len(rest),
                                                        (i + 1) / len(rest)), uv * g,
                        start=free.joints)
    n = qv.shape[1]
    pick = [min(table, key=lambda g: table[g][j].nll) for j in range(n)]
    joints = tuple(table[pick[j]][j] for j in range(n))
    cfg = K.KalmanConfig([f.process_noise for f in joints], [f.measurement_noise for f in joints],
                         model=model, maneuver_gate=gate)
    nll = {g: np.array([f.nll for f in fits]) for g, fits in table.items()}
    return KalmanTuning(cfg, joints, gate, free.held_out), np.array(pick), nll


def residual_bound(acc: Any, u: Any, *, reset: Any = None, margin: float = 3.0,
                   skip: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """Bound on the acceleration the model does not explain, per joint: for (27)/(43) with
    F̂ = U, whose velocity error is driven by q̈ - U rather than by q̈ (Levant's bound of the
    model-free observer, with the model's part taken out).

    Parameters
    ----------
    acc : array_like, shape (N, n)
        The smoothed acceleration of the log (:func:`smooth`, constant acceleration).
    u : array_like, shape (N, n)
        The model's acceleration at the samples.
    reset : array_like of bool, shape (N,), optional
    margin : float
        Factor on the largest |q̈ - U| (docs/observer_tuning.md: 2-4).
    skip : int
        Samples after each start left out (the smoother's diffuse start).

    Returns
    -------
    bound : numpy.ndarray, shape (n,)
        ``margin`` x the largest |q̈ - U| per joint, rounded up to two digits.
    peak : numpy.ndarray, shape (n,)
    """
    a = np.asarray(acc, dtype=np.float64)
    uv = np.asarray(u, dtype=np.float64)
    d = np.abs(a - uv)
    mask = np.ones(d.shape[0], dtype=bool)
    rs = _runs(np.zeros(d.shape[0]), np.zeros(d.shape[0], bool) if reset is None
               else np.asarray(reset, bool))
    for s0 in np.flatnonzero(rs):
        mask[s0:s0 + skip] = False
    peak = d[mask].max(axis=0) if mask.any() else d.max(axis=0)
    return np.array([round_up(float(margin * p)) for p in peak]), peak


@numba.njit(cache=True)
def _rts(sc: np.ndarray, s: float, r: float, t: np.ndarray, q: np.ndarray,
         reset: np.ndarray, out: np.ndarray) -> None:
    """Forward filter and Rauch-Tung-Striebel backward pass for one joint; out (N, m)."""
    m = int(sc[0]) + 1
    gate2 = sc[1]
    n = q.shape[0]
    xf = np.zeros((n, m))
    pf = np.zeros((n, m, m))
    xp = np.zeros((n, m))
    pp = np.zeros((n, m, m))
    fms = np.zeros((n, m, m))
    fact = np.array([1.0, 1.0, 2.0, 6.0, 24.0, 120.0, 720.0, 5040.0])
    x = np.zeros(m)
    p = np.zeros((m, m))
    for k in range(n):
        if reset[k]:
            x[:] = 0.0
            x[0] = q[k]
            p[:, :] = 0.0
            p[0, 0] = r * r
            for a in range(1, m):
                p[a, a] = K.INITIAL_STD[a - 1] ** 2
            xp[k] = x
            pp[k] = p
            xf[k] = x
            pf[k] = p
            for a in range(m):
                fms[k, a, a] = 1.0
            continue
        h = t[k] - t[k - 1]
        fm = np.zeros((m, m))
        qd = np.zeros((m, m))
        for a in range(m):
            for b in range(m):
                if b >= a:
                    fm[a, b] = h ** (b - a) / fact[b - a]
                e = 2 * m - 1 - a - b
                qd[a, b] = h ** e / (fact[m - 1 - a] * fact[m - 1 - b] * e)
        x = fm @ x
        pr = fm @ p @ fm.T
        y = q[k] - x[0]
        sy = pr[0, 0] + s * qd[0, 0] + r * r
        scale = 1.0
        if gate2 > 0.0 and y * y > gate2 * sy:
            scale = (y * y / gate2 - pr[0, 0] - r * r) / (s * qd[0, 0])
        pr = pr + scale * s * qd
        fms[k] = fm
        xp[k] = x
        pp[k] = pr
        sy = pr[0, 0] + r * r
        g = pr[:, 0] / sy
        x = x + g * y
        p = pr - np.outer(g, pr[0, :])
        p = 0.5 * (p + p.T)
        xf[k] = x
        pf[k] = p
    xs = xf[n - 1].copy()
    ps = pf[n - 1].copy()
    out[n - 1] = xs
    for k in range(n - 2, -1, -1):
        if reset[k + 1]:
            xs = xf[k].copy()
            ps = pf[k].copy()
            out[k] = xs
            continue
        c = pf[k] @ fms[k + 1].T @ np.linalg.pinv(pp[k + 1])
        xs = xf[k] + c @ (xs - xp[k + 1])
        ps = pf[k] + c @ (ps - pp[k + 1]) @ c.T
        out[k] = xs


def smooth(config: K.KalmanConfig, t: Any, q: Any, *, reset: Any = None) -> np.ndarray:
    """Smoothed states of the filter's model (forwards, then backwards over the log).

    Parameters
    ----------
    config : KalmanConfig
    t : array_like, shape (N,)
    q : array_like, shape (N, n)
    reset : array_like of bool, shape (N,), optional

    Returns
    -------
    numpy.ndarray, shape (N, m, n)
        Per sample, the smoothed ``(q, v, a[, j])`` of every joint.
    """
    tv = np.asarray(t, dtype=np.float64)
    qv = np.asarray(q, dtype=np.float64)
    rs = _runs(tv, np.zeros(tv.size, bool) if reset is None else np.asarray(reset, bool))
    n = qv.shape[1]
    m = config.states
    out = np.empty((tv.size, m, n))
    col = np.empty((tv.size, m))
    for j in range(n):
        _rts(config.scalars(), float(config.arrays["s"][j]), float(config.arrays["r"][j]),
             tv, np.ascontiguousarray(qv[:, j]), rs, col)
        out[:, :, j] = col
    return out


def round_up(x: float, digits: int = 2) -> float:
    """``x`` rounded up to ``digits`` significant digits (x > 0)."""
    if not x > 0:
        return x
    e = math.floor(math.log10(x)) - digits + 1
    return math.ceil(x / 10.0 ** e - 1e-9) * 10.0 ** e


def derivative_bound(config: K.KalmanConfig, t: Any, q: Any, *, reset: Any = None,
                     order: int = 1, margin: float = 3.0) -> tuple[float, np.ndarray]:
    """Levant's bound for the model-free observer from the smoothed motion.

    Parameters
    ----------
    config : KalmanConfig
        A filter tuned on the log, of the model that has the derivative:
        constant acceleration for ``order = 1`` (|q̈|), constant jerk for ``order = 2``
        (|q⃛|).
    t, q, reset
        The accepted samples.
    order : int
        Order of the model-free observer, 1 or 2.
    margin : float
        Factor on the largest smoothed derivative (docs/observer_tuning.md: 2-4).

    Returns
    -------
    bound : float
        ``margin`` times the largest |derivative| over joints and samples, rounded up
        to two significant digits [rad/s² or rad/s³].
    peak : numpy.ndarray, shape (n,)
        The largest smoothed |derivative| per joint.
    """
    if order not in (1, 2):
        raise FtcInputError(f"order: expected 1 or 2, got {order!r}")
    if config.order != order + 1:
        raise FtcInputError(f"derivative_bound: order {order} needs the "
                            f"{'constant_acceleration' if order == 1 else 'constant_jerk'} "
                            f"model, got {config.model}")
    x = smooth(config, t, q, reset=reset)
    d = np.abs(x[:, order + 1, :])
    # the first samples of each run carry the diffuse start, not the motion
    rs = _runs(np.asarray(t, float), np.zeros(len(t), bool) if reset is None
               else np.asarray(reset, bool))
    starts = np.flatnonzero(rs)
    mask = np.ones(d.shape[0], dtype=bool)
    for s0 in starts:
        mask[s0:s0 + 2 * (order + 2)] = False
    peak = d[mask].max(axis=0) if mask.any() else d.max(axis=0)
    return round_up(float(margin * peak.max())), peak


def constant_velocity_error(t: Any, q: Any, *, reset: Any = None) -> np.ndarray:
    """RMS error of predicting each sample by a constant-velocity extrapolation [rad].

    ``q_k ≈ q_{k-1} + (q_{k-1} - q_{k-2}) h_k / h_{k-1}`` (what the backward difference
    predicts), per joint, over the samples that have two before them in their run: the
    yardstick for the filter's one-step prediction error.
    """
    tv = np.asarray(t, dtype=np.float64)
    qv = np.asarray(q, dtype=np.float64)
    rs = _runs(tv, np.zeros(tv.size, bool) if reset is None else np.asarray(reset, bool))
    if tv.size < 3:
        return np.full(qv.shape[1], np.nan)
    ok = np.ones(tv.size, dtype=bool)
    for k in np.flatnonzero(rs):
        ok[k:k + 3] = False
    h = np.diff(tv)
    with np.errstate(divide="ignore", invalid="ignore"):
        pred = qv[1:-1] + (qv[1:-1] - qv[:-2]) * (h[1:] / h[:-1])[:, None]
    e = (qv[2:] - pred)[ok[2:]]
    return np.sqrt(np.mean(e * e, axis=0)) if e.size else np.full(qv.shape[1], np.nan)
