"""Keep idle CPUs responsive while a node runs: a PM QoS request on ``/dev/cpu_dma_latency``.

When a CPU has nothing to run it idles, and the deeper it sleeps the longer it takes to wake
when a message arrives for a process. On a virtual machine an idle vCPU halts and wakes only
through the hypervisor: measured on the 2-core development VM (``haltpoll`` cpuidle driver),
a three-process ring of JointState messages ran 1,250 steps/s with the CPUs free to halt and
4,800 steps/s with a zero-latency request held (``bench/bench_graph.py``, issue 3). The
kernel's interface (Documentation/power/pm_qos_interface.rst) is the one ``cyclictest`` uses:
open ``/dev/cpu_dma_latency``, write the tolerated wake-up latency in microseconds as a 32-bit
integer, and keep the file open; the request ends when the file is closed, also when the
process dies. Writing needs root or a udev rule granting the device to a group.

The cost is power: with 0 µs idle CPUs poll instead of sleeping, for every process on the
machine, for as long as the request is held.
"""
from __future__ import annotations

import os
import struct
from typing import Callable, Optional

__all__ = ["CpuLatencyRequest", "DEVICE", "request_cpu_latency"]

DEVICE = "/dev/cpu_dma_latency"


class CpuLatencyRequest:
    """An open PM QoS CPU latency request; released by :meth:`close` or at process exit.

    Parameters
    ----------
    microseconds : int
        Tolerated wake-up latency (µs), >= 0.
    device : str
        The PM QoS device (for tests).

    Raises
    ------
    OSError
        If the device cannot be opened or written (e.g. PermissionError without root).
    ValueError
        If ``microseconds`` is negative or does not fit a 32-bit integer.
    """

    def __init__(self, microseconds: int, device: str = DEVICE) -> None:
        if not 0 <= microseconds <= 2**31 - 1:
            raise ValueError(f"cpu latency: expected 0 .. {2**31 - 1} µs, got {microseconds}")
        self.microseconds = int(microseconds)
        self.device = device
        self._fd: Optional[int] = os.open(device, os.O_WRONLY | os.O_CLOEXEC)
        try:
            os.write(self._fd, struct.pack("=i", self.microseconds))
        except OSError:
            self.close()
            raise

    @property
    def held(self) -> bool:
        """Whether the request is still open."""
        return self._fd is not None

    def close(self) -> None:
        """Release the request (idempotent)."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> "CpuLatencyRequest":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def request_cpu_latency(microseconds: int, warn: Callable[[str], None],
                        device: str = DEVICE) -> Optional[CpuLatencyRequest]:
    """Hold a request if ``microseconds >= 0``; on failure call ``warn`` with why and go on.

    Returns
    -------
    CpuLatencyRequest or None
        None when ``microseconds < 0`` (leave the system alone) or the request failed.
    """
    if microseconds < 0:
        return None
    try:
        return CpuLatencyRequest(microseconds, device)
    except OSError as exc:
        warn(f"cpu_dma_latency_us = {microseconds}: cannot hold a request on {device} "
             f"({exc.strerror or exc}); idle CPUs may sleep deeply, which adds wake-up latency "
             "to every message (run as root, or grant the device to your group with a udev "
             "rule; set cpu_dma_latency_us: -1 to silence this)")
        return None
