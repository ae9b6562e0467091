"""Robot models: the interface the controllers and observers use, and the two-link arm of eq. (49).

The paper writes the manipulator as eq. (10), ``M(q) q̈ + C(q, q̇) q̇ + G(q) = τ``. The two-link planar
arm of eq. (49) moves in the horizontal plane (no gravity) and has viscous plus Coulomb friction
``f(q̇)`` where (10) has ``G(q)``. This module therefore works with the *bias* torque

    h(q, q̇) = C(q, q̇) q̇ + G(q) + f(q̇)                                   (10), (49)

so that ``M(q) q̈ + h(q, q̇) = τ + τ_d`` for the plant, and ``τ = M0(q) U + h0(q, v)`` for the
controllers (17), (22), (42) and (50), where ``M0, h0`` are the controller's (estimated) model
and ``v`` is the velocity the controller has (measured or estimated).

Units: rad, rad/s, rad/s², N·m, kg·m².
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar, Protocol, Sequence, runtime_checkable

import numpy as np
from numba import njit

from ftc_control.errors import FtcParameterError

#: Section 5, "actual values" of the two-link arm (inertia p1..p4 in kg·m², friction fv, fc).
PAPER_ACTUAL = {
    "inertia": (0.0398, 0.0026, -0.0015, 0.0081),
    "viscous_friction": (0.534684, 0.001),
    "coulomb_friction": (0.81958, 0.002),
}
#: Section 5, "estimated values" used by the controllers and observers under model uncertainty.
PAPER_ESTIMATED = {
    "inertia": (0.0286, 0.01624, -0.00045, 0.004923),
    "viscous_friction": (0.634384, 0.01196),
    "coulomb_friction": (0.91748, 0.044647),
}


@runtime_checkable
class RobotModel(Protocol):
    """What controllers, observers and the simulator need of a rigid manipulator with n joints."""

    n_joints: int

    def mass(self, q: np.ndarray) -> np.ndarray:
        """Inertia matrix M(q), shape (n, n), symmetric positive definite."""

    def bias(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Bias torque h(q, v) = C(q, v) v + G(q) + f(v), shape (n,)."""

    def forward(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Forward dynamics q̈ = M(q)^-1 (τ - h(q, v)), shape (n,)."""

    def inverse(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """Inverse dynamics τ = M(q) a + h(q, v), shape (n,)."""


# --- compiled kernels of eq. (49) ------------------------------------------------------------
# theta = [p1, p2, p3, p4, fv1, fv2, fc1, fc2, armature1, armature2, offset1, offset2]: (49)'s
# parameters, then the rotor inertias on M's diagonal and constant torque offsets in h (both 0
# in the paper's arm; what `ftc identify` fits for a real one)

@njit(cache=True, inline="always")
def _mass_cs(theta: np.ndarray, c2: float, s2: float) -> tuple[float, float, float]:
    """:func:`_mass` from cos q2 and sin q2 (the same operations)."""
    m11 = theta[0] + theta[1] + 2.0 * theta[2] * c2 - 2.0 * theta[3] * s2 + theta[8]
    m12 = theta[1] + theta[2] * c2 - theta[3] * s2
    m22 = theta[1] + theta[9]
    return m11, m12, m22


@njit(cache=True, inline="always")
def _bias_cs(theta: np.ndarray, c2: float, s2: float, v: np.ndarray) -> tuple[float, float]:
    """:func:`_bias` from cos q2 and sin q2 (the same operations)."""
    b = theta[2] * s2 + theta[3] * c2
    # C(q, q̇) q̇ with C = [[-2b q̇2, -b q̇2], [b q̇1, 0]]                         (49)
    h1 = -2.0 * b * v[1] * v[0] - b * v[1] * v[1]
    h2 = b * v[0] * v[0]
    # friction f_i = fv_i q̇_i + fc_i sgn(q̇_i)                                  (49)
    h1 += theta[4] * v[0] + theta[6] * np.sign(v[0]) + theta[10]
    h2 += theta[5] * v[1] + theta[7] * np.sign(v[1]) + theta[11]
    return h1, h2


@njit(cache=True)
def _mass(theta: np.ndarray, q: np.ndarray) -> tuple[float, float, float]:
    return _mass_cs(theta, np.cos(q[1]), np.sin(q[1]))


@njit(cache=True)
def two_link_mass(theta: np.ndarray, q: np.ndarray) -> np.ndarray:
    """M(q) of eq. (49), shape (2, 2)."""
    m11, m12, m22 = _mass(theta, q)
    out = np.empty((2, 2))
    out[0, 0] = m11
    out[0, 1] = m12
    out[1, 0] = m12
    out[1, 1] = m22
    return out


@njit(cache=True)
def _bias(theta: np.ndarray, q: np.ndarray, v: np.ndarray) -> tuple[float, float]:
    return _bias_cs(theta, np.cos(q[1]), np.sin(q[1]), v)


@njit(cache=True)
def two_link_bias(theta: np.ndarray, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """h(q, v) = C(q, v) v + f(v) of eq. (49), shape (2,)."""
    h1, h2 = _bias(theta, q, v)
    out = np.empty(2)
    out[0] = h1
    out[1] = h2
    return out


@njit(cache=True)
def _accel(theta: np.ndarray, q: np.ndarray, v: np.ndarray,
           t1: float, t2: float) -> tuple[float, float]:
    # cos q2 and sin q2 once for M and h: the RK4 plant evaluates this 40 times a period
    c2 = np.cos(q[1])
    s2 = np.sin(q[1])
    m11, m12, m22 = _mass_cs(theta, c2, s2)
    h1, h2 = _bias_cs(theta, c2, s2, v)
    r1 = t1 - h1
    r2 = t2 - h2
    det = m11 * m22 - m12 * m12
    return (m22 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det


@njit(cache=True)
def two_link_forward(theta: np.ndarray, q: np.ndarray, v: np.ndarray,
                     tau: np.ndarray) -> np.ndarray:
    """q̈ = M(q)^-1 (τ - h(q, v)) for eq. (49), shape (2,)."""
    a1, a2 = _accel(theta, q, v, tau[0], tau[1])
    out = np.empty(2)
    out[0] = a1
    out[1] = a2
    return out


@njit(cache=True)
def two_link_inverse(theta: np.ndarray, q: np.ndarray, v: np.ndarray,
                     a: np.ndarray) -> np.ndarray:
    """τ = M(q) a + h(q, v) for eq. (49), shape (2,)."""
    m11, m12, m22 = _mass(theta, q)
    h1, h2 = _bias(theta, q, v)
    out = np.empty(2)
    out[0] = m11 * a[0] + m12 * a[1] + h1
    out[1] = m12 * a[0] + m22 * a[1] + h2
    return out


@njit(cache=True)
def two_link_rk4(theta: np.ndarray, q: np.ndarray, v: np.ndarray, tau: np.ndarray,
                 t0: float, dt: float, nsub: int, dist_amp: np.ndarray,
                 dist_omega: float) -> tuple[np.ndarray, np.ndarray]:
    """Integrate eq. (49) over one control period with zero-order-hold torque.

    ``M(q) q̈ + h(q, q̇) = τ + τ_d(t)`` with ``τ_d(t) = a sin(ω t)`` (Section 5), by ``nsub``
    classical Runge-Kutta steps of ``dt / nsub``.

    Parameters
    ----------
    theta : ndarray, shape (12,)
        [p1, p2, p3, p4, fv1, fv2, fc1, fc2, armature1, armature2, offset1, offset2].
    q, v : ndarray, shape (2,)
        Position (rad) and velocity (rad/s) at ``t0``.
    tau : ndarray, shape (2,)
        Torque held over the period (N·m).
    t0, dt : float
        Start time and length of the period (s).
    nsub : int
        Number of RK4 substeps.
    dist_amp : ndarray, shape (2,)
        Disturbance amplitude a (N·m).
    dist_omega : float
        Disturbance angular frequency ω (rad/s).

    Returns
    -------
    q, v : ndarray, shape (2,), at ``t0 + dt``.
    """
    h = dt / nsub
    q1 = q[0]
    q2 = q[1]
    w1 = v[0]
    w2 = v[1]
    qa = np.empty(2)
    va = np.empty(2)
    for k in range(nsub):
        t = t0 + k * h
        s0 = np.sin(dist_omega * t)
        sm = np.sin(dist_omega * (t + 0.5 * h))
        s1 = np.sin(dist_omega * (t + h))
        qa[0] = q1
        qa[1] = q2
        va[0] = w1
        va[1] = w2
        a1, a2 = _accel(theta, qa, va, tau[0] + dist_amp[0] * s0, tau[1] + dist_amp[1] * s0)
        k1q1, k1q2, k1v1, k1v2 = w1, w2, a1, a2
        qa[0] = q1 + 0.5 * h * k1q1
        qa[1] = q2 + 0.5 * h * k1q2
        va[0] = w1 + 0.5 * h * k1v1
        va[1] = w2 + 0.5 * h * k1v2
        a1, a2 = _accel(theta, qa, va, tau[0] + dist_amp[0] * sm, tau[1] + dist_amp[1] * sm)
        k2q1, k2q2, k2v1, k2v2 = va[0], va[1], a1, a2
        qa[0] = q1 + 0.5 * h * k2q1
        qa[1] = q2 + 0.5 * h * k2q2
        va[0] = w1 + 0.5 * h * k2v1
        va[1] = w2 + 0.5 * h * k2v2
        a1, a2 = _accel(theta, qa, va, tau[0] + dist_amp[0] * sm, tau[1] + dist_amp[1] * sm)
        k3q1, k3q2, k3v1, k3v2 = va[0], va[1], a1, a2
        qa[0] = q1 + h * k3q1
        qa[1] = q2 + h * k3q2
        va[0] = w1 + h * k3v1
        va[1] = w2 + h * k3v2
        a1, a2 = _accel(theta, qa, va, tau[0] + dist_amp[0] * s1, tau[1] + dist_amp[1] * s1)
        k4q1, k4q2, k4v1, k4v2 = va[0], va[1], a1, a2
        q1 += h / 6.0 * (k1q1 + 2.0 * k2q1 + 2.0 * k3q1 + k4q1)
        q2 += h / 6.0 * (k1q2 + 2.0 * k2q2 + 2.0 * k3q2 + k4q2)
        w1 += h / 6.0 * (k1v1 + 2.0 * k2v1 + 2.0 * k3v1 + k4v1)
        w2 += h / 6.0 * (k1v2 + 2.0 * k2v2 + 2.0 * k3v2 + k4v2)
    qo = np.empty(2)
    vo = np.empty(2)
    qo[0] = q1
    qo[1] = q2
    vo[0] = w1
    vo[1] = w2
    return qo, vo


def _vector(name: str, value: Sequence[float], n: int) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (n,):
        raise FtcParameterError(name, f"expected {n} values, got shape {arr.shape}: {value!r}")
    if not np.all(np.isfinite(arr)):
        raise FtcParameterError(name, f"expected finite values, got {value!r}")
    return arr


@dataclass(frozen=True, eq=False)
class TwoLinkArm:
    """The two-link planar arm of eq. (49).

    Parameters
    ----------
    inertia : sequence of 4 floats
        Minimum inertia parameters p1, p2, p3, p4 (kg·m²).
    viscous_friction : sequence of 2 floats
        fv1, fv2 (N·m·s/rad), >= 0.
    coulomb_friction : sequence of 2 floats
        fc1, fc2 (N·m), >= 0.
    armature : sequence of 2 floats
        Rotor inertia reflected to each joint (kg·m²), >= 0, added to M's diagonal.
    torque_offset : sequence of 2 floats
        Constant torque in h (N·m).

    Raises
    ------
    FtcParameterError
        If a parameter has the wrong length, is not finite, a friction is negative, or M(q) is not
        positive definite for every q (``p2 > 0`` and ``p1 p2 > p3² + p4²``: the determinant of M is
        ``p1 p2 - (p3 cos q2 - p4 sin q2)²``).
    """

    inertia: Sequence[float]
    viscous_friction: Sequence[float] = (0.0, 0.0)
    coulomb_friction: Sequence[float] = (0.0, 0.0)
    prefix: str = "model"
    armature: Sequence[float] = (0.0, 0.0)
    torque_offset: Sequence[float] = (0.0, 0.0)
    theta: np.ndarray = field(init=False, repr=False)

    n_joints: ClassVar[int] = 2

    def __post_init__(self) -> None:
        p = _vector(f"{self.prefix}.inertia", self.inertia, 4)
        fv = _vector(f"{self.prefix}.viscous_friction", self.viscous_friction, 2)
        fc = _vector(f"{self.prefix}.coulomb_friction", self.coulomb_friction, 2)
        arm = _vector(f"{self.prefix}.armature", self.armature, 2)
        off = _vector(f"{self.prefix}.torque_offset", self.torque_offset, 2)
        if p[1] <= 0.0 or p[0] * p[1] <= p[2] ** 2 + p[3] ** 2:
            raise FtcParameterError(
                f"{self.prefix}.inertia",
                "M(q) must be positive definite for all q (need p2 > 0 and p1 p2 > p3² + p4²), "
                f"got p = {p.tolist()}")
        for name, arr in (("viscous_friction", fv), ("coulomb_friction", fc),
                          ("armature", arm)):
            if np.any(arr < 0.0):
                raise FtcParameterError(f"{self.prefix}.{name}",
                                        f"expected values >= 0, got {arr.tolist()}")
        object.__setattr__(self, "theta", np.concatenate([p, fv, fc, arm, off]))

    @classmethod
    def paper_actual(cls) -> TwoLinkArm:
        """The arm with Section 5's actual parameters."""
        return cls(**PAPER_ACTUAL)  # type: ignore[arg-type]

    @classmethod
    def paper_estimated(cls) -> TwoLinkArm:
        """The arm with Section 5's estimated parameters (the controllers' model)."""
        return cls(**PAPER_ESTIMATED)  # type: ignore[arg-type]

    def mass(self, q: np.ndarray) -> np.ndarray:
        """M(q) + diag(armature), shape (2, 2)."""
        return two_link_mass(self.theta, np.asarray(q, dtype=float))

    def bias(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """h(q, v) = C(q, v) v + f(v) + τ_o, shape (2,)."""
        return two_link_bias(self.theta, np.asarray(q, dtype=float), np.asarray(v, dtype=float))

    def coriolis(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """C(q, v) v alone (no friction), shape (2,)."""
        theta = self.theta.copy()
        theta[4:8] = 0.0
        theta[10:12] = 0.0
        return two_link_bias(theta, np.asarray(q, dtype=float), np.asarray(v, dtype=float))

    def friction(self, v: np.ndarray) -> np.ndarray:
        """f(v) = fv v + fc sgn(v) of (49), shape (2,) (N·m)."""
        v = np.asarray(v, dtype=float)
        return self.theta[4:6] * v + self.theta[6:8] * np.sign(v)

    def forward(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """q̈ = M^-1 (τ - h), shape (2,)."""
        return two_link_forward(self.theta, np.asarray(q, dtype=float),
                                np.asarray(v, dtype=float), np.asarray(tau, dtype=float))

    def inverse(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """τ = M a + h, shape (2,)."""
        return two_link_inverse(self.theta, np.asarray(q, dtype=float),
                                np.asarray(v, dtype=float), np.asarray(a, dtype=float))

    def kinetic_energy(self, q: np.ndarray, v: np.ndarray) -> float:
        """½ q̇ᵀ M(q) q̇ (J)."""
        v = np.asarray(v, dtype=float)
        return 0.5 * float(v @ self.mass(q) @ v)

    def integrate(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, t0: float, dt: float,
                  nsub: int, dist_amp: np.ndarray, dist_omega: float
                  ) -> tuple[np.ndarray, np.ndarray]:
        """One control period with ZOH torque and disturbance; see :func:`two_link_rk4`."""
        return two_link_rk4(self.theta, np.asarray(q, dtype=float), np.asarray(v, dtype=float),
                            np.asarray(tau, dtype=float), float(t0), float(dt), int(nsub),
                            np.asarray(dist_amp, dtype=float), float(dist_omega))
