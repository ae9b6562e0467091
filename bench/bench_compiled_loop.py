"""The compiled closed loop against the Python loop (issue 25), in steps per core-second.

``simulate(scenario, duration, engine="compiled")`` and ``engine="python"`` of the same
scenario, timed with ``time.process_time`` (this process's CPU time: the machine is shared,
and waiting for a core does not count) and interleaved round by round, so that both are
measured in the same minutes. The ratio of each round is compiled rate / Python rate; the
median over the rounds is compared with the targets of issue 25 (two-link OFTC1 >= 10x,
Panda OFTC1 >= 3x). A first untimed call of each loads numba's kernels.

    .venv/bin/python bench/bench_compiled_loop.py [--rounds 5] [--duration 2]
"""
from __future__ import annotations

import argparse
import statistics
import time

from ftc_control.core.simulation.closed_loop import sample_count, simulate
from ftc_control.core.simulation.scenario import load_scenario, scenario_path

#: scenario -> target ratio
TARGETS = {"oftc1": 10.0, "panda_oftc1": 3.0}


def cpu_seconds(fn) -> float:  # noqa: ANN001
    t0 = time.process_time()
    fn()
    return time.process_time() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--duration", type=float, default=2.0, help="simulated s per run")
    ap.add_argument("--only", nargs="*", choices=sorted(TARGETS), default=list(TARGETS))
    args = ap.parse_args()
    print(f"steps per core-second (time.process_time), {args.rounds} interleaved rounds of "
          f"{args.duration:g} s simulated; shared machine")
    print(f"{'scenario':12s} {'compiled':>12s} {'python':>12s} {'ratio med':>10s} "
          f"{'min':>6s} {'max':>6s} {'target':>8s}")
    for name in args.only:
        sc = load_scenario(scenario_path(name))
        steps = sample_count(sc, args.duration)
        for engine in ("compiled", "python"):
            simulate(sc, 0.01, engine=engine)
        rates: dict[str, list[float]] = {"compiled": [], "python": []}
        ratios = []
        for _ in range(args.rounds):
            for engine in ("compiled", "python"):
                rates[engine].append(steps / cpu_seconds(
                    lambda: simulate(sc, args.duration, engine=engine)))
            ratios.append(rates["compiled"][-1] / rates["python"][-1])
        med = statistics.median(ratios)
        target = TARGETS[name]
        print(f"{name:12s} {statistics.median(rates['compiled']):12.0f} "
              f"{statistics.median(rates['python']):12.0f} {med:9.2f}x {min(ratios):5.2f}x "
              f"{max(ratios):5.2f}x {'>= ' + format(target, 'g') + 'x':>8s} "
              f"{'met' if med >= target else 'NOT met'}")


if __name__ == "__main__":
    main()
