"""``ftc identify``: inertial parameters, friction, rotor inertia and torque offsets from a log.

``ftc identify LOG --params FILE --output IDENTIFIED.yaml`` (the input options of ``ftc
observe``, plus ``--effort-cols`` and ``--effort-scale K1,K2,...``) fits the URDF model of
FILE to the log's measured joint torques and writes IDENTIFIED.yaml, IDENTIFIED.urdf and a
report (IDENTIFIED.md, IDENTIFIED.png). ``ftc identify --validate LOG2 --params
IDENTIFIED.yaml`` predicts another log's torques with an identified file, beside the URDF's.
The work is in :mod:`ftc_control.offline_observation.identify`; the method in
docs/identification.md. This module parses, prints and draws.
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
              "time_col": "--time-col", "format": "--format", "cutoff_hz": "--cutoff",
              "filter_order": "--filter-order", "velocity_zero": "--velocity-zero",
              "prior_weight": "--prior-weight"}


def register(sub: Any) -> None:
    """Add ``identify`` to the ``ftc`` sub-commands."""
    from ftc_control.cli.observe import add_input_arguments
    from ftc_control.offline_observation.identify import MAX_CONDITION, PLANT_MODES

    p = sub.add_parser(
        "identify", help="identify inertials, friction and rotor inertia from a log with torques",
        description="Fit the URDF model of a params file to a log's measured joint torques (a\n"
                    "bag's JointState effort, or CSV columns times --effort-scale, e.g. drive\n"
                    "gains times motor currents). The torque of the identified model is\n"
                    "  RNEA(q, qd, qdd) + armature*qdd + viscous*qd + coulomb*sgn(qd) + offset\n"
                    "with physically consistent link inertials (mass > 0, inertia about the\n"
                    "centre of mass positive definite, triangle inequality). Velocities and\n"
                    "accelerations come from the log's velocities or its positions, filtered\n"
                    "forwards and backwards, at a cutoff the log chooses (each candidate's fit\n"
                    "predicts the time blocks it did not see; --cutoff to give one). Writes\n"
                    "IDENTIFIED.yaml (a params file every node and tool takes), IDENTIFIED.urdf\n"
                    "beside it (the identified inertials), and a report IDENTIFIED.md +\n"
                    "IDENTIFIED.png (torque prediction per joint, identified against the URDF)\n"
                    "+ IDENTIFIED_cutoff.png (the validation curve of the cutoff). --plant keep\n"
                    "leaves the simulated plant as the input had it (a MuJoCo plant, its model\n"
                    "errors): only the controller's and the observer's model is identified.\n"
                    "With --validate: the torque prediction of an identified file on another\n"
                    "log.",
        epilog="examples:\n"
               "  ftc identify ur_log.csv --params ur10e.yaml --output ur10e_identified.yaml \\\n"
               "      --position-cols 1-6 --velocity-cols 7-12 --effort-cols 13-18 \\\n"
               "      --effort-scale 10.0,10.6956,8.4566,9.0029,9.48,10.1232\n"
               "  ftc identify --validate other_log.csv --params ur10e_identified.yaml \\\n"
               "      --position-cols 1-6 --velocity-cols 7-12 --effort-cols 13-18 \\\n"
               "      --effort-scale 10.0,10.6956,8.4566,9.0029,9.48,10.1232\n"
               "  ftc identify panda_run_bag/ --params config/panda_observer.yaml -o panda_id.yaml\n"
               "  ftc identify excitation_bag/ --params my_scenario.yaml -o believed.yaml \\\n"
               "      --plant keep     # the same plant, the controller on the identified model\n"
               "Method, and the data to record: docs/identification.md.",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("input", metavar="LOG", nargs="?",
                   help="bag directory, .mcap, .db3 or ROS 1 .bag, or CSV log (with torques)")
    p.add_argument("--params", required=True, metavar="FILE",
                   help="params file with the robot's URDF (urdf_path or robot_description) "
                        "and joints; with --validate, an IDENTIFIED.yaml")
    p.add_argument("--output", "-o", metavar="IDENTIFIED.yaml",
                   help="params file to write; IDENTIFIED.urdf, .md and .png go beside it")
    p.add_argument("--validate", metavar="LOG2",
                   help="predict LOG2's torques with --params (an identified file) and the "
                        "URDF it was identified from, and say how they compare")
    p.add_argument("--urdf", metavar="URDF",
                   help="the robot's URDF file, instead of the params file's (with --validate: "
                        "the URDF to compare with)")
    add_input_arguments(p)
    g = p.add_argument_group("identification")
    g.add_argument("--velocities", choices=("auto", "log", "positions"), default="auto",
                   help="where velocities come from: the log's (auto, when every sample has "
                        "one) or the filtered positions' derivative")
    g.add_argument("--cutoff", type=float, default=0.0, metavar="HZ",
                   help="low-pass cutoff [Hz] (default 0: chosen by the log itself: 5-fold "
                        "blocked validation over cutoffs from 0.5 Hz to 0.25 x the sample "
                        "rate, each fit predicting the blocks it did not see; the curve goes "
                        "to IDENTIFIED.md and IDENTIFIED_cutoff.png)")
    g.add_argument("--filter-order", type=int, default=4, metavar="N",
                   help="Butterworth order of each pass (default 4)")
    g.add_argument("--velocity-zero", type=float, default=1e-3, metavar="V",
                   help="|qd| below this [rad/s] is rest: sgn(qd) = 0 and the joint's "
                        "equations are not fitted there (default 0.001)")
    g.add_argument("--prior-weight", type=float, default=100.0, metavar="W",
                   help="weight of the prior toward the URDF's parameters (default 100; 0: "
                        "none)")
    g.add_argument("--no-offset", action="store_true", help="do not fit torque offsets")
    g.add_argument("--max-condition", type=float, default=MAX_CONDITION, metavar="C",
                   help=f"refuse a log whose base regressor's condition number exceeds this "
                        f"(default {MAX_CONDITION:g})")
    p.add_argument("--plant", choices=PLANT_MODES, default="identified",
                   help="the plant_simulator of IDENTIFIED.yaml: 'identified' (default) makes "
                        "the simulated plant the identified model too; 'keep' copies the "
                        "input's plant section unchanged (engine, mjcf_path, its URDF and model "
                        "errors), so that only what the controller and the observer believe "
                        "(urdf_path, nominal_model.*) becomes the identified model")
    p.add_argument("--no-figure", action="store_true", help="no IDENTIFIED.png")
    p.add_argument("--force", action="store_true", help="overwrite the outputs")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def figure(path: Path, joints: Any, t: np.ndarray, tau: np.ndarray, urdf: np.ndarray,
           ident: np.ndarray, title: str) -> Path:
    """Per joint: measured torque, the URDF's and the identified model's prediction over
    time, and the RMS errors of both as bars."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(joints)
    fig, axes = plt.subplots(n + 1, 1, figsize=(12, 1.9 * n + 3.2),
                             gridspec_kw={"height_ratios": [1] * n + [1.4]})
    tt = t - t[0]
    eu = np.sqrt(np.mean((tau - urdf) ** 2, axis=0))
    ei = np.sqrt(np.mean((tau - ident) ** 2, axis=0))
    for j in range(n):
        ax = axes[j]
        ax.plot(tt, tau[:, j], "k-", lw=1.4, label="measured (filtered)")
        ax.plot(tt, urdf[:, j], "-", color="tab:orange", lw=0.9, label="URDF")
        ax.plot(tt, ident[:, j], "-", color="tab:blue", lw=0.9, label="identified")
        ax.set_ylabel(f"{joints[j]}\n[N·m]", fontsize=7)
        ax.set_title(f"RMS error: URDF {eu[j]:.3g}, identified {ei[j]:.3g} N·m", fontsize=8,
                     loc="right")
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, ncol=3, loc="upper left")
    axes[n - 1].set_xlabel("time [s] (samples of the fit; gaps joined)", fontsize=8)
    ax = axes[n]
    x = np.arange(n)
    ax.bar(x - 0.2, eu, 0.4, color="tab:orange", label="URDF")
    ax.bar(x + 0.2, ei, 0.4, color="tab:blue", label="identified")
    ax.set_xticks(x, joints, fontsize=7)
    ax.set_ylabel("RMS error [N·m]", fontsize=8)
    ax.legend(fontsize=7)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def cutoff_figure(path: Path, choice: Any, title: str) -> Path:
    """The validation curve of the cutoff: held-out torque RMS against the cutoff (both
    curves of :class:`~ftc_control.core.dynamics.identification.CutoffChoice`), the choice
    marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4.2))
    c = choice.candidates
    ax.loglog(c, choice.score, "o-", color="tab:blue", ms=4,
              label=f"fitted at the cutoff, predicted from the motion filtered at "
                    f"{choice.prediction_cutoff_hz:g} Hz (chooses)")
    ax.loglog(c, choice.score_own, "s--", color="tab:gray", ms=3, lw=0.8,
              label="fitted and predicted at the cutoff")
    k = int(np.argmin(choice.score))
    ax.axvline(choice.cutoff_hz, color="tab:red", lw=0.8)
    ax.annotate(f"chosen: {choice.cutoff_hz:g} Hz ({choice.score[k]:.4g} N·m)",
                (choice.cutoff_hz, choice.score[k]), textcoords="offset points",
                xytext=(8, 12), fontsize=8, color="tab:red")
    ax.set_xlabel("cutoff [Hz]")
    ax.set_ylabel("held-out torque RMS [N·m]\n(against the unfiltered torque)", fontsize=8)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _cutoff_path(out: Path) -> Path:
    return out.with_name(out.stem + "_cutoff.png")


def _spec(args: argparse.Namespace, recorded: dict | None = None) -> Any:
    from ftc_control.core.dynamics.identification import FilterSpec

    rec = recorded or {}
    cutoff = args.cutoff or float(rec.get("cutoff_hz", 0.0))
    vz = float(rec.get("velocity_zero", args.velocity_zero)) if recorded else args.velocity_zero
    return FilterSpec(cutoff_hz=cutoff, order=int(rec.get("order", args.filter_order)),
                      velocity_zero=vz)


def _report(path: Path, ident: Any) -> Path:
    """IDENTIFIED.md: what was done and the tables."""
    from ftc_control.core.dynamics import identification as ID
    from ftc_control.offline_observation.identify import summary_lines

    P, U = ident.params, ident.prior
    lines = [f"# ftc identify: {ident.log.source.name}", ""]
    head = summary_lines(ident)
    lines += [f"- {line.strip()}" for line in head[:next(i for i, x in enumerate(head) if x.startswith("torque RMS"))]]
    ch = ident.cutoff_choice
    if ch is not None:
        lines += ["", "## The filter, chosen by the log", "",
                  f"{ch.describe()}. Each candidate cutoff filters the log; the inner part of "
                  f"the log (the same {ch.scored} instants for every candidate) is cut into "
                  f"{ch.folds} time blocks, and each block's unfiltered torque is predicted "
                  "with the parameters fitted on the rest of the log (the prior-weighted least "
                  "squares, a guard of 1 / cutoff around the block left out).", "",
                  f"| cutoff [Hz] | held-out RMS [N·m], motion at "
                  f"{ch.prediction_cutoff_hz:g} Hz | held-out RMS [N·m], motion at the "
                  "cutoff | |", "|---|---|---|---|"]
        for c, sc, so in zip(ch.candidates, ch.score, ch.score_own):
            mark = "**chosen**" if c == ch.cutoff_hz else (
                "prediction filter" if c == ch.prediction_cutoff_hz else "")
            lines.append(f"| {c:g} | {sc:.5g} | {so:.5g} | {mark} |")
        lines += ["", f"Figure: {_cutoff_path(path).name}.", ""]
    lines += ["", "## Torque prediction on the fitted log (RMS, N·m)", "",
              "| joint | URDF | identified | unconstrained floor |", "|---|---|---|---|"]
    ru, ri = ident.rms("urdf"), ident.rms("identified")
    for j, name in enumerate(ident.setup.joints):
        lines.append(f"| {name} | {ru[j]:.3g} | {ri[j]:.3g} | {ident.fit.ols_rms[j]:.3g} |")
    lines += ["", "## Joints", "", "| joint | armature [kg·m²] | viscous [N·m·s/rad] | "
              "Coulomb [N·m] | offset [N·m] |", "|---|---|---|---|---|"]
    for j, name in enumerate(ident.setup.joints):
        lines.append(f"| {name} | {P.armature[j]:.4g} | {P.viscous_friction[j]:.4g} | "
                     f"{P.coulomb_friction[j]:.4g} | {P.torque_offset[j]:.4g} |")
    lines += ["", "## Bodies: URDF -> identified", "",
              "| body (link) | mass [kg] | centre of mass [m] | principal inertia about it "
              "[kg·m²] | consistent |", "|---|---|---|---|---|"]
    links = ID.body_links(ident.setup.model)
    for b in range(P.inertial.shape[0]):
        cu, ci = ID.consistency(U.inertial[b]), ID.consistency(P.inertial[b])
        ok = ci["mass_positive"] and ci["inertia_positive_definite"] and ci["triangle_inequality"]
        lines.append(f"| {links[b]} | {cu['mass']:.4g} -> {ci['mass']:.4g} | "
                     f"{np.round(cu['com'], 4).tolist()} -> {np.round(ci['com'], 4).tolist()} | "
                     f"{np.round(cu['principal'], 5).tolist()} -> "
                     f"{np.round(ci['principal'], 5).tolist()} | {'yes' if ok else 'NO'} |")
    lines += ["", f"Figure: {path.with_suffix('.png').name} (measured, URDF and identified "
              "torque per joint).", ""]
    path.write_text("\n".join(lines))
    return path


def run(args: argparse.Namespace) -> int:
    """Run ``ftc identify``."""
    from ftc_control.cli.observe import csv_columns
    from ftc_control.cli.progress import Progress
    from ftc_control.core.dynamics import identification as ID
    from ftc_control.offline_observation import identify as IF

    try:
        if args.validate:
            return _validate(args)
        if not args.input or not args.output:
            raise FtcParameterError("--output", "give LOG and --output IDENTIFIED.yaml (or "
                                                "--validate LOG2 with an identified --params)")
        out = Path(args.output)
        for p in (out, out.with_suffix(".urdf")):
            if p.exists() and not args.force:
                raise FtcParameterError("--output", f"'{p}' exists already: choose another "
                                                    "IDENTIFIED.yaml or pass --force (nothing "
                                                    "was overwritten)")
        setup = IF.load_setup(args.params, args.urdf)
        progress = Progress(f"ftc identify {Path(args.input).name}", enabled=not args.quiet)
        ident = IF.identify_file(args.input, setup, fmt=args.format, topic=args.topic,
                                 csv=csv_columns(args), effort_scale=args.effort_scale,
                                 spec=_spec(args), velocities=args.velocities,
                                 prior_weight=args.prior_weight,
                                 with_offset=not args.no_offset,
                                 max_condition=args.max_condition, progress=progress)
        yaml_path, urdf_path = IF.write_identified(out, ident, overwrite=args.force,
                                                   plant=args.plant)
    except FtcParameterError as exc:
        if exc.name in _OPTION_OF:
            raise FtcParameterError(_OPTION_OF[exc.name], str(exc).split(": ", 1)[-1]) \
                from None
        raise
    print(f"{ident.log.source} -> {yaml_path}, {urdf_path.name} "
          f"({ident.elapsed_s:.1f} s)")
    for line in IF.summary_lines(ident):
        print(f"  {line}")
    for msg in ident.fit.messages:
        print(f"  note: {msg}")
    md = _report(out.with_suffix(".md"), ident)
    print(f"  report: {md}")
    if not args.no_figure:
        m = ident.motion
        png = figure(out.with_suffix(".png"), ident.setup.joints, m.t, m.tau,
                     ID.predict(ident.W, ident.prior), ID.predict(ident.W, ident.params),
                     f"ftc identify {ident.log.source.name}: torque prediction on the fitted "
                     "log")
        print(f"  figure: {png}")
        if ident.cutoff_choice is not None:
            cpng = cutoff_figure(_cutoff_path(out), ident.cutoff_choice,
                                 f"ftc identify {ident.log.source.name}: the cutoff chosen by "
                                 "blocked validation")
            print(f"  figure: {cpng}")
    return 0


def _validate(args: argparse.Namespace) -> int:
    from ftc_control.cli.observe import csv_columns
    from ftc_control.offline_observation import identify as IF

    setup = IF.load_setup(args.params)
    baseline = None
    if args.urdf:
        baseline = IF.load_setup(args.params, args.urdf).model
        from ftc_control.core.dynamics.urdf import ModelChanges, build_urdf_model
        text = Path(args.urdf).read_text()
        n = len(setup.joints)
        baseline = build_urdf_model(text, str(args.urdf), setup.joints,
                                    ModelChanges(viscous_friction=(0.0,) * n,
                                                 coulomb_friction=(0.0,) * n),
                                    gravity=tuple(setup.params["gravity"]))
    rec = IF.spec_of(args.params)
    scale = args.effort_scale
    val = IF.validate_file(args.validate, setup, baseline=baseline, fmt=args.format,
                           topic=args.topic, csv=csv_columns(args), effort_scale=scale,
                           spec=_spec(args, rec), velocities=args.velocities)
    ru, ri = val.rms("urdf"), val.rms("identified")
    print(f"{val.source}: torque prediction of {Path(args.params).name} "
          f"({val.motion.n_samples} filtered samples; {val.motion.describe()})")
    width = max(len(j) for j in val.joints)
    print(f"  {'joint':<{width}}  {'URDF':>8}  {'identified':>10}  ratio   [RMS N·m]")
    for j, name in enumerate(val.joints):
        print(f"  {name:<{width}}  {ru[j]:8.4g}  {ri[j]:10.4g}  {ri[j] / ru[j]:6.3f}")
    pu, pi = val.pooled("urdf"), val.pooled("identified")
    print(f"  {'pooled':<{width}}  {pu:8.4g}  {pi:10.4g}  {pi / pu:6.3f}")
    if args.output and not args.no_figure:
        out = Path(args.output).with_suffix(".png")
        figure(out, val.joints, val.motion.t, val.motion.tau, val.urdf, val.identified,
               f"ftc identify --validate {val.source.name}: {Path(args.params).name}")
        print(f"  figure: {out}")
    return 0
