#!/usr/bin/env python3
"""Round-trip latency and ring throughput of rclpy processes, three ways.

Variants (the same in every process of a run):

``default-msg``
    rclpy ``SingleThreadedExecutor``, Python ``JointState`` messages; each hop
    reads ``position`` into numpy and builds a new message.
``default-raw``
    ``SingleThreadedExecutor``, raw (serialized) subscriptions and publishes;
    each hop decodes and re-encodes with :mod:`ftc_control.messages.joint_state`.
``fast-raw``
    :class:`ftc_control.nodes.runtime.FastSpinner`, raw messages + the codec.

Measurements:

* ping-pong: a driver publishes a 2-joint JointState, an echo process answers,
  the driver sends the next one when the answer arrives: median and p99 round
  trip (two hops);
* ring: A -> B -> C -> A, each process answering the previous one, like the
  lockstep loop plant -> observer -> controller -> plant: steps per second.

Every process runs under :func:`ftc_control.nodes.runtime.run_node` (echo and
ring members are stopped with SIGTERM). Usage::

    ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST python bench/bench_roundtrip.py --domain 140
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np

VARIANTS = ("default-msg", "default-raw", "fast-raw")
NAMES = ["joint1", "joint2"]


def _qos():
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE)


def _executor_factory(variant: str):
    from rclpy.executors import SingleThreadedExecutor

    from ftc_control.nodes.runtime import FastSpinner
    if variant == "fast-raw":
        return FastSpinner
    return lambda node: SingleThreadedExecutor(context=node.context)


class _Hop:
    """Subscribe to ``src``, publish to ``dst``; ``on_message`` decides what to send."""

    def __init__(self, node, variant: str, src: str, dst: str, on_message) -> None:
        from sensor_msgs.msg import JointState

        from ftc_control.messages.joint_state import JointStateEncoder, decode_joint_state
        self.variant = variant
        self.pub = node.create_publisher(JointState, dst, _qos())
        self.raw = variant != "default-msg"
        self._encoder = JointStateEncoder(NAMES)
        self._decode = decode_joint_state
        self._JointState = JointState
        self._on_message = on_message
        node.create_subscription(JointState, src, self._callback, _qos(), raw=self.raw)

    def _callback(self, msg) -> None:
        if self.raw:
            arrays = self._decode(msg)
            stamp, pos = arrays.stamp_ns, arrays.position
        else:
            stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
            pos = np.asarray(msg.position, dtype=np.float64)
        self._on_message(stamp, pos)

    def send(self, stamp: int, pos) -> None:
        if self.raw:
            self.pub.publish(self._encoder.encode(stamp, pos))
        else:
            msg = self._JointState()
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 10**9)
            msg.name = NAMES
            msg.position = pos.tolist()
            self.pub.publish(msg)


def role_relay(variant: str, src: str, dst: str) -> int:
    """Answer every message on ``src`` with one on ``dst`` (position + 1)."""
    from rclpy.node import Node

    from ftc_control.nodes.runtime import run_node

    def build(context):
        node = Node("relay_" + src.strip("/"), context=context)
        hop: list[_Hop] = []
        hop.append(_Hop(node, variant, src, dst, lambda s, p: hop[0].send(s, p + 1.0)))
        return node
    return run_node(build, [], executor_factory=_executor_factory(variant))


def role_driver(variant: str, src: str, dst: str, count: int, warmup: int) -> int:
    """Send on ``dst``, wait for the answer on ``src``, repeat; print timings as JSON."""
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node
    from rclpy.task import Future

    context = Context()
    rclpy.init(args=[], context=context)
    node = Node("driver", context=context)
    done = Future()
    times: list[int] = []
    state = {"seq": 0, "sent": 0, "last": time.monotonic()}

    def send() -> None:
        state["seq"] += 1
        state["sent"] = time.perf_counter_ns()
        state["last"] = time.monotonic()
        hop.send(state["seq"], np.array([float(state["seq"]), 0.0]))

    def on_answer(stamp: int, pos) -> None:
        if stamp != state["seq"]:
            return  # a stale answer to a resent message
        times.append(time.perf_counter_ns() - state["sent"])
        if len(times) >= count + warmup:
            if not done.done():
                done.set_result(None)
            return
        send()

    hop = _Hop(node, variant, src, dst, on_answer)

    def watchdog() -> None:  # start, and resend while discovery is still going on
        if time.monotonic() - state["last"] > 0.5:
            send()
    node.create_timer(0.1, watchdog)
    executor = _executor_factory(variant)(node)
    if not executor.get_nodes():
        executor.add_node(node)
    t0 = time.monotonic()
    executor.spin_until_future_complete(done, timeout_sec=120)
    t_run = time.monotonic() - t0
    ok = done.done()
    executor.shutdown(timeout_sec=0)
    node.destroy_node()
    rclpy.try_shutdown(context=context)
    rt = np.array(times[warmup:], dtype=np.float64) / 1e3  # µs
    print(json.dumps({"ok": ok, "n": int(rt.size), "median_us": float(np.median(rt)) if rt.size else None,
                      "p99_us": float(np.percentile(rt, 99)) if rt.size else None,
                      "mean_us": float(rt.mean()) if rt.size else None, "wall_s": t_run}))
    return 0 if ok else 1


def _spawn(args: list[str], env: dict) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, os.path.abspath(__file__), *args], env=env,
                            stdout=subprocess.PIPE, text=True)


def _measure(variant: str, topology: str, count: int, warmup: int, domain: int) -> dict:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    if topology == "pingpong":
        relays = [_spawn(["--role", "relay", variant, "/ping", "/pong"], env)]
        driver_args = [variant, "/pong", "/ping"]
    else:
        relays = [_spawn(["--role", "relay", variant, "/r1", "/r2"], env),
                  _spawn(["--role", "relay", variant, "/r2", "/r0"], env)]
        driver_args = [variant, "/r0", "/r1"]
    try:
        driver = _spawn(["--role", "driver", *driver_args, str(count), str(warmup)], env)
        out, _ = driver.communicate(timeout=180)
        result = json.loads(out.strip().splitlines()[-1])
    finally:
        stops = []
        for p in relays:
            t = time.monotonic()
            p.send_signal(signal.SIGTERM)
            try:
                rc = p.wait(timeout=5)
            except subprocess.TimeoutExpired:
                p.kill()
                rc = "killed"
            stops.append((rc, time.monotonic() - t))
    result["relay_exit"] = stops
    return result


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--domain", type=int, default=140, help="ROS_DOMAIN_ID for the run")
    parser.add_argument("--count", type=int, default=3000, help="measured round trips per case")
    parser.add_argument("--warmup", type=int, default=300, help="round trips discarded first")
    parser.add_argument("--variants", nargs="*", default=list(VARIANTS), choices=VARIANTS)
    parser.add_argument("--role", nargs="+", help=argparse.SUPPRESS)
    ns = parser.parse_args()
    if ns.role:
        role, *rest = ns.role
        if role == "relay":
            return role_relay(*rest)
        return role_driver(rest[0], rest[1], rest[2], int(rest[3]), int(rest[4]))

    rows = []
    for variant in ns.variants:
        pp = _measure(variant, "pingpong", ns.count, ns.warmup, ns.domain)
        ring = _measure(variant, "ring", ns.count, ns.warmup, ns.domain)
        rows.append((variant, pp, ring))
    base = rows[0][2]["mean_us"] if rows and rows[0][2]["mean_us"] else None
    print(f"{'variant':<12} {'pingpong p50':>13} {'p99':>9} {'ring step p50':>14} {'p99':>9} "
          f"{'ring steps/s':>13} {'vs first':>9}  relay exit (status, s)")
    for variant, pp, ring in rows:
        rate = 1e6 / ring["mean_us"] if ring["mean_us"] else float("nan")
        ratio = base / ring["mean_us"] if base and ring["mean_us"] else float("nan")
        exits = ", ".join(f"({rc}, {dt:.2f})" for rc, dt in pp["relay_exit"] + ring["relay_exit"])
        print(f"{variant:<12} {pp['median_us']:>10.0f} µs {pp['p99_us']:>6.0f} µs "
              f"{ring['median_us']:>11.0f} µs {ring['p99_us']:>6.0f} µs {rate:>13.0f} {ratio:>8.2f}x  {exits}")
    print(f"(ping-pong: {ns.count} round trips of 2 hops; ring: {ns.count} steps of 3 hops, "
          f"each hop decode + encode; steps/s = 1 / mean step)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
