"""Figures of a run, as the paper's Figures 2-7 show them, and comparison overlays.

Every function writes one PNG and returns its path. Matplotlib runs headless (Agg).

Drawing cost does not grow with a run's length: each line is decimated to the pixel columns of
its axes (:func:`envelope`: per column, the samples at its minimum and its maximum, so that a
spike of one sample still shows), and the layout is fixed in inches (:func:`panels`) instead of
measured from every tick label (``tight_layout`` over the 14 axes of a 7-joint figure took
seconds).
"""
from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Any, Callable, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib import ticker  # noqa: E402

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
#: Resolution of every PNG (dots per inch).
DPI = 110
#: Fixed margins of a grid of panels (inches): room for tick labels and a two-line y label on
#: the left of each column, the x label below, the title above.
LEFT, RIGHT, BOTTOM, TOP, GAP_W, GAP_H = 1.05, 0.25, 0.55, 0.5, 1.05, 0.3
#: Decimation bins per pixel column (a whole number: each column is a union of bins, so its
#: minimum and maximum are exact).
BINS_PER_COLUMN = 1
#: Decimate only lines with more samples than this many per pixel column.
DECIMATE_ABOVE = 4


def title_of(scenario: str) -> str:
    """Human title of a scenario label."""
    return TITLES.get(scenario, scenario)


def panels(nrows: int, ncols: int, width: float, row_height: float
           ) -> tuple[plt.Figure, np.ndarray]:
    """A figure of ``nrows x ncols`` panels sharing the time axis, laid out in inches.

    Parameters
    ----------
    nrows, ncols : int
    width : float
        Figure width (in).
    row_height : float
        Height of one row of panels, its gap included (in).

    Returns
    -------
    fig : matplotlib.figure.Figure
    axes : ndarray of Axes, shape (nrows, ncols)
    """
    height = BOTTOM + TOP + row_height * nrows
    fig, axes = plt.subplots(nrows, ncols, figsize=(width, height), squeeze=False,
                             sharex=True)
    panel_w = (width - LEFT - RIGHT - GAP_W * (ncols - 1)) / ncols
    panel_h = row_height - GAP_H
    fig.subplots_adjust(left=LEFT / width, right=1.0 - RIGHT / width,
                        bottom=BOTTOM / height, top=1.0 - TOP / height,
                        wspace=GAP_W / panel_w, hspace=GAP_H / panel_h)
    # a few ticks a panel: matplotlib makes an object (two lines, two labels) per tick, and
    # for the 28 axes of a 7-joint figure that was most of its drawing time
    for ax in axes.ravel():
        ax.xaxis.set_major_locator(ticker.MaxNLocator(6))
        ax.yaxis.set_major_locator(ticker.MaxNLocator(4))
    return fig, axes


def _save(fig: plt.Figure, path: Path) -> Path:
    # zlib level 3: two thirds of the default 6's encoding time (0.06 against 0.09 s for a
    # 1210 x 2200 pixel figure) for 12 % more bytes
    fig.savefig(path, dpi=DPI, pil_kwargs={"compress_level": 3})
    plt.close(fig)
    return path


