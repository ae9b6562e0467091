"""Simulated encoder (issue 6): observer vs backward difference, and the gain sweep.

A known trajectory (t, q_true, v_true) is read through the sensor model (1 kHz,
2^16 counts/rev, ±0.1 ms jitter, stamps = true instants). The observer's RMS velocity
error after the convergence time is compared with the backward difference's, and a
sweep of the bound (gains ∝ powers of it) shows the trade: too low a bound loses
exactness (lag, then divergence), higher bounds amplify quantization.

`evaluate` takes any trajectory function, so the two-link plant can replace the
synthetic one: pass ``trajectory(t) -> (q_true, v_true)`` evaluated at the true
sampling instants.

    .venv/bin/python bench/eval_encoder.py [OUTPUT_DIR] [--plant]   (default runs/eval_encoder/)

``--plant`` uses the two-link plant of the paper (Theorem 3.1's closed loop) instead of the
synthetic trajectory, with the bounds of its true motion, and adds the model-based (27) row.
"""
from __future__ import annotations

import sys
from pathlib import Path
from typing import Callable

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ftc_control.core.observers import baselines
from ftc_control.core.observers import differentiator as D
from ftc_control.core.dynamics import sensor  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
W1, W2 = 2 * np.pi, 2 * np.pi * 0.37


