"""Test helper: an in-process subscriber that collects JointState messages of the live graph."""
from __future__ import annotations

import subprocess
import threading
import time
from collections import defaultdict
from typing import Sequence

import numpy as np
import rclpy
from rclpy.context import Context
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from ftc_control.messages.joint_state import decode_joint_state
from ftc_control.nodes.runtime import FastSpinner

from ftc_testing.startup import wait_started

QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10000,
                 reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)


class Probe:
    """Collects decoded messages per topic, keyed by stamp (the last one per stamp wins)."""

    def __init__(self, topics: list[str]) -> None:
        self.ctx = Context()
        rclpy.init(context=self.ctx, args=[])
        self.node = rclpy.create_node("probe", context=self.ctx)
        self.data: dict[str, dict[int, object]] = defaultdict(dict)
        self.count: dict[str, int] = defaultdict(int)
        self.lock = threading.Lock()
        self.subs = [self.node.create_subscription(JointState, topic, self._cb(topic), QOS,
                                                   raw=True) for topic in topics]
        # the lockstep plant waits for its listeners on /clock too (wait_for_nodes)
        self.node.create_subscription(Clock, "/clock", lambda _data: None, QOS, raw=True)
        if "/joint_states" not in topics:
            self.node.create_subscription(JointState, "/joint_states", lambda _data: None, QOS,
                                          raw=True)
        # FastSpinner: rclpy's default executor falls behind a lockstep graph at 2,000+ steps/s
        # on 5 topics, and a reader further behind than the publishers' history (common.PUBLISH)
        # loses samples
        self.executor = FastSpinner(self.node)
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _cb(self, topic: str):  # noqa: ANN202
        def cb(data: bytes) -> None:
            msg = decode_joint_state(data)
            with self.lock:
                self.data[topic][msg.stamp_ns] = msg
                self.count[topic] += 1
        return cb

    def _spin(self) -> None:
        try:
            while self.ctx.ok():
                self.executor.spin_once(timeout_sec=0.05)
        except Exception:  # noqa: BLE001 - shutting down
            pass

    def wait_for(self, topic: str, n: int, timeout: float) -> bool:
        """Wait until ``n`` distinct stamps arrived on ``topic``."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self.lock:
                if len(self.data[topic]) >= n:
                    return True
            time.sleep(0.02)
        return False

    def settle(self, quiet: float = 0.5, timeout: float = 15.0) -> bool:
        """Wait until nothing new has arrived for ``quiet`` seconds: on a loaded machine the
        probe may still be working through what the graph sent when the plant ended."""
        deadline = time.monotonic() + timeout
        with self.lock:
            last = dict(self.count)
        since = time.monotonic()
        while time.monotonic() < deadline:
            time.sleep(0.05)
            with self.lock:
                now = dict(self.count)
            if now != last:
                last, since = now, time.monotonic()
            elif time.monotonic() - since >= quiet:
                return True
        return False

    def wait_matched(self, topics: list[str], timeout: float | None = None,
                     procs: Sequence[subprocess.Popen] = ()) -> bool:
        """Wait until the probe's subscriptions to ``topics`` see a publisher: ``timeout`` s,
        or, given the publishing node processes ``procs``, until their start-up outlasts
        :mod:`ftc_testing.startup`'s deadlines (CPU time, not wall time)."""
        subs = [s for s in self.subs if s.topic_name in topics]

        def matched() -> bool:
            return all(s.get_publisher_count() > 0 for s in subs)

        if procs:
            return wait_started(matched, procs)
        assert timeout is not None, "give a timeout or the processes"
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if matched():
                return True
            time.sleep(0.05)
        return False

    def wait_edges(self, edges: dict[str, list[str]], timeout: float) -> bool:
        """Wait until each listed node has subscribed to its topic (graph view)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if all(set(nodes) <= {i.node_name for i in
                                  self.node.get_subscriptions_info_by_topic(topic)}
                   for topic, nodes in edges.items()):
                time.sleep(0.3)
                return True
            time.sleep(0.05)
        return False

    def arrays(self, topic: str, field: str) -> tuple[np.ndarray, np.ndarray]:
        """(stamps_ns, values (N, n)) of one field, sorted by stamp."""
        with self.lock:
            items = sorted(self.data[topic].items())
        stamps = np.array([s for s, _ in items], dtype=np.int64)
        values = np.array([np.asarray(getattr(m, field)) for _, m in items])
        return stamps, values

    def close(self) -> None:
        self.ctx.try_shutdown()
        self.thread.join(2.0)
        # FastSpinner holds the entities' handles between turns: release them, or destroying
        # the node is deferred and its subscriptions stay in the graph, where the next test's
        # plant (same domain id) takes them for its new probe and starts too early
        self.executor.shutdown(timeout_sec=0)
        self.node.destroy_node()
