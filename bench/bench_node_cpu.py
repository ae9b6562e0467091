"""CPU time per node and per period of the three-node realtime loop at 1 kHz (issue 26).

Starts velocity_observer, ftc_controller, plant_simulator (and, unless ``--no-recorder``, a
bag_recorder of every topic) for ``--duration`` simulated seconds at 1 kHz. From /proc it
reads each process's user + system CPU time at two instants in steady state, ``--skip`` s
after the plant process starts and ``--window`` s later (``--duration`` must cover both), so that start-up (imports,
kernels, discovery) is left out, and prints per node: CPU per 1 ms period (µs), the share of
one core, and the plant's own loop figures (late periods, p50/p99 latency).

``--profile NODE``: that node also runs under cProfile (its steady state and start-up; the
profile's overhead inflates its CPU figure, which is then not comparable); the top functions
by internal time go to stdout and the profile to ``--output``.

    ROS_DOMAIN_ID=124 ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST \\
        python bench/bench_node_cpu.py [--scenario oftc1] [--duration 12] [--repeat 2]
"""
from __future__ import annotations

import argparse
import os
import pstats
import re
import statistics
import sys
import tempfile
import time
from pathlib import Path

from ftc_control.cli.launch import Graph
from ftc_control.core.simulation.scenario import scenario_path

NODES = ("velocity_observer", "ftc_controller", "plant_simulator")
LATENCY = re.compile(r"loop latency p50 ([0-9.]+) ms, p99 ([0-9.]+) ms, late periods ([0-9.]+) %")
_TICK = os.sysconf("SC_CLK_TCK")


def cpu_s(pid: int) -> float:
    """CPU time of every thread of ``pid`` so far (s): the sum of the first field of
    /proc/PID/task/TID/schedstat (ns on the CPU, exact), not /proc/PID/stat's utime + stime
    (sampled at the scheduler tick, which at a 1 kHz loop charges whoever the tick finds)."""
    total = 0
    for tid in os.listdir(f"/proc/{pid}/task"):
        try:
            with open(f"/proc/{pid}/task/{tid}/schedstat", "rb") as f:
                total += int(f.read().split()[0])
        except (OSError, ValueError, IndexError):
            continue   # a thread that just ended
    return total * 1e-9


def cpu_tick_s(pid: int) -> float:
    """utime + stime of ``pid`` (s), from /proc/PID/stat (fields 14 and 15), for comparison."""
    with open(f"/proc/{pid}/stat", "rb") as f:
        stat = f.read()
    fields = stat[stat.rindex(b")") + 2:].split()
    return (int(fields[11]) + int(fields[12])) / _TICK


def run_once(args: argparse.Namespace, logdir: Path) -> dict[str, float]:
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    ros = ["--ros-args", "--params-file", str(scenario_path(args.scenario)), "-p",
           "timing_mode:=realtime", "-p", "rate_hz:=1000.0"]
    out: dict[str, float] = {}
    with Graph(logdir, env) as g:
        procs = {}
        if not args.no_recorder:
            procs["bag_recorder"] = g.start(
                "bag_recorder", "ftc_control.nodes.bag_recorder",
                ["-o", str(logdir / "bag"), "--exclude", r"(^|/)(rosout|parameter_events)$"])
        for node in NODES:
            module = f"ftc_control.nodes.{node}"
            extra = ["-p", f"max_duration:={float(args.duration)}"] \
                if node == "plant_simulator" else []
            if args.profile == node:
                prof = logdir / f"{node}.prof"
                procs[node] = g.start(node, "cProfile", ["-o", str(prof), "-m", module,
                                                         *ros, *extra])
            else:
                procs[node] = g.start(node, module, ros + extra)
            if node == "ftc_controller":
                time.sleep(2.0)
        plant_log = g.nodes["plant_simulator"].log_path
        # the plant's start-up (about 2 s of CPU), its first answered torque, the first
        # seconds of the loop: all inside --skip
        time.sleep(args.skip)
        t1 = time.monotonic()
        c1 = {n: cpu_s(p.proc.pid) for n, p in procs.items()}
        k1 = {n: cpu_tick_s(p.proc.pid) for n, p in procs.items()}
        time.sleep(args.window)
        t2 = time.monotonic()
        c2 = {n: cpu_s(p.proc.pid) for n, p in procs.items()}
        k2 = {n: cpu_tick_s(p.proc.pid) for n, p in procs.items()}
        periods = (t2 - t1) * 1000.0
        for n in procs:
            out[f"{n}_us_per_period"] = 1e6 * (c2[n] - c1[n]) / periods
            out[f"{n}_us_per_period_stat"] = 1e6 * (k2[n] - k1[n]) / periods
        g.wait("plant_simulator", timeout=args.duration * 20 + 120)
        g.stop()
        m = LATENCY.search(plant_log.read_text())
        if m:
            out.update(p50_ms=float(m.group(1)), p99_ms=float(m.group(2)),
                       late_pct=float(m.group(3)))
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="oftc1")
    ap.add_argument("--duration", type=float, default=12.0, help="simulated s per run")
    ap.add_argument("--skip", type=float, default=6.0,
                    help="s skipped after the plant starts (its start-up and the loop's first "
                         "seconds)")
    ap.add_argument("--window", type=float, default=5.0, help="s measured")
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--no-recorder", action="store_true")
    ap.add_argument("--profile", choices=NODES)
    ap.add_argument("--output", default=None, metavar="DIR", help="logs and profiles here")
    args = ap.parse_args()
    os.environ.setdefault("ROS_DOMAIN_ID", "124")
    root = Path(args.output) if args.output else Path(tempfile.mkdtemp(prefix="node_cpu_"))
    runs = []
    for rep in range(args.repeat):
        r = run_once(args, root / f"run{rep}")
        runs.append(r)
        print(f"run {rep + 1}: " + ", ".join(f"{k} {v:.4g}" for k, v in r.items()),
              file=sys.stderr, flush=True)
    print(f"\n{args.scenario}, realtime 1 kHz, {'no recorder' if args.no_recorder else 'recorder on'}"
          f", steady state {args.skip:g}-{args.skip + args.window:g} s after the plant's start; medians "
          f"of {args.repeat} (a shared, loaded 2-core machine)")
    for k in runs[0]:
        print(f"  {k:34s} {statistics.median(r[k] for r in runs if k in r):10.4g}")
    if args.profile:
        prof = root / f"run{args.repeat - 1}" / f"{args.profile}.prof"
        if prof.exists():
            pstats.Stats(str(prof)).sort_stats("tottime").print_stats(25)
        else:
            print(f"no profile written at {prof}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
