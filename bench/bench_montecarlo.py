"""``ftc montecarlo`` wall time (issue 11's target: 200 runs of 5 s at 1 kHz, 10 kHz plant,
under 60 s on a 2-core machine).

Runs the command as a user would (a subprocess), on config/oftc1_implicit.yaml: 200 plants, and
by default the paired baseline (the shipped explicit OFTC1) on the same plants, i.e. 400
closed-loop runs. For scale it also times one closed-loop run in this process, so the ratio
(wall time) / (runs x one run / cores) shows what the process pool costs; other load on the
machine shifts both alike.

    python bench/bench_montecarlo.py [--runs 200] [--duration 5] [--baseline | --no-baseline]
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from ftc_control.core.simulation.scenario import load_scenario, scenario_path
from ftc_control.core.simulation.closed_loop import simulate

TARGET_S = 60.0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=200)
    ap.add_argument("--duration", type=float, default=5.0)
    ap.add_argument("--no-baseline", action="store_true",
                    help="run the implicit scenario only (200 runs instead of 400)")
    args = ap.parse_args()
    params = scenario_path("oftc1_implicit")
    sc = load_scenario(params)
    simulate(sc, 0.1)                      # numba: load the kernels before timing
    t0 = time.perf_counter()
    simulate(sc, args.duration)
    one = time.perf_counter() - t0
    ftc = Path(sys.executable).with_name("ftc")
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [str(ftc), "montecarlo", "--params", str(params), "--runs", str(args.runs),
               "--duration", str(args.duration), "--output", tmp, "--quiet"]
        if args.no_baseline:
            cmd += ["--baseline", "none"]
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True)
        wall = time.perf_counter() - t0
    versions = 1 if args.no_baseline else 2
    cores = os.cpu_count() or 1
    ideal = args.runs * versions * one / cores
    print(f"ftc montecarlo: {args.runs} plants x {versions} version(s), {args.duration:g} s each, "
          f"{cores} cores: {wall:.1f} s (target < {TARGET_S:g} s: "
          f"{'met' if wall < TARGET_S else 'NOT met'})")
    print(f"one run of the implicit scenario in this process: {one:.3f} s; "
          f"runs x one run / cores = {ideal:.1f} s; ratio {wall / ideal:.2f} "
          f"(start-up, the baseline's RK4 observer, figures and other load)")
    return 0 if wall < TARGET_S else 1


if __name__ == "__main__":
    sys.exit(main())
