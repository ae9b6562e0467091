"""Velocity observers of the paper: the finite-time observer (27) and the sliding-mode observer (43).

Both estimate ``p̂1 ≈ q`` and ``p̂2 ≈ q̇`` from sampled positions:

    (27)  p̂1' = p̂2 + L1 Sig(p̃1)^β1,   p̂2' = F̂ + L2 Sig(p̃1)^β2,   β1 = (1 + β2)/2
    (43)  p̂1' = p̂2 + L1 Sig(p̃1)^β1,   p̂2' = F̂ + L3 sgn(p̃1)

with ``p̃1 = q - p̂1`` and ``F̂ = U``, the commanded acceleration. The observer does not need the
controller's internals: for a torque command ``τ`` held over the next period,
``U = M0(q)^-1 (τ - h0(q, p̂2))`` (:func:`commanded_acceleration`), which equals (26) when the
torque comes from (22)/(42) and is not clipped.

Discretization (``discretization``), over the true step ``h = t_k - t_{k-1}`` of each sample:

explicit
    ``substeps`` classical RK4 steps, with ``q`` interpolated linearly between the samples and
    ``U`` held (the torque is held by the plant). ``boundary_layer > 0`` replaces ``sgn`` in
    (43) with ``sat`` of (48).
implicit
    One backward-Euler step with the correction terms taken at the end of the step and ``F̂``
    integrated exactly (:func:`implicit_observer_advance`); the new ``p̃1`` solves one scalar
    inclusion per joint (:func:`ftc_control.core.implicit.sig_sgn_inclusion`), the same step
    as the model-free observer's (:mod:`ftc_control.core.observers.differentiator`) with the model term.
    Unconditionally stable, so the gains can meet Remark 6 for the actual model error at any
    rate; (43)'s ``sgn`` cannot chatter. Derivation in docs/implicit.md.

The initial state follows the paper: ``p̂1 = q(0)``, ``p̂2 = 0`` (below (27)).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple, Sequence

import numpy as np
from numba import njit

from ftc_control.core.implicit import solve_radius
from ftc_control.core.dynamics.model import RobotModel, TwoLinkArm, two_link_forward
from ftc_control.core.dynamics.urdf import UrdfModel
from ftc_control.core.spec import diagonal_gain
from ftc_control.errors import FtcInputError, FtcParameterError

KINDS = ("finite_time", "sliding_mode")
DISCRETIZATIONS = ("explicit", "implicit")


@njit(cache=True, inline="always")
def _spow(x: float, a: float) -> float:
    """Scalar Sig(x)^a of (9)."""
    if x > 0.0:
        return x ** a
    if x < 0.0:
        return -((-x) ** a)
    return 0.0


@njit(cache=True, inline="always")
def _ssat(x: float, delta: float) -> float:
    """Scalar sat of (48) (sgn when delta <= 0)."""
    if delta <= 0.0:
        return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)
    r = x / delta
    return 1.0 if r >= 1.0 else (-1.0 if r <= -1.0 else r)


@njit(cache=True, inline="always")
def _rhs(p1: float, p2: float, q: float, u: float, kind: int, l1: float, l2: float,
         beta1: float, beta2: float, boundary_layer: float) -> tuple[float, float]:
    e = q - p1
    d1 = p2 + l1 * _spow(e, beta1)                     # first rows of (27), (43)
    if kind == 0:
        d2 = u + l2 * _spow(e, beta2)                  # (27)
    else:
        d2 = u + l2 * _ssat(e, boundary_layer)         # (43), l2 holding L3
    return d1, d2


@njit(cache=True)
def observer_advance(p1: np.ndarray, p2: np.ndarray, q0: np.ndarray, q1: np.ndarray,
                     u: np.ndarray, dt: float, substeps: int, kind: int, l1: np.ndarray,
                     l2: np.ndarray, beta1: float, beta2: float, boundary_layer: float
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Integrate (27) (``kind = 0``) or (43) (``kind = 1``) from one sample to the next.

    With ``U`` held and diagonal gains the observer equations decouple joint by joint, so each
    joint is integrated on its own with scalar arithmetic.

    Parameters
    ----------
    p1, p2 : ndarray, shape (n,)
        Estimate at the previous sample (rad, rad/s).
    q0, q1 : ndarray, shape (n,)
        Measured positions at the previous and the new sample (rad).
    u : ndarray, shape (n,)
        F̂ = U held over the step (rad/s²).
    dt : float
        True time between the samples (s), > 0.
    substeps : int
        RK4 steps per sample interval.
    kind : int
        0 for (27), 1 for (43).
    l1, l2 : ndarray, shape (n,)
        L1 and L2 (27) or L3 (43).
    beta1, beta2 : float
        Exponents (β2 unused by (43)).
    boundary_layer : float
        δ of (48) for (43); ``<= 0`` means ``sgn``.

    Returns
    -------
    p1, p2 : ndarray, shape (n,), at the new sample.
    """
    n = p1.shape[0]
    o1 = np.empty(n)
    o2 = np.empty(n)
    h = dt / substeps
    for i in range(n):
        a = p1[i]
        b = p2[i]
        dq = (q1[i] - q0[i]) / substeps
        ui = u[i]
        g1 = l1[i]
        g2 = l2[i]
        for k in range(substeps):
            qa = q0[i] + dq * k
            qm = qa + 0.5 * dq
            qb = qa + dq
            k1a, k1b = _rhs(a, b, qa, ui, kind, g1, g2, beta1, beta2, boundary_layer)
            k2a, k2b = _rhs(a + 0.5 * h * k1a, b + 0.5 * h * k1b, qm, ui, kind, g1, g2, beta1,
                            beta2, boundary_layer)
            k3a, k3b = _rhs(a + 0.5 * h * k2a, b + 0.5 * h * k2b, qm, ui, kind, g1, g2, beta1,
                            beta2, boundary_layer)
            k4a, k4b = _rhs(a + h * k3a, b + h * k3b, qb, ui, kind, g1, g2, beta1, beta2,
                            boundary_layer)
            a = a + h / 6.0 * (k1a + 2.0 * k2a + 2.0 * k3a + k4a)
            b = b + h / 6.0 * (k1b + 2.0 * k2b + 2.0 * k3b + k4b)
        o1[i] = a
        o2[i] = b
    return o1, o2


