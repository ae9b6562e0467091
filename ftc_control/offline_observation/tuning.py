"""Observer gains from a recorded log's positions: what ``ftc tune-observer`` does.

:func:`tune_file` reads a bag or CSV log like ``ftc observe`` does
(:func:`~ftc_control.offline_observation.read.read_log`), runs the params file's time
base over it (the instants the observer will see: repeated samples skipped, host stamps
repaired), and tunes from the positions alone (:mod:`ftc_control.core.tuning.observer`): the
Kalman filter's noise by maximum likelihood and its manoeuvre gate by held-out
prediction, and the model-free observer's bound from the smoothed motion. No measured
velocity is read. :func:`tuned_document` and :func:`write_tuned_params` turn the result
into a params file for ``velocity_observer`` and ``ftc observe``: the input file's
``velocity_observer`` section with the tuned values in.
"""
from __future__ import annotations

import math
import os
import tempfile
import textwrap
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np
import yaml

from ftc_control.core.observers import differentiator as D
from ftc_control.core.observers import kalman as K
from ftc_control.core.observers import timebase as T
from ftc_control.core.tuning import observer as TU
from ftc_control.errors import FtcInputError, FtcParameterError
from ftc_control.offline_observation.estimate import (NODE, ObserverSettings,
                                                      load_observer_settings)
from ftc_control.offline_observation.log import JointLog
from ftc_control.offline_observation.read import read_log

__all__ = ["TuneOutcome", "tune_file", "tuned_document", "write_tuned_params"]


@dataclass(frozen=True, eq=False)
class TuneOutcome:
    """What :func:`tune_file` found.

    Attributes
    ----------
    source : Path
    joints : tuple of str
    log : JointLog
    plan : timebase.Plan
        The time base over the log.
    kalman : core.observer_tuning.KalmanTuning
        The Kalman filter of the chosen model.
    bound : float
        Levant's bound for the model-free observer of the params file's order
        [rad/s² at order 1, rad/s³ at order 2].
    peak : numpy.ndarray, shape (n,)
        Largest smoothed |derivative| per joint, before the margin.
    order : int
        Model-free order the bound is for.
    margin : float
    constant_velocity : numpy.ndarray, shape (n,)
        RMS one-step prediction error of a constant-velocity extrapolation [rad].
    settings : ObserverSettings
        The input params' settings (time base, joints).
    """

    source: Path
    joints: tuple[str, ...]
    log: JointLog
    plan: T.Plan
    kalman: TU.KalmanTuning
    bound: float
    peak: np.ndarray
    order: int
    margin: float
    constant_velocity: np.ndarray
    settings: ObserverSettings
    smoothed: np.ndarray = field(repr=False, default_factory=lambda: np.empty(0))
    model_based: ModelBasedTuning | None = None

    @property
    def samples_used(self) -> int:
        """Accepted samples the tuning saw."""
        return int(np.sum(self.plan.action != T.SKIP))


@dataclass(frozen=True, eq=False)
class ModelBasedTuning:
    """The model-based part of a tuning (a log with torques and a nominal model).

    Attributes
    ----------
    kalman : core.observer_tuning.KalmanTuning
        The Kalman filter with the model's acceleration F̂ = U as its input.
    bound : numpy.ndarray, shape (n,)
        Per joint, ``margin`` x the largest |q̈ - U| (the acceleration the model leaves):
        the bound of (27)/(43)'s gains.
    peak : numpy.ndarray, shape (n,)
        The largest |q̈ - U| per joint, and ``accel_peak`` the largest |q̈|, for comparison.
    accel_peak : numpy.ndarray, shape (n,)
    torque_source : str
        Where the torques came from (``effort`` or ``topic``).
    missing : int
        Accepted samples without a torque (U = 0 there).
    u : numpy.ndarray, shape (M, n)
        U at the accepted samples (first ``max_samples``).
    input_gain : numpy.ndarray, shape (n,)
        γ of the Kalman filter's input γ U, per joint by likelihood
        (:func:`~ftc_control.core.tuning.observer.tune_input_gain`).
    """

    kalman: TU.KalmanTuning
    bound: np.ndarray
    peak: np.ndarray
    accel_peak: np.ndarray
    torque_source: str
    missing: int
    u: np.ndarray = field(repr=False)
    input_gain: np.ndarray = field(default_factory=lambda: np.empty(0))


