"""Robustness to what the controller is not told: plant rotor inertia, on both engines.

Runs a trajectory-following scenario (default ``config/panda_mujoco.yaml``) on random
positions-only waypoints inside the joint limits, away from self-collision
(:func:`ftc_control.core.simulation.waypoints.random_waypoints`, the straight joint-space
segments kept 5 mm clear by MuJoCo's collision check), with the plant's rotor inertia
(``model.armature``, the same on every joint) swept, on the native and the MuJoCo plant.
Per run: the worst joint's RMS tracking error after the first waypoint, the peak |torque| as a
share of the URDF's effort limits, and whether anything diverged or went non-finite.

    .venv/bin/python bench/eval_robustness.py                      # the shipped front
    .venv/bin/python bench/eval_robustness.py --armature 0 0.1 0.3 --seeds 4 \\
        --set ftc_controller:implicit.disturbance_filter=0.0       # without the estimate

Each run is deterministic (the waypoints are seeded by the run's seed), so the figures do not
depend on the machine; only the wall time does.
"""
from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from ftc_control.core.simulation.closed_loop import simulate  # noqa: E402
from ftc_control.core.simulation.scenario import (build_node_objects, load_scenario_with,  # noqa: E402
                                                  mujoco_plant_of)
from ftc_control.core.simulation.waypoints import (mujoco_collision_check,  # noqa: E402
                                                   random_waypoints)
from ftc_control.report.data import RunData  # noqa: E402


def waypoints_for(params: str, sets: list[str], seed: int) -> Any:
    """The seed's collision-free waypoints for the scenario's controller model."""
    sc = load_scenario_with(params, sets + ["plant_simulator:engine=mujoco"])
    model = build_node_objects("ftc_controller", sc.params["ftc_controller"])["nominal"]
    q0 = np.asarray(sc.params["plant_simulator"]["initial_position"], float)
    check = mujoco_collision_check(mujoco_plant_of(sc.params["plant_simulator"]))
    return random_waypoints(seed, model, q0, collides=check)


def run_one(job: tuple[str, list[str], str, float, int]) -> dict[str, Any]:
    """One run: (params, --set list, engine, plant armature, seed) -> its figures."""
    params, sets, engine, armature, seed = job
    arm_set = f"plant_simulator:model.armature=[{','.join([repr(armature)] * 7)}]"
    all_sets = sets + [f"plant_simulator:engine={engine}", arm_set]
    out: dict[str, Any] = {"engine": engine, "armature": armature, "seed": seed}
    t0 = time.perf_counter()
    try:
        cmd = waypoints_for(params, sets, seed)
        sc = load_scenario_with(params, all_sets)
        model = build_node_objects("ftc_controller", sc.params["ftc_controller"])["nominal"]
        end = cmd.points[-1].time_from_start_ns * 1e-9 + 0.5
        r = simulate(sc, end, trajectories=[(-1, cmd)])
        m = RunData.from_sim(r).metrics()
        rms = [m["waypoints"]["joints"][j]["rms_tracking_error_after_first_waypoint_rad"]
               for j in r.joints]
        finite = bool(np.all(np.isfinite(r.q)) and np.all(np.isfinite(r.tau)))
        out.update(rms=float(max(rms)), joint=r.joints[int(np.argmax(rms))],
                   torque_share=float(np.max(np.abs(r.tau) / model.effort_limit)),
                   finite=finite, diverged=bool(max(rms) > 0.1 or not finite))
    except Exception as exc:  # noqa: BLE001 - a failed run is a row with its reason
        out.update(rms=float("nan"), diverged=True, finite=False, error=str(exc)[:300])
    out["wall_s"] = time.perf_counter() - t0
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--params", default=str(ROOT / "config" / "panda_mujoco.yaml"))
    ap.add_argument("--armature", nargs="+", type=float, default=[0.0, 0.03, 0.1, 0.2, 0.3],
                    help="plant rotor inertias to try (kg·m², every joint)")
    ap.add_argument("--seeds", type=int, default=6, help="random waypoint sets per point")
    ap.add_argument("--engines", nargs="+", default=["mujoco", "native"])
    ap.add_argument("--set", action="append", default=[], metavar="[NODE:]NAME=VALUE")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--output", type=Path, help="write the rows as JSON lines here")
    a = ap.parse_args(argv)
    jobs = [(a.params, list(a.set), e, arm, s) for e in a.engines for arm in a.armature
            for s in range(1, a.seeds + 1)]
    rows = []
    with mp.get_context("fork").Pool(a.workers) as pool:
        for i, row in enumerate(pool.imap(run_one, jobs), 1):
            rows.append(row)
            print(f"\r{i}/{len(jobs)} runs", end="", file=sys.stderr, flush=True)
    print(file=sys.stderr)
    if a.output:
        a.output.write_text("".join(json.dumps(r) + "\n" for r in rows))
    print(f"{a.params} {' '.join(a.set)}")
    print(f"{'engine':8s} {'armature':>9s} {'worst RMS (rad)':>16s} {'median RMS':>11s} "
          f"{'peak |τ|/limit':>15s} {'diverged':>9s}")
    for e in a.engines:
        for arm in a.armature:
            sel = [r for r in rows if r["engine"] == e and r["armature"] == arm]
            rms = np.array([r["rms"] for r in sel], float)
            div = sum(r["diverged"] for r in sel)
            share = max((r.get("torque_share", float("nan")) for r in sel), default=float("nan"))
            worst = float(np.nanmax(rms)) if np.any(np.isfinite(rms)) else float("nan")
            print(f"{e:8s} {arm:9.3g} {worst:16.3e} {float(np.nanmedian(rms)):11.3e} "
                  f"{share:15.3f} {div:5d}/{len(sel)}")
    for r in rows:
        if "error" in r:
            print(f"  {r['engine']} armature {r['armature']} seed {r['seed']}: {r['error']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
