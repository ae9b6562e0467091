"""``ftc tune``: controller and observer gains from the paper's conditions for stated bounds."""
from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path
from typing import Any, Sequence, TextIO

import numpy as np
import yaml

from ftc_control.core.simulation.scenario import (apply_overrides, parse_scenario, read_params_file)
from ftc_control.core.tuning.gains import Bounds, Design, Options, bounds_from_scenario, \
    check_in_simulation, file_tolerance, tolerated_armature, tune, tuned_document
from ftc_control.errors import FtcParameterError


def register(sub: Any) -> None:
    """Add ``tune`` to the ``ftc`` sub-commands."""
    p = sub.add_parser(
        "tune", help="gains that satisfy the paper's conditions for stated bounds",
        description="Choose the gains of the implicit discrete-time OFTC for a scenario: the "
                    "controller (22)/(42) with switching: implicit (K1, K2, K3, the horizon "
                    "ratio and the disturbance estimate) and the observer (27)/(43) with "
                    "discretization: implicit (L1, L2 or L3), so that Remarks 4 and 6 hold for "
                    "the stated bounds and the sampled loop stays stable at the rate with the "
                    "delay. Prints every bound (and where it came from), every condition and "
                    "its margin, and writes TUNED.yaml: the params file with the new values "
                    "(docs/implicit.md explains each rule).",
        epilog="example: ftc tune --params config/oftc1.yaml --output oftc1_tuned.yaml\n"
               "         ftc tune --params config/oftc2.yaml --inertia-ratio 0.5 20 "
               "--torque 2 0.5 --delay 1 --output oftc2_tuned.yaml",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--params", required=True, metavar="FILE",
                   help="params file of the scenario (e.g. config/oftc1.yaml)")
    p.add_argument("--output", metavar="TUNED.yaml",
                   help="params file to write (must not exist unless --force; required "
                        "unless --tolerance)")
    p.add_argument("--set", action="append", default=[], metavar="[NODE:]NAME=VALUE",
                   help="override a parameter of FILE before tuning (repeatable)")
    b = p.add_argument_group("bounds (default: from the scenario's plant section)")
    b.add_argument("--inertia-ratio", nargs=2, type=float, metavar=("LOW", "HIGH"),
                   help="bounds on the eigenvalues of M(q)^-1 M0(q) (model error as an inertia "
                        "ratio range; default: the scenario's plant against its nominal model "
                        "over the positions the run visits)")
    b.add_argument("--armature", nargs=2, type=float, metavar=("LOW", "HIGH"),
                   help="the plant's rotor inertia (reflected drive inertia, kg·m², every joint) "
                        "is unknown in [LOW, HIGH]: the inertia ratio bound covers that range, "
                        "and the nominal model gets the rotor inertia that centres it "
                        "(--nominal-armature to choose it); e.g. --armature 0 0.3")
    b.add_argument("--nominal-armature", nargs="+", type=float, metavar="KGM2",
                   help="with --armature: the controller's and observer's nominal rotor "
                        "inertia (one value: every joint; default: the geometric centre of the "
                        "range per joint)")
    b.add_argument("--torque", nargs="+", type=float, metavar="NM",
                   help="bound on the torque error |h0 - h + τ_d| per joint, N·m (one value: "
                        "every joint; default: the scenario's disturbance amplitude plus the "
                        "bias error of its nominal model along the reference)")
    b.add_argument("--rate", type=float, metavar="HZ",
                   help="control rate (default: the scenario's rate_hz; a new rate is written "
                        "to the output)")
    b.add_argument("--delay", type=int, default=1, metavar="N",
                   help="periods between a sample and the torque that answers it, which the "
                        "design must stand (default: 1)")
    o = p.add_argument_group("design choices")
    o.add_argument("--k3-margin", type=float, default=Options.k3_margin, metavar="K",
                   help="K3 = K d, Remark 4 with margin (default: %(default)s)")
    o.add_argument("--observer-margin", type=float, default=Options.observer_margin,
                   metavar="K", help="observer's top gain = K times its bound "
                                     "(default: %(default)s)")
    o.add_argument("--radius-max", type=float, default=Options.radius_max, metavar="R",
                   help="largest spectral radius of the sampled loop at the fastest direction "
                        "(default: %(default)s)")
    o.add_argument("--damping", type=float, default=Options.damping, metavar="Z",
                   help="damping of the surface loop at the design accuracy, for K1 "
                        "(default: %(default)s)")
    o.add_argument("--accuracy", type=float, default=Options.accuracy, metavar="RAD",
                   help="design accuracy e* of the K1 rule (default: %(default)s rad)")
    o.add_argument("--velocity-accuracy", type=float, default=Options.velocity_accuracy,
                   metavar="SHARE", help="observer (27): residual velocity error as a share of "
                                         "the reference's RMS velocity (default: %(default)s)")
    v = p.add_argument_group("check in simulation (the linear loop model leaves the observer out)")
    v.add_argument("--verify-duration", type=float, default=3.0, metavar="S",
                   help="run the tuned file and FILE as given offline for S seconds, with no "
                        "delay and with --delay periods of command delay: at each delay the tuned "
                        "file's RMS tracking error after 1 s must be no larger than FILE's, else "
                        "the disturbance estimate's β is halved until it is (default: "
                        "%(default)s)")
    v.add_argument("--no-verify", action="store_true",
                   help="skip the check in simulation")
    p.add_argument("--tolerance", action="store_true",
                   help="tune nothing: print the inertia ratio range, and the plant rotor "
                        "inertia range (every joint), that FILE's own implicit OFTC gains "
                        "tolerate by these conditions (--output is not written)")
    p.add_argument("--name", metavar="LABEL",
                   help="scenario label of the output (default: the input's label + _tuned)")
    p.add_argument("--force", action="store_true", help="overwrite TUNED.yaml")
    p.set_defaults(func=run, argv=None)


