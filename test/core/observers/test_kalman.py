"""The per-joint Kalman filter (observer_type kalman) against independent constructions.

* A dense textbook filter written here with numpy and scipy: the transition from the
  matrix exponential of the continuous model (``scipy.linalg.expm``) and the process
  noise from Van Loan's method (the exponential of the block matrix ``[[-A, G Gᵀ s],
  [0, Aᵀ]] h``; C. F. Van Loan, IEEE Trans. Automatic Control 23(3), 1978), the input by
  integrating ``exp(A τ) B`` the same way. The package builds F and Q from closed forms.
* Theory: the steady-state gain on uniform steps equals the one from the discrete
  algebraic Riccati equation (``scipy.linalg.solve_discrete_are``); with the exact
  model's acceleration as input the velocity of a parabola is exact.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg as sl

from ftc_control.core.observers import kalman as K
from ftc_control.errors import FtcInputError, FtcParameterError


def _model(order):
    m = order + 1
    a = np.diag(np.ones(m - 1), 1)
    g = np.zeros((m, 1))
    g[-1, 0] = 1.0
    b = np.zeros((m, 1))
    b[1, 0] = 1.0            # the input is an acceleration: it drives v
    return a, g, b


def _discrete(order, s, h):
    """F, Q (Van Loan) and the input gain Γ = ∫ exp(A τ) B dτ, independently."""
    a, g, b = _model(order)
    m = a.shape[0]
    blk = np.zeros((2 * m, 2 * m))
    blk[:m, :m] = -a
    blk[:m, m:] = s * (g @ g.T)
    blk[m:, m:] = a.T
    e = sl.expm(blk * h)
    f = e[m:, m:].T
    q = f @ e[:m, m:]
    aug = np.zeros((m + 1, m + 1))
    aug[:m, :m] = a
    aug[:m, m:] = b
    gam = sl.expm(aug * h)[:m, m:]
    return f, q, gam[:, 0]


def _reference(order, s, r, t, q, u):
    """A dense Kalman filter (no manoeuvre gate), the same initialization."""
    m = order + 1
    x = np.zeros(m)
    x[0] = q[0]
    p = np.diag([r * r] + [sd * sd for sd in K.INITIAL_STD[: m - 1]])
    out = [x[1]]
    for k in range(1, t.size):
        f, qd, gam = _discrete(order, s, t[k] - t[k - 1])
        x = f @ x + gam * u[k]
        p = f @ p @ f.T + qd
        h = np.zeros(m)
        h[0] = 1.0
        sy = h @ p @ h + r * r
        gain = p @ h / sy
        x = x + gain * (q[k] - x[0])
        p = (np.eye(m) - np.outer(gain, h)) @ p
        out.append(x[1])
    return np.array(out)


@pytest.mark.parametrize("model", ["constant_acceleration", "constant_jerk"])
def test_matches_a_dense_textbook_filter_on_uneven_steps_with_an_input(model):
    rng = np.random.default_rng(3)
    n = 400
    t = np.cumsum(rng.uniform(0.5e-3, 3e-3, n))
    q = np.sin(7 * t)[:, None] + 1e-4 * rng.standard_normal((n, 1))
    u = 10.0 * np.sin(3 * t)
    s, r = 50.0 if model == "constant_acceleration" else 5e4, 1e-4
    cfg = K.KalmanConfig([s], [r], model=model, maneuver_gate=0.0)
    # run_chunk's input on the step ending at sample k is u[k] (held over that step)
    _, p2, _, _ = K.run_chunk(cfg, t, q, u=u[:, None])
    ref = _reference(K.MODELS[model], s, r, t, q[:, 0], u)
    np.testing.assert_allclose(p2[:, 0], ref, rtol=1e-7, atol=1e-9)


def test_steady_state_gain_is_the_riccati_one():
    h, s, r = 1e-3, 200.0, 2e-5
    f, qd, _ = _discrete(2, s, h)
    hm = np.array([[1.0, 0.0, 0.0]])
    p_pred = sl.solve_discrete_are(f.T, hm.T, qd, np.array([[r * r]]))
    gain = (p_pred @ hm.T / (hm @ p_pred @ hm.T + r * r))[:, 0]
    cfg = K.KalmanConfig([s], [r], maneuver_gate=0.0)
    st = K.initial_state(cfg, [0.0])
    for _ in range(5000):
        st, _, _ = K.step(cfg, st, h, [0.0])
    # the filter's covariance after the update, predicted once more, is P of the Riccati
    # equation; its gain is the stationary gain
    p = f @ st.cov[0] @ f.T + qd
    np.testing.assert_allclose(p, p_pred, rtol=1e-6)
    np.testing.assert_allclose(p @ hm[0] / (p[0, 0] + r * r), gain, rtol=1e-6)


def test_the_model_input_makes_a_parabola_exact():
    """q = a t²/2 with the input U = a: nothing is left for the filter to estimate, the
    velocity is a t to rounding, from the third sample on (the first two fix q and v)."""
    a = 3.0
    t = np.cumsum(np.full(300, 2e-3))
    q = (0.5 * a * t * t)[:, None]
    cfg = K.KalmanConfig([1.0], [1e-6], maneuver_gate=5.0)
    obs = K.KalmanObserver(cfg)
    st = obs.init(t[0], q[0])
    st = obs.with_input(st, [a])
    v = []
    for k in range(1, t.size):
        st = obs.step(st, t[k], q[k])
        v.append(st.p2[0])
    np.testing.assert_allclose(v[2:], a * t[3:], rtol=1e-6, atol=1e-8)
    assert st.gated is not None and st.gated[0] == 0


def test_step_and_chunks_give_the_same_numbers():
    rng = np.random.default_rng(8)
    t = np.cumsum(rng.uniform(1e-3, 2e-3, 500))
    q = np.column_stack([np.sin(3 * t), np.cos(5 * t)]) + 1e-5 * rng.standard_normal((500, 2))
    reset = np.zeros(500, dtype=bool)
    reset[250] = True
    cfg = K.KalmanConfig([30.0, 80.0], [1e-5, 2e-5])
    p1, p2 = K.run(cfg, t, q, reset=reset)
    a1, a2, st, _ = K.run_chunk(cfg, t[:100], q[:100], reset=reset[:100])
    b1, b2, _, _ = K.run_chunk(cfg, t[100:], q[100:], reset=reset[100:], start=st)
    np.testing.assert_array_equal(np.vstack([a2, b2]), p2)
    st = K.initial_state(cfg, q[0], t[0])
    for k in range(1, 250):
        st, e1, e2 = K.step(cfg, st, t[k] - t[k - 1], q[k])
        np.testing.assert_array_equal(e2, p2[k])
        np.testing.assert_array_equal(e1, p1[k])


def test_the_gate_follows_a_stop_and_a_tiny_step_cannot_blow_it_up():
    """A joint at 1 rad/s brakes at 10 rad/s² to a standstill (a protective stop, like the
    UR10e's): the filter tuned for its smooth motion lags through the stop without the gate;
    with it the velocity error over the stop and after is less than half. A 1 µs step with a
    1 mrad jump (a timing error, not a motion): finite, bounded."""
    h = 0.01
    t = np.arange(300) * h
    tb = 1.0
    v_true = np.where(t < tb, 1.0, np.maximum(0.0, 1.0 - 10.0 * (t - tb)))
    q = np.where(t < tb, t, tb + (t - tb) - 5.0 * (t - tb) ** 2)
    q = np.where(t > tb + 0.1, tb + 0.05, q)[:, None]
    smooth = dict(process_noise=[0.05], measurement_noise=[4e-5])
    gated = K.run(K.KalmanConfig(**smooth, maneuver_gate=5.0), t, q)[1][:, 0]
    plain = K.run(K.KalmanConfig(**smooth, maneuver_gate=0.0), t, q)[1][:, 0]
    win = (t >= tb) & (t < tb + 0.5)
    e_g = np.sqrt(np.mean((gated - v_true)[win] ** 2))
    e_p = np.sqrt(np.mean((plain - v_true)[win] ** 2))
    assert e_g < 0.5 * e_p, (e_g, e_p)
    _, _, st, g = K.run_chunk(K.KalmanConfig(**smooth), t, q)
    assert g[0] > 0 and st.gated[0] == g[0]
    st2, _, v = K.step(K.KalmanConfig(**smooth), st, 1e-6, [float(q[-1, 0]) + 1e-3])
    assert np.all(np.isfinite(st2.cov)) and abs(v[0]) < 2.0


BAD = [
    (dict(process_noise=[1.0, -1.0], measurement_noise=[1e-5, 1e-5]), "kalman.process_noise"),
    (dict(process_noise=[1.0], measurement_noise=[0.0]), "kalman.measurement_noise"),
    (dict(process_noise=[1.0], measurement_noise=[math.nan]), "kalman.measurement_noise"),
    (dict(process_noise=[1.0, 2.0], measurement_noise=[1e-5, 1e-5, 1e-5]),
     "kalman.measurement_noise"),
    (dict(process_noise=[1.0], measurement_noise=[1e-5], model="constant_velocity"),
     "kalman.model"),
    (dict(process_noise=[1.0], measurement_noise=[1e-5], maneuver_gate=-1.0),
     "kalman.maneuver_gate"),
    (dict(process_noise="high", measurement_noise=[1e-5]), "kalman.process_noise"),
]


@pytest.mark.parametrize("kwargs, name", BAD)
def test_bad_settings_name_the_parameter(kwargs, name):
    with pytest.raises(FtcParameterError) as info:
        K.KalmanConfig(**kwargs)
    assert info.value.name == name


def test_bad_input_is_refused():
    cfg = K.KalmanConfig([1.0, 1.0], [1e-5, 1e-5])
    st = K.initial_state(cfg, [0.0, 0.0])
    for dt, q, what in ((0.0, [0.0, 0.0], "dt"), (1e-3, [0.0, math.nan], "q"),
                        (1e-3, [0.0], "q")):
        with pytest.raises(FtcInputError, match=what):
            K.step(cfg, st, dt, q)
    with pytest.raises(FtcInputError, match="increasing"):
        K.run(cfg, [0.0, 0.0], [[0.0, 0.0], [0.0, 0.0]])
    with pytest.raises(FtcInputError, match="time must increase"):
        K.KalmanObserver(cfg).step(st, 0.0, [0.0, 0.0])
