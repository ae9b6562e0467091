"""Real-time factor of the offline closed loop (issue 2's target: >= 20x for OFTC1).

5 s of OFTC1 at 1 kHz control with 10 RK4 substeps (10 kHz plant), on one core. For scale, the
same plant integrated by a straightforward per-step numpy loop (np.linalg.solve on each RK4
stage) is timed in the same run.

    python bench/bench_sim.py [--duration 5] [--repeat 5] [--with-bag]
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ftc_control.core.dynamics.model import TwoLinkArm
from ftc_control.core.simulation.scenario import load_scenario, scenario_path
from ftc_control.core.simulation.closed_loop import simulate


def naive_plant(duration: float) -> float:
    """Plant alone, per-step numpy: 10 kHz RK4 with np.linalg.solve (the 'straightforward' loop)."""
    p = np.array(TwoLinkArm.paper_actual().inertia)
    fv = np.array([0.534684, 0.001])
    fc = np.array([0.81958, 0.002])

    def f(q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        c2, s2 = np.cos(q[1]), np.sin(q[1])
        m = np.array([[p[0] + p[1] + 2 * p[2] * c2 - 2 * p[3] * s2, p[1] + p[2] * c2 - p[3] * s2],
                      [p[1] + p[2] * c2 - p[3] * s2, p[1]]])
        b = p[2] * s2 + p[3] * c2
        cm = np.array([[-2 * b * v[1], -b * v[1]], [b * v[0], 0.0]])
        return np.linalg.solve(m, tau - cm @ v - fv * v - fc * np.sign(v))

    q, v, tau = np.array([0.2, 0.2]), np.zeros(2), np.zeros(2)
    h = 1e-4
    t0 = time.perf_counter()
    for _ in range(int(round(duration / h))):
        k1q, k1v = v, f(q, v, tau)
        k2q, k2v = v + h / 2 * k1v, f(q + h / 2 * k1q, v + h / 2 * k1v, tau)
        k3q, k3v = v + h / 2 * k2v, f(q + h / 2 * k2q, v + h / 2 * k2v, tau)
        k4q, k4v = v + h * k3v, f(q + h * k3q, v + h * k3v, tau)
        q = q + h / 6 * (k1q + 2 * k2q + 2 * k3q + k4q)
        v = v + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
    return time.perf_counter() - t0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--duration", type=float, default=5.0)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--with-bag", action="store_true", help="also time writing the bag")
    args = ap.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})  # one core
    sc = load_scenario(scenario_path("oftc1"))
    simulate(sc, 0.01)  # compile (numba cache) outside the timing
    sims = []
    bags = []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        result = simulate(sc, args.duration)
        sims.append(time.perf_counter() - t0)
        if args.with_bag:
            from ftc_control.cli.sim import write_sim_bag
            with tempfile.TemporaryDirectory() as tmp:
                t0 = time.perf_counter()
                write_sim_bag(result, sc, Path(tmp) / "bag")
                bags.append(time.perf_counter() - t0)
    naive = naive_plant(min(args.duration, 1.0)) * (args.duration / min(args.duration, 1.0))
    best, med = min(sims), statistics.median(sims)
    print(f"scenario oftc1, {args.duration:g} s simulated, 1 kHz control, 10 kHz RK4 plant, 1 core")
    print(f"{'what':44s} {'seconds':>9s} {'real-time factor':>17s}")
    print(f"{'closed loop (median of %d)' % args.repeat:44s} {med:9.3f} {args.duration / med:16.1f}x")
    print(f"{'closed loop (best)':44s} {best:9.3f} {args.duration / best:16.1f}x")
    if bags:
        mb = statistics.median(bags)
        print(f"{'closed loop + bag (6 topics), median':44s} {med + mb:9.3f} "
              f"{args.duration / (med + mb):16.1f}x")
    print(f"{'naive numpy plant alone (no control)':44s} {naive:9.3f} {args.duration / naive:16.1f}x")
    print(f"speed-up of the closed loop over the naive plant alone: {naive / med:.1f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
