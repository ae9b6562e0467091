"""FastSpinner against rclpy's EventsExecutor in the package's own graph (issue 26).

The three lifecycle nodes (velocity_observer, ftc_controller, plant_simulator; no recorder)
run as processes with ``FTC_EXECUTOR=fast`` or ``events`` (:func:`ftc_control.nodes.runtime.
run_node`), interleaved run by run (fast, events, fast, events ...) so that the machine's load
hits both alike. Each run measures, from what the plant logs itself:

* lockstep: closed-loop steps per second from the first answered torque to ``max_duration``;
* realtime at 1 kHz: share of late periods and the p99 of the state-to-torque latency;
* the lifecycle services answering while the realtime loop runs: this process calls the
  controller's ``~/get_state`` every 50 ms and times each answer (median, p99).

``--baseline DIR`` adds a third set-up, ``plain``: the same graph from another source tree
(e.g. ``git archive 40c31d8 | tar -x -C DIR``: the plain nodes before issue 26, on
FastSpinner), for "lifecycle nodes no worse than plain nodes".

Per set-up: the median over the repeats, and the ratio to ``fast`` of each figure.
The decision rule of issue 26: if EventsExecutor is within 5 % of FastSpinner or better on
steps/s and the realtime figures, the nodes switch to it.

    ROS_DOMAIN_ID=122 ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST \\
        python bench/bench_executor.py [--scenario oftc1] [--duration 3] [--repeat 3]
"""
from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from ftc_control.cli.launch import Graph
from ftc_control.core.simulation.scenario import scenario_path

MODS = {n: f"ftc_control.nodes.{n}" for n in ("velocity_observer", "ftc_controller",
                                             "plant_simulator")}
RATE = re.compile(r"([0-9.]+) steps/s, real-time factor ([0-9.]+)")
LATENCY = re.compile(r"loop latency p50 ([0-9.]+) ms, p99 ([0-9.]+) ms, late periods ([0-9.]+) %")
EXECUTORS = ("fast", "events")


