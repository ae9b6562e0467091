"""``ftc sweep``'s figures and summary: heatmaps over two grid axes, the best point.

Each heatmap cell is one pair of values of the two axes; its runs are every run with those
values (the plants of the point, and the values of any further axis). Per run the figure
takes the worst joint; per cell the worst case (the largest over its runs) and the median.
A cell with failed runs is hatched and says how many.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

import numpy as np

from ftc_control.core.tuning.sweep import METRICS, Constraint, Study, cell
from ftc_control.errors import FtcParameterError

#: (metric, what the figure calls it, file name)
FIGURES = (("rms_tracking_error_rad", "RMS tracking error (rad)", "sweep_tracking_error"),
           ("torque_total_variation_nm", "torque total variation (N·m)",
            "sweep_torque_variation"))


def axes_of(study: Study, names: Sequence[str] | None) -> tuple[int, ...]:
    """Indices of the heatmap's axes: ``names`` (labels), else the first two (or one)."""
    labels = [a.label for a in study.axes]
    if not names:
        return tuple(range(min(2, len(labels))))
    out = []
    for n in names:
        if n not in labels:
            raise FtcParameterError("--axes", f"expected grid parameters among "
                                              f"{', '.join(labels)}, got {n!r}")
        out.append(labels.index(n))
    if len(out) > 2 or len(set(out)) != len(out):
        raise FtcParameterError("--axes", f"expected one or two distinct grid parameters, "
                                          f"got {list(names)}")
    return tuple(out)


