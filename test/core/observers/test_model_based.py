"""Observers (27) and (43): finite-time convergence, the Lyapunov function (35), input handling."""
from __future__ import annotations

import numpy as np
import pytest
import yaml

from ftc_control.core.dynamics.model import TwoLinkArm
from ftc_control.core.observers.model_based import (ObserverConfig, VelocityObserver,
                                                    commanded_acceleration, observer_advance)
from ftc_control.core.simulation.scenario import parse_scenario, scenario_path
from ftc_control.core.simulation.closed_loop import simulate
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


# --- discretization: implicit -------------------------------------------------------------

def test_implicit_step_is_the_model_free_step_with_its_model_term() -> None:
    """The same backward-Euler step as core.differentiator's kernel with f_hat (another
    implementation of it), for (27) and (43), over random states, gains and steps."""
    from ftc_control.core.observers import differentiator as dif
    from ftc_control.core.observers.model_based import implicit_observer_advance
    rng = np.random.default_rng(11)
    for kind, beta2 in ((0, 0.4), (1, 0.0)):
        for _ in range(300):
            l1, l2 = 10.0 ** rng.uniform(0, 4, 2), 10.0 ** rng.uniform(1, 6, 2)
            p1, p2, u = rng.normal(size=(3, 2)) * [[1.0], [3.0], [30.0]]
            q = p1 + rng.normal(size=2) * 10.0 ** rng.uniform(-9, 0)
            h = 10.0 ** rng.uniform(-4, -2)
            got = implicit_observer_advance(p1, p2, q, u, h, kind, l1, l2, 0.7, beta2)
            cfg = dif.DifferentiatorConfig(l1, l2, beta1=0.7, beta2=beta2)
            _, r1, r2 = dif.step(cfg, np.stack([p1, p2]), h, q, f_hat=u)
            np.testing.assert_allclose(got[0], r1, rtol=1e-13, atol=1e-13)
            np.testing.assert_allclose(got[1], r2, rtol=1e-13, atol=1e-13)


def test_implicit_43_lands_on_the_measurement_in_finite_steps_and_is_exact_with_a_right_model() -> None:
    """Constant acceleration a, F̂ = a (no model error), p̂2(0) = 0 against q̇(0) = v0: p̃1
    reaches 0 exactly after finitely many samples and stays, and then p̂2 equals the true
    velocity v0 + a t (to rounding)."""
    a = np.array([3.0, -5.0])
    v0 = np.array([1.0, -2.0])
    h = 1e-3
    cfg = ObserverConfig("sliding_mode", l1=(20.0, 20.0), l3=(60.0, 60.0), beta1=0.7,
                         discretization="implicit")
    obs = VelocityObserver(cfg)
    st = obs.with_input(obs.init(0.0, np.zeros(2)), a)
    p1e, p2e = [], []
    for k in range(1, 3001):
        t = k * h
        q = v0 * t + 0.5 * a * t * t
        st = obs.with_input(obs.step(st, t, q), a)
        p1e.append(np.abs(q - st.p1).max())
        p2e.append(np.abs(v0 + a * t - st.p2).max())
    p1e, p2e = np.array(p1e), np.array(p2e)
    k_in = np.nonzero(p1e > 0.0)[0][-1] + 1
    assert p2e[0] > 1e-3 and k_in < 1500
    assert p1e[k_in:].max() == 0.0
    assert p2e[k_in + 1:].max() < 1e-9


def test_implicit_observer_is_stable_at_gains_the_explicit_one_cannot_take() -> None:
    """L3 = 1e5 at 1 kHz: RK4 of (43) diverges or chatters, the implicit step stays exact."""
    a = np.array([3.0, -5.0])
    out = {}
    for disc in ("explicit", "implicit"):
        cfg = ObserverConfig("sliding_mode", l1=(2000.0, 2000.0), l3=(1e5, 1e5), beta1=0.7,
                             discretization=disc, substeps=10)
        obs = VelocityObserver(cfg)
        st = obs.with_input(obs.init(0.0, np.zeros(2)), a)
        errs = []
        for k in range(1, 1001):
            t = k * 1e-3
            st = obs.with_input(obs.step(st, t, 0.5 * a * t * t), a)
            errs.append(np.abs(a * t - st.p2).max())
        out[disc] = np.nanmax(np.array(errs)[500:]) if np.all(np.isfinite(errs)) else np.inf
    assert out["implicit"] < 1e-9
    assert out["explicit"] > 1.0


@pytest.mark.parametrize("kwargs, name", [
    (dict(kind="sliding_mode", discretization="implicit", boundary_layer=0.01), "boundary_layer"),
    (dict(kind="finite_time", discretization="backward"), "discretization"),
])
def test_bad_discretization_parameters_are_named(kwargs: dict, name: str) -> None:
    with pytest.raises(FtcParameterError) as exc:
        ObserverConfig(**kwargs)
    assert exc.value.name == name