def _vec(x: Any) -> str:
    arr = np.atleast_1d(np.asarray(x, dtype=float))
    return "[" + ", ".join(f"{v:.4g}" for v in arr) + "]"


def report(design: Design, bounds: Bounds, joints: Sequence[str], out: TextIO) -> None:
    """Print the bounds, the derived quantities, and each condition with its margin."""
    w = out.write
    lo, hi = bounds.inertia_ratio
    w("bounds\n")
    w(f"  inertia ratio  eig(M^-1 M0) in [{lo:.4g}, {hi:.4g}]   ({bounds.sources.get('inertia_ratio', '')})\n")
    w(f"  torque error   {_vec(bounds.torque)} N·m   ({bounds.sources.get('torque', '')})\n")
    w(f"  rate           {bounds.rate_hz:g} Hz   ({bounds.sources.get('rate', '')})\n")
    w(f"  delay          {bounds.delay} period(s)   ({bounds.sources.get('delay', '')})\n")
    d = design.derived
    w("derived\n")
    w(f"  d = f+ = sup|M0^-1 ρ| along the reference (Remark 4, Remark 6) = {_vec(d['d'])} rad/s²\n")
    w(f"    from the inertia ratio {_vec(d['d_inertia'])}, from the torque error "
      f"{_vec(d['d_torque'])} (suprema of each part)\n")
    if "gamma_hat" in d:
        w(f"  horizon ratio γ̂ = {d['gamma_hat']:.4g} (from the inertia ratio and the delay: "
          f"ρ* = {d['rho_star']:.4g}, γ̂ = γ_max/ρ*)\n")
    if np.any(d.get("fplus_delay", 0) > 0):
        w(f"  observer bound f+' = f+ + 2 D (1 + γ_max) K3 = {_vec(d['fplus'] + d['fplus_delay'])} rad/s² "
          f"(the delay adds {_vec(d['fplus_delay'])})\n")
    w("conditions\n")
    for c in design.conditions:
        per = len(c.lhs) == len(joints) and len(joints) > 1
        verdict = "holds" if c.holds else "FAILS"
        w(f"  {c.name}: {c.text}\n")
        if per:
            for j, name in enumerate(joints):
                w(f"      {name}: {c.lhs[j]:.5g} {'>' if c.strict else '>='} {c.rhs[j]:.5g}  "
                  f"margin {100 * c.margin[j]:+.1f} %\n")
        else:
            w(f"      {c.lhs[0]:.5g} {'>' if c.strict else '>='} {c.rhs[0]:.5g}  "
              f"margin {100 * c.margin[0]:+.2f} %\n")
        w(f"      {verdict}\n")
    for note in design.notes:
        w(f"note: {note}\n")
    w("gains\n")
    for node, values in (("ftc_controller", design.controller), ("velocity_observer", design.observer)):
        for name, value in values.items():
            if isinstance(value, list):
                shown = _vec(value)
            elif isinstance(value, float):
                shown = f"{value:.4g}"
            else:
                shown = value
            w(f"  {node}: {name} = {shown}\n")


