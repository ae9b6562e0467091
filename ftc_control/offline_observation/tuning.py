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

    @property
    def samples_used(self) -> int:
        """Accepted samples the tuning saw."""
        return int(np.sum(self.plan.action != T.SKIP))


def _stage(progress: Callable[[float], None] | None, lo: float, hi: float
           ) -> Callable[[float], None] | None:
    if progress is None:
        return None
    return lambda f: progress(lo + (hi - lo) * min(max(f, 0.0), 1.0))


def tune_file(source: str | Path, settings: ObserverSettings, *, fmt: str = "auto",
              topic: str = "/joint_states", csv: Any = None,
              model: str = "constant_acceleration", maneuver_gate: float | None = None,
              margin: float = 3.0, max_samples: int = 50_000,
              progress: Callable[[float], None] | None = None) -> TuneOutcome:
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
    log = read_log(src, settings.joints, fmt=fmt, topic=topic, csv=csv,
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
    if progress is not None:
        progress(1.0)
    return TuneOutcome(src, tuple(settings.joints), log, plan, fit, bound, peak, order,
                       float(margin), cv, settings, smoothed)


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
                   observer_type: str = "kalman") -> dict[str, Any]:
    """The params file with the tuned values in its ``velocity_observer`` section.

    Parameters
    ----------
    outcome : TuneOutcome
    params_doc : mapping
        The input params file (its other sections are kept as they are).
    observer_type : {"kalman", "model_free"}
        The observer the file runs (both are tuned and written).

    Returns
    -------
    dict
        A ROS 2 params-file document.
    """
    if observer_type not in ("kalman", "model_free"):
        raise FtcParameterError("observer_type", f"expected 'kalman' or 'model_free', got "
                                                 f"{observer_type!r}")
    doc = {k: v for k, v in params_doc.items()}
    key, params = _section(doc)
    n = len(outcome.joints)
    cfg = outcome.kalman.config
    _drop(params, ("kalman.model", "kalman.process_noise", "kalman.measurement_noise",
                   "kalman.maneuver_gate", "accel_bound", "l1", "l2", "l3", "beta1", "beta2",
                   "beta3"))
    params["observer_type"] = observer_type
    kal = dict(params.get("kalman", {})) if isinstance(params.get("kalman"), dict) else {}
    kal.update({"model": cfg.model,
                "process_noise": [float(f"{x:.6g}") for x in cfg.arrays["s"]],
                "measurement_noise": [float(f"{x:.6g}") for x in cfg.arrays["r"]],
                "maneuver_gate": float(outcome.kalman.maneuver_gate)})
    params["kalman"] = kal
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
    doc[key] = {"ros__parameters": params}
    return doc


def _header(outcome: TuneOutcome, observer_type: str) -> str:
    fit = outcome.kalman
    tally = T.tally_of(outcome.plan, outcome.log.q)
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
    lines += tally_lines(outcome, tally)
    wrapped = [w for line in lines
               for w in (textwrap.wrap(line, 92, subsequent_indent="    ") or [""])]
    return "".join(f"# {line}\n" for line in wrapped)


def tally_lines(outcome: TuneOutcome, tally: T.Tally | None = None) -> list[str]:
    """The time base's summary over the tuning log (first two lines of the tally)."""
    t = T.tally_of(outcome.plan, outcome.log.q) if tally is None else tally
    return T.format_tally(outcome.joints, t)[:2]


def write_tuned_params(path: str | Path, outcome: TuneOutcome, params_doc: Mapping[str, Any],
                       *, observer_type: str = "kalman", overwrite: bool = False) -> Path:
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
    doc = tuned_document(outcome, params_doc, observer_type=observer_type)
    text = _header(outcome, observer_type) + yaml.safe_dump(doc, sort_keys=False,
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
