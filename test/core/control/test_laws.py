"""Controllers (17)/(21), (22)/(42) and FIDC (50): against the equations and Theorem 3.1."""
from __future__ import annotations

import numpy as np
import pytest

from ftc_control.core.control.laws import Controller, ControllerConfig
from ftc_control.core.dynamics.model import TwoLinkArm
from ftc_control.core.simulation.scenario import load_scenario, scenario_path
from ftc_control.core.simulation.closed_loop import simulate
from ftc_control.errors import FtcParameterError


def _sig(x: np.ndarray, a: float) -> np.ndarray:
    return np.abs(x) ** a * np.sign(x)


def reference_oftc_accel(x1, x2, ad, k1, k2, k3, alpha, lam, delta, bl):  # noqa: ANN001, ANN201
    """(26) with (16), (15), (21), (48) written out again, plainly, for comparison."""
    u = np.empty_like(x1)
    for i in range(x1.size):
        phi = -k1[i] * _sig(x1[i], alpha)
        z = x2[i] - phi
        if x2[i] == 0:
            phidot = 0.0
        elif abs(x1[i]) >= lam:
            phidot = -k1[i] * alpha * abs(x1[i]) ** (alpha - 1) * x2[i]
        else:
            phidot = -k1[i] * alpha * abs(delta) ** (alpha - 1) * x2[i]
        s = np.sign(z) if bl <= 0 else np.clip(z / bl, -1, 1)
        u[i] = ad[i] - x1[i] - k2[i] * _sig(z, alpha) + phidot - k3[i] * s
    return u


