"""Observer gains from positions alone (core/tuning/observer.py), against known truths.

* Logs drawn from the filter's own model (white jerk of a known power on uneven steps,
  white measurement noise of a known deviation): maximum likelihood gives both back.
* The smoothed acceleration of a sinusoid of known amplitude and frequency: its peak is
  A ω², and the bound is the margin times that, rounded up.
* The constant-velocity yardstick: exact (zero) on a ramp, ``a h²`` on a parabola.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from ftc_control.core.observers import kalman as K
from ftc_control.core.tuning import observer as TU
from ftc_control.errors import FtcInputError


def _white_jerk(rng, t, s, r):
    """Positions of a constant-acceleration model driven by white jerk of PSD s, exactly
    discretized on the steps of t, plus white noise of deviation r."""
    n = t.size
    x = np.zeros(3)
    out = np.empty(n)
    for k in range(n):
        if k:
            h = t[k] - t[k - 1]
            f = np.array([[1, h, h * h / 2], [0, 1, h], [0, 0, 1]])
            qd = s * np.array([[h ** 5 / 20, h ** 4 / 8, h ** 3 / 6],
                               [h ** 4 / 8, h ** 3 / 3, h ** 2 / 2],
                               [h ** 3 / 6, h ** 2 / 2, h]])
            x = f @ x + np.linalg.cholesky(qd) @ rng.standard_normal(3)
        out[k] = x[0]
    return out + r * rng.standard_normal(n)


def test_maximum_likelihood_gives_back_the_noise_the_log_was_drawn_with():
    rng = np.random.default_rng(12)
    t = np.cumsum(rng.choice([0.010, 0.012], 6000))          # the UR logger's steps
    s_true = [0.05, 2.0]
    r_true = [4e-5, 1e-4]
    q = np.column_stack([_white_jerk(rng, t, s, r) for s, r in zip(s_true, r_true)])
    fit = TU.tune_kalman(t, q, maneuver_gate=0.0)
    for j in range(2):
        f = fit.joints[j]
        assert f.process_noise == pytest.approx(s_true[j], rel=0.25)
        assert f.measurement_noise == pytest.approx(r_true[j], rel=0.1)
        assert not f.at_bound and f.count == t.size - 4   # the first order + 2 fix the state
    # the fit is the likelihood's optimum: a factor 2 either way is worse
    col = q[:, [0]]
    best, _, _ = K.log_likelihood(fit.config.__class__([fit.joints[0].process_noise],
                                                       [fit.joints[0].measurement_noise],
                                                       maneuver_gate=0.0), t, col)
    for fs, fr in ((2, 1), (0.5, 1), (1, 2), (1, 0.5)):
        cfg = K.KalmanConfig([fit.joints[0].process_noise * fs],
                             [fit.joints[0].measurement_noise * fr], maneuver_gate=0.0)
        other, _, _ = K.log_likelihood(cfg, t, col)
        assert other[0] > best[0]


def test_gate_is_chosen_by_held_out_prediction():
    """Each candidate gate is scored on the second half; the one kept has the least error,
    and the final noise is tuned again on the whole log with it."""
    rng = np.random.default_rng(5)
    t = np.cumsum(np.full(3000, 0.01))
    q = _white_jerk(rng, t, 0.5, 5e-5)[:, None]
    fit = TU.tune_kalman(t, q)
    assert set(fit.held_out) == set(TU.GATES)
    score = {g: float(np.sum(np.log(rms ** 2))) for g, rms in fit.held_out.items()}
    assert fit.maneuver_gate == min(score, key=score.get)
    assert fit.config.maneuver_gate == fit.maneuver_gate
    fixed = TU.tune_kalman(t, q, maneuver_gate=fit.maneuver_gate)
    np.testing.assert_allclose(fixed.config.arrays["s"], fit.config.arrays["s"])
    assert fixed.held_out == {}


def test_bound_from_the_smoothed_acceleration_of_a_sinusoid():
    rng = np.random.default_rng(2)
    t = np.cumsum(rng.uniform(0.009, 0.013, 4000))
    amp, w = np.array([0.8, 0.2]), np.array([2.0, 3.0])
    q = amp * np.sin(w * t[:, None]) + 1e-5 * rng.standard_normal((t.size, 2))
    fit = TU.tune_kalman(t, q, maneuver_gate=0.0)
    bound, peak = TU.derivative_bound(fit.config, t, q, order=1, margin=3.0)
    np.testing.assert_allclose(peak, amp * w ** 2, rtol=0.1)
    assert bound == TU.round_up(3.0 * float(peak.max()))
    assert 3.0 * peak.max() <= bound < 3.0 * peak.max() * 1.1
    with pytest.raises(FtcInputError, match="constant_jerk"):
        TU.derivative_bound(fit.config, t, q, order=2)


@pytest.mark.parametrize("x, digits, expected", [(4.47, 2, 4.5), (4.5, 2, 4.5),
                                                 (19.3, 2, 20.0), (0.01234, 2, 0.013),
                                                 (123.0, 1, 200.0)])
def test_round_up(x, digits, expected):
    assert TU.round_up(x, digits) == pytest.approx(expected)


def test_constant_velocity_yardstick():
    t = np.cumsum(np.full(50, 0.01))
    ramp = np.column_stack([2 * t, -t])
    np.testing.assert_allclose(TU.constant_velocity_error(t, ramp), [0, 0], atol=1e-12)
    a, h = 4.0, 0.01
    par = (0.5 * a * t * t)[:, None]
    np.testing.assert_allclose(TU.constant_velocity_error(t, par), [a * h * h], rtol=1e-6)


def test_too_little_to_tune_on():
    t = np.arange(30) * 0.01
    with pytest.raises(FtcInputError, match="at least"):
        TU.tune_kalman(t, np.sin(t)[:, None])
    with pytest.raises(FtcInputError, match="shapes"):
        TU.tune_kalman(t, np.zeros((29, 1)))
