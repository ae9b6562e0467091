"""``ftc sim --trajectory``, ``ftc send-trajectory``, ``ftc demo --scenario panda_trajectory``.

The paper's sine as a 50 Hz JointTrajectory against the built-in sine (OFTC1 implicit); a
simulation's own bag as the trajectory input of another; the Panda scenario on its waypoints
and on random waypoints inside the joint limits (RMS error after the first waypoint, torque
and velocity limits); the live demo of the Panda scenario.
"""
from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from ftc_control.bags.reader import BagReader
from ftc_control.core.control.trajectory import TrajectoryCommand, TrajectoryPoint
from ftc_control.core.simulation.closed_loop import simulate
from ftc_control.core.simulation.waypoints import random_waypoints
from ftc_control.core.simulation.scenario import (build_node_objects, load_scenario_with,
                                                  scenario_path)
from ftc_control.report.data import RunData

W = 2 * math.pi


def _ftc(args: list[str], env: dict | None = None, timeout: float = 600
         ) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "ftc_control.cli.main", *args], env=env,
                          capture_output=True, text=True, timeout=timeout)


from ftc_testing.trajectories import sine_trajectory_file as sine_file  # noqa: E402


def test_the_papers_sine_as_a_trajectory_tracks_as_the_built_in_sine(tmp_path: Path) -> None:
    """OFTC1 implicit on sin(2πt) sampled at 50 Hz as a quintic JointTrajectory: the reference
    equals sin(2πt) to 1e-6 rad, and the RMS tracking error (t >= 1 s) is within 1.05 times
    that of the file's own sine, per joint (both through ftc sim)."""
    duration = 3.0
    traj = sine_file(tmp_path / "sine50.yaml", duration)
    params = str(scenario_path("oftc1_implicit"))
    for args, out in (([], "builtin"), (["--trajectory", str(traj)], "trajectory")):
        r = _ftc(["sim", "--params", params, "--duration", str(duration), "--output",
                  str(tmp_path / out), "--no-sensitivity", "--quiet", *args])
        assert r.returncode == 0, r.stderr
    built = json.loads((tmp_path / "builtin" / "metrics.json").read_text())
    trj = json.loads((tmp_path / "trajectory" / "metrics.json").read_text())
    for j in ("joint1", "joint2"):
        a = built["scenarios"]["oftc1_implicit"]["joints"][j]["rms_tracking_error_rad"]
        b = trj["scenarios"]["oftc1_implicit"]["joints"][j]["rms_tracking_error_rad"]
        assert b <= 1.05 * a, (j, a, b)
    with BagReader(tmp_path / "trajectory" / "bag") as reader:
        from ftc_control.messages.joint_state import decode_joint_state
        worst = 0.0
        for _t, _ty, _log, data in reader.messages(["/ftc_controller/reference"]):
            m = decode_joint_state(data)
            worst = max(worst, float(np.max(np.abs(m.position - math.sin(W * m.stamp_ns * 1e-9)))))
        assert {t.topic for t in reader.topics} >= {"/ftc_controller/joint_trajectory"}
    assert worst < 1e-6


def test_a_sim_bag_is_a_trajectory_input(tmp_path: Path) -> None:
    """The commands ftc sim writes to its bag, fed to another ftc sim, give the same run (the
    same messages taken in at the same samples): one before the start, one during the run."""
    sc = load_scenario_with(scenario_path("oftc1_implicit"),
                            ["ftc_controller:reference_type=trajectory"])
    first = TrajectoryCommand(("joint1", "joint2"), (
        TrajectoryPoint(np.array([0.5, -0.3]), np.zeros(0), np.zeros(0), np.zeros(0),
                        500_000_000),
        TrajectoryPoint(np.array([0.0, 0.4]), np.array([0.1, 0.0]), np.zeros(0), np.zeros(0),
                        1_200_000_000)))
    second = TrajectoryCommand(("joint2",), (
        TrajectoryPoint(np.array([-0.2]), np.zeros(0), np.zeros(0), np.zeros(0), 400_000_000),))
    # the second names one joint: refused (allow_partial_joints_goal false), logged, kept
    ref = simulate(sc, 2.0, trajectories=[(-1, first), (700_000_000, second)])
    assert ref.outcomes[0] == (0, None)
    assert ref.outcomes[1][0] == 701_000_000 and "allow_partial_joints_goal" in ref.outcomes[1][1]
    from ftc_control.cli.sim import write_sim_bag
    write_sim_bag(ref, sc, tmp_path / "bag")
    from ftc_control.cli.trajectory_input import load_events
    events = load_events(tmp_path / "bag")
    assert [e[0] for e in events] == [-1, 700_000_000]
    again = simulate(sc, 2.0, trajectories=events)
    np.testing.assert_array_equal(again.qd, ref.qd)
    np.testing.assert_array_equal(again.q, ref.q)
    # and the report of that bag marks the first command's points
    from ftc_control.report.from_bag import runs_from_bag
    (run,), _ = runs_from_bag(tmp_path / "bag")
    np.testing.assert_allclose(run.waypoint_t, [0.5, 1.2])
    np.testing.assert_allclose(run.waypoints, [[0.5, -0.3], [0.0, 0.4]])


