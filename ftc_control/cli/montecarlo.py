"""``ftc montecarlo``: closed-loop runs over plants drawn inside stated ranges, on all cores."""
from __future__ import annotations

import argparse
import csv
import json
import os
import sys
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ftc_control.cli.progress import Progress
from ftc_control.core.tuning import montecarlo as mc
from ftc_control.core.simulation.scenario import (ScenarioFile, apply_overrides, config_dir,
                                                  parse_scenario, read_params_file)
from ftc_control.errors import FtcParameterError


def register(sub: Any) -> None:
    """Add ``montecarlo`` to the ``ftc`` sub-commands."""
    p = sub.add_parser(
        "montecarlo", help="closed-loop runs over plants drawn inside stated ranges",
        description="Draw N plants inside stated ranges around the scenario's plant (default: "
                    "each inertia parameter ±50 %%, friction ±100 %%, disturbance amplitude "
                    "0-3x, initial error ±0.3 rad), run the scenario and a baseline on the "
                    "same plants, on a Dask cluster (local: one worker process per core; or --scheduler), and write DIR/runs.csv (one row per run and "
                    "version), DIR/metrics.json (share settled, distributions, the worst runs "
                    "and their parameters), DIR/summary.md and PNG figures.",
        epilog="example: ftc montecarlo --params config/oftc1_implicit.yaml --runs 200 "
               "--output runs/mc\n"
               "The baseline of a shipped <name>_implicit.yaml is config/<name>.yaml (the "
               "paper's explicit scenario); of any other file, the same file with "
               "switching: sgn and discretization: explicit. The plant section of FILE is "
               "used for both.",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--params", required=True, metavar="FILE", help="scenario params file")
    p.add_argument("--runs", required=True, type=int, metavar="N", help="number of plants")
    p.add_argument("--seed", type=int, default=0, metavar="S",
                   help="seed of the draws (default: 0); run k draws from (S, k)")
    p.add_argument("--output", required=True, metavar="DIR", help="output folder")
    p.add_argument("--baseline", metavar="FILE",
                   help="the version to compare with (default: see below); 'none' runs FILE only")
    p.add_argument("--duration", type=float, default=5.0, metavar="S",
                   help="simulated seconds per run (default: 5)")
    p.add_argument("--ranges", metavar="FILE",
                   help="YAML list of {name, mode: scale|offset|around_reference, low, high} "
                        "for plant_simulator parameters (default: the ranges above)")
    p.add_argument("--band", type=float, default=0.01, metavar="RAD",
                   help="settled: |e| within this band on every joint, held to the end "
                        "(default: 0.01 rad)")
    p.add_argument("--hold", type=float, default=0.5, metavar="S",
                   help="... for at least this long (default: 0.5 s)")
    p.add_argument("--transient", type=float, default=1.0, metavar="S",
                   help="RMS figures use t >= this (default: 1 s)")
    p.add_argument("--workers", type=int, default=0, metavar="K",
                   help="worker processes of the local Dask cluster (default: one per core)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="a running Dask scheduler (tcp://HOST:PORT) instead of a local "
                        "cluster (see ftc sweep --help)")
    p.add_argument("--set", action="append", default=[], metavar="[NODE:]NAME=VALUE",
                   help="override a parameter of FILE (and of the baseline) (repeatable)")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.set_defaults(func=run)


def _load(path: str | Path, overrides: Sequence[str]) -> tuple[dict[str, Any], ScenarioFile]:
    doc = read_params_file(path)
    if not isinstance(doc, dict):
        raise FtcParameterError("params", f"{path}: expected a ROS 2 params file")
    if overrides:
        doc = apply_overrides(doc, list(overrides))
    return doc, parse_scenario(doc, path)


def baseline_of(path: Path, doc: dict[str, Any], sc: ScenarioFile, overrides: Sequence[str]
                ) -> tuple[str, ScenarioFile] | None:
    """The default baseline of a scenario file (see ``ftc montecarlo --help``)."""
    ctl = sc.params["ftc_controller"]
    obs = sc.params["velocity_observer"]
    stem = path.stem
    if stem.endswith("_implicit"):
        for folder in (path.parent, config_dir()):
            cand = folder / f"{stem[: -len('_implicit')]}.yaml"
            if cand.is_file():
                _, base = _load(cand, overrides)
                return f"{base.name} ({cand.name})", base
    if ctl["switching"] != "implicit" and obs["discretization"] != "implicit":
        return None
    sets = ["ftc_controller:switching=sgn"]
    if obs["observer_type"] != "model_free":
        sets.append("velocity_observer:discretization=explicit")
    base = parse_scenario(apply_overrides(json.loads(json.dumps(doc)), sets), path)
    return f"{sc.name} explicit", base


def run(args: argparse.Namespace) -> int:
    """Run ``ftc montecarlo``."""
    if args.runs < 1:
        raise FtcParameterError("--runs", f"expected at least 1 run, got {args.runs}")
    if args.workers < 0:
        raise FtcParameterError("--workers", f"expected 0 (one per core) or more, got "
                                             f"{args.workers}")
    for name in ("band", "hold"):
        if not getattr(args, name) > 0:
            raise FtcParameterError(f"--{name}", f"expected a value > 0, got "
                                                 f"{getattr(args, name)!r}")
    if not args.duration > args.transient:
        raise FtcParameterError("--duration", f"expected more than the transient "
                                              f"({args.transient:g} s), got {args.duration:g}")
    path = Path(args.params)
    doc, sc = _load(path, args.set)
    versions: list[tuple[str, ScenarioFile]] = [(sc.name, sc)]
    if args.baseline != "none":
        if args.baseline:
            _, base = _load(args.baseline, args.set)
            versions.append((f"{base.name} ({Path(args.baseline).name})", base))
        else:
            got = baseline_of(path, doc, sc, args.set)
            if got is not None:
                versions.append(got)
    if len(versions) == 2 and versions[0][0] == versions[1][0].split(" (")[0]:
        versions[1] = (versions[1][0] + " [baseline]", versions[1][1])
    joints = list(sc.params["ftc_controller"]["joints"])
    for label, v in versions[1:]:
        if list(v.params["ftc_controller"]["joints"]) != joints:
            raise FtcParameterError("--baseline", f"{label}: joints differ from {path}")
    ranges = mc.DEFAULT_RANGES
    if args.ranges:
        ranges = mc.ranges_from_data(read_params_file(args.ranges))
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    draws = [mc.draw_plant(sc, ranges, args.seed, k) for k in range(args.runs)]
    study = mc.MonteCarloStudy(tuple(v for _, v in versions), tuple(ranges), int(args.seed),
                               int(args.runs), float(args.duration), float(args.transient),
                               float(args.band), float(args.hold),
                               key=f"montecarlo-{os.getpid()}-{time.time_ns()}")
    nver = len(versions)
    results: list[list[dict[str, Any] | None]] = [[None] * args.runs for _ in versions]
    from ftc_control.cluster.engine import Engine

    with Engine(args.scheduler, args.workers) as engine:
        progress = Progress(f"ftc montecarlo ({study.total} runs, {engine.description})",
                            enabled=not args.quiet)
        t0 = time.monotonic()
        done = diverged = 0

        def on_batch(batch: list[tuple[int, dict[str, Any]]]) -> None:
            nonlocal done, diverged
            for i, res in batch:
                k, v = divmod(i, nver)
                results[v][k] = res
                diverged += bool(res["diverged"])
            done += len(batch)
            el = time.monotonic() - t0
            rate = done / el if el > 0 else 0.0
            left = f"{(study.total - done) / rate:.0f} s left" if rate > 0 else "? left"
            progress(done / study.total, f"{done}/{study.total} runs, {diverged} diverged, "
                                         f"{rate:.1f} runs/s, {left}")

        progress(0.0)
        engine.map(study, range(study.total), on_batch)
        where = engine.description
    wall = time.monotonic() - t0
    per_version = []
    for v, (label, _) in enumerate(versions):
        rows = []
        for k in range(args.runs):
            r = dict(results[v][k] or {})
            r["run"] = k
            r["drawn"] = draws[k][1]
            rows.append(r)
        per_version.append((label, rows))
    files = write_outputs(out, per_version, joints, ranges, args, wall,
                          sum(d[2] for d in draws))
    if not args.quiet:
        for label, rows in per_version:
            s = sum(r["settled"] for r in rows)
            print(f"{label}: {s}/{len(rows)} settled ({100 * s / len(rows):.1f} %)",
                  file=sys.stderr)
        print(f"ftc montecarlo: {study.total} runs in {wall:.1f} s on {where}; wrote "
              + ", ".join(str(f) for f in files), file=sys.stderr)
    return 0


def write_outputs(out: Path, per_version: list[tuple[str, list[dict[str, Any]]]],
                  joints: list[str], ranges: Sequence[mc.ParamRange], args: argparse.Namespace,
                  wall: float, redraws: int) -> list[Path]:
    """runs.csv, metrics.json, summary.md and the figures."""
    files = []
    summaries = {label: mc.summarize(rows, joints) for label, rows in per_version}
    doc = {
        "params": str(args.params), "runs": args.runs, "seed": args.seed,
        "duration_s": args.duration, "window_s": [args.transient, args.duration],
        "settling_band_rad": args.band, "settling_hold_s": args.hold,
        "ranges": [{"name": r.name, "mode": r.mode, "low": r.low, "high": r.high}
                   for r in ranges],
        "rejected_draws": redraws, "wall_s": wall,
        "versions": summaries,
        "all_runs": {label: rows for label, rows in per_version},
    }
    mpath = out / "metrics.json"
    mpath.write_text(json.dumps(doc, indent=1))
    files.append(mpath)
    cpath = out / "runs.csv"
    with cpath.open("w", newline="") as fh:
        wr = csv.writer(fh)
        names = [r.name for r in ranges]
        drawn_cols = []
        first = per_version[0][1][0]["drawn"]
        for name in names:
            drawn_cols += [f"{name}[{i}]" for i in range(len(first[name]))]
        metric_cols = [f"{key}_{j}" for key in ("rms_error_rad", "torque_variation_nm_s",
                                                 "rms_velocity_error_rad_s") for j in joints]
        wr.writerow(["version", "run", "settled", "diverged"] + metric_cols + drawn_cols)
        for label, rows in per_version:
            for r in rows:
                vals = [v for key in ("rms_error_rad", "torque_variation_nm_s",
                                      "rms_velocity_error_rad_s") for v in r[key]]
                dvals = [v for name in names for v in r["drawn"][name]]
                wr.writerow([label, r["run"], int(r["settled"]), int(r["diverged"])]
                            + [f"{v:.6g}" for v in vals] + [f"{v:.6g}" for v in dvals])
    files.append(cpath)
    files += _figures(out, per_version, joints, args.band)
    spath = out / "summary.md"
    spath.write_text(summary_markdown(summaries, joints, args))
    files.append(spath)
    return files


def _fmt(x: Any, digits: int = 3) -> str:
    return "n/a" if x is None else f"{x:.{digits}g}"


def summary_markdown(summaries: dict[str, dict[str, Any]], joints: list[str],
                     args: argparse.Namespace) -> str:
    """The table of ``summary.md``."""
    md = [f"# Monte Carlo: {args.params}, {args.runs} plants, seed {args.seed}", "",
          f"{args.duration:g} s per run; RMS figures over t >= {args.transient:g} s; settled = "
          f"|e| <= {args.band:g} rad on every joint, held >= {args.hold:g} s to the end.", "",
          "| version | settled | diverged | joint | RMS e median (rad) | RMS e p95 | RMS e max | "
          "TV median (N·m/s) | TV p95 |", "|---|---|---|---|---|---|---|---|---|"]
    for label, s in summaries.items():
        for j in joints:
            x = s["joints"][j]
            md.append(f"| {label} | {100 * s['share_settled']:.1f} % | {s['diverged']} | {j} | "
                      f"{_fmt(x['rms_error_rad']['median'])} | {_fmt(x['rms_error_rad']['p95'])} "
                      f"| {_fmt(x['rms_error_rad']['max'])} | "
                      f"{_fmt(x['torque_variation_nm_s']['median'])} | "
                      f"{_fmt(x['torque_variation_nm_s']['p95'])} |")
    md += ["", "## Worst runs", ""]
    for label, s in summaries.items():
        md += [f"**{label}**", "", "| run | RMS e (rad) | settled | drawn parameters |",
               "|---|---|---|---|"]
        for w in s["worst"]:
            drawn = "; ".join(f"{k} = [{', '.join(f'{v:.4g}' for v in vals)}]"
                              for k, vals in w["drawn"].items())
            rms = "diverged" if w["diverged"] else ", ".join(_fmt(v) for v in w["rms_error_rad"])
            md.append(f"| {w['run']} | {rms} | {'yes' if w['settled'] else 'no'} | {drawn} |")
        md.append("")
    md += ["Figures: `montecarlo_rms_error.png`, `montecarlo_torque_variation.png`.", ""]
    return "\n".join(md)


def _figures(out: Path, per_version: list[tuple[str, list[dict[str, Any]]]],
             joints: list[str], band: float) -> list[Path]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    files = []
    for key, unit, name in (("rms_error_rad", "RMS tracking error (rad)", "montecarlo_rms_error"),
                            ("torque_variation_nm_s", "torque total variation (N·m/s)",
                             "montecarlo_torque_variation")):
        fig, axes = plt.subplots(1, len(joints), figsize=(5.2 * len(joints), 3.8), squeeze=False)
        for j, jn in enumerate(joints):
            ax = axes[0, j]
            for label, rows in per_version:
                vals = np.array([r[key][j] for r in rows], dtype=float)
                fin = np.sort(vals[np.isfinite(vals) & (vals > 0)])
                share = 100 * np.mean([r["settled"] for r in rows])
                if fin.size:
                    ax.step(fin, np.arange(1, fin.size + 1) / len(rows), where="post",
                            label=f"{label} (settled {share:.0f} %)")
            ax.set_xscale("log")
            ax.set_xlabel(f"{jn}: {unit}")
            ax.set_ylabel("share of runs at or below")
            ax.set_ylim(0, 1.02)
            ax.grid(alpha=0.3, which="both")
            ax.legend(fontsize=7, loc="lower right")
        fig.suptitle(f"Monte Carlo over {len(per_version[0][1])} plants (settling band "
                     f"{band:g} rad)", fontsize=10)
        fig.tight_layout()
        path = out / f"{name}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        files.append(path)
    return files
