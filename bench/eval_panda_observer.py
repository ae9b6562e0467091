"""Simulation: model-based velocity observers for a Panda whose model is not the URDF's.

A Panda that differs from example-robot-data's by drawn amounts (inertials, a tool, link-side
friction, torque-sensor offsets; test/ftc_testing/panda_log.py), streamed at 1 kHz as a host
logs it (host-clock stamps, lost ticks, repeated rows), with measured link-side torques in
``effort``. Scored against the true velocity of each row (RMS over the joints, from row 200
on: the motion starts at speed, and the first samples' error is each filter's start from
rest, not its tracking), beside the backward difference on the stamps:

* the model-free Kalman filter ``ftc tune-observer`` writes from the positions of the log;
* the model-free observer (Levant's differentiator of order 2, jerk bound 50 rad/s³);
* config/panda_observer.yaml as shipped;
* ``ftc tune-observer --model-input`` on the log (the model's acceleration as the input);
* the earlier panda_observer.yaml: (27) with l1 = 10, l2 = 100.

    .venv/bin/python bench/eval_panda_observer.py [SEEDS]     (default 1 2 3)
"""
from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "test"))

from ftc_control.core.simulation.scenario import read_params_file  # noqa: E402
from ftc_control.offline_observation import load_observer_settings, observe  # noqa: E402
from ftc_control.offline_observation.estimate import settings_from_values  # noqa: E402
from ftc_control.offline_observation.tuning import tune_file, write_tuned_params  # noqa: E402
from ftc_testing import panda_log as PL  # noqa: E402

SHIPPED = ROOT / "config" / "panda_observer.yaml"
SKIP = 200     # rows: the start (see the module docstring)


def held(est, n_in: int) -> np.ndarray:
    at = np.searchsorted(est.samples, np.arange(n_in), side="right") - 1
    return est.p2[np.maximum(at, 0)]


def bd_on_stamps(t: np.ndarray, q: np.ndarray) -> np.ndarray:
    out = np.zeros_like(q)
    d = np.diff(t)
    with np.errstate(divide="ignore", invalid="ignore"):
        v = np.diff(q, axis=0) / d[:, None]
    v[~np.isfinite(v)] = 0.0
    out[1:] = v
    return out


def old_file(tmp: Path) -> Path:
    doc = read_params_file(SHIPPED)
    p = doc["velocity_observer"]["ros__parameters"]
    for k in list(p):
        if k.startswith("kalman") or k in ("l1", "l2", "observer_type", "beta1", "beta2"):
            p.pop(k)
    p.update({"observer_type": "finite_time", "l1": [10.0] * 7, "l2": [100.0] * 7,
              "beta1": 0.7, "beta2": 0.4, "substeps": 10})
    import yaml
    out = tmp / "panda_observer_old.yaml"
    out.write_text(yaml.safe_dump(doc))
    return out


def model_free_file(tmp: Path) -> Path:
    """The model-free observer the earlier file suggested: Levant's order 2, jerk bound 50."""
    import yaml
    doc = read_params_file(SHIPPED)
    p = doc["velocity_observer"]["ros__parameters"]
    p.pop("kalman", None)
    p.update({"observer_type": "model_free", "order": 2, "accel_bound": [50.0] * 7})
    out = tmp / "panda_model_free.yaml"
    out.write_text(yaml.safe_dump(doc))
    return out


def write_csv(path: Path, log) -> None:  # noqa: ANN001
    np.savetxt(path, np.column_stack([log.stamp, log.q, log.tau]), delimiter=",", fmt="%.9f")


def evaluate(seed: int, tmp: Path) -> dict[str, float]:
    from ftc_control.offline_observation import CsvColumns

    log = PL.host_panda_log(seed)
    csv = tmp / f"panda_{seed}.csv"
    write_csv(csv, log)
    cols = CsvColumns(position_cols=list(range(1, 8)), effort_cols=list(range(8, 15)))
    n = log.stamp.size
    res = {}
    e = bd_on_stamps(log.stamp, log.q) - log.v_true
    res["backward difference (stamps)"] = float(np.sqrt(np.mean(e[SKIP:] ** 2)))
    shipped = load_observer_settings(SHIPPED)
    mf_done = tune_file(csv, shipped, csv=cols)
    mf = tmp / f"mf_{seed}.yaml"
    write_tuned_params(mf, mf_done, read_params_file(SHIPPED), overwrite=True)
    mb_done = tune_file(csv, shipped, csv=cols, model_based=True)
    mb = tmp / f"mb_{seed}.yaml"
    write_tuned_params(mb, mb_done, read_params_file(SHIPPED), overwrite=True, model_input=True)
    files = {"model-free Kalman (tune-observer, positions)": mf,
             "model-free RED order 2, jerk bound 50": model_free_file(tmp),
             "config/panda_observer.yaml (shipped)": SHIPPED,
             "Kalman + URDF model (tune-observer --model-input)": mb,
             "earlier panda_observer.yaml ((27), l1 10, l2 100)": old_file(tmp)}
    for name, path in files.items():
        s = load_observer_settings(path)
        est = observe(s, log.stamp, log.q, effort=log.tau)
        e = held(est, n) - log.v_true
        res[name] = float(np.sqrt(np.mean(e[SKIP:] ** 2)))
    res["gamma (re-tuned)"] = mb_done.model_based.input_gain.round(2).tolist()
    return res


def main() -> None:
    seeds = [int(s) for s in sys.argv[1:]] or [1, 2, 3]
    with tempfile.TemporaryDirectory() as d:
        for seed in seeds:
            res = evaluate(seed, Path(d))
            ref = res["model-free Kalman (tune-observer, positions)"]
            print(f"seed {seed}: RMS velocity error [rad/s] (ratio to the model-free Kalman)")
            for k, v in res.items():
                if isinstance(v, float):
                    print(f"  {k:<52} {v:.4g}  ({v / ref:.3f})")
                else:
                    print(f"  {k:<52} {v}")


if __name__ == "__main__":
    main()