class Prober:
    """Calls ``/ftc_controller/get_state`` every ``period`` s in a thread; the answer times."""

    def __init__(self, period: float = 0.05) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        from ftc_control.nodes.lifecycle_client import LifecycleClient
        self.ctx = Context()
        rclpy.init(context=self.ctx, args=[])
        self.node = rclpy.create_node("bench_executor_prober", context=self.ctx)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.client = LifecycleClient(self.node, self.executor, "/ftc_controller")
        self.period = period
        self.times: list[float] = []
        self.failed = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        self.client.wait(60.0)
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            t0 = time.perf_counter()
            try:
                self.client.state(timeout=2.0)
                self.times.append(time.perf_counter() - t0)
            except Exception:   # noqa: BLE001 - counted
                self.failed += 1
            self._stop.wait(self.period)

    def stop(self) -> tuple[float, float, int, int]:
        """(median ms, p99 ms, answers, failures)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        t = np.asarray(self.times) * 1e3
        out = (float(np.median(t)) if t.size else float("nan"),
               float(np.percentile(t, 99)) if t.size else float("nan"), int(t.size),
               self.failed)
        self.times, self.failed, self._stop = [], 0, threading.Event()
        return out

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=0)
        self.node.destroy_node()
        self.ctx.try_shutdown()


def run_once(executor: str, scenario: str, mode: str, duration: float, logdir: Path,
             prober: Prober | None, baseline: str | None = None) -> tuple[str, tuple | None]:
    env = dict(os.environ, FTC_EXECUTOR="fast" if executor == "plain" else executor)
    if executor == "plain":
        assert baseline is not None
        env["PYTHONPATH"] = baseline + os.pathsep + env.get("PYTHONPATH", "")
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    ros = ["--ros-args", "--params-file", str(scenario_path(scenario)), "-p",
           f"timing_mode:={mode}"]
    probe = None
    with Graph(logdir, env) as g:
        g.start("velocity_observer", MODS["velocity_observer"], ros)
        g.start("ftc_controller", MODS["ftc_controller"], ros)
        if prober is not None:
            prober.start()
        time.sleep(2.0)
        g.start("plant_simulator", MODS["plant_simulator"],
                ros + ["-p", f"max_duration:={float(duration)}"])
        status = g.wait("plant_simulator", timeout=duration * 20 + 90)
        if prober is not None:
            probe = prober.stop()
        log = g.nodes["plant_simulator"].log_path.read_text()
        g.stop()
    if status != 0:
        raise SystemExit(f"plant_simulator ({executor}, {mode}) failed ({status}):\n"
                         f"{log[-2000:]}")
    return log, probe


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="oftc1")
    ap.add_argument("--duration", type=float, default=3.0, help="simulated s per run")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", metavar="FILE", help="also write the raw figures here")
    ap.add_argument("--modes", nargs="+", choices=("lockstep", "realtime"),
                    default=["lockstep", "realtime"])
    ap.add_argument("--baseline", metavar="DIR",
                    help="a source tree of the package before issue 26: adds the set-up "
                         "'plain' (its plain nodes; no lifecycle services, so no probe)")
    args = ap.parse_args()
    os.environ.setdefault("ROS_DOMAIN_ID", "122")
    prober = Prober()
    setups = EXECUTORS + (("plain",) if args.baseline else ())
    raw: dict[str, dict[str, list[float]]] = {e: {} for e in setups}
    tmp = Path(tempfile.mkdtemp(prefix="bench_executor_"))
    try:
        for rep in range(args.repeat):
            for ex in setups:
                r = raw[ex]
                if "lockstep" in args.modes:
                    log, _ = run_once(ex, args.scenario, "lockstep", args.duration,
                                      tmp / f"{rep}_{ex}_ls", None, args.baseline)
                    m = RATE.search(log)
                    r.setdefault("lockstep_steps_per_s", []).append(
                        float(m.group(1)) if m else float("nan"))
                if "realtime" not in args.modes:
                    print(f"run {rep + 1}/{args.repeat} {ex:6s}: " + ", ".join(
                        f"{k} {v[-1]:.4g}" for k, v in r.items()), file=sys.stderr, flush=True)
                    continue
                log, probe = run_once(ex, args.scenario, "realtime", args.duration,
                                      tmp / f"{rep}_{ex}_rt",
                                      None if ex == "plain" else prober, args.baseline)
                m = LATENCY.search(log)
                r.setdefault("realtime_p50_ms", []).append(float(m.group(1)) if m else np.nan)
                r.setdefault("realtime_p99_ms", []).append(float(m.group(2)) if m else np.nan)
                r.setdefault("realtime_late_pct", []).append(float(m.group(3)) if m else np.nan)
                probe = probe or (float("nan"), float("nan"), 0, 0)
                r.setdefault("get_state_median_ms", []).append(probe[0])
                r.setdefault("get_state_p99_ms", []).append(probe[1])
                r.setdefault("get_state_answers", []).append(probe[2])
                r.setdefault("get_state_failures", []).append(probe[3])
                print(f"run {rep + 1}/{args.repeat} {ex:6s}: " + ", ".join(
                    f"{k} {v[-1]:.4g}" for k, v in r.items()), file=sys.stderr, flush=True)
    finally:
        prober.close()
    print(f"\n{args.repeat} interleaved runs per executor, {args.scenario}, "
          f"{args.duration:g} s simulated each; medians (shared, loaded machine: see the "
          "spread in the runs above)")
    keys = list(raw["fast"])
    others = [s for s in setups if s != "fast"]
    print(f"{'figure':24s} {'fast':>10s} " + " ".join(f"{s:>10s} {s + '/fast':>12s}"
                                                     for s in others))
    summary: dict[str, dict[str, float]] = {}
    for k in keys:
        f = statistics.median(raw["fast"][k])
        summary[k] = {"fast": f}
        cells = []
        for s in others:
            v = statistics.median(raw[s][k])
            summary[k][s] = v
            summary[k][f"{s}/fast"] = v / f if f else float("nan")
            cells.append(f"{v:10.4g} {summary[k][f'{s}/fast']:12.3f}")
        print(f"{k:24s} {f:10.4g} " + " ".join(cells))
    if args.json:
        Path(args.json).write_text(json.dumps({"raw": raw, "median": summary}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
