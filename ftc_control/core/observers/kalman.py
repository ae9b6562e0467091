"""Kalman filter velocity observer, one per joint, on the true steps (``observer_type: kalman``).

Each joint ``i`` is a chain of integrators driven by white noise on its top derivative,
with the model's acceleration ``U_i`` (the F̂ = U of (27)/(43), from the torque command
and the nominal model, :func:`ftc_control.core.observers.model_based.commanded_acceleration`) as a
known input, held over each step, weighted by ``input_gain`` γ per joint (default 1)::

    constant acceleration (order 2):  x = (q, v, a):     q' = v, v' = γU + a, a' = w
    constant jerk         (order 3):  x = (q, v, a, j):  q' = v, v' = γU + a, a' = j, j' = w

``a`` is the acceleration the model does not explain (all of it when there is no input),
``w`` white noise of power spectral density ``process_noise`` [rad²/s⁵ at order 2,
rad²/s⁷ at order 3], and the measurement is ``q`` plus white noise of standard deviation
``measurement_noise`` [rad]. The model is discretized exactly over each true step ``h``:
``F = exp(A h)`` (Taylor coefficients ``h^k / k!``), ``U`` held (it adds ``h² U / 2`` to q
and ``h U`` to v) and ``Q_kl = s h^(2m-1-k-l) / ((m-1-k)! (m-1-l)! (2m-1-k-l))`` for the
``m = order + 1`` states (Bar-Shalom, Li & Kirubarajan, *Estimation with Applications to
Tracking and Navigation*, Wiley 2001, sections 6.2-6.3). The estimate is the filtered
state after each sample; ``p̂1 = q̂``, ``p̂2 = v̂``.

Manoeuvres. A stop or an impact is far from a white-noise acceleration: with the noise
tuned for the smooth motion the filter would lag through it. With ``maneuver_gate = g >
0``, an innovation ``y`` beyond ``g`` standard deviations (``y² > g² S``) scales this
step's process noise up until ``y² = g² S`` (an innovation-driven adaptive process noise,
the "maneuver detection" of the same book, section 11.2): the filter follows the
manoeuvre in a step and is as smooth as before once it has passed. What would need
more than :data:`MAX_INFLATION` times the process noise (a huge innovation over a tiny
step: a timing error, not a motion) is taken as an outlier of that measurement
instead (its variance raised by the rest). The steps where the gate acted are counted
per joint.

Initialization (at the first sample and every reset): ``q̂ = q``, the other states 0, with
standard deviations ``measurement_noise`` and :data:`INITIAL_STD` (diffuse: after the
second sample the velocity is the backward difference, after the third the acceleration
the second difference).

State in, state out: :func:`step` (one sample, for the node) and :func:`run_chunk` (a
whole log, for ``ftc observe``) call the same compiled kernel and give identical
numbers; :class:`KalmanObserver` wraps them in the interface of
:class:`ftc_control.core.observers.model_based.VelocityObserver` (``init``, ``step``, ``with_input``),
so the node's and the offline simulator's model-input path serves it unchanged.
:func:`log_likelihood` runs the same kernel for the tuning
(:mod:`ftc_control.core.tuning.observer`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numba
import numpy as np

from ftc_control.core.observers.differentiator import input_rows
from ftc_control.errors import FtcInputError, FtcParameterError

__all__ = ["MODELS", "INITIAL_STD", "KalmanConfig", "KalmanState", "KalmanObserver",
           "initial_state", "step", "run", "run_chunk", "log_likelihood"]

#: Models and their order (states = order + 1).
MODELS = {"constant_acceleration": 2, "constant_jerk": 3}

#: Initial standard deviations of v [rad/s], a [rad/s²], j [rad/s³] (diffuse).
INITIAL_STD = (10.0, 1.0e3, 1.0e5)

_M_MAX = 4

#: Largest factor on one step's process noise from the manoeuvre gate.
MAX_INFLATION = 1.0e6


def _per_joint(name: str, value: Any, n: int | None, unit: str) -> np.ndarray:
    try:
        arr = np.array(value, dtype=np.float64, ndmin=1)
    except (TypeError, ValueError):
        raise FtcParameterError(name, f"expected a list of numbers > 0 {unit}, got "
                                      f"{value!r}") from None
    if arr.ndim != 1 or arr.size == 0:
        raise FtcParameterError(name, f"expected a non-empty list, got shape {arr.shape}")
    if n is not None and arr.size == 1 and n > 1:
        arr = np.full(n, arr[0])
    if n is not None and arr.size != n:
        raise FtcParameterError(name, f"expected one value per joint ({n}), got "
                                      f"{arr.size}: {arr.tolist()!r}")
    bad = ~np.isfinite(arr) | (arr <= 0.0)
    if bad.any():
        j = int(np.argmax(bad))
        raise FtcParameterError(name, f"expected finite values > 0 {unit}, got "
                                      f"{arr[j]!r} for joint {j}")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class KalmanConfig:
    """Noise model of the per-joint Kalman filter for n joints.

    Parameters
    ----------
    process_noise : array_like, shape (n,)
        Power spectral density of the white jerk (order 2) [rad²/s⁵] or snap
        (order 3) [rad²/s⁷] per joint, > 0.
    measurement_noise : array_like, shape (n,)
        Standard deviation of the position measurement [rad] per joint, > 0.
    model : {"constant_acceleration", "constant_jerk"}
    maneuver_gate : float
        Innovations beyond this many standard deviations raise the step's process
        noise (see the module docstring); 0 turns that off. >= 0.
    n : int, optional
        Number of joints (a scalar noise is repeated).
    input_gain : array_like, shape (n,), optional
        γ per joint in [0, 1]: the filter's input is γ U (``v' = γ U + a``); default 1.
        ``ftc tune-observer`` picks it per joint by the likelihood of the log (a model whose
        acceleration is mostly error gets γ = 0: the filter without input).
    """

    process_noise: Any
    measurement_noise: Any
    model: str = "constant_acceleration"
    maneuver_gate: float = 5.0
    n: int | None = None
    input_gain: Any = None
    arrays: dict[str, np.ndarray] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if self.model not in MODELS:
            raise FtcParameterError("kalman.model", f"expected one of {', '.join(MODELS)}, "
                                                    f"got {self.model!r}")
        s = _per_joint("kalman.process_noise", self.process_noise, self.n,
                       "(rad²/s⁵ or rad²/s⁷)")
        r = _per_joint("kalman.measurement_noise", self.measurement_noise,
                       self.n if self.n is not None else s.size, "rad")
        if s.size != r.size:
            if s.size == 1:
                s = np.full(r.size, s[0])
                s.setflags(write=False)
            else:
                raise FtcParameterError("kalman.measurement_noise",
                                        f"expected {s.size} values like "
                                        f"kalman.process_noise, got {r.size}")
        g = self.maneuver_gate
        if isinstance(g, bool) or not isinstance(g, (int, float, np.floating)) \
                or not math.isfinite(g) or g < 0:
            raise FtcParameterError("kalman.maneuver_gate", f"expected a finite number >= 0 "
                                                            f"(standard deviations), got {g!r}")
        object.__setattr__(self, "maneuver_gate", float(g))
        object.__setattr__(self, "n", int(s.size))
        if self.input_gain is None:
            gam = np.ones(s.size)
        else:
            gam = np.array(self.input_gain, dtype=np.float64, ndmin=1)
            if gam.size == 1 and s.size > 1:
                gam = np.full(s.size, gam[0])
            if gam.shape != (s.size,) or not np.all(np.isfinite(gam)) or np.any(gam < 0) \
                    or np.any(gam > 1):
                raise FtcParameterError("kalman.input_gain", f"expected {s.size} values in "
                                                             f"[0, 1], got {self.input_gain!r}")
        gam.setflags(write=False)
        object.__setattr__(self, "arrays", {"s": s, "r": r, "g": gam})

    @property
    def order(self) -> int:
        """2 (constant acceleration) or 3 (constant jerk)."""
        return MODELS[self.model]

    @property
    def states(self) -> int:
        """States per joint, order + 1."""
        return self.order + 1

    def scalars(self) -> np.ndarray:
        """``[order, gate²]`` as the kernel takes them."""
        return np.array([float(self.order), self.maneuver_gate ** 2])


class KalmanState(NamedTuple):
    """State of the filter between samples.

    Attributes
    ----------
    t : float
        Instant of the last sample [s].
    x : numpy.ndarray, shape (m, n)
        Filtered state per joint: row 0 q̂ [rad], row 1 v̂ [rad/s], row 2 the
        acceleration the input does not explain [rad/s²], row 3 (order 3) its rate.
    cov : numpy.ndarray, shape (n, m, m)
        Covariance of x per joint.
    q : numpy.ndarray, shape (n,)
        Last measured positions [rad].
    u : numpy.ndarray, shape (n,)
        Input acceleration U held over the next step [rad/s²].
    gated : numpy.ndarray of int, shape (n,), or None
        Steps since the start whose process noise the manoeuvre gate raised.
    """

    t: float
    x: np.ndarray
    cov: np.ndarray
    q: np.ndarray
    u: np.ndarray
    gated: np.ndarray | None = None

    @property
    def p1(self) -> np.ndarray:
        """Estimated positions [rad], shape (n,)."""
        return self.x[0]

    @property
    def p2(self) -> np.ndarray:
        """Estimated velocities [rad/s], shape (n,)."""
        return self.x[1]


# --------------------------------------------------------------------------- kernel

@numba.njit(cache=True)
def _init_joint(x: np.ndarray, cov: np.ndarray, i: int, q: float, r: float, m: int) -> None:
    for a in range(m):
        x[a, i] = 0.0
        for b in range(m):
            cov[i, a, b] = 0.0
    x[0, i] = q
    cov[i, 0, 0] = r * r
    for a in range(1, m):
        sd = INITIAL_STD[a - 1]
        cov[i, a, a] = sd * sd


@numba.njit(cache=True)
def _kernel(sc: np.ndarray, s: np.ndarray, r: np.ndarray, x: np.ndarray, cov: np.ndarray,
            dt: np.ndarray, q: np.ndarray, reset: np.ndarray, u: np.ndarray,
            out1: np.ndarray, out2: np.ndarray, stats: np.ndarray) -> None:
    """Filter N samples of n joints in place (x, cov); estimates into out1, out2.

    stats[i] = [negative log-likelihood, counted innovations, gated steps,
    sum of squared innovations] per joint, accumulated (innovations after the first
    m + 1 samples of each run).
    """
    m = int(sc[0]) + 1
    gate2 = sc[1]
    n = q.shape[1]
    const_u = u.shape[0] == 1
    fm = np.zeros((_M_MAX, _M_MAX))
    qd = np.zeros((_M_MAX, _M_MAX))
    fp = np.zeros((_M_MAX, _M_MAX))
    pp = np.zeros((_M_MAX, _M_MAX))
    gain = np.zeros(_M_MAX)
    fact = np.array([1.0, 1.0, 2.0, 6.0, 24.0, 120.0, 720.0, 5040.0])
    since = np.zeros(n)
    for i in range(n):
        since[i] = float(m)   # a continued run counts from the start
    for k in range(q.shape[0]):
        if reset[k]:
            for i in range(n):
                _init_joint(x, cov, i, q[k, i], r[i], m)
                out1[k, i] = q[k, i]
                out2[k, i] = 0.0
                since[i] = 0.0
            continue
        h = dt[k]
        # F = exp(A h): F[a, b] = h^(b-a) / (b-a)!, and Q / s (same for every joint)
        for a in range(m):
            for b in range(m):
                fm[a, b] = h ** (b - a) / fact[b - a] if b >= a else 0.0
                p = 2 * m - 1 - a - b
                qd[a, b] = h ** p / (fact[m - 1 - a] * fact[m - 1 - b] * p)
        ku = 0 if const_u else k
        for i in range(n):
            # predict: x = F x + B U, P = F P F^T
            uu = u[ku, i]
            for a in range(m):
                acc = 0.0
                for b in range(a, m):
                    acc += fm[a, b] * x[b, i]
                gain[a] = acc
            gain[0] += 0.5 * h * h * uu
            gain[1] += h * uu
            for a in range(m):
                x[a, i] = gain[a]
            for a in range(m):
                for b in range(m):
                    acc = 0.0
                    for c in range(a, m):
                        acc += fm[a, c] * cov[i, c, b]
                    fp[a, b] = acc
            for a in range(m):
                for b in range(m):
                    acc = 0.0
                    for c in range(b, m):
                        acc += fp[a, c] * fm[b, c]
                    pp[a, b] = acc
            rr = r[i] * r[i]
            si = s[i]
            y = q[k, i] - x[0, i]
            sy = pp[0, 0] + si * qd[0, 0] + rr
            scale = 1.0
            if gate2 > 0.0 and y * y > gate2 * sy:
                # manoeuvre: this step's process noise is raised until y^2 = gate^2 S;
                # beyond MAX_INFLATION (a tiny step, or a timing error) the rest is taken
                # as an outlier of the measurement instead
                scale = (y * y / gate2 - pp[0, 0] - rr) / (si * qd[0, 0])
                if scale > MAX_INFLATION:
                    rr = y * y / gate2 - pp[0, 0] - MAX_INFLATION * si * qd[0, 0]
                    scale = MAX_INFLATION
                stats[i, 2] += 1.0
            for a in range(m):
                for b in range(m):
                    pp[a, b] += scale * si * qd[a, b]
            sy = pp[0, 0] + rr
            since[i] += 1.0
            if since[i] > m:
                stats[i, 0] += 0.5 * (math.log(2.0 * math.pi * sy) + y * y / sy)
                stats[i, 1] += 1.0
                stats[i, 3] += y * y
            # update (Joseph form: stays symmetric and positive under rounding)
            for a in range(m):
                gain[a] = pp[a, 0] / sy
            for a in range(m):
                x[a, i] += gain[a] * y
            for a in range(m):
                for b in range(m):
                    # (I - K H) P (I - K H)^T + K R K^T with H = e0
                    v = pp[a, b] - gain[a] * pp[0, b] - gain[b] * pp[a, 0] \
                        + gain[a] * gain[b] * (pp[0, 0] + rr)
                    cov[i, a, b] = v
            out1[k, i] = x[0, i]
            out2[k, i] = x[1, i]


# --------------------------------------------------------------------------- API

def initial_state(config: KalmanConfig, q0: Any, t: float = 0.0) -> KalmanState:
    """State at a first sample (or a reset): ``q̂ = q0``, the rest 0, diffuse covariance.

    Parameters
    ----------
    config : KalmanConfig
    q0 : array_like, shape (n,)
        Measured positions [rad], finite.
    t : float
        Instant of the sample [s].

    Returns
    -------
    KalmanState
    """
    n = int(config.n or 0)
    try:
        q = np.array(q0, dtype=np.float64, ndmin=1)
    except (TypeError, ValueError):
        raise FtcInputError(f"q0: expected numbers, got {q0!r}") from None
    if q.shape != (n,) or not np.all(np.isfinite(q)):
        raise FtcInputError(f"q0: expected {n} finite positions, got {q.tolist()!r}")
    m = config.states
    x = np.zeros((m, n))
    cov = np.zeros((n, m, m))
    out = np.empty((1, n))
    _kernel(config.scalars(), config.arrays["s"], config.arrays["r"], x, cov, np.zeros(1),
            q.reshape(1, n), np.ones(1, dtype=np.bool_), np.zeros((1, n)), out, out,
            np.zeros((n, 4)))
    return KalmanState(float(t), x, cov, q.copy(), np.zeros(n), np.zeros(n, dtype=np.int64))


def _check_state(config: KalmanConfig, state: KalmanState) -> tuple[np.ndarray, np.ndarray]:
    n = int(config.n or 0)
    m = config.states
    x = np.array(state.x, dtype=np.float64)
    cov = np.array(state.cov, dtype=np.float64)
    if x.shape != (m, n) or cov.shape != (n, m, m) or not (
            np.all(np.isfinite(x)) and np.all(np.isfinite(cov))):
        raise FtcInputError(f"state: expected finite x of shape ({m}, {n}) and cov of shape "
                            f"({n}, {m}, {m}), got {x.shape} and {cov.shape}")
    return x, cov


def _input(u: Any, n: int, n_samples: int) -> np.ndarray:
    return input_rows("u", u, n, n_samples, "accelerations")


def step(config: KalmanConfig, state: KalmanState, dt: float, q: Any,
         u: Any = None) -> tuple[KalmanState, np.ndarray, np.ndarray]:
    """Advance the filter by one sample.

    Parameters
    ----------
    config : KalmanConfig
    state : KalmanState
        At the previous sample (not modified).
    dt : float
        True step to this sample [s], > 0.
    q : array_like, shape (n,)
        Measured positions [rad], finite.
    u : array_like, shape (n,), optional
        Input acceleration held over the step [rad/s²]; default ``state.u``.

    Returns
    -------
    new_state : KalmanState
    p1_hat, p2_hat : numpy.ndarray, shape (n,)
        Estimated positions [rad] and velocities [rad/s].
    """
    n = int(config.n or 0)
    x, cov = _check_state(config, state)
    try:
        h = float(dt)
    except (TypeError, ValueError):
        raise FtcInputError(f"dt: expected a number, got {dt!r}") from None
    if not math.isfinite(h) or h <= 0.0:
        raise FtcInputError(f"dt: expected a finite step > 0 s, got {dt!r}")
    qv = np.array(q, dtype=np.float64).reshape(-1)   # writable: see timebase.advance
    if qv.shape != (n,) or not np.all(np.isfinite(qv)):
        raise FtcInputError(f"q: expected {n} finite positions, got {qv.tolist()!r}")
    uv = _input(state.u if u is None else u, n, 1)
    ug = uv * config.arrays["g"]
    out1 = np.empty((1, n))
    out2 = np.empty((1, n))
    stats = np.zeros((n, 4))
    _kernel(config.scalars(), config.arrays["s"], config.arrays["r"], x, cov,
            np.array([h]), qv.reshape(1, n), np.zeros(1, dtype=np.bool_), ug, out1, out2,
            stats)
    new = KalmanState(state.t + h, x, cov, qv.copy(), uv[0].copy(),
                      _gated(state, n) + stats[:, 2].astype(np.int64))
    return new, out1[0], out2[0]


def _gated(state: KalmanState | None, n: int) -> np.ndarray:
    if state is None or state.gated is None:
        return np.zeros(n, dtype=np.int64)
    return np.asarray(state.gated, dtype=np.int64)


def _prepare(config: KalmanConfig, t: Any, q: Any, reset: Any, u: Any,
             start: tuple[float, KalmanState] | KalmanState | None
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                        np.ndarray]:
    n = int(config.n or 0)
    m = config.states
    try:
        tv = np.asarray(t, dtype=np.float64)
        qv = np.require(np.asarray(q, dtype=np.float64), requirements=["C", "W"])
    except (TypeError, ValueError):
        raise FtcInputError("t, q: expected numbers") from None
    if tv.ndim != 1 or qv.shape != (tv.size, n):
        raise FtcInputError(f"t, q: expected shapes (N,) and (N, {n}), got {tv.shape} and "
                            f"{qv.shape}")
    ns = tv.size
    rs = np.zeros(ns, dtype=np.bool_) if reset is None else np.array(reset, dtype=np.bool_)
    if rs.shape != (ns,):
        raise FtcInputError(f"reset: expected shape ({ns},), got {rs.shape}")
    dt = np.empty(ns)
    if ns:
        dt[1:] = np.diff(tv)
    if isinstance(start, KalmanState):
        start = (start.t, start)
    if start is None:
        if ns:
            rs[0] = True
            dt[0] = 0.0
        x = np.zeros((m, n))
        cov = np.zeros((n, m, m))
        t_prev = float("nan")
    else:
        t_prev = float(start[0])
        x, cov = _check_state(config, start[1])
        if ns:
            dt[0] = tv[0] - t_prev
    bad_q = ~np.isfinite(qv).all(axis=1)
    if bad_q.any():
        k = int(np.argmax(bad_q))
        raise FtcInputError(f"q: non-finite position at sample {k}: {qv[k].tolist()!r}")
    bad_t = ~rs & ~(np.isfinite(dt) & (dt > 0.0))
    if bad_t.any():
        k = int(np.argmax(bad_t))
        prev = tv[k - 1] if k > 0 else t_prev
        raise FtcInputError(f"t: expected strictly increasing finite instants, got "
                            f"{prev!r} then t[{k}] = {tv[k]!r}")
    return tv, qv, rs, dt, x, cov


def run_chunk(config: KalmanConfig, t: Any, q: Any, *, reset: Any = None, u: Any = None,
              start: tuple[float, KalmanState] | KalmanState | None = None
              ) -> tuple[np.ndarray, np.ndarray, KalmanState, np.ndarray]:
    """Filter a whole log (or a piece of one; the same kernel as :func:`step`).

    Parameters
    ----------
    config : KalmanConfig
    t : array_like, shape (N,)
        Sample instants [s], strictly increasing (except into samples marked ``reset``).
    q : array_like, shape (N, n)
        Measured positions [rad], finite.
    reset : array_like of bool, shape (N,), optional
        Start afresh at these samples.
    u : array_like, shape (n,) or (N, n), optional
        Input acceleration on the step that ends at each sample [rad/s²] (default 0).
    start : (float, KalmanState) or KalmanState, optional
        Continue from a previous piece: sample 0 is then a step of ``t[0] - t_prev``.
        Without it, sample 0 initializes the filter.

    Returns
    -------
    p1_hat, p2_hat : numpy.ndarray, shape (N, n)
        Estimated positions [rad] and velocities [rad/s] after each sample.
    state : KalmanState
        After the last sample (``start`` of the next piece).
    gated : numpy.ndarray of int, shape (n,)
        Steps per joint of this piece whose process noise the manoeuvre gate raised.
    """
    n = int(config.n or 0)
    if isinstance(start, KalmanState):   # (a KalmanState is a tuple too: test it first)
        start = (start.t, start)
    tv, qv, rs, dt, x, cov = _prepare(config, t, q, reset, u, start)
    uv = _input(u, n, tv.size)
    out1 = np.empty((tv.size, n))
    out2 = np.empty((tv.size, n))
    stats = np.zeros((n, 4))
    _kernel(config.scalars(), config.arrays["s"], config.arrays["r"], x, cov, dt, qv, rs,
            uv * config.arrays["g"], out1, out2, stats)
    prev: KalmanState | None = None if start is None else start[1]
    if tv.size:
        last_t, last_q = float(tv[-1]), qv[-1].copy()
        last_u = uv[-1].copy() if uv.shape[0] == tv.size else uv[0].copy()
    else:
        last_t = float("nan") if prev is None else prev.t
        last_q = np.zeros(n) if prev is None else prev.q
        last_u = np.zeros(n) if prev is None else prev.u
    gated = stats[:, 2].astype(np.int64)
    return (out1, out2, KalmanState(last_t, x, cov, last_q, last_u, _gated(prev, n) + gated),
            gated)


def run(config: KalmanConfig, t: Any, q: Any, *, reset: Any = None, u: Any = None
        ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`run_chunk` from a fresh start, returning the estimates only."""
    p1, p2, _, _ = run_chunk(config, t, q, reset=reset, u=u)
    return p1, p2


