"""``ftc demo``: the README's main command in a short form, and a node dying mid-run (issue 5)."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

pytestmark = pytest.mark.slow

CONTRACT = {
    "/joint_states": "sensor_msgs/msg/JointState",
    "/plant/ground_truth": "sensor_msgs/msg/JointState",
    "/velocity_observer/joint_states": "sensor_msgs/msg/JointState",
    "/ftc_controller/torque": "sensor_msgs/msg/JointState",
    "/ftc_controller/reference": "sensor_msgs/msg/JointState",
    "/clock": "rosgraph_msgs/msg/Clock",
}
SCENARIOS = ["ftc_state", "oftc1", "oftc2", "fidc"]


def _ftc(args: list[str], env: dict, timeout: float = 400) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "ftc_control.cli.main", *args], env=env,
                          capture_output=True, text=True, timeout=timeout)


def _read_bag(bag: Path) -> dict[str, list]:
    """Every message, decoded by rosbags (an independent reader and CDR decoder)."""
    out: dict[str, list] = {}
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        for conn, _t, raw in reader.messages():
            out.setdefault(conn.topic, []).append(reader.deserialize(raw, conn.msgtype))
        out["__types__"] = [types]
    return out


def _recompute(msgs: dict[str, list], prefix: str, transient: float = 1.0) -> dict[str, dict]:
    """RMS/max tracking error, RMS velocity error, peak torque, from the raw messages."""
    def by_stamp(topic: str) -> dict[int, object]:
        d = {}
        for m in msgs[prefix + topic]:
            d[m.header.stamp.sec * 10**9 + m.header.stamp.nanosec] = m
        return d
    gt, ref, est = (by_stamp(t) for t in ("/plant/ground_truth", "/ftc_controller/reference",
                                          "/velocity_observer/joint_states"))
    stamps = sorted(set(gt) & set(ref) & set(est))
    t = np.array(stamps) * 1e-9
    q = np.array([gt[s].position for s in stamps])
    v = np.array([gt[s].velocity for s in stamps])
    qd = np.array([ref[s].position for s in stamps])
    p2 = np.array([est[s].velocity for s in stamps])
    tail = t >= t[0] + transient
    names = list(gt[stamps[0]].name)
    e = q - qd
    return {n: {"rms_tracking_error_rad": float(np.sqrt(np.mean(e[tail, j] ** 2))),
                "max_tracking_error_rad": float(np.abs(e[tail, j]).max()),
                "rms_velocity_error_rad_s": float(np.sqrt(np.mean((p2 - v)[tail, j] ** 2))),
                "peak_torque_nm": float(np.abs([gt[s].effort[j] for s in stamps]).max())}
            for j, n in enumerate(names)}


def _check_png(path: Path) -> None:
    import matplotlib.image as mpimg
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", path
    img = mpimg.imread(path)
    assert img.shape[0] > 200 and img.shape[1] > 400
    assert img.std() > 0.01  # not a blank canvas


def test_readme_demo_short(tmp_path: Path, ros_env: dict) -> None:
    """`ftc demo` (all scenarios, each under its own namespace), shortened to 1.2 s each."""
    out = tmp_path / "demo"
    r = _ftc(["demo", "--duration", "1.2", "--output", str(out), "--no-sensitivity"], ros_env)
    assert r.returncode == 0, r.stderr[-3000:]
    msgs = _read_bag(out / "bag")
    types = msgs.pop("__types__")[0]
    metrics = json.loads((out / "metrics.json").read_text())
    for name in SCENARIOS:
        for topic, msgtype in CONTRACT.items():
            assert types.get(f"/{name}{topic}") == msgtype, (name, topic, sorted(types))
        n = len(msgs[f"/{name}/plant/ground_truth"])
        assert n >= 1201                     # 0 ... 1.2 s at 1 kHz
        m = metrics["scenarios"][name]["joints"]
        again = _recompute(msgs, f"/{name}")
        for joint, row in again.items():
            for key, value in row.items():
                assert np.isfinite(m[joint][key])
                assert m[joint][key] == pytest.approx(value, rel=1e-9, abs=1e-12), (name, key)
    report = (out / "report.md").read_text()
    assert "does not hold" in report or "holds" in report
    # the shipped layouts for this bag plot series it has (README: Foxglove, PlotJuggler)
    from ftc_testing.layout_check import foxglove_problems, plotjuggler_problems
    layouts = Path(__file__).resolve().parents[2] / "layouts"
    assert foxglove_problems(layouts / "demo_all.foxglove.json", msgs) == []
    assert plotjuggler_problems(layouts / "demo_all.plotjuggler.xml", msgs) == []
    pngs = sorted(out.glob("*.png"))
    assert len(pngs) == 4 * 4 + 3                # velocity, error, torque, arm; comparisons
    for p in pngs:
        _check_png(p)
    # each namespace's /tf: both arms, under its prefix, equal to FK of what was recorded
    from ftc_testing.tf_check import check_bag_tf
    for name in SCENARIOS:
        counts = check_bag_tf(out / "bag", f"/{name}/plant/ground_truth",
                              f"/{name}/ftc_controller/reference", ns=f"/{name}")
        assert counts["plant"] >= 2 * 60 and counts["reference"] >= 2 * 60, (name, counts)


def test_single_scenario_demo_uses_the_contract_topics(tmp_path: Path, ros_env: dict) -> None:
    out = tmp_path / "one"
    r = _ftc(["demo", "--scenario", "oftc2", "--duration", "0.6", "--output", str(out),
              "--no-sensitivity", "--quiet"], ros_env)
    assert r.returncode == 0, r.stderr[-3000:]
    msgs = _read_bag(out / "bag")
    types = msgs.pop("__types__")[0]
    for topic, msgtype in CONTRACT.items():
        assert types.get(topic) == msgtype
    # the live graph in lockstep is the offline simulation
    from ftc_control.core.simulation.scenario import load_scenario_with, scenario_path
    from ftc_control.core.simulation.closed_loop import simulate
    ref = simulate(load_scenario_with(scenario_path("oftc2")), 0.6)
    q = np.array([m.position for m in sorted(msgs["/plant/ground_truth"],
                                             key=lambda m: (m.header.stamp.sec, m.header.stamp.nanosec))])
    _, first = np.unique([m.header.stamp.nanosec + 10**9 * m.header.stamp.sec
                          for m in sorted(msgs["/plant/ground_truth"],
                                          key=lambda m: (m.header.stamp.sec, m.header.stamp.nanosec))],
                         return_index=True)
    np.testing.assert_allclose(q[first], ref.q, atol=1e-9)
    # independently of rosbags: mcap with mcap-ros2-support decodes the same messages
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    seen: dict[str, list] = {}
    for path in sorted((out / "bag").glob("*.mcap")):
        with open(path, "rb") as f:
            for _schema, channel, _message, msg in make_reader(
                    f, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
                seen.setdefault(channel.topic, []).append(msg)
    assert {t: len(v) for t, v in seen.items()} == {t: len(v) for t, v in msgs.items()}
    for a, b in zip(seen["/velocity_observer/joint_states"], msgs["/velocity_observer/joint_states"]):
        assert list(a.velocity) == list(b.velocity) and list(a.name) == list(b.name)
    # an existing output is refused, nothing overwritten
    before = sorted(p.name for p in (out / "bag").iterdir())
    r2 = _ftc(["demo", "--scenario", "oftc2", "--duration", "0.2", "--output", str(out)], ros_env)
    assert r2.returncode == 2 and "exists already" in r2.stderr
    assert sorted(p.name for p in (out / "bag").iterdir()) == before


def _children(pid: int) -> list[int]:
    kids: list[int] = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        text = (task / "children").read_text().split()
        kids += [int(x) for x in text]
    return kids


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return ""


def test_a_dying_node_stops_the_demo(tmp_path: Path, ros_env: dict) -> None:
    out = tmp_path / "dies"
    proc = subprocess.Popen([sys.executable, "-m", "ftc_control.cli.main", "demo", "--scenario",
                             "oftc1", "--duration", "60", "--output", str(out)], env=ros_env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    victim = None
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and victim is None:
            kids = _children(proc.pid)
            plant = [k for k in kids if "nodes.plant_simulator" in _cmdline(k)]
            obs = [k for k in kids if "nodes.velocity_observer" in _cmdline(k)]
            if plant and obs:
                time.sleep(1.0)   # let the loop run
                victim = obs[0]
                others = [k for k in kids if k != victim]
                os.kill(victim, signal.SIGKILL)
            time.sleep(0.2)
        assert victim is not None, "the demo never started its nodes"
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 1
    assert "velocity_observer" in err and "died" in err, err[-2000:]
    for k in others:
        assert not Path(f"/proc/{k}").exists() or "ftc_control" not in _cmdline(k), k


@pytest.mark.parametrize("latency, expected", [
    (None, []),
    ({}, []),
    ({"oftc1": {"p50_ms": 0.4, "p99_ms": 0.9, "late_share": 0.002}}, []),
    ({"oftc1": {"p50_ms": 0.4, "p99_ms": 0.9, "late_share": 0.05}}, []),      # at the limit
    ({"oftc1": {"p50_ms": 0.4, "p99_ms": 0.9, "late_share": float("nan")}}, []),
    ({"oftc1": {"p50_ms": 1.17, "p99_ms": 4.45, "late_share": 0.5258},
      "fidc": {"p50_ms": 0.3, "p99_ms": 0.6, "late_share": 0.0}},
     ["oftc1: the realtime loop ran late in 52.6 % of its periods (latency p50 1.17 ms, "
      "p99 4.45 ms)"]),
])
def test_late_realtime_loops_are_named(latency, expected) -> None:
    from ftc_control.cli.demo import late_warnings

    got = late_warnings(latency)
    assert len(got) == len(expected)
    for text, start in zip(got, expected):
        assert text.startswith(start) and "did not keep the rate" in text


def test_managed_demo_brings_the_graph_up_in_order(tmp_path: Path, ros_env: dict) -> None:
    """`ftc demo --managed`: the nodes start unconfigured; the supervisor configures all
    three, activates the plant and the observer, and the controller only after the
    observer's residual bound held; every transition is in its log with a duration, and the
    run is the one `ftc demo` gives without --managed (lockstep: the same metrics as the
    offline simulation of the same file)."""
    out = tmp_path / "managed"
    r = _ftc(["demo", "--managed", "--scenario", "oftc1", "--duration", "0.4", "--output",
              str(out), "--no-sensitivity"], ros_env)
    assert r.returncode == 0, r.stderr[-3000:]
    lines = (out / "logs" / "supervisor.log").read_text().splitlines()
    steps = [(line.split("] ", 1)[1].split(":")[0], line.split(": ")[1]) for line in lines
             if " -> " in line]
    assert steps == [("/plant_simulator", "configure"), ("/velocity_observer", "configure"),
                     ("/ftc_controller", "configure"), ("/plant_simulator", "activate"),
                     ("/velocity_observer", "activate"), ("/ftc_controller", "activate")], lines
    settled = next(i for i, line in enumerate(lines) if "the observer has settled" in line)
    activated = next(i for i, line in enumerate(lines) if "/ftc_controller: activate" in line)
    assert settled < activated
    assert all(" in " in line and line.rstrip().endswith(" s") for line in lines if " -> " in line)
    assert "ftc demo --managed: /ftc_controller: activate: inactive -> active in" in r.stderr
    for node in ("plant_simulator", "velocity_observer", "ftc_controller"):
        assert "unconfigured (autostart false)" in (out / "logs" / f"oftc1.{node}.log").read_text()
    from ftc_control.core.simulation.closed_loop import simulate
    from ftc_control.core.simulation.scenario import load_scenario_with, scenario_path
    ref = simulate(load_scenario_with(scenario_path("oftc1")), 0.4)
    msgs = _read_bag(out / "bag")
    by_stamp = {m.header.stamp.sec * 10**9 + m.header.stamp.nanosec: m.position
                for m in msgs["/plant/ground_truth"]}
    q = np.array([by_stamp[s] for s in sorted(by_stamp)])
    np.testing.assert_allclose(q, ref.q, atol=1e-9)
    assert "/diagnostics" in msgs and "## Health (/diagnostics)" in (out / "report.md").read_text()