def _header(design: Design, bounds: Bounds, src: str, command: str) -> str:
    lo, hi = bounds.inertia_ratio
    lines = [f"Written by ftc tune from {src}: gains from the paper's conditions for these bounds",
             f"  {command}",
             f"  inertia ratio eig(M^-1 M0) in [{lo:.4g}, {hi:.4g}] ({bounds.sources.get('inertia_ratio')})",
             f"  torque error {_vec(bounds.torque)} N·m ({bounds.sources.get('torque')})",
             f"  rate {bounds.rate_hz:g} Hz, delay {bounds.delay} period(s)",
             "Conditions (all hold):" if design.ok else "Conditions (NOT all hold):"]
    for c in design.conditions:
        lines.append(f"  {c.name}: margin {', '.join(f'{100 * m:+.1f} %' for m in np.atleast_1d(c.margin))}")
    if "tolerated" in design.derived:
        g_lo, g_hi = design.derived["tolerated"]
        lines.append(f"Tolerated by these conditions: eig(M^-1 M0) in [{g_lo:.4g}, {g_hi:.4g}]")
        a = design.derived.get("tolerated_armature")
        if a is not None and np.isfinite(a[0]):
            lines.append(f"  plant rotor inertia (every joint) from {a[0]:.4g} to {a[1]:.4g} kg·m²")
    lines.append("See docs/implicit.md for the rules.")
    return "".join(f"# {ln}\n" for ln in lines)


def _tolerance(args: argparse.Namespace) -> int:
    doc = read_params_file(args.params)
    if args.set:
        doc = apply_overrides(doc, list(args.set))
    sc = parse_scenario(doc, args.params)
    g_lo, g_hi = file_tolerance(sc, args.delay)
    nom = sc.params["ftc_controller"]["nominal_model.armature"]
    a_lo, a_hi = tolerated_armature(sc, nom, (g_lo, g_hi))
    print(f"{args.params}: its gains tolerate eig(M^-1 M0) in [{g_lo:.4g}, {g_hi:.4g}] "
          f"(below: Remark 4, k3 > d, fails; above: the sampled loop's radius reaches 1, "
          f"delay {args.delay})")
    if np.isfinite(a_lo):
        print(f"  a plant rotor inertia (every joint, the plant's other errors kept) from "
              f"{a_lo:.4g} to {a_hi:.4g} kg·m², with the nominal rotor inertia "
              f"{_vec(nom)} kg·m²")
    else:
        print("  no plant rotor inertia keeps eig(M^-1 M0) in that range")
    return 0


