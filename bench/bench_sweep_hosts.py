"""``ftc sweep`` on a Dask cluster across network links (issue 25), on this machine.

Hosts are network namespaces joined by a bridge (tools/hosts.py): ``sched`` runs ``dask
scheduler``, ``w1`` and ``w2`` each a ``dask worker`` (one process, one thread, no nanny: a
killed worker stays dead), ``client`` runs ``ftc sweep --scheduler tcp://<sched>:8786``.
Everything between them crosses the veth links (TCP).

``kill``
    a sweep of ``--runs-total`` (>= 2,000) short runs across the hosts; when about half of
    the rows are in runs.csv, worker w1 is killed with SIGKILL. Shown: the study completes
    with every run once; then the same study with no options (an in-process LocalCluster,
    in the root namespace) gives runs.csv byte for byte (row for row).
``rate``
    the same study on 1 worker and on 2 workers, interleaved (1, 2, 1, 2, ...), the rate
    from each sweep's engine (runs / wall of its map, the cluster up and every worker warm:
    ``engine.warm`` run on each, so that a new worker's imports and kernel loading are not
    in the window): the ratio of the medians, target >= 1.8x. The machine's two cores are
    shared with other work (the load average is printed). Per worker, the time inside tasks
    over the wall time (busy: what the scheduler and the client leave idle) and its CPU time
    over the wall time (the share of a core it got: what the other work takes) say where
    a shortfall comes from; the rate per core obtained (rate / share) separates the load out.

Needs root (network namespaces); the namespaces (``w25-<net>-*``) and their veth links are
removed at exit.

    sudo .venv/bin/python bench/bench_sweep_hosts.py [--only kill,rate] [--net 125]
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from statistics import median
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))
from hosts import Hosts, can_make_hosts  # noqa: E402

BIN = Path(sys.executable).parent
PARAMS = str(ROOT / "config" / "oftc1.yaml")


def grid_args(total: int, duration: float) -> list[str]:
    """A 10 x 2 grid times total / 20 plants per point."""
    alphas = ",".join(f"{a:.2f}" for a in (0.55, 0.6, 0.65, 0.7, 0.75, 0.8, 0.85, 0.9, 0.95,
                                          0.99))
    return ["--params", PARAMS, "--grid", f"ftc_controller:alpha={alphas}",
            "--grid", "rate_hz=500.0,1000.0", "--runs", str(max(1, total // 20)),
            "--duration", f"{duration:g}", "--transient", f"{duration / 3:g}"]


class Cluster:
    """A scheduler and workers, each in its own host."""

    def __init__(self, hosts: Hosts, logdir: Path) -> None:
        self.h = hosts
        self.logdir = logdir
        self.addr = f"tcp://{hosts.address('sched')}:8786"
        self.procs: dict[str, subprocess.Popen] = {}
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.env = env
        self.start("sched", [str(BIN / "dask"), "scheduler", "--host", hosts.address("sched"),
                             "--port", "8786", "--no-dashboard"])

    def start(self, name: str, argv: list[str]) -> None:
        log = (self.logdir / f"{name}.log").open("w")
        self.procs[name] = subprocess.Popen(self.h.command(name, argv), env=self.env,
                                            stdout=log, stderr=subprocess.STDOUT,
                                            start_new_session=True)

    def worker(self, name: str) -> None:
        self.start(name, [str(BIN / "dask"), "worker", self.addr, "--nthreads", "1",
                          "--nworkers", "1", "--no-nanny", "--host", self.h.address(name),
                          "--name", name, "--no-dashboard"])

    def wait_workers(self, n: int) -> None:
        """Until the scheduler has ``n`` workers, each with the kernels loaded (warm)."""
        code = (f"from distributed import Client; c = Client({self.addr!r}, timeout=20); "
                f"c.wait_for_workers({n}, timeout=120); "
                f"import time; t = time.time()\n"
                f"while len(c.scheduler_info()['workers']) != {n} and time.time() < t + 60: "
                f"time.sleep(0.2)\n"
                f"from ftc_control.cluster.engine import warm\n"
                f"c.run(warm)\n"
                f"print(len(c.scheduler_info()['workers']))")
        out = subprocess.run(self.h.command("client", [sys.executable, "-c", code]),
                             capture_output=True, text=True, env=self.env, timeout=200)
        if out.stdout.strip() != str(n):
            raise RuntimeError(f"expected {n} workers, got {out.stdout!r} {out.stderr[-500:]}")

    def stop(self, name: str, sig: int = signal.SIGTERM) -> None:
        p = self.procs.pop(name, None)
        if p is not None and p.poll() is None:
            os.kill(p.pid, sig)     # ip netns exec execs the command: this is dask's pid
            try:
                p.wait(20)
            except subprocess.TimeoutExpired:
                os.kill(p.pid, signal.SIGKILL)
                p.wait()

    def close(self) -> None:
        for name in list(self.procs):
            self.stop(name)


def sweep_in_client(h: Hosts, addr: str, out: Path, extra: list[str]) -> subprocess.Popen:
    return subprocess.Popen(h.command("client", [str(BIN / "ftc"), "sweep", *extra,
                                                 "--scheduler", addr, "--output", str(out)]),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def rows_in(path: Path) -> int:
    try:
        return max(0, len(path.read_text().splitlines()) - 1)
    except FileNotFoundError:
        return 0


def kill_case(h: Hosts, tmp: Path, total: int, duration: float) -> dict[str, Any]:
    c = Cluster(h, tmp)
    try:
        c.worker("w1")
        c.worker("w2")
        c.wait_workers(2)
        out = tmp / "distributed"
        args = grid_args(total, duration)
        t0 = time.monotonic()
        proc = sweep_in_client(h, c.addr, out, args)
        killed_at = None
        while proc.poll() is None:
            n = rows_in(out / "runs.csv")
            if killed_at is None and n >= total // 2:
                c.stop("w1", signal.SIGKILL)
                killed_at = n
            time.sleep(0.05)
        _, err = proc.communicate()
        wall = time.monotonic() - t0
        if proc.returncode != 0:
            raise RuntimeError(f"sweep across hosts failed: {err[-2000:]}")
    finally:
        c.close()
    lines = (out / "runs.csv").read_text().splitlines()[1:]
    runs = [int(x.split(",", 1)[0]) for x in lines]
    eng = json.loads((out / "sweep.json").read_text())["engine"]
    local = tmp / "local"
    t1 = time.monotonic()
    subprocess.run([str(BIN / "ftc"), "sweep", *args, "--output", str(local), "--quiet"],
                   check=True)
    local_wall = time.monotonic() - t1
    same = (out / "runs.csv").read_bytes() == (local / "runs.csv").read_bytes()
    failed = sum(1 for x in lines if ",failed," in x)
    return {"runs": len(runs), "every_run_once": sorted(runs) == list(range(total)),
            "killed_w1_at_rows": killed_at, "resubmitted_batches": eng["resubmitted"],
            "tasks": eng["tasks"], "largest_batch": eng["largest_batch"], "failed": failed,
            "wall_s": round(wall, 1), "local_wall_s": round(local_wall, 1),
            "equal_to_local_row_for_row": same,
            "runs_csv_bytes": (out / "runs.csv").stat().st_size}


def rate_case(h: Hosts, tmp: Path, total: int, duration: float, rounds: int
              ) -> dict[str, Any]:
    c = Cluster(h, tmp)
    rates: dict[int, list[float]] = {1: [], 2: []}
    shares: dict[int, list[float]] = {1: [], 2: []}
    busy: dict[int, list[float]] = {1: [], 2: []}
    loads = []
    try:
        c.worker("w1")
        c.wait_workers(1)
        args = grid_args(total, duration)
        for r in range(rounds):
            for n in (1, 2):
                if n == 2 and "w2" not in c.procs:
                    c.worker("w2")
                if n == 1 and "w2" in c.procs:
                    c.stop("w2")
                c.wait_workers(n)
                out = tmp / f"rate_{r}_{n}"
                loads.append(os.getloadavg()[0])
                proc = sweep_in_client(h, c.addr, out, [*args, "--quiet"])
                _, err = proc.communicate()
                if proc.returncode != 0:
                    raise RuntimeError(err[-2000:])
                eng = json.loads((out / "sweep.json").read_text())["engine"]
                rates[n].append(eng["runs"] / eng["wall_s"])
                shares[n].append(eng["cpu_s"] / (eng["wall_s"] * n))
                busy[n].append(eng["compute_s"] / (eng["wall_s"] * n))
                print(f"  round {r}: {n} worker(s): {rates[n][-1]:.1f} runs/s, each worker "
                      f"inside a task {100 * busy[n][-1]:.0f} % of the time and on a core "
                      f"{100 * shares[n][-1]:.0f} % (load average {loads[-1]:.1f})",
                      flush=True)
    finally:
        c.close()
    ratio = median(rates[2]) / median(rates[1])
    return {"runs_per_study": total, "duration_s": duration,
            "rates_1_worker": [round(x, 2) for x in rates[1]],
            "rates_2_workers": [round(x, 2) for x in rates[2]],
            "ratio_of_medians": round(ratio, 3), "target": 1.8,
            "busy_1_worker": [round(x, 3) for x in busy[1]],
            "busy_2_workers": [round(x, 3) for x in busy[2]],
            "core_share_1_worker": [round(x, 3) for x in shares[1]],
            "core_share_2_workers": [round(x, 3) for x in shares[2]],
            "ratio_per_core_obtained": round(
                median([r / s for r, s in zip(rates[2], shares[2])])
                / median([r / s for r, s in zip(rates[1], shares[1])]), 3),
            "met": ratio >= 1.8, "load_average_1min": [round(x, 1) for x in loads]}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", default="kill,rate")
    ap.add_argument("--net", type=int, default=125)
    ap.add_argument("--runs-total", type=int, default=2000)
    ap.add_argument("--duration", type=float, default=0.3)
    ap.add_argument("--rate-runs", type=int, default=600)
    ap.add_argument("--rate-duration", type=float, default=1.0)
    ap.add_argument("--rounds", type=int, default=4)
    ap.add_argument("--output", help="write the results as JSON here")
    args = ap.parse_args()
    ok, why = can_make_hosts()
    if not ok:
        print(f"bench_sweep_hosts: skipped: {why}")
        return 0
    os.environ.setdefault("ROS_DOMAIN_ID", "106")
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    results: dict[str, Any] = {"cores": os.cpu_count()}
    with tempfile.TemporaryDirectory(prefix="w25sweep") as tmpd, \
            Hosts(["sched", "w1", "w2", "client"], args.net, prefix="w25-") as h:
        tmp = Path(tmpd)
        if "kill" in args.only:
            res = kill_case(h, tmp, args.runs_total, args.duration)
            results["kill"] = res
            print(f"kill: {res}", flush=True)
        if "rate" in args.only:
            res = rate_case(h, tmp, args.rate_runs, args.rate_duration, args.rounds)
            results["rate"] = res
            print(f"rate: {res}", flush=True)
    if args.output:
        Path(args.output).write_text(json.dumps(results, indent=1))
    bad = (("kill" in results and not (results["kill"]["every_run_once"]
                                       and results["kill"]["equal_to_local_row_for_row"]))
           or ("rate" in results and not results["rate"]["met"]))
    return 1 if bad else 0


if __name__ == "__main__":
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    sys.exit(main())
