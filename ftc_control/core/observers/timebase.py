"""Time base of a stream of joint samples: true steps, stale samples, resets, clock recovery.

Each incoming sample has a header stamp and a receive time [s]. The sample's *raw
instant* is its stamp, or its receive time when the stamp is zero (drivers that
leave the header empty). Against the last *accepted* sample, each sample is
classified:

===========  =====================================================================
action       when
===========  =====================================================================
``RESET``    first sample, stamp jumped backwards, or gap > ``max_gap``: the
             estimator restarts from this sample (the node turns the reason into
             a warning)
``SKIP``     no new information: same instant and same positions as the last
             accepted sample (a duplicate), the same instant with other positions
             (while the stamps are taken as they are), the same positions under a
             new stamp (``repeats="skip"``: a host that writes the latest sample
             again), or a non-finite position: dropped, so that no zero or tiny
             step injects a spike
``STEP``     otherwise: advance the estimator by ``dt`` (the true, possibly
             non-uniform step)
===========  =====================================================================

Three behaviours are switchable (:class:`TimebaseConfig`):

``max_gap``
    A fixed limit [s], or 0: ``gap_periods`` times the *observed period*, the median
    of the last :data:`RING` raw steps (a 30 Hz stream gets 0.67 s, a 1 kHz one
    20 ms, and the limit follows a change of rate within a few samples).
``repeats``
    ``"skip"``: identical positions (every joint, bit for bit) are no new
    information whatever the stamp; ``"keep"``: only a repeated stamp is; ``"auto"``:
    skip once the clock recovery has found a host's stamps (off their tick); keep while
    the clock is not known yet and on the source's own exact clock (a robot
    controller's: the same positions at a new tick are a new sample of joints standing
    still, and a robot at rest is answered).
``clock``
    Clock recovery for a source that samples on a fixed tick but whose samples are
    stamped by a host (its clock when it received or wrote them: jitter, delays,
    repeated rows, skipped ticks). ``"off"``: the raw instants are used. ``"on"``:
    once locked, the recovered instants are used. ``"auto"``: the clock is
    recovered all the same, and its instants are used while they make the motion
    more predictable than the raw instants do (see below); exact stamps (a robot
    controller's own clock) and true jittered sampling instants stay as they are.

Clock recovery
--------------
Model: sample ``k`` is taken at tick ``n_k`` of a clock of period ``P``, and
stamped ``t_k = a + n_k P + d_k`` with a delay ``d_k`` that is mostly small but may
be heavy tailed; ticks may be skipped (``n_k - n_{k-1} > 1``) and rows repeated.

1. *Acquisition*: the first :data:`ACQ` accepted samples (raw instants used) give
   the tick: among ``P = median step / m``, ``m = 1..8``, the largest whose phase
   coherence ``|mean exp(2πi h/P)|`` over the steps ``h`` is within 10 % of the
   best (the base tick of a source that sends every 5th or 6th tick, like a UR
   logger on its 2 ms controller clock, is the 2 ms, not the mean step); then a
   least-squares line ``t = a + n P`` through the samples, refitted without the
   points farther than 3 robust deviations.
2. *Tracking*: each new sample's tick increment ``Δ >= 1`` is the candidate that
   minimizes a robust cost of two parts: the apparent delay ``e = t - (τ_last + Δ P)``
   (Gaussian for a stamp *earlier* than its tick, Cauchy for a later one: stamps
   come late, not early) and, once moving, the misfit of the positions against a
   linear extrapolation of the last two accepted samples at ``Δ`` ticks (Cauchy,
   scaled by the running mean misfit). While the joints move, the positions tell a
   delayed sample from a skipped tick; at rest the delay decides, and a wrong
   choice costs nothing there. Then an α-β filter (gains shrinking from the
   least-squares values to :data:`ALPHA_MIN`, :data:`BETA_MIN`) updates the phase
   and ``P`` with the residual clipped at 3 robust deviations, so heavy-tailed
   delays pull on it only boundedly.
3. *The estimator's step* is ``Δ·P̂`` plus a slow pull (:data:`KAPPA`) toward the
   tracked phase: steps carry neither the stamps' jitter nor the phase filter's,
   and the instants stay within a few µs of the tick line.
   After :data:`REFIT` locked samples, whose ticks are known by then, period and phase
   are fitted again over all of them (Theil-Sen).
4. *Re-lock*: a gap keeps ``P̂`` and re-anchors the phase at the new sample;
   :data:`BAD_RUN` samples in a row off by more than 0.45 tick (a change of rate or
   tick) or a backward jump beyond ``max_gap`` start a new acquisition.
5. *Auto*: running means of the squared one-step extrapolation error under the raw
   and under the recovered instants, over the same samples; the recovered ones are
   used while their error is less than half the raw one's, and left again when it is
   more than twice, each choice held for at least :data:`AUTO_DWELL` samples (stamps
   that are not on their tick at all start on the recovered instants at the lock).
   While the recovered instants are in use, a stamp that does not increase is host
   jitter (a step like any other); on stamps taken as they are it is a jump back.

Pure functions and explicit state arrays: :func:`advance` (per sample, for the
node) and :func:`plan` (a whole log, for ``ftc observe``) share one compiled
decision function, so both classify and time every sample the same way.

Use with :mod:`ftc_control.core.observers.differentiator`::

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

__all__ = ["STEP", "RESET", "SKIP", "REASONS", "FLAGS", "TimebaseConfig", "TimebaseState",
           "Decision", "Plan", "initial", "advance", "plan", "describe", "summary"]

#: Actions.
STEP, RESET, SKIP = 0, 1, 2

#: Reason codes and their short names.
(R_OK, R_FIRST, R_DUPLICATE, R_SAME_STAMP, R_BACKWARDS, R_GAP, R_NONFINITE,
 R_REPEAT) = range(8)
REASONS = ("ok", "first sample", "duplicate sample", "same stamp, different values",
           "stamp jumped backwards", "gap longer than max_gap", "non-finite position",
           "repeated positions under a new stamp")

#: Flags of a decision (bits).
F_REPAIRED = 1    #: the instant used is the recovered one, not the raw stamp
F_LOCKED = 2      #: the clock was locked at this sample
F_RELOCK = 4      #: the clock locked (again) at this sample
F_UNLOCK = 8      #: the clock lost its lock at this sample
F_JITTER = 16     #: the stamp did not increase; taken as host jitter (clock locked)
F_RETRO = 32      #: the previous sample's tick was found one off (corrected here)
F_SLIP = 64       #: the phase was put back by whole ticks after a run of off samples
FLAGS = {F_REPAIRED: "repaired", F_LOCKED: "locked", F_RELOCK: "relock",
         F_UNLOCK: "unlock", F_JITTER: "jitter", F_RETRO: "late correction",
         F_SLIP: "phase slip"}

REPEATS = ("keep", "skip", "auto")
CLOCKS = ("off", "on", "auto")

#: Raw steps kept for the observed period (median), and samples of one acquisition.
RING = 16
ACQ = 16
#: Locked samples after which the period and phase are fitted again over all of them
#: (the acquisition's 16 can leave the period a few per cent off).
REFIT = 64
#: Smallest gains of the phase/period (α-β) filter.
ALPHA_MIN = 1.0 / 512.0
BETA_MIN = ALPHA_MIN * ALPHA_MIN / 2.0
#: Pull of the estimator's instants toward the tracked phase, per sample.
KAPPA = 1.0 / 256.0
#: Floor of the delay scale, in ticks.
SCALE_FLOOR = 0.02
#: Samples in a row off by more than 0.45 tick (the same way) that make a phase slip,
#: and how many slips within about SLIP_WINDOW samples end a lock.
SLIP_RUN = 3
SLIP_RUN_MOVING = 8
BAD_RUN = 12
#: Squared position change per tick, in running misfits, above which the positions
#: decide the tick (and a run of late stamps is delays, not a slip).
DECISIVE = 8.0
SLIP_WINDOW = 64.0
MAX_SLIPS = 2.5
#: Clip of the phase filter's residual, in delay scales (Huber: close to the median).
CLIP = 1.0
#: Weight of the newest sample in the running means (delay scale, misfit).
GAIN_RUNNING = 1.0 / 64.0
#: Weight of the newest sample in the share of late stamps (delay tail), its floor,
#: and the width of the tail relative to the delay scale.
GAIN_TAIL = 1.0 / 256.0
PTAIL_MIN = 1e-3
TAIL_WIDTH = 20.0
#: Hysteresis of the auto choice (factor on the mean squared extrapolation error), and
#: the samples it waits for before deciding (the running means settle).
SWITCH = 2.0
AUTO_SAMPLES = 32.0
AUTO_DWELL = 256.0
AUTO_MIN_MISFIT = 1e-18
#: Acquisition: periods tried around the median step, p0 (1 + k PERIOD_STEP) for
#: |k| <= PERIOD_GRID.
PERIOD_STEP = 0.0025
PERIOD_GRID = 40
#: Phase coherence of the steps on a tick: at least this to lock; this much to take a
#: fraction of the median step as the tick (steps exactly on a finer clock).
MIN_COHERENCE = 0.2
EXACT_COHERENCE = 0.98
#: Cost of taking the previous sample's tick as one off (a rare event; the positions
#: back it through the last spacing).
RETRO_COST = 4.0
#: Cost of taking the phase as one tick off with the last step right (more than the
#: largest saving one late stamp can give: log(TAIL_WIDTH / (sqrt(2 pi) PTAIL_MIN)) < 9).
SLIP_COST = 12.0
#: The running position misfit is floored by a slow running mean of itself (weight of
#: the newest sample GAIN_SLOW) over SLOW_FLOOR, and by RESOLUTION_MISFITS squared
#: resolutions (summed over joints; a quadratic extrapolation spreads one quantum of
#: noise to about 4.4).
RESOLUTION_MISFITS = 4.0
#: Second differences below this are rounding, not a quantum [rad] (2^32 counts per
#: revolution are 1.5e-9 rad).
RESOLUTION_MIN = 1e-10
GAIN_SLOW = 1.0 / 2048.0
SLOW_FLOOR = 16.0
#: Tick candidates per sample.
MAX_CANDIDATES = 8

# Layout of the scalar state array.
(_HAVE, _T_RAW, _T_RAW_PREV, _T_EST, _LOCKED, _PER, _T_REC, _SCALE, _K, _RING_N,
 _RING_POS, _ACQ_N, _A_RAW_L, _PE_REC, _A_N_L, _PE_REC_N, _USE_REC, _HAVE_PREV,
 _D_PREV, _BAD, _RAW_PREV_OK, _PTAIL, _P_SKIP, _MU_D, _BAD_SUM, _SLIPS, _BAD_TOTAL,
 _SPARE, _D_PREV2, _T_RAW_PREV2, _PE_QUAD, _PE_QUAD_N, _A_RAW_Q, _A_N_Q,
 _N_REPEAT, _A_REC_L, _A_REC_Q, _PE_SLOW, _HAVE_Q1, _HAVE_Q2, _TICKS, _A_DWELL, _N_TOTAL, _REFIT_N, _NC) = range(45)


@dataclass(frozen=True)
class TimebaseConfig:
    """Settings of the time base.

    Parameters
    ----------
    max_gap : float
        Longest step that is still integrated [s], > 0; a longer gap resets the
        estimator. 0: ``gap_periods`` times the observed period (median of recent
        steps). Default 0.5 s.
    gap_periods : float
        With ``max_gap = 0``: the limit in observed periods, > 1. Default 50.
    repeats : {"keep", "skip", "auto"}
        ``skip``: the same positions under a new stamp are skipped (no new
        information); ``keep``: only a repeated stamp is; ``auto``: skip once the
        stamps are found to be a host's (needs ``clock`` on or auto), keep before and on
        the source's own exact clock.
        Default ``keep``.
    clock : {"off", "on", "auto"}
        Clock recovery of host-stamped fixed-tick sources (see the module
        docstring). Default ``off``.
    """

    max_gap: float = 0.5
    gap_periods: float = 50.0
    repeats: str = "keep"
    clock: str = "off"

    def __post_init__(self) -> None:
        v = self.max_gap
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                or v < 0:
            raise FtcParameterError("max_gap", f"expected a finite number >= 0 s (0: "
                                               f"gap_periods x the observed period), got {v!r}")
        object.__setattr__(self, "max_gap", float(v))
        g = self.gap_periods
        if isinstance(g, bool) or not isinstance(g, (int, float)) or not math.isfinite(g) \
                or g <= 1:
            raise FtcParameterError("gap_periods", f"expected a finite number > 1, got {g!r}")
        object.__setattr__(self, "gap_periods", float(g))
        if self.repeats not in REPEATS:
            raise FtcParameterError("repeated_samples", f"expected one of "
                                                        f"{', '.join(REPEATS)}, got "
                                                        f"{self.repeats!r}")
        if self.clock not in CLOCKS:
            raise FtcParameterError("clock_recovery", f"expected one of {', '.join(CLOCKS)}, "
                                                      f"got {self.clock!r}")

    def array(self) -> np.ndarray:
        """The settings as the compiled kernel takes them."""
        return np.array([self.max_gap, self.gap_periods, REPEATS.index(self.repeats),
                         CLOCKS.index(self.clock)], dtype=np.float64)


class TimebaseState(NamedTuple):
    """State between samples.

    Attributes
    ----------
    t_last : float
        Instant the estimator used for the last accepted sample [s] (NaN before
        the first).
    q_last : numpy.ndarray or None
        Its positions (None before the first).
    c : numpy.ndarray, shape (45,)
        Scalars of the clock filter and the observed period.
    ring : numpy.ndarray, shape (RING,)
        Recent raw steps [s].
    acq : numpy.ndarray, shape (ACQ + 2 REFIT,)
        Raw instants of the acquisition under way [s]; then the raw instants and tick
        counts of the first REFIT locked samples (for the refit of the period).
    qs : numpy.ndarray, shape (4, n), or None
        Positions of the last three accepted samples, newest first; row 3 the smallest
        nonzero second difference of each joint seen (its resolution) [rad].
    """

    t_last: float
    q_last: np.ndarray | None
    c: np.ndarray
    ring: np.ndarray
    acq: np.ndarray
    qs: np.ndarray | None


class Decision(NamedTuple):
    """What to do with one sample."""

    action: int       #: STEP, RESET or SKIP
    reason: int       #: index into REASONS
    t: float          #: instant for the estimator [s] (raw or recovered)
    dt: float         #: step since the last accepted sample [s] (0 unless STEP)
    message: str      #: human-readable reason ("" for a plain STEP)
    t_raw: float = float("nan")   #: raw instant (stamp, or receive time) [s]
    ticks: int = 0    #: tick increment of the recovered clock (0: not locked)
    flags: int = 0    #: F_* bits
    period: float = float("nan")  #: tick period of the recovered clock [s] (NaN: none)
    max_gap: float = float("nan")  #: the gap limit in effect [s] (inf: none yet)
    t_rec: float = float("nan")    #: recovered instant: the tick line at this sample [s]


class Plan(NamedTuple):
    """Decisions for a whole log, arrays of shape (N,)."""

    t: np.ndarray       #: instant for the estimator [s] (recovered where repaired)
    action: np.ndarray  #: int8, STEP/RESET/SKIP
    reason: np.ndarray  #: int8, index into REASONS
    dt: np.ndarray      #: step of each STEP sample [s], 0 elsewhere
    t_raw: np.ndarray | None = None   #: raw instant of each sample [s]
    ticks: np.ndarray | None = None   #: int32, tick increment (0: clock not locked)
    flags: np.ndarray | None = None   #: int16, F_* bits
    period: np.ndarray | None = None  #: tick period at each sample [s] (NaN: none)
    max_gap: np.ndarray | None = None  #: gap limit in effect at each sample [s]
    t_rec: np.ndarray | None = None    #: recovered instant (raw where not locked) [s]


def initial() -> TimebaseState:
    """State before the first sample."""
    c = np.zeros(_NC)
    return TimebaseState(float("nan"), None, c, np.zeros(RING), np.zeros(ACQ + 2 * REFIT), None)


# --------------------------------------------------------------------------- kernel

@numba.njit(cache=True)
def _median(x: np.ndarray, m: int) -> float:
    return float(np.median(x[:m]))


@numba.njit(cache=True)
def _observed_gap(cfg: np.ndarray, c: np.ndarray, ring: np.ndarray) -> float:
    if cfg[0] > 0.0:
        return cfg[0]
    m = int(c[_RING_N])
    if m == 0:
        return math.inf
    return cfg[1] * _median(ring, m)


@numba.njit(cache=True)
def _push_step(c: np.ndarray, ring: np.ndarray, h: float) -> None:
    pos = int(c[_RING_POS])
    ring[pos] = h
    c[_RING_POS] = (pos + 1) % RING
    if c[_RING_N] < RING:
        c[_RING_N] += 1.0


@numba.njit(cache=True)
def _restart(c: np.ndarray, qs: np.ndarray, q: np.ndarray, t: float, out: np.ndarray,
             reason: int) -> None:
    """The estimator restarts at this sample (a long gap, a jump back): the time base
    starts its history here and says RESET for ``reason``."""
    c[_T_RAW] = t
    c[_T_EST] = t
    c[_RAW_PREV_OK] = 0.0
    qs[0, :] = q
    c[_HAVE_Q1] = 1.0
    c[_HAVE_Q2] = 0.0
    out[0] = RESET
    out[1] = reason


@numba.njit(cache=True)
def _start_acquisition(c: np.ndarray, acq: np.ndarray, t: float) -> None:
    c[_LOCKED] = 0.0
    c[_USE_REC] = 0.0
    c[_HAVE_PREV] = 0.0
    c[_BAD] = 0.0
    c[_BAD_SUM] = 0.0
    c[_BAD_TOTAL] = 0.0
    acq[0] = t
    c[_ACQ_N] = 1.0


@numba.njit(cache=True)
def _theil_sen(n: np.ndarray, t: np.ndarray, m: int) -> tuple[float, float]:
    """Median of the pairwise slopes, then the median intercept (robust line t = a + b n).

    Only pairs at least half the window apart: a near pair's slope carries the delays of
    two samples over one tick, a far pair's over many.
    """
    slopes = np.empty(m * (m - 1) // 2)
    k = 0
    for i in range(m):
        for j in range(i + 1, m):
            if n[j] != n[i]:
                slopes[k] = (t[j] - t[i]) / (n[j] - n[i])
                k += 1
    if k == 0:
        return math.nan, math.nan
    b = float(np.median(slopes[:k]))
    r = np.empty(m)
    for i in range(m):
        r[i] = t[i] - b * n[i]
    return float(np.median(r)), b


@numba.njit(cache=True)
def _refit(c: np.ndarray, acq: np.ndarray) -> None:
    """Period and phase again from the first REFIT locked samples (their ticks known)."""
    tt = np.empty(REFIT)
    nn = np.empty(REFIT)
    for i in range(REFIT):
        tt[i] = acq[ACQ + i] - acq[ACQ]
        nn[i] = acq[ACQ + REFIT + i]
    a, b = _theil_sen(nn, tt, REFIT)
    if not (abs(b / c[_PER] - 1.0) <= 0.1):
        return
    r = np.empty(REFIT)
    for i in range(REFIT):
        r[i] = tt[i] - (a + b * nn[i])
    c[_PER] = b
    c[_T_REC] = acq[ACQ] + a + float(np.median(r)) + b * nn[REFIT - 1]


@numba.njit(cache=True)
def _try_lock(c: np.ndarray, acq: np.ndarray) -> bool:
    """Tick period and phase from the acquisition's instants; True if locked."""
    m = ACQ - 1
    h = np.empty(m)
    for i in range(m):
        h[i] = acq[i + 1] - acq[i]
    hmed = float(np.median(h))
    if not hmed > 0.0:
        return False
    scores = np.empty(8)
    for j in range(8):
        p = hmed / (j + 1)
        re = 0.0
        im = 0.0
        for i in range(m):
            ph = 2.0 * math.pi * h[i] / p
            re += math.cos(ph)
            im += math.sin(ph)
        scores[j] = math.sqrt(re * re + im * im) / m
    # a base tick below the median step only when the steps sit on it exactly (a
    # controller clock); with jitter, the median step (coherence alone would let chance
    # alignments of the phases pick a fraction of the tick)
    p0 = 0.0
    for j in range(1, 8):
        if scores[j] >= EXACT_COHERENCE:
            p0 = hmed / (j + 1)
            if scores[0] >= EXACT_COHERENCE:
                p0 = hmed
            break
    if p0 == 0.0:
        if scores[0] < MIN_COHERENCE:
            return False
        p0 = hmed
    tt = np.empty(ACQ)
    for i in range(ACQ):
        tt[i] = acq[i] - acq[0]
    # ticks from the cumulative time (a late stamp shifts only its own tick), over a
    # growing window: the first 4 samples with the median step, then each window with
    # the robust line of the one before
    n = np.empty(ACQ)
    a = 0.0
    b = p0
    for w in (4, 8, ACQ, ACQ):
        for i in range(w):
            n[i] = math.floor((tt[i] - a) / b + 0.5)
        a, b = _theil_sen(n, tt, w)
        if not (abs(b / p0 - 1.0) <= 0.1):
            return False
    for i in range(ACQ):
        n[i] = math.floor((tt[i] - a) / b + 0.5)
    for i in range(1, ACQ):   # ticks increase: a late one gives way
        if n[i] <= n[i - 1]:
            n[i] = n[i - 1] + 1.0
    r = np.empty(ACQ)
    for i in range(ACQ):
        r[i] = tt[i] - (a + b * n[i])
    med = float(np.median(r))
    mad = float(np.median(np.abs(r - med)))
    c[_PER] = b
    c[_T_REC] = acq[0] + a + med + b * n[ACQ - 1]   # the centre of the delays
    c[_SCALE] = max(1.4826 * mad, SCALE_FLOOR * b)
    c[_K] = float(ACQ)
    c[_TICKS] = n[ACQ - 1] - n[0]
    c[_N_TOTAL] = 0.0
    c[_REFIT_N] = 0.0
    c[_PTAIL] = 0.05
    c[_P_SKIP] = 0.05
    c[_MU_D] = float(np.median(n[1:] - n[:-1]))
    c[_D_PREV] = n[ACQ - 1] - n[ACQ - 2]
    c[_HAVE_PREV] = 1.0
    c[_LOCKED] = 1.0
    c[_BAD] = 0.0
    c[_BAD_SUM] = 0.0
    c[_BAD_TOTAL] = 0.0
    c[_SLIPS] = 0.0
    c[_ACQ_N] = 0.0
    return True


