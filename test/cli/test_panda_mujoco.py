"""config/panda_mujoco.yaml: the Panda on MuJoCo, wired as ros2_control, robust to rotor
inertia it is not told.

- ``ftc demo --scenario panda_mujoco``: the live graph over Float64MultiArray commands equals
  ``ftc sim`` of the same file (the bag decoded with rosbags, not the package's reader), and
  /joint_states carries every hardware joint as joint_state_broadcaster publishes them.
- Random collision-free waypoints inside the limits, plant rotor inertia at both ends of
  0..0.3 kg·m², on both engines: no divergence, nothing non-finite, torques within the URDF's
  effort limits, worst RMS tracking error after the first waypoint <= 5e-3 rad.
- ftc tune's rotor-inertia bound: the nominal rotor inertia that centres the range, and the
  inertia ratio range it claims holds for rotor inertias inside the range (brute force).
"""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ftc_control.core.simulation.closed_loop import simulate
from ftc_control.core.simulation.scenario import (build_node_objects, load_scenario_with,
                                                  mujoco_plant_of, scenario_path)
from ftc_control.core.simulation.waypoints import mujoco_collision_check, random_waypoints
from ftc_control.report.data import RunData

PARAMS = scenario_path("panda_mujoco")


def _ftc(args: list[str], env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "ftc_control.cli.main", *args], env=env,
                          capture_output=True, text=True, timeout=900)


@pytest.mark.slow
def test_demo_of_panda_mujoco_over_ros2_control_topics(tmp_path: Path, ros_env: dict) -> None:
    from rosbags.highlevel import AnyReader

    out = tmp_path / "demo"
    r = _ftc(["demo", "--scenario", "panda_mujoco", "--duration", "1.0", "--output", str(out),
              "--quiet", "--no-sensitivity"], env=ros_env)
    assert r.returncode == 0, r.stderr + r.stdout
    rows: dict[str, list] = {"/plant/ground_truth": [], "/joint_states": [],
                             "/effort_controller/commands": []}
    with AnyReader([out / "bag"]) as reader:
        for conn, _t, raw in reader.messages(
                connections=[c for c in reader.connections if c.topic in rows]):
            rows[conn.topic].append(reader.deserialize(raw, conn.msgtype))
    assert rows["/effort_controller/commands"], "no Float64MultiArray commands recorded"
    js = rows["/joint_states"][5]
    assert list(js.name) == [f"panda_joint{i}" for i in range(1, 8)] + [
        "panda_finger_joint1", "panda_finger_joint2"]
    assert len(js.velocity) == len(js.effort) == 9
    from ftc_control.messages.joint_trajectory import load_yaml
    sim = simulate(load_scenario_with(PARAMS), 1.0,
                   trajectories=[(-1, load_yaml(scenario_path("panda_waypoints")))])
    live = np.array([m.position for m in rows["/plant/ground_truth"]])
    assert live.shape == sim.q.shape
    np.testing.assert_allclose(live, sim.q, rtol=0, atol=1e-9)
    sent = np.array([m.data for m in rows["/effort_controller/commands"]])
    np.testing.assert_allclose(sent[:sim.tau.shape[0]], sim.tau, rtol=0, atol=1e-9)


CASES = [("mujoco", 0.3, 3), ("native", 0.0, 4)]


@pytest.mark.slow
@pytest.mark.parametrize("engine, armature, seed", CASES,
                         ids=[f"{e}-armature-{a}" for e, a, _ in CASES])
def test_tolerates_rotor_inertia_it_is_not_told(engine: str, armature: float,
                                                seed: int) -> None:
    sets = [f"plant_simulator:engine={engine}",
            f"plant_simulator:model.armature=[{','.join([str(armature)] * 7)}]"]
    sc = load_scenario_with(PARAMS, sets)
    model = build_node_objects("ftc_controller", sc.params["ftc_controller"])["nominal"]
    assert np.all(np.asarray(sc.params["ftc_controller"]["nominal_model.armature"]) < 0.3)
    check = mujoco_collision_check(mujoco_plant_of(load_scenario_with(PARAMS).params[
        "plant_simulator"]))
    cmd = random_waypoints(seed, model, np.asarray(sc.params["plant_simulator"][
        "initial_position"]), collides=check)
    r = simulate(sc, cmd.points[-1].time_from_start_ns * 1e-9 + 0.5,
                 trajectories=[(-1, cmd)])
    assert np.all(np.isfinite(r.q)) and np.all(np.isfinite(r.tau))
    assert np.all(np.abs(r.tau) <= model.effort_limit + 1e-9)
    m = RunData.from_sim(r).metrics()["waypoints"]["joints"]
    rms = [m[j]["rms_tracking_error_after_first_waypoint_rad"] for j in r.joints]
    assert max(rms) <= 5e-3, rms