def cells(study: Study, rows: Iterable[Mapping[str, Any]], axes: tuple[int, ...], metric: str
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(worst, median, failed count) per cell, shape (values of axis 0, values of axis 1)."""
    shape = tuple(study.shape[a] for a in axes) + ((1,) if len(axes) == 1 else ())
    vals: dict[tuple[int, int], list[float]] = {}
    failed = np.zeros(shape, dtype=int)
    for r in rows:
        idx, _ = study.locate(int(r["run"]))
        c = (idx[axes[0]], idx[axes[1]] if len(axes) == 2 else 0)
        if r["status"] != "ok":
            failed[c] += 1
            continue
        xs = [r[f"{j}.{metric}"] for j in study.joints]
        if all(x not in (None, "") for x in xs):
            vals.setdefault(c, []).append(max(float(x) for x in xs))
    worst = np.full(shape, np.nan)
    median = np.full(shape, np.nan)
    for c, xs in vals.items():
        worst[c] = max(xs)
        median[c] = float(np.median(xs))
    return worst, median, failed


def heatmaps(out: Path, study: Study, rows: Callable[[], Iterable[Mapping[str, Any]]],
             axes: tuple[int, ...]) -> list[Path]:
    """One PNG per metric of :data:`FIGURES`: worst case and median side by side;
    ``rows()`` gives the runs (a fresh stream per figure)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm

    files = []
    ax0 = study.axes[axes[0]]
    ax1 = study.axes[axes[1]] if len(axes) == 2 else None
    for metric, unit, name in FIGURES:
        worst, median, failed = cells(study, rows(), axes, metric)
        fig, panels = plt.subplots(1, 2, figsize=(12.0, 4.6))
        fin = np.concatenate([worst[np.isfinite(worst)], median[np.isfinite(median)]])
        pos = fin[fin > 0]
        norm = LogNorm(vmin=float(pos.min()), vmax=float(max(pos.max(), pos.min() * 1.0001))) \
            if pos.size else None
        for panel, data, what in ((panels[0], worst, "worst case"), (panels[1], median, "median")):
            img = panel.imshow(np.where(data > 0, data, np.nan), origin="lower", aspect="auto",
                               cmap="viridis", norm=norm)
            panel.set_xticks(range(data.shape[1]))
            panel.set_xticklabels([cell(v) for v in ax1.values] if ax1 else [""],
                                  rotation=30, fontsize=7)
            panel.set_yticks(range(data.shape[0]))
            panel.set_yticklabels([cell(v) for v in ax0.values], fontsize=7)
            panel.set_xlabel(ax1.label if ax1 else "")
            panel.set_ylabel(ax0.label)
            panel.set_title(f"{what} over the cell's runs", fontsize=9)
            small = data.size <= 144
            for (i, k), v in np.ndenumerate(data):
                if failed[i, k]:
                    panel.add_patch(plt.Rectangle((k - 0.5, i - 0.5), 1, 1, fill=False,
                                                  hatch="xx", edgecolor="red", lw=0))
                if small:
                    text = "n/a" if not math.isfinite(v) else f"{v:.3g}"
                    if failed[i, k]:
                        text += f"\n{failed[i, k]} failed"
                    panel.text(k, i, text, ha="center", va="center", fontsize=6,
                               color="white")
            fig.colorbar(img, ax=panel, shrink=0.85, label=unit)
        fig.suptitle(f"{unit}, worst joint of each run; {study.total} runs "
                     f"({study.per_point} per point)", fontsize=10)
        fig.subplots_adjust(left=0.1, right=0.93, bottom=0.2, top=0.86, wspace=0.45)
        path = out / f"{name}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        files.append(path)
    return files


def _fmt(x: Any) -> str:
    return "n/a" if x is None else f"{x:.4g}"


def summary_markdown(study: Study, points: Sequence[Mapping[str, Any]], objective: str,
                     constraints: Sequence[Constraint], best: Mapping[str, Any] | None,
                     ranked: Sequence[Mapping[str, Any]], params: str) -> str:
    """summary.md: the study, the constraint, the best point and the ranking."""
    failed = sum(p["failed"] for p in points)
    cons = ["every run of the point ok"] + [c.text() for c in constraints]
    md = [f"# Sweep: {params}", "",
          f"{study.points} grid points x {study.per_point} run(s) = {study.total} runs of "
          f"{study.duration:g} s; " + (f"{study.runs} Monte Carlo plants per point (seed "
                                       f"{study.seed})" if study.runs else
                                       "the scenario's own plant") +
          f"; metrics over t >= {study.transient:g} s; {failed} runs failed.", "",
          f"Best point: the least worst-case `{objective}` (the worst joint of the point's "
          f"worst run) under: {'; '.join(cons)}.", ""]
    if best is None:
        md += ["**No point meets the constraint.**", ""]
    else:
        md += ["**" + ", ".join(f"{k} = {cell(v)}" for k, v in best["values"].items()) + "**: "
               f"worst case {_fmt(best[objective]['worst'])}, median "
               f"{_fmt(best[objective]['median'])}.", ""]
    heads = [a.label for a in study.axes]
    md += ["| rank | " + " | ".join(heads) + " | ok/runs | " + " | ".join(
        f"{m} worst / median" for m in (objective, *(c.metric for c in constraints))
        if m) + " |", "|" + "---|" * (len(heads) + 2 + 1 + len(constraints))]
    for i, p in enumerate(ranked[:10]):
        md.append(f"| {i + 1} | " + " | ".join(cell(p["values"][h]) for h in heads)
                  + f" | {p['ok']}/{p['runs']} | " + " | ".join(
                      f"{_fmt(p[m]['worst'])} / {_fmt(p[m]['median'])}"
                      for m in (objective, *(c.metric for c in constraints))) + " |")
    bad = [p for p in points if p["failed"]]
    if bad:
        md += ["", "## Points with failed runs", "", "| " + " | ".join(heads)
               + " | failed | reasons (first) |", "|" + "---|" * (len(heads) + 2)]
        for p in bad[:20]:
            md.append("| " + " | ".join(cell(p["values"][h]) for h in heads)
                      + f" | {p['failed']}/{p['runs']} | "
                      + "; ".join(r.replace("|", "/") for r in p["reasons"]) + " |")
    md += ["", "Figures: `sweep_tracking_error.png`, `sweep_torque_variation.png`. Every run: "
           "`runs.csv`; per point: `sweep.json`.", "", "Metrics: " + ", ".join(METRICS), ""]
    return "\n".join(md)
