"""The realtime 1 kHz loop with ``ftc view`` attached against without it (issue 27).

Starts velocity_observer, ftc_controller and plant_simulator as three processes in
``timing_mode: realtime`` and reads what the plant measures itself (the share of periods
whose torque arrived after the next step began, p50 and p99 latency). Two set-ups,
interleaved run by run so that a change in the machine's load hits both alike:

``none``
    the three nodes alone;
``view``
    the same with ``ftc view`` running (its default niceness) and a Foxglove WebSocket client
    in this process subscribed to every channel it advertises, ``/tf`` included (the worst
    case: every topic of the loop subscribed and sent on at 1 kHz). The client counts what
    it receives without decoding it.

The claim of the issue: the late share with the view stays within 10 % of the share without
it (on a loaded shared machine the run-to-run spread of the share alone can be larger; the
medians and every run are printed).

    ROS_DOMAIN_ID=126 python bench/bench_view.py [--duration 5] [--repeat 3]
        [--scenario oftc1]
"""
from __future__ import annotations

import argparse
import asyncio
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import yaml

from ftc_control.cli.launch import Graph
from ftc_control.core.simulation.scenario import scenario_path

MODS = {n: f"ftc_control.nodes.{n}" for n in ("velocity_observer", "ftc_controller",
                                             "plant_simulator")}
LATENCY = re.compile(r"loop latency p50 ([0-9.]+) ms, p99 ([0-9.]+) ms, late periods ([0-9.]+) %")
#: foxglove-sdk 0.30's WebSocket subprotocol.
SUBPROTOCOL = "foxglove.sdk.v1"


class Client:
    """A Foxglove WebSocket client in a thread: subscribes to every advertised channel."""

    def __init__(self, port: int, watch: list[str] | None = None) -> None:
        self.port = port
        self.watch = watch
        self.counts: dict[str, int] = {}
        self.stop = threading.Event()
        self.error: BaseException | None = None
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        try:
            asyncio.run(self._main())
        except BaseException as exc:  # noqa: BLE001 - reported by the bench
            self.error = exc

    async def _main(self) -> None:
        import websockets

        async with websockets.connect(f"ws://127.0.0.1:{self.port}",
                                      subprotocols=[SUBPROTOCOL], proxy=None,
                                      max_size=None) as ws:
            topics: dict[int, str] = {}
            subscribed: set[int] = set()
            next_id = 0
            while not self.stop.is_set():
                try:
                    frame = await asyncio.wait_for(ws.recv(), 0.2)
                except asyncio.TimeoutError:
                    continue
                if isinstance(frame, str):
                    msg = json.loads(frame)
                    if msg.get("op") == "advertise":
                        subs = []
                        for c in msg["channels"]:
                            if (self.watch and c["topic"] not in self.watch) or \
                                    c["id"] in subscribed:
                                continue
                            subscribed.add(c["id"])
                            topics[next_id] = c["topic"]
                            subs.append({"id": next_id, "channelId": c["id"]})
                            next_id += 1
                        if subs:
                            await ws.send(json.dumps({"op": "subscribe",
                                                      "subscriptions": subs}))
                elif frame[0] == 1:
                    topic = topics.get(int.from_bytes(frame[1:5], "little"), "?")
                    self.counts[topic] = self.counts.get(topic, 0) + 1

    def close(self) -> dict[str, int]:
        self.stop.set()
        self.thread.join(5)
        return self.counts


def start_view(env: dict, extra: list[str]) -> tuple[subprocess.Popen, int]:
    proc = subprocess.Popen([sys.executable, "-m", "ftc_control.cli.view", "--port", "0",
                             *extra],
                            env=env, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True)
    line = proc.stderr.readline()
    m = re.search(r"ws://127\.0\.0\.1:(\d+)", line)
    if m is None:
        proc.kill()
        raise SystemExit(f"ftc view did not start: {line}")
    said: list[str] = []
    threading.Thread(target=lambda: said.extend(proc.stderr), daemon=True).start()
    proc.said = said   # type: ignore[attr-defined]   # what it logs: warnings are reported
    return proc, int(m.group(1))