#: observer types ftc tune-observer writes.
TUNED_TYPES = ("kalman", "model_free", "finite_time", "sliding_mode")


def _stage(progress: Callable[[float], None] | None, lo: float, hi: float
           ) -> Callable[[float], None] | None:
    if progress is None:
        return None
    return lambda f: progress(lo + (hi - lo) * min(max(f, 0.0), 1.0))


def _model_input(settings: ObserverSettings, log: JointLog, plan: T.Plan, keep: np.ndarray,
                 smoothed: np.ndarray, torque_source: str | None, effort_scale: Any
                 ) -> tuple[np.ndarray, str, int]:
    """U = M0(q)^-1 (τ - h0(q, v)) at the accepted samples, v the smoothed velocity."""
    from ftc_control.core.simulation import scenario as S

    nominal = settings.nominal
    if nominal is None:
        nominal = S.model_of(settings.params, "nominal_model")
    n = len(settings.joints)
    source = torque_source or str(settings.params.get("torque_source", "topic"))
    if source == "topic" and log.tau is None and log.effort is not None:
        source = "effort"          # a robot's log: its measured torques
    idx = np.flatnonzero(keep)
    m = idx.size
    tau = np.full((m, n), np.nan)
    if source == "effort" and log.effort is not None:
        eff = log.effort * (1.0 if effort_scale is None else np.asarray(effort_scale, float))
        ok = np.isfinite(eff).all(axis=1)
        last = np.maximum.accumulate(np.where(ok, np.arange(ok.size), -1))[idx]
        tau[last >= 0] = eff[last[last >= 0]]
    elif source == "topic" and log.tau is not None and log.tau_t is not None:
        order = np.argsort(log.tau_t, kind="stable")
        tt, tq = log.tau_t[order], log.tau[order]
        which = np.searchsorted(tt, log.t[idx], side="right") - 1
        tau[which >= 0] = tq[which[which >= 0]]
    have = np.isfinite(tau).all(axis=1)
    if not have.any():
        raise FtcInputError(f"no torques for {list(settings.joints)} in the log (torque_source "
                            f"{source}: a bag's JointState effort or /ftc_controller/torque; "
                            "a CSV's --effort-cols): a model-based observer needs them")
    q = log.q[idx]
    v = smoothed[:, 1, :]
    u = np.zeros((m, n))
    for k in np.flatnonzero(have[:v.shape[0]]):
        u[k] = nominal.forward(q[k], v[k], tau[k])
    return u[:v.shape[0]], source, int(np.sum(~have[:v.shape[0]]))


