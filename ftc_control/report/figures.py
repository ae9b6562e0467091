"""Figures of a run, as the paper's Figures 2-7 show them, and comparison overlays.

Every function writes one PNG and returns its path. Matplotlib runs headless (Agg).
"""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ftc_control.report.data import RunData  # noqa: E402

TITLES = {
    "ftc_state": "FTC (17), measured velocity, exact model",
    "oftc1": "OFTC1: controller (22) + observer (27)",
    "oftc2": "OFTC2: controller (42) + sliding-mode observer (43)",
    "fidc": "FIDC (50), measured velocity",
    "oftc1_implicit": "OFTC1, implicit: controller (22) + observer (27), tuned gains",
    "oftc2_implicit": "OFTC2, implicit: controller (42) + observer (43), tuned gains",
    "panda_trajectory": "Panda following JointTrajectory waypoints",
}
COLORS = {"ftc_state": "tab:gray", "oftc1": "tab:blue", "oftc2": "tab:orange",
          "fidc": "tab:red", "oftc1_implicit": "tab:cyan", "oftc2_implicit": "tab:olive"}


def title_of(scenario: str) -> str:
    """Human title of a scenario label."""
    return TITLES.get(scenario, scenario)


def _save(fig: plt.Figure, path: Path) -> Path:
    # keep 0.45 inch at the top for the title, whatever the figure's height (7 joints: 20 in)
    fig.tight_layout(rect=(0.0, 0.0, 1.0, 1.0 - 0.45 / fig.get_figheight()))
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _logabs(ax: plt.Axes, t: np.ndarray, y: np.ndarray, **kw: object) -> None:
    ax.semilogy(t, np.maximum(np.abs(y), 1e-12), **kw)


def velocity_figure(run: RunData, path: Path) -> Path:
    """Actual and estimated joint velocities (paper's Figures 2 and 5) and the estimation error."""
    n = len(run.joints)
    fig, axes = plt.subplots(n, 2, figsize=(11, 2.8 * n), squeeze=False, sharex=True)
    for j, name in enumerate(run.joints):
        ax = axes[j, 0]
        ax.plot(run.t, run.v[:, j], color="k", lw=1.2, label="actual q̇")
        ax.plot(run.t, run.p2[:, j], color="tab:blue", lw=1.0, ls="--", label="estimated p̂2")
        ax.set_ylabel(f"{name} velocity (rad/s)")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
        ax = axes[j, 1]
        _logabs(ax, run.t, run.p2[:, j] - run.v[:, j], color="tab:blue", lw=0.8)
        ax.set_ylabel(f"{name} |p̂2 - q̇| (rad/s)")
        ax.grid(alpha=0.3, which="both")
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    fig.suptitle(f"Velocity estimation: {title_of(run.scenario)}")
    return _save(fig, path)


def tracking_figure(run: RunData, path: Path) -> Path:
    """Tracking errors e = q - q_d (paper's Figures 3 and 6), linear and logarithmic."""
    n = len(run.joints)
    fig, axes = plt.subplots(n, 2, figsize=(11, 2.8 * n), squeeze=False, sharex=True)
    e = run.q - run.qd
    for j, name in enumerate(run.joints):
        ax = axes[j, 0]
        ax.plot(run.t, e[:, j], color="tab:blue", lw=1.0)
        ax.axhline(0.0, color="k", lw=0.5)
        ax.set_ylabel(f"{name} e (rad)")
        ax.grid(alpha=0.3)
        ax = axes[j, 1]
        _logabs(ax, run.t, e[:, j], color="tab:blue", lw=0.8)
        ax.set_ylabel(f"{name} |e| (rad)")
        ax.grid(alpha=0.3, which="both")
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    fig.suptitle(f"Tracking error: {title_of(run.scenario)}")
    return _save(fig, path)


def torque_figure(run: RunData, path: Path) -> Path:
    """Control torques (paper's Figures 4 and 7)."""
    n = len(run.joints)
    fig, axes = plt.subplots(n, 1, figsize=(11, 2.6 * n), squeeze=False, sharex=True)
    for j, name in enumerate(run.joints):
        ax = axes[j, 0]
        ax.plot(run.t, run.tau[:, j], color="tab:green", lw=0.8)
        ax.set_ylabel(f"{name} τ (N·m)")
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("time (s)")
    fig.suptitle(f"Control torque: {title_of(run.scenario)}")
    return _save(fig, path)


def waypoint_figure(run: RunData, path: Path) -> Path:
    """A trajectory run per joint: q_d and q with the waypoints (left), the tracking error
    with the waypoint times marked and its value there (right)."""
    n = len(run.joints)
    rows = run.waypoint_rows()
    tw = np.array([r["t_s"] for r in rows])
    fig, axes = plt.subplots(n, 2, figsize=(12, 2.8 * n), squeeze=False, sharex=True)
    e = run.q - run.qd
    for j, name in enumerate(run.joints):
        ax = axes[j, 0]
        ax.plot(run.t, run.qd[:, j], color="tab:blue", lw=1.0, label="reference q_d")
        ax.plot(run.t, run.q[:, j], color="k", lw=0.8, ls="--", label="actual q")
        inside = (run.waypoint_t >= run.t[0]) & (run.waypoint_t <= run.t[-1])
        ax.plot(run.waypoint_t[inside], run.waypoints[inside, j], "o", color="tab:red", ms=4,
                label="waypoints")
        ax.set_ylabel(f"{name} (rad)")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
        ax = axes[j, 1]
        ax.plot(run.t, e[:, j], color="tab:blue", lw=0.9)
        for t in tw:
            ax.axvline(t, color="tab:red", lw=0.5, ls=":")
        if rows:
            ax.plot(tw, [r["tracking_error_rad"][name] for r in rows], "o", color="tab:red",
                    ms=4, label="e at the waypoints")
            ax.legend(loc="upper right", fontsize=8)
        ax.axhline(0.0, color="k", lw=0.5)
        ax.set_ylabel(f"{name} e = q - q_d (rad)")
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    fig.suptitle(f"Trajectory and tracking error at the waypoints: {title_of(run.scenario)}")
    return _save(fig, path)


