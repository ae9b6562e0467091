"""``ftc sweep``: closed-loop runs over a grid of parameters, on a Dask cluster.

DIR/study.json names the study (its parameters, grid, plants, options and their hash);
DIR/runs.csv gets one row per run as results arrive (``run``, the grid's values, ``seed``,
``status``, ``reason``, the per-joint metrics) and is sorted by run at the end; then
DIR/sweep.json (per point: worst case and median of each metric), DIR/summary.md (the best
point under the stated constraint) and the heatmaps. ``--resume`` reads runs.csv, keeps its
complete rows and computes only the missing runs.
"""
from __future__ import annotations

import argparse
import csv
import io
import json
import os
import sys
import textwrap
import time
from pathlib import Path
from typing import Any, Iterator, Sequence

from ftc_control.cli.progress import Progress
from ftc_control.core.simulation.scenario import (apply_overrides, node_values, parse_scenario,
                                                  read_params_file)
from ftc_control.core.tuning import montecarlo as mc
from ftc_control.core.tuning import sweep as sw
from ftc_control.errors import FtcParameterError

STUDY = "study.json"
RUNS = "runs.csv"


def register(sub: Any) -> None:
    """Add ``sweep`` to the ``ftc`` sub-commands."""
    p = sub.add_parser(
        "sweep", help="closed-loop runs over a grid of parameters (Dask: local or a cluster)",
        description=textwrap.fill(
                    "Run the scenario of FILE at every point of a grid of node parameters "
                    "(each point optionally over N Monte Carlo plants, with ftc montecarlo's "
                    "ranges), on an in-process Dask LocalCluster (one worker process per core) "
                    "or on a running Dask cluster (--scheduler). DIR/runs.csv gets one row per "
                    "run as results arrive; at the end DIR/sweep.json, DIR/summary.md (the "
                    "best point under the constraint) and heatmaps of the tracking error and "
                    "the torque variation (worst case and median per point).", 88),
        epilog="examples:\n"
               "  ftc sweep --params config/oftc1.yaml --grid ftc_controller:alpha=0.6,0.7,0.8 "
               "--grid rate_hz=500.0,1000.0 --runs 20 --duration 3 --output runs/sweep\n"
               "  ftc sweep --params config/oftc1.yaml --grid grid.yaml --scheduler "
               "tcp://10.0.0.5:8786 --output runs/sweep\n"
               "  (Ctrl-C, then the same command with --resume: only the missing runs)\n\n"
               + textwrap.fill(
                   "--grid takes [NODE:]NAME=V1,V2,... (names as --set takes them: NAME alone "
                   "sets it in every node that has it; values are YAML: 0.7, [50.0, 60.0], "
                   "sat) or a YAML file {\"[NODE:]NAME\": [V1, V2, ...], ...}. Run k is grid "
                   "point k // N (the first axis varies slowest) and plant j = k % N, drawn "
                   "from (SEED, j) as ftc montecarlo draws its run j: a run's result depends "
                   "on its index alone.", 88) + "\n\n" + textwrap.fill(
                   "A cluster: 'dask scheduler' on one host, 'dask worker tcp://HOST:8786 "
                   "--nthreads 1 --nworkers K' on each worker host (with this package "
                   "installed; URDF files at the same paths). docs/sweeps.md has more.", 88),
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--params", required=True, metavar="FILE", help="scenario params file")
    p.add_argument("--grid", action="append", required=True, metavar="[NODE:]NAME=V1,V2,...",
                   help="a grid parameter and its values, or a YAML file of them (repeatable)")
    p.add_argument("--runs", type=int, default=0, metavar="N",
                   help="Monte Carlo plants per point (default: 0, the file's own plant)")
    p.add_argument("--seed", type=int, default=0, metavar="S",
                   help="seed of the plant draws (default: 0)")
    p.add_argument("--ranges", metavar="FILE",
                   help="the plants' ranges, as ftc montecarlo --ranges (default: its ranges)")
    p.add_argument("--duration", type=float, default=2.0, metavar="S",
                   help="simulated seconds per run (default: 2)")
    p.add_argument("--transient", type=float, metavar="S",
                   help="metrics over t >= this (default: 1 s, or half the duration if that "
                        "is shorter)")
    p.add_argument("--set", action="append", default=[], metavar="[NODE:]NAME=VALUE",
                   help="override a parameter of FILE for every point (repeatable)")
    p.add_argument("--workers", type=int, default=0, metavar="K",
                   help="worker processes of the local cluster (default: one per core)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="a running Dask scheduler (tcp://HOST:PORT) instead of a local cluster")
    p.add_argument("--resume", action="store_true",
                   help="continue the study in DIR: compute only the runs missing from "
                        "DIR/runs.csv (refused if DIR holds another study)")
    p.add_argument("--objective", default="rms_tracking_error_rad", choices=sw.METRICS,
                   metavar="METRIC",
                   help="the best point has the least worst case of this (default: "
                        "rms_tracking_error_rad; or " + ", ".join(sw.METRICS[1:]) + ")")
    p.add_argument("--constraint", action="append", default=[], metavar="METRIC<=VALUE",
                   help="... among the points whose worst case meets this, and whose runs "
                        "are all ok (repeatable), e.g. torque_total_variation_nm<=2000")
    p.add_argument("--axes", metavar="A,B", help="the heatmaps' grid parameters (default: the "
                                                 "first two)")
    p.add_argument("--task-seconds", type=float, default=1.0, metavar="S",
                   help="runs are batched to about this much work per Dask task (default: 1)")
    p.add_argument("--output", required=True, metavar="DIR", help="output folder")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.set_defaults(func=run)


def grid_items(args_grid: Sequence[str]) -> list[tuple[str, list[Any]]]:
    """The ``--grid`` arguments: inline items and YAML files."""
    items: list[tuple[str, list[Any]]] = []
    for g in args_grid:
        if "=" not in g and (g.endswith((".yaml", ".yml")) or Path(g).is_file()):
            items += sw.grid_from_data(read_params_file(g), g)
        else:
            items += sw.parse_grid_item(g)
    return items


def build(args: argparse.Namespace) -> sw.Study:
    """The study the arguments describe (every input checked)."""
    doc = read_params_file(args.params)
    if not isinstance(doc, dict):
        raise FtcParameterError("--params", f"{args.params}: expected a ROS 2 params file")
    doc = apply_overrides(doc, list(args.set))
    base = parse_scenario(json.loads(json.dumps(doc)), args.params)   # the file must be valid
    joints = list(base.params["ftc_controller"]["joints"])
    ranges = mc.DEFAULT_RANGES
    if args.ranges:
        ranges = mc.ranges_from_data(read_params_file(args.ranges))
    transient = args.transient
    if transient is None:
        transient = min(1.0, 0.5 * args.duration)
    return sw.build_study(node_values(doc, args.params), str(Path(args.params).resolve()),
                          grid_items(args.grid), joints, runs=args.runs, seed=args.seed,
                          ranges=tuple(ranges), duration=float(args.duration),
                          transient=float(transient))


def _differs(old: Any, new: Any, where: str = "") -> str:
    """The first place two JSON documents differ."""
    if isinstance(old, dict) and isinstance(new, dict):
        for k in sorted(set(old) | set(new)):
            if k not in old or k not in new:
                return f"{where}{k}"
            d = _differs(old[k], new[k], f"{where}{k}.")
            if d:
                return d
        return ""
    return "" if old == new else where.rstrip(".") or "(whole)"


def done_rows(out: Path, study: sw.Study, resume: bool) -> dict[int, list[str]]:
    """The complete rows already in DIR/runs.csv (resume), or {} for a new study.

    Refuses a DIR that holds another study, or a study without ``--resume``. A torn last
    line (the client killed while writing) and any row that does not parse are dropped, and
    the file is rewritten with the rows kept.
    """
    spath, cpath = out / STUDY, out / RUNS
    if not spath.exists():
        if cpath.exists():
            raise FtcParameterError("--output", f"{cpath} exists but {spath} does not: not the "
                                                f"output of ftc sweep; choose another DIR")
        return {}
    try:
        old = json.loads(spath.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise FtcParameterError("--output", f"{spath}: cannot read it ({exc})") from None
    if old.get("key") != study.key:
        where = _differs(old.get("study", {}), study.describe())
        raise FtcParameterError("--resume" if resume else "--output",
                                f"{out} holds another study (it differs in {where or 'its key'})"
                                f"; choose another DIR")
    if not resume:
        raise FtcParameterError("--output", f"{out} holds this study already; add --resume to "
                                            f"compute its missing runs, or choose another DIR")
    if not cpath.exists():
        return {}
    text = cpath.read_text()
    if not text:
        cpath.unlink()
        return {}
    lines = text.split("\n")
    body = lines[1:-1]   # the last piece is '' after a whole line, or a torn line: dropped
    cols = study.columns()
    if lines[0] != ",".join(cols) and next(csv.reader([lines[0]]), []) != cols:
        raise FtcParameterError("--resume", f"{cpath}: its header is not this study's columns")
    rows: dict[int, list[str]] = {}
    for raw in body:
        cells = next(csv.reader([raw]), [])
        if len(cells) != len(cols) or cells[cols.index("status")] not in ("ok", "failed"):
            continue
        try:
            k = int(cells[0])
        except ValueError:
            continue
        if 0 <= k < study.total and k not in rows:
            rows[k] = cells
    _write_rows(cpath, cols, [rows[k] for k in sorted(rows)])
    return rows


def _write_rows(path: Path, cols: list[str], rows: list[list[str]]) -> None:
    tmp = path.with_suffix(".csv.tmp")
    with tmp.open("w", newline="") as fh:
        wr = csv.writer(fh, lineterminator="\n")
        wr.writerow(cols)
        wr.writerows(rows)
    os.replace(tmp, path)


class RunsFile:
    """runs.csv, appended and flushed batch by batch (each row is whole on disk before the
    next batch is taken)."""

    def __init__(self, path: Path, cols: list[str]) -> None:
        new = not path.exists()
        self.fh = path.open("a", newline="")
        self.writer = csv.writer(self.fh, lineterminator="\n")
        if new:
            self.writer.writerow(cols)
            self.fh.flush()

    def write(self, rows: list[list[str]]) -> None:
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerows(rows)
        self.fh.write(buf.getvalue())
        self.fh.flush()

    def close(self) -> None:
        self.fh.close()


def progress_text(done: int, failed: int, total: int, fresh: int, elapsed: float) -> str:
    """``1234/2000 runs, 3 failed, 52.1 runs/s, 15 s left``."""
    rate = fresh / elapsed if elapsed > 0 and fresh else 0.0
    left = (total - done) / rate if rate > 0 else float("nan")
    left_s = "?" if left != left else (f"{left:.0f} s" if left < 120 else f"{left / 60:.1f} min")
    return f"{done}/{total} runs, {failed} failed, {rate:.1f} runs/s, {left_s} left"


def run(args: argparse.Namespace) -> int:
    """Run ``ftc sweep``."""
    from ftc_control.cluster.engine import Engine
    from ftc_control.report import sweep as figs

    study = build(args)
    constraints = [sw.Constraint.parse(c) for c in args.constraint]
    axes = figs.axes_of(study, args.axes.split(",") if args.axes else None)
    if not args.task_seconds > 0:
        raise FtcParameterError("--task-seconds", f"expected > 0, got {args.task_seconds!r}")
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    have = done_rows(out, study, args.resume)
    (out / STUDY).write_text(json.dumps({"key": study.key, "total": study.total,
                                         "study": study.describe()}, indent=1))
    todo = [k for k in range(study.total) if k not in have]
    cols = study.columns()
    status_col = cols.index("status")
    failed = sum(1 for r in have.values() if r[status_col] != "ok")
    done = len(have)
    t_start = time.monotonic()
    stats = None
    if todo:
        with Engine(args.scheduler, args.workers) as engine:
            label = f"ftc sweep ({study.total} runs, {engine.description})"
            progress = Progress(label, enabled=not args.quiet)
            if not args.quiet and have:
                print(f"ftc sweep: resuming: {len(have)} runs in {out / RUNS}, "
                      f"{len(todo)} to go", file=sys.stderr)
            rfile = RunsFile(out / RUNS, cols)
            t0 = time.monotonic()
            fresh = 0

            def on_batch(batch: list[tuple[int, dict[str, Any]]]) -> None:
                nonlocal done, failed, fresh
                rfile.write([sw.row_cells(study, row) for _, row in batch])
                done += len(batch)
                fresh += len(batch)
                failed += sum(1 for _, row in batch if row["status"] != "ok")
                progress(done / study.total,
                         progress_text(done, failed, study.total, fresh, time.monotonic() - t0))

            progress(done / study.total, progress_text(done, failed, study.total, 0, 0.0))
            try:
                stats = engine.map(study, todo, on_batch, task_seconds=args.task_seconds)
            except KeyboardInterrupt:
                print(f"\nftc sweep: {done} of {study.total} runs are in {out / RUNS}; the "
                      f"same command with --resume computes the rest", file=sys.stderr)
                raise
            finally:
                rfile.close()
    wall = time.monotonic() - t_start
    files = finish(out, study, args, constraints, axes, wall, stats)
    if not args.quiet:
        print(f"ftc sweep: {study.total} runs ({len(todo)} computed now, {failed} failed) in "
              f"{wall:.1f} s; wrote " + ", ".join(str(f) for f in files), file=sys.stderr)
    return 0


def read_rows(path: Path) -> Iterator[dict[str, str]]:
    """runs.csv as dicts of strings, one at a time."""
    with path.open(newline="") as fh:
        yield from csv.DictReader(fh)


def finish(out: Path, study: sw.Study, args: argparse.Namespace,
           constraints: list[sw.Constraint], axes: tuple[int, ...], wall: float,
           stats: Any) -> list[Path]:
    """Sort runs.csv by run, check that every run is there once, then the summary files.

    The rows are sorted as lines (a row is one line: reasons are made one line), and read
    as a stream for the figures, so that a study of 10^6 runs holds its lines, not a million
    dicts.
    """
    from ftc_control.report import sweep as figs

    cpath = out / RUNS
    lines = cpath.read_text().split("\n")
    header = lines[0]
    by_run: dict[int, str] = {}
    for line in lines[1:]:
        if line:
            by_run.setdefault(int(line.split(",", 1)[0]), line)
    del lines
    missing = [k for k in range(study.total) if k not in by_run]
    if missing or len(by_run) != study.total:
        raise FtcParameterError("runs.csv", f"{len(missing)} runs missing (first "
                                            f"{missing[:5]}); run again with --resume")
    tmp = cpath.with_suffix(".csv.tmp")
    with tmp.open("w") as fh:
        fh.write(header + "\n")
        for k in range(study.total):
            fh.write(by_run[k] + "\n")
    os.replace(tmp, cpath)
    del by_run
    points = sw.per_point(study, read_rows(cpath))
    best, ranked = sw.best_point(points, args.objective, constraints)
    doc = {"key": study.key, "total": study.total, "complete": True, "wall_s": wall,
           "engine": None if stats is None else vars(stats),
           "objective": args.objective, "constraints": [c.text() for c in constraints],
           "best": best, "points": points}
    (out / "sweep.json").write_text(json.dumps(doc, indent=1, default=str))
    (out / "summary.md").write_text(figs.summary_markdown(
        study, points, args.objective, constraints, best, ranked, str(args.params)))
    files = [cpath, out / "sweep.json", out / "summary.md"]
    files += figs.heatmaps(out, study, lambda: read_rows(cpath), axes)
    return files
