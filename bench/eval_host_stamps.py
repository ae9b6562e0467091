"""Clock recovery on host-stamped streams: the issue-14 simulation, with figures.

The two-link plant at 1 kHz (Theorem 3.1's closed loop, ftc_state), sampled on an exact
tick with an encoder of 2^bits counts per revolution; each sample stamped with the tick
time plus a heavy-tailed delay of 0.05-3 ms, 5 % of rows repeated under a new stamp, 5 %
of ticks dropped (test/ftc_testing/host_stamps.py). Per seed and encoder: the recovered
time base's RMS timing error (mean removed) against the raw stamps', and the velocity RMS
error of three estimators on the recovered time base relative to the same estimator on
the true stamps (the Kalman filter tuned on the log's positions, the model-free
observer, the backward difference); a figure of the timing errors and the velocity.

    .venv/bin/python bench/eval_host_stamps.py [OUTPUT_DIR]   (default runs/eval_host_stamps/)
"""
from __future__ import annotations

import math
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "test"))

from ftc_testing.host_stamps import host_log  # noqa: E402

from ftc_control.core.observers import baselines
from ftc_control.core.observers import differentiator as D
from ftc_control.core.observers import kalman as K  # noqa: E402
from ftc_control.core.tuning import observer as TU
from ftc_control.core.observers import timebase as T  # noqa: E402
from ftc_control.core.simulation.scenario import load_scenario_with, scenario_path  # noqa: E402
from ftc_control.core.simulation.closed_loop import simulate  # noqa: E402
from ftc_control.offline_observation import settings_from_values  # noqa: E402

SETTLE = 0.1


def one(t, q, v, seed: int) -> dict:
    log = host_log(t, np.random.default_rng(seed))
    s = settings_from_values({"joints": ["joint1", "joint2"], "timing_mode": "realtime",
                              "repeated_samples": "skip"})
    qr = q[log.tick]
    p = T.plan(s.timebase, log.stamp, None, qr)
    keep = p.action != T.SKIP
    tk, qk, rk = p.t[keep], qr[keep], (p.action == T.RESET)[keep]
    tt, vk = t[log.tick][keep], v[log.tick][keep]
    late = tt - tt[0] > SETTLE
    err = (p.t_rec[keep] - tt)[late]
    err -= err.mean()
    raw = (log.stamp[keep] - tt)[late]
    raw -= raw.mean()

    def ratio(a, b):
        return math.sqrt(np.sum((a - vk)[late] ** 2) / np.sum((b - vk)[late] ** 2))

    fit = TU.tune_kalman(tk, qk, reset=rk)
    kf_rec, kf_true = K.run(fit.config, tk, qk, reset=rk)[1], K.run(fit.config, tt, qk, reset=rk)[1]
    mf = D.gains_for_bound([200.0, 200.0], 2, order=1)
    return dict(timing=math.sqrt(np.mean(err ** 2)), raw=math.sqrt(np.mean(raw ** 2)),
                kf=ratio(kf_rec, kf_true),
                mf=ratio(D.run(mf, tk, qk, reset=rk)[1], D.run(mf, tt, qk, reset=rk)[1]),
                bd=ratio(baselines.backward_difference(tk, qk),
                         baselines.backward_difference(tt, qk)),
                kf_abs=math.sqrt(np.mean((kf_rec - vk)[late] ** 2)),
                bd_raw=None, err=err, rawerr=raw, tt=tt[late], kf_rec=kf_rec, vk=vk,
                gate=fit.maneuver_gate, summary=T.summary(p))


def main() -> None:
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "runs" / "eval_host_stamps"
    out.mkdir(parents=True, exist_ok=True)
    print("seed bits  timing RMS [us] (raw stamps)  velocity ratio rec/true: KF  MF   BD   "
          "(KF gate)  repaired  skipped ticks")
    first = None
    for bits in (18, 16):
        run = simulate(load_scenario_with(scenario_path("ftc_state"), [
            f"plant_simulator:sensor.counts_per_revolution={2 ** bits}"]), 12.0)
        t, q, v = run.t + 100.0, run.q_meas, run.v
        for seed in (0, 1, 2):
            r = one(t, q, v, seed)
            first = first or r
            print(f"{seed:>4} {bits:>4}  {r['timing'] * 1e6:8.1f} ({r['raw'] * 1e6:6.1f})"
                  f"              {r['kf']:6.3f} {r['mf']:5.3f} {r['bd']:5.3f}  "
                  f"({r['gate']:g})  {r['summary']['repaired']:>8} "
                  f"{r['summary']['skipped_ticks']:>8}")
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.2))
    ax = axes[0]
    ax.plot(first["tt"] - first["tt"][0], first["rawerr"] * 1e6, ".", ms=1.5, color="0.6",
            label="host stamps - true tick")
    ax.plot(first["tt"] - first["tt"][0], first["err"] * 1e6, ".", ms=1.5, color="tab:red",
            label="recovered - true tick")
    ax.set_ylim(-500, 3000)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("timing error (mean removed) [µs]")
    ax.set_title(f"seed 0, 2^18 counts: RMS {first['timing'] * 1e6:.1f} µs recovered, "
                 f"{first['raw'] * 1e6:.0f} µs raw", fontsize=9)
    ax.legend(fontsize=8, markerscale=6)
    ax = axes[1]
    sel = slice(2000, 3200)
    ax.plot(first["vk"][sel, 0], "k-", lw=2, label="true velocity, joint 1")
    ax.plot(first["kf_rec"][sel, 0], "-", color="tab:red", lw=1,
            label="Kalman filter on the recovered time base")
    ax.set_xlabel("sample")
    ax.set_ylabel("velocity [rad/s]")
    ax.legend(fontsize=8)
    ax.set_title(f"velocity RMS error {first['kf_abs']:.4f} rad/s, {first['kf']:.3f} x the "
                 "same filter on the true stamps", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "host_stamps.png", dpi=110)
    print(f"figure: {out / 'host_stamps.png'}")


if __name__ == "__main__":
    main()
