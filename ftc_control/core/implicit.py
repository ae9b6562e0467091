"""Implicit (backward-Euler) evaluation of set-valued and non-Lipschitz terms, per scalar.

The discrete-time laws of ``switching = "implicit"`` (:mod:`ftc_control.core.control.laws`) and the
observers of ``discretization = "implicit"`` (:mod:`ftc_control.core.observers.model_based`) evaluate their
``sgn`` and ``Sig(·)^β`` terms of eq. (9) at the *end* of the step, as the implicit method of
Acary and Brogliato (Systems & Control Letters 59, 2010) does for the set-valued ``sgn`` and
Polyakov, Efimov and Brogliato (SIAM J. Control Optim. 57(1), 2019) for the homogeneous
``Sig^β`` terms. Eliminating the new state from a backward-Euler step leaves, per joint, one
scalar inclusion for the new value ``σ`` of the variable inside the terms::

    (1 + lin) σ + Σ_j c_j Sig(σ)^{e_j} + b Sgn(σ)  ∋  w,     lin, c_j, b >= 0, 0 < e_j < 1

where ``Sgn`` is the set-valued sign (``Sgn(0) = [-1, 1]``) and ``w`` is what the explicit part
of the step predicts. The left side is a maximal monotone, strictly increasing map of ``σ``, so
the inclusion has exactly one solution for every ``w`` (Brogliato and Polyakov, Int. J. Robust
Nonlinear Control 31(9), 2021, Section 3):

* ``|w| <= b``: ``σ = 0`` and the set-valued term takes the value ``w`` (its selection is
  ``w / b``): the variable lands on zero exactly, and stays there while the prediction stays
  inside the set, which is why the implicit ``sgn`` cannot chatter;
* otherwise ``σ = sgn(w) r`` with ``r > 0`` the root of ``(1 + lin) r + Σ c_j r^{e_j} = |w| - b``
  (closed form for one square-root term, else Newton from below on a concave increasing
  function: the iterates rise monotonically to the root, no bracketing needed). The root is
  the one of :func:`solve_radius`, which the implicit steps of the model-free observer
  and of the observers (27)/(43) share.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["sig_sgn_inclusion", "solve_radius"]


@njit(cache=True)
def solve_radius(w_abs: float, lin: float, coef: np.ndarray, expo: np.ndarray,
                 n_terms: int) -> float:
    """Root r >= 0 of (1 + lin) r + sum_j coef[j] r^expo[j] = w_abs, 0 < expo < 1."""
    if w_abs <= 0.0:
        return 0.0
    slope = 1.0 + lin
    if n_terms == 0:
        return w_abs / slope
    if n_terms == 1 and expo[0] == 0.5:
        # u = sqrt(r): slope u^2 + c u - w = 0, the cancellation-free root.
        c = coef[0]
        u = 2.0 * w_abs / (c + math.sqrt(c * c + 4.0 * slope * w_abs))
        return u * u
    # Start below the root: the smallest single-term root of "term = w / (terms)".
    part = w_abs / (n_terms + 1.0)
    r = part / slope
    for j in range(n_terms):
        rj = (part / coef[j]) ** (1.0 / expo[j])
        if rj < r:
            r = rj
    if r <= 0.0:  # the start underflowed (a remainder below ~1e-240): start at the tiniest r
        r = 1e-300
    # Newton on a concave increasing function from the left: monotone, no overshoot.
    for _ in range(100):
        g = slope * r - w_abs
        dg = slope
        for j in range(n_terms):
            p = coef[j] * r ** expo[j]
            g += p
            dg += expo[j] * p / r
        d = g / dg
        r -= d
        if r <= 0.0:  # not reachable in exact arithmetic; guards rounding
            r = 1e-300
        if abs(d) <= 1e-14 * r:
            break
    return r


@njit(cache=True)
def sig_sgn_inclusion(w: float, lin: float, c: float, e: float, b: float,
                      coef: np.ndarray, expo: np.ndarray) -> tuple[float, float, float]:
    """Solve ``(1 + lin) σ + c Sig(σ)^e + b Sgn(σ) ∋ w`` for the scalar ``σ``.

    Parameters
    ----------
    w : float
        Predicted value (the explicit part of the step).
    lin, c, b : float
        Coefficients >= 0 of the linear, the power and the set-valued term.
    e : float
        Exponent of the power term, in (0, 1).
    coef, expo : ndarray, shape (>= 1,)
        Scratch space for the root finder (overwritten).

    Returns
    -------
    sigma : float
        The solution.
    power : float
        ``Sig(σ)^e`` at the solution.
    selection : float
        The value in [-1, 1] the set-valued ``Sgn(σ)`` takes (``sgn(σ)`` when ``σ != 0``).
    """
    aw = abs(w)
    s = 1.0 if w > 0.0 else -1.0
    if aw <= b:
        if b > 0.0:
            return 0.0, 0.0, w / b
        return 0.0, 0.0, 0.0
    if c > 0.0:
        coef[0] = c
        expo[0] = e
        r = solve_radius(aw - b, lin, coef, expo, 1)
    else:
        r = (aw - b) / (1.0 + lin)
    return s * r, s * r ** e, s
