"""The offline closed loop: the lockstep order, ZOH, determinism."""
from __future__ import annotations

import numpy as np
import pytest

from ftc_control.core.control.laws import Controller
from ftc_control.core.observers.model_based import VelocityObserver, commanded_acceleration
from ftc_control.core.simulation.scenario import (build_node_objects, load_scenario,
                                                  load_scenario_with, scenario_path)
from ftc_control.core.simulation.closed_loop import Plant, simulate
from ftc_control.errors import FtcParameterError


def test_simulation_is_deterministic_and_follows_the_protocol() -> None:
    sc = load_scenario(scenario_path("oftc2"))
    r1 = simulate(sc, 0.2)
    r2 = simulate(sc, 0.2)
    for key in ("q", "v", "p1", "p2", "tau"):
        np.testing.assert_array_equal(getattr(r1, key), getattr(r2, key))
    assert r1.stamp_ns[1] - r1.stamp_ns[0] == 1_000_000 and r1.stamp_ns.size == 201
    # redo the first steps by hand, from the core objects, in the lockstep order
    plant = Plant.from_params(sc.params["plant_simulator"])
    o = build_node_objects("velocity_observer", sc.params["velocity_observer"])
    c = build_node_objects("ftc_controller", sc.params["ftc_controller"])
    obs = VelocityObserver(o["observer"])
    ctl = Controller(c["controller"], c["nominal"])
    st = plant.init()
    ob = obs.init(0.0, st.q)
    for k in range(50):
        if k:
            ob = obs.step(ob, st.stamp_ns * 1e-9, st.q)
        qd, vd, ad = c["reference"](st.stamp_ns * 1e-9)
        tau, _ = ctl.compute(st.q, ob.p2, qd, vd, ad)
        np.testing.assert_array_equal(tau, r1.tau[k])
        np.testing.assert_array_equal(ob.p2, r1.p2[k])
        ob = obs.with_input(ob, commanded_acceleration(o["nominal"], st.q, ob.p2, tau))
        st = plant.step(st, tau)
        np.testing.assert_array_equal(st.q, r1.q[k + 1])


def test_sensor_hook_feeds_controller_and_observer_not_the_truth() -> None:
    sc = load_scenario(scenario_path("oftc1"))
    r = simulate(sc, 0.1, measure=lambda k, s, q: np.round(q, 3))
    np.testing.assert_array_equal(r.q_meas, np.round(r.q, 3))
    assert np.abs(r.q - r.q_meas).max() > 0


def test_progress_is_reported_and_bad_duration_rejected() -> None:
    sc = load_scenario(scenario_path("ftc_state"))
    seen: list[float] = []
    simulate(sc, 0.05, progress=seen.append)
    assert seen[-1] == 1.0 and seen == sorted(seen)
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(FtcParameterError, match="duration"):
            simulate(sc, bad)


@pytest.mark.parametrize("scenario", ["oftc1", "panda_oftc1"])
def test_safe_stop_bounds_the_excursion(scenario: str) -> None:
    """After a lost link the plant applies safe_stop_torque at each period's state (ZOH, 1 kHz).
    hold: from a speed v0 the arm stays within |v0| / (e ω) of where the commands stopped, and
    comes back to it; damp: it stops within |v0| / ω; zero: the Panda falls under gravity and
    the two-link arm coasts: far beyond either bound. Disturbance off (it adds |τ_d| / (M ω²)).
    The bounds are the continuous-time ones; the torque is held over each 1 ms period, and a
    Coulomb friction that changes sign inside a period is compensated one period late, which
    here costs up to 18 % (joint 7 of the Panda: small inertia, 0.3 N·m of friction): the test
    allows 25 %."""
    from ftc_control.core.simulation.scenario import config_dir
    from ftc_control.core.simulation.closed_loop import PlantState, safe_stop_torque
    path = config_dir() / f"{scenario}.yaml"
    n = 2 if scenario == "oftc1" else 7
    sc = load_scenario_with(path, [f"plant_simulator:disturbance.amplitude={[0.0] * n}"])
    plant = Plant.from_params(sc.params["plant_simulator"])
    q0 = np.array(sc.params["plant_simulator"]["initial_position"])
    v0 = np.linspace(1.5, -1.0, n)                    # moving when the commands stop
    omega = 20.0
    excursion = {}
    for behavior in ("hold", "damp", "zero"):
        st = PlantState(0, 0, q0.copy(), v0.copy())
        worst = np.zeros(n)
        for _ in range(3000):
            tau = safe_stop_torque(plant.arm, st.q, st.v, q0, behavior, omega)
            st = plant.step(st, tau)
            worst = np.maximum(worst, np.abs(st.q - q0))
        excursion[behavior] = (worst, st)
    worst, st = excursion["hold"]
    assert np.all(worst <= np.abs(v0) / (np.e * omega) * 1.25), worst
    assert np.abs(st.v).max() < 1e-2       # at rest (up to a stick-slip cycle of mrad/s)
    # (not always back at q0: at rest sgn(0) compensates no Coulomb friction, and where
    # ω² |q0 - q| M is below it the arm stays: 0.03 rad on the two-link arm's joint 1)
    worst, st = excursion["damp"]
    assert np.all(worst <= np.abs(v0) / omega * 1.25), worst
    assert np.abs(st.v).max() < 1e-2                           # at rest
    worst, _ = excursion["zero"]
    assert worst.max() > 5 * (np.abs(v0) / omega).max(), worst


