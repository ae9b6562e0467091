"""Real data: the identified UR10e model in the velocity observer, against actual_qd.

``ftc identify`` on ur-20_02_12-50sec_12harm.csv gives config/ur10e_identified.yaml;
``ftc tune-observer --model-input`` on the same file (positions and drive gain x current)
gives the Kalman filter with the model's acceleration as input. Scored on the two other
files against the measured velocity actual_qd (lag 0), beside the model-free Kalman filter
of config/ur10e_kalman.yaml and the backward difference. Also prints the torque prediction
of the identified model on each file against the URDF's.

    .venv/bin/python bench/eval_ur10e_identified.py [OUTPUT_DIR]   (default runs/eval_ur10e_identified/)
"""
from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

import numpy as np

from ftc_control.core.dynamics import identification as ID
from ftc_control.core.observers import baselines
from ftc_control.core.simulation.scenario import read_params_file
from ftc_control.offline_observation import CsvColumns, load_csv, load_observer_settings, observe
from ftc_control.offline_observation import identify as IF
from ftc_control.offline_observation.tuning import tune_file, write_tuned_params

ROOT = Path(__file__).resolve().parents[1]
DATA = Path(os.environ.get("FTC_SHARED_DATA", ROOT / ".." / "shared" / "data")) / "ur10e-mamedov2020"
FILES = ["ur-20_02_12-50sec_12harm.csv", "ur-20_01_17-ptp_10_points.csv", "ur-20_01_22-joint_1.csv"]
GAINS = np.array([10.0, 10.6956, 8.4566, 9.0029, 9.4800, 10.1232])
IDENTIFIED = ROOT / "config" / "ur10e_identified.yaml"
KALMAN = ROOT / "config" / "ur10e_kalman.yaml"


def held(est, n_in: int) -> np.ndarray:
    at = np.searchsorted(est.samples, np.arange(n_in), side="right") - 1
    return est.p2[np.maximum(at, 0)]


def tuned_model_based(out_dir: Path, kind: str = "kalman") -> object:
    settings = load_observer_settings(IDENTIFIED)
    csv = CsvColumns(position_cols=list(range(1, 7)), effort_cols=list(range(13, 19)))
    done = tune_file(DATA / FILES[0], settings, csv=csv, model_based=True, effort_scale=GAINS)
    path = out_dir / f"ur10e_model_{kind}.yaml"
    write_tuned_params(path, done, read_params_file(IDENTIFIED), overwrite=True,
                       observer_type=kind, model_input=kind == "kalman")
    return load_observer_settings(path)


def main() -> None:
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "runs" / "eval_ur10e_identified"
    out.mkdir(parents=True, exist_ok=True)
    if not (DATA / FILES[0]).exists():
        print(f"missing {DATA / FILES[0]} (set FTC_SHARED_DATA)")
        return
    obs = {"kalman (model-free, ur10e_kalman.yaml)": load_observer_settings(KALMAN),
           "kalman + identified model": tuned_model_based(out, "kalman"),
           "(43) + identified model": tuned_model_based(out, "sliding_mode")}
    print("RMS velocity error vs actual_qd [mrad/s] per joint; pooled; ratio to the backward "
          "difference")
    pooled: dict[str, list[float]] = {k: [] for k in ["backward difference", *obs]}
    for name in FILES[1:]:
        log = load_csv(DATA / name, position_cols=range(1, 7), velocity_cols=range(7, 13),
                       effort_cols=range(13, 19))
        mask = np.arange(log.t.size) > 0
        bd = baselines.backward_difference(log.t, log.q)
        e_bd = baselines.rms(bd - log.v, mask)
        print(f"{name}:")
        print(f"  {'backward difference':<40} " + " ".join(f"{x * 1e3:7.2f}" for x in e_bd))
        pooled["backward difference"].append(float(np.sum(e_bd ** 2)))
        for key, s in obs.items():
            est = observe(s, log.t, log.q, effort=log.effort * GAINS)
            e = baselines.rms(held(est, log.t.size) - log.v, mask)
            pooled[key].append(float(np.sum(e ** 2)))
            print(f"  {key:<40} " + " ".join(f"{x * 1e3:7.2f}" for x in e)
                  + f"   ratio {np.sqrt(np.sum(e ** 2) / np.sum(e_bd ** 2)):.3f}")
    ref = np.sqrt(np.sum(pooled["backward difference"]))
    for key, vals in pooled.items():
        print(f"pooled over both files: {key:<40} {np.sqrt(np.sum(vals)) / ref:.3f} x BD")
    setup = IF.load_setup(IDENTIFIED)
    spec = ID.FilterSpec(**{k: v for k, v in IF.spec_of(IDENTIFIED).items()
                            if k in ("cutoff_hz", "order", "velocity_zero")})
    csv = CsvColumns(position_cols=list(range(1, 7)), velocity_cols=list(range(7, 13)),
                     effort_cols=list(range(13, 19)))
    print("torque RMS [N·m] per joint, URDF -> identified (ratio); pooled")
    for name in FILES:
        val = IF.validate_file(DATA / name, setup, csv=csv, effort_scale=GAINS, spec=spec)
        ru, ri = val.rms("urdf"), val.rms("identified")
        print(f"  {name}: " + ", ".join(f"{u:.3g}->{i:.3g} ({i / u:.3f})" for u, i in zip(ru, ri))
              + f"; pooled {val.pooled('urdf'):.3g} -> {val.pooled('identified'):.3g} "
              f"({val.pooled('identified') / val.pooled('urdf'):.3f})")


if __name__ == "__main__":
    main()
