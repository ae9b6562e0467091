"""Finite-time tracking controllers: (15)-(17) with (21), OFTC (22)/(42), and FIDC (50).

Every law here computes a commanded acceleration ``U`` and the torque
``τ = M0(q) U + h0(q, v)`` through the controller's model (``M0, h0`` of
:mod:`ftc_control.core.dynamics.model`), where ``v`` is the velocity the controller has.

Choices where the paper leaves room (each documented at the equation):

* (22) and (42) write ``C(q, q̇) q̇`` although ``q̇`` is not measured. A real implementation
  can only use the estimate, so the bias term is ``h0(q, p̂2)``; likewise ``ẋ1`` inside
  ``φ̇`` of (21) is ``p̂2 - q̇_d``. With measured velocity (17) these are the true values.
* (22) and (42) differ only in the model the controller holds (exact ``M`` versus estimated
  ``M0``), which is a property of the scenario, not of the law: both are ``law = "oftc"``.
* (17) is (22) without the switching term; ``law = "ftc_state"`` ignores ``k3``.
* (49) has friction where (10) has gravity; the controllers compensate the model's friction
  ``F0(v)`` as (50) does explicitly, inside ``h0``.
* ``sgn`` in (22)/(42) can be replaced by the boundary-layer ``sat`` of (48) (Remark 8), or
  the law stepped implicitly (``switching = "implicit"``, :func:`ftc_accel_implicit`): the
  closed loop (18) is stepped over the hold interval with ``sgn``, ``Sig`` and ``φ`` at the
  end of the step, the velocity plan scaled for an inertia ratio ``γ̂``; with an optional
  one-step disturbance estimate (:class:`ControllerState`). Derivation and sources in
  docs/implicit.md.
* Saturation to ``max_effort`` is a safety layer applied after the law (not in the paper).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple, Sequence

import numpy as np
from numba import njit

from ftc_control.core.functions import sat, sig
from ftc_control.core.implicit import sig_sgn_inclusion
from ftc_control.core.dynamics.model import RobotModel, TwoLinkArm, two_link_inverse
from ftc_control.core.dynamics.urdf import UrdfModel
from ftc_control.core.spec import diagonal_gain
from ftc_control.errors import FtcParameterError

LAWS = ("ftc_state", "oftc", "fidc")
SWITCHING = ("sgn", "sat", "implicit")


@njit(cache=True)
def ftc_accel(x1: np.ndarray, x2: np.ndarray, ad: np.ndarray, k1: np.ndarray, k2: np.ndarray,
              k3: np.ndarray, alpha: float, lam: float, delta_phi: float,
              boundary_layer: float) -> np.ndarray:
    """Commanded acceleration of the finite-time laws (17), (22), (42).

    ``U = q̈_d - x1 - K2 Sig(z)^α + φ̇(x1) - K3 s(z)`` (26), with ``φ = -K1 Sig(x1)^α`` (16),
    ``z = x2 - φ(x1)`` (15)/(23), ``φ̇`` from (21), and ``s = sgn`` (``boundary_layer <= 0``)
    or ``sat`` of (48).

    Parameters
    ----------
    x1 : ndarray, shape (n,)
        Tracking error ``e = q - q_d`` (rad), (13).
    x2 : ndarray, shape (n,)
        Velocity error ``v - q̇_d`` (rad/s) with the measured or estimated velocity ``v``.
    ad : ndarray, shape (n,)
        Desired acceleration q̈_d (rad/s²).
    k1, k2, k3 : ndarray, shape (n,)
        Diagonals of K1, K2, K3 (``k3 = 0`` gives (17)).
    alpha : float
        Exponent α in (0, 1).
    lam, delta_phi : float
        Threshold λ and substitute Δ of (21) (rad).
    boundary_layer : float
        δ of (48); ``<= 0`` means ``sgn``.

    Returns
    -------
    ndarray, shape (n,): U (rad/s²).
    """
    n = x1.shape[0]
    phi = -k1 * sig(x1, alpha)
    z = x2 - phi
    phidot = np.empty(n)
    dpow = delta_phi ** (alpha - 1.0)
    for i in range(n):
        if x2[i] == 0.0:
            phidot[i] = 0.0
        elif abs(x1[i]) >= lam:
            phidot[i] = -k1[i] * alpha * abs(x1[i]) ** (alpha - 1.0) * x2[i]
        else:
            phidot[i] = -k1[i] * alpha * dpow * x2[i]
    return ad - x1 - k2 * sig(z, alpha) + phidot - k3 * sat(z, boundary_layer)


@njit(cache=True)
def ftc_accel_implicit(x1: np.ndarray, x2: np.ndarray, ad: np.ndarray, k1: np.ndarray,
                       k2: np.ndarray, k3: np.ndarray, alpha: float, step: float,
                       horizon: float, dh: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Commanded acceleration of (17)/(22)/(42), the closed loop (18) stepped implicitly.

    Per joint, with ``φ = -K1 Sig(x1)^α`` (16) and ``z = x2 - φ(x1)`` (15), the law plans the
    velocity error ``x2⁺`` the loop is to reach at the end of the hold interval ``h`` such
    that, with the position error it then has, ``x1⁺ = x1 + h x2⁺`` (backward Euler),

        z⁺ = x2⁺ - φ(x1⁺),   z⁺ = z - H x1 - H K2 Sig(z⁺)^α - H K3 s,   s ∈ Sgn(z⁺)

    (the second row of (18) stepped over the horizon ``H`` with its set-valued and ``Sig``
    terms at the end), and commands ``U = q̈_d + (x2⁺ - x2 - dh)/H``. Two scalar inclusions
    (:func:`sig_sgn_inclusion`), solved one after the other::

        z⁺ + H K2 Sig(z⁺)^α + H K3 Sgn(z⁺)  ∋  z - H x1
        x1⁺ + h K1 Sig(x1⁺)^α              =  x1 + h z⁺,      x2⁺ = (x1⁺ - x1)/h

    Both left sides are strictly increasing, so the plan is unique and continuous in the
    state, and the slopes of ``Sig`` at 0 cannot make it overshoot: no chattering, and no
    need for the regularization (21) of ``φ̇`` (φ is evaluated at ``x1⁺`` instead). With
    ``H = h`` and a plant that follows the plan (``x2`` moves by ``h U``, ``x1`` by
    ``h x2⁺``), ``z`` reaches 0 exactly within finitely many samples and stays there.
    For ``h, H -> 0`` with ``H = h`` this is (26), the law of (17), (22), (42).

    Parameters
    ----------
    x1, x2, ad : ndarray, shape (n,)
        Tracking error (rad), velocity error (rad/s), desired acceleration (rad/s²).
    k1, k2, k3 : ndarray, shape (n,)
        Diagonals of K1, K2, K3 (``k3 = 0``: (17) stepped implicitly).
    alpha : float
        α of (16)-(17).
    step : float
        Hold interval ``h`` (s), > 0.
    horizon : float
        ``H = γ̂ h`` (s), > 0: the interval times the inertia ratio ``γ̂`` the plan allows
        for (the plant may answer the command ``γ`` times more strongly than modelled).
    dh : ndarray, shape (n,)
        Change of the velocity error over the interval that the law does not produce (the
        disturbance estimate, rad/s; zeros without one).

    Returns
    -------
    U : ndarray, shape (n,)
        Commanded acceleration (rad/s²).
    y : ndarray, shape (n,)
        ``H (U - q̈_d)``: the change of the velocity error the feedback plans (rad/s), for
        the disturbance estimate of the next sample.
    """
    n = x1.shape[0]
    u_out = np.empty(n)
    y_out = np.empty(n)
    coef = np.empty(1)
    expo = np.empty(1)
    h = step
    big = horizon
    for i in range(n):
        a1 = abs(x1[i])
        sx = a1 ** alpha if x1[i] > 0.0 else (-(a1 ** alpha) if x1[i] < 0.0 else 0.0)
        z = x2[i] + k1[i] * sx
        zp, _sv, _sel = sig_sgn_inclusion(z - big * x1[i], 0.0, big * k2[i], alpha,
                                          big * k3[i], coef, expo)
        x1p, _p, _s = sig_sgn_inclusion(x1[i] + h * zp, 0.0, h * k1[i], alpha, 0.0, coef, expo)
        x2p = (x1p - x1[i]) / h
        u_out[i] = ad[i] + (x2p - x2[i] - dh[i]) / big
        y_out[i] = x2p - x2[i] - dh[i]
    return u_out, y_out


