"""Figures: decimation to pixel columns keeps what a reader sees (the envelope of every line)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ftc_control.report import figures as F
from ftc_control.report.data import RunData


def column_envelope(x: np.ndarray, y: np.ndarray, x0: float, x1: float, columns: int
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Per pixel column of [x0, x1]: the min and max of y (inf / -inf for an empty column),
    by unbuffered scatter (independent of :func:`figures.envelope`)."""
    ok = np.isfinite(y)
    c = np.clip(np.floor((x[ok] - x0) / (x1 - x0) * columns).astype(int), 0, columns - 1)
    lo = np.full(columns, np.inf)
    hi = np.full(columns, -np.inf)
    np.minimum.at(lo, c, y[ok])
    np.maximum.at(hi, c, y[ok])
    return lo, hi


def series(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    t = np.sort(rng.uniform(0.0, 10.0, n))
    y = np.sin(3 * t) + 0.01 * rng.standard_normal(n)
    y[rng.integers(0, n, 5)] += rng.choice([-5.0, 5.0], 5)   # one-sample spikes
    return t, y


@pytest.mark.parametrize("n, columns", [(50_000, 300), (200_000, 640), (7_001, 1000)])
def test_every_pixel_column_keeps_its_extremes(n, columns):
    t, y = series(n)
    keep = F.envelope(t, y, float(t[0]), float(t[-1]), columns)
    assert np.all(np.diff(keep) > 0)                      # time order, no repeats
    assert keep[0] == 0 and keep[-1] == n - 1
    full = column_envelope(t, y, t[0], t[-1], columns)
    kept = column_envelope(t[keep], y[keep], t[0], t[-1], columns)
    np.testing.assert_array_equal(kept[0], full[0])
    np.testing.assert_array_equal(kept[1], full[1])
    if n > F.DECIMATE_ABOVE * columns:
        assert keep.size <= 2 * F.BINS_PER_COLUMN * columns + 2


def test_a_spike_of_one_sample_survives():
    t = np.linspace(0.0, 1.0, 1_000_001)
    y = np.zeros_like(t)
    y[123_457] = 1.0
    keep = F.envelope(t, y, 0.0, 1.0, 500)
    assert 123_457 in keep and keep.size < 3000


def test_nan_runs_still_break_the_line():
    t = np.linspace(0.0, 1.0, 100_000)
    y = np.sin(t)
    y[40_000:41_000] = np.nan
    keep = F.envelope(t, y, 0.0, 1.0, 200)
    assert 40_000 in keep                                  # the first NaN of the run is drawn
    # every column keeps its finite extremes (but the two the NaN run fills)
    lo, hi = column_envelope(t[keep], y[keep], 0.0, 1.0, 200)
    lo_all, hi_all = column_envelope(t, y, 0.0, 1.0, 200)
    np.testing.assert_array_equal(lo, lo_all)
    np.testing.assert_array_equal(hi, hi_all)
    assert np.isfinite(lo).sum() >= 200 - 2


def test_short_lines_are_not_touched():
    t = np.linspace(0.0, 1.0, 1000)
    np.testing.assert_array_equal(F.envelope(t, np.cos(t), 0.0, 1.0, 640), np.arange(1000))


def run_data(n_samples: int, joints: int) -> RunData:
    t = np.linspace(0.0, 30.0, n_samples)
    rng = np.random.default_rng(3)
    cols = [np.sin((j + 1) * t) for j in range(joints)]
    q = np.stack(cols, 1)
    qd = q + 1e-3 * rng.standard_normal(q.shape)
    qd[rng.integers(0, n_samples, 4), 0] += 0.5                  # spikes of the error
    v = np.stack([np.cos((j + 1) * t) for j in range(joints)], 1)
    p2 = v + 1e-2 * rng.standard_normal(v.shape)
    tau = 10 * v + rng.standard_normal(v.shape)
    return RunData(t, q, v, qd, v, p2, tau, [f"j{j}" for j in range(joints)], "oftc1")


def drawn_lines(monkeypatch, make, **patch):
    """Draw a figure with ``make(path)`` and return, per axes, its lines' data and the
    axes' x span and pixel columns (the figure is captured instead of saved)."""
    for k, v in patch.items():
        monkeypatch.setattr(F, k, v)
    got = {}

    def capture(fig, path):
        got["fig"] = fig
        return path
    monkeypatch.setattr(F, "_save", capture)
    make("unused.png")
    out = []
    for ax in got["fig"].axes:
        x0, x1 = ax.get_xlim()
        lines = [(np.asarray(ln.get_xdata(), float), np.asarray(ln.get_ydata(), float))
                 for ln in ax.lines if len(ln.get_xdata()) > 2]
        out.append((x0, x1, F._columns(ax), lines))
    F.plt.close(got["fig"])
    return out


@pytest.mark.parametrize("which", ["velocity", "tracking", "torque", "compare"])
def test_figures_draw_the_envelope_of_all_the_samples(monkeypatch, which):
    """Each figure, decimated, has per pixel column the min and max the figure drawn from
    every sample has (7 joints, 30 s at 1 kHz)."""
    run = run_data(30_001, 7)
    makes = {"velocity": lambda p: F.velocity_figure(run, p),
             "tracking": lambda p: F.tracking_figure(run, p),
             "torque": lambda p: F.torque_figure(run, p),
             # three figures: the last one drawn is compared
             "compare": lambda p: F.comparison_figures([run, run], Path(p).parent)}
    decimated = drawn_lines(monkeypatch, makes[which])
    monkeypatch.undo()
    full = drawn_lines(monkeypatch, makes[which], DECIMATE_ABOVE=10**9)
    assert len(decimated) == len(full) > 0
    total_kept = total_all = 0
    for (x0, x1, cols, lines_d), (y0, y1, cols_f, lines_f) in zip(decimated, full):
        assert (x0, x1, cols) == (y0, y1, cols_f)
        assert len(lines_d) == len(lines_f) > 0
        for (xd, yd), (xf, yf) in zip(lines_d, lines_f):
            lo_d, hi_d = column_envelope(xd, yd, x0, x1, cols)
            lo_f, hi_f = column_envelope(xf, yf, x0, x1, cols)
            np.testing.assert_array_equal(lo_d, lo_f)
            np.testing.assert_array_equal(hi_d, hi_f)
            total_kept += xd.size
            total_all += xf.size
    assert total_kept < 0.25 * total_all        # and it did decimate


def _two_link_run(joints=("joint1", "joint2")) -> RunData:
    t = np.linspace(0.0, 2.0, 201)
    q = np.stack([np.sin(2 * np.pi * t), 0.5 * np.cos(t)], axis=1)
    qd = q + 0.05
    z = np.zeros_like(q)
    urdf = (Path(__file__).resolve().parents[2] / "config" / "two_link.urdf").read_text()
    return RunData(t, q, z, qd, z, z, z, list(joints), "oftc1", "test", robot_description=urdf)


def test_arm_strip_draws_the_forward_kinematics_of_q_and_qd(tmp_path):
    run = _two_link_run()
    kin, idx, actual, desired, edges = F.arm_points(run)
    assert idx.tolist() == [0, 40, 80, 120, 160, 200]
    for pts, q in ((actual, run.q[idx]), (desired, run.qd[idx])):
        # base_link and link1 at the base, link2 at the elbow, the tip (l1 = l2 = 0.2 m)
        elbow = 0.2 * np.stack([np.cos(q[:, 0]), np.sin(q[:, 0])], axis=1)
        tip = elbow + 0.2 * np.stack([np.cos(q.sum(1)), np.sin(q.sum(1))], axis=1)
        assert np.allclose(pts[:, :2, :2], 0) and np.allclose(pts[:, 2, :2], elbow)
        assert np.allclose(pts[:, -1, :2], tip) and np.allclose(pts[..., 2], 0)
    assert edges == [(0, 1), (1, 2), (2, 3)]
    path = F.arm_strip_figure(run, tmp_path / "arm.png")
    assert path.stat().st_size > 10_000
    assert [p.name for p in F.run_figures(run, tmp_path)][-1] == "oftc1_arm.png"


def test_no_arm_strip_without_a_urdf_or_with_other_joints(tmp_path, capsys):
    run = _two_link_run()
    run.robot_description = ""
    assert not any(p.name.endswith("_arm.png") for p in F.run_figures(run, tmp_path / "a"))
    other = _two_link_run(("shoulder", "elbow"))
    assert not any(p.name.endswith("_arm.png") for p in F.run_figures(other, tmp_path / "b"))
    assert "no arm strip for oftc1" in capsys.readouterr().err