@numba.njit(cache=True)
def _misfit(q: np.ndarray, qs: np.ndarray, x: float, a: float, b: float,
            quad: bool) -> float:
    """Squared distance of q from the extrapolation of the last samples to x.

    ``qs[0]``, ``qs[1]``, ``qs[2]`` were taken at 0, -a, -(a + b) (in any unit);
    quadratic through the three when ``quad`` and ``b > 0``, else linear through two.
    A linear extrapolation is biased by the acceleration (at a turning point that is all
    there is), a quadratic one amplifies the noise more (coarse encoders): the caller
    uses the one whose running misfit is smaller.
    """
    if quad and b > 0.0:
        w0 = x * (x + a) / (b * (a + b))
        w1 = -x * (x + a + b) / (a * b)
        w2 = (x + a + b) * (x + a) / ((a + b) * a)
        d = 0.0
        for i in range(q.shape[0]):
            e = q[i] - (w2 * qs[0, i] + w1 * qs[1, i] + w0 * qs[2, i])
            d += e * e
        return d
    r = x / a
    d = 0.0
    for i in range(q.shape[0]):
        e = q[i] - (qs[0, i] + (qs[0, i] - qs[1, i]) * r)
        d += e * e
    return d


@numba.njit(cache=True)
def _paired(c: np.ndarray, a: int, b: int, count: int, xa: float, xb: float) -> None:
    """Running means of two misfits of the same samples (each clipped at 100 x its mean)."""
    if c[count] == 0.0:
        c[a] = xa
        c[b] = xb
    else:
        c[a] += GAIN_RUNNING * (min(xa, 100.0 * c[a]) - c[a])
        c[b] += GAIN_RUNNING * (min(xb, 100.0 * c[b]) - c[b])
    c[count] += 1.0


