"""Elementwise functions of the paper: Sig (9), sgn, and the boundary-layer sat (48).

All functions work on float64 arrays of any shape and are compiled with numba so
that the control and observer kernels can call them without Python overhead.
"""
from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def sgn(x: np.ndarray) -> np.ndarray:
    """Sign function, ``sgn(0) = 0``.

    Parameters
    ----------
    x : ndarray of float64, any shape

    Returns
    -------
    ndarray, same shape: -1, 0 or +1.
    """
    return np.sign(x)


@njit(cache=True)
def sig(x: np.ndarray, alpha: float) -> np.ndarray:
    """``Sig(x)^alpha = |x|^alpha sgn(x)``, elementwise, eq. (9).

    Parameters
    ----------
    x : ndarray of float64, shape (n,)
    alpha : float
        Exponent; the paper uses 0 < alpha < 1, larger values are allowed.

    Returns
    -------
    ndarray of float64, shape (n,)
    """
    out = np.empty_like(x)
    for i in range(x.shape[0]):
        xi = x[i]
        if xi > 0.0:
            out[i] = xi ** alpha
        elif xi < 0.0:
            out[i] = -((-xi) ** alpha)
        else:
            out[i] = 0.0
    return out


@njit(cache=True)
def sat(x: np.ndarray, delta: float) -> np.ndarray:
    """Boundary-layer saturation of eq. (48): ``sgn(x/δ)`` outside ``|x| < δ``, ``x/δ`` inside.

    Parameters
    ----------
    x : ndarray of float64, shape (n,)
    delta : float
        Boundary-layer thickness δ > 0, in the unit of ``x``. ``delta <= 0`` gives ``sgn``.

    Returns
    -------
    ndarray of float64, shape (n,), values in [-1, 1].
    """
    if delta <= 0.0:
        return np.sign(x)
    out = np.empty_like(x)
    for i in range(x.shape[0]):
        r = x[i] / delta
        if r >= 1.0:
            out[i] = 1.0
        elif r <= -1.0:
            out[i] = -1.0
        else:
            out[i] = r
    return out
