"""/diagnostics of the control nodes, recorded by bag_recorder and decoded with rosbags.

A realtime loop at 100 Hz (plant and controller (17) on the measured velocity, both autostart)
runs while the test forces, one after the other: torque saturation (a tiny ``max_effort``,
set live), late periods (the controller stopped with SIGSTOP for 0.6 s), and commands
stopped (the controller deactivated through lifecycle_msgs). The recorder records
``/diagnostics``; the bag is read back with rosbags' deserializer
(:func:`ftc_control.report.health.decode_diagnostics`) and each condition must show as the
level and the key/values :mod:`ftc_control.core.diagnostics` states, in that order.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient

from ftc_control.bags.reader import BagReader
from ftc_control.core import diagnostics as dg
from ftc_control.report.health import decode_diagnostics, health_rows
from ftc_testing.node_harness import STARTED, node_env
from ftc_testing.lifecycle_rig import Peer

pytestmark = [pytest.mark.slow, pytest.mark.wallclock]


def _statuses(bag: Path) -> list[tuple[float, str, int, str, dict[str, str]]]:
    """(log time s, name, level, message, key/values) of every status in the bag."""
    out = []
    with BagReader(bag) as reader:
        for _names, logs, datas in reader.batches(["/diagnostics"]):
            for log, data in zip(logs, datas):
                for st in decode_diagnostics(bytes(data)).status:
                    out.append((log * 1e-9, st.name, int(st.level), st.message,
                                {kv.key: kv.value for kv in st.values}))
    return sorted(out, key=lambda r: r[0])


def test_levels_follow_forced_conditions(ros_domain: int, tmp_path: Path) -> None:
    peer = Peer(ros_domain, tmp_path)
    bag = tmp_path / "bag"
    rec_log = open(tmp_path / "bag_recorder.log", "wb")
    recorder = subprocess.Popen(
        [sys.executable, "-m", "ftc_control.nodes.bag_recorder", "-o", str(bag),
         "/diagnostics"], env=node_env(ros_domain), stdout=rec_log, stderr=subprocess.STDOUT,
        stdin=subprocess.DEVNULL)
    STARTED.append(recorder)
    marks: dict[str, float] = {}
    try:
        common = {"timing_mode": "realtime", "rate_hz": 100.0, "autostart": True}
        peer.start("plant_simulator", {**common, "publish_velocity": True})
        ctl = peer.start("ftc_controller", {**common, "law": "ftc_state",
                                            "velocity_source": "measured",
                                            "reference_type": "trajectory"})
        params = AsyncParameterClient(peer.node, "ftc_controller")
        assert params.wait_for_services(timeout_sec=30.0)
        health: list[tuple[float, str, int, dict[str, str]]] = []
        from diagnostic_msgs.msg import DiagnosticArray
        peer.node.create_subscription(
            DiagnosticArray, "/diagnostics",
            lambda m: health.extend((time.monotonic(), s.name, s.level[0] if isinstance(
                s.level, bytes) else int(s.level), {kv.key: kv.value for kv in s.values})
                for s in m.status), 100)

        def plant_ok() -> bool:
            return any(n == "/plant_simulator" and lv == dg.OK and kv.get("lifecycle_state")
                       == "active" and float(kv.get("loop_rate_hz", "0")) > 50 for _, n, lv, kv
                       in health)
        assert peer.spin_until(plant_ok, 60.0), (health[-6:], peer.log("plant_simulator"))
        marks["saturation"] = time.monotonic()
        (res,) = peer.call(params.set_parameters(
            [Parameter("max_effort", value=[1e-3, 1e-3])])).results
        assert res.successful, res.reason
        # hold away from where it is: a trajectory would be simplest, the hold of a moving
        # arm saturates too; the tiny limit saturates whatever the error is not zero
        peer.spin(2.5)
        (res,) = peer.call(params.set_parameters(
            [Parameter("max_effort", value=[100.0, 100.0])])).results
        assert res.successful
        peer.spin(1.5)
        marks["late"] = time.monotonic()
        for _ in range(2):
            os.kill(peer.procs["ftc_controller"].pid, signal.SIGSTOP)
            time.sleep(0.6)
            os.kill(peer.procs["ftc_controller"].pid, signal.SIGCONT)
            peer.spin(0.6)
        peer.spin(1.5)
        marks["stopped"] = time.monotonic()
        assert ctl.change("deactivate")[0]
        peer.spin(3.0)
    finally:
        codes = peer.close()
        recorder.send_signal(signal.SIGINT)
        assert recorder.wait(timeout=30) == 0, (tmp_path / "bag_recorder.log").read_text()
        rec_log.close()
    assert codes == {"plant_simulator": 0, "ftc_controller": 0}, codes

    st = _statuses(bag)
    assert st, "no /diagnostics in the bag"
    # the bag's log times are wall clock (ns since the epoch): the marks go over by offset
    offset = time.time() - time.monotonic()
    at = {k: v + offset for k, v in marks.items()}

    def where(name: str, t0: float, t1: float) -> list[tuple[int, str, dict[str, str]]]:
        return [(lv, msg, kv) for t, n, lv, msg, kv in st if n == name and t0 <= t < t1]

    ctl_sat = where("/ftc_controller", at["saturation"], at["late"])
    assert any(lv in (dg.WARN, dg.ERROR) and "saturated" in msg
               and int(kv["saturation_count"]) > 0 for lv, msg, kv in ctl_sat), ctl_sat
    plant_late = where("/plant_simulator", at["late"], at["stopped"])
    assert any(lv == dg.ERROR and "late periods" in msg and float(kv["late_share"]) >= 0.1
               for lv, msg, kv in plant_late), plant_late
    plant_stop = where("/plant_simulator", at["stopped"] + 1.2, float("inf"))
    assert plant_stop and all(lv == dg.ERROR and "no command" in msg
                              for lv, msg, kv in plant_stop), plant_stop
    ctl_stop = where("/ftc_controller", at["stopped"] + 1.2, float("inf"))
    assert ctl_stop and all(kv["lifecycle_state"] == "inactive" and lv == dg.OK
                            for lv, msg, kv in ctl_stop), ctl_stop
    before = where("/plant_simulator", 0.0, at["saturation"])
    assert any(lv == dg.OK for lv, _, _ in before), before
    rows = {r.name: r for r in health_rows(
        (int(t * 1e9), b) for t, b in _raw(bag))}
    assert rows["/plant_simulator"].worst == dg.ERROR
    assert rows["/ftc_controller"].states[-1] == "inactive"


def _raw(bag: Path) -> list[tuple[float, bytes]]:
    out: list[tuple[float, Any]] = []
    with BagReader(bag) as reader:
        for _names, logs, datas in reader.batches(["/diagnostics"]):
            out += [(log * 1e-9, bytes(d)) for log, d in zip(logs, datas)]
    return out


def test_params_are_in_the_tables() -> None:
    """autostart and the controller's deactivation command are table rows (scenario.py)."""
    from ftc_control.core.simulation.scenario import TABLES
    for node in TABLES:
        spec = next(s for s in TABLES[node] if s.name == "autostart")
        assert spec.default is True and spec.extra.get("scope") == "process"
    names = {s.name for s in TABLES["ftc_controller"]}
    assert {"timeout_behavior", "timeout_bandwidth"} <= names
