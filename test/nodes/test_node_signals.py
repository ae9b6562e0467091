"""The three control nodes as processes: refusing a bad params file, idling, ending on signals.

* An invalid params file stops the node at start: exit status 2, and the error names the
  parameter (a table of cases across the three nodes; the processes of the table run in
  parallel, once per module).
* SIGINT and SIGTERM each end each node within 2 s with exit status 0, and the process is gone.
  An idle node (nothing to answer) uses little CPU: a node that spins at full CPU is a bug.
"""
from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path
from typing import Any, Iterator

import pytest
import yaml

from ftc_testing.domains import claim_domain_id
from ftc_control.core.simulation.scenario import config_dir
from ftc_testing.node_harness import node_command, node_env
from ftc_testing.startup import cpu_seconds

pytestmark = pytest.mark.slow

def children_of(pid: int) -> list[int]:
    out = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as f:
                    if int(f.read().rsplit(")", 1)[1].split()[1]) == pid:
                        out.append(int(entry))
            except (OSError, IndexError, ValueError):
                continue
    return out


def pid_gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


# --------------------------------------------------------------------------- bad params files

# (node, its ros__parameters, the parameter the error must name)
BAD_PARAMS: list[tuple[str, dict[str, Any], str]] = [
    ("ftc_controller", {"law": "pid"}, "law"),
    ("ftc_controller", {"k1": [-50.0, 50.0]}, "k1"),
    ("ftc_controller", {"k1": "high"}, "k1"),
    ("ftc_controller", {"k2": [50.0]}, "k2"),
    ("ftc_controller", {"alpha": 1.0}, "alpha"),
    ("ftc_controller", {"law": "ftc_state", "velocity_source": "observer"}, "velocity_source"),
    ("ftc_controller", {"joints": ["joint1", "joint1"]}, "joints"),
    ("velocity_observer", {"observer_type": "luenberger"}, "observer_type"),
    ("velocity_observer", {"beta1": 0.6, "beta2": 0.4}, "beta1"),    # (27): β1 = (1 + β2)/2
    ("velocity_observer", {"l1": [30.0, 50.0, 10.0]}, "l1"),
    ("velocity_observer", {"max_gap": -1.0}, "max_gap"),
    ("plant_simulator", {"rate_hz": 0.0}, "rate_hz"),
    ("plant_simulator", {"timing_mode": "fast"}, "timing_mode"),
    ("plant_simulator", {"model": {"inertia": [0.04, 0.003]}}, "model.inertia"),
    ("plant_simulator", {"joints": ["a", "b", "c"]}, "joints"),      # (49) has 2 joints
    # URDF models (issue 10): refused at start, naming the culprit
    ("plant_simulator", {"urdf_path": "no_such_robot.urdf"}, "urdf_path"),
    ("plant_simulator", {"robot_description": "<robot><link"}, "robot_description"),
    ("ftc_controller", {"urdf_path": str(config_dir() / "two_link.urdf"),
                        "joints": ["joint1", "joint9"]}, "joints"),
    ("plant_simulator", {"urdf_path": str(config_dir() / "two_link.urdf"),
                         "model": {"payload": {"link": "gripper", "mass": 1.0}}},
     "model.payload.link"),
    ("velocity_observer", {"urdf_path": str(config_dir() / "two_link.urdf"),
                           "nominal_model": {"payload": {
                               "link": "link2", "mass": 1.0,
                               "inertia": [float("nan"), 0.0, 0.0, 1.0, 0.0, 1.0]}}},
     "nominal_model.payload.inertia"),
]
BAD_IDS = [f"{node}-{culprit}-{i}" for i, (node, _, culprit) in enumerate(BAD_PARAMS)]


@pytest.fixture(scope="module")
def refusals(tmp_path_factory: pytest.TempPathFactory) -> Iterator[list[tuple[int, str, float]]]:
    """Start every case of BAD_PARAMS at once; (exit status, output, seconds) of each."""
    domain, fd = claim_domain_id()
    work = tmp_path_factory.mktemp("bad_params")
    procs = []
    try:
        for i, (node, values, _) in enumerate(BAD_PARAMS):
            path = work / f"case{i}.yaml"
            path.write_text(yaml.safe_dump({node: {"ros__parameters": values}}))
            procs.append((time.monotonic(), subprocess.Popen(
                node_command(node, "--params-file", str(path)),
                env=node_env(domain), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL, text=True)))
        results = []
        for t0, proc in procs:
            try:
                out, _ = proc.communicate(timeout=60)
            except subprocess.TimeoutExpired:
                proc.kill()
                out, _ = proc.communicate()
            results.append((proc.returncode, out, time.monotonic() - t0))
        yield results
    finally:
        for _, proc in procs:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        os.close(fd)


