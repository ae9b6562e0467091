"""Test helper: lifecycle node processes and the test's peer that drives them.

:class:`Peer` starts node processes (``autostart: false`` unless the params say otherwise)
with a params file of the test's, and serves a rclpy node on the test's domain from which
:class:`ftc_control.nodes.lifecycle_client.LifecycleClient` calls their lifecycle services.
"""
from __future__ import annotations

import subprocess
import time
from pathlib import Path
from typing import Any, Callable

import rclpy
import yaml
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy

from ftc_control.nodes.lifecycle_client import LifecycleClient
from ftc_testing.node_harness import STARTED, node_command, node_env
from ftc_testing.startup import wait_started

JOINTS = ["joint1", "joint2"]
QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)


class Peer:
    """The test's rclpy node on the test's domain, and the node processes it started."""

    def __init__(self, domain: int, workdir: Path) -> None:
        self.domain, self.workdir = domain, workdir
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=domain, args=[])
        self.node = rclpy.create_node("lifecycle_test_peer", context=self.ctx)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.procs: dict[str, subprocess.Popen] = {}
        self.received: dict[str, list[tuple[float, Any]]] = {}

    def start(self, node: str, params: dict[str, Any], *extra: str) -> LifecycleClient:
        path = self.workdir / f"{node}.yaml"
        path.write_text(yaml.safe_dump({"/**": {"ros__parameters": {"joints": JOINTS}},
                                        node: {"ros__parameters": {"autostart": False,
                                                                   **params}}}))
        log = open(self.workdir / f"{node}.log", "wb")
        proc = subprocess.Popen(node_command(node, "--params-file", str(path), *extra),
                                env=node_env(self.domain), stdout=log,
                                stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
        STARTED.append(proc)
        self.procs[node] = proc
        client = LifecycleClient(self.node, self.executor, f"/{node}")
        ok = wait_started(lambda: client.wait(0.05), [proc])
        assert ok, f"{node} did not come up:\n{self.log(node)}"
        return client

    def log(self, node: str) -> str:
        return (self.workdir / f"{node}.log").read_text(errors="replace")

    def listen(self, topic: str, msg_type: Any, qos: Any = QOS) -> list[tuple[float, Any]]:
        got: list[tuple[float, Any]] = []
        self.received[topic] = got
        self.node.create_subscription(msg_type, topic,
                                      lambda m: got.append((time.monotonic(), m)), qos)
        return got

    def spin_until(self, cond: Callable[[], bool], timeout: float) -> bool:
        end = time.monotonic() + timeout
        while not cond():
            if time.monotonic() > end:
                return False
            self.executor.spin_once(timeout_sec=0.01)
        return True

    def spin(self, seconds: float) -> None:
        self.spin_until(lambda: False, seconds)

    def call(self, future: Any, timeout: float = 30.0) -> Any:
        assert self.spin_until(future.done, timeout), "no answer"
        return future.result()

    def close(self) -> dict[str, int]:
        codes = {}
        for name, proc in self.procs.items():
            if proc.poll() is None:
                proc.send_signal(2)
            try:
                codes[name] = proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()
                codes[name] = proc.wait()
        self.executor.shutdown(timeout_sec=0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)
        return codes
