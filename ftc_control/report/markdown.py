"""report.md, metrics.json and figures of one or more runs.

The report states, claim by claim, what the paper asserts in Section 5 and what the run
measured, with the numbers, and says plainly where they disagree. Sensitivity studies (control
rate, boundary layer (48)) are offline simulations with the same core objects as the nodes.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Callable, Hashable, Mapping, Sequence

import numpy as np

from ftc_control.core.simulation.metrics import LATE_SHARE_LIMIT
from ftc_control.core.simulation.scenario import ScenarioFile
from ftc_control.report.data import RunData
from ftc_control.report.figures import (comparison_figures, draw, implicit_figure, run_figures,
                                        title_of)
from ftc_control.report.studies import BOUNDARY_LAYERS, VERSIONS, implicit_pairs, other_rate
from ftc_control.report.studies import plan as plan_studies
from ftc_control.report.studies import start as start_studies

#: The velocity estimate counts as converged once its error stays below this share of the
#: reference's peak velocity.
CONVERGED_SHARE = 0.05
#: "Accurate": steady-state RMS estimation error below this share of the RMS velocity.
ACCURATE_SHARE = 0.05
#: "Fast": converged within this time (s).
FAST_S = 0.5


def _fmt(x: Any, unit: str = "", digits: int = 3) -> str:
    if x is None:
        return "never"
    if isinstance(x, float) and not np.isfinite(x):
        return "n/a"
    return f"{x:.{digits}g}{(' ' + unit) if unit else ''}"


def _implicit_section(params: Mapping[str, ScenarioFile], outdir: Path, duration: float,
                      studies: Mapping[tuple[Hashable, ...], RunData]
                      ) -> tuple[list[str], list[Path], dict[str, Any]]:
    """Section 5 of the report: explicit and implicit versions, 1 kHz and one period late."""
    pairs = implicit_pairs(params)
    if not pairs:
        return (["Not checked in this run: it needs an OFTC scenario whose explicit and "
                 "implicit versions are shipped (config/oftc1.yaml and "
                 "config/oftc1_implicit.yaml, ...).", ""], [], {})
    md = [f"Offline simulations ({_fmt(duration, 's')}, figures over t ≥ 1 s) of the shipped "
          "explicit scenario (the paper's gains, sgn, RK4 observer) and its implicit version "
          "(docs/implicit.md: switching implicit, implicit observer, gains from `ftc tune`), "
          "at the scenario's rate, as is and with the plant applying each torque one period "
          "late (`plant_simulator:command_delay=1`). TV: torque total variation per second.",
          "", "| scenario | version | joint | RMS e (rad) | TV (N·m/s) | RMS p̂2 err / RMS q̇ |",
          "|---|---|---|---|---|---|"]
    figs: list[tuple[str, dict[str, RunData]]] = []
    doc: dict[str, Any] = {}
    for base, _explicit, _implicit in pairs:
        runs = {label: studies[("implicit", base, label)] for label, _ in VERSIONS}
        doc[base] = {}
        for key, run in runs.items():
            m = run.metrics()
            span = max(m["windows"]["torque_total_variation_nm"][1]
                       - m["windows"]["torque_total_variation_nm"][0], 1e-9)
            tail = run.t >= run.t[0] + 1.0
            doc[base][key] = {}
            for j, jn in enumerate(run.joints):
                x = m["joints"][jn]
                vrms = float(np.sqrt(np.mean(run.v[tail, j] ** 2))) if tail.any() else float("nan")
                rel = (x["rms_velocity_error_rad_s"] or float("nan")) / vrms if vrms > 0 else float("nan")
                tv = x["torque_total_variation_nm"] / span
                doc[base][key][jn] = {"rms_tracking_error_rad": x["rms_tracking_error_rad"],
                                      "torque_variation_nm_s": tv,
                                      "velocity_error_share": rel}
                md.append(f"| {base} | {key} | {jn} | {_fmt(x['rms_tracking_error_rad'])} | "
                          f"{_fmt(tv)} | {_fmt(100 * rel)} % |")
        figs.append((base, runs))
    path = implicit_figure(figs, outdir / "implicit_vs_explicit.png")
    md += ["", "Figure: `implicit_vs_explicit.png` (|e| and τ of the four runs of each "
           "scenario).", ""]
    return md, [path], doc


def _convergence_time(run: RunData, j: int) -> float | None:
    err = np.abs(run.p2[:, j] - run.v[:, j])
    scale = max(float(np.max(np.abs(run.vd[:, j]))), 1e-9)
    bad = np.nonzero(~(err <= CONVERGED_SHARE * scale))[0]
    if bad.size == 0:
        return float(run.t[0])
    if bad[-1] + 1 >= run.t.shape[0]:
        return None
    return float(run.t[bad[-1] + 1] - run.t[0])


def _observer_claim(run: RunData, m: Mapping[str, Any]) -> list[str]:
    lines = []
    verdicts = []
    for j, name in enumerate(run.joints):
        rms = m["joints"][name]["rms_velocity_error_rad_s"]
        tail = run.t >= run.t[0] + 1.0
        v_rms = float(np.sqrt(np.mean(run.v[tail, j] ** 2))) if tail.any() else float("nan")
        rel = rms / v_rms if (rms is not None and v_rms > 0) else float("nan")
        tc = _convergence_time(run, j)
        ok = rel < ACCURATE_SHARE and tc is not None and tc <= FAST_S
        verdicts.append(ok)
        lines.append(f"| {name} | {_fmt(tc, 's')} | {_fmt(rms, 'rad/s')} | {_fmt(100 * rel)} % | "
                     f"{'holds' if ok else 'does not hold'} |")
    head = [f"**{run.scenario}** ({title_of(run.scenario)}): converged = error stays below "
            f"{100 * CONVERGED_SHARE:g} % of the reference's peak velocity; accurate = steady-state "
            f"RMS error below {100 * ACCURATE_SHARE:g} % of the RMS velocity; fast = converged "
            f"within {FAST_S:g} s.", "",
            "| joint | convergence time | RMS error (t ≥ 1 s) | relative | claim |",
            "|---|---|---|---|---|"]
    return head + lines + [""]


def _payload_section(sens: Mapping[str, Any], duration: float) -> list[str]:
    """What an unknown payload costs (URDF scenarios whose plant carries one)."""
    rows = [(name, s) for name, s in sens.items() if "no_payload" in s]
    if not rows:
        return []
    md = ["### What the unknown payload costs", "",
          f"Offline, {_fmt(duration, 's')}: the same scenario with the payload the controller "
          "and the observer do not know, and without it (everything else equal).", "",
          "| scenario | joint | RMS e with payload (rad) | RMS e without (rad) | ratio | "
          "peak τ with (N·m) | peak τ without (N·m) |", "|---|---|---|---|---|---|---|"]
    for name, s in rows:
        label = f"{name} ({_fmt(s['payload']['mass_kg'], 'kg')} on {s['payload']['link']})"
        for j, a in s["same_rate"]["joints"].items():
            b = s["no_payload"]["joints"][j]
            ea, eb = a["rms_tracking_error_rad"], b["rms_tracking_error_rad"]
            md.append(f"| {label} | {j} | {_fmt(ea)} | {_fmt(eb)} | "
                      f"{_fmt(ea / eb if eb else float('nan'))} | {_fmt(a['peak_torque_nm'])} | "
                      f"{_fmt(b['peak_torque_nm'])} |")
    return md + [""]


#: Rows of the waypoint table in report.md (metrics.json has them all).
WAYPOINT_ROWS = 30


def _waypoint_section(runs: Sequence[RunData], metrics: Mapping[str, Any]) -> list[str]:
    """The trajectory runs: RMS error after the first waypoint, the error at each waypoint."""
    md: list[str] = []
    for r in runs:
        w = metrics[r.scenario].get("waypoints")
        if not w:
            continue
        first, last = w["window_after_first_waypoint"]
        md += [f"## Trajectory: {r.scenario}", "",
               f"{len(w['points'])} waypoints in the run; from the first ({_fmt(first, 's')}) to "
               f"the end ({_fmt(last, 's')}):", "",
               "| joint | RMS e (rad) | max e (rad) |", "|---|---|---|"]
        for j, x in w["joints"].items():
            md.append(f"| {j} | {_fmt(x['rms_tracking_error_after_first_waypoint_rad'])} | "
                      f"{_fmt(x['max_tracking_error_after_first_waypoint_rad'])} |")
        md += ["", f"At each waypoint (figure `{r.scenario}_waypoints.png`): the tracking error "
               "e = q - q_d per joint, and the largest |q_d - waypoint| over the joints it names "
               "(0: the reference passes it; more: the command was replaced, or refused, before "
               "it).", "",
               "| t (s) | " + " | ".join(f"e {j}" for j in r.joints) + " | max |q_d - wp| |",
               "|---|" + "---|" * (len(r.joints) + 1)]
        for row in w["points"][:WAYPOINT_ROWS]:
            off = [abs(v) for v in row["reference_minus_waypoint_rad"].values() if v is not None]
            md.append(f"| {_fmt(row['t_s'], digits=6)} | "
                      + " | ".join(_fmt(row["tracking_error_rad"][j]) for j in r.joints)
                      + f" | {_fmt(max(off) if off else float('nan'))} |")
        if len(w["points"]) > WAYPOINT_ROWS:
            md.append(f"| ... | {len(w['points']) - WAYPOINT_ROWS} more in metrics.json |")
        md.append("")
    return md


def _sensitivity(runs: Sequence[RunData], params: Mapping[str, ScenarioFile] | None,
                 studies: Mapping[tuple[Hashable, ...], RunData] | None
                 ) -> dict[str, dict[str, Any]]:
    """The offline studies' metrics per scenario (other rate, same rate, no payload,
    boundary layers): ``metrics.json``'s ``sensitivity_offline``."""
    sens: dict[str, dict[str, Any]] = {}
    if params and studies is not None:
        for run in runs:
            sc = params.get(run.scenario)
            if sc is None:
                continue
            key = ("sensitivity", run.scenario)
            s: dict[str, Any] = {"rate_hz": float(sc.params["ftc_controller"]["rate_hz"]),
                                 "other_rate_hz": other_rate(sc)[0]}
            s["other_rate"] = studies[key + ("other_rate",)].metrics()
            s["same_rate"] = studies[key + ("same_rate",)].metrics()
            payload = sc.params["plant_simulator"].get("model.payload.link")
            if payload:   # what the unknown payload costs: the same run without it
                s["no_payload"] = studies[key + ("no_payload",)].metrics()
                s["payload"] = {"link": payload,
                                "mass_kg": sc.params["plant_simulator"]["model.payload.mass"]}
            if sc.params["ftc_controller"]["law"] == "oftc":
                s["sat"] = {d: studies[key + ("sat", d)].metrics() for d in BOUNDARY_LAYERS}
            sens[run.scenario] = s
    return sens


