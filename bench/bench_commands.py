"""What a user waits for, end to end (issue 20): ``ftc sim`` of the paper's OFTC1 over 30 s and
of the Panda over 5 s (bag and report included), and ``ftc demo`` (the four scenarios and the
report), each as a new process from its start to its exit.

With ``--before DIR`` (a checkout of another commit, e.g. ``git worktree add /tmp/before
80c0d09``) the same commands run with that code too, interleaved with this one's, so that both
are measured in the same minutes of a machine whose speed changes.

Usage::

    .venv/bin/python bench/bench_commands.py [--before DIR] [--repeat 2] [--only sim_oftc1 ...]

Sets ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and a ROS_DOMAIN_ID of its own (default 57).
Beside the wall time (what the targets are about) each run's CPU time is given: the command
and every process it started and waited for (``resource.getrusage(RUSAGE_CHILDREN)``), which
a shared machine's other load does not inflate.
"""
from __future__ import annotations

import argparse
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: name -> (command words after ``ftc``, simulated seconds, target in x real time or seconds)
COMMANDS = {
    "sim_oftc1": (["sim", "--params", "config/oftc1.yaml", "--duration", "30"], 30.0,
                  "x", 12.0),
    "sim_panda": (["sim", "--params", "config/panda_oftc1.yaml", "--duration", "5"], 5.0,
                  "x", 2.0),
    "demo": (["demo"], 12.0, "s", 30.0),
}


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def run_once(code: Path, words: list[str], out: Path, env: dict[str, str]
             ) -> tuple[float, float]:
    """(wall s, CPU s) from the start of ``python -m ftc_control.cli.main WORDS --output OUT``
    to its exit, run in ``code`` with that checkout's package first on the path."""
    run_env = dict(env, PYTHONPATH=str(code))
    c0 = _children_cpu()
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "ftc_control.cli.main", *words, "--output",
                        str(out), "--quiet"], cwd=code, env=run_env, capture_output=True,
                       text=True)
    took = time.perf_counter() - t0
    if r.returncode != 0:
        raise SystemExit(f"{code}: ftc {' '.join(words)} failed:\n{r.stderr[-2000:]}")
    return took, _children_cpu() - c0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--before", type=Path, help="a checkout to measure beside this one")
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--only", nargs="*", choices=sorted(COMMANDS), default=sorted(COMMANDS))
    ap.add_argument("--domain", type=int, default=57)
    args = ap.parse_args()
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               ROS_DOMAIN_ID=str(args.domain))
    codes = {"this": ROOT} | ({"before": args.before.resolve()} if args.before else {})
    tmp = Path(tempfile.mkdtemp(prefix="bench_commands_"))
    times: dict[tuple[str, str], list[float]] = {}
    cpus: dict[tuple[str, str], list[float]] = {}
    try:
        for rep in range(args.repeat):
            for name in args.only:
                words = COMMANDS[name][0]
                for label, code in codes.items():   # interleaved: the same minutes for both
                    out = tmp / f"{name}_{label}_{rep}"
                    wall, cpu = run_once(code, words, out, env)
                    times.setdefault((name, label), []).append(wall)
                    cpus.setdefault((name, label), []).append(cpu)
                    shutil.rmtree(out, ignore_errors=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    print(f"end to end, new process, best and median of {args.repeat}")
    print(f"{'command':12s} {'code':8s} {'best [s]':>9s} {'median [s]':>11s} {'CPU [s]':>8s} "
          f"{'result':>14s} {'target':>10s}")
    for name in args.only:
        _words, sim, kind, target = COMMANDS[name]
        for label in codes:
            ts = times[(name, label)]
            best = min(ts)
            if kind == "x":
                result, ok = f"{sim / best:.1f}x real time", sim / best >= target
                goal = f">= {target:g}x"
            else:
                result, ok = f"{best:.1f} s", best <= target
                goal = f"<= {target:g} s"
            print(f"{name:12s} {label:8s} {best:9.2f} {statistics.median(ts):11.2f} "
                  f"{min(cpus[(name, label)]):8.2f} {result:>14s} {goal:>10s} {'met' if ok else 'NOT met'}")


if __name__ == "__main__":
    main()
