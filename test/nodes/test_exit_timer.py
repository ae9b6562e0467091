"""ExitTimer: the process ends at the deadline with the status asked for, GIL or no GIL."""
from __future__ import annotations

import subprocess
import sys
import textwrap
import time

import pytest

from ftc_control.nodes.exit_timer import ExitTimer

SCRIPT = textwrap.dedent("""
    import re, sys, time
    from ftc_control.nodes.exit_timer import ExitTimer
    t = ExitTimer()
    plan = sys.argv[1]
    assert t.arm(time.monotonic() + 0.3, 7)
    if plan == "rearm":
        assert t.arm(t.deadline, 0)          # same deadline, new status
    if plan == "cancel":
        t.cancel()
        time.sleep(0.6)
        sys.exit(3)
    re.match(r"(a|aa)+$", "a" * 90 + "b")    # holds the GIL for longer than a test runs
""")


@pytest.mark.skipif(not ExitTimer().available, reason="no POSIX timers in this C library")
@pytest.mark.parametrize("plan, status", [("hold", 7), ("rearm", 0), ("cancel", 3)])
def test_exit_at_the_deadline_while_the_gil_is_held(plan: str, status: int) -> None:
    start = time.monotonic()
    proc = subprocess.run([sys.executable, "-c", SCRIPT, plan], capture_output=True,
                          text=True, timeout=30)
    took = time.monotonic() - start
    assert proc.returncode == status, proc.stderr
    if plan != "cancel":
        assert took < 5.0, took           # the match alone would take years