def test_command_delay_applies_each_torque_that_many_periods_late() -> None:
    from ftc_control.core.simulation.scenario import load_scenario_with
    from ftc_control.errors import FtcParameterError
    sc = load_scenario_with(scenario_path("oftc1"), ["plant_simulator:command_delay=2"])
    r = simulate(sc, 0.05)
    assert r.tau_command is not None
    np.testing.assert_array_equal(r.tau[:2], 0.0)
    np.testing.assert_array_equal(r.tau[2:], r.tau_command[:-2])
    plain = simulate(load_scenario_with(scenario_path("oftc1")), 0.05)
    np.testing.assert_array_equal(plain.tau, plain.tau_command)
    with pytest.raises(FtcParameterError) as exc:
        load_scenario_with(scenario_path("oftc1"), ["plant_simulator:command_delay=1",
                                                    "timing_mode=realtime"])
    assert exc.value.name == "command_delay"


@pytest.mark.parametrize("model_input", [True, False])
def test_kalman_observer_in_the_closed_loop(model_input: bool) -> None:
    """observer_type kalman in ftc sim: the same lockstep order as (27)/(43), redone by hand
    from the core objects (with the model's F̂ = U as the filter's input, or none), and the
    loop tracks the reference."""
    from ftc_control.core.observers.kalman import KalmanObserver

    sc = load_scenario_with(scenario_path("oftc1"), [
        "velocity_observer:observer_type=kalman",
        f"velocity_observer:kalman.model_input={str(model_input).lower()}",
        # what ftc tune-observer finds on this scenario's positions (exact: tiny r)
        "velocity_observer:kalman.process_noise=[3.0e+06, 7.5e+07]",
        "velocity_observer:kalman.measurement_noise=[1.0e-12, 1.0e-12]",
        "velocity_observer:kalman.maneuver_gate=0.0"])
    r = simulate(sc, 1.0)
    plant = Plant.from_params(sc.params["plant_simulator"])
    o = build_node_objects("velocity_observer", sc.params["velocity_observer"])
    c = build_node_objects("ftc_controller", sc.params["ftc_controller"])
    assert ("nominal" in o) == model_input
    obs = KalmanObserver(o["kalman"])
    ctl = Controller(c["controller"], c["nominal"])
    st = plant.init()
    ob = obs.init(0.0, st.q)
    for k in range(30):
        if k:
            ob = obs.step(ob, st.stamp_ns * 1e-9, st.q)
        qd, vd, ad = c["reference"](st.stamp_ns * 1e-9)
        tau, _ = ctl.compute(st.q, ob.p2, qd, vd, ad)
        np.testing.assert_array_equal(ob.p2, r.p2[k])
        np.testing.assert_array_equal(tau, r.tau[k])
        if model_input:
            ob = obs.with_input(ob, commanded_acceleration(o["nominal"], st.q, ob.p2, tau))
        st = plant.step(st, tau)
    late = r.t > 0.5
    assert np.all(np.isfinite(r.p2)) and np.abs(r.q - r.qd)[late].max() < 0.05
