"""Test helper: a node of the package run as a process, beside an rclpy peer node of the test.

The node tests (plant_simulator, velocity_observer, ftc_controller) all drive one node the same
way: the node runs as ``python -m ftc_control.nodes.<node>`` with its output in a log file, and
the test talks to it through a peer node of its own (its own rclpy ``Context``, a
``SingleThreadedExecutor`` spun by the test thread) on the test's ROS domain. :class:`NodeRig`
holds that plumbing; each test module's ``Rig`` subclasses it with its topics and its stream.
"""
from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from collections import defaultdict
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Callable, Iterator, Sequence, TypeVar

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState

from ftc_testing.domains import claim_domain_id
from ftc_testing.startup import wait_started

THROTTLE_S = 2.1   # s: the nodes' warning throttle period (2 s) and some margin

#: Every node process a rig started: a rig whose constructor fails after starting its node
#: never gets closed, so the session ends them (conftest.py, ``kill_leftover_nodes``).
STARTED: list[subprocess.Popen] = []


def kill_leftovers() -> list[int]:
    """Kill the rigs' node processes that are still running; their PIDs."""
    left = [p for p in STARTED if p.poll() is None]
    for p in left:
        p.kill()
        p.wait(timeout=5)
    STARTED.clear()
    return [p.pid for p in left]


def node_env(domain: int) -> dict[str, str]:
    """Environment for a node process: this domain, LOCALHOST discovery, unbuffered output."""
    return dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
                PYTHONUNBUFFERED="1", RCUTILS_LOGGING_BUFFERED_STREAM="0")


def node_command(node: str, *ros_args: str) -> list[str]:
    """The command line that runs the package's node ``node`` with these ``--ros-args``."""
    return [sys.executable, "-m", f"ftc_control.nodes.{node}", "--ros-args", *ros_args]


def joint_state(stamp_ns: int, names: list[str], position: Sequence[float],
                velocity: Sequence[float] | None = None,
                effort: Sequence[float] | None = None) -> JointState:
    """A ``JointState`` stamped ``stamp_ns`` (ns); absent fields are empty arrays."""
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 10**9)
    msg.name = list(names)
    msg.position = [float(x) for x in position]
    msg.velocity = [float(x) for x in (velocity or [])]
    msg.effort = [float(x) for x in (effort or [])]
    return msg


def stamp_of(msg: JointState) -> int:
    """The header stamp of ``msg`` in ns."""
    return msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec


