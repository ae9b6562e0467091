"""Throughput of ``ftc observe`` for 7 joints (target: >= 100,000 samples/s, one core).

Two cases (``--case``):

* ``model_free`` (issue 6): the model-free observer on a bag whose stamps are the sampling
  instants (1 kHz, 0.1 ms jitter);
* ``kalman_host`` (issue 14): the Kalman filter with the time-base repair of a live robot
  (timing_mode realtime: clock recovery and repeated samples on auto) on a host-stamped
  bag: a 1 kHz tick, heavy-tailed host delays of 0.05-3 ms, 5 % of ticks lost, 5 % of
  rows written twice (the clock recovery works on every sample).

For each, it builds a synthetic bag (7 arm joints, ``N`` samples of /joint_states), then
measures in one run:

* end to end: ``ftc observe BAG OUT --params P`` as a new process (start-up included) and
  in this process after a warm-up (read + estimate + write, params parsing and the
  summary included), with and without ``--no-copy``; the target is checked on the warm
  in-process rows;
* the three stages alone: :func:`ftc_control.offline_observation.read_bag`,
  :func:`ftc_control.offline_observation.observe`,
  :func:`ftc_control.offline_observation.write_estimates`;
* the floors set by the bag libraries: iterating ``BagReader.messages`` (rosbags) without
  decoding, and ``OfflineBagWriter.write`` (rosbags) and ``BagWriter.write`` (mcap) of two
  prebuilt messages per sample without encoding.

Usage::

    .venv/bin/python bench/bench_ftc_observe.py [--samples 100000] [--repeat 3]

Prints the best of ``--repeat`` runs per row, in samples/s (a sample = one input message).
Pin to one core with ``taskset -c 0`` to honour "one core".
"""
from __future__ import annotations

import argparse
import contextlib
import io
import shutil
import tempfile
from pathlib import Path

import numpy as np

from timing import best   # bench/timing.py: the script's own folder is on sys.path

JOINTS = [f"arm_joint_{i}" for i in range(1, 8)]


def make_bag(path: Path, n: int, host: bool = False) -> None:
    """A /joint_states bag: 7 joints, sinusoids, 1 kHz with 0.1 ms jitter (or host-stamped)."""
    from ftc_control.bags.writer import BagWriter
    from ftc_control.messages.joint_state import JointStateEncoder

    rng = np.random.default_rng(0)
    t0 = 1_700_000_000 * 10**9
    if host:
        # a 1 kHz tick; the host stamps each row with its clock: delays 0.05-3 ms (heavy
        # tailed), 5 % of ticks lost, 5 % of rows written again 0.2-1 ms later
        ticks = np.flatnonzero(rng.random(int(n * 1.02)) >= 0.05)
        delay = np.clip(0.05e-3 + rng.lognormal(np.log(0.1e-3), 1.0, ticks.size), 0, 3e-3)
        rows = np.repeat(np.arange(ticks.size), np.where(rng.random(ticks.size) < 0.05, 2, 1))
        rows = rows[:n]
        again = np.zeros(n, dtype=bool)
        again[1:] = rows[1:] == rows[:-1]
        tick_t = ticks[rows] * 1e-3
        stamp = tick_t + delay[rows] + np.where(again, rng.uniform(0.2e-3, 1e-3, n), 0.0)
        t_ns = t0 + np.round(stamp * 1e9).astype(np.int64)
        q = np.round(np.sin(2 * np.pi * 0.5 * tick_t[:, None] + np.arange(7)[None, :])
                     / 2.4e-5) * 2.4e-5
    else:
        t_ns = t0 + np.arange(n) * 1_000_000 + rng.integers(-100_000, 100_000, n)
        t = (t_ns - t_ns[0]) * 1e-9
        q = np.sin(2 * np.pi * 0.5 * t[:, None] + np.arange(7)[None, :])
    enc = JointStateEncoder(JOINTS)
    with BagWriter(path) as bag:
        bag.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        for k in range(n):
            bag.write("/joint_states", int(t_ns[k]) + 50_000, enc.encode(int(t_ns[k]), q[k]))


def write_params(path: Path, case: str) -> None:
    if case == "kalman_host":
        path.write_text(
            "velocity_observer:\n  ros__parameters:\n    observer_type: kalman\n"
            "    timing_mode: realtime\n"
            f"    joints: {JOINTS}\n    kalman:\n      process_noise: {[600.0] * 7}\n"
            f"      measurement_noise: [{', '.join(['7.0e-6'] * 7)}]\n")
        return
    la = 20.0
    path.write_text(
        "velocity_observer:\n  ros__parameters:\n    observer_type: model_free\n"
        f"    joints: {JOINTS}\n    accel_bound: {[la] * 7}\n    max_gap: 0.1\n")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--samples", type=int, default=100_000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--case", choices=("model_free", "kalman_host", "both"), default="both")
    a = ap.parse_args()
    for case in (("model_free", "kalman_host") if a.case == "both" else (a.case,)):
        run_case(a, case)


