"""The live graph's speed: lockstep steps per second, realtime loop latency (issue 3).

Starts velocity_observer, ftc_controller and plant_simulator as three processes (no recorder)
and reads what the plant measures itself:

* lockstep: closed-loop steps per second from the first answered torque to max_duration
  (target >= 2,000 steps/s, twice real time at 1 kHz);
* realtime at 1 kHz: latency from the plant's state stamp to the answering torque arriving at
  the plant (p50, p99) and the share of periods whose torque arrived after the next step began
  (targets: p50 < 0.5 ms, p99 < 1 ms, < 1 % late).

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
from ftc_control.core.scenario import scenario_path

MODS = {n: f"ftc_control.nodes.{n}" for n in ("velocity_observer", "ftc_controller",
                                             "plant_simulator")}


def run_once(scenario: str, mode: str, duration: float, logdir: Path, fifo: bool = False
             ) -> str:
    params = str(scenario_path(scenario))
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    ros = ["--ros-args", "--params-file", params, "-p", f"timing_mode:={mode}"]
    with Graph(logdir, env, prefix=["chrt", "-f", "50"] if fifo else None) as g:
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
    ap.add_argument("--fifo", action="store_true",
                    help="also run the realtime case with the nodes under SCHED_FIFO (chrt -f 50; "
                         "needs root or CAP_SYS_NICE)")
    args = ap.parse_args()
    os.environ.setdefault("ROS_DOMAIN_ID", "77")
    rates, lat = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.repeat):
            log = run_once(args.scenario, "lockstep", args.duration, Path(tmp) / f"l{i}")
            m = re.search(r"([0-9.]+) steps/s, real-time factor ([0-9.]+)", log)
            rates.append(float(m.group(1)))
            log = run_once(args.scenario, "realtime", args.duration, Path(tmp) / f"r{i}")
            m = re.search(r"loop latency p50 ([0-9.]+) ms, p99 ([0-9.]+) ms, late periods "
                          r"([0-9.]+) %", log)
            lat.append(("normal",) + tuple(float(x) for x in m.groups()))
            if args.fifo:
                log = run_once(args.scenario, "realtime", args.duration, Path(tmp) / f"f{i}",
                               fifo=True)
                m = re.search(r"loop latency p50 ([0-9.]+) ms, p99 ([0-9.]+) ms, late periods "
                              r"([0-9.]+) %", log)
                lat.append(("SCHED_FIFO",) + tuple(float(x) for x in m.groups()))
    print(f"scenario {args.scenario}, {args.duration:g} s simulated per run, "
          f"{args.repeat} runs, load average {os.getloadavg()[0]:.2f}, {os.cpu_count()} cores")
    print(f"lockstep steps/s: {', '.join(f'{r:.0f}' for r in rates)} "
          f"(median {statistics.median(rates):.0f}; target >= 2000)")
    for kind, p50, p99, late in lat:
        print(f"realtime ({kind}): latency p50 {p50:.3f} ms, p99 {p99:.3f} ms, late periods "
              f"{late:.2f} % (targets: < 0.5 ms, < 1 ms, < 1 %)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
