#!/usr/bin/env python3
"""Recorder throughput: messages/s that bag_recorder keeps with zero drops, and its CPU use.

Three measurements, printed as tables:

1. ``BagWriter.write`` alone (in process): messages/s, with and without zstd.
2. ``bag_recorder`` (a real process) recording JointState messages published by a
   second process on several topics at a given total rate: sent, recorded,
   dropped, and the recorder's CPU use (user+system time / wall time of the
   publishing window, from /proc). The publisher sends the messages of each
   millisecond as a burst and sleeps in between, so that it leaves the CPU to
   the recorder on a small machine.
3. The demo load: 5 topics x 1 kHz.

Usage::

    ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST python bench/bench_bag_recorder.py --domain 105
"""
from __future__ import annotations

import argparse
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

PUBLISHER = textwrap.dedent("""
    import sys, time
    import rclpy
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    rate, ntop, dur = float(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3])
    rclpy.init()
    node = Node("bench_publisher")
    qos = QoSProfile(depth=20000, reliability=ReliabilityPolicy.RELIABLE)
    pubs = [node.create_publisher(JointState, f"/bench/j{i}", qos) for i in range(ntop)]
    m = JointState(name=["joint1", "joint2"], position=[0.1, 0.2], velocity=[0.3, 0.4],
                   effort=[0.5, 0.6])
    data = serialize_message(m)
    while any(p.get_subscription_count() == 0 for p in pubs):
        time.sleep(0.02)
    time.sleep(0.3)
    per_ms = rate / 1000.0
    t0 = time.monotonic(); sent = 0; k = 0
    print("start", flush=True)
    while True:
        k += 1
        target = int(k * per_ms)
        if (time.monotonic() - t0) >= dur:
            break
        while sent < target:
            pubs[sent % ntop].publish(data)
            sent += 1
        delay = t0 + k / 1000.0 - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    elapsed = time.monotonic() - t0
    for p in pubs:
        p.wait_for_all_acked(rclpy.duration.Duration(seconds=10))
    print(f"sent {sent} {elapsed:.3f}", flush=True)
""")


def cpu_seconds(pid: int) -> float:
    with open(f"/proc/{pid}/stat") as fh:
        fields = fh.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def bench_writer() -> list[tuple[str, float]]:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from ftc_control.bags.writer import BagWriter

    m = JointState(name=["joint1", "joint2"], position=[0.1, 0.2], velocity=[0.3, 0.4],
                   effort=[0.5, 0.6])
    data = serialize_message(m)
    rows = []
    for compression in (None, "zstd"):
        tmp = Path(tempfile.mkdtemp())
        n = 200_000
        with BagWriter(tmp / "bag", compression=compression) as w:
            topics = [f"/j{i}" for i in range(5)]
            for t in topics:
                w.add_topic(t, "sensor_msgs/msg/JointState")
            t0 = time.perf_counter()
            for i in range(n):
                w.write(topics[i % 5], 1_000_000 * i, data)
            dt = time.perf_counter() - t0
        rows.append((compression or "none", n / dt))
        shutil.rmtree(tmp)
    return rows


def run_load(rate: float, ntop: int, duration: float, domain: int, compression: str
             ) -> dict[str, float]:
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_DOMAIN_ID=str(domain))
    tmp = Path(tempfile.mkdtemp())
    bag = tmp / "bag"
    rec = subprocess.Popen([sys.executable, "-m", "ftc_control.nodes.bag_recorder", "-o",
                            str(bag), "--regex", "^/bench/", "--compression", compression,
                            "--discovery-period", "0.2"],
                           env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    pub = subprocess.Popen([sys.executable, "-c", PUBLISHER, str(rate), str(ntop),
                            str(duration)], env=env, stdout=subprocess.PIPE, text=True)
    assert pub.stdout.readline().strip() == "start"
    c0, w0 = cpu_seconds(rec.pid), time.monotonic()
    sent_line = pub.stdout.readline().split()
    c1, w1 = cpu_seconds(rec.pid), time.monotonic()
    pub.wait(timeout=30)
    rec.send_signal(signal.SIGINT)
    rec.communicate(timeout=30)
    sent, elapsed = int(sent_line[1]), float(sent_line[2])
    from ftc_control.bags.reader import BagReader

    with BagReader(bag) as reader:
        recorded = reader.message_count
    shutil.rmtree(tmp)
    return {"rate": rate, "topics": ntop, "sent": sent, "achieved": sent / elapsed,
            "recorded": recorded, "dropped": sent - recorded,
            "cpu": 100.0 * (c1 - c0) / (w1 - w0)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--domain", type=int, default=105)
    ap.add_argument("--duration", type=float, default=4.0)
    ap.add_argument("--rates", type=float, nargs="+", default=[10_000, 15_000, 20_000])
    ap.add_argument("--topics", type=int, default=5)
    ap.add_argument("--compression", default="zstd", choices=["none", "zstd"])
    args = ap.parse_args()

    print("## BagWriter.write (in process, 5 topics, 2-joint JointState)")
    print("| compression | messages/s |\n|---|---|")
    for comp, rate in bench_writer():
        print(f"| {comp} | {rate:,.0f} |")

    print(f"\n## bag_recorder, {args.topics} topics, compression {args.compression}, "
          f"{args.duration:.0f} s per rate")
    print("| target msgs/s | achieved msgs/s | sent | recorded | dropped | recorder CPU % |")
    print("|---|---|---|---|---|---|")
    loads = [(1000.0 * 5, 5)] + [(r, args.topics) for r in args.rates]
    for rate, ntop in loads:
        r = run_load(rate, ntop, args.duration, args.domain, args.compression)
        label = " (demo load: 5 x 1 kHz)" if rate == 5000 and ntop == 5 else ""
        print(f"| {r['rate']:,.0f}{label} | {r['achieved']:,.0f} | {r['sent']} | "
              f"{r['recorded']} | {r['dropped']} | {r['cpu']:.0f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
