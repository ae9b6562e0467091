"""Tests of the sample time base (stale samples, resets, receive-time fallback)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from ftc_control.core import differentiator as D, timebase as T
from ftc_control.errors import FtcInputError, FtcParameterError

S, R, K = T.STEP, T.RESET, T.SKIP

# (stamp, receive, q) sequences with the expected (action, reason) of each sample.
CASES = {
    "regular": ([(1.0, 9.0, 0.0), (1.01, 9.1, 0.1), (1.022, 9.2, 0.2)],
                [(R, T.R_FIRST), (S, T.R_OK), (S, T.R_OK)]),
    "duplicate": ([(1.0, 0, 0.0), (1.01, 0, 0.1), (1.01, 0, 0.1), (1.02, 0, 0.2)],
                  [(R, T.R_FIRST), (S, T.R_OK), (K, T.R_DUPLICATE), (S, T.R_OK)]),
    "same stamp other values": ([(1.0, 0, 0.0), (1.0, 0, 0.5), (1.01, 0, 0.1)],
                                [(R, T.R_FIRST), (K, T.R_SAME_STAMP), (S, T.R_OK)]),
    "backwards": ([(2.0, 0, 0.0), (2.01, 0, 0.0), (1.5, 0, 0.0), (1.51, 0, 0.0)],
                  [(R, T.R_FIRST), (S, T.R_OK), (R, T.R_BACKWARDS), (S, T.R_OK)]),
    "gap": ([(0.0 + 1, 0, 0.0), (1.1, 0, 0.0), (1.7, 0, 0.0), (1.8, 0, 0.0)],
            [(R, T.R_FIRST), (S, T.R_OK), (R, T.R_GAP), (S, T.R_OK)]),
    "nan": ([(1.0, 0, 0.0), (1.01, 0, math.nan), (1.02, 0, 0.2)],
            [(R, T.R_FIRST), (K, T.R_NONFINITE), (S, T.R_OK)]),
    "zero stamps use receive time": ([(0.0, 5.0, 0.0), (0.0, 5.01, 0.0), (0.0, 5.01, 0.0)],
                                     [(R, T.R_FIRST), (S, T.R_OK), (K, T.R_DUPLICATE)]),
}


@pytest.mark.parametrize("name", list(CASES))
def test_advance_and_plan_classify_alike(name):
    samples, expected = CASES[name]
    cfg = T.TimebaseConfig(max_gap=0.5)
    state = T.initial()
    got = []
    last_t = None
    for stamp, recv, q in samples:
        state, d = T.advance(cfg, state, stamp, recv, [q, 1.0])
        got.append((d.action, d.reason))
        if d.action == S:
            assert d.dt == pytest.approx(d.t - last_t) and d.dt > 0
            assert d.message == ""
        else:
            assert d.dt == 0.0 and T.REASONS[d.reason].split(",")[0] in d.message
        if d.action != K:
            last_t = d.t
    assert got == expected
    st = np.array([s[0] for s in samples])
    rt = np.array([s[1] for s in samples], dtype=float)
    q = np.array([[s[2], 1.0] for s in samples])
    p = T.plan(cfg, st, rt, q)
    assert list(zip(p.action.tolist(), p.reason.tolist())) == expected


def test_messages_give_numbers():
    cfg = T.TimebaseConfig(max_gap=0.5)
    st, _ = T.advance(cfg, T.initial(), 2.0, 0.0, [0.0])
    _, d = T.advance(cfg, st, 1.25, 0.0, [0.0])
    assert "0.75 s" in d.message and "reset" in d.message
    _, d = T.advance(cfg, st, 3.0, 0.0, [0.0])
    assert "1 s > 0.5 s" in d.message


def test_stale_samples_inject_no_spike():
    """Every sample repeated 1-3 times (as a 30 Hz driver re-publishing at 100 Hz):
    skipping them gives exactly the observer output of the clean stream."""
    rng = np.random.default_rng(5)
    t = 1.0 + np.arange(0, 3, 1 / 30)  # stamps > 0 (0 means 'not set')
    q = np.sin(2 * t).reshape(-1, 1)
    reps = rng.integers(1, 4, t.size)
    t_rep, q_rep = np.repeat(t, reps), np.repeat(q, reps, axis=0)
    p = T.plan(T.TimebaseConfig(), t_rep, None, q_rep)
    keep = p.action != T.SKIP
    cfg = D.gains_for_bound(5.0, 1)
    _, clean = D.run(cfg, t, q)
    _, dup = D.run(cfg, p.t[keep], q_rep[keep], reset=(p.action == T.RESET)[keep])
    np.testing.assert_array_equal(dup, clean)


def test_errors():
    for bad in (0.0, -1.0, math.inf, math.nan, True, "1"):
        with pytest.raises(FtcParameterError) as info:
            T.TimebaseConfig(max_gap=bad)
        assert info.value.name == "max_gap"
    with pytest.raises(FtcInputError, match="no stamp"):
        T.plan(T.TimebaseConfig(), [1.0, 0.0], None, [[0.0], [0.0]])
    with pytest.raises(FtcInputError, match="shape"):
        T.plan(T.TimebaseConfig(), [1.0, 2.0], None, [[0.0]])
    st, _ = T.advance(T.TimebaseConfig(), T.initial(), 1.0, 0.0, [0.0, 0.0])
    with pytest.raises(FtcInputError, match="2 positions"):
        T.advance(T.TimebaseConfig(), st, 1.1, 0.0, [0.0])