@numba.njit(cache=True)
def _running(c: np.ndarray, mean: int, count: int, x: float) -> None:
    if c[count] == 0.0:
        c[mean] = x
    else:
        c[mean] += GAIN_RUNNING * (min(x, 100.0 * c[mean]) - c[mean])
    c[count] += 1.0


# --------------------------------------------------------------------------- one decision
# _decide runs the cases in order; each case is a kernel of its own below (numba compiles
# the calls into _decide: the per-sample cost is unchanged, bench/bench_ftc_observe.py).

@numba.njit(cache=True)
def _begin(cfg: np.ndarray, c: np.ndarray, ring: np.ndarray, t: float,
           out: np.ndarray) -> None:
    """The outputs every decision starts from: the raw instant, no step, the gap limit."""
    out[2] = t
    out[3] = 0.0
    out[4] = 0.0
    out[5] = 0.0
    out[6] = c[_PER] if c[_LOCKED] > 0.0 else math.nan
    out[7] = _observed_gap(cfg, c, ring)
    out[8] = t


@numba.njit(cache=True)
def _skip(c: np.ndarray, out: np.ndarray, reason: int, keep_instant: bool) -> None:
    """SKIP for ``reason``; ``keep_instant``: report the last accepted sample's instant."""
    out[0] = SKIP
    out[1] = reason
    if keep_instant:
        out[2] = c[_T_EST]


