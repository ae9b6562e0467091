"""Causal velocity baselines on non-uniform time stamps, and their error metric.

* :func:`backward_difference`: ``v_k = (q_k - q_{k-1}) / (t_k - t_{k-1})``.
* :func:`lowpass`: first-order low-pass ``τ y' = x - y`` discretized exactly for an
  input held constant over each step (step-invariant): ``y_k = y_{k-1} +
  (1 - exp(-dt_k / τ)) (x_k - y_{k-1})``, with ``τ = 1 / (2π f_c)``.
* :func:`best_lowpass_cutoff`: the cutoff of "backward difference + low-pass" that
  minimises the RMS error against a reference, per joint. Chosen on the data it is
  evaluated on, it is an *oracle-tuned* baseline (an upper bound on what that filter
  can do), not a causal design rule.
"""
from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np

from ftc_control.errors import FtcInputError, FtcParameterError

__all__ = ["backward_difference", "lowpass", "backward_difference_lowpass", "rms",
           "best_lowpass_cutoff"]


def _check_tq(t: Any, q: Any) -> tuple[np.ndarray, np.ndarray]:
    tv = np.asarray(t, dtype=np.float64)
    qv = np.asarray(q, dtype=np.float64)
    if qv.ndim == 1:
        qv = qv.reshape(-1, 1)
    if tv.ndim != 1 or qv.ndim != 2 or qv.shape[0] != tv.size:
        raise FtcInputError(f"t, q: expected shapes (N,) and (N, n), got {np.shape(t)} and "
                            f"{np.shape(q)}")
    dt = np.diff(tv)
    if dt.size and not (np.all(np.isfinite(dt)) and np.all(dt > 0)):
        k = int(np.argmax(~(np.isfinite(dt) & (dt > 0)))) + 1
        raise FtcInputError(f"t: expected strictly increasing instants, got t[{k - 1}] = "
                            f"{tv[k - 1]!r}, t[{k}] = {tv[k]!r}")
    return tv, qv


def backward_difference(t: Any, q: Any) -> np.ndarray:
    """Backward difference on the true steps.

    Parameters
    ----------
    t : array_like, shape (N,)
        Strictly increasing instants [s].
    q : array_like, shape (N, n)
        Positions [rad].

    Returns
    -------
    numpy.ndarray, shape (N, n)
        Velocity [rad/s]; row 0 is 0 (no previous sample, like the observer's p̂2(0)).
    """
    tv, qv = _check_tq(t, q)
    v = np.zeros_like(qv)
    if tv.size > 1:
        v[1:] = np.diff(qv, axis=0) / np.diff(tv)[:, None]
    return v


@numba.njit(cache=True)
def _lowpass_kernel(dt: np.ndarray, x: np.ndarray, omega: float, y: np.ndarray) -> None:
    y[0] = x[0]
    for k in range(1, x.shape[0]):
        a = 1.0 - math.exp(-omega * dt[k - 1])
        y[k] = y[k - 1] + a * (x[k] - y[k - 1])


def lowpass(t: Any, x: Any, cutoff_hz: float) -> np.ndarray:
    """First-order low-pass, exact for piecewise-constant input on non-uniform steps.

    Parameters
    ----------
    t : array_like, shape (N,)
        Strictly increasing instants [s].
    x : array_like, shape (N, n)
        Input signal.
    cutoff_hz : float
        Cutoff frequency f_c [Hz], > 0; ``inf`` passes x through unchanged.

    Returns
    -------
    numpy.ndarray, shape (N, n)
        Filtered signal; ``y[0] = x[0]``.
    """
    if isinstance(cutoff_hz, bool) or not isinstance(cutoff_hz, (int, float)) \
            or math.isnan(cutoff_hz) or cutoff_hz <= 0:
        raise FtcParameterError("cutoff_hz", f"expected a number > 0 Hz, got {cutoff_hz!r}")
    tv, xv = _check_tq(t, x)
    if math.isinf(cutoff_hz) or tv.size == 0:
        return xv.copy()
    y = np.empty_like(xv)
    _lowpass_kernel(np.diff(tv), np.ascontiguousarray(xv), 2.0 * math.pi * float(cutoff_hz), y)
    return y


def backward_difference_lowpass(t: Any, q: Any, cutoff_hz: float) -> np.ndarray:
    """Backward difference followed by :func:`lowpass` (row 0 stays 0)."""
    return lowpass(t, backward_difference(t, q), cutoff_hz)


def rms(err: Any, mask: Any = None) -> np.ndarray:
    """Root-mean-square per column over the rows selected by ``mask``.

    Parameters
    ----------
    err : array_like, shape (N, n)
    mask : array_like of bool, shape (N,), optional

    Returns
    -------
    numpy.ndarray, shape (n,)
    """
    e = np.asarray(err, dtype=np.float64)
    if e.ndim == 1:
        e = e.reshape(-1, 1)
    if mask is not None:
        m = np.asarray(mask, dtype=bool)
        if m.shape != (e.shape[0],):
            raise FtcInputError(f"mask: expected shape ({e.shape[0]},), got {m.shape}")
        e = e[m]
    if e.shape[0] == 0:
        raise FtcInputError("rms: no samples selected")
    return np.sqrt(np.mean(e * e, axis=0))


def best_lowpass_cutoff(t: Any, q: Any, v_ref: Any, cutoffs_hz: Any = None,
                        mask: Any = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per joint, the cutoff of backward difference + low-pass with the least RMS error.

    Parameters
    ----------
    t : array_like, shape (N,)
    q : array_like, shape (N, n)
        Positions [rad].
    v_ref : array_like, shape (N, n)
        Reference velocity [rad/s].
    cutoffs_hz : array_like, shape (K,), optional
        Candidate cutoffs [Hz] (``inf`` allowed: no filter). Default: 60 values
        log-spaced from 0.1 Hz to the Nyquist rate of the median step, plus ``inf``.
    mask : array_like of bool, shape (N,), optional
        Samples over which the RMS is taken.

    Returns
    -------
    best_hz : numpy.ndarray, shape (n,)
        Best cutoff per joint [Hz].
    cutoffs_hz : numpy.ndarray, shape (K,)
        The candidates.
    rms_table : numpy.ndarray, shape (K, n)
        RMS error [rad/s] for each candidate and joint.
    """
    tv, qv = _check_tq(t, q)
    ref = np.asarray(v_ref, dtype=np.float64).reshape(qv.shape)
    if cutoffs_hz is None:
        nyq = 0.5 / float(np.median(np.diff(tv)))
        cutoffs = np.append(np.geomspace(0.1, nyq, 60), np.inf)
    else:
        cutoffs = np.asarray(cutoffs_hz, dtype=np.float64).reshape(-1)
        if cutoffs.size == 0:
            raise FtcParameterError("cutoffs_hz", "expected at least one cutoff")
    bd = backward_difference(tv, qv)
    table = np.empty((cutoffs.size, qv.shape[1]))
    for i, fc in enumerate(cutoffs):
        table[i] = rms(lowpass(tv, bd, float(fc)) - ref, mask)
    return cutoffs[np.argmin(table, axis=0)], cutoffs, table