def envelope(t: np.ndarray, y: np.ndarray, x0: float, x1: float, columns: int) -> np.ndarray:
    """Indices of the samples that draw the same line at ``columns`` pixel columns.

    The span ``[x0, x1]`` is cut into ``BINS_PER_COLUMN * columns`` equal bins; in each, the
    samples at the minimum and at the maximum are kept (in time order), with the first and
    last samples and the first of each run of NaN (where the line breaks). Every pixel
    column then has the extremes it had with all the samples.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Nondecreasing abscissae.
    y : ndarray, shape (N,)
    x0, x1 : float
        The axis limits.
    columns : int
        Pixel columns of the axes.

    Returns
    -------
    ndarray of int, sorted
    """
    n = t.shape[0]
    bins = BINS_PER_COLUMN * max(int(columns), 1)
    if n <= DECIMATE_ABOVE * columns or not x1 > x0:
        return np.arange(n)
    b = np.clip(((t - x0) * (bins / (x1 - x0))).astype(np.int64), -1, bins)
    starts = np.flatnonzero(np.r_[True, b[1:] != b[:-1]])
    seg = np.cumsum(np.r_[False, b[1:] != b[:-1]])
    nan = np.isnan(y)
    lo = np.where(nan, np.inf, y)
    hi = np.where(nan, -np.inf, y)
    keep = np.zeros(n, dtype=bool)
    for vals, ufunc in ((lo, np.minimum), (hi, np.maximum)):
        ext = ufunc.reduceat(vals, starts)
        hit = np.flatnonzero(vals == ext[seg])
        first = hit[np.r_[True, seg[hit][1:] != seg[hit][:-1]]]
        keep[first] = True
    keep[np.flatnonzero(nan & ~np.r_[False, nan[:-1]])] = True
    keep[0] = keep[-1] = True
    return np.flatnonzero(keep)


def _columns(ax: Any) -> int:
    """Pixel columns of an axes at :data:`DPI`."""
    fig = ax.get_figure()
    return max(1, int(round(ax.get_position().width * fig.get_figwidth() * DPI)))


def line(ax: Any, t: np.ndarray, y: np.ndarray, *, log: bool = False,
         xlim: tuple[float, float] | None = None, **kw: Any) -> None:
    """Plot ``y(t)`` decimated to the axes' pixel columns (:func:`envelope`).

    ``log``: ``max(|y|, 1e-12)`` on a logarithmic axis. ``xlim``: the axis limits, set here
    (default: the span of ``t``).
    """
    y = np.maximum(np.abs(y), 1e-12) if log else np.asarray(y)
    x0, x1 = (float(t[0]), float(t[-1])) if xlim is None else xlim
    if x1 > x0:
        ax.set_xlim(x0, x1)
    keep = envelope(t, y, x0, x1, _columns(ax))
    if log:
        ax.semilogy(t[keep], y[keep], **kw)
        # one tick per decade at most, labelled 1e-06: minor ticks (8 a decade over 12
        # decades) and mathtext labels were most of a figure's drawing time
        ax.yaxis.set_major_locator(ticker.LogLocator(numticks=5))
        ax.yaxis.set_major_formatter(ticker.LogFormatter(labelOnlyBase=True))
        ax.yaxis.set_minor_locator(ticker.NullLocator())
    else:
        ax.plot(t[keep], y[keep], **kw)


def _span(runs: Sequence[RunData]) -> tuple[float, float]:
    return (min(float(r.t[0]) for r in runs), max(float(r.t[-1]) for r in runs))


def velocity_figure(run: RunData, path: Path) -> Path:
    """Actual and estimated joint velocities (paper's Figures 2 and 5) and the estimation error."""
    n = len(run.joints)
    fig, axes = panels(n, 2, 11, 2.8)
    for j, name in enumerate(run.joints):
        ax = axes[j, 0]
        line(ax, run.t, run.v[:, j], color="k", lw=1.2, label="actual q̇")
        line(ax, run.t, run.p2[:, j], color="tab:blue", lw=1.0, ls="--", label="estimated p̂2")
        ax.set_ylabel(f"{name} velocity (rad/s)")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
        ax = axes[j, 1]
        line(ax, run.t, run.p2[:, j] - run.v[:, j], log=True, color="tab:blue", lw=0.8)
        ax.set_ylabel(f"{name} |p̂2 - q̇| (rad/s)")
        ax.grid(alpha=0.3, which="both")
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    fig.suptitle(f"Velocity estimation: {title_of(run.scenario)}")
    return _save(fig, path)