@numba.njit(cache=True)
def _nonfinite(t: float, q: np.ndarray) -> bool:
    """A non-finite position or instant: the sample carries nothing usable."""
    for i in range(q.shape[0]):
        if not math.isfinite(q[i]):
            return True
    return not math.isfinite(t)


@numba.njit(cache=True)
def _first(c: np.ndarray, acq: np.ndarray, qs: np.ndarray, q: np.ndarray, t: float,
           clock: int, out: np.ndarray) -> None:
    """The first sample: the history starts here (and the clock's acquisition)."""
    c[_HAVE] = 1.0
    if clock > 0:
        _start_acquisition(c, acq, t)
    _restart(c, qs, q, t, out, R_FIRST)


@numba.njit(cache=True)
def _stale(cfg: np.ndarray, c: np.ndarray, qs: np.ndarray, q: np.ndarray, h_raw: float,
           clock: int) -> int:
    """R_DUPLICATE or R_REPEAT for a sample without news, else R_OK."""
    ql = qs[0]
    same_q = True
    for i in range(q.shape[0]):
        if q[i] != ql[i]:
            same_q = False
            break
    if h_raw == 0.0 and same_q:
        return R_DUPLICATE
    # auto: a repeat is no news once the clock shows a host's stamps (locked, off their
    # tick); on the source's own exact clock, and until the clock is known, it is a new
    # sample of joints standing still (a robot at rest must still be answered)
    host_clock = clock > 0 and c[_LOCKED] > 0.0 and (
        c[_USE_REC] > 0.0 or c[_SCALE] > SCALE_FLOOR * c[_PER] * (1.0 + 1e-9))
    if same_q and (cfg[2] == 1.0 or (cfg[2] == 2.0 and host_clock)):
        c[_N_REPEAT] += 1.0
        return R_REPEAT
    return R_OK


@numba.njit(cache=True)
def _discontinuity(c: np.ndarray, ring: np.ndarray, acq: np.ndarray, qs: np.ndarray,
                   q: np.ndarray, t: float, h_raw: float, max_gap: float, clock: int,
                   out: np.ndarray) -> bool:
    """A gap beyond ``max_gap`` or a jump back: RESET (a repeated stamp with other
    positions: SKIP). True if the sample was decided here."""
    locked = clock > 0 and c[_LOCKED] > 0.0
    # a stamp that does not increase is host jitter only on a stream already timed by
    # its recovered clock; on stamps taken as they are it is a jump back (or a repeat)
    jitter_ok = locked and c[_USE_REC] > 0.0
    if h_raw > max_gap:
        _push_step(c, ring, h_raw)
        if clock > 0:
            if locked:   # the tick goes on: keep the period, re-anchor the phase here
                c[_T_REC] = t
                c[_HAVE_PREV] = 0.0
                c[_BAD] = 0.0
            else:
                _start_acquisition(c, acq, t)
        _restart(c, qs, q, t, out, R_GAP)
        return True
    if h_raw < -max_gap or (h_raw <= 0.0 and not jitter_ok):
        if h_raw == 0.0:
            _skip(c, out, R_SAME_STAMP, True)
            return True
        if clock > 0:
            _start_acquisition(c, acq, t)
        _restart(c, qs, q, t, out, R_BACKWARDS)
        return True
    return False


@numba.njit(cache=True)
def _raw_misfits(c: np.ndarray, qs: np.ndarray, q: np.ndarray,
                 h_raw: float) -> tuple[float, float]:
    """Misfits of the linear and quadratic extrapolations on the raw instants (-1: none),
    for the auto choice."""
    d_raw = -1.0
    d_raw_q = -1.0
    if c[_RAW_PREV_OK] > 0.0 and h_raw > 0.0:
        h_prev = c[_T_RAW] - c[_T_RAW_PREV]
        h_prev2 = c[_T_RAW_PREV] - c[_T_RAW_PREV2] if c[_RAW_PREV_OK] > 1.0 else 0.0
        if h_prev > 0.0:
            d_raw = _misfit(q, qs, h_raw, h_prev, 0.0, False)
            if h_prev2 > 0.0:
                d_raw_q = _misfit(q, qs, h_raw, h_prev, h_prev2, True)
    return d_raw, d_raw_q


