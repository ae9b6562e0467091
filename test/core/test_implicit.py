"""The implicit law (switching: implicit) and its scalar inclusion, against their definitions.

The discrete-time claims of docs/implicit.md are checked on plants whose step is written out
here: a unit-mass arm of three joints (no model error) that moves exactly as the law's plan
assumes (velocity by ``h U``, position by ``h`` times the new velocity), so that the sliding
variable the law computes is the one the plant has at the next sample.
"""
from __future__ import annotations

import numpy as np
import pytest

from ftc_control.core.control.laws import Controller, ControllerConfig, ftc_accel_implicit
from ftc_control.core.implicit import sig_sgn_inclusion
from ftc_control.core.simulation.scenario import load_scenario, scenario_path
from ftc_control.core.simulation.closed_loop import simulate
from ftc_control.errors import FtcParameterError

K1, K2, ALPHA = 5.0, 5.0, 0.8


class UnitArm:
    """n decoupled unit masses, no bias: τ = q̈ (a RobotModel)."""

    def __init__(self, n: int) -> None:
        self.n_joints = n

    def mass(self, q: np.ndarray) -> np.ndarray:
        return np.eye(self.n_joints)

    def bias(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        return np.zeros(self.n_joints)

    def forward(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        return np.asarray(tau, dtype=float)

    def inverse(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        return np.asarray(a, dtype=float)


def _controller(n: int, h: float, *, k3: float = 20.0, beta: float = 0.0,
                ratio: float = 1.0) -> Controller:
    cfg = ControllerConfig("oftc", n_joints=n, k1=[K1] * n, k2=[K2] * n, k3=[k3] * n,
                           alpha=ALPHA, switching="implicit", inertia_ratio=ratio,
                           disturbance_filter=beta, period=h, kp=[1.0] * n, kd=[1.0] * n,
                           max_effort=[1e9] * n)
    return Controller(cfg, UnitArm(n))


def _sliding(x1: np.ndarray, x2: np.ndarray) -> np.ndarray:
    return x2 + K1 * np.abs(x1) ** ALPHA * np.sign(x1)


def _run(h: float, duration: float, *, beta: float = 0.0, disturbance=None, k3: float = 20.0,
         seed: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Closed loop on the plan's own discrete model; returns z and τ per sample."""
    n = 3
    ctl = _controller(n, h, k3=k3, beta=beta)
    rng = np.random.default_rng(seed)
    x1, x2 = rng.uniform(-0.5, 0.5, n), rng.uniform(-1.0, 1.0, n)
    zero = np.zeros(n)
    state = None
    zs, taus = [], []
    for k in range(int(round(duration / h))):
        d = np.zeros(n) if disturbance is None else disturbance(k * h)
        tau, u, state = ctl.step(state, x1, x2, zero, zero, zero, h)
        x2 = x2 + h * (u + d)
        x1 = x1 + h * x2
        zs.append(_sliding(x1, x2))
        taus.append(tau)
    return np.array(zs), np.array(taus)


@pytest.mark.parametrize("seed", range(200))
def test_inclusion_solution_satisfies_its_definition(seed: int) -> None:
    rng = np.random.default_rng(seed)
    w = rng.normal() * 10.0 ** rng.uniform(-6, 2)
    lin, c, b = (10.0 ** rng.uniform(-4, 2) * (rng.random() < 0.8) for _ in range(3))
    e = rng.uniform(0.05, 0.95)
    sigma, power, sel = sig_sgn_inclusion(w, lin, c, e, b, np.empty(1), np.empty(1))
    assert abs(sel) <= 1.0
    if sigma != 0.0:
        assert sel == np.sign(sigma) == np.sign(w)
        assert power == pytest.approx(np.sign(sigma) * abs(sigma) ** e, rel=1e-12)
    else:
        assert abs(w) <= b
    lhs = (1.0 + lin) * sigma + c * np.sign(sigma) * abs(sigma) ** e + b * sel
    assert lhs == pytest.approx(w, rel=1e-10, abs=1e-14 * max(1.0, abs(w)))


def test_inclusion_solution_is_monotone_and_continuous_in_w() -> None:
    ws = np.linspace(-3.0, 3.0, 20001)
    sig = np.array([sig_sgn_inclusion(w, 0.3, 2.0, 0.6, 0.5, np.empty(1), np.empty(1))[0]
                    for w in ws])
    assert np.all(np.diff(sig) >= 0.0)
    assert np.all(sig[np.abs(ws) <= 0.5] == 0.0)
    assert np.max(np.abs(np.diff(sig))) < 1e-3     # no jump: the plan cannot chatter


def test_sliding_variable_reaches_zero_in_finite_steps_and_stays() -> None:
    """No disturbance: z is 0 (to rounding) from a finite sample on, on every joint; the torque
    then changes smoothly (no sign flipping of its increments)."""
    h = 1e-3
    zs, taus = _run(h, 3.0)
    off = np.nonzero(np.any(np.abs(zs) > 1e-12, axis=1))[0]
    assert np.abs(zs[0]).max() > 0.5
    k_in = off[-1] + 1
    assert k_in < 200, f"z reached 0 only at sample {k_in}"
    assert np.abs(zs[k_in:]).max() < 1e-12
    # after z = 0 the error slides to 0 along ė = -K1 Sig(e)^α: the torque's increments keep
    # their sign for long stretches instead of alternating (chattering would flip every
    # sample); increments below 1e-9 N·m are rounding and not counted
    dtau = np.diff(taus[k_in:], axis=0)
    dtau[np.abs(dtau) < 1e-9] = 0.0
    flips = np.sum(np.sign(dtau[1:]) * np.sign(dtau[:-1]) < 0, axis=0)
    assert np.all(flips < 5), flips


def test_explicit_sgn_chatters_on_the_same_plant() -> None:
    """The reference point: (22) with the explicit sgn never lands on z = 0 and flips the
    torque's increments about every sample."""
    h = 1e-3
    n = 3
    cfg = ControllerConfig("oftc", n_joints=n, k1=[K1] * n, k2=[K2] * n, k3=[20.0] * n,
                           alpha=ALPHA, switching="sgn", kp=[1.0] * n, kd=[1.0] * n,
                           max_effort=[1e9] * n)
    ctl = Controller(cfg, UnitArm(n))
    rng = np.random.default_rng(1)
    x1, x2 = rng.uniform(-0.5, 0.5, n), rng.uniform(-1.0, 1.0, n)
    zero = np.zeros(n)
    taus, zs = [], []
    for _ in range(3000):
        tau, u = ctl.compute(x1, x2, zero, zero, zero)
        x2 = x2 + h * u
        x1 = x1 + h * x2
        taus.append(tau)
        zs.append(_sliding(x1, x2))
    zs, dtau = np.array(zs), np.diff(np.array(taus)[2000:], axis=0)
    assert np.abs(zs[2000:]).min() > 1e-9
    flips = np.sum(np.sign(dtau[1:]) * np.sign(dtau[:-1]) < 0, axis=0)
    assert np.all(flips > 300), flips


@pytest.mark.parametrize("beta, slope", [(0.0, 1.0), (1.0, 2.0)])
def test_error_under_a_disturbance_inside_the_bound_is_o_h_or_o_h2(beta: float,
                                                                  slope: float) -> None:
    """|d| = 3 < K3 = 20: the sliding variable's steady error falls with h (slope 1) and, with
    the one-step disturbance estimate, with h² (slope 2), over 1, 2 and 4 kHz."""
    def dist(t: float) -> np.ndarray:
        return 3.0 * np.sin(2.0 * np.pi * t + np.array([0.0, 1.0, 2.0]))

    hs = np.array([1e-3, 5e-4, 2.5e-4])
    errs = []
    for h in hs:
        zs, _ = _run(h, 4.0, beta=beta, disturbance=dist)
        errs.append(np.abs(zs[int(round(2.0 / h)):]).max())
    fit = np.polyfit(np.log(hs), np.log(errs), 1)[0]
    assert fit == pytest.approx(slope, abs=0.1), (errs, fit)


def test_law_tends_to_22_as_the_step_shrinks() -> None:
    """For h = H -> 0 the command tends to (26) written out, q̈_d - x1 - K2 Sig(z)^α + φ̇ -
    K3 sgn(z) (away from z = 0), at first order in h."""
    rng = np.random.default_rng(3)
    n = 4
    for _ in range(50):
        x1, x2, ad = rng.normal(size=(3, n)) * [[0.3], [2.0], [10.0]]
        k1, k2, k3 = rng.uniform(1, 50, (3, n))
        z = x2 + k1 * np.abs(x1) ** ALPHA * np.sign(x1)
        phidot = -k1 * ALPHA * np.abs(x1) ** (ALPHA - 1) * x2
        u22 = ad - x1 - k2 * np.abs(z) ** ALPHA * np.sign(z) + phidot - k3 * np.sign(z)
        errs = []
        for h in (1e-4, 1e-5, 1e-6):
            u, _ = ftc_accel_implicit(x1, x2, ad, k1, k2, k3, ALPHA, h, h, np.zeros(n))
            errs.append(np.abs(u - u22).max() / max(1.0, np.abs(u22).max()))
        assert errs[2] < 1e-3 and errs[2] < 0.2 * errs[0], errs


def test_horizon_scales_the_feedback_not_the_feedforward() -> None:
    x1, x2, ad = np.array([0.0]), np.array([0.0]), np.array([7.0])
    one, k3 = np.ones(1), np.array([100.0])
    u, y = ftc_accel_implicit(x1, x2, ad, one, one, k3, ALPHA, 1e-3, 2e-2, np.zeros(1))
    assert u[0] == 7.0 and y[0] == 0.0
    x2 = np.array([0.01])
    u1, _ = ftc_accel_implicit(x1, x2, ad, one, one, k3, ALPHA, 1e-3, 1e-3, np.zeros(1))
    u20, _ = ftc_accel_implicit(x1, x2, ad, one, one, k3, ALPHA, 1e-3, 2e-2, np.zeros(1))
    # inside the set (|z| <= H K3) with x1 = 0 the plan is x2⁺ = 0: dead-beat, -x2/H
    assert u1[0] - 7.0 == pytest.approx(-0.01 / 1e-3, rel=1e-12)
    assert u20[0] - 7.0 == pytest.approx(-0.01 / 2e-2, rel=1e-12)


def test_step_keeps_state_only_with_the_estimate() -> None:
    n = 2
    q = np.array([0.1, -0.2])
    args = (q, np.array([0.5, 0.1]), np.zeros(n), np.zeros(n), np.zeros(n))
    ctl = _controller(n, 1e-3)
    tau, u, st = ctl.step(None, *args)
    assert st is None
    np.testing.assert_array_equal(tau, ctl.compute(*args)[0])
    est = _controller(n, 1e-3, beta=0.5)
    tau0, _, st = est.step(None, *args)
    np.testing.assert_array_equal(tau0, tau)             # no estimate at the first sample
    assert st is not None and np.all(st.dh == 0.0)
    _, _, st2 = est.step(st, *args)                     # nothing moved: the raw estimate is
    np.testing.assert_allclose(st2.dh, 0.5 * (-st.y))   # minus the change the plan expected


@pytest.mark.parametrize("kwargs, name", [
    (dict(switching="implicit", inertia_ratio=0.0), "inertia_ratio"),
    (dict(switching="implicit", inertia_ratio=float("nan")), "inertia_ratio"),
    (dict(switching="implicit", disturbance_filter=1.5), "disturbance_filter"),
    (dict(switching="implicit", disturbance_filter=-0.1), "disturbance_filter"),
    (dict(switching="implicit", period=0.0), "period"),
    (dict(switching="backward"), "switching"),
])
def test_bad_implicit_parameters_are_named(kwargs: dict, name: str) -> None:
    with pytest.raises(FtcParameterError) as exc:
        ControllerConfig("oftc", **kwargs)
    assert exc.value.name == name


def test_scenario_rows_reach_the_controller_and_the_observer() -> None:
    sc = load_scenario(scenario_path("oftc1_implicit"))
    from ftc_control.core.simulation.scenario import build_node_objects
    cfg = build_node_objects("ftc_controller", sc.params["ftc_controller"])["controller"]
    assert cfg.implicit and cfg.period == pytest.approx(1e-3)
    assert cfg.inertia_ratio == sc.params["ftc_controller"]["implicit.inertia_ratio"]
    obs = build_node_objects("velocity_observer", sc.params["velocity_observer"])["observer"]
    assert obs.discretization == "implicit"
    assert simulate(sc, 0.05).q.shape == (51, 2)
