"""Figures: the drawing time of each kind, for short and long runs (issue 20: each <= 0.5 s,
whatever the run's length).

Runs: the paper's arm over 30 s at 1 kHz and the Panda over 5 s (offline simulations), and a
7-joint run of 120 s at 1 kHz made of sines (as long as a real log). Each figure is drawn
``--repeat`` times; the best time is printed with the number of points drawn and the share of
the run's samples that is.

Usage::

    .venv/bin/python bench/bench_figures.py [--repeat 3]
"""
from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np


def synthetic(n_joints: int, seconds: float) -> "RunData":  # noqa: F821 - imported below
    from ftc_control.report.data import RunData

    t = np.arange(int(seconds * 1000) + 1) * 1e-3
    rng = np.random.default_rng(1)
    q = np.stack([np.sin((j + 1) * 0.7 * t) for j in range(n_joints)], 1)
    v = np.stack([(j + 1) * 0.7 * np.cos((j + 1) * 0.7 * t) for j in range(n_joints)], 1)
    qd = q + 1e-4 * rng.standard_normal(q.shape)
    p2 = v + 1e-3 * rng.standard_normal(v.shape)
    tau = 10 * v + rng.standard_normal(v.shape)
    return RunData(t, q, v, qd, v, p2, tau, [f"joint{j + 1}" for j in range(n_joints)],
                   "oftc1", "synthetic")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()

    from ftc_control.core.simulation.closed_loop import simulate
    from ftc_control.core.simulation.scenario import load_scenario, scenario_path
    from ftc_control.report import figures as F
    from ftc_control.report.data import RunData

    runs = {
        "two-link, 30 s": RunData.from_sim(simulate(load_scenario(scenario_path("oftc1")), 30.0)),
        "Panda, 5 s": RunData.from_sim(simulate(load_scenario(scenario_path("panda_oftc1")),
                                                5.0)),
        "7 joints, 120 s": synthetic(7, 120.0),
    }
    kinds = {"velocity": F.velocity_figure, "tracking_error": F.tracking_figure,
             "torque": F.torque_figure}
    out = Path(tempfile.mkdtemp(prefix="bench_figures_"))
    worst = 0.0
    print(f"figure drawing time, best of {args.repeat} (target <= 0.5 s each)")
    print(f"{'run':18s} {'figure':16s} {'time [s]':>9s} {'samples':>9s} {'points drawn':>13s}")
    for name, run in runs.items():
        for kind, fn in kinds.items():
            best = np.inf
            for _ in range(args.repeat):
                t0 = time.perf_counter()
                fn(run, out / f"{kind}.png")
                best = min(best, time.perf_counter() - t0)
            drawn = _points(fn, run)
            worst = max(worst, best)
            print(f"{name:18s} {kind:16s} {best:9.3f} {run.t.size:9d} {drawn:13d}")
        t0 = time.perf_counter()
        F.comparison_figures([run, run], out)
        per = (time.perf_counter() - t0) / 3
        worst = max(worst, per)
        print(f"{name:18s} {'compare (each)':16s} {per:9.3f}")
    print(f"target: every figure <= 0.5 s: {'met' if worst <= 0.5 else 'NOT met'} "
          f"(slowest {worst:.3f} s)")


def _points(fn, run) -> int:  # noqa: ANN001
    """Points of the lines a figure draws (its figure captured instead of saved)."""
    from ftc_control.report import figures as F

    got = {}
    save = F._save
    F._save = lambda fig, path: got.setdefault("fig", fig) and path
    try:
        fn(run, Path("unused.png"))
    finally:
        F._save = save
    fig = got["fig"]
    n = sum(len(line.get_xdata()) for ax in fig.axes for line in ax.lines)
    F.plt.close(fig)
    return n


if __name__ == "__main__":
    main()