@njit(cache=True)
def disturbance_update(x2: np.ndarray, x2_prev: np.ndarray, y_prev: np.ndarray,
                       dh_prev: np.ndarray, beta: float) -> np.ndarray:
    """One-step disturbance estimate of the implicit law, filtered (docs/implicit.md).

    The raw estimate is what the velocity error did over the last interval beyond what the
    feedback planned, ``x2_k - x2_{k-1} - y_{k-1}`` (the delayed estimate of Su, Drakunov and
    Özgüner, IEEE TAC 45(3), 2000, as Acary, Brogliato and Orlov, IEEE TAC 57(5), 2012 use
    it with the implicit law); ``dh_k = dh_{k-1} + β (raw - dh_{k-1})``.

    Parameters
    ----------
    x2, x2_prev : ndarray, shape (n,)
        Velocity error now and at the previous sample (rad/s).
    y_prev : ndarray, shape (n,)
        The change the feedback planned at the previous sample (rad/s).
    dh_prev : ndarray, shape (n,)
        Previous estimate (rad/s per interval).
    beta : float
        Filter gain in (0, 1]; 1 takes the raw estimate as it is.

    Returns
    -------
    ndarray, shape (n,): the new estimate (rad/s per interval).
    """
    return dh_prev + beta * (x2 - x2_prev - y_prev - dh_prev)


