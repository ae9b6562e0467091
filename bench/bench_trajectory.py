"""Trajectory costs of the controller (issue 18): sampling per control period, acceptance.

* sampling: q_d, q̇_d, q̈_d of a 1,000-point trajectory for 7 joints, one call per control
  period walking forward at 1 kHz (:func:`ftc_control.core.control.trajectory.sample` with its
  segment hint), against the same with the search restarted from the first point every period
  (bisection, no hint), against a linear search from the first point every period (what a
  segment search without a hint costs: O(points)), and against the paper's sine reference
  (what the controller paid per period before); target <= 5 µs;
* acceptance of a 1,000-point command (7 joints): decoding the serialized message (rosbags'
  CDR decoder, what the node's worker thread does) and validation + spline set-up
  (:func:`~ftc_control.core.control.trajectory.accept`), for positions only, positions and
  velocities, and all three; target <= 20 ms. Off the control path: see
  bench/bench_trajectory_stream.py for the realtime loop with trajectories arriving.

Times are the median of ``--repeat`` runs (the machine is shared: compare the ratios).

    python bench/bench_trajectory.py [--repeat 7]
"""
from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
from numba import njit

from ftc_control.core.control.reference import SineReference
from ftc_control.core.control.trajectory import (TrajectoryCommand, TrajectoryConfig,
                                                 TrajectoryPoint, _eval_segment,
                                                 _sample_kernel, accept, hold_trajectory,
                                                 sample)
from ftc_control.messages.joint_trajectory import from_cdr, to_cdr

N_JOINTS = 7
N_POINTS = 1000
MS = 1_000_000


