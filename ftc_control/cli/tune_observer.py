"""``ftc tune-observer``: observer gains from a recorded log's positions alone.

``ftc tune-observer INPUT --params FILE --output TUNED.yaml [--topic T]`` reads the
positions of ``INPUT`` (bag or CSV, the input options of ``ftc observe``), runs the
params file's time base, and tunes (:mod:`ftc_control.offline_observation.tuning`):
the Kalman filter's noise per joint by maximum likelihood of its innovations, its
manoeuvre gate by held-out one-step prediction, and the model-free observer's bound
from the smoothed motion. It writes ``TUNED.yaml`` (the params file with those values,
``observer_type: kalman`` unless asked otherwise) and a figure ``TUNED.png``. The work
is in :mod:`ftc_control.offline_observation.tuning`; this module parses and prints.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np

from ftc_control.errors import FtcParameterError

_OPTION_OF = {"names": "--names", "velocity_cols": "--velocity-cols",
              "effort_cols": "--effort-cols", "position_cols": "--position-cols",
              "time_scale": "--time-scale", "header_rows": "--header-rows",
              "time_col": "--time-col", "format": "--format", "margin": "--margin",
              "max_samples": "--max-samples", "output": "--output"}


def register(sub: Any) -> None:
    """Add ``tune-observer`` to the ``ftc`` sub-commands."""
    from ftc_control.cli.observe import add_input_arguments

    p = sub.add_parser(
        "tune-observer", help="observer gains from a log's positions (no measured velocity)",
        description="Tune the velocity observer on a recorded bag or CSV log, from the joint\n"
                    "positions alone: the Kalman filter's process and measurement noise per\n"
                    "joint (maximum likelihood of its one-step predictions), its manoeuvre\n"
                    "gate (held-out prediction: tuned on the first half, scored on the\n"
                    "second), and the model-free observer's bound (a margin on the largest\n"
                    "smoothed acceleration). The log goes through the params file's time base\n"
                    "first (repeated samples skipped, host stamps repaired), as it would live.\n"
                    "Writes TUNED.yaml, a params file for velocity_observer and ftc observe\n"
                    "(the input file with the tuned values), and TUNED.png.",
        epilog="examples:\n"
               "  ftc tune-observer log.csv --params config/ur10e_observer.yaml \\\n"
               "      --output ur10e_tuned.yaml --position-cols 1-6\n"
               "  ftc tune-observer recorded_bag/ --params my_robot.yaml --output tuned.yaml\n"
               "  ftc observe other_log.csv out_bag --params tuned.yaml --position-cols 1-6\n"
               "Method: docs/observer_tuning.md.",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("input", metavar="INPUT", help="bag directory, .mcap or .db3 file, or CSV log")
    p.add_argument("--params", required=True, metavar="FILE",
                   help="ROS 2 params file with a velocity_observer section: its joints, time "
                        "base and model-free order are used, and its other values are kept")
    p.add_argument("--output", "-o", required=True, metavar="TUNED.yaml",
                   help="params file to write (must not exist, unless --force)")
    add_input_arguments(p)
    g = p.add_argument_group("tuning")
    g.add_argument("--observer-type", choices=("kalman", "model_free", "finite_time",
                                               "sliding_mode"), default="kalman",
                   help="observer the written file runs (default kalman); finite_time (27) "
                        "and sliding_mode (43) use the params file's model and the log's "
                        "torques: their gains follow from a bound on what the model leaves")
    g.add_argument("--model-input", action="store_true",
                   help="kalman with the model's acceleration U = M0^-1 (tau - h0) as its "
                        "input (needs torques in the log and a model: urdf_path, e.g. from "
                        "ftc identify)")
    g.add_argument("--torque-source", choices=("effort", "topic"), default=None,
                   help="model-based: the log's measured efforts, or /ftc_controller/torque "
                        "(default: the params file's; effort for a log with efforts and no "
                        "torque commands)")
    g.add_argument("--model", choices=("constant_acceleration", "constant_jerk"),
                   default="constant_acceleration",
                   help="the Kalman filter's motion model (default constant_acceleration)")
    g.add_argument("--gate", type=float, default=None, metavar="SIGMA",
                   help="fix the manoeuvre gate (standard deviations, 0: none); default: "
                        "the one that predicts the held-out half best")
    g.add_argument("--margin", type=float, default=3.0, metavar="F",
                   help="model-free bound = F x the largest smoothed |acceleration| "
                        "(default 3; the log must hold the hardest motion, stops included)")
    g.add_argument("--max-samples", type=int, default=50_000, metavar="N",
                   help="samples the likelihood is computed over (default 50000)")
    p.add_argument("--no-figure", action="store_true", help="do not write TUNED.png")
    p.add_argument("--force", action="store_true", help="overwrite TUNED.yaml")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def figure(path: Path, outcome: Any) -> Path:
    """One-step prediction error per joint (filter vs constant velocity) and the smoothed
    derivative with the model-free bound."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    joints = list(outcome.joints)
    n = len(joints)
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.5), gridspec_kw={"width_ratios": [1, 1.6]})
    ax = axes[0]
    x = np.arange(n)
    kf = [f.rms_innovation for f in outcome.kalman.joints]
    ax.bar(x - 0.2, kf, 0.4, label="Kalman filter (tuned)", color="tab:blue")
    ax.bar(x + 0.2, outcome.constant_velocity, 0.4, label="constant velocity (backward diff.)",
           color="tab:orange")
    ax.set_xticks(x, joints, rotation=30, ha="right", fontsize=8)
    ax.set_yscale("log")
    ax.set_ylabel("one-step prediction RMS [rad]")
    ax.set_title(f"prediction of the next position; gate {outcome.kalman.maneuver_gate:g} σ",
                 fontsize=9)
    ax.legend(fontsize=8)
    ax = axes[1]
    keep = outcome.plan.action != 2
    t = outcome.plan.t[keep][: outcome.smoothed.shape[0]]
    t = t - t[0]
    for j in range(n):
        ax.plot(t, np.abs(outcome.smoothed[:, j]), lw=0.8, label=joints[j])
    ax.axhline(outcome.bound, color="k", ls="--", lw=1.2,
               label=f"bound {outcome.bound:g} ({outcome.margin:g} x peak)")
    unit = "rad/s²" if outcome.order == 1 else "rad/s³"
    ax.set_ylabel(f"smoothed |{'acceleration' if outcome.order == 1 else 'jerk'}| [{unit}]")
    ax.set_xlabel("time since the first sample [s]")
    ax.set_title("model-free observer: Levant's bound from the smoothed motion", fontsize=9)
    ax.legend(fontsize=7, ncol=2)
    fig.suptitle(f"ftc tune-observer {outcome.source.name}", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def run(args: argparse.Namespace) -> int:
    """Run ``ftc tune-observer``."""
    from ftc_control.cli.observe import csv_columns
    from ftc_control.cli.progress import Progress
    from ftc_control.core.simulation import scenario as S
    from ftc_control.offline_observation import load_observer_settings
    from ftc_control.offline_observation.tuning import (tally_lines, tune_file,
                                                        write_tuned_params)

    out = Path(args.output)
    if out.exists() and not args.force:
        raise FtcParameterError("--output", f"'{out}' exists already: choose another "
                                            "TUNED.yaml or pass --force (nothing was "
                                            "overwritten)")
    from ftc_control.offline_observation.identify import parse_scale

    settings = load_observer_settings(args.params)
    doc = S.read_params_file(Path(args.params))
    progress = Progress(f"ftc tune-observer {Path(args.input).name}", enabled=not args.quiet)
    model_based = args.model_input or args.observer_type in ("finite_time", "sliding_mode")
    scale = (None if args.effort_scale is None
             else parse_scale(args.effort_scale, len(settings.joints)))
    try:
        done = tune_file(args.input, settings, fmt=args.format, topic=args.topic,
                         csv=csv_columns(args), model=args.model, maneuver_gate=args.gate,
                         margin=args.margin, max_samples=args.max_samples, progress=progress,
                         model_based=model_based, torque_source=args.torque_source,
                         effort_scale=scale)
        write_tuned_params(out, done, doc, observer_type=args.observer_type,
                           overwrite=args.force, model_input=args.model_input)
    except FtcParameterError as exc:
        if exc.name in _OPTION_OF:
            raise FtcParameterError(_OPTION_OF[exc.name], str(exc).split(": ", 1)[-1]) \
                from None
        raise
    fit = done.kalman
    print(f"{done.source} -> {out} ({args.observer_type}; {done.samples_used} samples, "
          f"positions only)")
    for line in tally_lines(done):
        print(f"  {line}")
    print(f"  Kalman filter ({fit.config.model}), maximum likelihood per joint; manoeuvre "
          f"gate {fit.maneuver_gate:g} sigma by held-out prediction")
    if fit.held_out:
        for g, rms in fit.held_out.items():
            mark = "  <- chosen" if g == fit.maneuver_gate else ""
            print(f"    gate {g:>4g}: held-out one-step RMS "
                  + ", ".join(f"{x:.3g}" for x in rms) + f" rad{mark}")
    width = max(len(j) for j in done.joints)
    print(f"    {'joint':<{width}}  {'process noise':>13}  {'meas. noise':>11}  "
          f"{'pred. RMS':>9}  {'const. vel.':>11}")
    for j, name in enumerate(done.joints):
        f = fit.joints[j]
        flag = "  (at the edge of the search: the log says little)" if f.at_bound else ""
        print(f"    {name:<{width}}  {f.process_noise:13.4g}  {f.measurement_noise:11.3g}  "
              f"{f.rms_innovation:9.3g}  {done.constant_velocity[j]:11.3g}{flag}")
    what = "acceleration" if done.order == 1 else "jerk"
    print(f"  model-free (order {done.order}): bound {done.bound:g} = {done.margin:g} x the "
          f"largest smoothed |{what}| {float(np.max(done.peak)):.3g}")
    mb = done.model_based
    if mb is not None:
        print(f"  model-based (torques: {mb.torque_source}, {mb.missing} samples without): "
              "F^ = U = M0(q)^-1 (tau - h0(q, v))")
        print(f"    {'joint':<{width}}  {'KF+U noise':>10}  {'pred. RMS':>9}  {'|qdd-U|':>8}  "
              f"{'|qdd|':>7}  {'bound':>6}")
        for j, name in enumerate(done.joints):
            f = mb.kalman.joints[j]
            print(f"    {name:<{width}}  {f.process_noise:10.4g}  {f.rms_innovation:9.3g}  "
                  f"{mb.peak[j]:8.3g}  {mb.accel_peak[j]:7.3g}  {mb.bound[j]:6.3g}")
    if not args.no_figure:
        png = figure(out.with_suffix(".png"), done)
        print(f"  figure: {png}")
    return 0
