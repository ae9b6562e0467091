"""Scenarios with URDF models: the paper's arm from a URDF equals (49) in closed loop, and the
7-joint Panda scenario tracks, with gains that satisfy the paper's conditions."""
from __future__ import annotations

import numpy as np
import pytest

from ftc_control.core.tuning.gains import scenario_bound
from ftc_control.core.simulation.scenario import (config_dir, load_scenario, load_scenario_with,
                                       scenario_path)
from ftc_control.core.simulation.closed_loop import simulate
from ftc_control.errors import FtcParameterError
from ftc_control.report.data import RunData

pytest.importorskip("pinocchio")

SIGNALS = ("q", "v", "q_meas", "p1", "p2", "tau")   # what the bag records


@pytest.fixture(scope="module")
def paper_runs():  # noqa: ANN201
    urdf = simulate(load_scenario(config_dir() / "oftc1_urdf.yaml"), 5.0)
    paper = simulate(load_scenario(scenario_path("oftc1")), 5.0)
    # (49) itself with the actual p1 moved by one unit in the last place
    p1 = float(np.nextafter(0.0398, 1.0))
    ulp = simulate(load_scenario_with(scenario_path("oftc1"), [
        f"plant_simulator:model.inertia=[{p1!r}, 0.0026, -0.0015, 0.0081]"]), 5.0)
    return urdf, paper, ulp


def _diff(a, b, k: int) -> float:  # noqa: ANN001
    return max(float(np.max(np.abs(getattr(a, s)[:k] - getattr(b, s)[:k]))) for s in SIGNALS)


def test_two_link_urdf_scenario_equals_the_paper_scenario(paper_runs) -> None:  # noqa: ANN001
    """``ftc sim`` of config/oftc1_urdf.yaml equals that of config/oftc1.yaml to 5e-9 on every
    recorded sample of the first 2 s (q, q̇, measurement, estimates, torque), and stays closer
    to it than (49) with one parameter changed in its last bit, over 2 s and over 5 s.

    Beyond that the loop itself amplifies round-off: (22) with (27) has Sig(·)^α, α < 1, whose
    slope is unbounded at 0, so differences of 1e-16 in M, h (other summation orders in
    Pinocchio) grow about 10x per 0.4 s. Over 5 s the URDF run stays closer to the (49) run than
    (49) does to itself with one parameter changed in its last bit (the second assertion): the
    models agree to round-off, and no model implementation could do better. (With Pinocchio's
    RNEA and ABA in the controller and the observer the 2 s difference was 5.1e-10; with the
    compiled tree kernels that the compiled closed loop shares with the nodes, issue 25, it is
    2.5e-9, against 2.6e-9 for the one-ulp change.)"""
    urdf, paper, ulp = paper_runs
    np.testing.assert_array_equal(urdf.stamp_ns, paper.stamp_ns)
    assert _diff(urdf, paper, 2001) < min(5e-9, _diff(ulp, paper, 2001))
    assert _diff(urdf, paper, 5001) < _diff(ulp, paper, 5001)
    assert _diff(ulp, paper, 5001) > 1e-8     # the sensitivity is real, not a test artefact


@pytest.fixture(scope="module")
def panda_run():  # noqa: ANN201
    sc = load_scenario(config_dir() / "panda_oftc1.yaml")
    return sc, RunData.from_sim(simulate(sc, 5.0)).metrics()


def test_panda_tracks_with_the_observer_in_the_loop(panda_run) -> None:  # noqa: ANN001
    """RMS tracking error after 1 s below 0.01 rad on every joint, with the payload, the
    friction mismatch and the disturbance, the observer's velocity in the loop."""
    _, m = panda_run
    assert m["windows"]["rms_tracking_error_rad"][0] == 1.0
    for joint, j in m["joints"].items():
        assert j["rms_tracking_error_rad"] < 0.01, (joint, j)
        assert j["peak_torque_nm"] <= (87.0 if joint[-1] in "1234" else 12.0) + 1e-9
        assert j["rms_velocity_error_rad_s"] is not None


def test_panda_gains_satisfy_remarks_4_and_6(panda_run) -> None:  # noqa: ANN001
    """The file's justification holds: k3_i > d_i and L2_i > d_i (the observer's model error
    near the reference), with d recomputed from the scenario's own models."""
    sc, _ = panda_run
    d = scenario_bound(sc.params)
    k3 = np.array(sc.params["ftc_controller"]["k3"])
    l2 = np.array(sc.params["velocity_observer"]["l2"])
    np.testing.assert_allclose(d, [4.0, 3.7, 4.3, 10.4, 8.0, 34.5, 50.1], rtol=0.02)
    assert np.all(k3 > d) and np.all(l2 > d)


def test_panda_reference_and_start_inside_the_limits() -> None:
    path = config_dir() / "panda_oftc1.yaml"
    with pytest.raises(FtcParameterError, match=r"reference.amplitude.*panda_joint4.*limits"):
        load_scenario_with(path, ["ftc_controller:reference.amplitude="
                                  "[0.4, 0.3, 0.4, 2.5, 0.4, 0.3, 0.4]"])
    with pytest.raises(FtcParameterError, match=r"reference.amplitude.*panda_joint1.*velocity"):
        load_scenario_with(path, ["ftc_controller:reference.frequency=1.0"])
    with pytest.raises(FtcParameterError, match=r"initial_position.*panda_joint4"):
        load_scenario_with(path, ["plant_simulator:initial_position="
                                  "[0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0]"])