@numba.njit(cache=True)
def _acquire(c: np.ndarray, acq: np.ndarray, t: float, clock: int) -> int:
    """One more raw instant for the acquisition; at ACQ of them, try to lock. Flags."""
    flags = 0
    k = int(c[_ACQ_N])
    acq[k] = t
    c[_ACQ_N] = k + 1.0
    if k + 1 == ACQ:
        if _try_lock(c, acq):
            flags |= F_RELOCK
            # on; or auto on stamps that are not on their tick exactly (host stamps,
            # until the positions say otherwise: true sampling instants)
            if clock == 1 or c[_SCALE] > SCALE_FLOOR * c[_PER]:
                c[_USE_REC] = 1.0
            c[_PE_REC_N] = 0.0
            c[_PE_QUAD_N] = 0.0
            c[_A_N_L] = 0.0
            c[_A_N_Q] = 0.0
            c[_A_DWELL] = 0.0
        else:   # no tick found yet: slide the window by half
            half = ACQ // 2
            for i in range(ACQ - half):
                acq[i] = acq[i + half]
            c[_ACQ_N] = float(ACQ - half)
    return flags


@numba.njit(cache=True)
def _misfit_scale(c: np.ndarray, qs: np.ndarray, q: np.ndarray, quad: bool) -> float:
    """The scale of the positions' misfit in the tick cost.

    Near a standstill the running misfit shrinks to the encoder's quanta, and a single
    quantum would decide the tick: the misfit is floored by the positions' resolution
    (the smallest change of a second difference: a multiple of the quantum that is small
    even at speed) and by a slow mean of itself.
    """
    floor = 0.0
    for i in range(q.shape[0]):
        if qs[3, i] < math.inf:
            floor += qs[3, i] * qs[3, i]
    return max(c[_PE_QUAD] if quad else c[_PE_REC], c[_PE_SLOW] / SLOW_FLOOR,
               RESOLUTION_MISFITS * floor, 1e-300)


@numba.njit(cache=True)
def _best_tick(c: np.ndarray, qs: np.ndarray, q: np.ndarray, t: float, per: float,
               s: float, x: float, d_prev: float, have_pos: bool, use_pos: bool,
               b_prev: float, quad: bool, pe: float) -> tuple[int, int, float]:
    """The tick increment of this sample: the candidate of least robust cost.

    Returns ``(d, j, spacing)``: ``d`` ticks after the last sample's true tick, the last
    step ``j`` ticks off, and the last spacing that goes with it.
    """
    tr = c[_T_REC]
    d_hi = max(1, int(math.floor(x + 3.0 * s / per)))
    d_lo = max(1, d_hi - (MAX_CANDIDATES - 1))
    # a late stamp is a tail event of density p_tail / (TAIL_WIDTH s); an early one
    # is only the core's (Gaussian) deviation
    cap = math.log(TAIL_WIDTH / (math.sqrt(2.0 * math.pi) * max(c[_PTAIL], PTAIL_MIN)))
    d0 = max(1.0, math.floor(c[_MU_D] + 0.5))
    skip_cost = math.log(1.0 / min(max(c[_P_SKIP], PTAIL_MIN), 0.5))
    best = math.inf
    best_d = d_hi
    best_j = 0
    best_spacing = d_prev
    # candidates: this sample d ticks after the last one's true tick, and the phase
    # off by j ticks: (a) the last step was j ticks too long (j = 1: a delayed stamp
    # taken for a skipped tick; j = -1: a skipped tick taken for a delay), or (b) the
    # phase slipped by j ticks earlier on and the last step was right. All seen only
    # now, all rare (RETRO_COST); the positions tell (a) from (b) by the last spacing
    for variant in range(5):
        j = (0, 1, -1, 1, -1)[variant]
        spacing = d_prev - j if variant < 3 else d_prev
        if j != 0 and not (have_pos and spacing >= 1.0):
            continue
        lo = d_lo if j == 0 else 1
        hi = d_hi if j == 0 else int(math.floor(x + j + 3.0 * s / per))
        for d in range(lo, hi + 1):
            e = t - (tr + (d - j) * per)
            z = e / s
            cost = 0.5 * z * z
            if e > 0.0 and cost > cap:
                cost = cap
            # (a tick per repeated row since the last sample costs nothing: at rest
            # the rows repeat because the positions do, and time goes on)
            if d > d0 + c[_N_REPEAT]:
                cost += (d - d0 - c[_N_REPEAT]) * skip_cost
            # a slip of the phase alone changes no step: the positions cannot back it,
            # so it must cost more than any one late stamp (the cap) could save; nor
            # can a linear extrapolation back a longer last step (it sees only the
            # ratio of this step to the last), only the quadratic one
            cost += abs(j) * (RETRO_COST if variant < 3 and quad else SLIP_COST)
            if have_pos and use_pos:
                cost += 0.5 * _misfit(q, qs, float(d), spacing, b_prev, quad) / pe
            if cost < best:
                best = cost
                best_d = d
                best_j = j
                best_spacing = spacing
    return best_d, best_j, best_spacing


@numba.njit(cache=True)
def _update_clock(c: np.ndarray, t: float, per: float, s: float, d: int, j: int) -> float:
    """α-β update of phase and period at the chosen tick; the delay scale, tail and skip
    rates. Returns the apparent delay ``e`` [s]."""
    tr = c[_T_REC]
    d0 = max(1.0, math.floor(c[_MU_D] + 0.5))
    dj = d - j           # ticks from the last sample's tick as it was taken
    e = t - (tr + dj * per)
    # one clip for the whole lock, also while the gains are large (its first ~256 samples)
    ec = min(max(e, -CLIP * s), CLIP * s)
    kk = c[_K] + 1.0
    alpha = max(ALPHA_MIN, 2.0 * (2.0 * kk - 1.0) / (kk * (kk + 1.0)))
    beta = max(BETA_MIN, 6.0 / (kk * (kk + 1.0)))
    c[_K] = kk
    c[_T_REC] = tr + dj * per + alpha * ec
    c[_PER] = per + beta * ec / d
    c[_SCALE] = s + GAIN_RUNNING * (1.2533 * min(abs(e), 3.0 * s) - s)
    c[_PTAIL] += GAIN_TAIL * ((1.0 if e > 3.0 * s else 0.0) - c[_PTAIL])
    c[_P_SKIP] += GAIN_TAIL * ((1.0 if d > d0 else 0.0) - c[_P_SKIP])
    c[_MU_D] += GAIN_RUNNING * (d - c[_MU_D])
    return e


@numba.njit(cache=True)
def _update_misfits(c: np.ndarray, qs: np.ndarray, q: np.ndarray, d: int, spacing: float,
                    b_prev: float, d_raw: float, d_raw_q: float) -> None:
    """Running misfits of both extrapolations at the chosen tick (they scale the
    positions' cost), and, sample by sample beside those on the raw instants, the pairs
    the auto choice compares."""
    rec_l = _misfit(q, qs, float(d), spacing, 0.0, False)
    _running(c, _PE_REC, _PE_REC_N, rec_l)
    if c[_PE_REC_N] <= 1.0:
        c[_PE_SLOW] = rec_l
    else:
        c[_PE_SLOW] += GAIN_SLOW * (min(rec_l, 100.0 * c[_PE_SLOW]) - c[_PE_SLOW])
    rec_q = -1.0
    if b_prev > 0.0:
        rec_q = _misfit(q, qs, float(d), spacing, b_prev, True)
        _running(c, _PE_QUAD, _PE_QUAD_N, rec_q)
    if d_raw >= 0.0:
        _paired(c, _A_RAW_L, _A_REC_L, _A_N_L, d_raw, rec_l)
    if d_raw_q >= 0.0 and rec_q >= 0.0:
        _paired(c, _A_RAW_Q, _A_REC_Q, _A_N_Q, d_raw_q, rec_q)