def tune_file(source: str | Path, settings: ObserverSettings, *, fmt: str = "auto",
              topic: str = "/joint_states", csv: Any = None,
              model: str = "constant_acceleration", maneuver_gate: float | None = None,
              margin: float = 3.0, max_samples: int = 50_000,
              progress: Callable[[float], None] | None = None, model_based: bool = False,
              torque_source: str | None = None, effort_scale: Any = None) -> TuneOutcome:
    """Tune the observers of ``settings`` on a log's positions.

    Parameters
    ----------
    source : str or Path
        Bag or CSV log (as for ``ftc observe``).
    settings : ObserverSettings
        The params file's observer (its joints, time base and model-free order are used).
    fmt, topic, csv
        Input options (see :func:`~ftc_control.offline_observation.read.read_log`).
    model : {"constant_acceleration", "constant_jerk"}
        The Kalman filter's model.
    maneuver_gate : float, optional
        Fix the gate; default: chosen by held-out prediction.
    margin : float
        Factor on the largest smoothed derivative for the model-free bound, >= 1.
    max_samples : int
        Samples the likelihood is computed over (the first accepted ones).
    model_based : bool
        Also tune the model-based observers from the log's torques and the nominal model
        (:class:`ModelBasedTuning`): the Kalman filter with U as input, and the bound on
        |q̈ - U| for (27)/(43).
    torque_source : {"effort", "topic"}, optional
        Default: the params file's, or ``effort`` for a log that has efforts and no
        torque commands.
    effort_scale : array_like, shape (n,), optional
        Factor from the log's efforts to joint torque (N·m).
    progress : callable, optional

    Returns
    -------
    TuneOutcome

    Raises
    ------
    FtcInputError, FtcBagError, FtcParameterError
        Unreadable input, missing joints, too few samples, bad options.
    """
    if not (isinstance(margin, (int, float)) and math.isfinite(margin) and margin >= 1.0):
        raise FtcParameterError("margin", f"expected a number >= 1, got {margin!r}")
    if not (isinstance(max_samples, int) and max_samples >= 100):
        raise FtcParameterError("max_samples", f"expected an integer >= 100, got "
                                               f"{max_samples!r}")
    src = Path(source)
    log = read_log(src, settings.joints, fmt=fmt, topic=topic, csv=csv, torque=model_based,
                   progress=_stage(progress, 0.0, 0.1))
    plan = T.plan(settings.timebase, log.t, log.t, log.q)
    keep = plan.action != T.SKIP
    tk = plan.t[keep]
    qk = np.ascontiguousarray(log.q[keep])
    rk = plan.action[keep] == T.RESET
    if tk.size < 100:
        raise FtcInputError(f"{src}: {tk.size} usable samples for the joints "
                            f"{list(settings.joints)}; tuning needs at least 100")
    fit = TU.tune_kalman(tk, qk, reset=rk, model=model, maneuver_gate=maneuver_gate,
                         max_samples=max_samples, progress=_stage(progress, 0.1, 0.7))
    order = int(settings.params.get("order", 1))
    bound_model = "constant_acceleration" if order == 1 else "constant_jerk"
    if bound_model == model:
        bound_cfg = fit.config
    else:
        bound_cfg = TU.tune_kalman(tk, qk, reset=rk, model=bound_model,
                                   maneuver_gate=fit.maneuver_gate, max_samples=max_samples,
                                   progress=_stage(progress, 0.7, 0.9)).config
    lim = min(tk.size, max_samples)
    bound, peak = TU.derivative_bound(bound_cfg, tk[:lim], qk[:lim], reset=rk[:lim],
                                      order=order, margin=float(margin))
    smoothed = TU.smooth(bound_cfg, tk[:lim], qk[:lim], reset=rk[:lim])[:, order + 1, :]
    cv = TU.constant_velocity_error(tk[:lim], qk[:lim], reset=rk[:lim])
    mb = None
    if model_based:
        ca = fit.config if fit.config.model == "constant_acceleration" else TU.tune_kalman(
            tk, qk, reset=rk, maneuver_gate=fit.maneuver_gate, max_samples=max_samples).config
        states = TU.smooth(ca, tk[:lim], qk[:lim], reset=rk[:lim])
        u, src_t, missing = _model_input(settings, log, plan, keep, states, torque_source,
                                         effort_scale)
        kin, gamma, _ = TU.tune_input_gain(tk[:lim], qk[:lim], u, fit, reset=rk[:lim],
                                           progress=_stage(progress, 0.9, 1.0))
        ub, upeak = TU.residual_bound(states[:, 2, :], u, reset=rk[:lim], margin=float(margin))
        apeak = np.abs(states[:, 2, :]).max(axis=0)
        mb = ModelBasedTuning(kin, ub, upeak, apeak, src_t, missing, u, gamma)
    if progress is not None:
        progress(1.0)
    return TuneOutcome(src, tuple(settings.joints), log, plan, fit, bound, peak, order,
                       float(margin), cv, settings, smoothed, mb)


def _section(doc: Mapping[str, Any]) -> tuple[str, dict[str, Any]]:
    for key in (NODE, f"/{NODE}", f"/**/{NODE}"):
        if key in doc and isinstance(doc[key], Mapping):
            params = doc[key].get("ros__parameters", {})
            return key, dict(params) if isinstance(params, Mapping) else {}
    return NODE, {}


def _drop(params: dict[str, Any], names: tuple[str, ...]) -> None:
    """Remove dotted ``names`` whether written nested or dotted."""
    for name in names:
        params.pop(name, None)
        head, _, tail = name.partition(".")
        if tail and isinstance(params.get(head), dict):
            params[head].pop(tail, None)
            if not params[head]:
                params.pop(head)