def _header(runs: Sequence[RunData], metrics: Mapping[str, Any], mode: str) -> list[str]:
    """The title, the scenarios, the metrics' windows and the metrics table."""
    md: list[str] = [f"# ftc_control report ({mode})", ""]
    md.append("Scenarios: " + ", ".join(f"**{r.scenario}** ({title_of(r.scenario)}, "
                                        f"{_fmt(metrics[r.scenario]['duration_s'], 's')}, "
                                        f"{_fmt(metrics[r.scenario].get('rate_hz'), 'Hz')})"
                                        for r in runs))
    md += ["", "Windows: RMS/max tracking error, RMS velocity-estimation error and torque total "
           "variation use t ≥ 1 s after the start (after the transient); settling time (|e| ≤ "
           f"{runs[0].metrics()['settling_tolerance_rad']:g} rad from then on, held at least "
           f"{runs[0].metrics()['settling_min_hold_s']:g} s before the end) and peak torque use "
           "the whole run. Figures: `<scenario>_velocity.png` (paper's Fig. 2/5), "
           "`<scenario>_tracking_error.png` (Fig. 3/6), `<scenario>_torque.png` (Fig. 4/7), "
           "`<scenario>_arm.png` (the arm at six instants, desired q_d dashed against actual "
           "q, from the URDF's forward kinematics, as the bag's /tf draws it).", ""]
    md += ["## Metrics", "",
           "| scenario | joint | RMS e (rad) | max e (rad) | settling (s) | RMS p̂2 err (rad/s) "
           "| peak τ (N·m) | τ total variation (N·m) |", "|---|---|---|---|---|---|---|---|"]
    for r in runs:
        for j in r.joints:
            x = metrics[r.scenario]["joints"][j]
            md.append(f"| {r.scenario} | {j} | {_fmt(x['rms_tracking_error_rad'])} | "
                      f"{_fmt(x['max_tracking_error_rad'])} | {_fmt(x['settling_time_s'])} | "
                      f"{_fmt(x['rms_velocity_error_rad_s'])} | {_fmt(x['peak_torque_nm'])} | "
                      f"{_fmt(x['torque_total_variation_nm'])} |")
    md.append("")

    return md


