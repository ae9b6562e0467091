"""Throughput of the velocity observer core for 7 joints on one core.

Prints samples/s of: the batch kernel (run) for the super-twisting (order 1), the
paper's (27) exponents (Newton solve), the order-2 differentiator, the time base
plan, and the per-sample step() the node uses. Target (issue 6): >= 100,000 samples/s
for 7 joints (batch path of `ftc observe`).

    .venv/bin/python bench/bench_observer_throughput.py [N]
"""
from __future__ import annotations

import sys

import numpy as np

from ftc_control.core.observers import differentiator as D
from ftc_control.core.observers import timebase as T

from timing import best   # bench/timing.py: the script's own folder is on sys.path


def _best(fn, repeats: int = 3) -> float:
    fn()  # compile / warm up
    return best(fn, repeats)


def main() -> None:
    n_samples = int(sys.argv[1]) if len(sys.argv) > 1 else 200_000
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.uniform(0.9e-3, 1.1e-3, n_samples))
    q = np.sin(2 * np.pi * t[:, None] + np.arange(7)) + rng.normal(0, 1e-4, (n_samples, 7))
    cases = {
        "run, order 1 (super-twisting)": D.gains_for_bound(np.full(7, 50.0)),
        "run, order 1, paper (27) beta=0.7/0.4": D.DifferentiatorConfig(
            l1=np.full(7, 30.0), l2=np.full(7, 500.0), beta1=0.7, beta2=0.4),
        "run, order 2": D.gains_for_bound(np.full(7, 300.0), order=2),
    }
    rows = []
    for name, cfg in cases.items():
        rows.append((name, n_samples / _best(lambda: D.run(cfg, t, q))))
    tb = T.TimebaseConfig()
    rows.append(("timebase.plan", n_samples / _best(lambda: T.plan(tb, t, None, q))))
    m = min(n_samples, 20_000)
    cfg = cases["run, order 1 (super-twisting)"]

    def per_sample() -> None:
        st = D.initial_state(q[0])
        for k in range(1, m):
            st, _, _ = D.step(cfg, st, t[k] - t[k - 1], q[k])

    rows.append(("step() per sample (node path)", m / _best(per_sample, 1)))
    print(f"{'7 joints, N = ' + str(n_samples):<42} {'samples/s':>12} {'x target':>9}")
    for name, rate in rows:
        print(f"{name:<42} {rate:>12,.0f} {rate / 1e5:>9.1f}")


if __name__ == "__main__":
    main()