@numba.njit(cache=True)
def _auto_choice(c: np.ndarray, n: int) -> None:
    """clock auto: use the recovered instants while they extrapolate the positions
    SWITCH times better than the raw ones, each choice held AUTO_DWELL samples."""
    # compare like with like: the quadratic extrapolations when there are enough
    ka = _A_RAW_Q if c[_A_N_Q] >= AUTO_SAMPLES else _A_RAW_L
    kr = _A_REC_Q if c[_A_N_Q] >= AUTO_SAMPLES else _A_REC_L
    # (a misfit of a nanoradian is rounding, not a wrong time base)
    tiny = AUTO_MIN_MISFIT * n
    c[_A_DWELL] += 1.0
    if c[_A_N_L] >= AUTO_SAMPLES and max(c[ka], c[kr]) > tiny \
            and c[_A_DWELL] >= AUTO_DWELL:
        if c[_USE_REC] == 0.0 and SWITCH * c[kr] < c[ka]:
            c[_USE_REC] = 1.0
            c[_A_DWELL] = 0.0
        elif c[_USE_REC] > 0.0 and SWITCH * c[ka] < c[kr]:
            c[_USE_REC] = 0.0
            c[_A_DWELL] = 0.0


@numba.njit(cache=True)
def _repaired_instant(c: np.ndarray, d: int, per: float) -> float:
    """The estimator's instant on the recovered clock: ``d`` ticks on, pulled slowly
    (KAPPA) toward the tick line up to whole ticks (a late correction leaves one:
    harmless to a step)."""
    pred = c[_T_EST] + d * per
    off = c[_T_REC] - pred
    off -= per * math.floor(off / per + 0.5)
    return pred + KAPPA * off


@numba.njit(cache=True)
def _count_ticks(c: np.ndarray, acq: np.ndarray, t: float, d: int, spacing: float,
                 have_pos: bool) -> None:
    """Keep the chosen increment (the last one corrected when it was a tick off) and,
    over the first REFIT locked samples, their instants and ticks for the refit."""
    c[_D_PREV2] = spacing if have_pos else 0.0
    c[_D_PREV] = float(d)
    c[_HAVE_PREV] = 2.0 if have_pos else 1.0
    c[_TICKS] += d
    c[_N_TOTAL] += d
    kr = int(c[_REFIT_N])
    if kr < REFIT:
        acq[ACQ + kr] = t
        acq[ACQ + REFIT + kr] = c[_N_TOTAL]
        c[_REFIT_N] = kr + 1.0
        if kr + 1 == REFIT:
            _refit(c, acq)


@numba.njit(cache=True)
def _watch_phase(c: np.ndarray, acq: np.ndarray, qs: np.ndarray, t: float, e: float,
                 per: float, d_prev: float, have_pos: bool, use_pos: bool,
                 pe: float) -> int:
    """A run of samples off by more than 0.45 tick the same way: the phase slipped by
    whole ticks (skipped ticks taken for delays, at rest); put it back, and start over
    when that keeps happening (another rate or tick). Flags."""
    flags = 0
    c[_SLIPS] *= 1.0 - 1.0 / SLIP_WINDOW
    # (a longer run while the joints move fast enough for the positions to tell
    # the ticks apart: a few late stamps in a row are delays then)
    step2 = 0.0
    if have_pos:
        for i in range(qs.shape[1]):
            step2 += (qs[0, i] - qs[1, i]) ** 2
        step2 /= d_prev * d_prev
    decisive = use_pos and 0.5 * step2 / pe > DECISIVE
    run = SLIP_RUN_MOVING if decisive else SLIP_RUN
    if abs(e) > 0.45 * per:
        c[_BAD_TOTAL] += 1.0
        # a run off the same way; the least delayed of its samples says by how
        # many ticks the phase is off (delays alone rarely keep every one late)
        if c[_BAD] > 0.0 and (e > 0.0) == (c[_BAD_SUM] > 0.0):
            c[_BAD] += 1.0
            if abs(e) < abs(c[_BAD_SUM]):
                c[_BAD_SUM] = e
        else:
            c[_BAD] = 1.0
            c[_BAD_SUM] = e
        if c[_BAD] >= run:
            jump = math.floor(c[_BAD_SUM] / per + 0.5)
            c[_T_REC] += jump * per
            # whole ticks gained over the ticks since the lock (or the last slip): the
            # period was off by about that much
            c[_PER] += 0.5 * jump * per / max(c[_TICKS], 64.0)
            c[_TICKS] = 0.0
            c[_BAD] = 0.0
            c[_BAD_SUM] = 0.0
            c[_BAD_TOTAL] = 0.0
            c[_SLIPS] += 1.0
            flags |= F_SLIP
            if c[_SLIPS] > MAX_SLIPS:
                flags |= F_UNLOCK
                _start_acquisition(c, acq, t)
        elif c[_BAD_TOTAL] >= BAD_RUN:   # off, and not by whole ticks: lost
            flags |= F_UNLOCK
            _start_acquisition(c, acq, t)
    else:
        c[_BAD] = 0.0
        c[_BAD_SUM] = 0.0
        c[_BAD_TOTAL] = 0.0
    return flags


@numba.njit(cache=True)
def _track(c: np.ndarray, acq: np.ndarray, qs: np.ndarray, q: np.ndarray, t: float,
           h_raw: float, d_raw: float, d_raw_q: float,
           clock: int) -> tuple[float, float, int, int]:
    """A sample on a locked clock: its tick, the clock's update, the auto choice, the
    phase watch. Returns ``(t_est, t_rec, ticks, flags)``."""
    per = c[_PER]
    s = max(c[_SCALE], SCALE_FLOOR * per)
    x = (t - c[_T_REC]) / per
    d_prev = c[_D_PREV]
    have_pos = c[_HAVE_PREV] > 0.0 and d_prev > 0.0
    # stamps exactly on their tick (a controller's clock) decide alone: the positions
    # would only mislead (a sudden stop fits a shorter step better)
    exact = c[_SCALE] <= SCALE_FLOOR * per * (1.0 + 1e-9)
    use_pos = have_pos and c[_PE_REC_N] >= 4.0 and not exact
    b_prev = c[_D_PREV2] if c[_HAVE_PREV] > 1.0 else 0.0
    quad = b_prev > 0.0 and c[_PE_QUAD_N] >= 4.0 and c[_PE_QUAD] < c[_PE_REC]
    pe = _misfit_scale(c, qs, q, quad)
    d, j, spacing = _best_tick(c, qs, q, t, per, s, x, d_prev, have_pos, use_pos, b_prev,
                               quad, pe)
    e = _update_clock(c, t, per, s, d, j)
    if have_pos:
        _update_misfits(c, qs, q, d, spacing, b_prev, d_raw, d_raw_q)
    if clock == 2 and h_raw > 0.0:
        _auto_choice(c, q.shape[0])
    flags = F_LOCKED
    if h_raw <= 0.0:
        flags |= F_JITTER
    if j != 0:
        flags |= F_RETRO
    t_rec = c[_T_REC]
    t_est = t
    if c[_USE_REC] > 0.0:
        t_est = _repaired_instant(c, d, per)
        flags |= F_REPAIRED
    _count_ticks(c, acq, t, d, spacing, have_pos)
    flags |= _watch_phase(c, acq, qs, t, e, per, d_prev, have_pos, use_pos, pe)
    return t_est, t_rec, d, flags


