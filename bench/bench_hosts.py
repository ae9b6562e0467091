"""The loop across a network link (issue 13): hosts as network namespaces (tools/hosts.py).

Host ``plant`` runs plant_simulator, ``ctl`` the velocity_observer and ftc_controller, ``rec``
the bag_recorder; they talk DDS over veth links on a bridge (SUBNET discovery, UDPv4 only).
In one run, interleaved with the same graph on loopback:

``lockstep``
    steps per second across the link and on loopback, and whether the run across the link
    equals ``ftc sim`` of the same file (1e-9, every sample of the bag);
``realtime``
    the plant's loop latency (p50, p99, share of late periods) across the link, on loopback,
    and with the controller's link limited to 1 Mbit/s (``tc ... tbf``);
``faults``
    the controller's link taken down for 0.5 s and for 3 s while the realtime loop runs: the
    time from link down to the plant's safe torque, from link up to the loop tracking again
    (the error back in the band it had before the cut), and what the bag holds.

Needs root (it makes network namespaces); everything it makes is removed at exit.

    sudo ROS_DOMAIN_ID=160 .venv/bin/python bench/bench_hosts.py [--scenario oftc1]
        [--only lockstep,realtime,faults] [--output runs/bench_hosts]
"""
from __future__ import annotations

import argparse
import json
import os
import re
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))
from hosts import Hosts, can_make_hosts, host_env  # noqa: E402

from ftc_control.cli.launch import Graph  # noqa: E402
from ftc_control.core.simulation.scenario import (build_node_objects, load_scenario, scenario_path)  # noqa: E402
from ftc_control.core.simulation.closed_loop import simulate  # noqa: E402

MODS = {n: f"ftc_control.nodes.{n}" for n in ("velocity_observer", "ftc_controller",
                                             "plant_simulator", "bag_recorder")}
RATE = re.compile(r"([0-9.]+) steps/s")
LATENCY = re.compile(r"loop latency p50 ([0-9.]+) ms, p99 ([0-9.]+) ms, late periods "
                     r"([0-9.]+) %")
STOP = re.compile(r"no torque command for [0-9.]+ s .* at t = ([0-9.]+) s")
BACK = re.compile(r"commands are back after ([0-9.]+) s")
EXCLUDE = r"(^|/)(rosout|parameter_events)$"


