"""Tests of the sample time base: stale and repeated samples, resets, the gap limit that
follows the stream's period, and the clock recovery of host-stamped fixed-tick sources.

The clock recovery is checked against the truth of simulated host logs
(``ftc_testing.host_stamps``: a source on an exact tick, stamped by a host with heavy-tailed
delays, ticks lost, rows written twice) and against streams it must leave alone (a robot
controller's exact stamps; true sampling instants with jitter). The two-link plant's own
test, with the velocity error, is in test/eval/test_host_stamps.py.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from ftc_control.core.observers import differentiator as D
from ftc_control.core.observers import timebase as T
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
    for bad in (-1.0, math.inf, math.nan, True, "1"):
        with pytest.raises(FtcParameterError) as info:
            T.TimebaseConfig(max_gap=bad)
        assert info.value.name == "max_gap"
    for field, bad, name in (("gap_periods", 1.0, "gap_periods"),
                             ("gap_periods", math.nan, "gap_periods"),
                             ("repeats", "drop", "repeated_samples"),
                             ("clock", "ntp", "clock_recovery")):
        with pytest.raises(FtcParameterError) as info:
            T.TimebaseConfig(**{field: bad})
        assert info.value.name == name and repr(bad) in str(info.value)
    with pytest.raises(FtcInputError, match="no stamp"):
        T.plan(T.TimebaseConfig(), [1.0, 0.0], None, [[0.0], [0.0]])
    with pytest.raises(FtcInputError, match="shape"):
        T.plan(T.TimebaseConfig(), [1.0, 2.0], None, [[0.0]])
    st, _ = T.advance(T.TimebaseConfig(), T.initial(), 1.0, 0.0, [0.0, 0.0])
    with pytest.raises(FtcInputError, match="2 positions"):
        T.advance(T.TimebaseConfig(), st, 1.1, 0.0, [0.0])


# --------------------------------------------------------------------------- repeats

@pytest.mark.parametrize("repeats, expected", [
    ("keep", [(R, T.R_FIRST), (S, T.R_OK), (S, T.R_OK), (K, T.R_DUPLICATE), (S, T.R_OK)]),
    ("skip", [(R, T.R_FIRST), (S, T.R_OK), (K, T.R_REPEAT), (K, T.R_REPEAT), (S, T.R_OK)]),
])
def test_repeated_positions_under_a_new_stamp(repeats, expected):
    """The host wrote sample 1 again at 1.02 (same positions, new stamp), then at 1.02 once
    more (a duplicate): ``skip`` gives neither an estimate, and the next step runs from the
    last sample with news (1.01), not from the repeat."""
    st = [1.0, 1.01, 1.02, 1.02, 1.03]
    q = [[0.0, 0.0], [0.1, 0.2], [0.1, 0.2], [0.1, 0.2], [0.3, 0.4]]
    p = T.plan(T.TimebaseConfig(repeats=repeats), st, None, q)
    assert list(zip(p.action.tolist(), p.reason.tolist())) == expected
    assert p.dt[-1] == pytest.approx(1.03 - (1.01 if repeats == "skip" else 1.02))
    one_moves = [[0.0, 0.0], [0.1, 0.2], [0.1, 0.25]]    # one joint still: news
    p = T.plan(T.TimebaseConfig(repeats="skip"), st[:3], None, one_moves)
    assert p.action.tolist() == [R, S, S]


# --------------------------------------------------------------------------- the gap limit

@pytest.mark.parametrize("rate", [30.0, 5.0, 1000.0])
def test_observed_period_gap_limit_never_resets_a_steady_stream(rate):
    """Default settings (max_gap 0: 50 observed periods): a stream at any steady rate, with
    jittered stamps, runs without a reset (0.1 s fixed would reset a 5 Hz one at every
    sample)."""
    rng = np.random.default_rng(1)
    n = 400
    t = 100.0 + np.arange(n) / rate + rng.uniform(-0.1, 0.1, n) / rate
    q = np.sin(np.linspace(0, 3, n))[:, None]
    p = T.plan(T.TimebaseConfig(max_gap=0.0), t, None, q)
    assert (p.action == R).sum() == 1 and (p.action == K).sum() == 0
    assert T.summary(p)["max_gap"] == pytest.approx(50.0 / rate, rel=0.1)


def test_gap_limit_follows_a_dropout_and_a_change_of_rate():
    """A dropout of 100 periods resets once; a change from 1 kHz to 30 Hz resets until the
    median of the recent steps is the new period (half of RING samples), then never."""
    t1 = 10.0 + np.arange(300) * 1e-3
    t2 = t1[-1] + 0.1 + np.arange(300) * 1e-3            # 100 ms dropout
    t3 = t2[-1] + np.arange(1, 301) / 30.0              # 30 Hz from here on
    t = np.concatenate([t1, t2, t3])
    q = np.sin(t)[:, None]
    p = T.plan(T.TimebaseConfig(max_gap=0.0), t, None, q)
    gaps = np.flatnonzero(p.reason == T.R_GAP)
    assert gaps[0] == 300
    later = gaps[1:]
    assert later.size <= T.RING // 2 + 1 and np.all(later < 600 + T.RING)
    assert np.all(p.action[600 + T.RING:] == S)


# --------------------------------------------------------------------------- clock recovery

def _smooth_q(t):
    """Two joints moving like the paper's reference (speed up to 2π rad/s)."""
    return np.column_stack([np.sin(2 * np.pi * t), 0.5 * np.cos(2 * np.pi * t)])


