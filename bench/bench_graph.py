"""The live graph's speed: lockstep steps per second, realtime loop latency (issue 3).

Starts velocity_observer, ftc_controller and plant_simulator as three processes (no recorder)
and reads what the plant measures itself:

* lockstep: closed-loop steps per second from the first answered torque to max_duration
  (target >= 2,000 steps/s, twice real time at 1 kHz);
* realtime at 1 kHz: latency from the plant's state stamp to the answering torque arriving at
  the plant (p50, p99) and the share of periods whose torque arrived after the next step began
  (targets: p50 < 0.5 ms, p99 < 1 ms, < 1 % late).

Each mode runs in several set-ups, interleaved run by run so that a change in the machine's
load hits all of them alike:

``file``
    the scenario file as it is: ``cpu_dma_latency_us: 0`` (the nodes hold a PM QoS request
    that keeps idle CPUs polling) and ``realtime_priority: 50`` (SCHED_FIFO in realtime mode);
    both need root or the privileges named in :mod:`ftc_control.nodes.tuning`;
``no-cpu-latency``
    the same with ``cpu_dma_latency_us:=-1``: idle CPUs may halt between messages;
``no-priority`` (realtime only)
    the same with ``realtime_priority:=0``: normal scheduling.

    ROS_DOMAIN_ID=77 python bench/bench_graph.py [--scenario oftc1] [--duration 5] [--repeat 3]
"""
from __future__ import annotations

import argparse
import os
import re
import statistics
import sys
import tempfile
import time
from pathlib import Path

from ftc_control.cli.launch import Graph
from ftc_control.core.simulation.scenario import scenario_path
from ftc_control.nodes.tuning import machine_latency_target

MODS = {n: f"ftc_control.nodes.{n}" for n in ("velocity_observer", "ftc_controller",
                                             "plant_simulator")}
RATE = re.compile(r"([0-9.]+) steps/s, real-time factor ([0-9.]+)")
LATENCY = re.compile(r"loop latency p50 ([0-9.]+) ms, p99 ([0-9.]+) ms, late periods ([0-9.]+) %")
SETUPS = {"file": [], "no-cpu-latency": ["-p", "cpu_dma_latency_us:=-1"],
          "no-priority": ["-p", "realtime_priority:=0"]}


def run_once(scenario: str, mode: str, duration: float, logdir: Path, extra: list[str]) -> str:
    params = str(scenario_path(scenario))
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    ros = ["--ros-args", "--params-file", params, "-p", f"timing_mode:={mode}", *extra]
    with Graph(logdir, env) as g:
        g.start("velocity_observer", MODS["velocity_observer"], ros)
        g.start("ftc_controller", MODS["ftc_controller"], ros)
        time.sleep(2.0)
        g.start("plant_simulator", MODS["plant_simulator"],
                ros + ["-p", f"max_duration:={float(duration)}"])
        status = g.wait("plant_simulator", timeout=duration * 20 + 60)
        log = g.nodes["plant_simulator"].log_path.read_text()
        g.stop()
    if status != 0:
        raise SystemExit(f"plant_simulator failed ({status}):\n{log[-2000:]}")
    return log


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="oftc1")
    ap.add_argument("--duration", type=float, default=5.0)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--modes", nargs="+", default=["lockstep", "realtime"],
                    choices=["lockstep", "realtime"])
    ap.add_argument("--setups", nargs="+", default=list(SETUPS), choices=list(SETUPS),
                    help="which set-ups to run (default: all)")
    args = ap.parse_args()
    os.environ.setdefault("ROS_DOMAIN_ID", "77")
    setups = args.setups
    rates: dict[str, list[float]] = {s: [] for s in setups}
    lat: dict[str, list[tuple[float, ...]]] = {s: [] for s in setups}
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.repeat):
            for setup in setups:
                for mode in args.modes:
                    if mode == "lockstep" and setup == "no-priority":
                        continue   # the priority applies in realtime mode only
                    if setup == "no-cpu-latency":
                        # another holder (a test run, another graph) keeps CPUs polling
                        held = machine_latency_target()
                        if held is not None and held < 1000:
                            print(f"warning: another process holds a CPU latency request of "
                                  f"{held} µs: the no-cpu-latency runs are not what they say",
                                  file=sys.stderr)
                    log = run_once(args.scenario, mode, args.duration,
                                   Path(tmp) / f"{mode}-{setup}-{i}", SETUPS[setup])
                    if mode == "lockstep":
                        m = RATE.search(log)
                        rates[setup].append(float(m.group(1)))
                    else:
                        m = LATENCY.search(log)
                        lat[setup].append(tuple(float(x) for x in m.groups()))
                    print(f"  run {i + 1}/{args.repeat} {mode} {setup}: "
                          f"{m.group(0)}", file=sys.stderr, flush=True)
    print(f"scenario {args.scenario}, {args.duration:g} s simulated per run, "
          f"{args.repeat} runs per set-up, load average {os.getloadavg()[0]:.2f}, "
          f"{os.cpu_count()} cores")
    if "lockstep" in args.modes:
        base = statistics.median(rates["file"]) if rates.get("file") else float("nan")
        for setup in setups:
            r = rates[setup]
            if not r:
                continue
            print(f"lockstep steps/s, {setup:>15}: {', '.join(f'{x:.0f}' for x in r)} "
                  f"(median {statistics.median(r):.0f}; {statistics.median(r) / base:.2f}x "
                  f"file; target >= 2000)")
    if "realtime" in args.modes:
        for setup in setups:
            rows = lat[setup]
            if not rows:
                continue
            p50 = statistics.median(x[0] for x in rows)
            p99 = statistics.median(x[1] for x in rows)
            late = statistics.median(x[2] for x in rows)
            each = "; ".join(f"{a:.3f}/{b:.3f} ms {c:.1f} %" for a, b, c in rows)
            print(f"realtime, {setup:>15}: median of runs p50 {p50:.3f} ms, p99 {p99:.3f} ms, "
                  f"late {late:.2f} % (targets < 0.5 ms, < 1 ms, < 1 %) [runs: {each}]")
    return 0


if __name__ == "__main__":
    sys.exit(main())