def read_bag(path: Path) -> dict[str, list[tuple[int, int, Any]]]:
    """topic -> [(receive time ns, header stamp ns, message)], with rosbags (an independent
    reader of what the recorder wrote)."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    out: dict[str, list[tuple[int, int, Any]]] = {}
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        for con, t, raw in reader.messages():
            msg = reader.deserialize(raw, con.msgtype)
            header = getattr(msg, "header", None)
            stamp = (header.stamp.sec * 10**9 + header.stamp.nanosec) if header else -1
            out.setdefault(con.topic, []).append((t, stamp, msg))
    return out


def stamp_gaps(rows: list[tuple[int, int, Any]], period_ns: int) -> list[tuple[float, float]]:
    """Runs of missing samples in a stream of stamps: (first missing, last missing) in s."""
    s = np.unique([r[1] for r in rows if r[1] >= 0])
    d = np.diff(s)
    return [(float(s[i] + period_ns) * 1e-9, float(s[i + 1] - period_ns) * 1e-9)
            for i in np.nonzero(d > 1.5 * period_ns)[0]]


class Rig:
    """One graph: on three hosts, or on loopback (``hosts=None``)."""

    def __init__(self, hosts: Hosts | None, domain: int, logdir: Path, params: str) -> None:
        self.hosts = hosts
        self.params = params
        self.logdir = logdir
        env = host_env(domain=domain) if hosts else dict(os.environ, ROS_DOMAIN_ID=str(domain),
                                                         ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
        self.graph = Graph(logdir, env)

    def _on(self, host: str) -> list[str] | None:
        return self.hosts.command(host, []) if self.hosts else None

    def start(self, mode: str, duration: float, record: bool, extra: list[str] = ()) -> None:
        ros = ["--ros-args", "--params-file", self.params, "-p", f"timing_mode:={mode}",
               *extra]
        wait = []
        if record:
            self.bag = self.logdir / "bag"
            self.graph.start("bag_recorder", MODS["bag_recorder"],
                             ["-o", str(self.bag), "--exclude", EXCLUDE], prefix=self._on("rec"))
            wait.append("bag_recorder")
        for n in ("velocity_observer", "ftc_controller"):
            self.graph.start(n, MODS[n], ros, prefix=self._on("ctl"))
        time.sleep(3.0)   # discovery across hosts
        wait.append("velocity_observer@joint_states")
        self.graph.start("plant_simulator", MODS["plant_simulator"],
                         ros + ["-p", f"max_duration:={duration}",
                                "-p", f"wait_for_nodes:=[{','.join(wait)}]"],
                         prefix=self._on("plant"))

    def finish(self, timeout: float) -> dict[str, int]:
        status = self.graph.wait("plant_simulator", timeout)
        if status is None:
            raise RuntimeError(f"plant did not finish:\n{self.graph.nodes['plant_simulator'].tail()}")
        codes = self.graph.stop()
        return codes

    def plant_log(self) -> str:
        return (self.logdir / "plant_simulator.log").read_text()


def lockstep(hosts: Hosts, domain: int, out: Path, params: str, duration: float,
             repeat: int) -> dict[str, Any]:
    rates: dict[str, list[float]] = {"link": [], "loopback": []}
    equal = None
    for i in range(repeat):
        for where in ("link", "loopback"):
            rig = Rig(hosts if where == "link" else None, domain, out / f"lockstep_{where}_{i}",
                      params)
            record = where == "link" and i == 0
            rig.start("lockstep", duration, record)
            codes = rig.finish(duration * 30 + 60)
            m = RATE.search(rig.plant_log())
            rates[where].append(float(m.group(1)) if m else float("nan"))
            print(f"  lockstep {where} run {i + 1}: {rates[where][-1]:.0f} steps/s, exit {codes}")
            if record:
                equal = compare_with_sim(rig.bag, params, duration)
    return {"steps_per_s": rates, "max_difference_to_ftc_sim": equal}


def compare_with_sim(bag: Path, params: str, duration: float) -> float:
    """Largest difference of the bag's ground truth, estimate and torque to ``ftc sim``."""
    ref = simulate(load_scenario(params), duration)
    rows = read_bag(bag)
    worst = 0.0
    for topic, field, want in (("/plant/ground_truth", "position", ref.q),
                               ("/plant/ground_truth", "velocity", ref.v),
                               ("/velocity_observer/joint_states", "velocity", ref.p2),
                               ("/ftc_controller/torque", "effort", ref.tau)):
        got = {s: np.asarray(getattr(m, field)) for _, s, m in rows[topic]}
        if set(ref.stamp_ns.tolist()) - set(got) and topic != "/ftc_controller/torque":
            return float("inf")
        for k, s in enumerate(ref.stamp_ns.tolist()):
            if s in got and (topic != "/ftc_controller/torque" or k + 1 < len(ref.stamp_ns)):
                worst = max(worst, float(np.max(np.abs(got[s] - want[k]))))
    return worst


def realtime(hosts: Hosts, domain: int, out: Path, params: str, duration: float,
             repeat: int) -> dict[str, Any]:
    res: dict[str, list[list[float]]] = {"link": [], "loopback": [], "link_1mbit": []}
    for i in range(repeat):
        for where in res:
            if where == "link_1mbit":
                hosts.limit("ctl", "1mbit")
            try:
                rig = Rig(None if where == "loopback" else hosts, domain,
                          out / f"realtime_{where}_{i}", params)
                rig.start("realtime", duration, record=False)
                codes = rig.finish(duration * 5 + 60)
            finally:
                if where == "link_1mbit":
                    hosts.unlimit("ctl")
            m = LATENCY.search(rig.plant_log())
            row = [float(x) for x in m.groups()] if m else [float("nan")] * 3
            res[where].append(row)
            outages = rig.plant_log().count("no torque command for")
            print(f"  realtime {where} run {i + 1}: p50 {row[0]:.3f} ms, p99 {row[1]:.3f} ms, "
                  f"late {row[2]:.2f} %, {outages} outages, exit {codes}")
    return {k: {"p50_ms": [r[0] for r in v], "p99_ms": [r[1] for r in v],
                "late_percent": [r[2] for r in v]} for k, v in res.items()}