def run_case(a: argparse.Namespace, case: str) -> None:
    """One case's table."""
    from ftc_control.bags.reader import BagReader
    from ftc_control.bags.writer import BagWriter, OfflineBagWriter
    from ftc_control import offline_observation as off
    from ftc_control.cli.main import main as ftc_main
    from ftc_control.offline_observation import load_observer_settings, observe

    n = a.samples
    tmp = Path(tempfile.mkdtemp(prefix="bench_ftc_observe_"))
    try:
        bag = tmp / "in"
        params = tmp / "p.yaml"
        make_bag(bag, n, host=case == "kalman_host")
        write_params(params, case)
        settings = load_observer_settings(params)
        counter = iter(range(10**6))

        def out() -> Path:
            return tmp / f"out{next(counter)}"

        def e2e(*extra: str) -> None:
            with contextlib.redirect_stdout(io.StringIO()):
                rc = ftc_main(["observe", str(bag), str(out()), "--params", str(params),
                               "--quiet", *extra])
            assert rc == 0

        log = off.read_bag(bag, "/joint_states", settings.joints)
        est = observe(settings, log.t, log.q)
        assert est.samples.size == n or case == "kalman_host"
        repaired = int(est.tally(log.q).repaired)

        def raw_read() -> None:
            with BagReader(bag) as r:
                for _ in r.messages(["/joint_states"]):
                    pass

        def rosbags_read() -> None:
            from rosbags.rosbag2 import Reader

            with Reader(bag) as r:
                for _ in r.messages([c for c in r.connections if c.topic == "/joint_states"]):
                    pass

        msg = b"\x00" * 184  # the size of a 7-joint message with position and velocity

        def raw_write(writer=OfflineBagWriter) -> None:
            with writer(out()) as w:
                w.add_topic("/a", "sensor_msgs/msg/JointState")
                w.add_topic("/b", "sensor_msgs/msg/JointState")
                for k in range(n):
                    w.write("/a", k, msg)
                    w.write("/b", k, msg)

        def rosbags_write() -> None:
            from rosbags.rosbag2 import StoragePlugin, Writer

            from ftc_control.bags import msgdefs

            kind = "sensor_msgs/msg/JointState"
            with Writer(out(), version=9, storage_plugin=StoragePlugin.MCAP) as w:
                ca, cb = (w.add_connection(t, kind, msgdef=msgdefs.message_definition(kind),
                                           rihs01=msgdefs.type_hash(kind)) for t in ("/a", "/b"))
                for k in range(n):
                    w.write(ca, k, msg)
                    w.write(cb, k, msg)

        def cold() -> None:
            import subprocess
            import sys
            subprocess.run([str(Path(sys.executable).with_name("ftc")), "observe", str(bag),
                            str(out()), "--params", str(params), "--quiet"], check=True,
                           stdout=subprocess.DEVNULL)

        e2e()  # warm up (numba cache, imports)
        rows = [
            ("end to end, new process (imports, numba cache load)", best(cold, a.repeat)),
            ("end to end: ftc observe (read + estimate + write)", best(e2e, a.repeat)),
            ("end to end: ftc observe --no-copy (estimates only)",
             best(lambda: e2e("--no-copy"), a.repeat)),
            ("stage read_bag (read + decode + select)",
             best(lambda: off.read_bag(bag, "/joint_states", settings.joints), a.repeat)),
            ("stage observe (time base + observer)",
             best(lambda: observe(settings, log.t, log.q), a.repeat)),
            ("stage write_estimates (encode + write 2 msgs/sample)",
             best(lambda: off.write_estimates(out(), settings.joints, log, est.samples,
                                              est.p1, est.p2), a.repeat)),
            ("floor: rosbags Reader.messages only", best(rosbags_read, a.repeat)),
            ("BagReader.messages only", best(raw_read, a.repeat)),
            ("floor: rosbags Writer.write only (2 msgs/sample)", best(rosbags_write, a.repeat)),
            ("OfflineBagWriter.write only (2 msgs/sample)", best(raw_write, a.repeat)),
            ("floor: BagWriter.write (mcap) only (2 msgs/sample)",
             best(lambda: raw_write(BagWriter), a.repeat)),
        ]
        print(f"\nftc observe throughput, case {case} ({settings.observer_type}, time base "
              f"repeats {settings.timebase.repeats}, clock {settings.timebase.clock}; "
              f"{repaired} of {n} samples repaired), {n} samples x 7 joints, best of "
              f"{a.repeat}")
        print(f"{'what':52s} {'time [s]':>9s} {'samples/s':>12s} {'vs e2e':>7s}")
        e2e_t = rows[1][1]
        for name, t in rows:
            print(f"{name:52s} {t:9.3f} {n / t:12,.0f} {t / e2e_t:7.2f}")
        print(f"target >= 100,000 samples/s end to end (issue 14): "
              f"{'met' if n / e2e_t >= 100_000 else 'NOT met'}; with --no-copy: "
              f"{'met' if n / rows[2][1] >= 100_000 else 'NOT met'}")
        # issue 20: >= 0.8x the libraries' floor for the same messages (read N, write 2N or,
        # with --no-copy, N): rosbags' reader loop plus rosbags' writer loop
        t_read, t_write = rows[6][1], rows[8][1]
        for label, t, floor in (("ftc observe", e2e_t, t_read + t_write),
                                ("ftc observe --no-copy", rows[2][1], t_read + t_write / 2)):
            print(f"target: {label} >= 0.8x the floor of rosbags' reader + writer "
                  f"({floor:.3f} s): {floor / t:.2f}x, {'met' if floor / t >= 0.8 else 'NOT met'}")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
