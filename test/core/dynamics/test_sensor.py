"""Tests of the sensor emulation (quantization, noise, stamp jitter)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from ftc_control.core.dynamics import sensor as S
from ftc_control.errors import FtcParameterError


def test_quantize_to_whole_counts():
    rng = np.random.default_rng(0)
    q = rng.uniform(-10, 10, (1000, 2))
    qq = S.quantize(q, 2 ** 16)
    quantum = 2 * math.pi / 2 ** 16
    counts = qq / quantum
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-6)
    assert np.max(np.abs(qq - q)) <= quantum / 2 + 1e-12
    assert np.array_equal(S.quantize(q, 0), q)
    assert S.SensorConfig(counts_per_rev=4).quantum == pytest.approx(math.pi / 2)


def test_noise_statistics_and_reproducibility():
    cfg = S.SensorConfig(noise_std=1e-3)
    q = np.zeros((20000, 2))
    a = S.measure(cfg, q, np.random.default_rng(1))
    b = S.measure(cfg, q, np.random.default_rng(1))
    c = S.measure(cfg, q, np.random.default_rng(2))
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert np.std(a) == pytest.approx(1e-3, rel=0.03)
    assert abs(np.mean(a)) < 3e-5


def test_jitter_bounded_increasing_and_trajectory_at_true_instants():
    cfg = S.SensorConfig(counts_per_rev=2 ** 16, stamp_jitter=1e-4)
    tn = np.arange(0, 1, 1e-3)
    rng = np.random.default_rng(3)
    traj = lambda t: (np.sin(t).reshape(-1, 1), np.cos(t).reshape(-1, 1))  # noqa: E731
    t, qm, qt, vt = S.sample_trajectory(cfg, tn, traj, rng)
    assert np.all(np.abs(t - tn) <= 1e-4) and np.all(np.diff(t) > 0)
    assert np.std(t - tn) > 4e-5  # uniform on ±0.1 ms has std 58 µs
    np.testing.assert_array_equal(vt[:, 0], np.cos(t))
    np.testing.assert_array_equal(qm, S.quantize(np.sin(t).reshape(-1, 1), 2 ** 16))


@pytest.mark.parametrize("kwargs, name", [
    (dict(counts_per_rev=-1), "counts_per_rev"),
    (dict(counts_per_rev=1.5), "counts_per_rev"),
    (dict(counts_per_rev=True), "counts_per_rev"),
    (dict(noise_std=-1e-3), "noise_std"),
    (dict(noise_std=math.nan), "noise_std"),
    (dict(stamp_jitter=-1.0), "stamp_jitter"),
    (dict(stamp_jitter=math.inf), "stamp_jitter"),
])
def test_config_errors(kwargs, name):
    with pytest.raises(FtcParameterError) as info:
        S.SensorConfig(**kwargs)
    assert info.value.name == name


def test_jitter_too_large_and_params():
    with pytest.raises(FtcParameterError) as info:
        S.sample_instants(S.SensorConfig(stamp_jitter=5e-4), np.arange(0, 1, 1e-3),
                          np.random.default_rng(0))
    assert info.value.name == "stamp_jitter"
    cfg = S.SensorConfig.from_params({"sensor.counts_per_rev": 4096, "sensor.stamp_jitter": 1e-4})
    assert (cfg.counts_per_rev, cfg.noise_std, cfg.stamp_jitter) == (4096, 0.0, 1e-4)
    with pytest.raises(FtcParameterError) as info:
        S.SensorConfig.from_params({"sensor.noise_std": -1.0})
    assert info.value.name == "sensor.noise_std"
