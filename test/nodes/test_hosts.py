"""The loop across hosts (issue 13): network namespaces joined by veth links (tools/hosts.py).

Needs root (CAP_NET_ADMIN): skipped otherwise, saying so. Every namespace and link a test makes
is gone when it ends, whatever happened (checked).
"""
from __future__ import annotations

import os
import re
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from ftc_control.cli.launch import Graph
from ftc_control.core.simulation.scenario import load_scenario_with, scenario_path
from ftc_control.core.simulation.closed_loop import simulate
from ftc_testing.startup import wait_started

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools"))
from hosts import Hosts, can_make_hosts, host_env, namespaces  # noqa: E402

pytestmark = pytest.mark.slow
OK, WHY = can_make_hosts()
needs_hosts = pytest.mark.skipif(not OK, reason=f"network namespaces: {WHY}")

MODS = {n: f"ftc_control.nodes.{n}" for n in ("velocity_observer", "ftc_controller",
                                             "plant_simulator", "bag_recorder")}


@pytest.fixture
def hosts(ros_domain: int):  # noqa: ANN201
    # the domain id (claimed by the fixture) also keeps the subnets of parallel runs apart
    net = 100 + ros_domain
    with Hosts(["plant", "ctl", "rec"], net) as h:
        yield h
    left = [ns for ns in namespaces() if ns.startswith(f"ftc-{net}-")]
    assert not left, f"namespaces left behind: {left}"


def _bag_rows(bag: Path) -> dict[str, dict[int, object]]:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    out: dict[str, dict[int, object]] = {}
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        for con, _, raw in reader.messages():
            msg = reader.deserialize(raw, con.msgtype)
            if hasattr(msg, "header"):
                s = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
                out.setdefault(con.topic, {})[s] = msg
    return out


def _start(graph: Graph, hosts: Hosts, ros: list[str], plant_extra: list[str],
           bag: Path) -> None:
    graph.start("bag_recorder", MODS["bag_recorder"],
                ["-o", str(bag), "--exclude", r"(^|/)(rosout|parameter_events)$"],
                prefix=hosts.command("rec", []))
    for n in ("velocity_observer", "ftc_controller"):
        graph.start(n, MODS[n], ros, prefix=hosts.command("ctl", []))
    time.sleep(3.0)   # discovery across the hosts
    graph.start("plant_simulator", MODS["plant_simulator"],
                ros + plant_extra + ["-p", "wait_for_nodes:=[bag_recorder,"
                                           "velocity_observer@joint_states]"],
                prefix=hosts.command("plant", []))


@needs_hosts
@pytest.mark.parametrize("discovery", ["subnet", "static_peers"])
def test_lockstep_across_hosts_equals_ftc_sim(hosts: Hosts, ros_domain: int, tmp_path: Path,
                                              discovery: str) -> None:
    """Plant on one host, observer and controller on another, recorder on a third: the bag
    equals ``ftc sim`` of the same file to 1e-9. Discovery by multicast on the subnet, or,
    as on a network without multicast, LOCALHOST with every other host in ROS_STATIC_PEERS."""
    duration = 0.5
    env = host_env(domain=ros_domain)
    if discovery == "static_peers":
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        env["ROS_STATIC_PEERS"] = ";".join(hosts.address(n) for n in hosts.names)
    params = str(scenario_path("oftc1"))
    with Graph(tmp_path / "logs", env) as graph:
        _start(graph, hosts, ["--ros-args", "--params-file", params],
               ["-p", f"max_duration:={duration}"], tmp_path / "bag")
        assert graph.wait("plant_simulator", 120) == 0, graph.nodes["plant_simulator"].tail()
        codes = graph.stop()
    assert set(codes.values()) == {0}, codes
    ref = simulate(load_scenario_with(params), duration)
    rows = _bag_rows(tmp_path / "bag")
    stamps = ref.stamp_ns.tolist()
    gt = rows["/plant/ground_truth"]
    est = rows["/velocity_observer/joint_states"]
    tau = rows["/ftc_controller/torque"]
    assert set(stamps) <= set(gt) and set(stamps) <= set(est)
    for k, s in enumerate(stamps):
        np.testing.assert_allclose(gt[s].position, ref.q[k], rtol=0, atol=1e-9)
        np.testing.assert_allclose(gt[s].velocity, ref.v[k], rtol=0, atol=1e-9)
        np.testing.assert_allclose(est[s].velocity, ref.p2[k], rtol=0, atol=1e-9)
        if k + 1 < len(stamps):
            np.testing.assert_allclose(tau[s].effort, ref.tau[k], rtol=0, atol=1e-9)
    log = (tmp_path / "logs" / "bag_recorder.log").read_text()
    assert "nothing missed" in log, log[-2000:]


