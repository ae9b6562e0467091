"""The compiled closed loop (core/simulation/compiled.py) against the Python loop of simulate,
its reference: every shipped scenario for 2 s, to 1e-12 and with the bags' message bytes
compared (tools/bag_digest.py); the sensor, delay and observer variants the shipped files do
not use; the explicit dispatch (what falls back to the Python loop, and why); a diverging run
refused with the same error by both."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from ftc_control.core.simulation.closed_loop import Plant, simulate
from ftc_control.core.simulation.compiled import unsupported
from ftc_control.core.simulation.scenario import (build_node_objects, config_dir, load_scenario,
                                                  load_scenario_with, scenario_path)
from ftc_control.core.control.laws import Controller
from ftc_control.errors import FtcError, FtcInputError, FtcParameterError

sys.path.insert(0, str(Path(__file__).resolve().parents[3] / "tools"))
from bag_digest import digest  # noqa: E402

FIELDS = ("q", "v", "q_meas", "p1", "p2", "qd", "vd", "ad", "tau", "u", "tau_command")
TOL = 1e-12


def _shipped() -> list[str]:
    """The files of config/ that simulate runs (all three nodes)."""
    names = []
    for path in sorted(config_dir().glob("*.yaml")):
        try:
            load_scenario(path)
        except FtcError:     # an observer's file, a trajectory file
            continue
        names.append(path.stem)
    return names


SHIPPED = _shipped()


def _worst(a, b) -> float:  # noqa: ANN001
    assert np.array_equal(a.stamp_ns, b.stamp_ns)
    return max(float(np.max(np.abs(getattr(a, f) - getattr(b, f)))) for f in FIELDS)


def test_the_shipped_scenarios_are_the_expected_ones() -> None:
    # a file added to config/ joins the comparison below by itself; this keeps the list honest
    assert {"oftc1", "oftc2", "fidc", "ftc_state", "oftc1_implicit", "oftc2_implicit",
            "oftc1_urdf", "panda_oftc1", "panda_trajectory"} <= set(SHIPPED)


@pytest.mark.parametrize("name", SHIPPED)
def test_every_shipped_scenario_equals_the_python_loop_with_the_same_bag(
        name: str, tmp_path: Path) -> None:
    from ftc_control.cli.sim import write_sim_bag
    sc = load_scenario(scenario_path(name))
    ref = simulate(sc, 2.0, engine="python")
    got = simulate(sc, 2.0)                      # auto: compiled where it can
    assert _worst(got, ref) <= TOL
    write_sim_bag(ref, sc, tmp_path / "python")
    write_sim_bag(got, sc, tmp_path / "auto")
    d_ref, d_got = digest(tmp_path / "python"), digest(tmp_path / "auto")
    # the six topics of every sample, the ros2_control commands with a command_topic, /tf
    # and the rest on top
    per_sample = 7 if sc.params["plant_simulator"]["command_topic"] else 6
    assert d_ref == d_got and d_ref[1] >= per_sample * ref.stamp_ns.size
    follows = sc.params["ftc_controller"]["reference_type"] == "trajectory"
    if follows:   # the trajectory scenario: the Python loop ran both (the fallback)
        with pytest.raises(FtcParameterError, match="trajectory"):
            simulate(sc, 0.01, engine="compiled")
    else:
        assert _worst(simulate(sc, 2.0, engine="compiled"), ref) <= TOL


VARIANTS = {
    "encoder, noise and jitter": ["plant_simulator:sensor.counts_per_revolution=4096",
                                  "plant_simulator:sensor.noise_std=1.0e-4",
                                  "plant_simulator:sensor.stamp_jitter=1.0e-4",
                                  "plant_simulator:sensor.seed=7"],
    "command delay": ["plant_simulator:command_delay=2"],
    "kalman with the model's input": [
        "velocity_observer:observer_type=kalman", "velocity_observer:kalman.model_input=true",
        "velocity_observer:kalman.process_noise=[3.0e+06, 7.5e+07]",
        "velocity_observer:kalman.measurement_noise=[1.0e-06, 1.0e-06]"],
    "kalman constant jerk, no input": [
        "velocity_observer:observer_type=kalman", "velocity_observer:kalman.model_input=false",
        "velocity_observer:kalman.model=constant_jerk",
        "velocity_observer:kalman.process_noise=[1.0e+09, 1.0e+09]",
        "velocity_observer:kalman.measurement_noise=[1.0e-06, 1.0e-06]"],
    "sat, sliding mode with a boundary layer": [
        "ftc_controller:switching=sat", "velocity_observer:observer_type=sliding_mode",
        "velocity_observer:boundary_layer=0.001"],
    "implicit law with the disturbance estimate": [
        "ftc_controller:switching=implicit", "ftc_controller:implicit.disturbance_filter=0.3",
        "plant_simulator:sensor.stamp_jitter=2.0e-5"],
}


@pytest.mark.parametrize("what", list(VARIANTS))
def test_variants_equal_the_python_loop(what: str) -> None:
    sc = load_scenario_with(scenario_path("oftc1"), VARIANTS[what])
    got = simulate(sc, 0.4, engine="compiled")
    ref = simulate(sc, 0.4, engine="python")
    assert _worst(got, ref) <= TOL
    # a loop that ran (not zeros), whether or not this variant tracks well
    assert np.isfinite(got.q).all() and np.abs(got.tau[5:]).min() > 0.0


def test_progress_comes_in_pieces_and_ends_at_one() -> None:
    seen: list[float] = []
    simulate(load_scenario(scenario_path("oftc1")), 0.2, progress=seen.append,
             engine="compiled")
    assert len(seen) >= 50 and seen == sorted(seen) and seen[-1] == 1.0


def test_a_diverging_run_is_refused_alike() -> None:
    sc = load_scenario_with(scenario_path("oftc1"), [
        "ftc_controller:max_effort=[1.0e+12, 1.0e+12]", "ftc_controller:k1=[1.0e+7, 1.0e+7]",
        "ftc_controller:k2=[1.0e+7, 1.0e+7]"])
    messages = []
    for engine in ("python", "compiled"):
        with pytest.raises(FtcInputError) as exc:
            simulate(sc, 1.0, engine=engine)
        messages.append(str(exc.value))
    assert messages[0] == messages[1] and "finite positions" in messages[0]


class _OtherEngine:
    """A plant model with ``integrate`` but no compiled kernels (a MuJoCo model, say)."""

    def __init__(self, arm: object) -> None:
        self.arm = arm
        self.n_joints = 2

    def integrate(self, *args):  # noqa: ANN002, ANN201
        return self.arm.integrate(*args)


def test_dispatch_names_what_the_compiled_loop_does_not_take() -> None:
    sc = load_scenario(scenario_path("oftc1"))
    plant = Plant.from_params(sc.params["plant_simulator"])
    o = build_node_objects("velocity_observer", sc.params["velocity_observer"])
    c = build_node_objects("ftc_controller", sc.params["ftc_controller"])
    from ftc_control.core.observers.model_based import VelocityObserver
    obs, ctl = VelocityObserver(o["observer"]), Controller(c["controller"], c["nominal"])
    args = (plant, obs, o["nominal"], ctl, c["reference"])
    assert unsupported(*args, False, None) is None
    assert "measure" in str(unsupported(*args, False, lambda k, s, q: q))
    assert "trajectory" in str(unsupported(*args, True, None))
    import dataclasses
    other = dataclasses.replace(plant, arm=_OtherEngine(plant.arm))
    assert "plant's model _OtherEngine" in str(unsupported(other, *args[1:], False, None))
    # a measure callback: the Python loop runs it, whatever engine auto picks otherwise
    r = simulate(sc, 0.05, measure=lambda k, s, q: np.round(q, 3))
    np.testing.assert_array_equal(r.q_meas, np.round(r.q, 3))
    with pytest.raises(FtcParameterError, match="measure callback"):
        simulate(sc, 0.05, measure=lambda k, s, q: q, engine="compiled")
    with pytest.raises(FtcParameterError, match="engine"):
        simulate(sc, 0.05, engine="numba")