@njit(cache=True)
def linear_from_first(breaks: np.ndarray, coeffs: np.ndarray, end: np.ndarray, stamp: int
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """The comparison: the package's kernel with the segment found by walking from the first
    one (the same outputs and allocations, only the search differs)."""
    m = coeffs.shape[0]
    n = end.shape[0]
    q = np.empty(n)
    v = np.empty(n)
    a = np.empty(n)
    if stamp >= breaks[m]:
        for j in range(n):
            q[j] = end[j]
            v[j] = 0.0
            a[j] = 0.0
        return q, v, a, m
    i = 0
    while stamp >= breaks[i + 1]:
        i += 1
    tau = (stamp - breaks[i]) * 1e-9
    _eval_segment(coeffs, i, tau, q, v, a)
    return q, v, a, i


def command(kind: str) -> TrajectoryCommand:
    rng = np.random.default_rng(0)
    t = (np.arange(N_POINTS) + 1) * 10 * MS               # 10 s of points, 10 ms apart
    p = np.cumsum(rng.normal(0.0, 0.003, (N_POINTS, N_JOINTS)), axis=0)
    v = np.gradient(p, 0.01, axis=0)
    a = np.gradient(v, 0.01, axis=0)
    empty = np.zeros(0)
    pts = tuple(TrajectoryPoint(p[i], v[i] if "v" in kind else empty,
                                a[i] if "a" in kind else empty, empty, int(t[i]))
                for i in range(N_POINTS))
    return TrajectoryCommand(tuple(f"j{i}" for i in range(N_JOINTS)), pts)


def per_call_us(fn, calls: int) -> float:
    t0 = time.perf_counter()
    fn()
    return (time.perf_counter() - t0) / calls * 1e6


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args()
    cfg = TrajectoryConfig.unlimited([f"j{i}" for i in range(N_JOINTS)])
    start = hold_trajectory(cfg.joints, np.zeros(N_JOINTS), 0)
    cmds = {k: command(k) for k in ("p", "pv", "pva")}
    traj = accept(start, cmds["p"], 0, cfg)
    stamps = [int(s) for s in range(0, 10_000 * MS, MS)]          # 10,000 periods
    sine = SineReference([0.5] * N_JOINTS)

    def walk() -> None:
        hint = 0
        for s in stamps:
            _q, _v, _a, hint = sample(traj, s, hint)

    def restart() -> None:
        b, c, e = traj.breaks_ns, traj.coeffs, traj.end
        for s in stamps:                     # a far-off hint: bisection every period
            _sample_kernel(b, c, e, s, -1)

    def kernel() -> None:                    # the hint, without the Python wrapper
        b, c, e = traj.breaks_ns, traj.coeffs, traj.end
        hint = 0
        for s in stamps:
            _q, _v, _a, hint = _sample_kernel(b, c, e, s, hint)

    def linear() -> None:
        b, c, e = traj.breaks_ns, traj.coeffs, traj.end
        for s in stamps:
            linear_from_first(b, c, e, s)

    late = [s for s in stamps if s >= 9_000 * MS]         # the last 100 segments

    def linear_late() -> None:
        b, c, e = traj.breaks_ns, traj.coeffs, traj.end
        for s in late:
            linear_from_first(b, c, e, s)

    def kernel_late() -> None:
        b, c, e = traj.breaks_ns, traj.coeffs, traj.end
        hint = 900
        for s in late:
            _q, _v, _a, hint = _sample_kernel(b, c, e, s, hint)

    def sine_ref() -> None:
        for s in stamps:
            sine(s * 1e-9)

    walk(), restart(), linear(), sine_ref(), kernel(), linear_late(), kernel_late()
    res: dict[str, list[float]] = {"walk": [], "kernel": [], "restart": [], "linear": [],
                                   "sine": [], "linear_late": [], "kernel_late": []}
    for _ in range(args.repeat):
        res["linear_late"].append(per_call_us(linear_late, len(late)))
        res["kernel_late"].append(per_call_us(kernel_late, len(late)))
        res["walk"].append(per_call_us(walk, len(stamps)))
        res["kernel"].append(per_call_us(kernel, len(stamps)))
        res["restart"].append(per_call_us(restart, len(stamps)))
        res["linear"].append(per_call_us(linear, len(stamps)))
        res["sine"].append(per_call_us(sine_ref, len(stamps)))
    med = {k: statistics.median(v) for k, v in res.items()}
    print(f"sampling, {N_JOINTS} joints, {N_POINTS}-point trajectory, one call per 1 kHz period "
          f"(median of {args.repeat} x {len(stamps)} calls):")
    print(f"  with the segment hint:          {med['walk']:6.2f} µs  (target <= 5 µs: "
          f"{'met' if med['walk'] <= 5.0 else 'NOT met'})")
    print(f"  the same, kernel called directly: {med['kernel']:4.2f} µs  (the rest is the "
          f"Python call of sample())")
    print(f"  bisection every period:         {med['restart']:6.2f} µs  "
          f"({med['restart'] / med['kernel']:.2f} x the kernel with the hint)")
    print(f"  linear search from the first:   {med['linear']:6.2f} µs  "
          f"({med['linear'] / med['kernel']:.2f} x the kernel with the hint; over the last "
          f"second, points 900-1000: {med['linear_late']:.2f} µs against "
          f"{med['kernel_late']:.2f} µs, {med['linear_late'] / med['kernel_late']:.2f} x)")
    print(f"  the paper's sine reference:     {med['sine']:6.2f} µs  "
          f"({med['walk'] / med['sine']:.2f} x: what a trajectory costs over the sine)")

    print(f"\naccepting a {N_POINTS}-point command, {N_JOINTS} joints (median of "
          f"{args.repeat}):")
    for kind, label in (("p", "positions only"), ("pv", "positions, velocities"),
                        ("pva", "positions, velocities, accelerations")):
        data = to_cdr(cmds[kind])
        dec: list[float] = []
        acc: list[float] = []
        from_cdr(data)
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            cmd = from_cdr(data)
            t1 = time.perf_counter()
            accept(start, cmd, 0, cfg)
            t2 = time.perf_counter()
            dec.append((t1 - t0) * 1e3)
            acc.append((t2 - t1) * 1e3)
        d, a = statistics.median(dec), statistics.median(acc)
        print(f"  {label:38s} decode {d:6.2f} ms + validate and spline {a:6.2f} ms = "
              f"{d + a:6.2f} ms  (target <= 20 ms: {'met' if d + a <= 20.0 else 'NOT met'}; "
              f"{len(data) / 1e3:.0f} kB)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
