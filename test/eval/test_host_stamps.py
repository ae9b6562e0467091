"""Issue 14, simulated host stamps: the two-link plant at 1 kHz sampled on an exact tick
(2^18 counts per revolution), each sample stamped with the tick time plus a random delay
(0.05-3 ms, heavy tailed: ``ftc_testing.host_stamps``), 5 % of rows repeated under a new
stamp, 5 % of ticks dropped.

Targets: the recovered time base's RMS timing error below 50 µs (after removing the mean:
a constant delay cannot be seen from stamps, nor does it change a velocity), and the
velocity RMS error within 1.2 x that of the same estimator on the true stamps. The time
base is the velocity_observer's default for a live robot (timing_mode realtime: clock
recovery auto), with repeated_samples: skip (a host known to write rows twice; the
default, auto, answers them until the clock has found the host's stamps); the
estimators: the Kalman filter tuned on this log's positions by ftc tune-observer's method,
the model-free observer, and the backward difference. The closed loop is Theorem 3.1's
(ftc_state), so the estimate does not feed back. Three seeds of the host's randomness.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from ftc_control.core.observers import baselines
from ftc_control.core.observers import differentiator as D
from ftc_control.core.observers import kalman as K
from ftc_control.core.tuning import observer as TU
from ftc_control.core.observers import timebase as T
from ftc_control.core.simulation.scenario import load_scenario_with, scenario_path
from ftc_control.core.simulation.closed_loop import simulate
from ftc_control.offline_observation import settings_from_values
from ftc_testing.host_stamps import host_log

SETTLE = 0.1          # s after the first sample: the clock's acquisition and lock-in
ENCODER = ["plant_simulator:sensor.counts_per_revolution=262144"]


@pytest.fixture(scope="module")
def plant():  # noqa: ANN201
    run = simulate(load_scenario_with(scenario_path("ftc_state"), ENCODER), 12.0)
    return run.t + 100.0, run.q_meas, run.v


@pytest.fixture(scope="module", params=[0, 1, 2])
def case(request, plant):  # noqa: ANN001, ANN201
    t, q, v = plant
    log = host_log(t, np.random.default_rng(request.param))
    settings = settings_from_values({"joints": ["joint1", "joint2"], "timing_mode": "realtime",
                                     "repeated_samples": "skip"})
    qr = q[log.tick]
    p = T.plan(settings.timebase, log.stamp, None, qr)
    keep = p.action != T.SKIP
    return dict(log=log, p=p, keep=keep, t_true=t[log.tick][keep], q=qr[keep],
                v=v[log.tick][keep], reset=(p.action == T.RESET)[keep], q_rows=qr,
                v_rows=v[log.tick])


def test_the_log_is_what_the_issue_describes(case) -> None:  # noqa: ANN001
    log = case["log"]
    d = log.stamp[~log.repeat] - 100.0 - log.tick[~log.repeat] * 1e-3
    assert 0.05e-3 - 1e-12 <= d.min() and d.max() <= 3e-3 + 1e-12 and np.median(d) < 0.2e-3
    assert 0.04 < log.repeat.mean() < 0.06
    ticks = np.unique(log.tick)
    assert 0.04 < 1 - ticks.size / (ticks.max() + 1) < 0.06
    assert np.sum(np.diff(log.stamp) <= 0) > 10            # stamps even go back at times


def test_recovered_time_base_within_50_us(case) -> None:  # noqa: ANN001
    p, keep = case["p"], case["keep"]
    assert (p.action == T.RESET).sum() <= 2
    late = case["t_true"] - case["t_true"][0] > SETTLE
    err = (p.t_rec[keep] - case["t_true"])[late]
    err -= err.mean()
    raw = (case["log"].stamp[keep] - case["t_true"])[late]
    raw -= raw.mean()
    rms, rms_raw = math.sqrt(np.mean(err ** 2)), math.sqrt(np.mean(raw ** 2))
    assert rms < 50e-6 and rms < 0.25 * rms_raw, (rms, rms_raw)
    assert T.summary(p)["period"] == pytest.approx(1e-3, rel=1e-5)
    # every row the host wrote twice is skipped once the clock has found the host
    locked = np.flatnonzero(p.flags & T.F_LOCKED)[0]
    assert np.all(p.action[locked:][case["log"].repeat[locked:]] == T.SKIP)


def _ratio(est_rec: np.ndarray, est_true: np.ndarray, case) -> float:  # noqa: ANN001
    mask = case["t_true"] - case["t_true"][0] > SETTLE
    e_rec = baselines.rms(est_rec - case["v"], mask)
    e_true = baselines.rms(est_true - case["v"], mask)
    return float(math.sqrt(np.sum(e_rec ** 2) / np.sum(e_true ** 2)))


def test_velocity_within_1p2_of_the_same_estimator_on_true_stamps(case) -> None:  # noqa: ANN001
    p, keep, q, rs = case["p"], case["keep"], case["q"], case["reset"]
    t_rec, t_true = p.t[keep], case["t_true"]
    fit = TU.tune_kalman(t_rec, q, reset=rs)        # from the log's positions alone
    kf = _ratio(K.run(fit.config, t_rec, q, reset=rs)[1],
                K.run(fit.config, t_true, q, reset=rs)[1], case)
    mf_cfg = D.gains_for_bound([200.0, 200.0], 2, order=1)
    mf = _ratio(D.run(mf_cfg, t_rec, q, reset=rs)[1], D.run(mf_cfg, t_true, q, reset=rs)[1],
                case)
    bd = _ratio(baselines.backward_difference(t_rec, q),
                baselines.backward_difference(t_true, q), case)
    assert max(kf, mf, bd) <= 1.2, dict(kalman=kf, model_free=mf, backward=bd)
    # and the repair is what does it: a difference on the stamps as they are is far off
    log = case["log"]
    qr, vr = case["q_rows"], case["v_rows"]
    off = T.plan(T.TimebaseConfig(max_gap=0.0, repeats="skip", clock="off"), log.stamp,
                 None, qr)
    k = off.action == T.STEP
    bd_raw = np.diff(qr, axis=0)[k[1:]] / np.diff(log.stamp)[k[1:]][:, None]
    bd_rec = baselines.backward_difference(t_rec, q)
    e_raw = math.sqrt(np.mean((bd_raw - vr[1:][k[1:]]) ** 2))
    e_rec = math.sqrt(np.mean((bd_rec - case["v"]) ** 2))
    assert e_raw > 5 * e_rec, (e_raw, e_rec)