def tracking_figure(run: RunData, path: Path) -> Path:
    """Tracking errors e = q - q_d (paper's Figures 3 and 6), linear and logarithmic."""
    n = len(run.joints)
    fig, axes = panels(n, 2, 11, 2.8)
    e = run.q - run.qd
    for j, name in enumerate(run.joints):
        ax = axes[j, 0]
        line(ax, run.t, e[:, j], color="tab:blue", lw=1.0)
        ax.axhline(0.0, color="k", lw=0.5)
        ax.set_ylabel(f"{name} e (rad)")
        ax.grid(alpha=0.3)
        ax = axes[j, 1]
        line(ax, run.t, e[:, j], log=True, color="tab:blue", lw=0.8)
        ax.set_ylabel(f"{name} |e| (rad)")
        ax.grid(alpha=0.3, which="both")
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    fig.suptitle(f"Tracking error: {title_of(run.scenario)}")
    return _save(fig, path)


def torque_figure(run: RunData, path: Path) -> Path:
    """Control torques (paper's Figures 4 and 7)."""
    n = len(run.joints)
    fig, axes = panels(n, 1, 11, 2.6)
    for j, name in enumerate(run.joints):
        ax = axes[j, 0]
        line(ax, run.t, run.tau[:, j], color="tab:green", lw=0.8)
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
    fig, axes = panels(n, 2, 12, 2.8)
    e = run.q - run.qd
    for j, name in enumerate(run.joints):
        ax = axes[j, 0]
        line(ax, run.t, run.qd[:, j], color="tab:blue", lw=1.0, label="reference q_d")
        line(ax, run.t, run.q[:, j], color="k", lw=0.8, ls="--", label="actual q")
        inside = (run.waypoint_t >= run.t[0]) & (run.waypoint_t <= run.t[-1])
        ax.plot(run.waypoint_t[inside], run.waypoints[inside, j], "o", color="tab:red", ms=4,
                label="waypoints")
        ax.set_ylabel(f"{name} (rad)")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
        ax = axes[j, 1]
        line(ax, run.t, e[:, j], color="tab:blue", lw=0.9)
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


#: How many instants the arm strip shows.
STRIP_INSTANTS = 6


def strip_instants(t: np.ndarray, count: int = STRIP_INSTANTS) -> np.ndarray:
    """Sample indices of ``count`` instants evenly spread over a run, first and last
    included (fewer for a shorter run)."""
    n = int(t.shape[0])
    return np.unique(np.round(np.linspace(0, n - 1, min(count, n))).astype(int))


def arm_points(run: RunData
               ) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray, list[tuple[int, int]]]:
    """The arm strip's geometry from the run's URDF: ``(kinematics, instants, actual,
    desired, edges)``; ``actual``/``desired`` of shape (k, links, 3) are the link origins at
    the instants (m), from q and q_d by the forward kinematics of the bags' ``/tf``
    (:mod:`ftc_control.core.dynamics.kinematics`); ``edges`` join parent and child link
    indices.

    Raises
    ------
    FtcError
        If the URDF does not parse or its joints do not match the run's.
    """
    from ftc_control.core.dynamics.kinematics import Kinematics

    kin = Kinematics(run.robot_description, f"the URDF of {run.scenario}")
    sel = kin.selection(run.joints, f"the joints of {run.scenario}")
    idx = strip_instants(run.t)
    links = list(dict.fromkeys([kin.root] + [e.child for e in kin.moving + kin.fixed]))
    actual = kin.link_positions(kin.full(run.q[idx], sel), links)
    desired = kin.link_positions(kin.full(run.qd[idx], sel), links)
    where = {name: i for i, name in enumerate(links)}
    edges = [(where[e.parent], where[e.child]) for e in kin.moving + kin.fixed
             if e.parent in where and e.child in where]
    return kin, idx, actual, desired, edges