def faults(hosts: Hosts, domain: int, out: Path, params: str,
           cuts: tuple[float, ...]) -> dict[str, Any]:
    sc = load_scenario(params)
    ref = build_node_objects("ftc_controller", sc.params["ftc_controller"])["reference"]
    period = int(round(1e9 / sc.params["plant_simulator"]["rate_hz"]))
    results = {}
    for cut in cuts:
        rig = Rig(hosts, domain, out / f"fault_{cut:g}s", params)
        duration = 4.0 + cut + 4.0
        rig.start("realtime", duration, record=True)
        # the plant's clock starts once the recorder and the observer listen (discovery across
        # hosts: 1-3 s): cut some 3 s into the run (the bag tells the exact times)
        time.sleep(6.0)
        down_wall = time.time()
        hosts.cut("ctl", cut)
        up_wall = time.time()
        codes = rig.finish(duration * 5 + 60)
        text = rig.plant_log()
        rows = read_bag(rig.bag)
        gt = rows["/plant/ground_truth"]
        # sim time <-> receive time (the recorder's clock), from the ground truth stream,
        # which does not cross the controller's link
        rt = np.array([r[0] for r in gt]) * 1e-9
        st = np.array([r[1] for r in gt]) * 1e-9
        m = STOP.search(text)
        stop_t = float(m.group(1)) if m else float("nan")
        stop_rx = float(np.interp(stop_t, st, rt))
        q = np.array([r[2].position for r in gt])
        qd = np.array([ref(float(t))[0] for t in st])
        err = np.abs(q - qd).max(axis=1)
        before = (rt < down_wall) & (st > 1.0)
        band = max(2.0 * float(err[before].max()), 0.005)
        after = rt > up_wall
        ok = err <= band
        recovered = float("nan")
        for k in np.nonzero(after & ok)[0]:
            hold = (st >= st[k]) & (st <= st[k] + 0.1)
            if ok[hold].all():
                recovered = float(rt[k] - up_wall)
                break
        q_stop = q[np.argmin(np.abs(st - stop_t))] if m else q[0]
        during = (st >= stop_t) & (rt <= up_wall)
        excursion = float(np.abs(q[during] - q_stop).max()) if during.any() else float("nan")
        bag = {t: {"messages": len(v), "gaps_s": [(round(a, 3), round(b, 3))
                                                  for a, b in stamp_gaps(v, period)]}
               for t, v in rows.items() if t != "/plant/loop_latency"}
        results[f"{cut:g}s"] = {
            "link_down_to_safe_torque_s": stop_rx - down_wall,
            "link_up_to_tracking_s": recovered, "tracking_band_rad": band,
            "excursion_during_stop_rad": excursion,
            "plant_says_commands_back_after_s": float(BACK.search(text).group(1))
            if BACK.search(text) else None,
            "exit_codes": codes, "bag": bag,
            "recorder_summary": (rig.logdir / "bag_recorder.log").read_text().splitlines()[-3:]}
        r = results[f"{cut:g}s"]
        print(f"  fault {cut:g} s: safe torque {1e3 * r['link_down_to_safe_torque_s']:.0f} ms "
              f"after link down; tracking again {r['link_up_to_tracking_s']:.3f} s after link "
              f"up (band {band:.4f} rad); excursion {excursion:.4f} rad; exit {codes}")
        for t, b in bag.items():
            print(f"    {t}: {b['messages']} messages, gaps {b['gaps_s']}")
    return results


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="oftc1")
    ap.add_argument("--only", default="lockstep,realtime,faults")
    ap.add_argument("--duration", type=float, default=5.0)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--output", default="runs/bench_hosts")
    ap.add_argument("--net", type=int, default=81)
    args = ap.parse_args()
    ok, why = can_make_hosts()
    if not ok:
        print(f"bench_hosts: cannot run: {why}", file=sys.stderr)
        return 2
    domain = int(os.environ.get("ROS_DOMAIN_ID", "160"))
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    params = str(scenario_path(args.scenario))
    only = set(args.only.split(","))
    print(f"scenario {args.scenario}, load average {os.getloadavg()[0]:.2f}, "
          f"{os.cpu_count()} cores")
    doc: dict[str, Any] = {"scenario": args.scenario}
    with Hosts(["plant", "ctl", "rec"], args.net) as hosts:
        if "lockstep" in only:
            doc["lockstep"] = lockstep(hosts, domain, out, params, args.duration, args.repeat)
        if "realtime" in only:
            doc["realtime"] = realtime(hosts, domain, out, params, args.duration, args.repeat)
        if "faults" in only:
            doc["faults"] = faults(hosts, domain, out, params, (0.5, 3.0))
    (out / "bench_hosts.json").write_text(json.dumps(doc, indent=2, default=str))
    print(f"wrote {out / 'bench_hosts.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
