"""Offline closed loop of a URDF robot (issue 10's target: the Panda at >= 5x real time).

``ftc sim``'s loop (``simulate``) of ``config/panda_oftc1.yaml``: 5 s at 1 kHz control with
10 RK4 substeps (10 kHz plant), 7 joints, on one core; the two-link OFTC1 beside it. In the
same run, the plant alone two ways, to show why the plant has its own compiled dynamics
(core/dynamics/rigid_body.py): the compiled RK4 kernel, and the same RK4 written in Python around
``pinocchio.aba`` (what the plant would cost on Pinocchio's bindings alone).

    .venv/bin/python bench/bench_urdf_sim.py [--duration 5] [--repeat 5]
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

import numpy as np

from ftc_control.core.simulation.scenario import build_node_objects, config_dir, load_scenario
from ftc_control.core.simulation.closed_loop import simulate


def time_sim(path: str, duration: float, repeat: int) -> list[float]:
    sc = load_scenario(path)
    simulate(sc, 0.05)    # compile / load the kernels
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        simulate(sc, duration)
        out.append(time.perf_counter() - t0)
    return out


def plant_two_ways(duration: float) -> tuple[float, float]:
    """Seconds for ``duration`` s of the Panda plant alone: compiled kernel, Python + pin.aba."""
    import pinocchio as pin
    sc = load_scenario(config_dir() / "panda_oftc1.yaml")
    model = build_node_objects("plant_simulator", sc.params["plant_simulator"])["plant"]
    q0 = np.array(sc.params["plant_simulator"]["initial_position"])
    tau = model.gravity(q0)
    zero = np.zeros(7)
    steps = int(round(duration * 1000))
    model.integrate(q0, zero, tau, 0.0, 1e-3, 10, zero, 0.0)
    t0 = time.perf_counter()
    q, v = q0, zero
    for k in range(steps):
        q, v = model.integrate(q, v, tau, k * 1e-3, 1e-3, 10, zero, 0.0)
    compiled = time.perf_counter() - t0

    m, d, h = model.pin_model, model.pin_model.createData(), 1e-4
    aba = pin.aba
    t0 = time.perf_counter()
    q, v = q0.copy(), zero.copy()
    for _ in range(steps * 10):
        a1 = aba(m, d, q, v, tau)
        v2 = v + 0.5 * h * a1
        a2 = aba(m, d, q + 0.5 * h * v, v2, tau)
        v3 = v + 0.5 * h * a2
        a3 = aba(m, d, q + 0.5 * h * v2, v3, tau)
        v4 = v + h * a3
        a4 = aba(m, d, q + h * v3, v4, tau)
        q = q + h / 6 * (v + 2 * v2 + 2 * v3 + v4)
        v = v + h / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
    python = time.perf_counter() - t0
    return compiled, python


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--duration", type=float, default=5.0)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    try:
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})   # one core
    except (AttributeError, OSError):
        pass
    print(f"{args.duration:g} s simulated, 1 kHz control, 10 kHz RK4 plant, one core, "
          f"median of {args.repeat}; load average {os.getloadavg()[0]:.2f}")
    print(f"{'what':44s} {'seconds':>8s} {'real-time factor':>17s}")
    for label, path in (("ftc sim loop, Panda (7 joints, URDF)", config_dir() / "panda_oftc1.yaml"),
                        ("ftc sim loop, two-link OFTC1 (49)", config_dir() / "oftc1.yaml")):
        times = time_sim(str(path), args.duration, args.repeat)
        med = statistics.median(times)
        print(f"{label:44s} {med:8.3f} {args.duration / med:16.1f}x")
    compiled, python = plant_two_ways(args.duration)
    print(f"{'Panda plant alone, compiled kernel':44s} {compiled:8.3f} "
          f"{args.duration / compiled:16.1f}x")
    print(f"{'Panda plant alone, Python RK4 on pin.aba':44s} {python:8.3f} "
          f"{args.duration / python:16.1f}x")
    print(f"compiled plant / Python-on-Pinocchio plant: {python / compiled:.1f}x faster")
    return 0


if __name__ == "__main__":
    sys.exit(main())
