"""Tests of the causal baselines (backward difference, exact first-order low-pass)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from ftc_control.core.observers import baselines as B
from ftc_control.errors import FtcInputError, FtcParameterError


def test_backward_difference_is_mean_velocity_on_nonuniform_steps():
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.uniform(0.001, 0.02, 200))
    q = np.stack([3 * t ** 2, np.sin(t)], 1)
    v = B.backward_difference(t, q)
    # For q = 3 t^2 the mean velocity over [a, b] is 3 (a + b), exactly.
    np.testing.assert_allclose(v[1:, 0], 3 * (t[1:] + t[:-1]), rtol=1e-9)
    assert np.all(v[0] == 0.0)


def test_lowpass_is_exact_for_a_step_on_any_grid():
    rng = np.random.default_rng(1)
    t = np.concatenate([[0.0], np.cumsum(rng.uniform(0.001, 0.05, 300))])
    x = np.ones((t.size, 1))
    x[0] = 0.0
    fc = 3.0
    y = B.lowpass(t, x, fc)
    # Input held at 1 from t0 on (the sample at t_k acts over (t_{k-1}, t_k]):
    np.testing.assert_allclose(y[:, 0], 1 - np.exp(-2 * np.pi * fc * t), rtol=1e-12, atol=1e-15)
    assert np.array_equal(B.lowpass(t, x, math.inf), x)


def test_rms_and_mask():
    e = np.array([[3.0, 1.0], [4.0, 1.0], [100.0, 1.0]])
    np.testing.assert_allclose(B.rms(e, [True, True, False]), [math.sqrt(12.5), 1.0])
    with pytest.raises(FtcInputError):
        B.rms(e, [False, False, False])


def test_best_cutoff_is_the_table_minimum():
    rng = np.random.default_rng(2)
    t = np.arange(0, 5, 0.01)
    q = np.stack([np.sin(2 * t), np.sin(5 * t)], 1) + rng.normal(0, 2e-3, (t.size, 2))
    v = np.stack([2 * np.cos(2 * t), 5 * np.cos(5 * t)], 1)
    best, cut, tab = B.best_lowpass_cutoff(t, q, v, mask=t > 1)
    assert tab.shape == (cut.size, 2) and cut[-1] == math.inf
    for j in range(2):
        i = int(np.argmin(tab[:, j]))
        assert best[j] == cut[i]
        ref = B.rms(B.backward_difference_lowpass(t, q, float(cut[i]))[:, j] - v[:, j], t > 1)
        assert tab[i, j] == pytest.approx(ref[0])
    # With this much noise a finite cutoff beats the raw difference.
    assert np.all(np.isfinite(best)) and np.all(tab.min(0) < tab[-1])


def test_errors():
    with pytest.raises(FtcInputError, match=r"t\[1\]"):
        B.backward_difference([0.0, 0.0], [[0.0], [1.0]])
    with pytest.raises(FtcInputError, match="shape"):
        B.backward_difference([0.0, 1.0], [[0.0], [1.0], [2.0]])
    for bad in (0.0, -1.0, math.nan, True):
        with pytest.raises(FtcParameterError) as info:
            B.lowpass([0.0, 1.0], [[0.0], [1.0]], bad)
        assert info.value.name == "cutoff_hz"