def tuned_document(outcome: TuneOutcome, params_doc: Mapping[str, Any], *,
                   observer_type: str = "kalman", model_input: bool = False) -> dict[str, Any]:
    """The params file with the tuned values in its ``velocity_observer`` section.

    Parameters
    ----------
    outcome : TuneOutcome
    params_doc : mapping
        The input params file (its other sections are kept as they are).
    observer_type : {"kalman", "model_free", "finite_time", "sliding_mode"}
        The observer the file runs (the Kalman filter and the model-free bound are always
        written; (27) and (43) need the model-based tuning).
    model_input : bool
        ``kalman`` with the model's acceleration as its input (``kalman.model_input``).

    Returns
    -------
    dict
        A ROS 2 params-file document.
    """
    if observer_type not in TUNED_TYPES:
        raise FtcParameterError("observer_type", f"expected one of {', '.join(TUNED_TYPES)}, "
                                                 f"got {observer_type!r}")
    mb = outcome.model_based
    if (observer_type in ("finite_time", "sliding_mode") or model_input) and mb is None:
        raise FtcParameterError("observer_type", f"{observer_type}"
                                                 f"{' with the model input' if model_input else ''}"
                                                 " needs a model-based tuning (a log with "
                                                 "torques: tune_file(model_based=True))")
    doc = {k: v for k, v in params_doc.items()}
    key, params = _section(doc)
    n = len(outcome.joints)
    use_input = model_input and observer_type == "kalman"
    tuning = mb.kalman if use_input and mb is not None else outcome.kalman
    cfg = tuning.config
    _drop(params, ("kalman.model", "kalman.process_noise", "kalman.measurement_noise",
                   "kalman.maneuver_gate", "kalman.model_input", "accel_bound", "l1", "l2",
                   "l3", "beta1", "beta2", "beta3", "discretization", "torque_source"))
    params["observer_type"] = observer_type
    kal = dict(params.get("kalman", {})) if isinstance(params.get("kalman"), dict) else {}
    kal.update({"model": cfg.model,
                "process_noise": [float(f"{x:.6g}") for x in cfg.arrays["s"]],
                "measurement_noise": [float(f"{x:.6g}") for x in cfg.arrays["r"]],
                "maneuver_gate": float(tuning.maneuver_gate),
                "model_input": bool(use_input)})
    kal.pop("input_gain", None)
    if use_input and mb is not None:
        kal["input_gain"] = [float(f"{x:.4g}") for x in mb.input_gain]
    params["kalman"] = kal
    if mb is not None and (use_input or observer_type in ("finite_time", "sliding_mode")):
        params["torque_source"] = mb.torque_source
    rule = D.gains_for_bound([outcome.bound] * n, n, order=outcome.order)
    params["order"] = outcome.order
    params["accel_bound"] = [float(outcome.bound)] * n
    params["l1"] = [float(x) for x in rule.l1]
    params["l2"] = [float(x) for x in rule.l2]
    params["beta1"] = float(rule.beta1)
    params["beta2"] = float(rule.beta2)
    if outcome.order == 2:
        params["l3"] = [float(x) for x in rule.l3]
        params["beta3"] = float(rule.beta3)
    if observer_type in ("finite_time", "sliding_mode") and mb is not None:
        # Levant's rule on the bound of what the model leaves, |q̈ - U|, per joint; the
        # implicit discretization (unconditionally stable: docs/implicit.md)
        la = np.asarray(mb.bound, dtype=float)
        params["l1"] = [float(f"{x:.6g}") for x in 1.5 * np.sqrt(la)]
        params["discretization"] = "implicit"
        if observer_type == "sliding_mode":
            params["l3"] = [float(f"{x:.6g}") for x in 1.1 * la]
            params["l2"] = [float(f"{x:.6g}") for x in 1.1 * la]
            params["beta1"] = 0.5                 # Levant's super-twisting: (43), β1 = 1/2
            params["beta2"] = params_beta2(params_doc)   # unused by (43)
        else:
            b2 = float(params_beta2(params_doc))
            params["l2"] = [float(f"{x:.6g}") for x in 1.1 * la]
            params["beta2"] = b2
            params["beta1"] = (1.0 + b2) / 2.0
    doc[key] = {"ros__parameters": params}
    return doc


def params_beta2(params_doc: Mapping[str, Any]) -> float:
    """β2 of (27) as the input params file gives it (default the paper's 0.4)."""
    _, params = _section(params_doc)
    b2 = params.get("beta2", 0.4)
    return float(b2) if isinstance(b2, (int, float)) and 0.0 < float(b2) < 1.0 else 0.4


