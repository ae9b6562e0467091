"""The MuJoCo plant's cost against the native one (issue 24), interleaved in the same minutes.

1. ``period``: the Panda plant's work per 1 ms control period (CPU time of ``Plant.step``
   over 2,000 periods of gravity compensation plus a sine), for the MuJoCo step settings and
   the native plant (10 RK4 substeps), with each setting's largest deviation from the native
   reference over those 2 s: the cross-check's accuracy (1e-6 rad) decides the steps needed.
   Target: the MuJoCo plant with those steps <= 100 µs per period.
2. ``sim``: ``simulate`` of config/panda_mujoco.yaml on its waypoint file, 3 s, on MuJoCo
   and with ``engine: native`` (CPU seconds; the MuJoCo one must be at least as fast).
3. ``realtime`` (``--realtime``): the three nodes at 1 kHz on the wall clock, MuJoCo against
   native, run by run: the plant's late share and p99 latency (``bench/bench_graph.py``'s
   runner; set ROS_DOMAIN_ID).

    .venv/bin/python bench/bench_mujoco_plant.py [--rounds 3] [--realtime --repeat 3]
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

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from ftc_control.core.simulation.closed_loop import Plant, simulate  # noqa: E402
from ftc_control.core.simulation.scenario import load_scenario_with, scenario_path  # noqa: E402

PANDA = scenario_path("panda_mujoco")
QUIET = ["plant_simulator:disturbance.amplitude=[0,0,0,0,0,0,0]",
         "plant_simulator:model.coulomb_friction=[0,0,0,0,0,0,0]"]
AMP = np.array([1, 1, 1, 1, 0.2, 0.2, 0.2])
PERIODS = 2000


def plant(sets: list[str]) -> Plant:
    return Plant.from_params(load_scenario_with(PANDA, sets).params["plant_simulator"])


def reference_run(native: Plant) -> tuple[np.ndarray, np.ndarray]:
    """The native plant under its own gravity compensation plus a sine: (torques, q)."""
    s = native.init()
    taus = np.empty((PERIODS, s.q.size))
    qs = np.empty((PERIODS, s.q.size))
    for k in range(PERIODS):
        taus[k] = native.arm.gravity(s.q) + AMP * np.sin(2 * np.pi * k * 1e-3 + np.arange(7))
        s = native.step(s, taus[k])
        qs[k] = s.q
    return taus, qs


def replay(p: Plant, taus: np.ndarray) -> tuple[float, np.ndarray]:
    """CPU seconds per period of ``p.step`` under the torques, and the positions."""
    s = p.init()
    qs = np.empty_like(taus)
    t0 = time.process_time()
    for k in range(taus.shape[0]):
        s = p.step(s, taus[k])
        qs[k] = s.q
    return (time.process_time() - t0) / taus.shape[0], qs


def bench_period(rounds: int) -> None:
    native = plant(QUIET + ["plant_simulator:engine=native"])
    settings = {"native, 10 RK4 substeps": native}
    for steps in (1, 2, 10):
        settings[f"MuJoCo RK4, {steps} step(s)/period"] = plant(QUIET + [
            f"plant_simulator:mujoco.timestep={1e-3 / steps!r}"])
    settings["MuJoCo implicitfast, 10 steps"] = plant(QUIET + [
        "plant_simulator:mujoco.timestep=0.0001", "plant_simulator:mujoco.integrator=implicitfast"])
    taus, reference = reference_run(native)
    cost: dict[str, list[float]] = {k: [] for k in settings}
    error: dict[str, float] = {}
    for _ in range(rounds):
        for name, p in settings.items():      # interleaved: a change of load hits all
            per, qs = replay(p, taus)
            cost[name].append(per)
            error[name] = float(np.max(np.abs(qs - reference)))
    print("Panda plant, work per 1 ms period (CPU time, best of "
          f"{rounds} interleaved rounds of {PERIODS} periods)")
    print(f"  {'setting':34s} {'µs/period':>10s} {'max |q - native| over 2 s':>27s}")
    for name in settings:
        print(f"  {name:34s} {1e6 * min(cost[name]):10.1f} {error[name]:27.2e}")


def bench_sim(rounds: int) -> None:
    from ftc_control.messages.joint_trajectory import load_yaml
    traj = load_yaml(scenario_path("panda_waypoints"))
    cases = {"mujoco": [], "native": ["plant_simulator:engine=native"]}
    cpu: dict[str, list[float]] = {k: [] for k in cases}
    for _ in range(rounds):
        for name, sets in cases.items():
            sc = load_scenario_with(PANDA, sets)
            t0 = time.process_time()
            simulate(sc, 3.0, trajectories=[(-1, traj)])
            cpu[name].append(time.process_time() - t0)
    print(f"simulate(panda_mujoco, 3 s) CPU seconds, best of {rounds} interleaved: " + ", ".join(
        f"{k} {min(v):.2f} s ({3.0 / min(v):.2f}x real time)" for k, v in cpu.items())
          + f"; MuJoCo / native = {min(cpu['mujoco']) / min(cpu['native']):.2f}")


def bench_realtime(repeat: int, duration: float) -> None:
    from bench_graph import LATENCY, run_once
    runs: dict[str, list[tuple[float, float, float]]] = {"mujoco": [], "native": []}
    extra = {"mujoco": [], "native": ["-p", "engine:=native"]}
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(repeat):
            for name in runs:
                log = run_once("panda_mujoco", "realtime", duration, Path(tmp) / f"{name}{i}",
                               extra[name])
                m = LATENCY.search(log)
                if m:
                    runs[name].append((float(m.group(1)), float(m.group(2)),
                                       float(m.group(3))))
                else:
                    print(f"  {name} run {i}: no latency line in the plant's log")
    print(f"realtime 1 kHz, {duration:g} s per run, {repeat} interleaved runs each (median):")
    for name, rows in runs.items():
        if rows:
            p50, p99, late = (statistics.median(c) for c in zip(*rows))
            print(f"  {name:7s} p50 {p50:.3f} ms, p99 {p99:.3f} ms, late {late:.2f} % "
                  f"(runs: {', '.join(f'{r[2]:.2f} %' for r in rows)})")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--realtime", action="store_true")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--duration", type=float, default=5.0)
    a = ap.parse_args()
    bench_period(a.rounds)
    bench_sim(a.rounds)
    if a.realtime:
        os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        bench_realtime(a.repeat, a.duration)
    return 0


if __name__ == "__main__":
    sys.exit(main())