@njit(cache=True)
def implicit_observer_advance(p1: np.ndarray, p2: np.ndarray, q1: np.ndarray, u: np.ndarray,
                              dt: float, kind: int, l1: np.ndarray, l2: np.ndarray,
                              beta1: float, beta2: float) -> tuple[np.ndarray, np.ndarray]:
    """One implicit (backward-Euler) step of (27) (``kind = 0``) or (43) (``kind = 1``).

    With ``σ = q_k - p̂1⁺`` (p̃1 at the end of the step) and ``F̂ = U`` held::

        p̂2⁺ = p̂2 + h U + h L2 Sig(σ)^β2          ((43): h L3 s, s ∈ Sgn(σ))
        p̂1⁺ = p̂1 + h p̂2 + h² U / 2 + h L1 Sig(σ)^β1 + h² L2 Sig(σ)^β2

    (``U`` integrated exactly over the step, so a right model gives the exact velocity).
    Eliminating the new states: ``σ + h L1 Sig(σ)^β1 + h² L2 Sig(σ)^β2 ∋ w`` with the
    predicted innovation ``w = q_k - p̂1 - h p̂2 - h² U / 2``; the set-valued term of (43) is
    ``h² L3 Sgn(σ)``. In (43)'s sliding set (``|w| <= h² L3``) ``p̂1⁺ = q_k`` exactly and
    ``p̂2`` moves by less than ``h (|U| + L3)``.

    Parameters
    ----------
    p1, p2 : ndarray, shape (n,)
        Estimate at the previous sample (rad, rad/s).
    q1 : ndarray, shape (n,)
        Measured position at the new sample (rad).
    u : ndarray, shape (n,)
        F̂ = U held over the step (rad/s²).
    dt : float
        True time between the samples (s), > 0.
    kind : int
        0 for (27), 1 for (43).
    l1, l2 : ndarray, shape (n,)
        L1 and L2 (27) or L3 (43).
    beta1, beta2 : float
        Exponents (β2 unused by (43)).

    Returns
    -------
    p1, p2 : ndarray, shape (n,), at the new sample.
    """
    n = p1.shape[0]
    o1 = np.empty(n)
    o2 = np.empty(n)
    coef = np.empty(2)
    expo = np.empty(2)
    h = dt
    for i in range(n):
        w = q1[i] - p1[i] - h * p2[i] - 0.5 * h * h * u[i]
        c1 = h * l1[i]
        c2 = h * h * l2[i]
        aw = abs(w)
        sg = 1.0 if w > 0.0 else -1.0
        if kind == 1:
            if aw <= c2:                       # (43)'s sliding set: p̂1 = q exactly
                o1[i] = q1[i]
                o2[i] = p2[i] + h * u[i] + h * l2[i] * (w / c2)
                continue
            coef[0] = c1
            expo[0] = beta1
            r = solve_radius(aw - c2, 0.0, coef, expo, 1)
            o2[i] = p2[i] + h * u[i] + h * l2[i] * sg
        else:
            coef[0] = c1
            expo[0] = beta1
            coef[1] = c2
            expo[1] = beta2
            r = solve_radius(aw, 0.0, coef, expo, 2)
            o2[i] = p2[i] + h * u[i] + h * l2[i] * sg * r ** beta2
        o1[i] = q1[i] - sg * r
    return o1, o2


