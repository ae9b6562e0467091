"""The live graph: three node processes closing the loop (issue 3)."""
from __future__ import annotations

import re

from pathlib import Path

import numpy as np
import pytest
import yaml

from ftc_control.cli.launch import Graph
from ftc_control.core.simulation.metrics import LATE_SHARE_LIMIT
from ftc_control.core.simulation.scenario import load_scenario_with, scenario_path
from ftc_control.core.simulation.closed_loop import simulate

from ftc_testing.graph_probe import Probe

pytestmark = pytest.mark.slow

NODES = {
    "velocity_observer": "ftc_control.nodes.velocity_observer",
    "ftc_controller": "ftc_control.nodes.ftc_controller",
    "plant_simulator": "ftc_control.nodes.plant_simulator",
}


def _start(graph: Graph, params: Path, probe: Probe,
           extra: dict[str, list[str]] | None = None) -> None:
    """Observer and controller first; the plant once the probe hears them, holding its first
    sample until the probe has subscribed to it too (so that nothing is missed)."""
    extra = extra or {}
    for name in ("velocity_observer", "ftc_controller"):
        graph.start(name, NODES[name], ["--ros-args", "--params-file", str(params),
                                        *extra.get(name, [])])
    others = [t for t in ("/velocity_observer/joint_states", "/ftc_controller/torque",
                          "/ftc_controller/reference") if any(s.topic_name == t for s in probe.subs)]
    procs = [graph.nodes[name].proc for name in ("velocity_observer", "ftc_controller")]
    assert probe.wait_matched(others, procs=procs), "observer/controller did not come up"
    edges = {"/ftc_controller/torque": ["velocity_observer"]}
    if "fidc" not in str(params) and "ftc_state" not in str(params):
        edges["/velocity_observer/joint_states"] = ["ftc_controller"]
    assert probe.wait_edges(edges, 30), "observer and controller did not connect"
    graph.start("plant_simulator", NODES["plant_simulator"],
                ["--ros-args", "--params-file", str(params), "-p", "wait_for_nodes:=[probe,velocity_observer@joint_states]",
                 *extra.get("plant_simulator", [])])


@pytest.mark.parametrize("scenario, delay", [("oftc1", 0), ("oftc2", 0), ("fidc", 0),
                                             ("oftc1_implicit", 0), ("oftc2_implicit", 1),
                                             ("oftc1_urdf", 0), ("panda_oftc1", 0)])
def test_lockstep_equals_offline_simulation(scenario: str, delay: int, ros_env: dict,
                                            tmp_path: Path) -> None:
    """The nodes give ftc sim's numbers: the paper's scenarios; the implicit ones (the
    controller's disturbance estimate carried from sample to sample), also with the plant's
    command delay; the two-link arm from its URDF (urdf_path relative to the params file) and
    the 7-joint Panda (URDF from the example-robot-data package)."""
    duration = 0.4
    params = scenario_path(scenario)
    if delay:
        doc = yaml.safe_load(params.read_text())
        doc["plant_simulator"]["ros__parameters"]["command_delay"] = delay
        params = tmp_path / f"{scenario}_delay.yaml"
        params.write_text(yaml.safe_dump(doc))
    probe = Probe(["/plant/ground_truth", "/velocity_observer/joint_states",
                   "/ftc_controller/torque"])
    try:
        with Graph(tmp_path, ros_env) as graph:
            _start(graph, params, probe, {"plant_simulator": ["-p", f"max_duration:={duration}"]})
            status = graph.wait("plant_simulator", timeout=90)
            assert status == 0, graph.nodes["plant_simulator"].tail()
            n = int(round(duration * 1000)) + 1
            assert probe.wait_for("/plant/ground_truth", n, 10)
            assert probe.wait_for("/velocity_observer/joint_states", n, 10)
            codes = graph.stop()
        assert codes == {"velocity_observer": 0, "ftc_controller": 0, "plant_simulator": 0}
    finally:
        probe.close()
    ref = simulate(load_scenario_with(params), duration)
    assert ref.tau_command is not None
    stamps, q = probe.arrays("/plant/ground_truth", "position")
    _, v = probe.arrays("/plant/ground_truth", "velocity")
    np.testing.assert_array_equal(stamps, ref.stamp_ns)
    np.testing.assert_allclose(q, ref.q, rtol=0, atol=1e-9)
    np.testing.assert_allclose(v, ref.v, rtol=0, atol=1e-9)
    es, p2 = probe.arrays("/velocity_observer/joint_states", "velocity")
    np.testing.assert_array_equal(es, ref.stamp_ns)
    np.testing.assert_allclose(p2, ref.p2, rtol=0, atol=1e-9)
    ts, tau = probe.arrays("/ftc_controller/torque", "effort")
    np.testing.assert_allclose(tau[: ref.tau.shape[0] - 1], ref.tau_command[:-1], rtol=0,
                               atol=1e-9)


