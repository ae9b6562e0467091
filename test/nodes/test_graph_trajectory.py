"""The live graph following JointTrajectory commands (issue 18).

Three node processes in lockstep, commands from ``ftc send-trajectory`` (one before the run,
one during it, stamped in lockstep time), against ``ftc sim --trajectory`` (the offline loop,
the same core objects): equal to 1e-9 on every sample. The recorder's bag, replayed by
``bag_player``, drives a new graph to the same result. In realtime the tracking is within 1.5
times the lockstep figure.
"""
from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from ftc_control.cli.launch import Graph
from ftc_control.cli.trajectory_input import load_events
from ftc_control.core.simulation.closed_loop import simulate
from ftc_control.core.simulation.metrics import LATE_SHARE_LIMIT
from ftc_control.core.simulation.scenario import load_scenario_with, scenario_path
from ftc_control.messages.joint_trajectory import load_yaml
from ftc_testing.graph_probe import Probe

pytestmark = pytest.mark.slow

NODES = {
    "velocity_observer": "ftc_control.nodes.velocity_observer",
    "ftc_controller": "ftc_control.nodes.ftc_controller",
    "plant_simulator": "ftc_control.nodes.plant_simulator",
    "bag_recorder": "ftc_control.nodes.bag_recorder",
    "bag_player": "ftc_control.nodes.bag_player",
}
TOPICS = ["/plant/ground_truth", "/velocity_observer/joint_states", "/ftc_controller/torque",
          "/ftc_controller/reference"]
FIRST = {"joint_names": ["joint2", "joint1"],               # any order
         "points": [{"positions": [0.5, 0.4], "time_from_start": 0.5},
                    {"positions": [-0.2, 0.9], "time_from_start": 1.1},
                    {"positions": [0.1, 0.5], "velocities": [0.3, -0.4],
                     "time_from_start": 1.7},
                    {"positions": [0.6, 0.0], "velocities": [0.0, -0.5],
                     "time_from_start": 2.3},
                    {"positions": [-0.3, -0.4], "time_from_start": 2.9},
                    {"positions": [0.3, -0.3], "time_from_start": 3.5}]}
#: sent during the run, stamped in lockstep time: it replaces FIRST mid-motion at 2.7 s
SECOND_STAMP = 2.7
SECOND = {"joint_names": ["joint1", "joint2"],
          "points": [{"positions": [-0.5, 0.2], "time_from_start": 0.5},
                     {"positions": [0.0, 0.0], "time_from_start": 1.0}]}
DURATION = 4.0


def _params(tmp: Path, mode: str = "lockstep") -> Path:
    doc = yaml.safe_load(scenario_path("oftc1_implicit").read_text())
    doc["ftc_controller"]["ros__parameters"]["reference_type"] = "trajectory"
    doc["/**"]["ros__parameters"]["timing_mode"] = mode
    path = tmp / f"oftc1_implicit_trajectory_{mode}.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


def _files(tmp: Path) -> tuple[Path, Path]:
    first, second = tmp / "first.yaml", tmp / "second.yaml"
    first.write_text(yaml.safe_dump(FIRST))
    second.write_text(yaml.safe_dump(SECOND))
    return first, second


def _send(path: Path, env: dict, *extra: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "ftc_control.cli.main", "send-trajectory",
                             str(path), "--wait", "30", *extra], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _wait_sent(proc: subprocess.Popen) -> None:
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 0, out


def _start_loop(graph: Graph, params: Path, probe: Probe, plant_extra: list[str],
                wait_for: str = "[probe,velocity_observer@joint_states]") -> None:
    for name in ("velocity_observer", "ftc_controller"):
        graph.start(name, NODES[name], ["--ros-args", "--params-file", str(params)])
    procs = [graph.nodes[name].proc for name in ("velocity_observer", "ftc_controller")]
    assert probe.wait_matched(TOPICS[1:], procs=procs), "observer/controller did not come up"
    assert probe.wait_edges({"/ftc_controller/torque": ["velocity_observer"],
                             "/velocity_observer/joint_states": ["ftc_controller"]}, 30)


def _plant(graph: Graph, params: Path, duration: float,
           wait_for: str = "[probe,velocity_observer@joint_states]") -> None:
    graph.start("plant_simulator", NODES["plant_simulator"],
                ["--ros-args", "--params-file", str(params), "-p",
                 f"max_duration:={duration}", "-p", f"wait_for_nodes:={wait_for}"])


