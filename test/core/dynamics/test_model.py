"""The two-link arm of eq. (49): M(q) > 0, energy, passivity, and an independent integrator."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from ftc_control.core.dynamics.model import TwoLinkArm, two_link_rk4
from ftc_control.errors import FtcParameterError

ARMS = [TwoLinkArm.paper_actual(), TwoLinkArm.paper_estimated()]


@pytest.mark.parametrize("arm", ARMS, ids=["actual", "estimated"])
def test_mass_matrix_symmetric_positive_definite(arm: TwoLinkArm) -> None:
    rng = np.random.default_rng(1)
    for q in rng.uniform(-4 * np.pi, 4 * np.pi, size=(2000, 2)):
        m = arm.mass(q)
        assert m[0, 1] == m[1, 0]
        assert np.linalg.eigvalsh(m).min() > 0.0


@pytest.mark.parametrize("arm", ARMS, ids=["actual", "estimated"])
def test_forward_inverts_inverse_dynamics(arm: TwoLinkArm) -> None:
    rng = np.random.default_rng(2)
    for _ in range(200):
        q, v, a = rng.normal(size=(3, 2)) * [[3], [5], [50]]
        np.testing.assert_allclose(arm.forward(q, v, arm.inverse(q, v, a)), a, rtol=1e-9,
                                   atol=1e-9)


def test_coriolis_is_passive() -> None:
    """v^T (Ṁ - 2C) v = 0: the property that makes the frictionless arm conserve energy."""
    arm = TwoLinkArm.paper_actual()
    rng = np.random.default_rng(3)
    for _ in range(200):
        q, v = rng.normal(size=(2, 2)) * 2
        h = 1e-6
        mdot = (arm.mass(q + h * v) - arm.mass(q - h * v)) / (2 * h)
        lhs = v @ mdot @ v - 2.0 * v @ arm.coriolis(q, v)
        assert abs(lhs) < 1e-8 * (1 + v @ v)


def test_unforced_frictionless_plant_conserves_energy() -> None:
    arm = TwoLinkArm(TwoLinkArm.paper_actual().inertia)  # no friction
    q, v = np.array([0.2, 0.2]), np.array([3.0, -5.0])
    e0 = arm.kinetic_energy(q, v)
    zero = np.zeros(2)
    worst = 0.0
    for k in range(5000):  # 5 s at 1 kHz, 10 RK4 substeps (the default 10 kHz step)
        q, v = arm.integrate(q, v, zero, k * 1e-3, 1e-3, 10, zero, 0.0)
        worst = max(worst, abs(arm.kinetic_energy(q, v) - e0) / e0)
    assert worst < 1e-6


def test_rk4_agrees_with_solve_ivp_on_smooth_torque() -> None:
    """ZOH torque per period, viscous friction, the Section 5 disturbance: RK4 vs LSODA/DOP853."""
    arm = TwoLinkArm(TwoLinkArm.paper_actual().inertia, (0.534684, 0.001), (0.0, 0.0))
    amp, omega = np.array([0.2, 0.1]), 10.0
    q, v = np.array([0.2, 0.2]), np.zeros(2)
    y = np.concatenate([q, v])
    dt = 1e-3
    for k in range(1000):
        t0 = k * dt
        tau = np.array([0.3 * np.sin(2 * np.pi * t0), 0.05 * np.cos(3 * t0)])

        def rhs(t: float, s: np.ndarray) -> np.ndarray:
            a = arm.forward(s[:2], s[2:], tau + amp * np.sin(omega * t))
            return np.concatenate([s[2:], a])

        y = solve_ivp(rhs, (t0, t0 + dt), y, method="DOP853", rtol=1e-12, atol=1e-13).y[:, -1]
        q, v = two_link_rk4(arm.theta, q, v, tau, t0, dt, 10, amp, omega)
    np.testing.assert_allclose(q, y[:2], atol=1e-9)
    np.testing.assert_allclose(v, y[2:], atol=1e-8)
    assert np.abs(v).max() > 0.1  # the arm really moved


@pytest.mark.parametrize("kwargs, culprit", [
    (dict(inertia=(0.04, 0.0026, -0.0015)), "model.inertia"),
    (dict(inertia=(0.04, -0.0026, -0.0015, 0.008)), "model.inertia"),
    (dict(inertia=(0.001, 0.0026, 0.1, 0.008)), "model.inertia"),  # M(q) indefinite
    (dict(inertia=(0.04, 0.0026, float("nan"), 0.008)), "model.inertia"),
    (dict(inertia=(0.04, 0.0026, 0.0, 0.0), viscous_friction=(-1.0, 0.0)),
     "model.viscous_friction"),
    (dict(inertia=(0.04, 0.0026, 0.0, 0.0), coulomb_friction=(0.1,)), "model.coulomb_friction"),
    (dict(inertia=(0.04, 0.0026, 0.0, 0.0), coulomb_friction=(0.1, float("inf"))),
     "model.coulomb_friction"),
])
def test_bad_model_parameters_are_named(kwargs: dict, culprit: str) -> None:
    with pytest.raises(FtcParameterError) as info:
        TwoLinkArm(**kwargs)
    assert info.value.name == culprit
    assert culprit in str(info.value)


def test_two_link_armature_and_offset_match_the_urdf_model() -> None:
    """The two-link kernels' armature (M + diag) and torque offset (in h) against the same
    arm as a URDF through Pinocchio (its own model.armature): config/oftc1.yaml's plant and
    config/oftc1_urdf.yaml's (equal to 1e-12 without the terms), both with the same terms."""
    from ftc_control.core.simulation import scenario as S

    extra = ["plant_simulator:model.armature=[0.013, 0.004]",
             "plant_simulator:model.torque_offset=[0.3, -0.2]"]
    two = S.model_of(S.load_scenario_with(S.config_dir() / "oftc1.yaml", extra)
                     .params["plant_simulator"], "model")
    urdf = S.model_of(S.load_scenario_with(S.config_dir() / "oftc1_urdf.yaml", extra)
                      .params["plant_simulator"], "model")
    plain = S.model_of(S.load_scenario(S.config_dir() / "oftc1.yaml")
                       .params["plant_simulator"], "model")
    rng = np.random.default_rng(5)
    for _ in range(50):
        q, v, a = rng.uniform(-2, 2, 2), rng.uniform(-2, 2, 2), rng.uniform(-5, 5, 2)
        np.testing.assert_allclose(two.mass(q), urdf.mass(q), atol=1e-11)
        np.testing.assert_allclose(two.inverse(q, v, a), urdf.inverse(q, v, a), atol=1e-10)
        np.testing.assert_allclose(two.forward(q, v, a), urdf.forward(q, v, a), atol=1e-8)
        np.testing.assert_allclose(np.diag(two.mass(q) - plain.mass(q)), [0.013, 0.004],
                                   atol=1e-15)
        np.testing.assert_allclose(two.bias(q, v) - plain.bias(q, v), [0.3, -0.2], atol=1e-14)
