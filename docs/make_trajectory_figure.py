"""Draw docs/trajectory_interpolation.png (docs/trajectories.md).

Left: positions-only waypoints, as this package interpolates them (a C² spline) and as
joint_trajectory_controller does (linear: the velocity jumps at every point). Right: a command
replacing the current one mid-motion, and an empty command stopping it: position, velocity and
acceleration stay continuous.

    python docs/make_trajectory_figure.py
"""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ftc_control.core.control.trajectory import (TrajectoryCommand, TrajectoryConfig,  # noqa: E402
                                                 TrajectoryPoint, accept, hold_trajectory,
                                                 sample)

MS = 1_000_000


def pt(p: float, t: float) -> TrajectoryPoint:
    e = np.zeros(0)
    return TrajectoryPoint(np.array([p]), e, e, e, int(round(t * 1e9)))


def states(traj, t):
    out = [sample(traj, int(round(x * 1e9))) for x in t]
    return [np.array([o[k][0] for o in out]) for k in range(3)]


def main() -> None:
    cfg = TrajectoryConfig.unlimited(["j"], stop_deceleration=4.0)
    hold = hold_trajectory(("j",), np.zeros(1), 0)
    tw = np.array([0.6, 1.3, 1.8, 2.6, 3.2])
    pw = np.array([0.5, 0.2, 0.6, -0.3, 0.0])
    traj = accept(hold, TrajectoryCommand(("j",), tuple(pt(p, t) for p, t in zip(pw, tw))), 0,
                  cfg)
    t = np.linspace(0.0, 3.6, 3601)
    q, v, a = states(traj, t)
    lin_t = np.concatenate([[0.0], tw, [3.6]])
    lin_p = np.concatenate([[0.0], pw, [pw[-1]]])
    lq = np.interp(t, lin_t, lin_p)
    lv = np.gradient(lq, t)

    first = accept(hold, TrajectoryCommand(("j",), (pt(0.8, 1.0), pt(-0.4, 2.0))), 0, cfg)
    now = 1.3
    second = accept(first, TrajectoryCommand(("j",), (pt(0.9, 0.8),)), int(now * 1e9), cfg)
    stop_at = 1.7
    stopped = accept(second, TrajectoryCommand((), ()), int(stop_at * 1e9), cfg)
    t2 = np.linspace(0.0, 3.0, 3001)
    q1, v1, a1 = states(first, t2)
    # what the controller follows: the first command, the second from 1.3 s, the stop from 1.7
    mid, end = states(second, t2), states(stopped, t2)
    q2, v2, a2 = (np.where(t2 < now, x, np.where(t2 < stop_at, y, z))
                  for x, y, z in zip((q1, v1, a1), mid, end))

    fig, axes = plt.subplots(3, 2, figsize=(12, 7.5), sharex="col")
    axes[0, 0].plot(t, q, color="tab:blue", label="this package: C² spline")
    axes[0, 0].plot(t, lq, color="tab:gray", ls="--", lw=0.9, label="linear (JTC, positions only)")
    axes[0, 0].plot(tw, pw, "o", color="tab:red", ms=4, label="waypoints")
    axes[1, 0].plot(t, v, color="tab:blue")
    axes[1, 0].plot(t, lv, color="tab:gray", ls="--", lw=0.9)
    axes[2, 0].plot(t, a, color="tab:blue")
    axes[0, 0].set_title("positions-only waypoints")
    axes[0, 0].legend(fontsize=8, loc="lower left")
    axes[0, 1].plot(t2, q1, color="tab:gray", ls="--", lw=0.9, label="first command alone")
    axes[0, 1].plot(t2, q2, color="tab:blue", label="replaced at 1.3 s, stopped at 1.7 s")
    axes[1, 1].plot(t2, v1, color="tab:gray", ls="--", lw=0.9)
    axes[1, 1].plot(t2, v2, color="tab:blue")
    axes[2, 1].plot(t2, a1, color="tab:gray", ls="--", lw=0.9)
    axes[2, 1].plot(t2, a2, color="tab:blue")
    for ax in axes[:, 1]:
        ax.axvline(now, color="tab:green", lw=0.7, ls=":")
        ax.axvline(stop_at, color="tab:red", lw=0.7, ls=":")
    axes[0, 1].set_title("replacement mid-motion, then an empty command")
    axes[0, 1].legend(fontsize=8, loc="lower left")
    for row, label in enumerate(("q_d (rad)", "q̇_d (rad/s)", "q̈_d (rad/s²)")):
        axes[row, 0].set_ylabel(label)
        for ax in axes[row]:
            ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    fig.tight_layout()
    out = Path(__file__).resolve().parent / "trajectory_interpolation.png"
    fig.savefig(out, dpi=100)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
