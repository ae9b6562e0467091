"""The signals a report needs, from an offline simulation or from a bag."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ftc_control.core.simulation.metrics import (DEFAULT_SETTLING_TOL, DEFAULT_TRANSIENT,
                                                 compute_metrics)
from ftc_control.core.simulation.closed_loop import SimResult


@dataclass(eq=False)
class RunData:
    """Signals of one run at the measurement stamps; arrays have one row per sample.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Sample times (s), from the measurement stamps.
    q, v : ndarray, shape (N, n)
        True position (rad) and velocity (rad/s) (``/plant/ground_truth``).
    qd, vd : ndarray, shape (N, n)
        Reference (``/ftc_controller/reference``).
    p2 : ndarray, shape (N, n)
        Estimated velocity (``/velocity_observer/joint_states``), NaN where missing.
    tau : ndarray, shape (N, n)
        Applied torque (``/plant/ground_truth`` effort).
    joints : list of str
    scenario : str
    source : str
        Where the data came from ("ftc sim", a bag path ...).
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    qd: np.ndarray
    vd: np.ndarray
    p2: np.ndarray
    tau: np.ndarray
    joints: list[str]
    scenario: str
    source: str = ""

    @classmethod
    def from_sim(cls, r: SimResult) -> RunData:
        """From an offline simulation."""
        return cls(r.t, r.q, r.v, r.qd, r.vd, r.p2, r.tau, list(r.joints), r.scenario, "ftc sim")

    @property
    def estimated(self) -> np.ndarray:
        """Boolean mask, shape (N,): the samples that have a (finite) velocity estimate."""
        return np.all(np.isfinite(self.p2), axis=1)

    def metrics(self, *, transient: float = DEFAULT_TRANSIENT,
                settling_tol: float = DEFAULT_SETTLING_TOL) -> dict[str, Any]:
        """:func:`ftc_control.core.simulation.metrics.compute_metrics` of this run."""
        ok = self.estimated
        m = compute_metrics(self.t, self.q, self.qd, self.tau, self.joints,
                            v=self.v[ok] if ok.all() else None,
                            v_hat=self.p2[ok] if ok.all() else None,
                            transient=transient, settling_tol=settling_tol)
        if not ok.all():
            m["velocity_estimate_samples"] = int(ok.sum())
        if not ok.all() and ok.sum() >= 2:
            sub = compute_metrics(self.t[ok], self.q[ok], self.qd[ok], self.tau[ok], self.joints,
                                  v=self.v[ok], v_hat=self.p2[ok], transient=transient,
                                  settling_tol=settling_tol)
            for j in self.joints:
                m["joints"][j]["rms_velocity_error_rad_s"] = \
                    sub["joints"][j]["rms_velocity_error_rad_s"]
        m["scenario"] = self.scenario
        m["source"] = self.source
        m["duration_s"] = float(self.t[-1] - self.t[0])
        if self.t.shape[0] > 1:
            m["rate_hz"] = float(1.0 / np.median(np.diff(self.t)))
        return m