def _quantize(q, counts=2 ** 18):
    eps = 2 * np.pi / counts
    return np.round(q / eps) * eps


@pytest.mark.parametrize("clock", ["on", "auto"])
@pytest.mark.parametrize("fifo", [False, True])
def test_clock_recovery_recovers_the_ticks_of_a_host_stamped_source(clock, fifo):
    """1 kHz ticks, host delays of 0.05-3 ms (heavy tailed), 5 % of ticks lost, 5 % of rows
    written twice: every repeated row skipped, no reset, the tick period to 1e-5, and the
    recovered instants within 50 µs RMS of the true ticks (the stamps: about 200 µs)."""
    from ftc_testing.host_stamps import host_log

    rng = np.random.default_rng(7)
    ticks = 5.0 + np.arange(20_000) * 1e-3
    log = host_log(ticks, rng, fifo=fifo)
    q = _quantize(_smooth_q(ticks))[log.tick]
    p = T.plan(T.TimebaseConfig(max_gap=0.0, repeats="skip", clock=clock), log.stamp, None, q)
    skipped = p.action == K
    assert np.all(p.reason[skipped] == T.R_REPEAT) and np.all(skipped[log.repeat])
    # auto: the same, once the clock has found the host's stamps (before, a repeat may be
    # a robot standing still on its own clock, and is answered)
    a = T.plan(T.TimebaseConfig(max_gap=0.0, repeats="auto", clock=clock), log.stamp, None, q)
    locked = np.flatnonzero(a.flags & T.F_LOCKED)[0]
    assert np.all((a.action == K)[locked:][log.repeat[locked:]])
    assert np.array_equal(a.action[locked + 100:] == K, skipped[locked + 100:])
    assert (p.action == R).sum() <= 2                  # the start (and a back-jump in it)
    keep = ~skipped
    true = ticks[log.tick[keep]]
    err = p.t_rec[keep] - true
    err -= err.mean()
    raw = log.stamp[keep] - true
    raw -= raw.mean()
    assert math.sqrt(np.mean(err ** 2)) < 50e-6 < 0.3 * math.sqrt(np.mean(raw ** 2))
    s = T.summary(p)
    assert s["period"] == pytest.approx(1e-3, rel=1e-5)
    assert s["repaired"] > 0.99 * keep.sum() and s["locks"] >= 1
    # steps the estimator takes: whole ticks of the recovered period, right almost always
    steps = np.diff(p.t[keep])
    true_steps = np.diff(true)
    wrong = np.abs(steps - true_steps) > 0.5e-3
    assert wrong.mean() < 2e-3
    assert np.all(steps > 0)


def test_advance_and_plan_time_a_host_stamped_stream_alike():
    """The node (per sample) and ftc observe (whole log) get the same decisions, the same
    instants and the same steps, bit for bit."""
    from ftc_testing.host_stamps import host_log

    rng = np.random.default_rng(3)
    ticks = 2.0 + np.arange(1500) * 1e-3
    log = host_log(ticks, rng)
    q = _quantize(_smooth_q(ticks))[log.tick]
    cfg = T.TimebaseConfig(max_gap=0.0, repeats="skip", clock="auto")
    p = T.plan(cfg, log.stamp, None, q)
    st = T.initial()
    for k in range(log.stamp.size):
        st, d = T.advance(cfg, st, log.stamp[k], 0.0, q[k])
        assert (d.action, d.reason, d.ticks, d.flags) == (p.action[k], p.reason[k],
                                                          p.ticks[k], p.flags[k])
        assert d.t == p.t[k] and d.dt == p.dt[k] and d.t_rec == p.t_rec[k]