def test_bad_trajectory_inputs_are_named(tmp_path: Path, capsys) -> None:
    from ftc_control.cli.main import main

    def ftc(*args: str) -> tuple[int, str, str]:   # in this process: no interpreter start
        try:
            code = main(list(args))
        except SystemExit as exc:                  # --help
            code = int(exc.code or 0)
        out = capsys.readouterr()
        return code, out.out, out.err

    params = str(scenario_path("oftc1_implicit"))
    code, _, err = ftc("sim", "--params", params, "--trajectory", str(tmp_path / "none.yaml"),
                       "--output", str(tmp_path / "o"))
    assert code == 2 and "none.yaml: no such file or bag" in err
    bad = tmp_path / "bad.yaml"
    bad.write_text("joint_names: [joint1]\npoints: [{positions: [1.0]}]\n")
    code, _, err = ftc("sim", "--params", params, "--trajectory", str(bad), "--output",
                       str(tmp_path / "o"))
    assert code == 2 and "points[0].time_from_start: missing" in err
    code, _, err = ftc("sim", "--params", params, "--duration", "0.2", "--output",
                       str(tmp_path / "s"), "--quiet", "--no-sensitivity")
    assert code == 0, err
    code, _, err = ftc("sim", "--params", params, "--trajectory", str(tmp_path / "s" / "bag"),
                       "--output", str(tmp_path / "o2"))
    assert code == 2 and "expected one topic of trajectory_msgs/msg/JointTrajectory" in err
    code, out, _ = ftc("send-trajectory", "--help")
    assert code == 0 and "header.stamp 0 means" in out and "--stamp" in out
    code, out, _ = ftc("sim", "--help")
    assert code == 0 and "--trajectory TRAJ" in out


def test_a_refused_file_trajectory_is_said_and_the_run_holds(tmp_path: Path) -> None:
    """ftc sim prints the refusal the node would log; the reference holds the start."""
    traj = tmp_path / "far.yaml"
    traj.write_text(yaml.safe_dump({"joint_names": ["panda_joint1"], "points": [
        {"positions": [0.1], "time_from_start": 1.0}]}))
    r = _ftc(["sim", "--params", str(scenario_path("panda_trajectory")), "--trajectory",
              str(traj), "--duration", "0.3", "--output", str(tmp_path / "o"), "--quiet",
              "--no-bag"])
    assert r.returncode == 0, r.stderr
    assert "refused a trajectory (1 joints, 1 points, start now): joint_names: joints " \
           "panda_joint2" in r.stderr and "the motion goes on unchanged" in r.stderr


# --------------------------------------------------------------------------- the Panda


@pytest.mark.slow
@pytest.mark.parametrize("which", ["waypoints file", "random 11", "random 12"])
def test_panda_trajectory_scenario(which: str) -> None:
    """config/panda_trajectory.yaml: after the first waypoint the RMS tracking error is at most
    1e-3 rad per joint, the torque inside the URDF effort limits, the reference inside the
    velocity limits; on its waypoint file and on random waypoints it was not tuned on."""
    sc = load_scenario_with(scenario_path("panda_trajectory"))
    model = build_node_objects("ftc_controller", sc.params["ftc_controller"])["nominal"]
    q0 = np.asarray(sc.params["plant_simulator"]["initial_position"])
    if which == "waypoints file":
        from ftc_control.messages.joint_trajectory import load_yaml
        cmd = load_yaml(scenario_path("panda_waypoints"))
    else:
        cmd = random_waypoints(int(which.split()[1]), model, q0)
    end = cmd.points[-1].time_from_start_ns * 1e-9 + 0.5
    r = simulate(sc, end, trajectories=[(-1, cmd)])
    assert r.outcomes == [(0, None)], r.outcomes
    m = RunData.from_sim(r).metrics()
    rms = [m["waypoints"]["joints"][j]["rms_tracking_error_after_first_waypoint_rad"]
           for j in r.joints]
    assert max(rms) <= 1e-3, rms
    assert np.all(np.abs(r.tau) <= model.effort_limit + 1e-9)
    assert np.all(np.abs(r.vd) <= model.velocity_limit)
    assert np.all(r.qd >= model.lower) and np.all(r.qd <= model.upper)
    assert len(m["waypoints"]["points"]) == 5
    for row in m["waypoints"]["points"]:             # the reference passes every point
        assert max(abs(x) for x in row["reference_minus_waypoint_rad"].values()) < 1e-9


@pytest.mark.slow
def test_demo_of_the_panda_trajectory_scenario(tmp_path: Path, ros_env: dict) -> None:
    """ftc demo --scenario panda_trajectory: the waypoint file is sent before the start and
    recorded; the report has the waypoint figure, table and metrics, with the live run's
    error (it equals ftc sim's)."""
    out = tmp_path / "demo"
    r = _ftc(["demo", "--scenario", "panda_trajectory", "--duration", "2.0", "--output",
              str(out), "--quiet"], env=ros_env)
    assert r.returncode == 0, r.stderr + r.stdout
    assert (out / "panda_trajectory_waypoints.png").is_file()
    report = (out / "report.md").read_text()
    assert "## Trajectory: panda_trajectory" in report
    metrics = json.loads((out / "metrics.json").read_text())["scenarios"]["panda_trajectory"]
    assert [round(p["t_s"], 6) for p in metrics["waypoints"]["points"]] == [1.5]
    with BagReader(out / "bag") as reader:
        counts = {t.topic: t.count for t in reader.topics}
    assert counts.get("/ftc_controller/joint_trajectory") == 1
    from ftc_control.messages.joint_trajectory import load_yaml
    sim = simulate(load_scenario_with(scenario_path("panda_trajectory")), 2.0,
                   trajectories=[(-1, load_yaml(scenario_path("panda_waypoints")))])
    live = metrics["waypoints"]["joints"]
    offline = RunData.from_sim(sim).metrics()["waypoints"]["joints"]
    for j in sim.joints:
        assert live[j]["rms_tracking_error_after_first_waypoint_rad"] == pytest.approx(
            offline[j]["rms_tracking_error_after_first_waypoint_rad"], rel=1e-6, abs=1e-12)
