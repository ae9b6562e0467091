"""Offline observation end to end: a log file in, a bag of estimates out.

:func:`observe_file` is what ``ftc observe`` does, without the command line:
read (:func:`~ftc_control.offline_observation.read.read_log`), estimate
(:func:`~ftc_control.offline_observation.estimate.observe`), write
(:func:`~ftc_control.offline_observation.bag_output.write_estimates`), and say
what the user should know (:class:`Outcome`). Nothing is ever overwritten: an
existing output is an error, and a run that fails while writing removes the
partial bag.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from ftc_control.core.observers import timebase as T
from ftc_control.errors import FtcBagError, FtcInputError
from ftc_control.offline_observation.bag_input import TORQUE_TOPIC
from ftc_control.offline_observation.bag_output import write_estimates
from ftc_control.offline_observation.csv_input import CsvColumns
from ftc_control.offline_observation.estimate import (Estimates, ObserverSettings, observe,
                                                      plan_summary)
from ftc_control.offline_observation.log import JointLog
from ftc_control.offline_observation.read import is_bag, read_log

__all__ = ["Outcome", "observe_file"]


@dataclass(frozen=True, eq=False)
class Outcome:
    """What :func:`observe_file` did.

    Attributes
    ----------
    source, output : Path
    is_bag : bool
        The input was read as a bag (else CSV).
    log : JointLog
        The input (N samples).
    estimates : Estimates
        M estimates and the time base's plan.
    copies : int
        Messages written on ``/joint_states``.
    elapsed_s : float
        Wall time of the whole run [s].
    warnings : list of str
        What the user should know (zero stamps, F̂ = 0, time-base events).
    """

    source: Path
    output: Path
    is_bag: bool
    log: JointLog
    estimates: Estimates
    copies: int
    elapsed_s: float
    warnings: list[str] = field(default_factory=list)

    @property
    def samples_in(self) -> int:
        """N, the input samples."""
        return int(self.log.t.size)

    @property
    def estimates_out(self) -> int:
        """M, the estimates written."""
        return int(self.estimates.samples.size)

    @property
    def skipped(self) -> int:
        """Input samples the time base skipped."""
        return int(np.sum(self.estimates.plan.action == T.SKIP))

    @property
    def resets(self) -> int:
        """Estimator resets after the first sample (backward jumps, long gaps)."""
        plan = self.estimates.plan
        return int(np.sum((plan.action == T.RESET) & (plan.reason != T.R_FIRST)))

    @property
    def tally(self) -> T.Tally:
        """What the time base skipped, repaired and reset, per joint."""
        return self.estimates.tally(self.log.q)

    @property
    def span_s(self) -> float:
        """Time the input spans [s]."""
        t = self.log.t
        return float(np.nanmax(t) - np.nanmin(t)) if t.size > 1 else 0.0


def _stage(progress: Callable[[float], None] | None, lo: float, hi: float
           ) -> Callable[[float], None] | None:
    if progress is None:
        return None
    return lambda f: progress(lo + (hi - lo) * min(max(f, 0.0), 1.0))


def observe_file(source: str | Path, output: str | Path, settings: ObserverSettings, *,
                 fmt: str = "auto", topic: str = "/joint_states",
                 csv: CsvColumns | None = None, compression: str | None = None,
                 copy: bool = True,
                 progress: Callable[[float], None] | None = None,
                 effort_scale: np.ndarray | None = None) -> Outcome:
    """Run the observer of ``settings`` over a bag or CSV log into a new bag.

    Parameters
    ----------
    source : str or Path
        A bag (directory, ``.mcap``, ``.db3``) or a CSV log.
    output : str or Path
        Bag directory to create; it must not exist.
    settings : ObserverSettings
        From :func:`~ftc_control.offline_observation.estimate.load_observer_settings`.
    fmt : {'auto', 'bag', 'csv'}
        Input kind (see :func:`~ftc_control.offline_observation.read.is_bag`).
    topic : str
        JointState topic of a bag input.
    csv : CsvColumns, optional
        Column layout of a CSV input.
    compression : {None, 'zstd'}
        Chunk compression of the output.
    copy : bool
        Also copy the input's positions to ``/joint_states`` of the output.
    effort_scale : numpy.ndarray, shape (n,), optional
        Factor from the log's efforts to joint torque (N·m), e.g. drive gains for currents.
    progress : callable, optional
        Called with the fraction done, in [0, 1].

    Returns
    -------
    Outcome

    Raises
    ------
    FtcBagError
        Existing output, unreadable bag, missing topic.
    FtcInputError, FtcParameterError
        Missing input, bad CSV layout, missing joints, a diverging observer.
    """
    src = Path(source)
    out = Path(output)
    if out.exists():
        raise FtcBagError(f"output bag '{out}' exists already: choose another OUTPUT_BAG "
                          "(nothing was overwritten)")
    if not src.exists():
        raise FtcInputError(f"input '{src}': no such file or directory")
    t0 = time.perf_counter()
    bag = is_bag(src, fmt)
    effort_source = settings.model_based and settings.params.get("torque_source") == "effort"
    log = read_log(src, settings.joints, fmt="bag" if bag else "csv", topic=topic,
                   torque=settings.model_based and not effort_source, csv=csv,
                   progress=_stage(progress, 0.0, 0.4))
    warn = []
    if log.zero_stamps:
        warn.append(f"{log.zero_stamps} of {log.t.size} samples have a zero header.stamp: "
                    "their log time was used")  # bags: all of them (see read_bag)
    if effort_source:
        missing = (log.q.shape[0] if log.effort is None
                   else int(np.sum(~np.isfinite(log.effort).all(axis=1))))
        if missing:
            warn.append(f"{missing} of {log.q.shape[0]} samples have no finite effort for "
                        f"{list(settings.joints)}: the last one was held (torque_source "
                        "effort; none before the first: F̂ = 0)")
    elif settings.model_based and log.tau is None:
        warn.append(f"no {TORQUE_TOPIC} in the input: F̂ = 0 in the {settings.observer_type} "
                    "observer (its model term needs the torque command)")
    effort = log.effort
    if effort is not None and effort_scale is not None:
        effort = effort * np.asarray(effort_scale, dtype=float)
    est = observe(settings, log.t, log.q, effort=effort, tau_t=log.tau_t, tau=log.tau,
                  progress=_stage(progress, 0.4, 0.5))
    copies, _ = write_estimates(out, settings.joints, log, est.samples, est.p1, est.p2,
                                compression=compression, copy=copy, progress=_stage(progress, 0.5, 1.0))
    warn.extend(plan_summary(est.plan))
    return Outcome(src, out, bag, log, est, copies, time.perf_counter() - t0, warn)
