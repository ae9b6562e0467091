"""Issue 6, simulated encoder: the two-link plant at 1 kHz, 2^16 counts per revolution,
sampling instants jittered by up to ±0.1 ms (the stamps carry the true instants).

Target: after a convergence time of 1.0 s, the RMS velocity error of the observer is at most
0.5 x that of the backward difference on the same measurements. The closed loop is Theorem 3.1's
(ftc_state: measured velocity, exact model), so the velocity estimate does not feed back.
"""
from __future__ import annotations

import numpy as np
import pytest

from ftc_control.core.observers import differentiator as D
from ftc_control.core.simulation.scenario import load_scenario_with, scenario_path
from ftc_control.core.simulation.closed_loop import simulate

CONVERGED_AFTER = 1.0   # s
ENCODER = ["plant_simulator:sensor.counts_per_revolution=65536",
           "plant_simulator:sensor.stamp_jitter=0.0001"]


@pytest.fixture(scope="module")
def run():  # noqa: ANN201
    return simulate(load_scenario_with(scenario_path("ftc_state"), ENCODER), 4.0)


def _rms(x: np.ndarray, mask: np.ndarray) -> np.ndarray:
    return np.sqrt(np.mean(x[mask] ** 2, axis=0))


def test_the_sensor_model_is_what_was_asked(run) -> None:  # noqa: ANN001
    quantum = 2 * np.pi / 65536
    counts = run.q_meas / quantum
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-6)
    assert np.abs(run.q_meas - run.q).max() <= quantum / 2 + 1e-12
    jitter = run.stamp_ns - np.arange(run.stamp_ns.size) * 1_000_000
    assert 0 < np.abs(jitter).max() <= 100_000 and np.std(jitter) > 20_000


def test_observer_27_beats_half_the_backward_difference(run) -> None:  # noqa: ANN001
    t, q, v = run.t, run.q_meas, run.v
    bd = np.vstack([np.zeros(2), np.diff(q, axis=0) / np.diff(t)[:, None]])
    m = t >= CONVERGED_AFTER
    ratio = _rms(run.p2 - v, m) / _rms(bd - v, m)
    assert np.all(ratio <= 0.5), ratio


def test_model_free_needs_second_order_to_filter_and_first_order_does_not(run) -> None:  # noqa: ANN001
    """What the model-free forms give on the same data (the numbers of the closing note):
    order 1 equals the backward difference (every step lies in its sliding band), order 2
    (Levant's second-order differentiator) filters."""
    t, q, v = run.t, run.q_meas, run.v
    bd = np.vstack([np.zeros(2), np.diff(q, axis=0) / np.diff(t)[:, None]])
    m = t >= CONVERGED_AFTER
    _, p2_1 = D.run(D.gains_for_bound([200.0, 200.0], 2, order=1), t, q)
    _, p2_2 = D.run(D.gains_for_bound([1000.0, 1000.0], 2, order=2), t, q)
    r1 = _rms(p2_1 - v, m) / _rms(bd - v, m)
    r2 = _rms(p2_2 - v, m) / _rms(bd - v, m)
    assert np.all(np.abs(r1 - 1.0) < 0.01), r1
    assert np.all(r2 < 0.7), r2