def log_likelihood(config: KalmanConfig, t: Any, q: Any, *, reset: Any = None,
                   u: Any = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Innovation log-likelihood of a log under the filter, per joint.

    Parameters
    ----------
    config : KalmanConfig
    t, q, reset, u
        As for :func:`run_chunk`.

    Returns
    -------
    nll : numpy.ndarray, shape (n,)
        ``Σ ½ (log 2π S_k + y_k² / S_k)`` over the innovations ``y_k`` (one-step
        prediction errors of the position) with variances ``S_k``, leaving out the
        first ``order + 2`` samples of each run (they fix the diffuse initial state).
    count : numpy.ndarray, shape (n,)
        Innovations counted.
    mse : numpy.ndarray, shape (n,)
        Mean squared innovation [rad²] (the one-step prediction error).
    """
    n = int(config.n or 0)
    tv, qv, rs, dt, x, cov = _prepare(config, t, q, reset, u, None)
    uv = _input(u, n, tv.size)
    out = np.empty((tv.size, n))
    stats = np.zeros((n, 4))
    _kernel(config.scalars(), config.arrays["s"], config.arrays["r"], x, cov, dt, qv, rs,
            uv * config.arrays["g"], out, out, stats)
    cnt = stats[:, 1]
    mse = np.where(cnt > 0, stats[:, 3] / np.maximum(cnt, 1.0), np.nan)
    return stats[:, 0], cnt, mse


@dataclass(frozen=True, eq=False)
class KalmanObserver:
    """The filter with the interface of :class:`ftc_control.core.observers.model_based.VelocityObserver`.

    ``init(t, q)``, ``step(state, t, q)`` (the input ``state.u`` held over the step) and
    ``with_input(state, u)``; the state has ``p1``, ``p2``, ``q`` and ``u``, so the
    node's and the offline simulator's path from the torque to F̂ = U serve it as they
    serve (27)/(43).
    """

    config: KalmanConfig

    def init(self, t: float, q: Any) -> KalmanState:
        """State at the first sample."""
        return initial_state(self.config, q, t)

    def step(self, state: KalmanState, t: float, q: Any) -> KalmanState:
        """Advance to the sample ``(t, q)``, with ``state.u`` held over the step.

        Raises
        ------
        FtcInputError
            If ``t <= state.t`` or ``q`` is not finite.
        """
        dt = float(t) - state.t
        if not dt > 0.0:
            raise FtcInputError(f"observer: time must increase, got t = {t!r} after "
                                f"{state.t!r}")
        new, _, _ = step(self.config, state, dt, q)
        return new._replace(t=float(t))

    def with_input(self, state: KalmanState, u: Any) -> KalmanState:
        """The same state with the input ``u`` [rad/s², shape (n,)] for the next step."""
        return state._replace(u=np.asarray(u, dtype=np.float64).reshape(-1).copy())