def _observer_claims(runs: Sequence[RunData], metrics: Mapping[str, Any]) -> list[str]:
    """Claim 1: the observer estimates the velocities fast and accurately."""
    md: list[str] = []
    md += ["## The paper's claims, checked", "",
           "### 1. \"The observer helps to estimate joint velocities fast and accurately\" "
           "(Figures 2 and 5)", ""]
    users = [r for r in runs if r.scenario not in ("ftc_state", "fidc")]
    for r in users:
        md += _observer_claim(r, metrics[r.scenario])
    passive = [r.scenario for r in runs if r.scenario in ("ftc_state", "fidc")]
    if passive:
        md += [f"In {', '.join(passive)} the controller uses the measured velocity; the "
               "observer runs beside it and its error is listed in the metrics table only.", ""]

    return md


def _robustness_claim(runs: Sequence[RunData], metrics: Mapping[str, Any],
                      sens: Mapping[str, Any]) -> list[str]:
    """Claim 2: OFTC is more robust than FIDC (at the run's rate and the other one)."""
    md: list[str] = []
    md += ["### 2. \"OFTC is more robust to dynamic uncertainties and external disturbances than "
           "FIDC\" (even though FIDC measures velocity)", ""]
    names = {r.scenario for r in runs}
    if "fidc" in names and names & {"oftc1", "oftc2"}:
        for j in runs[0].joints:
            f = metrics["fidc"]["joints"][j]["rms_tracking_error_rad"]
            for o in ("oftc1", "oftc2"):
                if o not in metrics:
                    continue
                x = metrics[o]["joints"][j]["rms_tracking_error_rad"]
                verdict = "holds" if x < f else "does not hold"
                line = (f"- {j}: RMS error {o} {_fmt(x, 'rad')} vs FIDC {_fmt(f, 'rad')} "
                        f"(ratio {_fmt(x / f if f else float('nan'))}): **{verdict}**")
                so, sf = sens.get(o, {}).get("other_rate"), sens.get("fidc", {}).get("other_rate")
                if so and sf:
                    xo = so["joints"][j]["rms_tracking_error_rad"]
                    fo = sf["joints"][j]["rms_tracking_error_rad"]
                    again = "holds" if xo < fo else "does not hold"
                    line += (f"; at {sens[o]['other_rate_hz']:g} Hz (offline): {_fmt(xo, 'rad')} "
                             f"vs {_fmt(fo, 'rad')}, **{again}**")
                md.append(line + ".")
        peak = max(metrics["fidc"]["joints"][j]["peak_torque_nm"] for j in runs[0].joints)
        if metrics["fidc"]["joints"][runs[0].joints[0]]["settling_time_s"] is None:
            md.append(f"- FIDC never settles here and its torque reaches {_fmt(peak, 'N·m')} "
                      "(the max_effort clip): with Kd = 500 and the estimated inertia (M0_22 is "
                      "6 times M_22) the sampled loop is unstable at this rate. The paper does "
                      "not state the step of its simulation; compare the row at the other rate.")
        md.append("")
    else:
        md += ["Not checked in this run: it needs FIDC and an OFTC scenario "
               "(`ftc demo --scenario all`).", ""]

    return md