class NodeRig:
    """A node process (its output in ``log_path``) and the test's peer node on its domain.

    A subclass calls :meth:`start_peer` and :meth:`start_node` (in the order it needs), then
    adds its publishers and subscriptions to ``self.node``.

    Class attributes a subclass may change:

    * ``spin_step``: longest wait of one ``spin_once`` (s).
    * ``spin_while_waiting``: :meth:`wait_log` and :meth:`fresh_warning` spin the peer while
      they wait (for a peer whose callbacks must keep answering), and :meth:`spin_until` gives
      up as soon as the node process has ended; otherwise they sleep without spinning.
    """

    spin_step: float = 0.01
    spin_while_waiting: bool = False

    ctx: Context
    node: Node
    executor: SingleThreadedExecutor
    proc: subprocess.Popen
    log_path: Path
    warned: dict[str, float]
    _log: IO[bytes]

    def start_peer(self, domain: int, name: str) -> None:
        """The test's peer node ``name`` in a context of its own on ``domain``."""
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=domain, args=[])
        self.node = Node(name, context=self.ctx)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.warned = defaultdict(lambda: -math.inf)    # warning kind -> when it last came

    def start_node(self, domain: int, workdir: Path, node: str, ros_args: Sequence[str]) -> None:
        """Start the node process, its stdout and stderr in ``workdir/<node>.log``."""
        self.log_path = workdir / f"{node}.log"
        self._log = open(self.log_path, "wb")
        self.proc = subprocess.Popen(
            node_command(node, *ros_args), env=node_env(domain), stdout=self._log,
            stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
        STARTED.append(self.proc)

    def spin_until(self, cond: Callable[[], bool], timeout: float) -> bool:
        """Spin the peer until ``cond()`` holds (True) or ``timeout`` s have passed."""
        deadline = time.monotonic() + timeout
        while not cond():
            if time.monotonic() > deadline or (self.spin_while_waiting
                                               and self.proc.poll() is not None):
                return self.spin_while_waiting and cond()    # with it: a last look
            self.executor.spin_once(timeout_sec=self.spin_step)
        return True

    def wait_up(self, cond: Callable[[], bool]) -> bool:
        """Spin the peer until ``cond()`` holds (True): the node has come up. False once the
        node has ended, or its start-up has outlasted :mod:`ftc_testing.startup`'s deadlines
        (CPU time the node used, not wall time: on a loaded machine a start-up is slow)."""
        return wait_started(cond, [self.proc],
                            lambda: self.executor.spin_once(timeout_sec=self.spin_step))

    def log(self, since: int = 0) -> str:
        """The node's output from byte ``since`` on."""
        return self.log_path.read_bytes()[since:].decode(errors="replace")

    def mark(self) -> int:
        """The log's size now: pass it to :meth:`log` or :meth:`wait_log` as ``since``."""
        return self.log_path.stat().st_size

    def wait_log(self, text: str, since: int, timeout: float = 5.0) -> str:
        """Wait until ``text`` is in the log after ``since``; the first line holding it."""
        if self.spin_while_waiting:
            ok = self.spin_until(lambda: text in self.log(since), timeout)
            assert ok, f"{text!r} not in the log:\n{self.log(since)}"
        else:
            deadline = time.monotonic() + timeout
            while text not in self.log(since):
                assert time.monotonic() < deadline, f"{text!r} not in the log:\n{self.log(since)}"
                time.sleep(0.02)
        return next(line for line in self.log(since).splitlines() if text in line)

    def fresh_warning(self, kind: str) -> None:
        """Wait until the node's throttle lets a warning of this kind through again."""
        if self.spin_while_waiting:
            self.spin_until(lambda: time.monotonic() > self.warned[kind] + THROTTLE_S,
                            THROTTLE_S)
        else:
            wait = self.warned[kind] + THROTTLE_S - time.monotonic()
            if wait > 0:
                time.sleep(wait)
        self.warned[kind] = time.monotonic()

    def settle(self) -> None:
        """Spin a little so that anything still in flight arrives."""
        self.spin_until(lambda: False, 0.1)

    def close(self) -> int:
        """Shut the peer down, end the node with SIGINT (kill it after 5 s); its exit status."""
        self.executor.shutdown(timeout_sec=0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        try:
            return self.proc.wait(timeout=5)
        finally:
            if self.proc.poll() is None:
                self.proc.kill()
            self._log.close()


R = TypeVar("R", bound=NodeRig)


@contextmanager
def module_rig(make: Callable[[int, Path], R], tmp_path_factory: pytest.TempPathFactory,
               name: str) -> Iterator[R]:
    """A rig on a domain id of its own, for a module-scoped fixture.

    ``make(domain, workdir)`` builds the rig. It is closed when the block ends and must then
    exit with status 0; on an error in the block it is closed and the error passes on.
    """
    domain, fd = claim_domain_id()
    try:
        before = len(STARTED)
        try:
            rig = make(domain, tmp_path_factory.mktemp(name))
        except BaseException:
            # a constructor that failed after starting its node: no one else would end it,
            # and it would go on answering on this domain id once the next test claims it
            for proc in STARTED[before:]:
                if proc.poll() is None:
                    proc.kill()
                    proc.wait(timeout=5)
            raise
        try:
            yield rig
        except BaseException:
            rig.close()
            raise
        code = rig.close()
        assert code == 0, rig.log()
    finally:
        os.close(fd)
