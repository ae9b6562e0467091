"""The signals a report needs, from an offline simulation or from a bag."""
from __future__ import annotations

from dataclasses import dataclass, field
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
    waypoint_t : ndarray, shape (K,)
        When the points of the trajectories followed were due (s); empty for a sine.
    waypoints : ndarray, shape (K, n)
        Their positions (rad), NaN for joints a command did not name.
    robot_description : str
        The robot's URDF text (the scenario's, or the bag's ``/robot_description``); ""
        when unknown (then the report draws no arm).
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
    waypoint_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    waypoints: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    robot_description: str = ""

    @classmethod
    def from_sim(cls, r: SimResult) -> RunData:
        """From an offline simulation."""
        return cls(r.t, r.q, r.v, r.qd, r.vd, r.p2, r.tau, list(r.joints), r.scenario, "ftc sim",
                   waypoint_t=r.waypoint_ns * 1e-9, waypoints=r.waypoints)

    def waypoint_rows(self) -> list[dict[str, Any]]:
        """Per waypoint inside the run: its time, and at the sample nearest to it the
        tracking error ``q - q_d`` and the reference's distance from it ``q_d - waypoint``
        (0 where the reference passes it; NaN for joints it does not name)."""
        rows: list[dict[str, Any]] = []
        if self.waypoint_t.size == 0 or self.t.size == 0:
            return rows
        for tw, pw in zip(self.waypoint_t, self.waypoints):
            if tw < self.t[0] - 1e-9 or tw > self.t[-1] + 1e-9:
                continue
            k = int(np.argmin(np.abs(self.t - tw)))
            err = self.q[k] - self.qd[k]
            off = self.qd[k] - pw
            rows.append({"t_s": float(tw), "sample_t_s": float(self.t[k]),
                         "tracking_error_rad": {j: float(err[i])
                                                for i, j in enumerate(self.joints)},
                         "reference_minus_waypoint_rad": {
                             j: (float(off[i]) if np.isfinite(off[i]) else None)
                             for i, j in enumerate(self.joints)}})
        return rows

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
        rows = self.waypoint_rows()
        if rows:
            first = rows[0]["t_s"]
            after = self.t >= first - 1e-9
            e = (self.q - self.qd)[after]
            m["waypoints"] = {
                "window_after_first_waypoint": [first, float(self.t[-1])],
                "joints": {j: {"rms_tracking_error_after_first_waypoint_rad":
                               float(np.sqrt(np.mean(e[:, i] ** 2))),
                               "max_tracking_error_after_first_waypoint_rad":
                               float(np.max(np.abs(e[:, i])))}
                           for i, j in enumerate(self.joints)},
                "points": rows}
        m["scenario"] = self.scenario
        m["source"] = self.source
        m["duration_s"] = float(self.t[-1] - self.t[0])
        if self.t.shape[0] > 1:
            m["rate_hz"] = float(1.0 / np.median(np.diff(self.t)))
        return m
