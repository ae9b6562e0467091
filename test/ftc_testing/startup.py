"""Test helper: deadlines for a node process to come up, counted in its CPU time.

A node's start-up (imports, Pinocchio, numba's cached kernels) takes about 2 s of CPU. On a
machine whose cores are busy with other work (two xdist workers and their nodes, another job,
a slow VM hour; in CI once the node tests ran niced beside the timed ones and got about 15/1024
of a core) that can take minutes of wall time, though nothing is wrong. A start-up deadline in
wall seconds would fail there. This one fails when the node has *worked* ``cpu_s`` seconds
without coming up (it is stuck in a loop, or compiling what it should not), when it ended, or,
for a node that waits on something that never comes, after ``wall_s`` seconds.
"""
from __future__ import annotations

import os
import subprocess
import time
from typing import Callable, Sequence

#: s of CPU a node may use before it must be up: 2 s measured (cached kernels), 10-20 s when
#: it compiles numba's kernels itself (a fresh clone outside ``make test``), and some margin.
START_CPU_S = 60.0
#: s of wall time a node may take to come up, however little CPU it gets.
START_WALL_S = 300.0

_TICK = os.sysconf("SC_CLK_TCK")


def cpu_seconds(pid: int) -> float:
    """User and system CPU time (s) of process ``pid`` so far; 0 if it cannot be read (the
    process is gone, or no /proc)."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            stat = f.read()
    except OSError:
        return 0.0
    # fields after the command name (which may hold spaces and parentheses): state is field 3,
    # utime and stime are fields 14 and 15
    fields = stat[stat.rindex(b")") + 2:].split()
    return (int(fields[11]) + int(fields[12])) / _TICK


def wait_started(cond: Callable[[], bool], procs: Sequence[subprocess.Popen],
                 step: Callable[[], None] | None = None, *, cpu_s: float = START_CPU_S,
                 wall_s: float = START_WALL_S) -> bool:
    """Wait until ``cond()`` holds (True); False once one of ``procs`` has ended, has used
    ``cpu_s`` s of CPU, or ``wall_s`` s have passed. ``step()`` is called between looks (spin a
    peer node there); without it the wait sleeps 0.05 s."""
    deadline = time.monotonic() + wall_s
    while not cond():
        if (time.monotonic() > deadline or any(p.poll() is not None for p in procs)
                or max((cpu_seconds(p.pid) for p in procs), default=0.0) > cpu_s):
            return cond()
        if step is None:
            time.sleep(0.05)
        else:
            step()
    return True
