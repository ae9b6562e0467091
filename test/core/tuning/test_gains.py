"""ftc tune's rules: the sampled loop against closed forms, the uncertainty bound against random
plants, the conditions of a design, and the shipped tuned files against a fresh run."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from ftc_control.cli.main import main
from ftc_control.core.tuning import gains as T
from ftc_control.core.dynamics.model import TwoLinkArm
from ftc_control.core.control.reference import SineReference
from ftc_control.core.simulation.scenario import load_scenario, parse_scenario, scenario_path
from ftc_control.errors import FtcParameterError


def _max_root(coeffs: list[float]) -> float:
    return float(np.max(np.abs(np.roots(coeffs))))


@pytest.mark.parametrize("rho", [0.05, 0.3, 0.7, 1.0, 1.5, 1.9, 2.3])
def test_loop_radius_matches_the_characteristic_polynomials(rho: float) -> None:
    # measured velocity, no delay: x+ = (1 - ρ) x
    assert T.velocity_loop_radius(rho, 0, half_step=False) == pytest.approx(abs(1 - rho))
    # measured velocity, one period late: x+ = x - ρ x_{k-1}
    assert T.velocity_loop_radius(rho, 1, half_step=False) == pytest.approx(
        _max_root([1.0, -1.0, rho]), rel=1e-9)
    # velocity from positions, (x_k + x_{k-1})/2: x+ = x - ρ (x + x_{k-1})/2
    assert T.velocity_loop_radius(rho, 0) == pytest.approx(
        _max_root([1.0, -(1.0 - rho / 2), rho / 2]), rel=1e-9)
    # ... and one period late: x+ = x - ρ (x_{k-1} + x_{k-2})/2
    assert T.velocity_loop_radius(rho, 1) == pytest.approx(
        _max_root([1.0, -1.0, rho / 2, rho / 2]), rel=1e-9)


def test_largest_rho_against_closed_forms() -> None:
    assert T.largest_rho(0, 0.5, half_step=False) == pytest.approx(1.5, abs=1e-6)
    # one period late: complex roots of μ² - μ + ρ have |μ| = sqrt(ρ)
    assert T.largest_rho(1, 0.9, half_step=False) == pytest.approx(0.81, abs=1e-6)
    assert T.largest_rho(1, 0.95) < T.largest_rho(0, 0.95)


def test_estimate_keeps_a_constant_disturbance_out() -> None:
    """With β > 0 the loop has integral action: the fixed point under a constant disturbance
    has no velocity error (the map's response to it at frequency 0)."""
    a = T.loop_matrix(0.3, 1, beta=0.05)
    b = np.zeros(a.shape[0])
    b[0] = 1e-3                      # x moves by h d per period
    x = np.linalg.solve(np.eye(a.shape[0]) - a, b)
    assert abs(x[0]) < 1e-12
    assert T.velocity_loop_radius(0.3, 1, beta=0.05) < 1.0


def test_ratio_range_of_a_scaled_model_is_the_scale() -> None:
    nominal = TwoLinkArm.paper_estimated()
    plant = TwoLinkArm([2.5 * p for p in nominal.inertia], nominal.viscous_friction,
                       nominal.coulomb_friction)
    q = np.random.default_rng(0).uniform(-3, 3, (50, 2))
    lo, hi = T.ratio_range(plant, nominal, q)
    assert lo == pytest.approx(0.4, rel=1e-9) and hi == pytest.approx(0.4, rel=1e-9)


def test_uncertainty_bound_holds_for_random_plants_and_is_nearly_attained() -> None:
    """w = (I - M0^-1 M) q̈_d + M0^-1 τ_err for plants with eig(M^-1 M0) in the range and
    |τ_err| <= T: never above the bound; the extreme plants come close to it."""
    nominal = TwoLinkArm.paper_estimated()
    ref = SineReference([1.0, 1.0], 1.0)
    bounds = T.Bounds(np.array([1.0, 0.3]), (0.7, 15.0), 1000.0, 1)
    parts, total = T.uncertainty_bound(nominal, ref, bounds)
    rng = np.random.default_rng(1)
    worst = np.zeros(2)
    for t in np.linspace(0, 1, 60, endpoint=False):
        qd, _vd, ad = ref(t)
        m0 = nominal.mass(qd)
        ev, vec = np.linalg.eigh(m0)
        half = vec @ np.diag(np.sqrt(ev)) @ vec.T
        for _ in range(60):
            rot = np.linalg.qr(rng.normal(size=(2, 2)))[0]
            s_eig = rng.choice([1 / 15.0, 1 / 0.7], 2) if rng.random() < 0.5 else \
                rng.uniform(1 / 15.0, 1 / 0.7, 2)
            m = half @ rot @ np.diag(s_eig) @ rot.T @ half
            gam = np.linalg.eigvals(np.linalg.solve(m, m0)).real
            assert gam.min() >= 0.7 - 1e-9 and gam.max() <= 15.0 + 1e-9
            tau = rng.uniform(-1, 1, 2) * bounds.torque
            w = (np.eye(2) - np.linalg.solve(m0, m)) @ ad + np.linalg.solve(m0, tau)
            assert np.all(np.abs(w) <= total * (1 + 1e-9))
            w_inertia = (np.eye(2) - np.linalg.solve(m0, m)) @ ad
            worst = np.maximum(worst, np.abs(w_inertia))
    assert np.all(worst >= 0.7 * parts[0]), (worst, parts[0])


@pytest.fixture(scope="module")
def design2() -> tuple[T.Design, T.Bounds]:
    sc = load_scenario(scenario_path("oftc2"))
    bounds = T.bounds_from_scenario(sc)
    return T.tune(sc, bounds), bounds


def test_design_satisfies_its_conditions(design2: tuple[T.Design, T.Bounds]) -> None:
    design, bounds = design2
    assert design.ok
    names = {c.name for c in design.conditions}
    assert {"Remark 4", "Remark 6: L3", "Remark 6: L1", "discrete: horizon"} <= names
    d = design.derived["d"]
    np.testing.assert_allclose(design.controller["k3"], T.Options().k3_margin * d)
    rho_min, rho_max = design.derived["rho"]
    assert rho_max == pytest.approx(design.derived["rho_star"])
    assert design.controller["implicit.inertia_ratio"] == pytest.approx(
        bounds.inertia_ratio[1] / design.derived["rho_star"])
    assert T.velocity_loop_radius(rho_max, bounds.delay) <= T.Options().radius_max + 1e-6
    l3, fplus = np.array(design.observer["l3"]), design.derived["fplus"]
    assert np.all(l3 > fplus + design.derived["fplus_delay"])
    np.testing.assert_allclose(design.derived["d_inertia"] + design.derived["d_torque"] >= d,
                               True)


def test_no_delay_allows_a_shorter_horizon() -> None:
    sc = load_scenario(scenario_path("oftc2"))
    d0 = T.tune(sc, T.bounds_from_scenario(sc, delay=0))
    d1 = T.tune(sc, T.bounds_from_scenario(sc, delay=1))
    assert d0.controller["implicit.inertia_ratio"] < 0.6 * d1.controller["implicit.inertia_ratio"]
    assert np.all(np.array(d0.observer["l3"]) < np.array(d1.observer["l3"]))


@pytest.mark.parametrize("kwargs, name", [
    (dict(torque=[-1.0, 0.0]), "torque bound"),
    (dict(torque=[np.nan, 0.0]), "torque bound"),
    (dict(inertia_ratio=(2.0, 1.0)), "inertia ratio"),
    (dict(inertia_ratio=(0.0, 1.0)), "inertia ratio"),
    (dict(rate_hz=0.0), "rate"),
    (dict(delay=-1), "delay"),
    (dict(delay=1.5), "delay"),
])
def test_bad_bounds_are_named(kwargs: dict, name: str) -> None:
    args = dict(torque=[1.0, 1.0], inertia_ratio=(0.5, 2.0), rate_hz=1000.0, delay=1)
    args.update(kwargs)
    with pytest.raises(FtcParameterError) as exc:
        T.Bounds(np.asarray(args["torque"], float), args["inertia_ratio"], args["rate_hz"],
                 args["delay"])
    assert exc.value.name == name


@pytest.mark.parametrize("kwargs, name", [
    (dict(k3_margin=1.0), "k3_margin"), (dict(radius_max=1.2), "radius_max"),
    (dict(damping=0.0), "damping"), (dict(accuracy=-1e-3), "accuracy"),
])
def test_bad_options_are_named(kwargs: dict, name: str) -> None:
    with pytest.raises(FtcParameterError) as exc:
        T.Options(**kwargs)
    assert exc.value.name == name


def test_torque_bound_must_have_one_value_per_joint() -> None:
    sc = load_scenario(scenario_path("oftc1"))
    with pytest.raises(FtcParameterError, match="one value per joint"):
        T.bounds_from_scenario(sc, torque=[1.0, 2.0, 3.0])


@pytest.mark.parametrize("name", ["oftc1", "oftc2"])
def test_shipped_tuned_files_are_what_ftc_tune_writes(name: str, tmp_path: Path,
                                                      capsys: pytest.CaptureFixture) -> None:
    shipped = scenario_path(f"{name}_implicit")
    out = tmp_path / "tuned.yaml"
    assert main(["tune", "--params", str(scenario_path(name)), "--output", str(out),
                 "--name", f"{name}_implicit"]) == 0
    printed = capsys.readouterr().out
    assert "Remark 4" in printed and "margin" in printed and "holds" in printed
    assert yaml.safe_load(out.read_text()) == yaml.safe_load(shipped.read_text())
    parse_scenario(yaml.safe_load(out.read_text()), out)


def test_cli_refuses_to_overwrite(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "t.yaml"
    out.write_text("keep")
    assert main(["tune", "--params", str(scenario_path("oftc2")), "--output", str(out)]) == 2
    assert "exists already" in capsys.readouterr().err
    assert out.read_text() == "keep"


def test_cli_bounds_and_rate_reach_the_file(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "t.yaml"
    argv = ["tune", "--params", str(scenario_path("oftc2")), "--output", str(out),
            "--inertia-ratio", "0.5", "8", "--torque", "2", "--rate", "2000", "--delay", "0"]
    assert main(argv + ["--no-verify"]) == 0
    printed = capsys.readouterr().out
    assert "[0.5, 8]" in printed and "[2, 2] N·m" in printed and "2000 Hz" in printed
    sc = load_scenario(out)
    assert sc.params["ftc_controller"]["rate_hz"] == 2000.0
    assert sc.name == "oftc2_tuned"
    assert sc.params["ftc_controller"]["switching"] == "implicit"
    assert sc.params["velocity_observer"]["discretization"] == "implicit"
    # those bounds do not cover the plant (its inertia ratio reaches 16.7, not 8): on the
    # scenario's own plant the design tracks joint 2 worse than the paper's file, which the
    # check in simulation reports (and ftc tune exits with 1)
    capsys.readouterr()
    assert main(argv + ["--force"]) == 1
    printed = capsys.readouterr().out
    assert "simulated: delay 0" in printed and "FAILS" in printed


def test_simulation_catches_an_estimate_the_linear_check_passes() -> None:
    """The linear loop model prefers β = 0.02 to the rule's value; the scenario's own plant
    with one period of delay does not stand it (it tracks worse than the paper's explicit
    file): the check backs β off until it does, and the rule's own β passes unchanged."""
    path = scenario_path("oftc1")
    doc = yaml.safe_load(path.read_text())
    sc = load_scenario(path)
    bounds = T.bounds_from_scenario(sc)
    design = T.tune(sc, bounds)
    beta_rule = design.controller["implicit.disturbance_filter"]
    rho_min, rho_max = design.derived["rho"]
    rhos = np.geomspace(rho_min, rho_max, 25)
    # the linear model rates the larger β better (smaller worst radius)
    assert T._worst_radius(rhos, 1, True, 0.02) < T._worst_radius(rhos, 1, True, beta_rule) < 1
    checked = T.check_in_simulation(doc, design, bounds, path=str(path))
    assert checked.controller["implicit.disturbance_filter"] == beta_rule
    assert [c.name for c in checked.conditions[-2:]] == ["simulated: delay 0",
                                                          "simulated: delay 1"]
    assert all(c.holds for c in checked.conditions[-2:])
    assert not any(c.name.startswith("simulated") for c in design.conditions)   # a copy
    greedy = T.Design({**design.controller, "implicit.disturbance_filter": 0.02},
                      dict(design.observer), list(design.conditions), [], dict(design.derived))
    late = T._rms_after(T.tuned_document(doc, greedy), str(path), 1, 3.0, 1.0)
    given = T._rms_after(doc, str(path), 1, 3.0, 1.0)
    assert not np.all(late <= given)          # at 0.02 the delayed loop is worse than (22)'s
    backed = T.check_in_simulation(doc, greedy, bounds, path=str(path))
    beta = backed.controller["implicit.disturbance_filter"]
    assert beta < 0.02 and all(c.holds for c in backed.conditions[-2:])
    assert any("lowered β" in n for n in backed.notes)


def test_state_feedback_keeps_velocity_feedback_with_an_exact_model() -> None:
    """(17) with the exact model: d = 0, so κ d alone would leave K2 = 0 (no feedback of z);
    the file's K2 stays, and the tuned file tracks no worse than the file in simulation."""
    path = scenario_path("ftc_state")
    doc = yaml.safe_load(path.read_text())
    sc = load_scenario(path)
    bounds = T.bounds_from_scenario(sc)
    design = T.tune(sc, bounds)
    assert np.all(design.derived["d"] < 1e-9)
    np.testing.assert_array_equal(design.controller["k2"], sc.params["ftc_controller"]["k2"])
    checked = T.check_in_simulation(doc, design, bounds, path=str(path))
    assert checked.ok, [(c.name, c.lhs, c.rhs) for c in checked.conditions if not c.holds]


def test_simulation_check_leaves_fidc_alone() -> None:
    path = scenario_path("fidc")
    sc = load_scenario(path)
    bounds = T.bounds_from_scenario(sc)
    checked = T.check_in_simulation(yaml.safe_load(path.read_text()), T.tune(sc, bounds),
                                    bounds)
    assert not any(c.name.startswith("simulated") for c in checked.conditions)
    assert any("no check in simulation" in n for n in checked.notes)


@pytest.mark.parametrize("kwargs", [dict(duration=1.0, transient=1.0), dict(duration=np.inf),
                                    dict(duration=2.0, transient=-0.5)])
def test_bad_simulation_check_options_are_named(design2: tuple[T.Design, T.Bounds],
                                                kwargs: dict) -> None:
    design, bounds = design2
    doc = yaml.safe_load(scenario_path("oftc2").read_text())
    with pytest.raises(FtcParameterError, match="verify duration"):
        T.check_in_simulation(doc, design, bounds, **kwargs)


def test_tolerated_range_is_where_the_conditions_hold(design2: tuple[T.Design, T.Bounds]
                                                      ) -> None:
    """The range a design claims to tolerate contains the range it was designed for; at its
    upper edge the sampled loop's radius crosses 1, at its lower edge Remark 4's k3 = d."""
    design, bounds = design2
    g_lo, g_hi = design.derived["tolerated"]
    lo, hi = bounds.inertia_ratio
    assert g_lo <= lo and hi <= g_hi
    gh, beta = design.derived["gamma_hat"], design.derived["beta"]

    def radius(g: float) -> float:
        return max(T.velocity_loop_radius(g / gh, d, beta=beta) for d in range(bounds.delay + 1))

    assert radius(0.99 * g_hi) < 1.0 <= radius(1.03 * g_hi)
    # d's inertia part at g_lo's c equals k3 - d_torque on the tightest joint
    c_design = max(abs(1 - 1 / lo), abs(1 - 1 / hi))
    c = 1.0 / g_lo - 1.0
    k3 = np.asarray(design.controller["k3"])
    d_at = c / c_design * design.derived["d_inertia"] + design.derived["d_torque"]
    assert np.min(k3 - d_at) == pytest.approx(0.0, abs=1e-9 * float(np.max(k3)))


def test_tolerance_of_a_file(capsys: pytest.CaptureFixture) -> None:
    """ftc tune --tolerance: a file tuned for the URDF as it is tolerates no rotor inertia by
    the conditions; the file tuned with --armature 0 0.3 tolerates that range."""
    assert main(["tune", "--params", str(scenario_path("panda_trajectory")),
                 "--tolerance"]) == 0
    out = capsys.readouterr().out
    assert "no plant rotor inertia keeps" in out
    assert main(["tune", "--params", str(scenario_path("panda_mujoco")), "--tolerance"]) == 0
    out = capsys.readouterr().out
    a_lo, a_hi = (float(x) for x in out.split("from ")[1].split(" kg")[0].split(" to "))
    assert a_lo == 0.0 and a_hi >= 0.3
