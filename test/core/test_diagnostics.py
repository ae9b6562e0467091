"""core/diagnostics.py: loop figures against numpy written out, levels against the stated
thresholds (a table of conditions and the level and words each must give)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from ftc_control.core import diagnostics as dg


def test_loop_window_matches_the_definition() -> None:
    rng = np.random.default_rng(3)
    period = 1e-3
    gaps = period * (1.0 + rng.exponential(0.2, 999))
    t = 10.0 + np.cumsum(gaps)
    prev = 10.0 - period
    w = dg.loop_window(t, 10.0, float(t[-1]) + 0.25, period, 1.5, prev)
    d = np.diff(np.concatenate(([prev], t)))
    assert w.count == 999
    assert w.rate_hz == pytest.approx(999 / (t[-1] + 0.25 - 10.0))
    assert w.p99_period_s == pytest.approx(np.sort(d)[int(0.99 * (d.size - 1))], rel=0.05)
    assert w.late_share == pytest.approx(np.mean(d > 1.5e-3))
    assert w.idle_s == pytest.approx(0.25)


def test_loop_window_without_events() -> None:
    w = dg.loop_window([], 0.0, 1.0, 1e-3)
    assert w.count == 0 and math.isnan(w.p99_period_s) and w.idle_s == math.inf
    assert dg.loop_window([], 0.0, 1.0, 1e-3, since=0.4).idle_s == pytest.approx(0.6)


def _win(rate: float = 1000.0, p99: float = 1.1e-3, late: float = 0.0, idle: float = 0.001,
         count: int = 1000) -> dg.LoopWindow:
    return dg.LoopWindow(count, rate, p99, late, idle)


RT = dict(lifecycle_state="active", realtime=True, nominal_rate_hz=1000.0)
CASES = [
    (dict(RT, loop=_win()), dg.OK, "ok"),
    (dict(RT, loop=_win(late=0.009)), dg.OK, "ok"),
    (dict(RT, loop=_win(late=0.01)), dg.WARN, "late periods 1 %"),
    (dict(RT, loop=_win(late=0.2)), dg.ERROR, "late periods 20 %"),
    (dict(RT, loop=_win(), late_share=0.05), dg.WARN, "late periods 5 %"),
    (dict(RT, loop=_win(p99=1.6e-3)), dg.WARN, "p99 period 1.6 ms"),
    (dict(RT, loop=_win(p99=3.1e-3)), dg.ERROR, "p99 period 3.1 ms"),
    (dict(RT, loop=_win(rate=900.0)), dg.WARN, "loop rate 900 Hz"),
    (dict(RT, loop=_win(rate=400.0)), dg.ERROR, "loop rate 400 Hz"),
    (dict(RT, loop=_win(count=0, rate=0.0, idle=2.5)), dg.STALE, "no loop event"),
    (dict(RT, loop=_win(), command_age_s=0.02, command_timeout_s=0.01), dg.WARN, "no command"),
    (dict(RT, loop=_win(), command_age_s=1.5, command_timeout_s=0.01), dg.ERROR, "no command"),
    (dict(RT, loop=_win(), saturated_share=0.01), dg.WARN, "saturated in 1 %"),
    (dict(RT, loop=_win(), saturated_share=0.6), dg.ERROR, "saturated in 60 %"),
    (dict(RT, loop=_win(), observer_residual=0.06), dg.WARN, "observer residual"),
    (dict(RT, loop=_win(), observer_residual=0.3), dg.ERROR, "observer residual"),
    (dict(RT, loop=_win(), observer_residual=math.nan), dg.OK, "ok"),
    (dict(RT, loop=_win(count=3, rate=5.0), waiting="waiting for the first torque"), dg.WARN,
     "waiting for the first torque"),
    # lockstep: the loop runs as fast as it can; its rate and periods are not judged
    (dict(RT, realtime=False, loop=_win(rate=3.0, p99=0.3, late=1.0)), dg.OK, "ok"),
    # not active: OK, the state is the message, whatever the figures
    (dict(RT, lifecycle_state="inactive", loop=_win(rate=0.0, late=1.0)), dg.OK, "inactive"),
    # several: the worst level, every condition named
    (dict(RT, loop=_win(late=0.2), saturated_share=0.01), dg.ERROR, "late periods 20 %; torque"),
    # no event in the window: nothing to judge but the silence
    (dict(RT, loop=_win(count=0, idle=3.0, late=0.2)), dg.STALE, "no loop event"),
    (dict(RT, loop=_win(idle=3.0), observer_residual=0.3), dg.ERROR, "s; observer residual 0.3"),
]


@pytest.mark.parametrize("kwargs, level, words", CASES)
def test_levels(kwargs: dict, level: int, words: str) -> None:
    got, message, values = dg.evaluate(dg.Health(**kwargs))
    assert (dg.LEVEL_NAMES[got], words in message) == (dg.LEVEL_NAMES[level], True), message
    keys = [k for k, _ in values]
    assert keys == [k for k in dg.KEYS if k in keys]          # the stated order
    assert ("lifecycle_state", kwargs["lifecycle_state"]) in values


def test_worst_ranks_error_above_stale() -> None:
    assert dg.worst([dg.OK, dg.STALE, dg.WARN]) == dg.STALE
    assert dg.worst([dg.STALE, dg.ERROR]) == dg.ERROR
    assert dg.worst([]) == dg.STALE