@numba.njit(cache=True)
def _step(c: np.ndarray, qs: np.ndarray, q: np.ndarray, t: float, h_raw: float,
          t_est: float, t_rec: float, ticks: int, flags: int, out: np.ndarray) -> None:
    """STEP to ``t_est``; the sample becomes the last accepted one."""
    if t_est <= c[_T_EST]:
        # back on raw instants after recovered ones (auto, or a lost lock): the two
        # differ by the delay, so keep time increasing by the step the stamps say
        t_est = c[_T_EST] + (ticks * c[_PER] if ticks > 0 else max(h_raw, 0.0))
        if not t_est > c[_T_EST]:
            t_est = c[_T_EST] + c[_PER]
    out[0] = STEP
    out[1] = R_OK
    out[2] = t_est
    out[3] = t_est - c[_T_EST]
    out[4] = ticks
    out[5] = flags
    out[6] = c[_PER] if c[_LOCKED] > 0.0 else math.nan
    out[8] = t_rec
    c[_T_RAW_PREV2] = c[_T_RAW_PREV]
    c[_T_RAW_PREV] = c[_T_RAW]
    c[_RAW_PREV_OK] = min(c[_RAW_PREV_OK] + 1.0, 2.0) if h_raw > 0.0 else 0.0
    c[_T_RAW] = t
    c[_T_EST] = t_est
    if c[_HAVE_Q2] > 0.0:
        for i in range(q.shape[0]):
            d2 = abs(q[i] - 2.0 * qs[0, i] + qs[1, i])
            if d2 > RESOLUTION_MIN and d2 < qs[3, i]:   # (not the rounding of the sum)
                qs[3, i] = d2
    c[_HAVE_Q2] = 1.0 if c[_HAVE_Q1] > 0.0 else 0.0
    c[_HAVE_Q1] = 1.0
    qs[2, :] = qs[1]
    qs[1, :] = qs[0]
    qs[0, :] = q
    c[_N_REPEAT] = 0.0


@numba.njit(cache=True)
def _decide(cfg: np.ndarray, c: np.ndarray, ring: np.ndarray, acq: np.ndarray,
            qs: np.ndarray, t: float, q: np.ndarray, out: np.ndarray) -> None:
    """Classify and time one sample; updates the state arrays in place.

    out = [action, reason, t_est, dt, ticks, flags, period, max_gap, t_rec]
    """
    _begin(cfg, c, ring, t, out)
    if _nonfinite(t, q):
        _skip(c, out, R_NONFINITE, False)
        return
    clock = int(cfg[3])
    if c[_HAVE] == 0.0:
        _first(c, acq, qs, q, t, clock, out)
        return
    h_raw = t - c[_T_RAW]
    stale = _stale(cfg, c, qs, q, h_raw, clock)
    if stale != R_OK:
        _skip(c, out, stale, True)
        return
    if _discontinuity(c, ring, acq, qs, q, t, h_raw, out[7], clock, out):
        return
    # a step: forward, or (clock locked) a stamp that did not increase: host jitter
    if h_raw > 0.0:
        _push_step(c, ring, h_raw)
    d_raw, d_raw_q = _raw_misfits(c, qs, q, h_raw)
    t_est = t
    t_rec = t
    ticks = 0
    flags = 0
    if clock > 0 and not c[_LOCKED] > 0.0:
        flags = _acquire(c, acq, t, clock)
    elif clock > 0:
        t_est, t_rec, ticks, flags = _track(c, acq, qs, q, t, h_raw, d_raw, d_raw_q, clock)
    _step(c, qs, q, t, h_raw, t_est, t_rec, ticks, flags, out)


@numba.njit(cache=True)
def _plan_kernel(cfg: np.ndarray, t: np.ndarray, q: np.ndarray, action: np.ndarray,
                 reason: np.ndarray, t_out: np.ndarray, dt: np.ndarray, ticks: np.ndarray,
                 flags: np.ndarray, period: np.ndarray, gap: np.ndarray,
                 t_rec: np.ndarray) -> None:
    c = np.zeros(_NC)
    ring = np.zeros(RING)
    acq = np.zeros(ACQ + 2 * REFIT)
    qs = np.zeros((4, q.shape[1]))
    qs[3, :] = math.inf
    out = np.zeros(9)
    for k in range(t.shape[0]):
        _decide(cfg, c, ring, acq, qs, t[k], q[k], out)
        action[k] = int(out[0])
        reason[k] = int(out[1])
        t_out[k] = out[2]
        dt[k] = out[3]
        ticks[k] = int(out[4])
        flags[k] = int(out[5])
        period[k] = out[6]
        gap[k] = out[7]
        t_rec[k] = out[8]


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
    if reason in (R_DUPLICATE, R_SAME_STAMP, R_REPEAT):
        return f"{REASONS[reason]} at t = {t:.9g} s; skipped"
    if reason == R_NONFINITE:
        return f"{REASONS[reason]} (or stamp) at t = {t:.9g} s; skipped"
    return REASONS[reason]


def advance(config: TimebaseConfig, state: TimebaseState, stamp: float,
            receive_time: float, q: Any) -> tuple[TimebaseState, Decision]:
    """Classify and time one sample.

    Parameters
    ----------
    config : TimebaseConfig
    state : TimebaseState
        From :func:`initial` or the previous call (not modified).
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
    # a writable contiguous copy: a read-only view (a decoded message) would make numba
    # compile the kernel again, for seconds, at the first real sample
    qv = np.array(q, dtype=np.float64).reshape(-1)
    last = state.q_last
    if last is not None and last.shape != qv.shape:
        raise FtcInputError(f"q: expected {last.size} positions (as before), got {qv.size}")
    t = _instant(float(stamp), float(receive_time))
    c = state.c.copy()
    ring = state.ring.copy()
    acq = state.acq.copy()
    if state.qs is None:
        qs = np.zeros((4, qv.size))
        qs[3] = math.inf
    else:
        qs = state.qs.copy()
    out = np.zeros(9)
    t_raw_last = float(c[_T_RAW])
    _decide(config.array(), c, ring, acq, qs, t, qv, out)
    action, reason = int(out[0]), int(out[1])
    msg = describe(reason, t, t_raw_last, float(out[7]))
    if action == SKIP:
        new_state = TimebaseState(state.t_last, state.q_last, c, ring, acq, state.qs)
    else:
        new_state = TimebaseState(float(out[2]), qs[0].copy(), c, ring, acq, qs)
    return new_state, Decision(action, reason, float(out[2]), float(out[3]), msg, t,
                               int(out[4]), int(out[5]), float(out[6]), float(out[7]),
                               float(out[8]))


def plan(config: TimebaseConfig, stamps: Any, receive_times: Any, q: Any) -> Plan:
    """Classify and time every sample of a log (the decisions of repeated :func:`advance`).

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
    qv = np.require(np.asarray(q, dtype=np.float64), requirements=["C", "W"])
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
    n = st.size
    action = np.empty(n, dtype=np.int8)
    reason = np.empty(n, dtype=np.int8)
    t_out = np.empty(n)
    dt = np.empty(n)
    ticks = np.empty(n, dtype=np.int32)
    flags = np.empty(n, dtype=np.int16)
    period = np.empty(n)
    gap = np.empty(n)
    t_rec = np.empty(n)
    _plan_kernel(config.array(), np.require(t, requirements=["C", "W"]), qv, action, reason,
                 t_out, dt,
                 ticks, flags, period, gap, t_rec)
    return Plan(t_out, action, reason, dt, t, ticks, flags, period, gap, t_rec)