def synthetic(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """sin(2πt)-like reference on two joints (amplitude ~1 rad); (q, v) of shape (N, 2)."""
    q = np.stack([np.sin(W1 * t) + 0.3 * np.sin(W2 * t + 1.0),
                  0.8 * np.sin(W1 * t + 0.5) - 0.2 * np.cos(W2 * t)], 1)
    v = np.stack([W1 * np.cos(W1 * t) + 0.3 * W2 * np.cos(W2 * t + 1.0),
                  0.8 * W1 * np.cos(W1 * t + 0.5) + 0.2 * W2 * np.sin(W2 * t)], 1)
    return q, v


#: Bounds of the synthetic trajectory: max |q''| and max |q'''| per joint.
ACC_BOUND = np.array([W1 ** 2 + 0.3 * W2 ** 2, 0.8 * W1 ** 2 + 0.2 * W2 ** 2])
JERK_BOUND = np.array([W1 ** 3 + 0.3 * W2 ** 3, 0.8 * W1 ** 3 + 0.2 * W2 ** 3])


def evaluate(t: np.ndarray, q_meas: np.ndarray, v_true: np.ndarray,
             cfg: D.DifferentiatorConfig, t_conv: float) -> tuple[np.ndarray, np.ndarray]:
    """RMS velocity error per joint after ``t_conv`` of the observer and of the BD."""
    _, p2 = D.run(cfg, t, q_meas)
    after = t > t[0] + t_conv
    return (baselines.rms(p2 - v_true, after),
            baselines.rms(baselines.backward_difference(t, q_meas) - v_true, after))


def sample(trajectory: Callable, duration: float = 6.0, rate: float = 1000.0,
           counts: int = 2 ** 16, jitter: float = 1e-4, seed: int = 2024):
    scfg = sensor.SensorConfig(counts_per_rev=counts, stamp_jitter=jitter)
    t_nom = np.arange(0.0, duration, 1.0 / rate)
    t, q_meas, _, v = sensor.sample_trajectory(scfg, t_nom, trajectory, np.random.default_rng(seed))
    return t, q_meas, v


def plant_run(duration: float = 6.0):  # noqa: ANN201
    """The two-link plant (Theorem 3.1's closed loop, ftc_state) through the same encoder.

    Returns t, q_meas, v_true, the (27) observer's estimate of the closed loop, and the
    acceleration and jerk bounds of the true motion after 1 s.
    """
    from ftc_control.core.simulation.scenario import load_scenario_with, scenario_path
    from ftc_control.core.simulation.closed_loop import simulate
    r = simulate(load_scenario_with(scenario_path("ftc_state"), [
        "plant_simulator:sensor.counts_per_revolution=65536",
        "plant_simulator:sensor.stamp_jitter=0.0001"]), duration)
    after = r.t > 1.0
    acc = np.gradient(r.v, r.t, axis=0)
    jerk = np.gradient(acc, r.t, axis=0)
    return (r.t, r.q_meas, r.v, r.p2, np.abs(acc[after]).max(0), np.abs(jerk[after]).max(0))


def main() -> None:
    global ACC_BOUND, JERK_BOUND
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    out = Path(args[0]) if args else ROOT / "runs" / "eval_encoder"
    out.mkdir(parents=True, exist_ok=True)
    if "--plant" in sys.argv:
        t, qm, v, p2_model, ACC_BOUND, JERK_BOUND = plant_run()
        after = t > 1.0
        e_m = baselines.rms(p2_model - v, after)
        e_b = baselines.rms(baselines.backward_difference(t, qm) - v, after)
        print(f"two-link plant (ftc_state), observer (27) with the model: RMS error "
              f"{e_m[0]:.4f} {e_m[1]:.4f} rad/s, ratio {e_m[0] / e_b[0]:.3f} {e_m[1] / e_b[1]:.3f}")
    else:
        t, qm, v = sample(synthetic)
    t_conv = 1.0
    print("1 kHz, 2^16 counts/rev, ±0.1 ms jitter; RMS velocity error after "
          f"{t_conv:g} s [rad/s]; ratio = observer / backward difference")
    print(f"{'observer':<34}{'bound x':>8}{'joint1':>9}{'joint2':>9}{'ratio1':>8}{'ratio2':>8}")
    mults = np.geomspace(0.5, 30, 22)
    sweep = {}
    for order, bound in ((1, ACC_BOUND), (2, JERK_BOUND)):
        rows = []
        for mlt in mults:
            e_obs, e_bd = evaluate(t, qm, v, D.gains_for_bound(mlt * bound, order=order), t_conv)
            rows.append(e_obs)
        sweep[order] = np.array(rows)
        for mlt in (1.2, 3.0):
            e_obs, e_bd = evaluate(t, qm, v, D.gains_for_bound(mlt * bound, order=order), t_conv)
            label = "order 1 (super-twisting), La" if order == 1 else "order 2 (RED), Lj"
            print(f"{label:<34}{mlt:>8.1f}{e_obs[0]:>9.4f}{e_obs[1]:>9.4f}"
                  f"{e_obs[0] / e_bd[0]:>8.3f}{e_obs[1] / e_bd[1]:>8.3f}")
    print(f"{'backward difference':<34}{'':>8}{e_bd[0]:>9.4f}{e_bd[1]:>9.4f}")

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.6))
    ax = axes[0]
    for order, style, col in ((1, "o-", "tab:blue"), (2, "s-", "tab:green")):
        ax.loglog(mults, sweep[order][:, 0], style, ms=4, color=col,
                  label=f"order {order} ({'La' if order == 1 else 'Lj'} = x · true bound)")
    ax.axhline(e_bd[0], color="tab:orange", ls="--", label="backward difference")
    ax.axhline(0.5 * e_bd[0], color="gray", ls=":", label="target 0.5 x BD")
    ax.axvline(1.0, color="k", lw=0.6)
    ax.set_ylim(0.005, 2.0)
    ax.set_xlabel("bound used for the gains / true bound of the trajectory")
    ax.set_ylabel("RMS velocity error after 1 s [rad/s], joint 1")
    ax.set_title("Gain sweep: below 1x exactness is lost (lag, divergence);\n"
                 "above it the error grows with the gains (quantization noise)", fontsize=9)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    ax = axes[1]
    sel = (t > 2.0) & (t < 2.25)
    for mlt, col in ((1.2, "tab:blue"), (30.0, "tab:red")):
        _, p2 = D.run(D.gains_for_bound(mlt * JERK_BOUND, order=2), t, qm)
        ax.plot(t[sel], (p2 - v)[sel, 0], color=col, lw=1, label=f"order 2, Lj = {mlt:g} x bound")
    bd = baselines.backward_difference(t, qm)
    ax.plot(t[sel], (bd - v)[sel, 0], ".", color="tab:orange", ms=2, label="backward difference")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("velocity error [rad/s], joint 1")
    ax.set_title("Error over 0.25 s (2^16 counts/rev quantization at 1 kHz)", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    name = "encoder_sweep_plant.png" if "--plant" in sys.argv else "encoder_sweep.png"
    fig.savefig(out / name, dpi=110)
    plt.close(fig)
    print(f"figure: {out / name}")


if __name__ == "__main__":
    main()
