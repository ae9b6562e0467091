#!/usr/bin/env python3
"""Playback timing of bag_player: |actual - scheduled| publish time at 1 kHz (target p99 < 1 ms).

Writes a bag of JointState messages (one topic at 1 kHz, and five topics at
1 kHz each), plays it with ``bag_player --timing-log`` (the player notes, per
message, when it was due and when ``publish`` was called) and prints the
percentiles of the lateness. A second process subscribes to every topic, so
that the publishes do real work.

Usage::

    ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST python bench/bench_bag_player.py --domain 106
"""
from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import numpy as np

LISTENER = textwrap.dedent("""
    import sys, rclpy
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    rclpy.init()
    node = Node("bench_listener")
    subs = [node.create_subscription(JointState, f"/play/j{i}", lambda m: None, 1000, raw=True)
            for i in range(int(sys.argv[1]))]
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass
""")


def make_bag(path: Path, topics: int, seconds: float, hz: float) -> int:
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from ftc_control.bags.writer import BagWriter

    data = serialize_message(JointState(name=["joint1", "joint2"], position=[0.1, 0.2],
                                        velocity=[0.3, 0.4], effort=[0.5, 0.6]))
    n = int(seconds * hz)
    with BagWriter(path, compression="zstd") as w:
        names = [f"/play/j{i}" for i in range(topics)]
        for t in names:
            w.add_topic(t, "sensor_msgs/msg/JointState")
        for k in range(n):
            for i, t in enumerate(names):  # the topics of one period share a time stamp + 50 us
                w.write(t, 1_000_000_000 + int(k * 1e9 / hz) + i * 50_000, data)
    return n * topics


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--domain", type=int, default=106)
    ap.add_argument("--seconds", type=float, default=5.0)
    args = ap.parse_args()
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               ROS_DOMAIN_ID=str(args.domain))
    load = os.getloadavg()[0]
    print(f"## bag_player timing (|actual - scheduled| publish time); load average before: "
          f"{load:.2f} on {os.cpu_count()} CPUs")
    print("| load | scheduling | messages | p50 µs | p90 µs | p99 µs | max µs | p99 < 1 ms |")
    print("|---|---|---|---|---|---|---|---|")
    for topics, realtime in ((1, False), (1, True), (5, False), (5, True)):
        tmp = Path(tempfile.mkdtemp())
        n = make_bag(tmp / "bag", topics, args.seconds, 1000.0)
        listener = subprocess.Popen([sys.executable, "-c", LISTENER, str(topics)], env=env)
        time.sleep(1.0)
        log = tmp / "timing.csv"
        subprocess.run([sys.executable, "-m", "ftc_control.nodes.bag_player", str(tmp / "bag"),
                        "--wait-for-subscribers", "10", "--timing-log", str(log),
                        *(["--realtime"] if realtime else [])],
                       env=env, check=True, capture_output=True)
        listener.terminate()
        listener.wait(timeout=10)
        a = np.loadtxt(log, delimiter=",", skiprows=1, dtype=np.int64)
        late = np.abs(a[:, 1] - a[:, 0]) / 1e3
        p50, p90, p99 = np.percentile(late, [50, 90, 99])
        mode = "--realtime (SCHED_FIFO)" if realtime else "normal"
        print(f"| {topics} topic(s) x 1 kHz | {mode} | {n} | {p50:.0f} | {p90:.0f} | {p99:.0f} | "
              f"{late.max():.0f} | {'yes' if p99 < 1000 else 'NO'} |", flush=True)
        shutil.rmtree(tmp)
    return 0


if __name__ == "__main__":
    sys.exit(main())