@pytest.mark.parametrize("switching", ["sgn", "sat"])
def test_oftc_law_matches_equations(switching: str) -> None:
    cfg = ControllerConfig("oftc", k1=(50.0, 40.0), k2=(30.0, 50.0), k3=(20.0, 10.0),
                           switching=switching, boundary_layer=0.05, max_effort=(1e9, 1e9))
    model = TwoLinkArm.paper_estimated()
    ctl = Controller(cfg, model)
    rng = np.random.default_rng(5)
    for _ in range(300):
        q, v, qd, vd, ad = rng.normal(size=(5, 2)) * [[0.3], [3], [0.3], [3], [30]]
        if rng.random() < 0.2:
            q = qd + rng.normal(size=2) * 1e-3   # inside the threshold λ of (21)
        tau, u = ctl.compute(q, v, qd, vd, ad)
        u_ref = reference_oftc_accel(q - qd, v - vd, ad, np.array(cfg.k1), np.array(cfg.k2),
                                     np.array(cfg.k3), 0.8, 0.01, 0.01,
                                     0.05 if switching == "sat" else 0.0)
        np.testing.assert_allclose(u, u_ref, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(tau, model.mass(q) @ u + model.bias(q, v), rtol=1e-12,
                                   atol=1e-12)


def test_ftc_state_law_has_no_switching_and_fidc_matches_50() -> None:
    model = TwoLinkArm.paper_actual()
    q, v, qd, vd, ad = np.array([[0.3, -0.2], [1.0, 2.0], [0.1, 0.1], [0.5, -1.0], [3.0, 4.0]])
    ftc = Controller(ControllerConfig("ftc_state"), model)
    u_ref = reference_oftc_accel(q - qd, v - vd, ad, [50, 50], [50, 50], [0, 0], 0.8, 0.01,
                                 0.01, 0.0)
    np.testing.assert_allclose(ftc.accel(q, v, qd, vd, ad), u_ref, rtol=1e-12)
    fidc = Controller(ControllerConfig("fidc", max_effort=(1e9, 1e9)), model)
    e, ed = q - qd, v - vd
    u50 = ad - 1000 * _sig(e, 0.7) - 500 * _sig(ed, 2 * 0.7 / 1.7)
    tau, u = fidc.compute(q, v, qd, vd, ad)
    np.testing.assert_allclose(u, u50, rtol=1e-12)
    np.testing.assert_allclose(tau, model.mass(q) @ u50 + model.bias(q, v), rtol=1e-12)


def test_torque_is_clipped_to_max_effort() -> None:
    arm = TwoLinkArm.paper_actual()
    ctl = Controller(ControllerConfig("fidc", max_effort=(2.0, 0.5)), arm)
    rng = np.random.default_rng(7)
    clipped = 0
    for _ in range(100):
        q, v = rng.normal(size=(2, 2))
        zero = np.zeros(2)
        tau, u = ctl.compute(q, v, zero, zero, zero)
        raw = arm.inverse(q, v, u)
        np.testing.assert_allclose(tau, np.clip(raw, [-2.0, -0.5], [2.0, 0.5]), rtol=1e-12)
        clipped += int(np.any(np.abs(raw) > [2.0, 0.5]))
    assert clipped > 50


def test_theorem_3_1_settles_before_the_lemma_1_bound() -> None:
    """(17) with the exact model and measured velocity: V of (19) obeys V̇ <= -k̃ V^μ (20).

    Lemma 1 gives T <= V0^(1-μ) / (k̃ (1-μ)) (5). The discrete controller (1 kHz, ZOH) and the
    threshold of (21) leave a small residual, so the test asks for |e| < 1e-3 rad from T on,
    and for V(t) to stay under the comparison solution of Lemma 1 while V is not tiny.
    """
    sc = load_scenario(scenario_path("ftc_state"))
    r = simulate(sc, 1.0)
    p = sc.params["ftc_controller"]
    k1, k2, alpha = np.array(p["k1"]), np.array(p["k2"]), p["alpha"]
    mu = (1 + alpha) / 2
    k_tilde = 2 ** mu * min(k1.min(), k2.min())
    x1 = r.q - r.qd
    z = (r.v - r.vd) + k1 * _sig(x1, alpha)        # z = x2 - φ(x1), (15)-(16)
    V = 0.5 * (x1 ** 2).sum(1) + 0.5 * (z ** 2).sum(1)
    T = V[0] ** (1 - mu) / (k_tilde * (1 - mu))
    assert 0.05 < T < r.t[-1] / 2
    after = r.t >= T
    assert np.abs(x1[after]).max() < 1e-3
    bound = np.maximum(V[0] ** (1 - mu) - k_tilde * (1 - mu) * r.t, 0.0) ** (1 / (1 - mu))
    big = bound > 1e-2
    assert big.sum() > 50
    assert np.all(V[big] <= bound[big] * (1 + 1e-9))


@pytest.mark.parametrize("kwargs, culprit", [
    (dict(law="pid"), "law"),
    (dict(law="oftc", alpha=1.0), "alpha"),
    (dict(law="oftc", alpha=0.0), "alpha"),
    (dict(law="oftc", alpha=float("nan")), "alpha"),
    (dict(law="oftc", k1=(50.0, -1.0)), "k1"),
    (dict(law="oftc", k2=(0.0, 50.0)), "k2"),
    (dict(law="oftc", k3=(-20.0, 20.0)), "k3"),
    (dict(law="oftc", k1=(50.0, 50.0, 50.0)), "k1"),
    (dict(law="oftc", k2=(50.0, float("inf"))), "k2"),
    (dict(law="oftc", lam=0.0), "lam"),
    (dict(law="oftc", switching="tanh"), "switching"),
    (dict(law="oftc", boundary_layer=-0.1), "boundary_layer"),
    (dict(law="fidc", alpha1=1.7), "alpha1"),
    (dict(law="fidc", kp=(1000.0,)), "kp"),
    (dict(law="fidc", max_effort=(0.0, 1.0)), "max_effort"),
])
def test_bad_controller_parameters_are_named(kwargs: dict, culprit: str) -> None:
    with pytest.raises(FtcParameterError) as info:
        ControllerConfig(**kwargs)
    assert info.value.name == culprit
