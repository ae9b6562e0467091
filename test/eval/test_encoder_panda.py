"""Issue 10, simulated encoder on the 7-joint Panda plant: 1 kHz, 2^16 counts per revolution,
sampling instants jittered by up to ±0.1 ms (the stamps carry the true instants).

The plant is config/panda_oftc1.yaml's (URDF, gravity, 1.5 kg payload, friction), without the
external disturbance, in Theorem 3.1's loop (controller (17) on the measured velocity), so that
the estimate does not feed back. The observer is (27) with l1 = 10, l2 = 100 (what
config/panda_observer.yaml ran before issue 19) on that file's URDF, with torques from the
effort field, as on a live robot: at sample k the effort is the torque applied up to that
instant. Its model is the plant's own (an identified model: payload and friction known;
the Coulomb term smoothed over 0.01 rad/s, see nominal_model.coulomb_velocity).

Target: after 1 s, the model-based observer's RMS velocity error at most 0.3x that of the
backward difference on the same measurements, every joint. Listed beside it (not targets): the
model-free observer (Levant's differentiators), and (27) with the scenario's model error.
"""
from __future__ import annotations

import numpy as np
import pytest

from ftc_control.core.observers import differentiator as D
from ftc_control.core.observers.model_based import VelocityObserver, commanded_acceleration
from ftc_control.core.simulation.scenario import (build_node_objects, config_dir,
                                                  load_scenario_with, node_section,
                                                  read_params_file, validate_node)
from ftc_control.core.simulation.closed_loop import simulate

pytest.importorskip("pinocchio")

CONVERGED_AFTER = 1.0   # s
SETUP = ["plant_simulator:sensor.counts_per_revolution=65536",
         "plant_simulator:sensor.stamp_jitter=0.0001",
         "plant_simulator:disturbance.amplitude=[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]",
         "ftc_controller:law=ftc_state", "ftc_controller:velocity_source=measured"]


@pytest.fixture(scope="module")
def run():  # noqa: ANN201
    sc = load_scenario_with(config_dir() / "panda_oftc1.yaml", SETUP)
    return sc, simulate(sc, 4.0)


def _observer(changes: dict) -> tuple[VelocityObserver, object]:
    """(27) on panda_observer.yaml's model, l1 = 10, l2 = 100, with ``changes``."""
    doc = read_params_file(config_dir() / "panda_observer.yaml")
    values = node_section(doc, "velocity_observer", "panda_observer.yaml") | {
        "observer_type": "finite_time", "l1": [10.0] * 7, "l2": [100.0] * 7, "beta1": 0.7,
        "beta2": 0.4, "substeps": 10} | changes
    p = validate_node("velocity_observer", values, [config_dir()])
    objs = build_node_objects("velocity_observer", p)
    return VelocityObserver(objs["observer"]), objs["nominal"]


def _estimate(obs: VelocityObserver, model: object, t: np.ndarray, q: np.ndarray,
              effort: np.ndarray) -> np.ndarray:
    st = obs.init(t[0], q[0])
    out = [st.p2]
    st = obs.with_input(st, commanded_acceleration(model, q[0], st.p2, effort[0]))
    for k in range(1, t.shape[0]):
        st = obs.step(st, t[k], q[k])
        out.append(st.p2)
        st = obs.with_input(st, commanded_acceleration(model, q[k], st.p2, effort[k]))
    return np.array(out)


def _ratios(run, p2: np.ndarray) -> np.ndarray:  # noqa: ANN001
    t, q, v = run.t, run.q_meas, run.v
    bd = np.vstack([np.zeros(q.shape[1]), np.diff(q, axis=0) / np.diff(t)[:, None]])
    m = t >= CONVERGED_AFTER
    return np.sqrt(np.mean((p2 - v)[m] ** 2, axis=0) / np.mean((bd - v)[m] ** 2, axis=0))


def _effort(run) -> np.ndarray:  # noqa: ANN001
    return np.vstack([np.zeros(run.tau.shape[1]), run.tau[:-1]])


def test_the_sensor_model_is_what_was_asked(run) -> None:  # noqa: ANN001
    _, r = run
    quantum = 2 * np.pi / 65536
    counts = r.q_meas / quantum
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-6)
    jitter = r.stamp_ns - np.arange(r.stamp_ns.size) * 1_000_000
    assert 0 < np.abs(jitter).max() <= 100_000


def test_model_based_observer_beats_three_tenths_of_the_backward_difference(run) -> None:  # noqa: ANN001
    sc, r = run
    pp = sc.params["plant_simulator"]
    identified = {f"nominal_model.{k}": pp[f"model.{k}"]
                  for k in ("payload.link", "payload.mass", "payload.com", "payload.inertia",
                            "viscous_friction", "coulomb_friction")}
    identified["nominal_model.coulomb_velocity"] = 0.01
    obs, model = _observer(identified)
    ratio = _ratios(r, _estimate(obs, model, r.t, r.q_meas, _effort(r)))
    print("model-based (27), identified model: ratio to the backward difference", ratio.round(3))
    assert np.all(ratio <= 0.3), ratio


def test_model_free_and_model_error_listed_beside(run) -> None:  # noqa: ANN001
    """Not targets: what the model-free forms give on the same data, and (27) when its model
    lacks the payload and half the friction (the scenario's uncertainty). The numbers go in the
    closing note; the assertions only pin down that each runs and what order of result it
    gives, so that a change shows."""
    sc, r = run
    _, p2_1 = D.run(D.gains_for_bound([10.0] * 7, 7, order=1), r.t, r.q_meas)
    _, p2_2 = D.run(D.gains_for_bound([50.0] * 7, 7, order=2), r.t, r.q_meas)
    mf1, mf2 = _ratios(r, p2_1), _ratios(r, p2_2)
    values = {f"nominal_model.{k}": sc.params["velocity_observer"][f"nominal_model.{k}"]
              for k in ("viscous_friction", "coulomb_friction")}
    obs, model = _observer(values)
    err = _ratios(r, _estimate(obs, model, r.t, r.q_meas, _effort(r)))
    print("model-free order 1 (La = 10 rad/s²):", mf1.round(3))
    print("model-free order 2 (jerk bound 50 rad/s³):", mf2.round(3))
    print("(27) without the payload, half the friction:", err.round(3))
    assert np.all(mf2 < mf1) and np.all(mf1 < 1.0)
    assert np.all(np.isfinite(err))