def test_rotor_inertia_bound_of_ftc_tune() -> None:
    """The centred nominal rotor inertia makes the range's two ends equally far in ratio
    (γ_min γ_max near 1 per joint's own inertia), and the bound's claim, that the extremes of
    eig(M^-1 M0) are at the ends of the range, holds against rotor inertias inside it."""
    from ftc_control.core.tuning.gains import (_sample_box, armature_ratio_range,
                                               centred_armature, ratio_range, workspace_box)
    d = np.array([0.5, 0.01])
    a = centred_armature(d, np.zeros(2), np.full(2, 0.3))
    np.testing.assert_allclose((d + a) / d, (d + 0.3) / (d + a), rtol=1e-12)
    sc = load_scenario_with(PARAMS)
    lo_q, hi_q = workspace_box(sc)
    pts = _sample_box(lo_q, hi_q, 20)
    nom = np.asarray(sc.params["ftc_controller"]["nominal_model.armature"], float)
    g_lo, g_hi = armature_ratio_range(sc, np.zeros(7), np.full(7, 0.3), nom, pts)
    pc = dict(sc.params["ftc_controller"])
    nominal = build_node_objects("ftc_controller", pc)["nominal"]
    for inside in (0.05, 0.15, 0.25):
        pp = dict(sc.params["plant_simulator"])
        pp["model.armature"] = [inside] * 7
        plant = build_node_objects("plant_simulator", pp)["plant"]
        lo, hi = ratio_range(plant, nominal, pts)
        assert g_lo <= lo and hi <= g_hi


@pytest.mark.slow
def test_identify_then_control(tmp_path: Path) -> None:
    """The workflow of a new arm (docs/robustness.md, "Identify, then control"): an excitation
    run on the MuJoCo plant (rotor inertia 0.1 kg·m² the URDF does not have), recorded with
    the torques in /joint_states' effort; ftc identify --plant keep on that bag; the
    controller with the identified model tracks random waypoints to <= 1e-3 rad and at most
    half the error of the URDF-nominal controller on the same waypoints and plant."""
    import yaml

    from ftc_control.core.simulation.scenario import node_values, read_params_file
    excite, ident = tmp_path / "excite", tmp_path / "ident" / "panda_identified.yaml"
    r = _ftc(["sim", "--params", str(PARAMS), "--trajectory",
              str(scenario_path("panda_excitation")), "--duration", "20.5", "--output",
              str(excite), "--no-sensitivity", "--quiet"])
    assert r.returncode == 0, r.stderr
    r = _ftc(["identify", str(excite / "bag"), "--params", str(PARAMS), "--plant", "keep",
              "--output", str(ident), "--no-figure", "--quiet"])
    assert r.returncode == 0, r.stderr + r.stdout
    # --plant keep: the plant as it was (MuJoCo, its rotor inertia), the models identified
    doc_in = node_values(read_params_file(PARAMS), PARAMS)
    doc_out = node_values(yaml.safe_load(ident.read_text()), ident)
    assert doc_out["plant_simulator"]["engine"] == "mujoco"
    for key, value in doc_in["plant_simulator"].items():
        if key != "urdf_path":
            assert doc_out["plant_simulator"][key] == value, key
    ident_sc = load_scenario_with(ident)
    ctl = ident_sc.params["ftc_controller"]
    assert ctl["urdf_path"].endswith("panda_identified.urdf")
    assert min(ctl["nominal_model.armature"]) > 0.05       # the rotor inertia was found
    # the same waypoints, the same plant: identified against URDF-nominal
    urdf_sc = load_scenario_with(PARAMS)
    model = build_node_objects("ftc_controller", urdf_sc.params["ftc_controller"])["nominal"]
    check = mujoco_collision_check(mujoco_plant_of(urdf_sc.params["plant_simulator"]))
    cmd = random_waypoints(5, model, np.asarray(urdf_sc.params["plant_simulator"][
        "initial_position"]), collides=check)
    end = cmd.points[-1].time_from_start_ns * 1e-9 + 0.5
    worst = {}
    for name, sc in (("identified", ident_sc), ("urdf", urdf_sc)):
        run = simulate(sc, end, trajectories=[(-1, cmd)])
        m = RunData.from_sim(run).metrics()["waypoints"]["joints"]
        worst[name] = max(m[j]["rms_tracking_error_after_first_waypoint_rad"]
                          for j in run.joints)
        assert np.all(np.isfinite(run.tau))
    assert worst["identified"] <= 1e-3, worst
    assert worst["identified"] <= 0.5 * worst["urdf"], worst
