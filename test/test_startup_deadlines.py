"""The node tests' start-up deadline (``ftc_testing.startup``): counted in the node's CPU time,
it fails a node that works without coming up, or that ended, and waits for a starved one."""
from __future__ import annotations

import subprocess
import sys
import time

from ftc_testing.startup import cpu_seconds, wait_started


def _child(code: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", code])


def test_cpu_seconds_counts_work_not_sleep() -> None:
    busy = _child("import time\nt = time.process_time()\nwhile time.process_time() - t < 0.6: pass\n"
                  "time.sleep(30)")
    idle = _child("import time; time.sleep(30)")
    try:
        assert wait_started(lambda: cpu_seconds(busy.pid) >= 0.5, [busy], wall_s=20.0)
        time.sleep(0.3)
        assert cpu_seconds(idle.pid) < 0.3      # the interpreter's start-up only
        assert 0.5 <= cpu_seconds(busy.pid) < 5.0
    finally:
        for p in (busy, idle):
            p.kill()
            p.wait()
    assert cpu_seconds(busy.pid) == 0.0          # gone: nothing to read


def test_a_node_that_works_without_coming_up_fails_on_its_cpu_budget() -> None:
    spin = _child("while True: pass")
    try:
        start = time.monotonic()
        assert not wait_started(lambda: False, [spin], cpu_s=0.5, wall_s=60.0)
        assert time.monotonic() - start < 30.0   # the CPU budget ended it, not the wall
    finally:
        spin.kill()
        spin.wait()


def test_an_ended_node_fails_at_once_and_a_waiting_one_on_the_wall() -> None:
    done = _child("pass")
    done.wait()
    start = time.monotonic()
    assert not wait_started(lambda: False, [done], wall_s=60.0)
    assert time.monotonic() - start < 1.0
    idle = _child("import time; time.sleep(30)")
    try:
        start = time.monotonic()
        assert not wait_started(lambda: False, [idle], wall_s=0.5)
        assert 0.5 <= time.monotonic() - start < 5.0
        flag = {"n": 0}

        def step() -> None:
            flag["n"] += 1
        assert wait_started(lambda: flag["n"] >= 3, [idle], step)   # up: True, steps taken
    finally:
        idle.kill()
        idle.wait()
