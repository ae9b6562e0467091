"""Time base of a stream of joint samples: true steps, stale samples, resets.

Each incoming sample has a header stamp and a receive time [s]. The sample's instant
is its stamp, or its receive time when the stamp is zero (drivers that leave the
header empty). Against the last *accepted* sample, each sample is classified:

===========  =====================================================================
action       when
===========  =====================================================================
``RESET``    first sample, stamp jumped backwards, or gap > ``max_gap``: the
             estimator restarts from this sample (the node turns the reason into
             a warning)
``SKIP``     same instant as the last accepted sample (a repeated/stale sample,
             with the same or with different values), or a non-finite position:
             dropped, so that no zero or tiny step injects a spike
``STEP``     otherwise: advance the estimator by ``dt = t - t_last`` (the true,
             possibly non-uniform step)
===========  =====================================================================

Pure functions and a small state tuple; :func:`advance` (per sample, for the node)
and :func:`plan` (a whole log, for ``ftc observe``) share one compiled decision
function, so both classify every sample the same way.

Use with :mod:`ftc_control.core.differentiator`::

    p = plan(cfg, stamps, recv, q)
    keep = p.action != SKIP
    p1, p2 = differentiator.run(dcfg, p.t[keep], q[keep], reset=(p.action == RESET)[keep])
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numba
import numpy as np

from ftc_control.errors import FtcInputError, FtcParameterError

__all__ = ["STEP", "RESET", "SKIP", "REASONS", "TimebaseConfig", "TimebaseState",
           "Decision", "Plan", "initial", "advance", "plan", "describe"]

#: Actions.
STEP, RESET, SKIP = 0, 1, 2

#: Reason codes and their short names.
R_OK, R_FIRST, R_DUPLICATE, R_SAME_STAMP, R_BACKWARDS, R_GAP, R_NONFINITE = range(7)
REASONS = ("ok", "first sample", "duplicate sample", "same stamp, different values",
           "stamp jumped backwards", "gap longer than max_gap", "non-finite position")


@dataclass(frozen=True)
class TimebaseConfig:
    """Settings of the time base.

    Parameters
    ----------
    max_gap : float
        Longest step that is still integrated [s], > 0. A longer gap resets the
        estimator. About 10 nominal sample periods is a sound choice (0.1 s at
        100 Hz); 0.5 s is the default.
    """

    max_gap: float = 0.5

    def __post_init__(self) -> None:
        v = self.max_gap
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                or v <= 0:
            raise FtcParameterError("max_gap", f"expected a finite number > 0 s, got {v!r}")
        object.__setattr__(self, "max_gap", float(v))


class TimebaseState(NamedTuple):
    """Last accepted sample: instant [s] and positions (None before the first)."""

    t_last: float
    q_last: np.ndarray | None


class Decision(NamedTuple):
    """What to do with one sample."""

    action: int       #: STEP, RESET or SKIP
    reason: int       #: index into REASONS
    t: float          #: instant of the sample [s] (stamp, or receive time)
    dt: float         #: step since the last accepted sample [s] (0 unless STEP)
    message: str      #: human-readable reason ("" for a plain STEP)


class Plan(NamedTuple):
    """Decisions for a whole log, arrays of shape (N,)."""

    t: np.ndarray       #: instant of each sample [s]
    action: np.ndarray  #: int8, STEP/RESET/SKIP
    reason: np.ndarray  #: int8, index into REASONS
    dt: np.ndarray      #: step of each STEP sample [s], 0 elsewhere


def initial() -> TimebaseState:
    """State before the first sample."""
    return TimebaseState(float("nan"), None)


@numba.njit(cache=True)
def _decide(have_last: bool, t_last: float, q_last: np.ndarray, t: float,
            q: np.ndarray, max_gap: float) -> tuple[int, int]:
    for i in range(q.shape[0]):
        if not math.isfinite(q[i]):
            return SKIP, R_NONFINITE
    if not math.isfinite(t):
        return SKIP, R_NONFINITE
    if not have_last:
        return RESET, R_FIRST
    if t == t_last:
        for i in range(q.shape[0]):
            if q[i] != q_last[i]:
                return SKIP, R_SAME_STAMP
        return SKIP, R_DUPLICATE
    if t < t_last:
        return RESET, R_BACKWARDS
    if t - t_last > max_gap:
        return RESET, R_GAP
    return STEP, R_OK


@numba.njit(cache=True)
def _plan_kernel(t: np.ndarray, q: np.ndarray, max_gap: float, action: np.ndarray,
                 reason: np.ndarray, dt: np.ndarray) -> None:
    have_last = False
    t_last = 0.0
    q_last = np.zeros(q.shape[1])
    for k in range(t.shape[0]):
        a, r = _decide(have_last, t_last, q_last, t[k], q[k], max_gap)
        action[k] = a
        reason[k] = r
        dt[k] = t[k] - t_last if a == STEP else 0.0
        if a != SKIP:
            have_last = True
            t_last = t[k]
            q_last[:] = q[k]


def _instant(stamp: float, receive_time: float) -> float:
    return receive_time if (stamp == 0.0 or not math.isfinite(stamp)) else stamp


def describe(reason: int, t: float, t_last: float, max_gap: float) -> str:
    """Message for a decision (empty for a plain step)."""
    if reason == R_OK:
        return ""
    if reason == R_BACKWARDS:
        return f"{REASONS[reason]} by {t_last - t:.6g} s (from {t_last:.9g} to {t:.9g} s); " \
               "estimator reset"
    if reason == R_GAP:
        return f"{REASONS[reason]}: {t - t_last:.6g} s > {max_gap:.6g} s at t = {t:.9g} s; " \
               "estimator reset"
    if reason in (R_DUPLICATE, R_SAME_STAMP):
        return f"{REASONS[reason]} at t = {t:.9g} s; skipped"
    if reason == R_NONFINITE:
        return f"{REASONS[reason]} (or stamp) at t = {t:.9g} s; skipped"
    return REASONS[reason]


def advance(config: TimebaseConfig, state: TimebaseState, stamp: float,
            receive_time: float, q: Any) -> tuple[TimebaseState, Decision]:
    """Classify one sample.

    Parameters
    ----------
    config : TimebaseConfig
    state : TimebaseState
        From :func:`initial` or the previous call.
    stamp : float
        Header stamp [s]; 0 means "not set", then ``receive_time`` is used.
    receive_time : float
        Receive time [s].
    q : array_like, shape (n,)
        Positions [rad] (non-finite values make the sample a SKIP).

    Returns
    -------
    new_state : TimebaseState
    decision : Decision
    """
    qv = np.asarray(q, dtype=np.float64).reshape(-1)
    last = state.q_last
    have = last is not None
    if last is not None and last.shape != qv.shape:
        raise FtcInputError(f"q: expected {last.size} positions (as before), got {qv.size}")
    t = _instant(float(stamp), float(receive_time))
    q_last = last if last is not None else qv
    action, reason = _decide(have, state.t_last if have else 0.0, q_last, t, qv,
                             config.max_gap)
    dt = t - state.t_last if action == STEP else 0.0
    msg = describe(reason, t, state.t_last, config.max_gap)
    new_state = state if action == SKIP else TimebaseState(t, qv.copy())
    return new_state, Decision(int(action), int(reason), t, dt, msg)


def plan(config: TimebaseConfig, stamps: Any, receive_times: Any, q: Any) -> Plan:
    """Classify every sample of a log (same decisions as repeated :func:`advance`).

    Parameters
    ----------
    config : TimebaseConfig
    stamps : array_like, shape (N,)
        Header stamps [s] (0 = not set).
    receive_times : array_like, shape (N,) or None
        Receive times [s]; None if every stamp is set.
    q : array_like, shape (N, n)
        Positions [rad].

    Returns
    -------
    Plan
    """
    st = np.asarray(stamps, dtype=np.float64)
    qv = np.ascontiguousarray(np.asarray(q, dtype=np.float64))
    if st.ndim != 1 or qv.ndim != 2 or qv.shape[0] != st.size:
        raise FtcInputError(f"stamps, q: expected shapes (N,) and (N, n), got {st.shape} "
                            f"and {qv.shape}")
    unset = (st == 0.0) | ~np.isfinite(st)
    if receive_times is None:
        if unset.any():
            k = int(np.argmax(unset))
            raise FtcInputError(f"stamps: sample {k} has no stamp ({st[k]!r}) and no "
                                "receive time was given")
        t = st.copy()
    else:
        rt = np.asarray(receive_times, dtype=np.float64)
        if rt.shape != st.shape:
            raise FtcInputError(f"receive_times: expected shape {st.shape}, got {rt.shape}")
        t = np.where(unset, rt, st)
    action = np.empty(st.size, dtype=np.int8)
    reason = np.empty(st.size, dtype=np.int8)
    dt = np.empty(st.size)
    _plan_kernel(t, qv, config.max_gap, action, reason, dt)
    return Plan(t, action, reason, dt)
