"""Observers (27) and (43): finite-time convergence, the Lyapunov function (35), input handling."""
from __future__ import annotations

import numpy as np
import pytest
import yaml

from ftc_control.core.model import TwoLinkArm
from ftc_control.core.observe import (ObserverConfig, VelocityObserver, commanded_acceleration,
                                      observer_advance)
from ftc_control.core.scenario import parse_scenario, scenario_path
from ftc_control.core.simulate import simulate
from ftc_control.errors import FtcInputError, FtcParameterError

L1, L2, L3 = np.array([30.0, 50.0]), np.array([500.0, 800.0]), np.array([30.0, 20.0])


def _last_time_above(t: np.ndarray, err: np.ndarray, level: float) -> float:
    above = np.nonzero(err > level)[0]
    assert above.size and above[-1] + 1 < t.size, f"never settles below {level}"
    return float(t[above[-1] + 1])


def test_observer_27_error_system_is_finite_time_and_lyapunov_decreases() -> None:
    """With F̃ = 0 (constant velocity, exact F̂) the error obeys (34): V of (35) never grows,
    and the error falls through decades in ever shorter times (finite, not exponential)."""
    c = np.array([1.0, -2.0])
    dt = 1e-3
    p1, p2 = np.zeros(2), np.zeros(2)
    t = np.arange(1, 1001) * dt
    err, V = [], []
    for k in range(t.size):
        p1, p2 = observer_advance(p1, p2, c * k * dt, c * (k + 1) * dt, np.zeros(2), dt, 10, 0,
                                  L1, L2, 0.7, 0.4, 0.0)
        e1, e2 = c * (k + 1) * dt - p1, c - p2
        err.append(np.abs(e2).max())
        V.append(np.sum(L2 * np.abs(e1) ** 1.4) + 1.4 / 2 * np.sum(e2 ** 2))  # (35)
    err, V = np.array(err), np.array(V)
    assert np.max(np.diff(V)) <= 1e-10 * V[0]
    t2 = _last_time_above(t, err, 1e-2)
    t4 = _last_time_above(t, err, 1e-4)
    # An exponentially converging observer needs as long for 1e-2 -> 1e-4 as for 2 -> 1e-2.
    assert t4 - t2 < 0.25 * t2
    assert err[t >= 0.1].max() < 1e-4


def test_observer_27_with_exact_model_converges_in_closed_loop() -> None:
    """Theorem 4.1 setting: exact model, no disturbance, p̂2(0) = 0 while q̇(0) - q̇_d(0) ≠ 0."""
    doc = yaml.safe_load(scenario_path("oftc1").read_text())
    shared = doc["/**"]["ros__parameters"]
    shared["nominal_model"] = doc["plant_simulator"]["ros__parameters"]["model"]
    doc["plant_simulator"]["ros__parameters"]["disturbance"]["amplitude"] = [0.0, 0.0]
    doc["plant_simulator"]["ros__parameters"]["initial_velocity"] = [2.0, -1.0]
    r = simulate(parse_scenario(doc), 1.0)
    err = np.abs(r.p2 - r.v).max(axis=1)
    assert err[0] > 1.0
    tc = _last_time_above(r.t, err, 0.05)
    assert tc < 0.3
    assert err[r.t > 0.5].max() < 0.05


def test_sliding_mode_observer_43_converges_without_model_error() -> None:
    c = np.array([1.0, -2.0])
    dt = 1e-3
    p1, p2 = np.zeros(2), np.zeros(2)
    err = []
    for k in range(1000):
        p1, p2 = observer_advance(p1, p2, c * k * dt, c * (k + 1) * dt, np.zeros(2), dt, 10, 1,
                                  L1, L3, 0.7, 0.4, 0.0)
        err.append(np.abs(c - p2).max())
    err = np.array(err)
    assert err[0] > 1.0
    # sgn with explicit substeps chatters at about L3 h; the boundary layer (48) removes it
    assert err[500:].max() < 2e-3


def test_commanded_acceleration_inverts_the_controller_torque() -> None:
    arm = TwoLinkArm.paper_estimated()
    q, v, u = np.array([0.3, -0.4]), np.array([1.5, 2.0]), np.array([10.0, -30.0])
    tau = arm.inverse(q, v, u)
    np.testing.assert_allclose(commanded_acceleration(arm, q, v, tau), u, rtol=1e-12)


def test_observer_is_pure_and_rejects_bad_samples() -> None:
    obs = VelocityObserver(ObserverConfig("finite_time"))
    s0 = obs.init(0.0, np.array([0.2, 0.2]))
    np.testing.assert_array_equal(s0.p2, [0.0, 0.0])
    np.testing.assert_array_equal(s0.p1, [0.2, 0.2])
    s1 = obs.step(s0, 1e-3, np.array([0.201, 0.199]))
    s1b = obs.step(s0, 1e-3, np.array([0.201, 0.199]))
    np.testing.assert_array_equal(s1.p2, s1b.p2)       # same state in, same state out
    np.testing.assert_array_equal(s0.p1, [0.2, 0.2])    # the input state is untouched
    for t, q in ((1e-3, [0.2, 0.2]), (0.0, [0.2, 0.2]), (2e-3, [np.nan, 0.2]),
                 (2e-3, [0.2, 0.2, 0.2])):
        if t <= s1.t:
            with pytest.raises(FtcInputError, match="time must increase"):
                obs.step(s1, t, np.array(q))
        else:
            with pytest.raises(FtcInputError, match="finite positions"):
                obs.step(s1, t, np.array(q))


@pytest.mark.parametrize("kwargs, culprit", [
    (dict(kind="kalman"), "observer_type"),
    (dict(kind="finite_time", beta1=0.6, beta2=0.4), "beta1"),
    (dict(kind="finite_time", beta1=1.0, beta2=1.0), "beta1"),
    (dict(kind="finite_time", beta1=0.5, beta2=0.0), "beta2"),
    (dict(kind="finite_time", l1=(30.0, 0.0)), "l1"),
    (dict(kind="finite_time", l2=(500.0,)), "l2"),
    (dict(kind="sliding_mode", l3=(30.0, float("nan"))), "l3"),
    (dict(kind="sliding_mode", boundary_layer=-1.0), "boundary_layer"),
    (dict(kind="finite_time", substeps=0), "substeps"),
])
def test_bad_observer_parameters_are_named(kwargs: dict, culprit: str) -> None:
    with pytest.raises(FtcParameterError) as info:
        ObserverConfig(**kwargs)
    assert info.value.name == culprit
