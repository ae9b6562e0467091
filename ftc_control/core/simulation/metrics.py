"""Performance metrics of a closed-loop run (CONTRACT.md, ``metrics.json``).

Per joint: RMS and maximum tracking error after the transient, settling time, RMS
velocity-estimation error, peak torque and torque total variation. Each metric states the time
window it uses. Inputs are arrays sampled at the control instants (one row per sample).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from ftc_control.errors import FtcInputError

#: Metrics are computed after this much time, unless the caller says otherwise (s).
DEFAULT_TRANSIENT = 1.0
#: Share of late realtime periods above which a run did not keep its rate (``ftc demo``'s
#: warning, the report's latency section).
LATE_SHARE_LIMIT = 0.05
#: |e| must stay below this for the run to count as settled (rad).
DEFAULT_SETTLING_TOL = 0.01
#: ... and stay there for at least this long before the record ends (s).
DEFAULT_MIN_HOLD = 0.1


@dataclass(frozen=True)
class Window:
    """A closed time window [start, end] (s)."""

    start: float
    end: float

    def mask(self, t: np.ndarray) -> np.ndarray:
        """Boolean mask of the samples inside the window."""
        return (t >= self.start - 1e-12) & (t <= self.end + 1e-12)

    def as_list(self) -> list[float]:
        """[start, end] for JSON."""
        return [float(self.start), float(self.end)]


def settling_time(t: np.ndarray, err: np.ndarray, tol: float, *,
                  min_hold: float = DEFAULT_MIN_HOLD) -> float | None:
    """First time after which ``|err| <= tol`` holds to the end of the record.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Sample times (s), increasing.
    err : ndarray, shape (N,)
        Error of one joint.
    tol : float
        Tolerance (same unit as ``err``).
    min_hold : float
        The error must stay inside for at least this long before the end of the record (s);
        a run that only enters the band in its last moments has not settled.

    Returns
    -------
    float or None
        The settling time (s), ``t[0]`` if never outside, ``None`` if not settled.
    """
    outside = np.nonzero(np.abs(err) > tol)[0]
    if outside.size == 0:
        return float(t[0])
    last = int(outside[-1])
    if last + 1 >= t.shape[0] or t[-1] - t[last + 1] < min_hold:
        return None
    return float(t[last + 1])


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(x * x))) if x.size else float("nan")


def compute_metrics(t: np.ndarray, q: np.ndarray, qd: np.ndarray, tau: np.ndarray,
                    joints: Sequence[str], *, v: np.ndarray | None = None,
                    v_hat: np.ndarray | None = None, transient: float = DEFAULT_TRANSIENT,
                    settling_tol: float = DEFAULT_SETTLING_TOL) -> dict[str, Any]:
    """Metrics of one run.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Sample times (s).
    q, qd : ndarray, shape (N, n)
        Actual and desired position (rad).
    tau : ndarray, shape (N, n)
        Applied torque (N·m).
    joints : sequence of n str
    v, v_hat : ndarray, shape (N, n), optional
        True and estimated velocity (rad/s), for the estimation error.
    transient : float
        Start of the steady-state window, relative to ``t[0]`` (s).
    settling_tol : float
        Tolerance of the settling time (rad).

    Returns
    -------
    dict
        JSON-ready: ``windows``, ``settling_tolerance_rad``, and ``joints: {name: {...}}``.
    """
    t = np.asarray(t, dtype=float)
    n = len(joints)
    for name, arr in (("q", q), ("qd", qd), ("tau", tau)):
        if np.shape(arr) != (t.shape[0], n):
            raise FtcInputError(f"metrics: {name} has shape {np.shape(arr)}, expected "
                                f"({t.shape[0]}, {n})")
    if t.shape[0] < 2:
        raise FtcInputError(f"metrics: need at least 2 samples, got {t.shape[0]}")
    whole = Window(float(t[0]), float(t[-1]))
    steady = Window(min(float(t[0]) + transient, float(t[-1])), float(t[-1]))
    ms = steady.mask(t)
    e = np.asarray(q) - np.asarray(qd)
    out_j: dict[str, Any] = {}
    for j, name in enumerate(joints):
        tau_s = np.asarray(tau)[ms, j]
        row: dict[str, Any] = {
            "rms_tracking_error_rad": _rms(e[ms, j]),
            "max_tracking_error_rad": float(np.max(np.abs(e[ms, j]))),
            "settling_time_s": settling_time(t, e[:, j], settling_tol),
            "peak_torque_nm": float(np.max(np.abs(np.asarray(tau)[:, j]))),
            "torque_total_variation_nm": float(np.sum(np.abs(np.diff(tau_s)))),
        }
        if v is not None and v_hat is not None:
            row["rms_velocity_error_rad_s"] = _rms((np.asarray(v_hat) - np.asarray(v))[ms, j])
        else:
            row["rms_velocity_error_rad_s"] = None
        out_j[name] = row
    return {
        "windows": {
            "rms_tracking_error_rad": steady.as_list(),
            "max_tracking_error_rad": steady.as_list(),
            "settling_time_s": whole.as_list(),
            "rms_velocity_error_rad_s": steady.as_list(),
            "peak_torque_nm": whole.as_list(),
            "torque_total_variation_nm": steady.as_list(),
        },
        "settling_tolerance_rad": float(settling_tol),
        "settling_min_hold_s": DEFAULT_MIN_HOLD,
        "samples": int(t.shape[0]),
        "joints": out_j,
    }
