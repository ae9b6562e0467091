"""Tests of the model-free finite-time observer (implicit discretization)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from ftc_control.core.observers import baselines
from ftc_control.core.observers import differentiator as D
from ftc_control.core.dynamics import sensor
from ftc_control.errors import FtcInputError, FtcParameterError


# ------------------------------------------------------------------ configuration

@pytest.mark.parametrize("kwargs, name", [
    (dict(l1=[0.0], l2=[1.0]), "l1"),
    (dict(l1=[-1.0], l2=[1.0]), "l1"),
    (dict(l1=[math.nan], l2=[1.0]), "l1"),
    (dict(l1=[math.inf], l2=[1.0]), "l1"),
    (dict(l1=[], l2=[]), "l1"),
    (dict(l1=[[1.0, 2.0]], l2=[1.0, 2.0]), "l1"),
    (dict(l1="abc", l2=[1.0]), "l1"),
    (dict(l1=[1.0, 2.0], l2=[1.0]), "l2"),
    (dict(l1=[1.0], l2=[0.0]), "l2"),
    (dict(l1=[1.0], l2=[1.0], l3=[1.0, 2.0]), "l3"),
    (dict(l1=[1.0], l2=[1.0], l3=[-2.0]), "l3"),
    (dict(l1=[1.0], l2=[1.0], beta1=0.0), "beta1"),
    (dict(l1=[1.0], l2=[1.0], beta1=1.5), "beta1"),
    (dict(l1=[1.0], l2=[1.0], beta1=math.nan), "beta1"),
    (dict(l1=[1.0], l2=[1.0], beta1=True), "beta1"),
    (dict(l1=[1.0], l2=[1.0], beta1="0.5"), "beta1"),
    (dict(l1=[1.0], l2=[1.0], beta2=-0.1), "beta2"),
    (dict(l1=[1.0], l2=[1.0], beta2=1.01), "beta2"),
    (dict(l1=[1.0], l2=[1.0], beta3=0.0), "beta3"),
    (dict(l1=[1.0], l2=[1.0], l3=[1.0], beta3=2.0), "beta3"),
])
def test_config_rejects_bad_values(kwargs, name):
    with pytest.raises(FtcParameterError) as info:
        D.DifferentiatorConfig(**kwargs)
    assert info.value.name == name


def test_config_defaults_and_order():
    c1 = D.DifferentiatorConfig(l1=[1.0, 2.0], l2=[3.0, 4.0])
    assert (c1.order, c1.n, c1.beta1, c1.beta2) == (1, 2, 0.5, 0.0)
    c2 = D.DifferentiatorConfig(l1=[1.0], l2=[2.0], l3=[3.0])
    assert c2.order == 2
    assert (c2.beta1, c2.beta2, c2.beta3) == (2 / 3, 1 / 3, 0.0)
    with pytest.raises(ValueError):
        c1.l1[0] = 5.0  # read-only: the frozen config cannot change under a running node


def test_gain_rule_is_levants():
    # Levant 1998: L1 = 1.5 sqrt(L), L2 = 1.1 L; Levant 2003 (non-recursive, k = 2):
    # 2 L^(1/3), 1.5 sqrt(2) L^(2/3), 1.1 L.
    c = D.gains_for_bound([4.0, 100.0])
    np.testing.assert_allclose(c.l1, [3.0, 15.0])
    np.testing.assert_allclose(c.l2, [4.4, 110.0])
    c = D.gains_for_bound(8.0, 3, order=2)
    np.testing.assert_allclose(c.l1, [4.0] * 3)
    np.testing.assert_allclose(c.l2, [1.5 * math.sqrt(2) * 4.0] * 3, rtol=1e-3)
    np.testing.assert_allclose(c.l3, [8.8] * 3)
    for bad, name in [((0.0,), "bound"), ((1.0, 2.0, 3.0), "bound")]:
        with pytest.raises(FtcParameterError) as info:
            D.gains_for_bound(list(bad), 2)
        assert info.value.name == name
    with pytest.raises(FtcParameterError) as info:
        D.gains_for_bound(1.0, order=3)
    assert info.value.name == "order"


# ------------------------------------------------------------------ the implicit step

CONFIGS = [
    D.DifferentiatorConfig(l1=[3.0, 40.0], l2=[4.4, 900.0]),                     # super-twisting
    D.DifferentiatorConfig(l1=[30.0, 50.0], l2=[500.0, 800.0], beta1=0.7, beta2=0.4),  # paper (27)
    D.DifferentiatorConfig(l1=[30.0, 50.0], l2=[30.0, 20.0], beta1=0.7, beta2=0.0),    # paper (43)
    D.DifferentiatorConfig(l1=[5.0, 2.0], l2=[6.0, 1.0], beta1=1.0, beta2=1.0),        # linear
    D.gains_for_bound([300.0, 5.0], order=2),                                         # RED order 2
]


def _sig(x, e):
    return np.sign(x) * np.abs(x) ** e


@pytest.mark.parametrize("cfg", CONFIGS, ids=["st", "paper27", "paper43", "linear", "red2"])
def test_step_satisfies_backward_euler_inclusion(cfg):
    """Recompute the implicit equations from the outputs: residuals vanish."""
    rng = np.random.default_rng(7)
    m = cfg.order + 1
    gains = cfg.gain_matrix()
    expo = cfg.exponents()
    for _ in range(300):
        z = rng.normal(0, 1, (m, cfg.n))
        h = 10 ** rng.uniform(-4, -0.5)
        q = z[0] + rng.normal(0, 1, cfg.n) * 10 ** rng.uniform(-8, 0)
        new, p1, p2 = D.step(cfg, z, h, q)
        np.testing.assert_array_equal(new[0], p1)
        np.testing.assert_array_equal(new[1], p2)
        sigma = q - new[0]
        # top state: z_m+ = z_m + h L s with s = Sig(sigma)^e (a selection of [-1, 1] at 0)
        s_top = (new[m - 1] - z[m - 1]) / (h * gains[m - 1])
        for i in range(cfg.n):
            if expo[m - 1] == 0.0 and sigma[i] == 0.0:
                assert abs(s_top[i]) <= 1.0 + 1e-9
            else:
                assert s_top[i] == pytest.approx(_sig(sigma[i], expo[m - 1]), rel=1e-7, abs=1e-9)
        # chain: z_j+ = z_j + h z_{j+1}+ + h L_j Sig(sigma)^e_j
        for j in range(m - 1):
            rhs = z[j] + h * new[j + 1] + h * gains[j] * _sig(sigma, expo[j])
            np.testing.assert_allclose(new[j], rhs, rtol=1e-10, atol=1e-10 * (1 + np.max(np.abs(rhs))))


def test_step_does_not_modify_state_and_matches_run_bitwise():
    cfg = CONFIGS[1]
    rng = np.random.default_rng(3)
    t = np.cumsum(rng.uniform(0.005, 0.02, 400))
    q = np.stack([np.sin(3 * t), np.cos(2 * t)], 1) + rng.normal(0, 1e-4, (400, 2))
    p1, p2 = D.run(cfg, t, q)
    state = D.initial_state(q[0])
    keep = state.copy()
    new, a, b = D.step(cfg, state, t[1] - t[0], q[1])
    np.testing.assert_array_equal(state, keep)
    state = D.initial_state(q[0])
    for k in range(1, t.size):
        state, a, b = D.step(cfg, state, t[k] - t[k - 1], q[k])
        np.testing.assert_array_equal(a, p1[k])
        np.testing.assert_array_equal(b, p2[k])


def test_chunks_equal_one_run_and_resets_reinitialise():
    cfg = CONFIGS[4]
    t = np.linspace(0, 2, 801)
    q = np.stack([np.sin(5 * t), t ** 2], 1)
    p1, p2 = D.run(cfg, t, q)
    a1, a2, st = D.run_chunk(cfg, t[:300], q[:300])
    b1, b2, _ = D.run_chunk(cfg, t[300:], q[300:], start=(t[299], st))
    np.testing.assert_array_equal(np.vstack([a1, b1]), p1)
    np.testing.assert_array_equal(np.vstack([a2, b2]), p2)
    reset = np.zeros(t.size, bool)
    reset[500] = True
    r1, r2 = D.run(cfg, t, q, reset=reset)
    np.testing.assert_array_equal(r2[:500], p2[:500])
    np.testing.assert_array_equal(r1[500], q[500])
    np.testing.assert_array_equal(r2[500], 0.0)
    s1, s2 = D.run(cfg, t[500:], q[500:])
    np.testing.assert_array_equal(r2[500:], s2)


# ------------------------------------------------------------------ properties

def test_finite_time_exact_on_nonuniform_ramp():
    """A ramp has q'' = 0: after the finite convergence time p̂2 = v exactly, on any steps.

    The exact answer needs the true dt: with the nominal step instead, the same data
    gives a visibly wrong velocity (the last assertion).
    """
    rng = np.random.default_rng(11)
    dt = rng.choice([0.010, 0.012], 1500)
    t = np.concatenate([[0.0], np.cumsum(dt)])
    v = np.array([0.8, -2.0])
    q = 0.3 + t[:, None] * v
    cfg = D.gains_for_bound([5.0, 5.0])
    _, p2 = D.run(cfg, t, q)
    t_conv = 3.0  # s: generous bound for |v| <= 2 rad/s with La = 5 (ST converges in ~|v|/La-ish)
    after = t > t_conv
    np.testing.assert_allclose(p2[after], np.broadcast_to(v, p2[after].shape), atol=1e-9)
    _, p2_nominal = D.run(cfg, np.arange(t.size) * 0.011, q)
    assert np.max(np.abs(p2_nominal[after] - v)) > 0.1


def test_no_chattering_at_low_rate_where_explicit_euler_chatters():
    """30 Hz, La = 200 (very high gains): implicit stays exact, explicit Euler chatters."""
    h = 1 / 30
    t = np.arange(0, 10, h)
    q = (0.5 * t).reshape(-1, 1)
    cfg = D.gains_for_bound(200.0, 1)
    _, p2 = D.run(cfg, t, q)
    after = t > 2.0
    assert np.max(np.abs(p2[after, 0] - 0.5)) < 1e-9
    # Explicit Euler of the same equations (written here, independent of the kernel).
    x1, x2, out = q[0, 0], 0.0, []
    l1, l2 = cfg.l1[0], cfg.l2[0]
    for k in range(1, t.size):
        e = q[k - 1, 0] - x1
        x1, x2 = x1 + h * (x2 + l1 * np.sign(e) * np.sqrt(abs(e))), x2 + h * l2 * np.sign(e)
        out.append(x2)
    explicit = np.array(out)[after[1:]]
    assert np.max(np.abs(explicit - 0.5)) > 1.0  # about h*L2 = 7 rad/s of chattering


def test_noise_free_accuracy_within_discretization_bound():
    """|q''| <= La: after convergence the error is at most La*h (the backward
    difference's own lag bound is La*h/2)."""
    h = 0.01
    t = np.arange(0, 8, h)
    q = np.stack([np.sin(2 * t), 0.5 * np.sin(3 * t + 1)], 1)
    v = np.stack([2 * np.cos(2 * t), 1.5 * np.cos(3 * t + 1)], 1)
    la = np.array([4.0, 4.5]) * 1.2
    _, p2 = D.run(D.gains_for_bound(la), t, q)
    after = t > 2.0
    err = np.max(np.abs(p2[after] - v[after]), axis=0)
    assert np.all(err <= la * h)


def test_model_term_f_hat():
    """q = a t^2 / 2 with La far below a: fails without F̂, exact with F̂ = a."""
    a = 20.0
    t = np.arange(0, 3, 0.002)
    q = (0.5 * a * t ** 2).reshape(-1, 1)
    cfg = D.gains_for_bound(1.0, 1)
    after = t > 1.0
    _, p2 = D.run(cfg, t, q)
    assert np.max(np.abs(p2[after, 0] - a * t[after])) > 1.0
    _, p2 = D.run(cfg, t, q, f_hat=[a])
    np.testing.assert_allclose(p2[after, 0], a * t[after], atol=1e-8 * a * t[-1])


# ------------------------------------------------------------------ simulated encoder target

def _sum_of_sines(t):
    """Reference-like trajectory: sin(2 pi t) plus a slower term, amplitude ~1 rad."""
    w1, w2 = 2 * np.pi, 2 * np.pi * 0.37
    q = np.stack([np.sin(w1 * t) + 0.3 * np.sin(w2 * t + 1.0),
                  0.8 * np.sin(w1 * t + 0.5) - 0.2 * np.cos(w2 * t)], 1)
    v = np.stack([w1 * np.cos(w1 * t) + 0.3 * w2 * np.cos(w2 * t + 1.0),
                  0.8 * w1 * np.cos(w1 * t + 0.5) + 0.2 * w2 * np.sin(w2 * t)], 1)
    jerk = np.array([w1 ** 3 + 0.3 * w2 ** 3, 0.8 * w1 ** 3 + 0.2 * w2 ** 3])  # bounds
    return q, v, jerk


def test_encoder_target_half_of_backward_difference():
    """1 kHz, 2^16 counts/rev, ±0.1 ms jitter (stamps = true instants): after a
    convergence time of 1.0 s (from p̂2 = p̂3 = 0 while |v(0)| ~ 7 rad/s) the order-2 observer, with Levant's gains from 1.2x the
    jerk bound, has at most 0.5x the RMS velocity error of the backward difference."""
    rng = np.random.default_rng(2024)
    scfg = sensor.SensorConfig(counts_per_rev=2 ** 16, stamp_jitter=1e-4)
    t_nom = np.arange(0.0, 6.0, 1e-3)
    t, q_meas, _, v = sensor.sample_trajectory(scfg, t_nom, lambda tt: _sum_of_sines(tt)[:2], rng)
    jerk = _sum_of_sines(t[:1])[2]
    _, p2 = D.run(D.gains_for_bound(1.2 * jerk, order=2), t, q_meas)
    after = t > 1.0
    e_obs = baselines.rms(p2 - v, after)
    e_bd = baselines.rms(baselines.backward_difference(t, q_meas) - v, after)
    assert np.all(e_obs <= 0.5 * e_bd), (e_obs, e_bd)


# ------------------------------------------------------------------ input errors

def test_input_errors():
    cfg = CONFIGS[0]
    t = np.array([0.0, 0.1, 0.2])
    q = np.zeros((3, 2))
    with pytest.raises(FtcInputError, match=r"t\[2\]"):
        D.run(cfg, [0.0, 0.1, 0.1], q)
    with pytest.raises(FtcInputError, match="non-finite position at sample 1"):
        D.run(cfg, t, [[0, 0], [np.nan, 0], [0, 0]])
    with pytest.raises(FtcInputError, match="shape"):
        D.run(cfg, t, np.zeros((3, 3)))
    with pytest.raises(FtcInputError, match="reset"):
        D.run(cfg, t, q, reset=[True])
    state = D.initial_state([0.0, 0.0])
    for dt in (0.0, -1e-3, math.nan, math.inf):
        with pytest.raises(FtcInputError, match="dt"):
            D.step(cfg, state, dt, [0.0, 0.0])
    with pytest.raises(FtcInputError, match="q"):
        D.step(cfg, state, 0.01, [0.0, math.nan])
    with pytest.raises(FtcInputError, match="q"):
        D.step(cfg, state, 0.01, [0.0, 0.0, 0.0])
    with pytest.raises(FtcInputError, match="state"):
        D.step(cfg, np.zeros((3, 2)), 0.01, [0.0, 0.0])
    with pytest.raises(FtcInputError, match="f_hat"):
        D.step(CONFIGS[4], D.initial_state([0.0, 0.0], 2), 0.01, [0.0, 0.0], f_hat=[1.0, 1.0])
    with pytest.raises(FtcInputError, match="q0"):
        D.initial_state([0.0, math.inf])