def run_once(params: Path, duration: float, logdir: Path, view: bool,
             extra: list[str] | None = None, watch: list[str] | None = None
             ) -> tuple[tuple[float, float, float], dict[str, int]]:
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    ros = ["--ros-args", "--params-file", str(params)]
    proc = client = None
    counts: dict[str, int] = {}
    try:
        if view:
            proc, port = start_view(env, extra or [])
            client = Client(port, watch)
        with Graph(logdir, env) as g:
            g.start("velocity_observer", MODS["velocity_observer"], ros)
            g.start("ftc_controller", MODS["ftc_controller"], ros)
            time.sleep(2.0)
            g.start("plant_simulator", MODS["plant_simulator"],
                    ros + ["-p", f"max_duration:={float(duration)}"])
            status = g.wait("plant_simulator", timeout=duration * 20 + 60)
            log = g.nodes["plant_simulator"].log_path.read_text()
            g.stop()
    finally:
        if client is not None:
            counts = client.close()
            if client.error is not None:
                print(f"warning: the WebSocket client failed: {client.error!r}",
                      file=sys.stderr)
        if proc is not None:
            proc.terminate()
            proc.wait(20)
            for line in proc.said:
                if "WARN" in line or "rror" in line:
                    print(f"  ftc view: {line.rstrip()}", file=sys.stderr)
    if status != 0:
        raise SystemExit(f"plant_simulator failed ({status}):\n{log[-2000:]}")
    m = LATENCY.search(log)
    if m is None:
        raise SystemExit(f"no latency report in the plant's log:\n{log[-2000:]}")
    return tuple(float(x) for x in m.groups()), counts  # type: ignore[return-value]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="oftc1")
    ap.add_argument("--duration", type=float, default=5.0)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--watch", nargs="+", metavar="TOPIC",
                    help="the client subscribes to these channels only (default: all)")
    ap.add_argument("--view-args", default="", metavar="ARGS",
                    help="more options of ftc view, e.g. '--reliable'")
    args = ap.parse_args()
    os.environ.setdefault("ROS_DOMAIN_ID", "126")
    rows: dict[str, list[tuple[float, float, float]]] = {"none": [], "view": []}
    with tempfile.TemporaryDirectory() as tmp:
        doc = yaml.safe_load(scenario_path(args.scenario).read_text())
        doc["/**"]["ros__parameters"]["timing_mode"] = "realtime"
        params = Path(tmp) / "params.yaml"
        params.write_text(yaml.safe_dump(doc))
        for i in range(args.repeat):
            for setup in ("none", "view"):
                lat, counts = run_once(params, args.duration, Path(tmp) / f"{setup}-{i}",
                                       setup == "view", args.view_args.split(), args.watch)
                rows[setup].append(lat)
                seen = (f", the client got {sum(counts.values())} messages "
                        f"({counts.get('/tf', 0)} /tf, "
                        f"{counts.get('/plant/ground_truth', 0)} /plant/ground_truth)"
                        if setup == "view" else "")
                print(f"  run {i + 1}/{args.repeat} {setup}: p50 {lat[0]:.3f} ms, p99 "
                      f"{lat[1]:.3f} ms, late {lat[2]:.2f} %{seen}", file=sys.stderr, flush=True)
    print(f"scenario {args.scenario}, realtime 1 kHz, {args.duration:g} s per run, "
          f"{args.repeat} runs per set-up, interleaved; view {args.view_args or 'default'}, "
          f"watching {' '.join(args.watch) if args.watch else 'every channel'}; load average "
          f"{os.getloadavg()[0]:.2f}, {os.cpu_count()} cores")
    late = {}
    for setup, r in rows.items():
        late[setup] = statistics.median(x[2] for x in r)
        each = "; ".join(f"{a:.3f}/{b:.3f} ms {c:.2f} %" for a, b, c in r)
        print(f"  {setup:>4}: median late {late[setup]:.2f} %, p50 "
              f"{statistics.median(x[0] for x in r):.3f} ms, p99 "
              f"{statistics.median(x[1] for x in r):.3f} ms [runs: {each}]")
    if late["none"] > 0:
        print(f"  late share with the view / without: {late['view'] / late['none']:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
