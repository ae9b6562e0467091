"""The paper's observers and the Kalman filter in the paper's closed loops (ftc sim).

For each scenario (oftc1: (22) with observer (27); oftc2: (42) with observer (43)): the
shipped run, then the same scenario with ``observer_type: kalman``, its noise tuned by
ftc tune-observer's method on the positions of the shipped run (no velocity), without
and with the model's F̂ = U as the filter's input. Prints, per joint, the RMS tracking
error and the RMS velocity-estimation error over t > 1 s (the window of metrics.json).

    .venv/bin/python bench/eval_observers.py [--duration 3]
"""
from __future__ import annotations

import argparse

import numpy as np

from ftc_control.core.tuning import observer as TU
from ftc_control.core.simulation.scenario import load_scenario_with, scenario_path
from ftc_control.core.simulation.closed_loop import simulate


def row(name: str, r) -> str:  # noqa: ANN001
    late = r.t > 1.0
    e = np.sqrt(np.mean((r.q - r.qd)[late] ** 2, axis=0))
    v = np.sqrt(np.mean((r.p2 - r.v)[late] ** 2, axis=0))
    return (f"  {name:<34} tracking {e[0]:.5f} {e[1]:.5f} rad   velocity estimate "
            f"{v[0]:.4f} {v[1]:.4f} rad/s")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=3.0)
    a = ap.parse_args()
    for scenario in ("oftc1", "oftc2"):
        base = simulate(load_scenario_with(scenario_path(scenario), []), a.duration)
        fit = TU.tune_kalman(base.t, base.q_meas)
        s = [float(x) for x in fit.config.arrays["s"]]
        r = [float(x) for x in fit.config.arrays["r"]]
        print(f"{scenario}: Kalman noise tuned on the shipped run's positions: process "
              f"{s[0]:.3g} {s[1]:.3g}, measurement {r[0]:.3g} {r[1]:.3g}, gate "
              f"{fit.maneuver_gate:g}")
        print(row(f"{scenario} as shipped", base))
        for model_input in ("false", "true"):
            ov = ["velocity_observer:observer_type=kalman",
                  f"velocity_observer:kalman.model_input={model_input}",
                  f"velocity_observer:kalman.process_noise=[{s[0]!r}, {s[1]!r}]",
                  f"velocity_observer:kalman.measurement_noise=[{r[0]!r}, {r[1]!r}]",
                  f"velocity_observer:kalman.maneuver_gate={float(fit.maneuver_gate)!r}"]
            try:
                k = simulate(load_scenario_with(scenario_path(scenario), ov), a.duration)
                print(row(f"kalman, model input {model_input}", k))
            except Exception as exc:  # noqa: BLE001 (a diverging run is a result too)
                print(f"  kalman, model input {model_input}: {exc}")


if __name__ == "__main__":
    main()