def _chattering_claim(runs: Sequence[RunData], sens: Mapping[str, Any],
                      sensitivity_duration: float) -> list[str]:
    """Claim 3: weak chattering, which the boundary layer (48) removes."""
    md: list[str] = []
    md += ["### 3. \"A few weak chattering phenomena\"; a boundary layer δ (48) eliminates them",
           ""]
    any_sat = False
    for r in runs:
        s = sens.get(r.scenario, {})
        if "sat" not in s:
            continue
        any_sat = True
        base = s["same_rate"]["joints"]
        md.append(f"**{r.scenario}**, offline, {_fmt(sensitivity_duration, 's')} "
                  f"(torque total variation for t ≥ 1 s, and RMS tracking error):")
        md.append("")
        md.append("| joint | sgn: TV (N·m) | sgn: RMS e | sat δ=0.05: TV | sat δ=0.05: RMS e "
                  "| sat δ=0.5: TV | sat δ=0.5: RMS e |")
        md.append("|---|---|---|---|---|---|---|")
        for j in r.joints:
            a = base[j]
            b = s["sat"][0.05]["joints"][j]
            c = s["sat"][0.5]["joints"][j]
            md.append(f"| {j} | {_fmt(a['torque_total_variation_nm'])} | "
                      f"{_fmt(a['rms_tracking_error_rad'])} | {_fmt(b['torque_total_variation_nm'])}"
                      f" | {_fmt(b['rms_tracking_error_rad'])} | "
                      f"{_fmt(c['torque_total_variation_nm'])} | {_fmt(c['rms_tracking_error_rad'])} |")
        md.append("")
    if not any_sat:
        md += ["Not checked in this run: it needs an OFTC scenario and its params file.", ""]

    return md


