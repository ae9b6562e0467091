"""The cutoff ftc identify chooses by blocked validation, against a scan of fixed cutoffs.

On the synthetic logs of test/ftc_testing/panda_log.py (CUTOFF_CASES: 3 Panda joints, 100 Hz
to 1 kHz, slow and fast excitations, host clock jitter, repeated rows, coarse encoders) and,
with ``--full``, the issue's case on all 7 joints (1 kHz, jittery host stamps, 5 % repeated
rows, motion below 0.5 Hz, 20 s): each identified at the chosen cutoff and at each fixed one,
validated on another log of the same robot (RMS of its measured torque minus the model's
torque on its true motion; and against its noise-free torque), beside the URDF's error and
the cutoff of the earlier spectral rule (auto_cutoff).

    .venv/bin/python bench/eval_identify_cutoff.py [--full] [--case NAME ...]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "test"))

from ftc_control.core.dynamics import identification as ID  # noqa: E402
from ftc_control.core.observers import timebase as T  # noqa: E402
from ftc_testing import panda_log as PL  # noqa: E402

FIXED = (1.0, 2.0, 3.0, 4.0, 6.0, 8.0, 12.0, 16.0, 32.0, 64.0, 200.0)


def evaluate(name: str, kw: dict) -> None:
    log = PL.made_log(**kw, seed=3)
    other = PL.made_log(**{**kw, "jitter": False}, seed=4)
    model = log.nominal
    base = ID.base_parameters(model)
    prior = ID.urdf_parameters(model)
    plan = T.plan(T.TimebaseConfig(repeats="skip", clock="auto"), log.stamp, log.stamp, log.q)
    keep = plan.action != T.SKIP
    t, q, tau, reset = plan.t[keep], log.q[keep], log.tau[keep], plan.action[keep] == T.RESET
    sl = slice(None, None, max(1, int(kw["rate"] // 100)))
    Wv = np.concatenate([ID.regressor(model, other.q_true[sl], other.v_true[sl],
                                      other.a_true[sl]),
                         ID.joint_columns(other.v_true[sl], other.a_true[sl])], axis=2)

    def errors(params: ID.Parameters) -> tuple[float, float]:
        pred = Wv @ params.vector()
        return ID.pooled_rms(other.tau[sl] - pred), ID.pooled_rms(other.tau_true[sl] - pred)

    def identified(c: float) -> ID.Parameters:
        m = ID.prepare_motion(t, q, tau, spec=ID.FilterSpec(cutoff_hz=c), reset=reset)
        W = ID.full_regressor(model, m)
        return ID.fit(W, m.tau, prior, base, prior_weight=100.0, rows=ID.moving_rows(m),
                      max_iterations=300).params

    t0 = time.perf_counter()
    choice = ID.choose_cutoff(model, base, prior, t, q, tau, reset=reset)
    dt = time.perf_counter() - t0
    auto = errors(identified(choice.cutoff_hz))
    scan = {c: errors(identified(c)) for c in FIXED if c < 0.25 * kw["rate"]}
    best = min(scan, key=lambda c: scan[c][0])
    best_true = min(scan, key=lambda c: scan[c][1])
    urdf = errors(prior)
    print(f"{name}: {len(log.joints)} joints, {log.stamp.size} rows; spectral rule "
          f"{ID.auto_cutoff(t, q):.3g} Hz; chosen {choice.cutoff_hz:g} Hz in {dt:.1f} s "
          f"(prediction filter {choice.prediction_cutoff_hz:g} Hz)")
    print(f"  validation [N·m] measured / noise-free: chosen {auto[0]:.4g} / {auto[1]:.3g}; "
          f"best fixed {best:g} Hz {scan[best][0]:.4g} (ratio {auto[0] / scan[best][0]:.3f}); "
          f"noise-free best {best_true:g} Hz {scan[best_true][1]:.3g} (ratio "
          f"{auto[1] / scan[best_true][1]:.2f}); URDF {urdf[0]:.3g} / {urdf[1]:.3g}")
    print("  fixed: " + ", ".join(f"{c:g} Hz {e[0]:.4g}/{e[1]:.2g}" for c, e in scan.items()))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--full", action="store_true", help="also the 7-joint 1 kHz case")
    ap.add_argument("--case", action="append", help="only these cases")
    args = ap.parse_args()
    cases = dict(PL.CUTOFF_CASES)
    if args.full:
        cases["7-joint-1kHz-slow-jitter-repeats"] = dict(
            rate=1000.0, duration=20.0, base_hz=0.1, jitter=True, repeat=0.05,
            joints=PL.JOINTS)
    for name, kw in cases.items():
        if args.case and name not in args.case:
            continue
        evaluate(name, kw)


if __name__ == "__main__":
    main()