def _compare(probe: Probe, ref) -> None:
    """The graph's signals equal the offline loop's, sample for sample (1e-9)."""
    stamps, q = probe.arrays("/plant/ground_truth", "position")
    _, v = probe.arrays("/plant/ground_truth", "velocity")
    np.testing.assert_array_equal(stamps, ref.stamp_ns)
    np.testing.assert_allclose(q, ref.q, rtol=0, atol=1e-9)
    np.testing.assert_allclose(v, ref.v, rtol=0, atol=1e-9)
    rs, qd = probe.arrays("/ftc_controller/reference", "position")
    _, vd = probe.arrays("/ftc_controller/reference", "velocity")
    np.testing.assert_array_equal(rs, ref.stamp_ns)
    np.testing.assert_allclose(qd, ref.qd, rtol=0, atol=1e-9)
    np.testing.assert_allclose(vd, ref.vd, rtol=0, atol=1e-9)
    _, tau = probe.arrays("/ftc_controller/torque", "effort")
    np.testing.assert_allclose(tau[: ref.tau.shape[0] - 1], ref.tau_command[:-1], rtol=0,
                               atol=1e-9)


def test_lockstep_send_trajectory_and_bag_replay_equal_ftc_sim(ros_env: dict,
                                                               tmp_path: Path) -> None:
    """Lockstep graph + ftc send-trajectory (one command before the run, one during it,
    stamped in lockstep time) = ftc sim --trajectory on every sample; the recorded bag
    replayed by bag_player into a new graph = the same."""
    params = _params(tmp_path)
    first, second = _files(tmp_path)
    bag = tmp_path / "commands_bag"
    probe = Probe(TOPICS)
    try:
        with Graph(tmp_path / "run1", ros_env) as graph:
            graph.start("bag_recorder", NODES["bag_recorder"],
                        ["-o", str(bag), "/ftc_controller/joint_trajectory", "/clock"])
            _start_loop(graph, params, probe, [])
            _wait_sent(_send(first, ros_env, "--subscribers", "2"))    # controller, recorder
            # the second command's process starts now and waits for a third subscriber, which
            # the test adds once the run is under way: it then arrives mid-run without the
            # seconds a new process needs to start and be discovered
            during = _send(second, ros_env, "--stamp", str(SECOND_STAMP), "--subscribers", "3")
            _plant(graph, params, DURATION,
                   "[probe,velocity_observer@joint_states,bag_recorder@clock]")
            assert probe.wait_for("/plant/ground_truth", 200, 60)     # the run is under way
            from rclpy.qos import QoSProfile, ReliabilityPolicy
            from trajectory_msgs.msg import JointTrajectory
            probe.node.create_subscription(JointTrajectory, "/ftc_controller/joint_trajectory",
                                           lambda _m: None,
                                           QoSProfile(depth=10,
                                                      reliability=ReliabilityPolicy.RELIABLE))
            _wait_sent(during)
            assert graph.wait("plant_simulator", timeout=120) == 0, \
                graph.nodes["plant_simulator"].tail()
            n = int(round(DURATION * 1000)) + 1
            assert probe.wait_for("/plant/ground_truth", n, 10)
            assert probe.wait_for("/ftc_controller/reference", n, 10)
            log = graph.nodes["ftc_controller"].log_path
            codes = graph.stop()
        assert set(codes.values()) == {0}, codes
        text = log.read_text()
        took = [float(x) for x in re.findall(r"accepted a trajectory \([^)]*\) at ([0-9.e+-]+) s",
                                             text)]
        assert len(took) == 2 and took[0] == 0.0, text[-2000:]
        assert 0.0 < took[1] < SECOND_STAMP, f"the second command came too late: {took}"
        # the offline loop: the first before the first sample, the second at any time before
        # its stamp (the samples it finds waiting are the same)
        cmd2 = load_yaml(second)
        from dataclasses import replace
        cmd2 = replace(cmd2, stamp_ns=int(round(SECOND_STAMP * 1e9)))
        sc = load_scenario_with(params)
        ref = simulate(sc, DURATION, trajectories=[(-1, load_yaml(first)), (0, cmd2)])
        assert [o for _, o in ref.outcomes] == [None, None]
        _compare(probe, ref)
        # ftc sim --trajectory on the recorded bag: the same commands at the same times
        events = load_events(bag)
        assert len(events) == 2 and events[0][0] == -1 and events[1][0] < SECOND_STAMP * 1e9
        from_bag = simulate(sc, DURATION, trajectories=events)
        np.testing.assert_array_equal(from_bag.qd, ref.qd)
        np.testing.assert_array_equal(from_bag.q, ref.q)
    finally:
        probe.close()

    # the bag replayed by bag_player drives a new graph to the same result
    probe = Probe(TOPICS)
    try:
        with Graph(tmp_path / "run2", ros_env) as graph:
            _start_loop(graph, params, probe, [])
            graph.start("bag_player", NODES["bag_player"],
                        [str(bag), "--topics", "/ftc_controller/joint_trajectory",
                         "--wait-for-subscribers", "30", "--rate", "100"])
            assert graph.wait("bag_player", timeout=60) == 0, graph.nodes["bag_player"].tail()
            _plant(graph, params, DURATION)
            assert graph.wait("plant_simulator", timeout=120) == 0, \
                graph.nodes["plant_simulator"].tail()
            n = int(round(DURATION * 1000)) + 1
            assert probe.wait_for("/plant/ground_truth", n, 10)
            assert probe.wait_for("/ftc_controller/reference", n, 10)
            codes = graph.stop()
        assert set(codes.values()) == {0}, codes
        _compare(probe, ref)
    finally:
        probe.close()