class ObserverState(NamedTuple):
    """State of a velocity observer between samples.

    Attributes
    ----------
    t : float
        Time of the last sample (s).
    p1, p2 : ndarray, shape (n,)
        Estimated position p̂1 (rad) and velocity p̂2 (rad/s) at ``t``.
    q : ndarray, shape (n,)
        Last measured position (rad).
    u : ndarray, shape (n,)
        F̂ = U to hold over the next interval (rad/s²).
    """

    t: float
    p1: np.ndarray
    p2: np.ndarray
    q: np.ndarray
    u: np.ndarray


@dataclass(frozen=True, eq=False)
class ObserverConfig:
    """Gains of (27) or (43); validated on construction.

    Parameters
    ----------
    kind : {"finite_time", "sliding_mode"}
        Observer (27) or (43).
    n_joints : int
    l1 : sequence of n floats
        Diagonal of L1 (> 0).
    l2 : sequence of n floats
        Diagonal of L2 of (27) (> 0).
    l3 : sequence of n floats
        Diagonal of L3 of (43) (> 0).
    beta1, beta2 : float
        Exponents in (0, 1); (27) requires ``β1 = (1 + β2) / 2`` (checked to 1e-9).
    boundary_layer : float
        δ (rad) replacing sgn in (43) by sat (48); 0 keeps sgn.
    substeps : int
        RK4 substeps per sample interval, >= 1 (explicit discretization).
    discretization : {"explicit", "implicit"}
        RK4 of the ODE, or one backward-Euler step with the corrections taken implicitly
        (:func:`implicit_observer_advance`; no boundary layer then).
    """

    kind: str
    n_joints: int = 2
    l1: Sequence[float] = (30.0, 50.0)
    l2: Sequence[float] = (500.0, 800.0)
    l3: Sequence[float] = (30.0, 20.0)
    beta1: float = 0.7
    beta2: float = 0.4
    boundary_layer: float = 0.0
    substeps: int = 10
    discretization: str = "explicit"
    arrays: dict[str, np.ndarray] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise FtcParameterError("observer_type",
                                    f"expected one of {', '.join(KINDS)}, got {self.kind!r}")
        n = self.n_joints
        arrays = {"l1": diagonal_gain("l1", self.l1, n)}
        if self.kind == "finite_time":
            arrays["l2"] = diagonal_gain("l2", self.l2, n)
        else:
            arrays["l2"] = diagonal_gain("l3", self.l3, n)
        for name in ("beta1", "beta2"):
            v = float(getattr(self, name))
            if not (np.isfinite(v) and 0.0 < v < 1.0):
                raise FtcParameterError(name, f"expected a value in (0, 1), got {v!r}")
        if self.kind == "finite_time" and abs(self.beta1 - (1.0 + self.beta2) / 2.0) > 1e-9:
            raise FtcParameterError(
                "beta1", f"observer (27) needs beta1 = (1 + beta2)/2 = {(1 + self.beta2) / 2:g} "
                         f"for beta2 = {self.beta2:g}, got {self.beta1:g}")
        bl = float(self.boundary_layer)
        if not (np.isfinite(bl) and bl >= 0.0):
            raise FtcParameterError("boundary_layer", f"expected a finite value >= 0, got {bl!r}")
        if self.discretization not in DISCRETIZATIONS:
            raise FtcParameterError("discretization", f"expected one of "
                                                      f"{', '.join(DISCRETIZATIONS)}, got "
                                                      f"{self.discretization!r}")
        if self.discretization == "implicit" and bl > 0.0:
            raise FtcParameterError("boundary_layer", f"the implicit discretization takes sgn "
                                                      f"of (43) as it is (it cannot chatter); "
                                                      f"expected 0, got {bl!r}")
        if not (isinstance(self.substeps, (int, np.integer)) and 1 <= self.substeps <= 10000):
            raise FtcParameterError("substeps", f"expected an integer in [1, 10000], "
                                                f"got {self.substeps!r}")
        object.__setattr__(self, "arrays", arrays)