@pytest.mark.parametrize("case", range(len(BAD_PARAMS)), ids=BAD_IDS)
def test_invalid_params_file_stops_the_node_naming_the_parameter(
        refusals: list[tuple[int, str, float]], case: int) -> None:
    node, values, culprit = BAD_PARAMS[case]
    code, out, _ = refusals[case]
    assert code == 2, f"{node} {values}: exit status {code}\n{out}"
    assert f"error: parameter '{culprit}'" in out, out
    assert "Traceback" not in out, out


# --------------------------------------------------------------------------- signals

# name -> (node, extra --ros-args, checked for idle CPU)
SIGNAL_NODES: dict[str, tuple[str, list[str], bool]] = {
    "plant_lockstep": ("plant_simulator", [], True),
    "plant_realtime": ("plant_simulator", ["-p", "timing_mode:=realtime"], False),
    "observer_ur10e": ("velocity_observer",
                       ["--params-file", str(config_dir() / "ur10e_observer.yaml")], True),
    "observer_oftc1": ("velocity_observer",
                       ["--params-file", str(config_dir() / "oftc1.yaml")], True),
    "controller_oftc1": ("ftc_controller",
                         ["--params-file", str(config_dir() / "oftc1.yaml")], True),
}
IDLE_CPU_SHARE = 0.20


@pytest.mark.wallclock
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_signal_ends_each_node_within_2_s_with_status_0(sig: int, ros_env: dict[str, str],
                                                        tmp_path: Path) -> None:
    """Each node in a namespace of its own (they do not talk to each other); the plant in
    realtime mode is busy by design (a 1 kHz timer) and only has to stop."""
    env = dict(ros_env, RCUTILS_LOGGING_BUFFERED_STREAM="0")
    procs: dict[str, subprocess.Popen] = {}
    logs: dict[str, Path] = {}
    try:
        for name, (node, extra, _) in SIGNAL_NODES.items():
            logs[name] = tmp_path / f"{name}.log"
            with open(logs[name], "wb") as log:
                procs[name] = subprocess.Popen(
                    node_command(node, "-r", f"__ns:=/{name}", *extra), env=env, stdout=log,
                    stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
        deadline = time.monotonic() + 30.0
        for name, (node, _, _) in SIGNAL_NODES.items():     # built: the start-up line is out
            while f"]: {node}: " not in logs[name].read_text(errors="replace"):
                assert procs[name].poll() is None, logs[name].read_text()
                assert time.monotonic() < deadline, f"{name} did not start"
                time.sleep(0.05)
        time.sleep(0.5)                                    # into the spin loop
        cpu0 = {n: cpu_seconds(p.pid) for n, p in procs.items()}
        t0 = time.monotonic()
        time.sleep(1.0)
        wall = time.monotonic() - t0
        share = {n: (cpu_seconds(p.pid) - cpu0[n]) / wall for n, p in procs.items()}
        print("CPU share over 1 s:", {n: round(v, 3) for n, v in share.items()})
        for name, (_, _, idle) in SIGNAL_NODES.items():
            assert children_of(procs[name].pid) == [], f"{name} started child processes"
            if idle:
                assert share[name] < IDLE_CPU_SHARE, \
                    f"{name}: {100 * share[name]:.0f} % of a core while idle (busy spinning?)"

        sent = {}
        for name, proc in procs.items():
            proc.send_signal(sig)
            sent[name] = time.monotonic()
        for name, proc in procs.items():
            try:
                code = proc.wait(timeout=max(0.0, sent[name] + 2.0 - time.monotonic()))
            except subprocess.TimeoutExpired:
                pytest.fail(f"{name} still running 2 s after {signal.Signals(sig).name} "
                            f"({100 * share[name]:.0f} % CPU before):\n"
                            f"{logs[name].read_text()[-2000:]}")
            text = logs[name].read_text(errors="replace")
            assert code == 0, f"{name}: exit status {code}\n{text}"
            assert "Traceback" not in text, text
            assert pid_gone(proc.pid)
            print(f"{name}: exit 0 after {time.monotonic() - sent[name]:.2f} s")
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                proc.kill()
                proc.wait()