@njit(cache=True)
def fidc_accel(e: np.ndarray, edot: np.ndarray, ad: np.ndarray, kp: np.ndarray,
               kd: np.ndarray, alpha1: float, alpha2: float) -> np.ndarray:
    """Commanded acceleration of FIDC (50): ``q̈_d - Kp Sig(e)^α1 - Kd Sig(ė)^α2`` (rad/s²)."""
    return ad - kp * sig(e, alpha1) - kd * sig(edot, alpha2)


def _exponent(name: str, value: float, low: float = 0.0, high: float = 1.0) -> float:
    v = float(value)
    if not (np.isfinite(v) and low < v < high):
        raise FtcParameterError(name, f"expected a value in ({low:g}, {high:g}), got {value!r}")
    return v


def _positive(name: str, value: float, *, allow_zero: bool = False) -> float:
    v = float(value)
    if not np.isfinite(v) or v < 0.0 or (v == 0.0 and not allow_zero):
        raise FtcParameterError(name, f"expected a finite value {'>=' if allow_zero else '>'} 0, "
                                      f"got {value!r}")
    return v


@dataclass(frozen=True, eq=False)
class ControllerConfig:
    """Gains and options of a controller; validated on construction.

    Parameters
    ----------
    law : {"ftc_state", "oftc", "fidc"}
        (17) with measured velocity, (22)/(42) with the observer's velocity, or FIDC (50).
    n_joints : int
    k1, k2, k3 : sequence of n floats
        Diagonals of K1, K2 (> 0) and K3 (>= 0) of (16), (17), (22).
    alpha : float
        α in (0, 1) of (16)-(17).
    lam, delta_phi : float
        λ > 0 and Δ > 0 of (21) (rad).
    switching : {"sgn", "sat", "implicit"}
        ``K3 sgn(ẑ)``, the boundary layer ``K3 sat(ẑ)`` of (48), or the implicit evaluation
        of the velocity terms (:func:`ftc_accel_implicit`).
    boundary_layer : float
        δ > 0 of (48) (rad/s), used when ``switching == "sat"``.
    inertia_ratio : float
        ``γ̂ > 0`` of the implicit law: its prediction horizon is ``γ̂ h``, so that the plant
        may answer the commanded acceleration up to ``2 γ̂`` times more strongly than the
        model (the eigenvalues of ``M(q)^-1 M0(q)``) before the sampled loop loses
        stability (less with delay; ``ftc tune`` computes it). 1: plain backward Euler.
    disturbance_filter : float
        β in [0, 1] of the implicit law's one-step disturbance estimate
        (:func:`disturbance_update`); 0 switches the estimate off.
    period : float
        Nominal control period h (s), > 0: the hold interval the implicit law plans for
        when the caller does not pass the step.
    kp, kd : sequence of n floats
        FIDC gains of (50), > 0.
    alpha1, alpha2 : float
        FIDC exponents of (50), in (0, 1).
    max_effort : sequence of n floats
        Per-joint torque limit (N·m), > 0; the command is clipped to ±max_effort.
    """

    law: str
    n_joints: int = 2
    k1: Sequence[float] = (50.0, 50.0)
    k2: Sequence[float] = (50.0, 50.0)
    k3: Sequence[float] = (20.0, 20.0)
    alpha: float = 0.8
    lam: float = 0.01
    delta_phi: float = 0.01
    switching: str = "sgn"
    boundary_layer: float = 0.05
    kp: Sequence[float] = (1000.0, 1000.0)
    kd: Sequence[float] = (500.0, 500.0)
    alpha1: float = 0.7
    alpha2: float = 2.0 * 0.7 / 1.7
    max_effort: Sequence[float] = (100.0, 100.0)
    inertia_ratio: float = 1.0
    disturbance_filter: float = 0.0
    period: float = 1e-3
    arrays: dict[str, np.ndarray] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if self.law not in LAWS:
            raise FtcParameterError("law", f"expected one of {', '.join(LAWS)}, got {self.law!r}")
        if self.switching not in SWITCHING:
            raise FtcParameterError("switching", f"expected one of {', '.join(SWITCHING)}, "
                                                 f"got {self.switching!r}")
        n = self.n_joints
        arrays = {
            "k1": diagonal_gain("k1", self.k1, n), "k2": diagonal_gain("k2", self.k2, n),
            "k3": diagonal_gain("k3", self.k3, n, allow_zero=True),
            "kp": diagonal_gain("kp", self.kp, n), "kd": diagonal_gain("kd", self.kd, n),
            "max_effort": diagonal_gain("max_effort", self.max_effort, n),
        }
        _exponent("alpha", self.alpha)
        _exponent("alpha1", self.alpha1)
        _exponent("alpha2", self.alpha2)
        _positive("lam", self.lam)
        _positive("delta_phi", self.delta_phi)
        _positive("boundary_layer", self.boundary_layer)
        _positive("inertia_ratio", self.inertia_ratio)
        _positive("period", self.period)
        beta = float(self.disturbance_filter)
        if not (np.isfinite(beta) and 0.0 <= beta <= 1.0):
            raise FtcParameterError("disturbance_filter",
                                    f"expected a value in [0, 1], got {self.disturbance_filter!r}")
        object.__setattr__(self, "arrays", arrays)

    @property
    def implicit(self) -> bool:
        """Does the law use the implicit evaluation (``switching == "implicit"``)?"""
        return self.switching == "implicit" and self.law != "fidc"


