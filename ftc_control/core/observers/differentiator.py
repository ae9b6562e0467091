"""Model-free finite-time velocity observer (robust exact differentiator), n joints.

Order 1: the paper's observers (27) and (43) with the model term set to zero
(:math:`\\hat F = 0`), per joint and with :math:`\\tilde p_1 = p_1 - \\hat p_1`::

    (27)  p̂1' = p̂2 + L1 Sig(p̃1)^β1          (43)  p̂1' = p̂2 + L1 Sig(p̃1)^β1
          p̂2' =      L2 Sig(p̃1)^β2                p̂2' =      L3 sgn(p̃1)

``Sig`` is eq. (9). Form (43) is form (27) with β2 = 0, so one implementation covers
both: ``l2`` holds L2 of (27) or L3 of (43). With β1 = 1/2, β2 = 0 this is Levant's
super-twisting robust exact differentiator (Levant, Automatica 34(3), 1998); the
paper's homogeneous choice is β2 = 2β1 - 1 (Section 5: β1 = 0.7, β2 = 0.4). An optional
acceleration term ``f_hat`` (the F̂ of (27)/(43), held over the step) can be passed;
the model-free observer leaves it zero.

Order 2: Levant's second-order robust exact differentiator in non-recursive form
(Levant, Int. J. Control 76(9/10), 2003), the same family with one more state, the
acceleration estimate p̂3, so that the bound is on the jerk instead of the
acceleration::

    p̂1' = p̂2 + L1 Sig(p̃1)^β1,   p̂2' = p̂3 + L2 Sig(p̃1)^β2,   p̂3' = L3 Sig(p̃1)^β3

with (β1, β2, β3) = (2/3, 1/3, 0) by default. (Here ``l3`` is the gain of the third
state; it is *not* the L3 of (43), which is ``l2`` with ``beta2 = 0`` at order 1.)

Discretization
--------------
An explicit Euler step of ``sgn`` chatters with amplitude ``h·L`` at low sample rates.
Here every correction term is evaluated *implicitly* at the end of the step (backward
Euler of the set-valued right-hand side), as in the implicit method of Acary &
Brogliato (Systems & Control Letters 59, 2010), its super-twisting form in Brogliato,
Polyakov & Efimov (IEEE Trans. Automatic Control 65(8), 2020) and the implicit
differentiators of Mojallizadeh, Brogliato & Acary (Int. J. Robust Nonlinear Control,
2021) and Carvajal-Rubio et al. (Int. J. Robust Nonlinear Control, 2021). With the
true step ``h = t_k - t_{k-1}`` of each sample, the new measurement ``q``, states
``z_0 = p̂1, z_1 = p̂2, ...`` and ``σ = q - z_0⁺`` (p̃1 at the end of the step)::

    z_m⁺ = z_m + h F̂ + h L_{m+1} Sig(σ)^β_{m+1}                 (top state, m = order)
    z_j⁺ = z_j + h z_{j+1}⁺ + h L_{j+1} Sig(σ)^β_{j+1}          (j = m-1, ..., 0)

except that the known term F̂ (order 1) is integrated exactly over the step (it adds
``h² F̂ / 2``, not ``h² F̂``, to p̂1), so that a perfect model gives the exact velocity.
Eliminating the new states leaves one scalar inclusion per joint for σ, with the
predicted innovation ``w = q - Σ_j h^j z_j - h^(m+1) F̂ / 2``::

    σ + Σ_j h^(j+1) L_{j+1} Sig(σ)^β_{j+1}  ∋  w

Its left side is maximal monotone in σ, so the solution is unique for every h > 0
and sign(σ) = sign(w). A zero exponent makes its term the set h^(m+1) L [-1, 1] at
σ = 0: when ``|w| <= h^(m+1) L_top`` the solution is σ = 0 with the selected sign
``w / (h^(m+1) L_top)``, so p̂1 = q exactly and the top state moves by less than
``h L_top``: no numerical chattering, and (order 1) the velocity estimate never
accelerates faster than L2 + |F̂|. Otherwise ``r = |σ| > 0`` solves
``r + Σ c_j r^β_j = |w|`` (the zero-exponent term moved to the right); for
super-twisting that is a quadratic in sqrt(r), solved in closed form, else a Newton
iteration started below the root (the left side is concave and increasing in r, so
the iterates rise monotonically to it).

State in, state out: the state is an array of shape (order + 1, n): row 0 is p̂1
[rad], row 1 p̂2 [rad/s], row 2 (order 2) p̂3 [rad/s²]. :func:`step` (one sample, for
the node) and :func:`run` (a whole log, for the offline tool) call the same compiled
kernel and give bit-identical numbers.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np

from ftc_control.core.implicit import solve_radius
from ftc_control.errors import FtcInputError, FtcParameterError

__all__ = [
    "DifferentiatorConfig",
    "gains_for_bound",
    "initial_state",
    "step",
    "run",
    "run_chunk",
    "LEVANT_LAMBDAS",
]

#: Dimensionless gain constants of the rule L_j = λ_j · bound^(1 - β_j), per order:
#: order 1 (super-twisting): L1 = 1.5 sqrt(La), L2 = 1.1 La (Levant 1998);
#: order 2: L1 = 2 Lj^(1/3), L2 = 2.12 Lj^(2/3), L3 = 1.1 Lj (Levant 2003, the
#: recursive λ = (2, 1.5, 1.1) written non-recursively: 2.12 = 1.5 sqrt(2)).
LEVANT_LAMBDAS: dict[int, tuple[float, ...]] = {1: (1.5, 1.1), 2: (2.0, 2.12, 1.1)}

_DEFAULT_EXPONENTS: dict[int, tuple[float, ...]] = {1: (0.5, 0.0), 2: (2.0 / 3.0, 1.0 / 3.0, 0.0)}


def _gain_array(name: str, value: Any, n: int | None) -> np.ndarray:
    try:
        arr = np.array(value, dtype=np.float64, ndmin=1)
    except (TypeError, ValueError):
        raise FtcParameterError(
            name, f"expected a list of positive numbers, got {value!r}") from None
    if arr.ndim != 1 or arr.size == 0:
        raise FtcParameterError(name, f"expected a non-empty 1-D list, got shape {arr.shape}")
    if n is not None and arr.size != n:
        raise FtcParameterError(name, f"expected one value per joint ({n}), got {arr.size}: "
                                      f"{arr.tolist()!r}")
    bad = ~np.isfinite(arr) | (arr <= 0.0)
    if bad.any():
        j = int(np.argmax(bad))
        raise FtcParameterError(
            name, f"expected finite values > 0, got {arr[j]!r} for joint {j}")
    arr.setflags(write=False)
    return arr


def _exponent(name: str, value: Any, low_open: bool) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise FtcParameterError(name, f"expected a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v) or v > 1.0 or v < 0.0 or (low_open and v == 0.0):
        left = "(" if low_open else "["
        raise FtcParameterError(name, f"expected a value in {left}0, 1], got {value!r}")
    return v


@dataclass(frozen=True, eq=False)
class DifferentiatorConfig:
    """Gains and exponents of the model-free observer for n joints.

    Parameters
    ----------
    l1 : array_like, shape (n,)
        L1 of (27)/(43), one per joint, > 0 [rad^(1-β1)/s].
    l2 : array_like, shape (n,)
        L2 of (27) (or L3 of (43) when ``beta2 == 0``), one per joint, > 0.
    l3 : array_like, shape (n,), optional
        Gain of the third state; given, it makes the observer order 2.
    beta1 : float, optional
        Exponent of the p̂1 correction, in (0, 1]. Default 1/2 (order 1) or 2/3 (order 2).
    beta2 : float, optional
        Exponent of the p̂2 correction, in [0, 1]. Default 0 (order 1: the sgn of (43),
        super-twisting) or 1/3 (order 2). The paper's (27) uses ``2*beta1 - 1``.
    beta3 : float, optional
        Exponent of the p̂3 correction (order 2), in [0, 1]. Default 0.

    Raises
    ------
    FtcParameterError
        Naming ``l1``, ``l2``, ``l3``, ``beta1``, ``beta2`` or ``beta3``.
    """

    l1: Any
    l2: Any
    l3: Any = None
    beta1: float | None = None
    beta2: float | None = None
    beta3: float | None = None

    def __post_init__(self) -> None:
        l1 = _gain_array("l1", self.l1, None)
        object.__setattr__(self, "l1", l1)
        object.__setattr__(self, "l2", _gain_array("l2", self.l2, l1.size))
        order = 1 if self.l3 is None else 2
        if order == 2:
            object.__setattr__(self, "l3", _gain_array("l3", self.l3, l1.size))
        elif self.beta3 is not None:
            raise FtcParameterError("beta3", "given, but l3 is not: beta3 needs an order-2 "
                                             "observer (set l3 too)")
        defaults = _DEFAULT_EXPONENTS[order]
        for j, name in enumerate(("beta1", "beta2", "beta3")[:order + 1]):
            value = getattr(self, name)
            value = defaults[j] if value is None else value
            object.__setattr__(self, name, _exponent(name, value, low_open=(j == 0)))

    @property
    def n(self) -> int:
        """Number of joints."""
        return int(self.l1.size)

    @property
    def order(self) -> int:
        """1 (states p̂1, p̂2) or 2 (p̂1, p̂2, p̂3)."""
        return 1 if self.l3 is None else 2

    def gain_matrix(self) -> np.ndarray:
        """Gains as an array of shape (order + 1, n) (row j is L_{j+1})."""
        rows = [self.l1, self.l2] + ([] if self.l3 is None else [self.l3])
        return np.ascontiguousarray(np.stack(rows))

    def exponents(self) -> np.ndarray:
        """Exponents (β1, β2[, β3]) as an array of shape (order + 1,)."""
        vals = [self.beta1, self.beta2] + ([] if self.l3 is None else [self.beta3])
        return np.array(vals, dtype=np.float64)


def gains_for_bound(bound: Any, n: int | None = None, *, order: int = 1,
                    lambdas: tuple[float, ...] | None = None) -> DifferentiatorConfig:
    """Levant's gains from the bound on the (order+1)-th derivative of the position.

    ``L_j = λ_j · bound^(1 - β_j)`` with the homogeneous exponents
    (order 1: β = (1/2, 0); order 2: β = (2/3, 1/3, 0)). Order 1: ``bound`` is the
    maximum |acceleration| La [rad/s²] and the rule gives L1 = 1.5 sqrt(La),
    L2 = 1.1 La; order 2: ``bound`` is the maximum |jerk| Lj [rad/s³]. In the absence
    of noise the observer is then exact after a finite time for every signal within
    the bound. See docs/observer_tuning.md for choosing the bound.

    Parameters
    ----------
    bound : float or array_like, shape (n,)
        Bound per joint, > 0.
    n : int, optional
        Number of joints, when ``bound`` is a scalar (default 1).
    order : int
        1 or 2.
    lambdas : tuple of float, optional
        Override :data:`LEVANT_LAMBDAS` (order + 1 values > 0).

    Returns
    -------
    DifferentiatorConfig
    """
    if order not in LEVANT_LAMBDAS:
        raise FtcParameterError("order", f"expected 1 or 2, got {order!r}")
    arr = _gain_array("bound", bound, None)
    if n is not None:
        if arr.size == 1:
            arr = np.full(n, arr[0])
        elif arr.size != n:
            raise FtcParameterError("bound", f"expected one value per joint ({n}), "
                                             f"got {arr.size}")
    lam = LEVANT_LAMBDAS[order] if lambdas is None else tuple(lambdas)
    if len(lam) != order + 1 or not all(
            isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
            and x > 0 for x in lam):
        raise FtcParameterError("lambdas", f"expected {order + 1} finite numbers > 0, "
                                           f"got {lambdas!r}")
    beta = _DEFAULT_EXPONENTS[order]
    gains = [lam[j] * arr ** (1.0 - beta[j]) for j in range(order + 1)]
    if order == 1:
        return DifferentiatorConfig(l1=gains[0], l2=gains[1])
    return DifferentiatorConfig(l1=gains[0], l2=gains[1], l3=gains[2])


# --------------------------------------------------------------------------- kernel

@numba.njit(cache=True)
def _kernel(gains: np.ndarray, expo: np.ndarray, z: np.ndarray, dt: np.ndarray,
            q: np.ndarray, reset: np.ndarray, f_hat: np.ndarray,
            out1: np.ndarray, out2: np.ndarray) -> None:
    """Advance the state z (order+1, n) in place over the N samples of q.

    Writes p̂1 to out1[k] and p̂2 to out2[k] after each sample k.
    """
    n_samples = q.shape[0]
    n = q.shape[1]
    m = gains.shape[0]  # number of states = order + 1
    const_f = f_hat.shape[0] == 1
    coef = np.empty(m)
    cexp = np.empty(m)
    corr = np.empty(m)
    for k in range(n_samples):
        if reset[k]:
            for i in range(n):
                z[0, i] = q[k, i]
                for j in range(1, m):
                    z[j, i] = 0.0
                out1[k, i] = q[k, i]
                out2[k, i] = 0.0
            continue
        h = dt[k]
        kf = 0 if const_f else k
        for i in range(n):
            f = f_hat[kf, i]
            # Predicted innovation w = q - sum_j h^j z_j - h^m f.
            w = q[k, i]
            hp = 1.0
            for j in range(m):
                w -= hp * z[j, i]
                hp *= h
            w -= 0.5 * hp * f  # F̂ integrated exactly over the step (order 1)
            # Coefficients h^(j+1) L_{j+1}; sort them into linear / power / set terms.
            lin = 0.0
            setc = 0.0
            n_terms = 0
            hp = h
            for j in range(m):
                c = hp * gains[j, i]
                e = expo[j]
                if e == 0.0:
                    setc += c
                elif e == 1.0:
                    lin += c
                else:
                    coef[n_terms] = c
                    cexp[n_terms] = e
                    n_terms += 1
                hp *= h
            w_abs = abs(w)
            sgn = 1.0 if w > 0.0 else -1.0
            if w_abs <= setc:
                # Inside the sliding set (only possible with a zero exponent): sigma = 0.
                r = 0.0
                sel = w / setc
            else:
                r = solve_radius(w_abs - setc, lin, coef, cexp, n_terms)
                sel = sgn
            for j in range(m):
                e = expo[j]
                if e == 0.0:
                    corr[j] = sel
                elif r == 0.0:
                    corr[j] = 0.0
                else:
                    corr[j] = sgn * r ** e
            # Backward Euler from the top state down.
            z[m - 1, i] = z[m - 1, i] + h * f + h * gains[m - 1, i] * corr[m - 1]
            for j in range(m - 2, 0, -1):
                z[j, i] = z[j, i] + h * z[j + 1, i] + h * gains[j, i] * corr[j]
            z[0, i] = q[k, i] - sgn * r
            out1[k, i] = z[0, i]
            out2[k, i] = z[1, i]


# --------------------------------------------------------------------------- API

def initial_state(q0: Any, order: int = 1) -> np.ndarray:
    """Initial observer state: p̂1 = q0, p̂2 = 0 (and p̂3 = 0), as in the paper.

    Parameters
    ----------
    q0 : array_like, shape (n,)
        First measured positions [rad], finite.
    order : int
        Observer order (``config.order``), 1 or 2.

    Returns
    -------
    numpy.ndarray, shape (order + 1, n)
        Row 0 p̂1 [rad], row 1 p̂2 [rad/s], row 2 p̂3 [rad/s²] (order 2).
    """
    if order not in (1, 2):
        raise FtcParameterError("order", f"expected 1 or 2, got {order!r}")
    try:
        q = np.array(q0, dtype=np.float64, ndmin=1)
    except (TypeError, ValueError):
        raise FtcInputError(f"q0: expected numbers, got {q0!r}") from None
    if q.ndim != 1:
        raise FtcInputError(f"q0: expected a 1-D array of positions, got shape {q.shape}")
    if not np.all(np.isfinite(q)):
        raise FtcInputError(f"q0: expected finite positions, got {q.tolist()!r}")
    z = np.zeros((order + 1, q.size))
    z[0] = q
    return z


def _as_positions(q: Any, shape: tuple[int, ...], what: str) -> np.ndarray:
    try:
        arr = np.asarray(q, dtype=np.float64)
    except (TypeError, ValueError):
        raise FtcInputError(f"{what}: expected numbers, got {q!r}") from None
    if arr.shape != shape:
        if arr.size == int(np.prod(shape)) and arr.ndim <= len(shape):
            arr = arr.reshape(shape)
        else:
            raise FtcInputError(f"{what}: expected shape {shape}, got {arr.shape}")
    return arr


def input_rows(name: str, value: Any, n: int, n_samples: int, unit: str) -> np.ndarray:
    """A per-sample input (the model term F̂ of (27)/(43), a Kalman filter's acceleration) as
    rows: shape (1, n) for one value held over every step, or (n_samples, n); zeros for None.

    Raises
    ------
    FtcInputError
        Naming ``name``, for something that is not numbers, of another shape, or not finite.
    """
    if value is None:
        return np.zeros((1, n))
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise FtcInputError(f"{name}: expected numbers, got {value!r}") from None
    if arr.ndim == 1:
        arr = arr.reshape(1, -1)
    if arr.ndim != 2 or arr.shape[1] != n or arr.shape[0] not in (1, n_samples):
        raise FtcInputError(f"{name}: expected shape ({n},) or ({n_samples}, {n}), got "
                            f"{np.shape(value)}")
    if not np.all(np.isfinite(arr)):
        raise FtcInputError(f"{name}: expected finite {unit}")
    return np.require(arr, requirements=["C", "W"])


def _f_hat(config: DifferentiatorConfig, f_hat: Any, n_samples: int) -> np.ndarray:
    if f_hat is not None and config.order != 1:
        raise FtcInputError("f_hat: a model term F̂ is only defined for the order-1 "
                            "observer (27)/(43)")
    return input_rows("f_hat", f_hat, config.n, n_samples, "values")


def step(config: DifferentiatorConfig, state: np.ndarray, dt: float, q: Any,
         f_hat: Any = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Advance the observer by one sample.

    Parameters
    ----------
    config : DifferentiatorConfig
    state : numpy.ndarray, shape (order + 1, n)
        State at the previous sample (not modified).
    dt : float
        True step from the previous sample to this one [s], > 0.
    q : array_like, shape (n,)
        Measured positions at this sample [rad], finite.
    f_hat : array_like, shape (n,), optional
        Model acceleration term F̂ of (27)/(43) held over the step [rad/s²]
        (default 0: model-free; order 1 only).

    Returns
    -------
    new_state : numpy.ndarray, shape (order + 1, n)
    p1_hat : numpy.ndarray, shape (n,)
        Estimated position [rad].
    p2_hat : numpy.ndarray, shape (n,)
        Estimated velocity [rad/s].

    Raises
    ------
    FtcInputError
        Wrong shapes, non-finite values or ``dt <= 0``.
    """
    n = config.n
    m = config.order + 1
    z = np.array(state, dtype=np.float64)  # a copy: the caller's state is not touched
    if z.shape != (m, n) or not np.all(np.isfinite(z)):
        raise FtcInputError(f"state: expected a finite array of shape ({m}, {n}), got "
                            f"shape {z.shape}")
    qv = _as_positions(q, (1, n), "q")
    if not np.all(np.isfinite(qv)):
        raise FtcInputError(f"q: expected finite positions, got {qv[0].tolist()!r}")
    try:
        h = float(dt)
    except (TypeError, ValueError):
        raise FtcInputError(f"dt: expected a number, got {dt!r}") from None
    if not math.isfinite(h) or h <= 0.0:
        raise FtcInputError(f"dt: expected a finite step > 0 s, got {dt!r}")
    fv = _f_hat(config, f_hat, 1)
    out1 = np.empty((1, n))
    out2 = np.empty((1, n))
    _kernel(config.gain_matrix(), config.exponents(), z, np.array([h]), qv,
            np.zeros(1, dtype=np.bool_), fv, out1, out2)
    return z, out1[0], out2[0]


def run(config: DifferentiatorConfig, t: Any, q: Any, *, reset: Any = None,
        f_hat: Any = None, start: tuple[float, np.ndarray] | None = None
        ) -> tuple[np.ndarray, np.ndarray]:
    """Run the observer over a whole log (same kernel as :func:`step`).

    :func:`run_chunk` does the same and also returns the final state, to process a
    long log in pieces (pass it back as ``start``).

    Parameters
    ----------
    config : DifferentiatorConfig
    t : array_like, shape (N,)
        Sample instants [s], strictly increasing (except into samples marked ``reset``).
    q : array_like, shape (N, n)
        Measured positions [rad], finite.
    reset : array_like of bool, shape (N,), optional
        Re-initialise the observer at these samples (:func:`initial_state`).
    f_hat : array_like, shape (n,) or (N, n), optional
        Model term F̂ on the step that ends at each sample (default 0; order 1 only).
    start : (float, numpy.ndarray of shape (order + 1, n)), optional
        ``(t_prev, state_prev)`` to continue from a previous chunk: sample 0 is then a
        step of ``t[0] - t_prev``. Without it, sample 0 initialises the observer.

    Returns
    -------
    p1_hat : numpy.ndarray, shape (N, n)
        Estimated positions [rad] after each sample.
    p2_hat : numpy.ndarray, shape (N, n)
        Estimated velocities [rad/s] after each sample.

    Raises
    ------
    FtcInputError
        Shapes, non-finite values, or a non-positive step into a sample that is not
        a reset.
    """
    p1, p2, _ = _run(config, t, q, reset, f_hat, start)
    return p1, p2


def _run(config: DifferentiatorConfig, t: Any, q: Any, reset: Any, f_hat: Any,
         start: tuple[float, np.ndarray] | None
         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    n = config.n
    m = config.order + 1
    try:
        tv = np.asarray(t, dtype=np.float64)
    except (TypeError, ValueError):
        raise FtcInputError(f"t: expected numbers, got {t!r}") from None
    if tv.ndim != 1:
        raise FtcInputError(f"t: expected shape (N,), got {tv.shape}")
    n_samples = tv.size
    qv = np.ascontiguousarray(_as_positions(q, (n_samples, n), "q"))
    if n_samples == 0:
        z0 = np.zeros((m, n)) if start is None else np.array(start[1], dtype=np.float64)
        return np.empty((0, n)), np.empty((0, n)), z0
    if reset is None:
        rs = np.zeros(n_samples, dtype=np.bool_)
    else:
        rs = np.array(reset, dtype=np.bool_)
        if rs.shape != (n_samples,):
            raise FtcInputError(f"reset: expected shape ({n_samples},), got {rs.shape}")
    dt = np.empty(n_samples)
    dt[1:] = np.diff(tv)
    if start is None:
        rs[0] = True
        dt[0] = 0.0
        z = np.zeros((m, n))
        t_prev = float("nan")
    else:
        t_prev = float(start[0])
        z = np.array(start[1], dtype=np.float64)
        if z.shape != (m, n) or not np.all(np.isfinite(z)):
            raise FtcInputError(f"start: expected a finite state of shape ({m}, {n}), got "
                                f"shape {z.shape}")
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
    out1 = np.empty((n_samples, n))
    out2 = np.empty((n_samples, n))
    _kernel(config.gain_matrix(), config.exponents(), z, dt, qv, rs,
            _f_hat(config, f_hat, n_samples), out1, out2)
    return out1, out2, z


def run_chunk(config: DifferentiatorConfig, t: Any, q: Any, *, reset: Any = None,
              f_hat: Any = None, start: tuple[float, np.ndarray] | None = None
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`run`, also returning the state after the last sample.

    Returns
    -------
    p1_hat, p2_hat : numpy.ndarray, shape (N, n)
    state : numpy.ndarray, shape (order + 1, n)
        State after the last sample; ``(t[-1], state)`` is the ``start`` of the next
        chunk.
    """
    return _run(config, t, q, reset, f_hat, start)
