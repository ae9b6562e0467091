"""Real-data evaluation: velocity observers on the UR10e logs against actual_qd (lag 0).

Per file and joint, the RMS error against the measured velocity actual_qd of

* the model-free observer of config/ur10e_observer.yaml (issue 6),
* the Kalman filter tuned by ``ftc tune-observer`` on the positions of the 50 s file only
  (issue 14; the tuning is rerun here, and config/ur10e_kalman.yaml is what it writes),
* the backward difference,
* the backward difference + first-order low-pass at its best cutoff per joint, chosen on
  the same data (an ORACLE-tuned baseline: an upper bound on what that filter can do),

with the same time base as ``ftc observe`` (estimates held over skipped samples). Ratios
are to the backward difference; "pooled" is over every joint of both scoring files.
Writes a figure of a few seconds overlaid.

    .venv/bin/python bench/eval_ur10e.py [OUTPUT_DIR]     (default runs/eval_ur10e/)
"""
from __future__ import annotations

import math
import os
import sys
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ftc_control.core.observers import baselines  # noqa: E402
from ftc_control.core.simulation.scenario import read_params_file  # noqa: E402
from ftc_control.offline_observation import (CsvColumns, load_csv,  # noqa: E402
                                             load_observer_settings, observe)
from ftc_control.offline_observation.tuning import tune_file, write_tuned_params  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DATA = Path(os.environ.get("FTC_SHARED_DATA", ROOT / ".." / "shared" / "data")) / "ur10e-mamedov2020"
FILES = ["ur-20_02_12-50sec_12harm.csv", "ur-20_01_17-ptp_10_points.csv", "ur-20_01_22-joint_1.csv"]
PARAMS = ROOT / "config" / "ur10e_observer.yaml"


def held(est, n_in: int) -> np.ndarray:
    """The estimate in effect at every input sample (held over skipped ones)."""
    at = np.searchsorted(est.samples, np.arange(n_in), side="right") - 1
    return est.p2[np.maximum(at, 0)]


def evaluate(path: Path, settings: dict) -> dict:
    """Estimates and per-joint RMS errors for one log."""
    log = load_csv(path, position_cols=range(1, 7), velocity_cols=range(7, 13))
    mask = np.arange(log.t.size) > 0
    out = dict(log=log, mask=mask)
    bd = baselines.backward_difference(log.t, log.q)
    out["bd"] = bd
    out["e_bd"] = baselines.rms(bd - log.v, mask)
    for key, s in settings.items():
        est = observe(s, log.t, log.q)
        out[key] = held(est, log.t.size)
        out[f"e_{key}"] = baselines.rms(out[key] - log.v, mask)
    best, _, table = baselines.best_lowpass_cutoff(log.t, log.q, log.v, mask=mask)
    out["lp"] = np.column_stack([
        baselines.backward_difference_lowpass(log.t, log.q[:, [j]], float(f))[:, 0]
        for j, f in enumerate(best)])
    out["best"] = best
    out["e_lp"] = table.min(axis=0)
    return out


