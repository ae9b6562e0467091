"""What a large ``ftc sweep`` costs besides its runs: the figures docs/sweeps.md scales up.

On an in-process LocalCluster of 2 worker processes (this machine's cores):

- the scheduler's task rate: ``--tasks`` tasks of no work, one run each, through
  ``Engine.map`` (submit, schedule, run, send back, hand over): tasks per second, with the
  engine's window (2 tasks per worker thread in flight: latency-bound) and with every task
  in flight at once (what the scheduler itself sustains);
- the same with batches (``task_seconds`` 0.05): runs per second when a task carries many;
- the client's rows: one ``Study.run`` row formatted and appended to runs.csv, per second,
  and the bytes of a row (two joints, two grid parameters);
- one closed-loop run of the two-link OFTC1 (5 s and 0.3 s of simulated time) in this
  process, and the pickled size of the study each task carries.

The machine is shared: other work slows every figure alike (the load average is printed).

    .venv/bin/python bench/bench_sweep.py [--tasks 2000]
"""
from __future__ import annotations

import argparse
import io
import json
import logging
import os
import pickle
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "test"))      # ftc_testing.studies: a study of no work

from ftc_control.cli.sweep import RunsFile  # noqa: E402
from ftc_control.cluster.engine import Engine  # noqa: E402
from ftc_control.core.simulation.closed_loop import simulate  # noqa: E402
from ftc_control.core.simulation.scenario import (load_scenario, node_values,  # noqa: E402
                                                  read_params_file, scenario_path)
from ftc_control.core.tuning import sweep as sw  # noqa: E402
from ftc_testing.studies import Square  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tasks", type=int, default=2000)
    ap.add_argument("--output")
    args = ap.parse_args()
    res: dict[str, float] = {"load_average_1min": os.getloadavg()[0]}
    logging.getLogger("distributed").setLevel(logging.ERROR)
    with Engine(None, 2) as e:
        e.map(Square(), range(20), lambda b: None, task_seconds=1e-9)     # warm
        st = e.map(Square(key="one"), range(args.tasks), lambda b: None, task_seconds=1e-9,
                   max_batch=1)
        res["tasks_per_s_one_run_each_window_4"] = st.tasks / st.wall_s
        st = e.map(Square(key="wide"), range(args.tasks), lambda b: None, task_seconds=1e-9,
                   max_batch=1, window=args.tasks)
        res["tasks_per_s_one_run_each_all_in_flight"] = st.tasks / st.wall_s
        st = e.map(Square(key="batched"), range(50 * args.tasks), lambda b: None,
                   task_seconds=0.05)
        res["runs_per_s_batched_no_work"] = st.runs / st.wall_s
        res["tasks_batched"] = st.tasks
    path = scenario_path("oftc1")
    study = sw.build_study(node_values(read_params_file(path), path), str(path),
                           [("ftc_controller:alpha", [0.7, 0.8]),
                            ("rate_hz", [500.0, 1000.0])], ["joint1", "joint2"], runs=10,
                           duration=0.3, transient=0.1)
    res["study_pickled_bytes"] = len(pickle.dumps(study))
    row = study.run(5)
    with tempfile.TemporaryDirectory() as tmp:
        f = RunsFile(Path(tmp) / "runs.csv", study.columns())
        n = 20000
        t0 = time.perf_counter()
        for k in range(n // 50):
            f.write([sw.row_cells(study, dict(row, run=k * 50 + i)) for i in range(50)])
        res["client_rows_per_s"] = n / (time.perf_counter() - t0)
        f.close()
        res["bytes_per_row"] = (Path(tmp) / "runs.csv").stat().st_size / n
    sc = load_scenario(path)
    simulate(sc, 0.05)
    for dur in (0.3, 5.0):
        t0 = time.perf_counter()
        simulate(sc, dur)
        res[f"one_run_{dur:g}s_seconds"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    for k in range(20):
        study.run(k)
    res["one_study_run_0.3s_seconds"] = (time.perf_counter() - t0) / 20
    buf = io.StringIO()
    for k, v in res.items():
        buf.write(f"{k}: {v:.4g}\n")
    print(buf.getvalue(), end="")
    if args.output:
        Path(args.output).write_text(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
