"""Write an excitation trajectory for ``ftc identify`` (a JointTrajectory file).

Per joint a sum of harmonics of a slow fundamental that starts at rest at the scenario's
initial position and returns there (``ftc_control.core.simulation.waypoints.excitation``),
inside the joint and velocity limits of the controller's URDF and, where the plant is on
MuJoCo, kept 5 mm clear of self-collision.

    .venv/bin/python tools/make_excitation.py config/panda_mujoco.yaml config/panda_excitation.yaml
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from ftc_control.core.simulation.scenario import (build_node_objects, load_scenario_with,  # noqa: E402
                                                  mujoco_plant_of)
from ftc_control.core.simulation.waypoints import excitation, mujoco_collision_check  # noqa: E402
from ftc_control.messages.joint_trajectory import to_yaml_doc  # noqa: E402


def _round(x: object) -> object:
    if isinstance(x, list):
        return [_round(v) for v in x]
    if isinstance(x, float):
        return float(f"{x:.7g}")
    if isinstance(x, dict):
        return {k: _round(v) for k, v in x.items()}
    return x


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("params", help="the scenario (its controller's URDF, its initial position)")
    ap.add_argument("output", help="the trajectory file to write")
    ap.add_argument("--duration", type=float, default=20.0, help="seconds (default 20)")
    ap.add_argument("--base-hz", type=float, default=0.1, help="fundamental (default 0.1 Hz)")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    sc = load_scenario_with(a.params, ["plant_simulator:engine=mujoco"])
    model = build_node_objects("ftc_controller", sc.params["ftc_controller"])["nominal"]
    q0 = np.asarray(sc.params["plant_simulator"]["initial_position"], float)
    check = mujoco_collision_check(mujoco_plant_of(sc.params["plant_simulator"]))
    cmd = excitation(model, q0, duration=a.duration, base_hz=a.base_hz, seed=a.seed,
                     collides=check)
    head = (f"# An excitation for ftc identify, from {Path(a.params).name}: written by\n"
            f"#   tools/make_excitation.py {a.params} {a.output} --duration {a.duration:g} "
            f"--base-hz {a.base_hz:g} --seed {a.seed}\n")
    Path(a.output).write_text(head + yaml.safe_dump(_round(to_yaml_doc(cmd)), sort_keys=False,
                                                    default_flow_style=None, width=120))
    print(f"wrote {a.output}: {len(cmd.points)} points over {a.duration:g} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