def _header(outcome: TuneOutcome, observer_type: str, model_input: bool = False) -> str:
    fit = outcome.kalman
    tally = T.tally_of(outcome.plan, outcome.log.q)
    mb = outcome.model_based
    lines = [
        f"velocity_observer gains tuned by `ftc tune-observer` on {outcome.source.name}",
        f"({outcome.samples_used} samples, positions only: no measured velocity).",
        f"observer_type: {observer_type}. Method (docs/observer_tuning.md): the Kalman",
        "filter's process and measurement noise per joint maximize the likelihood of its",
        "innovations; its manoeuvre gate is the one whose filter, tuned on the first half,",
        f"predicts the second half best ({fit.maneuver_gate:g} sigma); the model-free",
        f"bound is {outcome.margin:g} x the largest smoothed |"
        + ("acceleration" if outcome.order == 1 else "jerk") + "| over the joints.",
        "One-step prediction RMS [rad] per joint, tuned filter vs constant velocity:",
    ]
    for j, name in enumerate(outcome.joints):
        lines.append(f"  {name}: {fit.joints[j].rms_innovation:.3g} vs "
                     f"{outcome.constant_velocity[j]:.3g}")
    if mb is not None:
        lines += [f"Model-based (torques from {mb.torque_source}; {mb.missing} samples without): "
                  "F^ = U = M0(q)^-1 (tau - h0(q, v)) with the smoothed velocity v. Kalman filter "
                  f"with U as input{' (written)' if model_input else ''}: one-step RMS [rad] "
                  "per joint " + ", ".join(f"{f.rms_innovation:.3g}" for f in mb.kalman.joints)
                  + "; largest |qdd - U| per joint " + ", ".join(f"{x:.3g}" for x in mb.peak)
                  + " against |qdd| " + ", ".join(f"{x:.3g}" for x in mb.accel_peak)
                  + f" rad/s^2; (27)/(43) bound {outcome.margin:g} x |qdd - U|: "
                  + ", ".join(f"{x:g}" for x in mb.bound) + "; the Kalman filter's input gain "
                  "(by likelihood among 0, 0.25, 0.5, 1): "
                  + ", ".join(f"{x:.3g}" for x in mb.input_gain)]
    lines += tally_lines(outcome, tally)
    wrapped = [w for line in lines
               for w in (textwrap.wrap(line, 92, subsequent_indent="    ") or [""])]
    return "".join(f"# {line}\n" for line in wrapped)


def tally_lines(outcome: TuneOutcome, tally: T.Tally | None = None) -> list[str]:
    """The time base's summary over the tuning log (first two lines of the tally)."""
    t = T.tally_of(outcome.plan, outcome.log.q) if tally is None else tally
    return T.format_tally(outcome.joints, t)[:2]


def _relocate_urdf(doc: dict[str, Any], resolved: str, folder: Path) -> None:
    """A relative ``urdf_path`` of the input file, made relative to the output's folder
    (``resolved``: the absolute path the input's resolved to)."""
    if not resolved:
        return
    for section in doc.values():
        params = section.get("ros__parameters") if isinstance(section, dict) else None
        if not isinstance(params, dict):
            continue
        value = params.get("urdf_path")
        if isinstance(value, str) and value and not value.startswith("package://") \
                and not Path(value).is_absolute():
            params["urdf_path"] = os.path.relpath(resolved, folder.resolve())


def write_tuned_params(path: str | Path, outcome: TuneOutcome, params_doc: Mapping[str, Any],
                       *, observer_type: str = "kalman", overwrite: bool = False,
                       model_input: bool = False) -> Path:
    """Write the tuned params file (checked by loading it back), atomically.

    Raises
    ------
    FtcParameterError
        ``path`` exists (and not ``overwrite``), or the written file does not load.
    """
    out = Path(path)
    if out.exists() and not overwrite:
        raise FtcParameterError("output", f"'{out}' exists already: choose another "
                                          "TUNED.yaml or pass --force (nothing was "
                                          "overwritten)")
    doc = tuned_document(outcome, params_doc, observer_type=observer_type,
                         model_input=model_input)
    _relocate_urdf(doc, outcome.settings.params.get("urdf_path", ""), out.parent)
    text = _header(outcome, observer_type, model_input) + yaml.safe_dump(doc, sort_keys=False,
                                                            default_flow_style=None,
                                                            width=100)
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{out.name}.", suffix=".yaml", dir=out.parent)
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        load_observer_settings(tmp)   # the node and ftc observe must take it as written
        os.replace(tmp, out)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return out
