"""OS settings of the nodes: CPU latency request (cpu_dma_latency_us), SCHED_FIFO
(realtime_priority); and all_finite."""
from __future__ import annotations

import os
import struct

import numpy as np
import pytest

from ftc_control.nodes.common import all_finite
from ftc_control.nodes.tuning import (DEVICE, CpuLatencyRequest, machine_latency_target,
                                      request_cpu_latency)


def test_request_writes_a_32_bit_integer_and_closes(tmp_path) -> None:
    dev = tmp_path / "cpu_dma_latency"
    dev.write_bytes(b"")
    with CpuLatencyRequest(0, str(dev)) as req:
        assert req.held
        assert dev.read_bytes() == struct.pack("=i", 0)
        assert machine_latency_target(str(dev)) == 0
    assert not req.held
    req.close()  # idempotent
    dev.write_bytes(b"")
    CpuLatencyRequest(125, str(dev)).close()
    assert dev.read_bytes() == struct.pack("=i", 125)


@pytest.mark.parametrize("bad", [-1, 2**31])
def test_request_rejects_values_outside_int32(tmp_path, bad) -> None:
    with pytest.raises(ValueError, match=str(bad)):
        CpuLatencyRequest(bad, str(tmp_path / "dev"))


def test_failure_warns_naming_the_parameter_and_device(tmp_path) -> None:
    warnings: list[str] = []
    missing = str(tmp_path / "no" / "such" / "device")
    assert request_cpu_latency(0, warnings.append, missing) is None
    assert len(warnings) == 1
    assert "cpu_dma_latency_us" in warnings[0] and missing in warnings[0]
    assert request_cpu_latency(-1, warnings.append, missing) is None   # -1: leave it alone
    assert len(warnings) == 1


@pytest.mark.skipif(not os.access(DEVICE, os.R_OK | os.W_OK),
                    reason=f"needs read/write access to {DEVICE}")
def test_the_kernel_honours_the_request_while_it_is_held() -> None:
    """Reading the device gives the machine-wide target: at most ours while we hold it
    (other processes, e.g. nodes of parallel tests, may hold lower ones)."""
    with CpuLatencyRequest(3):
        assert machine_latency_target() <= 3


@pytest.mark.parametrize("values", [[0.0, 1.0], [np.nan, 1.0], [1.0, np.inf], [-np.inf],
                                    [], [1e308, 1e308], [5e-324, -0.0]])
def test_all_finite_agrees_with_numpy(values) -> None:
    a = np.asarray(values, dtype=float)
    assert all_finite(a) == bool(np.all(np.isfinite(a)))


_FIFO_CHILD = r"""
import json, os, sys, threading, time
from ftc_control.nodes.tuning import set_realtime_priority
if sys.argv[1] == "nobody":
    os.setgid(65534); os.setuid(65534)
stop = threading.Event()
worker = threading.Thread(target=stop.wait)
worker.start()
warnings = []
changed = set_realtime_priority(int(sys.argv[2]), warnings.append)
later = threading.Thread(target=stop.wait)   # started afterwards: inherits the policy
later.start()
tids = sorted(int(t) for t in os.listdir("/proc/self/task"))
policies = [os.sched_getscheduler(t) for t in tids]
prios = [os.sched_getparam(t).sched_priority for t in tids]
stop.set()
print(json.dumps({"changed": changed, "warnings": warnings, "threads": len(tids),
                  "fifo": [p == os.SCHED_FIFO for p in policies], "prios": prios}))
"""


def _fifo_child(user: str, priority: int) -> dict:
    import json
    import subprocess
    import sys
    out = subprocess.run([sys.executable, "-c", _FIFO_CHILD, user, str(priority)],
                         capture_output=True, text=True, timeout=30, check=True)
    return json.loads(out.stdout)


@pytest.mark.skipif(os.geteuid() != 0, reason="needs root to grant, and to drop to nobody")
def test_realtime_priority_covers_every_thread_and_threads_started_later() -> None:
    got = _fifo_child("root", 37)
    assert got["warnings"] == []
    assert got["changed"] == 2              # main thread and the worker
    assert got["threads"] == 3 and all(got["fifo"]) and set(got["prios"]) == {37}


@pytest.mark.skipif(os.geteuid() != 0, reason="needs root to drop to an unprivileged user")
def test_realtime_priority_refused_warns_and_leaves_scheduling_alone() -> None:
    got = _fifo_child("nobody", 37)
    assert got["changed"] == 0
    assert len(got["warnings"]) == 1 and "realtime_priority = 37" in got["warnings"][0]
    assert not any(got["fifo"])


def test_realtime_priority_zero_and_out_of_range() -> None:
    from ftc_control.nodes.tuning import set_realtime_priority
    assert set_realtime_priority(0, pytest.fail) == 0
    for bad in (-1, 100):
        with pytest.raises(ValueError, match=str(bad)):
            set_realtime_priority(bad, pytest.fail)