def arm_strip_figure(run: RunData, path: Path) -> Path:
    """The arm at a few instants, desired (q_d, dashed) against actual (q, solid), projected
    on the plane in which its links move most (the two-link arm's x-y plane)."""
    _, idx, actual, desired, edges = arm_points(run)
    both = np.concatenate([actual, desired]).reshape(-1, 3)
    spread = both.max(axis=0) - both.min(axis=0)
    ax0, ax1 = sorted(np.argsort(spread)[-2:].tolist())
    names = "xyz"
    lo, hi = both.min(axis=0), both.max(axis=0)
    pad = 0.08 * max(float(np.max(hi - lo)), 1e-3)
    k = len(idx)
    fig, axes = plt.subplots(1, k, figsize=(2.1 * k + 0.4, 2.6), squeeze=False)
    for i, ax in enumerate(axes[0]):
        for pts, style in ((actual[i], dict(color="tab:blue", ls="-", lw=2.2)),
                           (desired[i], dict(color="tab:orange", ls="--", lw=1.6))):
            for a, b in edges:
                ax.plot([pts[a, ax0], pts[b, ax0]], [pts[a, ax1], pts[b, ax1]], **style)
            ax.plot(pts[:, ax0], pts[:, ax1], "o", ms=3, color=style["color"])
        ax.plot([actual[i, 0, ax0]], [actual[i, 0, ax1]], "ks", ms=5)
        ax.set_xlim(lo[ax0] - pad, hi[ax0] + pad)
        ax.set_ylim(lo[ax1] - pad, hi[ax1] + pad)
        ax.set_aspect("equal")
        ax.set_title(f"t = {run.t[idx[i]]:.2f} s", fontsize=9)
        ax.set_xlabel(f"{names[ax0]} (m)", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.xaxis.set_major_locator(ticker.MaxNLocator(3))
        ax.yaxis.set_major_locator(ticker.MaxNLocator(3))
        if i == 0:
            ax.set_ylabel(f"{names[ax1]} (m)", fontsize=8)
        else:
            ax.set_yticklabels([])
        ax.grid(alpha=0.3)
    axes[0, 0].plot([], [], color="tab:blue", lw=2.2, label="actual q")
    axes[0, 0].plot([], [], color="tab:orange", ls="--", lw=1.6, label="desired q_d")
    fig.legend(loc="upper right", fontsize=8, ncol=2, frameon=False)
    fig.suptitle(f"The arm: {title_of(run.scenario)}", x=0.02, ha="left", fontsize=10)
    fig.subplots_adjust(left=0.07, right=0.99, bottom=0.2, top=0.78, wspace=0.08)
    return _save(fig, path)


class Drawing:
    """Figures drawn in forked worker processes while the caller goes on (:func:`draw`)."""

    def __init__(self, jobs: Sequence[tuple[Callable[..., list[Path]], tuple[Any, ...]]],
                 workers: int) -> None:
        self._pool = None
        self._done: list[list[Path]] | None = None
        if workers > 1 and len(jobs) > 1:
            import multiprocessing
            from concurrent.futures import ProcessPoolExecutor

            self._pool = ProcessPoolExecutor(max_workers=min(workers, len(jobs)),
                                             mp_context=multiprocessing.get_context("fork"))
            self._futures = [self._pool.submit(fn, *args) for fn, args in jobs]
        else:
            self._done = [fn(*args) for fn, args in jobs]

    def paths(self) -> list[Path]:
        """Every figure's path, in the order of the jobs (waits for the workers)."""
        if self._done is None:
            try:
                self._done = [f.result() for f in self._futures]
            finally:
                assert self._pool is not None
                self._pool.shutdown(wait=True, cancel_futures=True)
        return [p for paths in self._done for p in paths]


def draw(jobs: Sequence[tuple[Callable[..., list[Path]], tuple[Any, ...]]],
         workers: int | None = None) -> Drawing:
    """Start drawing figures: each job ``(fn, args)`` returns the paths it wrote.

    With more than one core the jobs run in forked processes (a figure is pure Python in
    matplotlib: a thread would only take turns with the caller), so the figures of a report
    take about the time of the longest job while the caller does other work.
    """
    return Drawing(jobs, os.cpu_count() or 1 if workers is None else workers)


def run_figures(run: RunData, outdir: Path) -> list[Path]:
    """The figures of one run, named ``<scenario>_<what>.png`` (``_waypoints`` for a run
    that followed trajectory commands, ``_arm`` the arm strip when the run has a URDF)."""
    outdir.mkdir(parents=True, exist_ok=True)
    s = run.scenario
    out = [velocity_figure(run, outdir / f"{s}_velocity.png"),
           tracking_figure(run, outdir / f"{s}_tracking_error.png"),
           torque_figure(run, outdir / f"{s}_torque.png")]
    if run.waypoint_t.size:
        out.append(waypoint_figure(run, outdir / f"{s}_waypoints.png"))
    if run.robot_description:
        from ftc_control.errors import FtcError
        try:
            out.append(arm_strip_figure(run, outdir / f"{s}_arm.png"))
        except FtcError as exc:   # a URDF of other joints: the other figures still come
            print(f"report: no arm strip for {s}: {exc}", file=sys.stderr)
    return out


def comparison_figures(runs: Sequence[RunData], outdir: Path) -> list[Path]:
    """Tracking errors, velocity errors and torques of several scenarios overlaid."""
    outdir.mkdir(parents=True, exist_ok=True)
    joints = runs[0].joints
    n = len(joints)
    paths = []
    span = _span(runs)
    fig, axes = panels(n, 2, 12, 3.0)
    for run in runs:
        c = COLORS.get(run.scenario)
        e = run.q - run.qd
        for j, name in enumerate(joints):
            line(axes[j, 0], run.t, e[:, j], xlim=span, lw=0.9, color=c, label=run.scenario)
            line(axes[j, 1], run.t, e[:, j], log=True, xlim=span, lw=0.7, color=c,
                 label=run.scenario)
            axes[j, 0].set_ylabel(f"{name} e (rad)")
            axes[j, 1].set_ylabel(f"{name} |e| (rad)")
    for ax in axes.ravel():
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8, loc="upper right")
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    fig.suptitle("Tracking error, scenarios compared")
    paths.append(_save(fig, outdir / "compare_tracking_error.png"))

    fig, axes = panels(n, 1, 12, 2.8)
    for run in runs:
        c = COLORS.get(run.scenario)
        for j, name in enumerate(joints):
            line(axes[j, 0], run.t, run.tau[:, j], xlim=span, lw=0.7, color=c,
                 label=run.scenario)
            axes[j, 0].set_ylabel(f"{name} τ (N·m)")
    for ax in axes.ravel():
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper right")
    axes[-1, 0].set_xlabel("time (s)")
    fig.suptitle("Control torque, scenarios compared")
    paths.append(_save(fig, outdir / "compare_torque.png"))

    fig, axes = panels(n, 1, 12, 2.8)
    for run in runs:
        c = COLORS.get(run.scenario)
        for j, name in enumerate(joints):
            line(axes[j, 0], run.t, run.p2[:, j] - run.v[:, j], log=True, xlim=span, lw=0.7,
                 color=c, label=run.scenario)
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
    fig, axes = panels(len(pairs) * n, 2, 12, 2.5)
    span = _span([run for _, runs in pairs for run in runs.values()])
    for p, (title, runs) in enumerate(pairs):
        for j, name in enumerate(joints):
            row = p * n + j
            for label, run in runs.items():
                c, ls = styles.get(label, ("k", "-"))
                line(axes[row, 0], run.t, run.q[:, j] - run.qd[:, j], log=True, xlim=span,
                     color=c, ls=ls, lw=0.7, label=label)
                line(axes[row, 1], run.t, run.tau[:, j], xlim=span, color=c, ls=ls, lw=0.6,
                     label=label)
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