def summary(p: Plan) -> dict[str, Any]:
    """What the time base did over a log, as numbers (for reports and statistics).

    Parameters
    ----------
    p : Plan

    Returns
    -------
    dict
        ``samples``; ``steps``, ``resets`` (after the first sample), ``skipped``;
        ``by_reason`` (name -> count, every reason but ``ok``); ``repaired`` (samples
        timed by the recovered clock); ``locks`` (acquisitions), ``unlocks``,
        ``jitter`` (non-increasing stamps taken as jitter); ``skipped_ticks`` (ticks
        between consecutive locked samples beyond the most common increment);
        ``period`` (last tick period [s], None without a lock); ``observed_period``
        (median raw step [s]); ``max_gap`` (the last limit in effect [s]);
        ``repair_rms``, ``repair_max`` (|recovered - raw| over repaired samples [s]).
    """
    act = p.action
    out: dict[str, Any] = {"samples": int(act.size),
                           "steps": int(np.sum(act == STEP)),
                           "resets": int(np.sum((act == RESET) & (p.reason != R_FIRST))),
                           "skipped": int(np.sum(act == SKIP))}
    out["by_reason"] = {REASONS[r]: int(np.sum(p.reason == r)) for r in range(1, len(REASONS))
                        if np.any(p.reason == r)}
    flags = p.flags if p.flags is not None else np.zeros(act.size, dtype=np.int8)
    ticks = p.ticks if p.ticks is not None else np.zeros(act.size, dtype=np.int32)
    rep = (flags & F_REPAIRED) != 0
    out["repaired"] = int(rep.sum())
    out["locks"] = int(np.sum((flags & F_RELOCK) != 0))
    out["unlocks"] = int(np.sum((flags & F_UNLOCK) != 0))
    out["jitter"] = int(np.sum((flags & F_JITTER) != 0))
    tk = ticks[ticks > 0]
    if tk.size:
        common = int(np.bincount(tk).argmax())
        out["skipped_ticks"] = int(np.sum(np.maximum(tk - common, 0)))
        out["tick_increment"] = common
    else:
        out["skipped_ticks"] = 0
        out["tick_increment"] = None
    per = p.period[np.isfinite(p.period)] if p.period is not None else np.empty(0)
    out["period"] = float(per[-1]) if per.size else None
    t_raw = p.t_raw if p.t_raw is not None else p.t
    acc = act != SKIP
    steps = np.diff(t_raw[acc])
    steps = steps[steps > 0]
    out["observed_period"] = float(np.median(steps)) if steps.size else None
    gaps = p.max_gap[np.isfinite(p.max_gap)] if p.max_gap is not None else np.empty(0)
    out["max_gap"] = float(gaps[-1]) if gaps.size else None
    if rep.any():
        d = np.abs(p.t[rep] - t_raw[rep])
        out["repair_rms"] = float(np.sqrt(np.mean(d * d)))
        out["repair_max"] = float(d.max())
    else:
        out["repair_rms"] = out["repair_max"] = 0.0
    return out


#: Bins of the tick-increment histogram (the last one: that many or more).
TICK_BINS = 10


class Tally(NamedTuple):
    """What the time base did to a stream, per joint where it differs (for reports).

    Attributes
    ----------
    samples : int
        Samples seen.
    by_reason : numpy.ndarray of int, shape (len(REASONS),)
        Decisions by reason (``by_reason[R_OK]`` plain steps).
    nonfinite : numpy.ndarray of int, shape (n,)
        Samples in which this joint's position was not finite (the sample is skipped).
    repaired : int
        Samples timed by the recovered clock instead of their stamp.
    jitter : int
        Stamps that did not increase, taken as host jitter (clock locked).
    locks : int
        Clock acquisitions (first lock and re-locks).
    ticks : numpy.ndarray of int, shape (TICK_BINS,)
        Tick increments of the locked samples (``ticks[k]``: k ticks; the last bin:
        that many or more).
    gated : numpy.ndarray of int, shape (n,) or (0,)
        Steps where the Kalman filter's manoeuvre gate acted (empty: another observer).
    estimate_resets : int
        Resets because an estimate was not finite.
    period : float
        Last tick period of the recovered clock [s] (NaN: never locked).
    max_gap : float
        Last gap limit in effect [s] (inf: none yet).
    """

    samples: int
    by_reason: np.ndarray
    nonfinite: np.ndarray
    repaired: int
    jitter: int
    locks: int
    ticks: np.ndarray
    gated: np.ndarray
    estimate_resets: int = 0
    period: float = float("nan")
    max_gap: float = float("nan")


def tally_of(p: Plan, q: Any, gated: Any = None, estimate_resets: int = 0) -> Tally:
    """The :class:`Tally` of a whole log's plan.

    Parameters
    ----------
    p : Plan
    q : array_like, shape (N, n)
        The positions the plan was made from.
    gated : array_like of int, shape (n,), optional
        Gated steps per joint (Kalman filter).
    estimate_resets : int
        Resets for non-finite estimates.
    """
    qv = np.asarray(q, dtype=np.float64)
    flags = p.flags if p.flags is not None else np.zeros(p.action.size, dtype=np.int16)
    ticks = p.ticks if p.ticks is not None else np.zeros(p.action.size, dtype=np.int32)
    tk = ticks[ticks > 0]
    per = p.period[np.isfinite(p.period)] if p.period is not None else np.empty(0)
    gaps = p.max_gap if p.max_gap is not None else np.empty(0)
    return Tally(
        samples=int(p.action.size),
        by_reason=np.bincount(p.reason.astype(np.int64), minlength=len(REASONS)),
        nonfinite=(~np.isfinite(qv)).sum(axis=0).astype(np.int64),
        repaired=int(np.sum((flags & F_REPAIRED) != 0)),
        jitter=int(np.sum((flags & F_JITTER) != 0)),
        locks=int(np.sum((flags & F_RELOCK) != 0)),
        ticks=np.bincount(np.minimum(tk, TICK_BINS - 1), minlength=TICK_BINS),
        gated=np.zeros(0, dtype=np.int64) if gated is None else np.asarray(gated, np.int64),
        estimate_resets=int(estimate_resets),
        period=float(per[-1]) if per.size else float("nan"),
        max_gap=float(gaps[-1]) if gaps.size else float("nan"))


def format_tally(joints: Any, t: Tally) -> list[str]:
    """Lines that say what was skipped, repaired and reset: a summary, then one per joint.

    A skipped sample gives no estimate for any joint, a reset restarts every joint; the
    per-joint columns say which joint's position was not finite and, for the Kalman
    filter, how often its manoeuvre gate acted.
    """
    r = t.by_reason
    skipped = int(r[R_DUPLICATE] + r[R_SAME_STAMP] + r[R_NONFINITE] + r[R_REPEAT])
    resets = int(r[R_BACKWARDS] + r[R_GAP]) + t.estimate_resets
    lines = [f"time base: {t.samples} samples; skipped {skipped} (repeated positions "
             f"{int(r[R_REPEAT])}, duplicates {int(r[R_DUPLICATE])}, same stamp "
             f"{int(r[R_SAME_STAMP])}, non-finite {int(r[R_NONFINITE])}); resets {resets} "
             f"(gap {int(r[R_GAP])}, backwards {int(r[R_BACKWARDS])}"
             + (f", non-finite estimate {t.estimate_resets}" if t.estimate_resets else "")
             + f"); max_gap {t.max_gap:.4g} s"]
    if math.isfinite(t.period):
        hist = ", ".join(f"{k}{'+' if k == TICK_BINS - 1 else ''}: {int(c)}"
                         for k, c in enumerate(t.ticks) if c)
        lines.append(f"clock: tick {t.period * 1e3:.6g} ms ({t.locks} lock"
                     f"{'s' if t.locks != 1 else ''}), repaired {t.repaired} samples, "
                     f"jitter {t.jitter}, tick increments {{{hist}}}")
    elif t.locks == 0 and t.repaired == 0:
        lines.append("clock: stamps used as they are")
    width = max([len(str(j)) for j in joints] + [5])
    for i, j in enumerate(joints):
        extra = f", gated {int(t.gated[i])}" if t.gated is not None and t.gated.size else ""
        lines.append(f"  {str(j):<{width}}  skipped {skipped} (non-finite here "
                     f"{int(t.nonfinite[i])}), repaired {t.repaired}, reset {resets}{extra}")
    return lines