def run_figures(run: RunData, outdir: Path) -> list[Path]:
    """The figures of one run, named ``<scenario>_<what>.png`` (``_waypoints`` for a run
    that followed trajectory commands)."""
    outdir.mkdir(parents=True, exist_ok=True)
    s = run.scenario
    out = [velocity_figure(run, outdir / f"{s}_velocity.png"),
           tracking_figure(run, outdir / f"{s}_tracking_error.png"),
           torque_figure(run, outdir / f"{s}_torque.png")]
    if run.waypoint_t.size:
        out.append(waypoint_figure(run, outdir / f"{s}_waypoints.png"))
    return out


def comparison_figures(runs: Sequence[RunData], outdir: Path) -> list[Path]:
    """Tracking errors, velocity errors and torques of several scenarios overlaid."""
    outdir.mkdir(parents=True, exist_ok=True)
    joints = runs[0].joints
    n = len(joints)
    paths = []
    fig, axes = plt.subplots(n, 2, figsize=(12, 3.0 * n), squeeze=False, sharex=True)
    for run in runs:
        c = COLORS.get(run.scenario)
        e = run.q - run.qd
        for j, name in enumerate(joints):
            axes[j, 0].plot(run.t, e[:, j], lw=0.9, color=c, label=run.scenario)
            _logabs(axes[j, 1], run.t, e[:, j], lw=0.7, color=c, label=run.scenario)
            axes[j, 0].set_ylabel(f"{name} e (rad)")
            axes[j, 1].set_ylabel(f"{name} |e| (rad)")
    for ax in axes.ravel():
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8, loc="upper right")
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    fig.suptitle("Tracking error, scenarios compared")
    paths.append(_save(fig, outdir / "compare_tracking_error.png"))

    fig, axes = plt.subplots(n, 1, figsize=(12, 2.8 * n), squeeze=False, sharex=True)
    for run in runs:
        c = COLORS.get(run.scenario)
        for j, name in enumerate(joints):
            axes[j, 0].plot(run.t, run.tau[:, j], lw=0.7, color=c, label=run.scenario)
            axes[j, 0].set_ylabel(f"{name} τ (N·m)")
    for ax in axes.ravel():
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper right")
    axes[-1, 0].set_xlabel("time (s)")
    fig.suptitle("Control torque, scenarios compared")
    paths.append(_save(fig, outdir / "compare_torque.png"))

    fig, axes = plt.subplots(n, 1, figsize=(12, 2.8 * n), squeeze=False, sharex=True)
    for run in runs:
        c = COLORS.get(run.scenario)
        for j, name in enumerate(joints):
            _logabs(axes[j, 0], run.t, run.p2[:, j] - run.v[:, j], lw=0.7, color=c,
                    label=run.scenario)
            axes[j, 0].set_ylabel(f"{name} |p̂2 - q̇| (rad/s)")
    for ax in axes.ravel():
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8, loc="upper right")
    axes[-1, 0].set_xlabel("time (s)")
    fig.suptitle("Velocity estimation error, scenarios compared")
    paths.append(_save(fig, outdir / "compare_velocity_error.png"))
    return paths


def implicit_figure(pairs: Sequence[tuple[str, dict[str, RunData]]], path: Path) -> Path:
    """|e| and τ of explicit and implicit versions, without and with one period of delay.

    Parameters
    ----------
    pairs : sequence of (title, {label: RunData})
        One row of panels per pair; labels such as ``"explicit"``, ``"implicit, delay 1"``.
    path : Path
    """
    joints = next(iter(pairs[0][1].values())).joints
    n = len(joints)
    styles = {"explicit": ("tab:red", "-"), "explicit, delay 1": ("tab:red", ":"),
              "implicit": ("tab:blue", "-"), "implicit, delay 1": ("tab:blue", ":")}
    fig, axes = plt.subplots(len(pairs) * n, 2, figsize=(12, 2.5 * n * len(pairs)),
                             squeeze=False, sharex=True)
    for p, (title, runs) in enumerate(pairs):
        for j, name in enumerate(joints):
            row = p * n + j
            for label, run in runs.items():
                c, ls = styles.get(label, ("k", "-"))
                _logabs(axes[row, 0], run.t, run.q[:, j] - run.qd[:, j], color=c, ls=ls, lw=0.7,
                        label=label)
                axes[row, 1].plot(run.t, run.tau[:, j], color=c, ls=ls, lw=0.6, label=label)
            axes[row, 0].set_ylabel(f"{title}\n{name} |e| (rad)", fontsize=8)
            axes[row, 1].set_ylabel(f"{name} τ (N·m)", fontsize=8)
    for ax in axes.ravel():
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7, loc="upper right")
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    fig.suptitle("Explicit versus implicit discretization at the control rate, without and "
                 "with one period of delay (offline)")
    return _save(fig, path)