def _rate_section(sens: Mapping[str, Any]) -> list[str]:
    """Section 4: the tracking and the estimate at two control rates."""
    md: list[str] = []
    md += ["### 4. How the result depends on the control rate", ""]
    if sens:
        md.append("Offline simulations of the same scenario at two control rates (plant "
                  "integrated at the same fine step):")
        md.append("")
        md.append("| scenario | joint | RMS e at rate A | RMS e at rate B | RMS p̂2 err A | "
                  "RMS p̂2 err B |")
        md.append("|---|---|---|---|---|---|")
        for name, s in sens.items():
            for j in s["same_rate"]["joints"]:
                a = s["same_rate"]["joints"][j]
                b = s["other_rate"]["joints"][j]
                md.append(f"| {name} (A = {s['rate_hz']:g} Hz, B = {s['other_rate_hz']:g} Hz) | "
                          f"{j} | {_fmt(a['rms_tracking_error_rad'])} | "
                          f"{_fmt(b['rms_tracking_error_rad'])} | "
                          f"{_fmt(a['rms_velocity_error_rad_s'])} | "
                          f"{_fmt(b['rms_velocity_error_rad_s'])} |")
        md.append("")
    else:
        md += ["Not checked: needs the scenario's params file.", ""]
    return md


def _latency_section(latency: Mapping[str, Mapping[str, float]] | None) -> list[str]:
    """Section 6: the realtime loop's latency (nothing without a measurement)."""
    md: list[str] = []
    if latency:
        md += ["### 6. Realtime loop latency", "",
               "| scenario | p50 (ms) | p99 (ms) | late periods |", "|---|---|---|---|"]
        for name, lat in latency.items():
            md.append(f"| {name} | {_fmt(lat.get('p50_ms'))} | {_fmt(lat.get('p99_ms'))} | "
                      f"{_fmt(100 * lat.get('late_share', float('nan')))} % |")
        md += ["", "Latency from the plant's state stamp to the answering torque arriving at the "
               "plant. A late period runs on the torque of an older sample: the tracking errors "
               "above include that delay (compare a lockstep run of the same scenario, which has "
               "none)."]
        slow = [n for n, lat in latency.items() if lat.get("late_share", 0.0) > LATE_SHARE_LIMIT]
        if slow:
            md += ["", f"**The loop did not keep its rate** ({', '.join(slow)}: more than "
                       f"{100 * LATE_SHARE_LIMIT:g} % of the periods late): the machine was too "
                       "slow or too busy for it, and these runs are not what the scenario gives "
                       "at its rate."]
        md.append("")
    return md


