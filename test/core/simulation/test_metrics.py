"""Metrics against hand-computed values on signals whose answer is known."""
from __future__ import annotations

import numpy as np
import pytest

from ftc_control.core.simulation.metrics import compute_metrics, settling_time
from ftc_control.errors import FtcInputError


def test_metrics_of_known_signals() -> None:
    t = np.arange(0, 3001) * 1e-3
    qd = np.stack([np.sin(2 * np.pi * t)] * 2, axis=1)
    err = np.stack([0.5 * np.exp(-10 * t), 0.01 * np.sin(40 * t)], axis=1)
    tau = np.stack([np.where(t < 1.5, 1.0, -2.0), 3.0 * np.sin(2 * np.pi * t)], axis=1)
    v = np.cos(t)[:, None] * np.ones((1, 2))
    m = compute_metrics(t, qd + err, qd, tau, ["a", "b"], v=v, v_hat=v + 0.2,
                        transient=1.0, settling_tol=0.01)
    a, b = m["joints"]["a"], m["joints"]["b"]
    tail = t >= 1.0
    assert a["rms_tracking_error_rad"] == pytest.approx(np.sqrt(np.mean(err[tail, 0] ** 2)))
    assert a["max_tracking_error_rad"] == pytest.approx(0.5 * np.exp(-10.0))
    # 0.5 e^{-10 t} = 0.01 at t = ln(50)/10
    assert a["settling_time_s"] == pytest.approx(np.log(50) / 10, abs=1.1e-3)
    assert b["settling_time_s"] == 0.0          # never outside 0.01
    assert a["peak_torque_nm"] == 2.0
    assert a["torque_total_variation_nm"] == pytest.approx(3.0)   # one step of 3 N·m
    # 3 sin(2πt) over [1, 3]: two periods, 4 * 3 N·m per period
    assert b["torque_total_variation_nm"] == pytest.approx(24.0, rel=1e-4)
    assert a["rms_velocity_error_rad_s"] == pytest.approx(0.2)
    assert m["windows"]["rms_tracking_error_rad"] == [1.0, 3.0]
    assert m["windows"]["peak_torque_nm"] == [0.0, 3.0]


def test_settling_time_none_when_still_outside_at_the_end() -> None:
    t = np.linspace(0, 1, 11)
    assert settling_time(t, np.r_[np.zeros(10), 1.0], 0.1) is None
    assert settling_time(t, np.r_[1.0, np.zeros(10)], 0.1) == pytest.approx(0.1)
    # inside only for the last 0.05 s of the record: not settled
    t = np.linspace(0, 1, 101)
    late = np.r_[np.ones(96), np.zeros(5)]
    assert settling_time(t, late, 0.1) is None
    assert settling_time(t, late, 0.1, min_hold=0.01) == pytest.approx(0.96)


@pytest.mark.parametrize("shape_q, n", [((10, 3), 2), ((9, 2), 2)])
def test_shape_errors_name_the_array(shape_q: tuple, n: int) -> None:
    t = np.linspace(0, 1, 10)
    with pytest.raises(FtcInputError, match="q has shape"):
        compute_metrics(t, np.zeros(shape_q), np.zeros((10, n)), np.zeros((10, n)),
                        [f"j{i}" for i in range(n)])
