"""Health of the control nodes, as ``/diagnostics`` reports it: levels from stated thresholds.

No rclpy and no hidden state: a node keeps the wall-clock instants of its loop events (the
plant's steps, the observer's estimates, the controller's torques) since its last report and
hands them here once a second with what else it counted; :func:`evaluate` turns that into a
level, a message and the key/values of one ``diagnostic_msgs/DiagnosticStatus``.

Levels are diagnostic_msgs' (OK 0, WARN 1, ERROR 2, STALE 3). The thresholds
(:class:`Thresholds`, defaults stated there) apply to the loop figures in realtime mode only: a
lockstep loop runs as fast as it can, so its rate and periods say nothing about health. A node
that is not active reports OK with its lifecycle state as the message (it does no work, by
request); an active node whose loop has had no event for ``stale_s`` reports STALE.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

__all__ = ["OK", "WARN", "ERROR", "STALE", "LEVEL_NAMES", "KEYS", "Thresholds", "LoopWindow",
           "Health", "loop_window", "evaluate", "worst"]

OK, WARN, ERROR, STALE = 0, 1, 2, 3
LEVEL_NAMES = ("OK", "WARN", "ERROR", "STALE")

#: The key/values of a status, in this order (CONTRACT: the /diagnostics keys).
KEYS = ("lifecycle_state", "timing_mode", "loop_rate_hz", "nominal_rate_hz", "late_share",
        "p99_period_ms", "command_age_s", "held_commands", "refused_commands",
        "saturation_count", "observer_residual_rad")


@dataclass(frozen=True)
class Thresholds:
    """What turns a figure into WARN or ERROR (each figure over the last report window).

    Attributes
    ----------
    late_warn, late_error : float
        Share of late periods (realtime): >= 1 % WARN, >= 10 % ERROR.
    late_factor : float
        A period longer than this many nominal periods is late (for nodes that count no late
        answers of their own; the plant counts the periods whose torque missed them).
    p99_warn, p99_error : float
        p99 of the loop's periods over the nominal period: > 1.5 WARN, > 3 ERROR.
    rate_warn, rate_error : float
        Loop rate over the nominal rate: < 0.95 WARN, < 0.5 ERROR.
    stale_s : float
        Active, and no loop event for this long (s): STALE.
    command_age_error_s : float
        Age of the newest command (s): above the node's command timeout WARN, above this
        ERROR.
    residual_warn, residual_error : float
        Observer residual max |q - p̂1| over the window (rad): > 0.05 WARN, > 0.2 ERROR (an
        estimate that lost the arm; the paper's OFTC1 transient with observer (27) and its
        gains reaches 0.043 rad in ``ftc demo``).
    saturation_error : float
        Share of the window's torques at the ``max_effort`` limit: any WARN, >= 0.5 ERROR.
    """

    late_warn: float = 0.01
    late_error: float = 0.10
    late_factor: float = 1.5
    p99_warn: float = 1.5
    p99_error: float = 3.0
    rate_warn: float = 0.95
    rate_error: float = 0.5
    stale_s: float = 2.0
    command_age_error_s: float = 1.0
    residual_warn: float = 0.05
    residual_error: float = 0.2
    saturation_error: float = 0.5


@dataclass(frozen=True)
class LoopWindow:
    """The loop over one report window.

    Attributes
    ----------
    count : int
        Loop events in the window.
    rate_hz : float
        ``count`` over the window's length (Hz).
    p99_period_s : float
        99th percentile of the periods between consecutive events (s); nan with < 2 events.
    late_share : float
        Share of those periods longer than ``late_factor`` nominal periods; nan with < 2.
    idle_s : float
        Time since the last event (s); inf when there was none yet.
    """

    count: int
    rate_hz: float
    p99_period_s: float
    late_share: float
    idle_s: float


def loop_window(times: Sequence[float] | np.ndarray, start: float, now: float,
                period_s: float, late_factor: float = Thresholds.late_factor,
                previous: float | None = None, since: float | None = None) -> LoopWindow:
    """The loop figures of the events at ``times`` (s, wall clock, ascending) in ``[start, now]``.

    Parameters
    ----------
    times : sequence of float, shape (m,)
        Instants of the window's events (s).
    start, now : float
        The window (s), ``now > start``.
    period_s : float
        Nominal period (s).
    late_factor : float
        A period longer than ``late_factor * period_s`` is late.
    previous : float, optional
        The last event before the window (s): the first period runs from it.
    since : float, optional
        When the loop could first have had an event (s, the activation): with no event
        yet, ``idle_s`` counts from it.

    Returns
    -------
    LoopWindow
    """
    t = np.asarray(times, dtype=float)
    span = max(now - start, 1e-9)
    last = float(t[-1]) if t.size else (previous if previous is not None else since)
    idle = now - last if last is not None else math.inf
    if previous is not None:
        t = np.concatenate(([previous], t))
    d = np.diff(t)
    if d.size == 0:
        return LoopWindow(int(np.asarray(times).size), np.asarray(times).size / span,
                          math.nan, math.nan, idle)
    return LoopWindow(int(np.asarray(times).size), np.asarray(times).size / span,
                      float(np.percentile(d, 99)),
                      float(np.count_nonzero(d > late_factor * period_s)) / d.size, idle)


@dataclass(frozen=True)
class Health:
    """What one node reports; None: the node has no such figure.

    Attributes
    ----------
    lifecycle_state : str
        ``unconfigured``, ``inactive``, ``active``, ``finalized``.
    realtime : bool
        ``timing_mode`` realtime (the loop thresholds apply).
    nominal_rate_hz : float
    loop : LoopWindow or None
    late_share : float, optional
        Replaces ``loop.late_share`` (the plant: periods whose torque missed them).
    command_age_s, command_timeout_s : float, optional
        Age of the newest command received (s), and the node's timeout for it.
    held_commands, refused_commands : int, optional
        Commands held over periods they did not answer (zero-order hold, timeout), and
        messages refused (bad input, refused trajectories); totals since activation.
    saturation_count : int, optional
        Torques at the ``max_effort`` limit since activation.
    saturated_share : float, optional
        Share of the window's torques at the limit.
    observer_residual : float, optional
        max over the window and the joints of |q - p̂1| (rad).
    waiting : str, optional
        Active, but the loop has not started (the plant waits for its first torque): WARN
        with this text, and the loop figures are not judged.
    """

    lifecycle_state: str
    realtime: bool
    nominal_rate_hz: float
    loop: LoopWindow | None = None
    late_share: float | None = None
    command_age_s: float | None = None
    command_timeout_s: float | None = None
    held_commands: int | None = None
    refused_commands: int | None = None
    saturation_count: int | None = None
    saturated_share: float | None = None
    observer_residual: float | None = None
    waiting: str | None = None


def _fmt(x: float | int | None, scale: float = 1.0, digits: int = 4) -> str:
    if x is None:
        return ""
    if isinstance(x, int):
        return str(x)
    return "nan" if x != x else f"{x * scale:.{digits}g}"


def evaluate(h: Health, th: Thresholds = Thresholds()) -> tuple[int, str, list[tuple[str, str]]]:
    """Level, message and key/values of one node's status.

    Returns
    -------
    level : int
        OK, WARN, ERROR or STALE (the worst condition met).
    message : str
        The conditions met, ``; ``-joined ("ok" when none).
    values : list of (str, str)
        The :data:`KEYS` this node has, formatted; a figure it has none of is left out.
    """
    loop = h.loop
    late = h.late_share if h.late_share is not None else (loop.late_share if loop else None)
    p99 = loop.p99_period_s if loop else None
    rate = loop.rate_hz if loop else None
    values = [("lifecycle_state", h.lifecycle_state),
              ("timing_mode", "realtime" if h.realtime else "lockstep"),
              ("loop_rate_hz", _fmt(rate)), ("nominal_rate_hz", _fmt(h.nominal_rate_hz)),
              ("late_share", _fmt(late)), ("p99_period_ms", _fmt(p99, 1e3)),
              ("command_age_s", _fmt(h.command_age_s)),
              ("held_commands", _fmt(h.held_commands)),
              ("refused_commands", _fmt(h.refused_commands)),
              ("saturation_count", _fmt(h.saturation_count)),
              ("observer_residual_rad", _fmt(h.observer_residual))]
    values = [(k, v) for k, v in values if v != ""]
    if h.lifecycle_state != "active":
        return OK, h.lifecycle_state, values
    found: list[tuple[int, str]] = []
    if h.waiting is not None:
        found.append((WARN, h.waiting))
        loop = None
    if loop is not None and loop.idle_s >= th.stale_s:
        found.append((STALE, f"no loop event for {_fmt(loop.idle_s, digits=3)} s"))
    if h.realtime and loop is not None and loop.count:
        period = 1.0 / h.nominal_rate_hz
        if late is not None and late == late:
            if late >= th.late_error:
                found.append((ERROR, f"late periods {100 * late:.3g} %"))
            elif late >= th.late_warn:
                found.append((WARN, f"late periods {100 * late:.3g} %"))
        if p99 is not None and p99 == p99:
            if p99 > th.p99_error * period:
                found.append((ERROR, f"p99 period {1e3 * p99:.3g} ms"))
            elif p99 > th.p99_warn * period:
                found.append((WARN, f"p99 period {1e3 * p99:.3g} ms"))
        if rate is not None:
            if rate < th.rate_error * h.nominal_rate_hz:
                found.append((ERROR, f"loop rate {rate:.4g} Hz"))
            elif rate < th.rate_warn * h.nominal_rate_hz:
                found.append((WARN, f"loop rate {rate:.4g} Hz"))
    age = h.command_age_s
    if age is not None and h.command_timeout_s is not None:
        if age > th.command_age_error_s:
            found.append((ERROR, f"no command for {age:.3g} s"))
        elif age > h.command_timeout_s:
            found.append((WARN, f"no command for {age:.3g} s"))
    if h.saturated_share is not None and h.saturated_share > 0:
        lvl = ERROR if h.saturated_share >= th.saturation_error else WARN
        found.append((lvl, f"torque saturated in {100 * h.saturated_share:.3g} % of periods"))
    r = h.observer_residual
    if r is not None and r == r:
        if r > th.residual_error:
            found.append((ERROR, f"observer residual {r:.3g} rad"))
        elif r > th.residual_warn:
            found.append((WARN, f"observer residual {r:.3g} rad"))
    if not found:
        return OK, "ok", values
    return worst([lvl for lvl, _ in found]), "; ".join(text for _, text in found), values


def worst(levels: Sequence[int]) -> int:
    """The worst of diagnostic levels: ERROR > WARN > OK, STALE above OK and WARN only.

    STALE (no data) ranks below ERROR: an ERROR said something is wrong, STALE only that
    nothing was said. An empty sequence is STALE.
    """
    if not levels:
        return STALE
    rank = {OK: 0, WARN: 1, STALE: 2, ERROR: 3}
    return max(levels, key=lambda lv: rank.get(lv, 3))