@pytest.mark.wallclock
@needs_hosts
def test_a_cut_link_stops_the_arm_safely_and_the_loop_resumes(hosts: Hosts, ros_domain: int,
                                                             tmp_path: Path) -> None:
    """Realtime across the hosts; the controller's link is down for 0.5 s. The plant applies
    its hold within command_timeout (+ a few periods) of the last command, bounds the motion,
    and takes the commands again when the link is back; no node crashes or is restarted; the
    recorder keeps what it got and says which stamps of the controller's topics it missed."""
    params = str(scenario_path("oftc1"))
    env = host_env(domain=ros_domain)
    ros = ["--ros-args", "--params-file", params, "-p", "timing_mode:=realtime",
           "-p", "realtime_priority:=0"]
    with Graph(tmp_path / "logs", env) as graph:
        _start(graph, hosts, ros, ["-p", "max_duration:=8.0"], tmp_path / "bag")
        # discovery across the hosts (its time depends on the machine), then a few seconds of
        # the loop: a cut before the loop runs tests nothing (seen in CI on a slow machine)
        plant_log = tmp_path / "logs" / "plant_simulator.log"
        assert wait_started(lambda: "the first sample goes out" in plant_log.read_text(),
                            [graph.nodes["plant_simulator"].proc]), plant_log.read_text()
        time.sleep(2.0)
        alive = {n: p.proc.poll() for n, p in graph.nodes.items()}
        assert all(v is None for v in alive.values()), alive
        hosts.cut("ctl", 0.5)
        assert graph.wait("plant_simulator", 60) == 0, graph.nodes["plant_simulator"].tail()
        codes = graph.stop()
    assert set(codes.values()) == {0}, codes
    plant = (tmp_path / "logs" / "plant_simulator.log").read_text()
    assert "holding the position where the commands stopped" in plant
    # one outage per hold, each said once and once more when commands are back. The cut is
    # the one long hold; a machine too slow for three UDP hops per millisecond (one seen in
    # CI: p50 3.3 ms, 97 % of the periods late) adds holds of a few periods of its own, which
    # is the timeout doing its job, not the fault under test
    starts = [float(x) for x in re.findall(r"no torque command for [0-9.]+ s \(> command_timeout"
                                           r" [0-9.]+ s\) at t = ([0-9.]+) s", plant)]
    holds = [float(x) for x in re.findall(r"commands are back after ([0-9.]+) s", plant)]
    assert starts and len(holds) == len(starts), plant[-3000:]
    cut = [(t, d) for t, d in zip(starts, holds) if d >= 0.3]
    assert len(cut) == 1, (starts, holds)
    assert all(d < 0.1 for d in holds if d < 0.3), holds
    t_stop, hold = cut[0]
    assert 0.4 < hold < 2.0, hold          # the 0.5 s cut, less the timeout, plus the resume
    rows = _bag_rows(tmp_path / "bag")
    gt = rows["/plant/ground_truth"]
    stamps = sorted(gt)
    assert len(stamps) == 8001                # the plant's own topics: nothing missed
    tau = rows["/ftc_controller/torque"]
    missing = [s for s in stamps if s not in tau]
    assert 400 < len(missing) < 2500, len(missing)   # the cut, 0.5 s (best effort: a loaded
    # machine loses more); then the loop runs again: from 0.5 s after the commands came back
    # on, the commands answer the samples
    resumed = (t_stop + hold + 0.5) * 1e9
    after = [s for s in stamps if s > resumed]
    assert len(after) > 500, (len(after), t_stop, hold)
    assert sum(s in tau for s in after) > 0.8 * len(after)
    rec = (tmp_path / "logs" / "bag_recorder.log").read_text()
    line = next((x for x in rec.splitlines() if "missed on '/ftc_controller/torque'" in x), "")
    runs = [int(n) for n in re.findall(r"\((\d+) samples\)", line)]
    total = re.search(r"(\d+) gaps?, (\d+) samples", line)
    # the recorder missed most of the cut's 0.5 s of torques (a reliable writer may deliver
    # part of its backlog after the link is back, splitting the run: seen on a loaded
    # machine), and no run longer than the plant's hold and a tenth of a second
    assert runs and total and int(total.group(2)) >= 300, (line, hold)
    assert max(runs) < (hold + 0.1) * 1000, (runs, hold, rec[-2000:])
    assert "missed on '/plant/ground_truth'" not in rec
    os.sync()