def test_exact_controller_stamps_are_left_as_they_are():
    """A UR-like logger: every 5th or 6th tick of an exact 2 ms controller clock (10/12 ms
    steps). The tick found is the 2 ms, not the mean step; auto uses the stamps
    themselves, bit for bit, and keeps repeated positions (joints standing still) as
    samples; on gives the same instants to 1 ns (rounding over the sums)."""
    rng = np.random.default_rng(2)
    inc = rng.choice([5, 6], 3000, p=[2 / 3, 1 / 3])
    t = 1141.591 + 0.002 * np.cumsum(inc)
    q = np.round(_smooth_q(0.05 * (t - t[0])), 6)       # printed with 6 decimals
    q[1000:1200] = q[1000]                              # at rest for 2 s
    auto = T.plan(T.TimebaseConfig(max_gap=0.0, repeats="auto", clock="auto"), t, None, q)
    assert np.array_equal(auto.t, t) and np.all(auto.action[1:] == S)
    assert T.summary(auto)["period"] == pytest.approx(0.002, rel=1e-9)
    on = T.plan(T.TimebaseConfig(max_gap=0.0, clock="on"), t, None, q)
    np.testing.assert_allclose(on.t, t, rtol=0, atol=1e-9)
    assert set(np.unique(on.ticks[on.ticks > 0])) <= {5, 6}


def test_true_jittered_instants_are_not_repaired():
    """Stamps that carry the true sampling instants (the plant's sensor.stamp_jitter:
    uniform ±0.1 ms at 1 kHz): the recovered grid would be wrong by the jitter; auto sees
    that the positions fit the stamps better and goes back to them after its first choice
    has held."""
    rng = np.random.default_rng(4)
    t = 3.0 + np.arange(10_000) * 1e-3 + rng.uniform(-1e-4, 1e-4, 10_000)
    q = _quantize(_smooth_q(t))
    p = T.plan(T.TimebaseConfig(max_gap=0.0, repeats="skip", clock="auto"), t, None, q)
    keep = p.action != K
    first = T.ACQ + int(T.AUTO_DWELL) + 10      # the choice holds at least AUTO_DWELL samples
    late = np.flatnonzero(keep)[first:]
    assert np.array_equal(p.t[late], t[late])
    assert T.summary(p)["repaired"] < first


def test_clock_relocks_after_a_gap_and_a_change_of_tick():
    """1 kHz host stamps, a 0.3 s dropout (a reset), then the source's tick becomes 0.8 ms:
    the clock locks again on each part and times it as well as the first."""
    from ftc_testing.host_stamps import host_log

    rng = np.random.default_rng(11)
    parts = [10.0 + np.arange(4000) * 1e-3]
    parts.append(parts[-1][-1] + 0.3 + np.arange(4000) * 1e-3)
    parts.append(parts[-1][-1] + 0.8e-3 + np.arange(5000) * 0.8e-3)
    ticks = np.concatenate(parts)
    log = host_log(ticks, rng)
    q = _quantize(_smooth_q(0.5 * ticks))[log.tick]
    p = T.plan(T.TimebaseConfig(max_gap=0.0, repeats="skip", clock="on"), log.stamp, None, q)
    keep = p.action != K
    assert np.sum(p.reason == T.R_GAP) == 1
    true = ticks[log.tick]
    change = int(np.argmax(log.tick >= 8000))
    for a, b, per in ((0, change, 1e-3), (change + 300, log.tick.size, 0.8e-3)):
        sel = keep.copy()
        sel[:a] = False
        sel[b:] = False
        # offsets differ from lock to lock: compare after removing each part's mean
        parts_err = p.t_rec[sel] - true[sel]
        gap_at = np.flatnonzero(p.reason == T.R_GAP)[0]
        for seg in (sel & (np.arange(sel.size) < gap_at), sel & (np.arange(sel.size) > gap_at)):
            if seg.sum() > 500:
                e = p.t_rec[seg] - true[seg]
                e = e[200:] - np.mean(e[200:])
                assert math.sqrt(np.mean(e ** 2)) < 60e-6, (a, b)
        assert np.median(p.period[sel][-100:]) == pytest.approx(per, rel=1e-4)
        assert parts_err.size
