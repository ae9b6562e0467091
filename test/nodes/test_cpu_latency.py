"""The PM QoS CPU latency request held by the nodes (cpu_dma_latency_us)."""
from __future__ import annotations

import os
import struct

import numpy as np
import pytest

from ftc_control.nodes.common import all_finite
from ftc_control.nodes.cpu_latency import DEVICE, CpuLatencyRequest, request_cpu_latency


def test_request_writes_a_32_bit_integer_and_closes(tmp_path) -> None:
    dev = tmp_path / "cpu_dma_latency"
    dev.write_bytes(b"")
    with CpuLatencyRequest(0, str(dev)) as req:
        assert req.held
        assert dev.read_bytes() == struct.pack("=i", 0)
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
    def target() -> int:
        with open(DEVICE, "rb") as f:
            return struct.unpack("=i", f.read(4))[0]
    with CpuLatencyRequest(3):
        assert target() <= 3


@pytest.mark.parametrize("values", [[0.0, 1.0], [np.nan, 1.0], [1.0, np.inf], [-np.inf],
                                    [], [1e308, 1e308], [5e-324, -0.0]])
def test_all_finite_agrees_with_numpy(values) -> None:
    a = np.asarray(values, dtype=float)
    assert all_finite(a) == bool(np.all(np.isfinite(a)))