def skip_if_late(log: str) -> None:
    """Skip, naming the late share, when the plant's realtime loop did not keep its rate.

    The claims are about a loop that keeps 1 kHz. A late period runs on an older torque (up
    to several periods older: p99 4 ms on a slow machine), which costs accuracy: on a machine
    running 40-45 % late the implicit law's live error was within 1.5x in three CI runs and
    3.3x / 1.7x in a fourth; ftc_state's peak error after 1 s was 0.043 rad beside two busy
    test workers. ftc demo and the report tell users of such runs that they did not keep the
    rate, by the same limit.
    """
    late = re.search(r"loop latency p50 ([0-9.]+) ms, p99 ([0-9.]+) ms, late periods "
                     r"([0-9.]+) %", log)
    assert late, log[-2000:]
    if float(late.group(3)) > 100 * LATE_SHARE_LIMIT:
        pytest.skip(f"this machine did not keep the 1 kHz loop: late periods "
                    f"{late.group(3)} %, p50 {late.group(1)} ms, p99 {late.group(2)} ms")


@pytest.mark.wallclock
def test_realtime_mode_converges(ros_env: dict, tmp_path: Path) -> None:
    """ftc_state (exact model, measured velocity) on the wall clock at 1 kHz."""
    params = scenario_path("ftc_state")
    probe = Probe(["/plant/ground_truth", "/ftc_controller/reference"])
    rt = ["-p", "timing_mode:=realtime"]
    try:
        with Graph(tmp_path, ros_env) as graph:
            _start(graph, params, probe, {"velocity_observer": rt, "ftc_controller": rt,
                                   "plant_simulator": rt + ["-p", "max_duration:=3.0"]})
            status = graph.wait("plant_simulator", timeout=60)
            assert status == 0, graph.nodes["plant_simulator"].tail()
            assert probe.settle()   # what the controller sent before it is stopped
            log = graph.nodes["plant_simulator"].log_path.read_text()
            codes = graph.stop()
        assert set(codes.values()) == {0}
    finally:
        probe.close()
    ts, q = probe.arrays("/plant/ground_truth", "position")
    rs, qd = probe.arrays("/ftc_controller/reference", "position")
    common, iq, ir = np.intersect1d(ts, rs, return_indices=True)
    t = common * 1e-9
    err = np.abs(q[iq] - qd[ir])
    assert t[-1] > 2.5, (ts[-1] * 1e-9, rs[-1] * 1e-9, ts.size, rs.size, t.size)
    skip_if_late(log)
    assert err[t > 1.0].max() < 0.02, err[t > 1.0].max(axis=0)


@pytest.mark.wallclock
def test_implicit_scenario_in_realtime_tracks_as_in_lockstep(ros_env: dict,
                                                             tmp_path: Path) -> None:
    """config/oftc1_implicit.yaml on the wall clock at 1 kHz: the RMS tracking error over
    t >= 1 s is within 1.5 times that of the same file in lockstep (ftc sim's numbers)."""
    duration = 3.0
    params = scenario_path("oftc1_implicit")
    probe = Probe(["/plant/ground_truth", "/ftc_controller/reference"])
    rt = ["-p", "timing_mode:=realtime"]
    try:
        with Graph(tmp_path, ros_env) as graph:
            _start(graph, params, probe, {"velocity_observer": rt, "ftc_controller": rt,
                                   "plant_simulator": rt + ["-p", f"max_duration:={duration}"]})
            status = graph.wait("plant_simulator", timeout=60)
            assert status == 0, graph.nodes["plant_simulator"].tail()
            assert probe.settle()   # what the controller sent before it is stopped
            log = graph.nodes["plant_simulator"].log_path.read_text()
            codes = graph.stop()
        assert set(codes.values()) == {0}
    finally:
        probe.close()
    ts, q = probe.arrays("/plant/ground_truth", "position")
    assert ts.size > 0 and np.all(np.isfinite(q))
    skip_if_late(log)
    rs, qd = probe.arrays("/ftc_controller/reference", "position")
    common, iq, ir = np.intersect1d(ts, rs, return_indices=True)
    t = common * 1e-9
    assert t[-1] > duration - 0.5
    live = np.sqrt(np.mean((q[iq] - qd[ir])[t >= 1.0] ** 2, axis=0))
    ref = simulate(load_scenario_with(params), duration)
    lock = np.sqrt(np.mean((ref.q - ref.qd)[ref.t >= 1.0] ** 2, axis=0))
    assert np.all(live <= 1.5 * lock), (live, lock)