class ControllerState(NamedTuple):
    """What the implicit law keeps from one sample to the next (its disturbance estimate).

    Attributes
    ----------
    x2 : ndarray, shape (n,)
        Velocity error at the previous sample (rad/s).
    y : ndarray, shape (n,)
        The change of the velocity error the feedback planned there (rad/s).
    dh : ndarray, shape (n,)
        Disturbance estimate, as a change of the velocity error per interval (rad/s).
    """

    x2: np.ndarray
    y: np.ndarray
    dh: np.ndarray


@dataclass(frozen=True, eq=False)
class Controller:
    """A controller law bound to the controller's model.

    :meth:`compute` is a pure function of one sample. The implicit law with a disturbance
    estimate (``disturbance_filter > 0``) also needs the previous sample: :meth:`step` takes
    and returns a :class:`ControllerState` (``None`` at the first sample, after a reset, and
    for every other law).

    Parameters
    ----------
    config : ControllerConfig
    model : RobotModel
        The controller's model (``M0, h0``): exact for Theorem 3.1/4.1, estimated for 5.1.
    """

    config: ControllerConfig
    model: RobotModel

    def __post_init__(self) -> None:
        if self.model.n_joints != self.config.n_joints:
            raise FtcParameterError("joints", f"controller has {self.config.n_joints} joints, "
                                              f"model has {self.model.n_joints}")

    def _accel(self, q: np.ndarray, v: np.ndarray, qd: np.ndarray, vd: np.ndarray,
               ad: np.ndarray, state: ControllerState | None, dt: float | None
               ) -> tuple[np.ndarray, ControllerState | None]:
        c = self.config
        g = c.arrays
        e = q - qd
        x2 = v - vd
        if c.law == "fidc":
            return fidc_accel(e, x2, ad, g["kp"], g["kd"], c.alpha1, c.alpha2), None  # (50)
        k3 = g["k3"] if c.law == "oftc" else np.zeros_like(g["k3"])          # (17): no K3
        if not c.implicit:
            bl = c.boundary_layer if c.switching == "sat" else 0.0
            return ftc_accel(e, x2, ad, g["k1"], g["k2"], k3, c.alpha, c.lam, c.delta_phi,
                             bl), None
        h = c.period if dt is None else float(dt)
        beta = float(c.disturbance_filter)
        if beta > 0.0 and state is not None:
            dh = disturbance_update(x2, state.x2, state.y, state.dh, beta)
        else:
            dh = np.zeros_like(x2)
        u, y = ftc_accel_implicit(e, x2, ad, g["k1"], g["k2"], k3, c.alpha, h,
                                  c.inertia_ratio * h, dh)
        return u, (ControllerState(x2, y, dh) if beta > 0.0 else None)

    def accel(self, q: np.ndarray, v: np.ndarray, qd: np.ndarray, vd: np.ndarray,
              ad: np.ndarray) -> np.ndarray:
        """Commanded acceleration U (rad/s²), shape (n,), of the configured law (no state)."""
        return self._accel(q, v, qd, vd, ad, None, None)[0]

    def _torque(self, q: np.ndarray, v: np.ndarray, u: np.ndarray) -> np.ndarray:
        model = self.model
        # the compiled kernels of the model (the ones the compiled closed loop calls)
        if isinstance(model, TwoLinkArm):
            tau = two_link_inverse(model.theta, q, v, u)
        elif isinstance(model, UrdfModel):
            tau = model.compiled_inverse(q, v, u)
        else:
            tau = model.inverse(q, v, u)
        lim = self.config.arrays["max_effort"]
        return np.minimum(np.maximum(tau, -lim), lim)

    def compute(self, q: np.ndarray, v: np.ndarray, qd: np.ndarray, vd: np.ndarray,
                ad: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Torque and commanded acceleration for one sample, without state.

        Parameters
        ----------
        q : ndarray, shape (n,)
            Measured position (rad).
        v : ndarray, shape (n,)
            Measured (17), (50) or estimated p̂2 (22), (42) velocity (rad/s).
        qd, vd, ad : ndarray, shape (n,)
            Reference position, velocity, acceleration.

        Returns
        -------
        tau : ndarray, shape (n,)
            ``M0(q) U + h0(q, v)``, clipped to ±max_effort (N·m).
        u : ndarray, shape (n,)
            The law's commanded acceleration U (rad/s²).
        """
        u = self.accel(q, v, qd, vd, ad)
        return self._torque(q, v, u), u

    def step(self, state: ControllerState | None, q: np.ndarray, v: np.ndarray,
             qd: np.ndarray, vd: np.ndarray, ad: np.ndarray, dt: float | None = None
             ) -> tuple[np.ndarray, np.ndarray, ControllerState | None]:
        """:meth:`compute` with the state of the implicit law's disturbance estimate.

        Parameters
        ----------
        state : ControllerState or None
            From the previous sample; ``None`` starts without an estimate.
        q, v, qd, vd, ad : ndarray, shape (n,)
            As for :meth:`compute`.
        dt : float, optional
            The hold interval the implicit law plans for (s); default the configured period.

        Returns
        -------
        tau, u : ndarray, shape (n,)
            As for :meth:`compute`.
        state : ControllerState or None
            For the next sample (``None`` when the law keeps none).
        """
        u, new = self._accel(q, v, qd, vd, ad, state, dt)
        return self._torque(q, v, u), u, new