def _rebased(doc: dict[str, Any], src: Path, out: Path) -> dict[str, Any]:
    """The document with relative model paths (``urdf_path``, ``mjcf_path``) rewritten for
    the output's folder: they are relative to the params file they are written in."""
    import os
    for section in doc.values():
        params = section.get("ros__parameters") if isinstance(section, dict) else None
        if not isinstance(params, dict):
            continue
        for key in ("urdf_path", "mjcf_path"):
            value = params.get(key)
            if isinstance(value, str) and value and "://" not in value \
                    and not Path(value).is_absolute():
                target = (src.resolve().parent / value).resolve()
                params[key] = os.path.relpath(target, out.resolve().parent)
    return doc


def run(args: argparse.Namespace) -> int:
    """Run ``ftc tune``."""
    if args.tolerance:
        return _tolerance(args)
    if not args.output:
        raise FtcParameterError("--output", "required (unless --tolerance)")
    out = Path(args.output)
    if out.exists() and not args.force:
        raise FtcParameterError("--output", f"{out} exists already (use --force to overwrite)")
    doc = read_params_file(args.params)
    if not isinstance(doc, dict):
        raise FtcParameterError("params", f"{args.params}: expected a ROS 2 params file")
    if args.set:
        doc = apply_overrides(doc, list(args.set))
    sc = parse_scenario(doc, args.params)
    if args.nominal_armature and not args.armature:
        raise FtcParameterError("--nominal-armature", "goes with --armature LOW HIGH")
    bounds = bounds_from_scenario(
        sc, torque=args.torque, rate_hz=args.rate, delay=args.delay,
        inertia_ratio=tuple(args.inertia_ratio) if args.inertia_ratio else None,
        armature=tuple(args.armature) if args.armature else None,
        nominal_armature=args.nominal_armature)
    options = Options(args.k3_margin, args.observer_margin, args.radius_max, args.damping,
                      args.accuracy, args.velocity_accuracy)
    if args.rate is not None:
        doc = apply_overrides(doc, [f"rate_hz={float(args.rate)}"])
        sc = parse_scenario(doc, args.params)
    design = tune(sc, bounds, options)
    if not args.no_verify:
        print(f"checking in simulation: {args.verify_duration:g} s with 0 and {bounds.delay} "
              f"period(s) of delay ...", file=sys.stderr)
        design = check_in_simulation(doc, design, bounds, path=str(args.params),
                                     duration=args.verify_duration)
    report(design, bounds, list(sc.params["ftc_controller"]["joints"]), sys.stdout)
    tolerated = design.derived.get("tolerated")
    if tolerated is not None:
        g_lo, g_hi = tolerated
        print(f"tolerated (by the conditions above, with these gains)\n"
              f"  eig(M^-1 M0) in [{g_lo:.4g}, {g_hi:.4g}]: below, Remark 4 (k3 > d) fails; "
              f"above, the sampled loop's radius reaches 1")
        nom = (bounds.nominal_armature if bounds.nominal_armature is not None
               else sc.params["ftc_controller"]["nominal_model.armature"])
        a_lo, a_hi = tolerated_armature(sc, nom, tolerated)
        if np.isfinite(a_lo):
            print(f"  plant rotor inertia (every joint, the plant's other errors kept) from "
                  f"{a_lo:.4g} to {a_hi:.4g} kg·m²")
        else:
            print("  no plant rotor inertia keeps eig(M^-1 M0) in that range")
        design.derived["tolerated_armature"] = (a_lo, a_hi)
    name = args.name or f"{sc.name}_tuned"
    tuned = _rebased(tuned_document(doc, design, scenario=name), Path(args.params), out)
    parse_scenario(tuned, out)   # the written file must load
    out.parent.mkdir(parents=True, exist_ok=True)
    command = "ftc tune " + " ".join(shlex.quote(a) for a in (args.argv or []) if a != "--force")
    out.write_text(_header(design, bounds, Path(args.params).name, command)
                   + yaml.safe_dump(tuned, sort_keys=False, allow_unicode=True,
                                    default_flow_style=None, width=100))
    print(f"wrote {out}", file=sys.stderr)
    return 0 if design.ok else 1