@pytest.mark.wallclock
def test_realtime_tracks_as_in_lockstep(ros_env: dict, tmp_path: Path) -> None:
    """On the wall clock at 1 kHz, the paper's sine sent as a 50 Hz quintic JointTrajectory
    before the start: the RMS tracking error (t >= 1 s) is within 1.5 times that of ftc sim
    (lockstep) on the same trajectory.

    (The waypoint trajectory of the lockstep test, slow with many stops, measured 4.0-5.4
    times its lockstep error, from its first to its last point, in two runs on the 2-core VM
    with under 5 % of the periods late: there the
    scenario's Coulomb friction, which the model gets wrong, meets the realtime loop's
    partial delays at every reversal; the reference is the same to the bit. docs/
    trajectories.md.)"""
    from ftc_testing.trajectories import sine_trajectory_file
    params = _params(tmp_path, "realtime")
    duration = 3.0
    sine = sine_trajectory_file(tmp_path / "sine50.yaml", duration + 0.5)
    probe = Probe(["/plant/ground_truth", "/ftc_controller/reference"])
    try:
        with Graph(tmp_path, ros_env) as graph:
            for name in ("velocity_observer", "ftc_controller"):
                graph.start(name, NODES[name], ["--ros-args", "--params-file", str(params)])
            assert probe.wait_matched(["/ftc_controller/reference"],
                                      procs=[graph.nodes["ftc_controller"].proc])
            assert probe.wait_edges({"/velocity_observer/joint_states": ["ftc_controller"]},
                                    30)
            _wait_sent(_send(sine, ros_env))
            _plant(graph, params, duration)
            assert graph.wait("plant_simulator", timeout=60) == 0, \
                graph.nodes["plant_simulator"].tail()
            plant_log = graph.nodes["plant_simulator"].log_path.read_text()
            codes = graph.stop()
        assert set(codes.values()) == {0}, codes
    finally:
        probe.close()
    late = re.search(r"loop latency p50 ([0-9.]+) ms, p99 ([0-9.]+) ms, late periods "
                     r"([0-9.]+) %", plant_log)
    assert late, plant_log[-2000:]
    outage = re.search(r"([0-9]+) periods under timeout_behavior", plant_log)
    if float(late.group(3)) > 100 * LATE_SHARE_LIMIT or (outage and int(outage.group(1))):
        pytest.skip(f"this machine did not keep the 1 kHz loop: late periods "
                    f"{late.group(3)} %, p50 {late.group(1)} ms, "
                    f"{outage.group(1) if outage else 0} periods without commands (the claim "
                    f"is about a loop that keeps its rate; see test_graph.py's implicit "
                    f"realtime test)")
    ts, q = probe.arrays("/plant/ground_truth", "position")
    rs, qd = probe.arrays("/ftc_controller/reference", "position")
    common, iq, ir = np.intersect1d(ts, rs, return_indices=True)
    t = common * 1e-9
    assert t[-1] > duration - 0.5
    np.testing.assert_allclose(qd[ir], np.sin(2 * np.pi * t)[:, None].repeat(2, 1), rtol=0,
                               atol=1e-6)
    live = np.sqrt(np.mean((q[iq] - qd[ir])[t >= 1.0] ** 2, axis=0))
    sim = simulate(load_scenario_with(_params(tmp_path)), duration,
                   trajectories=[(-1, load_yaml(sine))])
    lock = np.sqrt(np.mean((sim.q - sim.qd)[sim.t >= 1.0] ** 2, axis=0))
    assert np.all(live <= 1.5 * lock), (live, lock)
