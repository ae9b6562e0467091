"""Speed of ``ftc identify`` on 60 s of 1 kHz, 7-joint data (target: <= 30 s, physical
consistency included, on the 2-core machine).

The log is the simulated Panda of test/ftc_testing/panda_log.py (a true model that differs
from the URDF: inertials, a tool, friction, armature, torque offsets; torque noise, encoder
quantization), as a bag of /joint_states with efforts (what a Franka driver records) and as
a CSV. Measured in one run:

* end to end: ``ftc identify`` as a new process (start-up, imports, reading, figure and
  report included) on the bag and on the CSV;
* in this process, after a warm-up, each stage of :func:`identify_file`: reading and the
  time base, filtering (:func:`prepare_motion`), the regressor, the structural base
  parameters, the constrained fit, and writing IDENTIFIED.yaml + .urdf.

The fit sees the filtered samples decimated to 5 x the cutoff (the cutoff is 9 x the
motion's top frequency): about 2,000 samples here, not 60,000 (the filtered signal carries
no more). Pinocchio's regressor is called once per kept sample (no batched form exists).

    .venv/bin/python bench/bench_identify.py [--duration 60] [--repeat 3]
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "test"))

from ftc_control.core.dynamics import identification as ID  # noqa: E402
from ftc_control.offline_observation import CsvColumns  # noqa: E402
from ftc_control.offline_observation import identify as IF  # noqa: E402
from ftc_testing import panda_log as PL  # noqa: E402

PARAMS = ROOT / "config" / "panda_observer.yaml"
FTC = [sys.executable, "-m", "ftc_control.cli.main"]


def write_bag(path: Path, log) -> None:  # noqa: ANN001
    from ftc_control.bags.writer import OfflineBagWriter
    from ftc_control.messages.joint_state import JointStateEncoder

    enc = JointStateEncoder(list(PL.JOINTS))
    with OfflineBagWriter(path) as bag:
        bag.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        for k in range(log.t.size):
            ns = int(round(log.t[k] * 1e9)) + 1_000_000_000
            bag.write("/joint_states", ns, enc.encode(ns, log.q[k], np.zeros(0), log.tau[k]))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    log = PL.panda_log(args.duration)
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        csv = tmp / "panda.csv"
        np.savetxt(csv, np.column_stack([log.t, log.q, log.tau]), delimiter=",", fmt="%.9f")
        bag = tmp / "bag"
        try:
            write_bag(bag, log)
        except Exception as exc:  # noqa: BLE001 - the writer's API: report, go on with CSV
            print(f"(no bag case: {exc})")
            bag = None
        cols = ["--position-cols", "1-7", "--effort-cols", "8-14"]
        rows = []
        for case, src, extra in (("CSV", csv, cols), ("bag", bag, [])):
            if src is None:
                continue
            best = np.inf
            for r in range(args.repeat):
                out = tmp / f"id_{case}_{r}.yaml"
                t0 = time.perf_counter()
                subprocess.run([*FTC, "identify", str(src), "--params", str(PARAMS), "-o",
                                str(out), *extra, "--quiet"], check=True,
                               stdout=subprocess.DEVNULL)
                best = min(best, time.perf_counter() - t0)
            rows.append((f"ftc identify, new process, {case}", best))
        setup = IF.load_setup(PARAMS)
        ccols = CsvColumns(position_cols=list(range(1, 8)), effort_cols=list(range(8, 15)))
        IF.identify_file(csv, setup, csv=ccols)            # warm-up (numba, caches)
        stages: dict[str, float] = {}
        for r in range(args.repeat):
            t0 = time.perf_counter()
            tl = IF.read_torques(csv, setup, csv=ccols)
            t1 = time.perf_counter()
            base = ID.base_parameters(setup.model)
            tb = time.perf_counter()
            choice = ID.choose_cutoff(setup.model, base, ID.urdf_parameters(setup.model), tl.t,
                                      tl.q, tl.tau, tl.v, tl.reset)
            tc = time.perf_counter()
            motion = ID.prepare_motion(tl.t, tl.q, tl.tau, tl.v, reset=tl.reset,
                                       spec=ID.FilterSpec(cutoff_hz=choice.cutoff_hz))
            t2 = time.perf_counter()
            W = ID.full_regressor(setup.model, motion)
            t3 = time.perf_counter()
            t4 = time.perf_counter()
            rows_ = ID.moving_rows(motion)
            ID.excitation(W * rows_[:, :, None], base)
            fit = ID.fit(W, motion.tau, ID.urdf_parameters(setup.model), base,
                         prior_weight=100.0, rows=rows_, max_iterations=300)
            t5 = time.perf_counter()
            ident = IF.identify_file(csv, setup, csv=ccols)
            t6 = time.perf_counter()
            IF.write_identified(tmp / f"w{r}.yaml", ident, overwrite=True)
            t7 = time.perf_counter()
            for k, v in (("read CSV + time base", t1 - t0),
                         ("structural base parameters", tb - t1),
                         ("cutoff chosen by blocked validation", tc - tb),
                         ("filter + decimate", t2 - tc),
                         ("regressor (Pinocchio, per kept sample)", t3 - t2),
                         ("excitation + consistent fit", t5 - t4),
                         ("identify_file, whole", t6 - t5), ("write yaml + urdf (checked)", t7 - t6)):
                stages[k] = min(stages.get(k, np.inf), v)
        print(f"ftc identify on {args.duration:g} s of 1 kHz, 7 joints ({log.t.size} samples; "
              f"{motion.n_samples} kept for the fit at {motion.fit_rate_hz:g} Hz, cutoff "
              f"{motion.spec.cutoff_hz:g} Hz; fit {fit.iterations} evaluations); best of "
              f"{args.repeat}, target <= 30 s")
        for name, v in rows:
            print(f"  {name:<45} {v:7.2f} s   {v / 30.0:.2f} x the target")
        for name, v in stages.items():
            print(f"  {name:<45} {v:7.3f} s")


if __name__ == "__main__":
    main()