def write_report(runs: Sequence[RunData], outdir: Path, *,
                 params: Mapping[str, ScenarioFile] | None = None, mode: str = "offline",
                 latency: Mapping[str, Mapping[str, float]] | None = None,
                 sensitivity_duration: float = 3.0,
                 studies: Mapping[tuple[Hashable, ...], RunData]
                 | Callable[[], Mapping[tuple[Hashable, ...], RunData]] | None = None,
                 health: Sequence[Any] | None = None) -> list[Path]:
    """Write ``metrics.json``, figures and ``report.md`` into ``outdir``; returns the files.

    Parameters
    ----------
    runs : sequence of RunData
        One per scenario.
    outdir : Path
    params : mapping scenario -> ScenarioFile, optional
        Enables the offline sensitivity studies (rate, boundary layer).
    mode : str
        "offline", "lockstep", "realtime" or "bag", for the text.
    latency : mapping scenario -> {p50_ms, p99_ms, late_share}, optional
        Measured loop latency (realtime demo).
    sensitivity_duration : float
        Simulated time of each sensitivity run (s).
    studies : mapping or callable, optional
        The runs of :func:`ftc_control.report.studies.plan` for ``params`` and
        ``sensitivity_duration``, by key, when the caller ran them (``ftc sim`` does, beside
        its main run), or a function that waits for them (called while the figures are
        drawn); default: run here.
    health : sequence of HealthRow, optional
        The nodes' /diagnostics over the run (:func:`ftc_control.report.health.health_rows`):
        a table of the worst levels, and ``diagnostics`` in metrics.json.
    """
    outdir.mkdir(parents=True, exist_ok=True)
    jobs: list[tuple[Any, tuple[Any, ...]]] = [(run_figures, (run, outdir)) for run in runs]
    if len(runs) > 1:
        jobs.append((comparison_figures, (runs, outdir)))
    drawing = draw(jobs)   # beside what follows: the metrics, the studies' results
    metrics = {run.scenario: run.metrics() for run in runs}
    if callable(studies):
        studies = studies()
    files: list[Path] = drawing.paths()

    if params and studies is None:
        studies = start_studies(plan_studies(params, sensitivity_duration)).results()
    sens = _sensitivity(runs, params, studies)
    doc = {"scenarios": metrics, "mode": mode}
    if sens:
        doc["sensitivity_offline"] = sens
    if latency:
        doc["latency"] = {k: dict(v) for k, v in latency.items()}
    if health:
        from ftc_control.core.diagnostics import LEVEL_NAMES
        doc["diagnostics"] = {r.name: {"worst": LEVEL_NAMES[r.worst], "worst_at_s": r.worst_t,
                                       "message": r.message,
                                       "reports": {LEVEL_NAMES[k]: v for k, v in
                                                   sorted(r.counts.items())},
                                       "lifecycle_states": list(r.states)} for r in health}
    mpath = outdir / "metrics.json"
    mpath.write_text(json.dumps(doc, indent=2))
    files.append(mpath)

    md = _header(runs, metrics, mode)
    md += _waypoint_section(runs, metrics)
    md += _observer_claims(runs, metrics)
    md += _robustness_claim(runs, metrics, sens)
    md += _chattering_claim(runs, sens, sensitivity_duration)
    md += _rate_section(sens)
    md += ["### 5. Explicit versus implicit discretization, at the control rate and with one "
           "period of delay", ""]
    if params:
        text, extra, imp_doc = _implicit_section(params, outdir, sensitivity_duration,
                                                 studies or {})
        md += text
        files += extra
        if imp_doc:
            doc["implicit_offline"] = imp_doc
            mpath.write_text(json.dumps(doc, indent=2))
    else:
        md += ["Not checked: needs the scenario's params file.", ""]
    md += _payload_section(sens, sensitivity_duration)
    md += _latency_section(latency)
    if health:
        from ftc_control.report.health import health_table
        md += health_table(list(health))
    md += ["## Files", ""] + [f"- `{f.name}`" for f in files if f.suffix == ".png"] + \
          ["- `metrics.json`", "- `bag/` (open in Foxglove or PlotJuggler; `ftc bag info`)", ""]
    rpath = outdir / "report.md"
    rpath.write_text("\n".join(md))
    files.append(rpath)
    return files