def figure(res: dict, out: Path, joints=(0, 1), window=(20.0, 21.2)) -> None:
    log = res["log"]
    t = log.t - log.t[0]
    sel = (t >= window[0]) & (t <= window[1])
    fig, axes = plt.subplots(2, len(joints), figsize=(12, 6.5), sharex=True,
                             gridspec_kw=dict(height_ratios=[2, 1]))
    for c, j in enumerate(joints):
        ax = axes[0, c]
        ax.plot(t[sel], log.v[sel, j], "k-", lw=2.2, label="measured actual_qd")
        ax.plot(t[sel], res["bd"][sel, j], ".", color="tab:orange", ms=4,
                label="backward difference")
        ax.plot(t[sel], res["model_free"][sel, j], "-", color="tab:blue", lw=1.0,
                label="model-free observer (= backward difference here)")
        ax.plot(t[sel], res["kalman"][sel, j], "-", color="tab:red", lw=1.4,
                label="Kalman filter, tuned on the 50 s file's positions")
        ax.plot(t[sel], res["lp"][sel, j], "--", color="tab:green", lw=1.0,
                label=f"BD + low-pass {res['best'][j]:.1f} Hz (oracle)")
        ax.set_title(f"{log.names[j]}: RMS error KF {res['e_kalman'][j] * 1e3:.2f}, "
                     f"BD {res['e_bd'][j] * 1e3:.2f}, LP* {res['e_lp'][j] * 1e3:.2f} mrad/s",
                     fontsize=9)
        ax.set_ylabel("velocity [rad/s]")
        ax.grid(alpha=0.3)
        ax = axes[1, c]
        ax.plot(t[sel], (res["bd"] - log.v)[sel, j] * 1e3, ".", color="tab:orange", ms=3)
        ax.plot(t[sel], (res["kalman"] - log.v)[sel, j] * 1e3, "-", color="tab:red", lw=1)
        ax.plot(t[sel], (res["lp"] - log.v)[sel, j] * 1e3, "--", color="tab:green", lw=1)
        ax.set_ylabel("error [mrad/s]")
        ax.set_xlabel("time since start of log [s]")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7, loc="best")
    fig.suptitle(f"UR10e {log.path.name}: estimated vs measured velocity", fontsize=10)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def bars(rows: list[tuple[str, np.ndarray, np.ndarray]], out: Path) -> None:
    """Ratio to the backward difference per joint and file, KF vs model-free."""
    fig, ax = plt.subplots(figsize=(10, 4))
    x = 0
    ticks, labels = [], []
    for name, r_kf, r_mf in rows:
        for j in range(r_kf.size):
            ax.bar(x - 0.2, r_mf[j], 0.4, color="tab:blue")
            ax.bar(x + 0.2, r_kf[j], 0.4, color="tab:red")
            ticks.append(x)
            labels.append(f"{name[3:11]}\nj{j + 1}")
            x += 1
        x += 1
    ax.axhline(1.0, color="k", lw=1)
    ax.axhline(0.95, color="tab:red", ls="--", lw=1, label="target 0.95 per joint")
    ax.bar([], [], color="tab:blue", label="model-free (shipped file)")
    ax.bar([], [], color="tab:red", label="Kalman, tuned on the 50 s file's positions")
    ax.set_xticks(ticks, labels, fontsize=7)
    ax.set_ylabel("RMS error / backward difference's")
    ax.legend(fontsize=8)
    ax.set_title("UR10e, scored against actual_qd on the files it was not tuned on", fontsize=10)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def main() -> None:
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "runs" / "eval_ur10e"
    out.mkdir(parents=True, exist_ok=True)
    if not (DATA / FILES[0]).exists():
        print(f"missing {DATA / FILES[0]} (set FTC_SHARED_DATA)")
        return
    mf = load_observer_settings(PARAMS)
    done = tune_file(DATA / FILES[0], mf, csv=CsvColumns(position_cols=list(range(1, 7))))
    with tempfile.TemporaryDirectory() as tmp:
        tuned = Path(tmp) / "ur10e_kalman.yaml"
        write_tuned_params(tuned, done, read_params_file(PARAMS))
        kf = load_observer_settings(tuned)
    print("Kalman filter tuned on", FILES[0], "positions only: gate",
          done.kalman.maneuver_gate, "process noise", np.round(kf.kalman.arrays["s"], 4),
          "measurement noise", np.round(kf.kalman.arrays["r"], 7))
    print("RMS velocity error vs actual_qd [mrad/s], lag 0; ratio = estimate / backward "
          "difference; LP* = oracle low-pass")
    num_kf = num_mf = den = 0.0
    rows = []
    for name in FILES:
        r = evaluate(DATA / name, {"model_free": mf, "kalman": kf})
        tag = "  (tuning file)" if name == FILES[0] else ""
        print(f"\n{name}{tag}")
        print(f"{'joint':<22}{'KF':>9}{'MF':>9}{'BD':>9}{'LP*':>9}{'KF/BD':>8}{'MF/BD':>8}")
        for j, jn in enumerate(r["log"].names):
            print(f"{jn:<22}{r['e_kalman'][j] * 1e3:>9.3f}{r['e_model_free'][j] * 1e3:>9.3f}"
                  f"{r['e_bd'][j] * 1e3:>9.3f}{r['e_lp'][j] * 1e3:>9.3f}"
                  f"{r['e_kalman'][j] / r['e_bd'][j]:>8.3f}"
                  f"{r['e_model_free'][j] / r['e_bd'][j]:>8.3f}")
        pooled_f = math.sqrt(np.sum(r["e_kalman"] ** 2) / np.sum(r["e_bd"] ** 2))
        print(f"{'pooled (this file)':<22}{'':>36}{pooled_f:>8.3f}")
        if name != FILES[0]:
            m = int(r["mask"].sum())
            num_kf += m * float(np.sum(r["e_kalman"] ** 2))
            num_mf += m * float(np.sum(r["e_model_free"] ** 2))
            den += m * float(np.sum(r["e_bd"] ** 2))
            rows.append((name, r["e_kalman"] / r["e_bd"], r["e_model_free"] / r["e_bd"]))
            worst = float(np.max(r["e_kalman"] / r["e_bd"]))
            print(f"worst joint KF/BD {worst:.3f} (target <= 0.95)")
        if name == FILES[1]:
            figure(r, out / "ur10e_overlay.png")
    print(f"\npooled over both scoring files: KF/BD {math.sqrt(num_kf / den):.3f} "
          f"(target <= 0.88), model-free/BD {math.sqrt(num_mf / den):.3f}")
    bars(rows, out / "ur10e_ratios.png")
    print(f"figures: {out / 'ur10e_overlay.png'}, {out / 'ur10e_ratios.png'}")


if __name__ == "__main__":
    main()
