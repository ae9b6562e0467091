"""Realtime 1 kHz with trajectories streaming in at 10 Hz against none (issue 18).

Starts velocity_observer, ftc_controller (``reference_type: trajectory``) and plant_simulator
as three processes in ``timing_mode: realtime`` and reads what the plant measures itself (the
share of periods whose torque arrived after the next step began, p50 and p99 latency). Two
set-ups, interleaved run by run so that a change in the machine's load hits both alike:

``none``
    one trajectory sent before the start (as ``ftc demo`` does), nothing during the run;
``stream``
    the same, then a new trajectory every 0.1 s (``--points`` points each, 1,000 by default:
    the acceptance the issue bounds at 20 ms), each replacing the last from now on, as a
    planner or a teleoperation node streams them. The controller prepares each in its worker
    process and swaps it in at a period boundary (nodes/trajectory_worker.py); the run also
    reports how many it took in and the preparation times it logged (one line per 2 s at
    most in realtime, from its log). The messages are
    encoded before the run, so that the streamer itself loads neither set-up.

The claim: late periods with the stream are no more than without it.

    ROS_DOMAIN_ID=68 python bench/bench_trajectory_stream.py [--duration 5] [--repeat 3]
        [--points 1000] [--scenario oftc1_implicit]
"""
from __future__ import annotations

import argparse
import math
import os
import re
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import yaml

from ftc_control.cli.launch import Graph
from ftc_control.core.control.trajectory import TrajectoryCommand, TrajectoryPoint
from ftc_control.core.simulation.scenario import scenario_path
from ftc_control.messages.joint_trajectory import to_cdr

MODS = {n: f"ftc_control.nodes.{n}" for n in ("velocity_observer", "ftc_controller",
                                             "plant_simulator")}
LATENCY = re.compile(r"loop latency p50 ([0-9.]+) ms, p99 ([0-9.]+) ms, late periods ([0-9.]+) %")
PREPARED = re.compile(r"prepared in ([0-9.]+) ms")


def trajectory(joints: list[str], points: int, phase: float) -> TrajectoryCommand:
    """A sine of 0.3 rad at 0.5 Hz from ``phase`` (s) on, over 2 s, ``points`` points."""
    t = np.linspace(0.0, 2.0, points + 1)[1:]
    w = 2 * math.pi * 0.5
    empty = np.zeros(0)
    pts = tuple(TrajectoryPoint(np.full(len(joints), 0.3 * math.sin(w * (phase + ti))),
                                np.full(len(joints), 0.3 * w * math.cos(w * (phase + ti))),
                                empty, empty, int(round(ti * 1e9))) for ti in t)
    return TrajectoryCommand(tuple(joints), pts)


class Streamer:
    """An in-process node publishing on /ftc_controller/joint_trajectory."""

    def __init__(self) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
        from trajectory_msgs.msg import JointTrajectory
        self.ctx = Context()
        rclpy.init(context=self.ctx, args=[])
        self.node = rclpy.create_node("bench_trajectory_streamer", context=self.ctx)
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
        self.pub = self.node.create_publisher(JointTrajectory, "/ftc_controller/joint_trajectory",
                                              qos)
        self.stop = threading.Event()
        self.sent = 0

    def wait_for_controller(self, timeout: float = 30.0) -> None:
        deadline = time.monotonic() + timeout
        while self.pub.get_subscription_count() == 0:
            if time.monotonic() > deadline:
                raise SystemExit("no controller subscribed to the trajectory topic")
            time.sleep(0.05)
        time.sleep(0.3)

    def send(self, data: bytes) -> None:
        self.pub.publish(data)
        self.sent += 1

    def stream(self, messages: list[bytes], period: float) -> None:
        """Publish ``messages[k]`` at ``k * period`` (made beforehand: the streamer's own
        encoding would load the machine in one set-up only)."""
        t0 = time.monotonic()
        for k, data in enumerate(messages, start=1):
            self.stop.wait(max(0.0, t0 + k * period - time.monotonic()))
            if self.stop.is_set():
                break
            self.send(data)

    def close(self) -> None:
        self.node.destroy_node()
        self.ctx.try_shutdown()