@dataclass(frozen=True, eq=False)
class VelocityObserver:
    """The observer (27) or (43) as pure functions of an :class:`ObserverState`."""

    config: ObserverConfig

    def init(self, t: float, q: np.ndarray) -> ObserverState:
        """Initial state at the first sample: ``p̂1 = q``, ``p̂2 = 0``, ``U = 0`` (Section 3.2)."""
        q = np.array(q, dtype=float)
        n = self.config.n_joints
        if q.shape != (n,) or not np.all(np.isfinite(q)):
            raise FtcInputError(f"observer: expected {n} finite positions, got {q.tolist()!r}")
        return ObserverState(float(t), q.copy(), np.zeros(n), q.copy(), np.zeros(n))

    def with_input(self, state: ObserverState, u: np.ndarray) -> ObserverState:
        """The same state with F̂ = ``u`` (rad/s², shape (n,)) held over the next interval."""
        return ObserverState(state.t, state.p1, state.p2, state.q, np.asarray(u, dtype=float))

    def step(self, state: ObserverState, t: float, q: np.ndarray) -> ObserverState:
        """Advance from ``state.t`` to the new sample ``(t, q)``.

        Raises
        ------
        FtcInputError
            If ``t <= state.t`` (the caller resets the observer) or ``q`` is not finite.
        """
        dt = float(t) - state.t
        if not dt > 0.0:
            raise FtcInputError(f"observer: time must increase, got t = {t!r} after {state.t!r}")
        q = np.asarray(q, dtype=float)
        if q.shape != state.q.shape or not np.isfinite(q).all():
            raise FtcInputError(f"observer: expected {state.q.shape[0]} finite positions, "
                                f"got {q.tolist()!r}")
        c = self.config
        kind = 0 if c.kind == "finite_time" else 1
        if c.discretization == "implicit":
            p1, p2 = implicit_observer_advance(state.p1, state.p2, q, state.u, dt, kind,
                                               c.arrays["l1"], c.arrays["l2"], float(c.beta1),
                                               float(c.beta2))
        else:
            p1, p2 = observer_advance(state.p1, state.p2, state.q, q, state.u, dt,
                                      int(c.substeps), kind, c.arrays["l1"], c.arrays["l2"],
                                      float(c.beta1), float(c.beta2),
                                      float(c.boundary_layer))
        return ObserverState(float(t), p1, p2, q.copy(), state.u)


def commanded_acceleration(model: RobotModel, q: np.ndarray, v: np.ndarray,
                           tau: np.ndarray) -> np.ndarray:
    """F̂ = U = M0(q)^-1 (τ - h0(q, v)) for the observer, from a torque command.

    Parameters
    ----------
    model : RobotModel
        The nominal model (M0, h0).
    q : ndarray, shape (n,)
        Measured position (rad).
    v : ndarray, shape (n,)
        The observer's velocity estimate p̂2 (rad/s): F̂(p1, p̂2, U) of (27), (43).
    tau : ndarray, shape (n,)
        Torque command (N·m).

    Returns
    -------
    ndarray, shape (n,) (rad/s²).
    """
    # the compiled kernels of the model (the ones the compiled closed loop calls)
    if isinstance(model, TwoLinkArm):
        return two_link_forward(model.theta, q, v, tau)
    if isinstance(model, UrdfModel):
        return model.compiled_forward(q, v, tau)
    return model.forward(q, v, tau)