def run_once(params: Path, duration: float, logdir: Path, stream: bool, points: int
             ) -> tuple[tuple[float, float, float], list[float], int]:
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    ros = ["--ros-args", "--params-file", str(params)]
    joints = yaml.safe_load(params.read_text())["/**"]["ros__parameters"]["joints"]
    # a message every 0.1 s for the run and the plant's start-up (its phase: the time it is due)
    messages = ([to_cdr(trajectory(joints, points, 0.1 * k))
                 for k in range(1, int(10 * (duration + 15)))] if stream else [])
    streamer = Streamer()
    try:
        with Graph(logdir, env) as g:
            g.start("velocity_observer", MODS["velocity_observer"], ros)
            g.start("ftc_controller", MODS["ftc_controller"], ros)
            streamer.wait_for_controller()
            streamer.send(to_cdr(trajectory(joints, points, 0.0)))   # before the start
            time.sleep(0.5)
            g.start("plant_simulator", MODS["plant_simulator"],
                    ros + ["-p", f"max_duration:={float(duration)}"])
            thread = None
            if stream:
                thread = threading.Thread(target=streamer.stream, args=(messages, 0.1),
                                          daemon=True)
                thread.start()
            status = g.wait("plant_simulator", timeout=duration * 20 + 60)
            streamer.stop.set()
            if thread is not None:
                thread.join(2.0)
            log = g.nodes["plant_simulator"].log_path.read_text()
            clog = g.nodes["ftc_controller"].log_path.read_text()
            g.stop()
    finally:
        streamer.close()
    if status != 0:
        raise SystemExit(f"plant_simulator failed ({status}):\n{log[-2000:]}")
    m = LATENCY.search(log)
    if m is None:
        raise SystemExit(f"no latency report in the plant's log:\n{log[-2000:]}")
    prepared = [float(x) for x in PREPARED.findall(clog)]
    refused = clog.count("refused")
    if refused:
        print(f"warning: the controller refused {refused} trajectories", file=sys.stderr)
    # realtime logs one acceptance line per 2 s at most, with the count of the others
    taken = clog.count("accepted a trajectory") + sum(
        int(x) for x in re.findall(r"\(([0-9]+) more accepted since", clog))
    return tuple(float(x) for x in m.groups()), prepared, taken


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="oftc1_implicit")
    ap.add_argument("--duration", type=float, default=5.0)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--points", type=int, default=1000)
    ap.add_argument("--realtime-priority", type=int, default=None, metavar="P",
                    help="override the file's realtime_priority (0: normal scheduling)")
    args = ap.parse_args()
    os.environ.setdefault("ROS_DOMAIN_ID", "68")
    rows: dict[str, list[tuple[float, float, float]]] = {"none": [], "stream": []}
    prep: list[float] = []
    taken: list[int] = []
    with tempfile.TemporaryDirectory() as tmp:
        doc = yaml.safe_load(scenario_path(args.scenario).read_text())
        doc.setdefault("ftc_controller", {}).setdefault("ros__parameters", {})[
            "reference_type"] = "trajectory"
        doc["/**"]["ros__parameters"]["timing_mode"] = "realtime"
        if args.realtime_priority is not None:
            doc["/**"]["ros__parameters"]["realtime_priority"] = args.realtime_priority
        params = Path(tmp) / "params.yaml"
        params.write_text(yaml.safe_dump(doc))
        for i in range(args.repeat):
            for setup in ("none", "stream"):
                lat, p, n = run_once(params, args.duration, Path(tmp) / f"{setup}-{i}",
                                     setup == "stream", args.points)
                rows[setup].append(lat)
                if setup == "stream":
                    prep += p
                    taken.append(n)
                print(f"  run {i + 1}/{args.repeat} {setup}: p50 {lat[0]:.3f} ms, p99 "
                      f"{lat[1]:.3f} ms, late {lat[2]:.2f} %, trajectories taken in: {n}",
                      file=sys.stderr, flush=True)
    print(f"scenario {args.scenario}, realtime 1 kHz, {args.duration:g} s per run, "
          f"{args.repeat} runs per set-up, {args.points}-point trajectories, load average "
          f"{os.getloadavg()[0]:.2f}, {os.cpu_count()} cores")
    late = {}
    for setup, r in rows.items():
        late[setup] = statistics.median(x[2] for x in r)
        each = "; ".join(f"{a:.3f}/{b:.3f} ms {c:.2f} %" for a, b, c in r)
        print(f"  {setup:>6}: median late {late[setup]:.2f} %, p50 "
              f"{statistics.median(x[0] for x in r):.3f} ms, p99 "
              f"{statistics.median(x[1] for x in r):.3f} ms [runs: {each}]")
    if prep:
        print(f"  stream: {statistics.median(taken):.0f} trajectories taken in per run "
              f"(10 Hz for {args.duration:g} s: {10 * args.duration:.0f} sent), preparation "
              f"on the worker median {statistics.median(prep):.2f} ms, max {max(prep):.2f} ms")
    print(f"  late with the stream / without: {late['stream']:.2f} % / {late['none']:.2f} % "
          f"({'no worse' if late['stream'] <= late['none'] else 'WORSE'})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
