"""Operating-system settings a node can ask for: CPU wake-up latency and real-time priority.

Both are what real-time Linux guides (and ``cyclictest``) do; both need privileges, and a
node that lacks them warns and runs on.

CPU wake-up latency (parameter ``cpu_dma_latency_us``)
    When a CPU has nothing to run it idles, and the deeper it sleeps the longer it takes to
    wake when a message arrives. On a virtual machine an idle vCPU halts and wakes only
    through the hypervisor: on the 2-core development VM (``haltpoll`` cpuidle driver) a
    three-process ring of JointState messages ran 1,250 steps/s with the CPUs free to halt
    and 4,800 steps/s with a zero-latency request held (issue 3). The kernel's interface
    (Documentation/power/pm_qos_interface.rst) is: open ``/dev/cpu_dma_latency``, write the
    tolerated latency in microseconds as a 32-bit integer, keep the file open; the request
    ends when the file is closed, also when the process dies. The cost is power: with 0 µs
    idle CPUs poll instead of sleeping, for every process on the machine, while it is held.

Real-time priority (parameter ``realtime_priority``)
    Under ``SCHED_FIFO`` a thread that becomes runnable preempts every normal thread, so a
    node's answer is not delayed by whatever else the machine runs. It is set for every
    thread of the process (the DDS threads that receive messages matter as much as the
    spinning one); threads started later inherit it. The same idea as ros2_control's
    controller_manager (``thread_priority``, SCHED_FIFO 50). Needs root, CAP_SYS_NICE, or an
    ``rtprio`` limit in /etc/security/limits.conf.
"""
from __future__ import annotations

import os
import struct
from typing import Callable, Optional

__all__ = ["CpuLatencyRequest", "DEVICE", "machine_latency_target", "request_cpu_latency",
           "set_realtime_priority"]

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


def machine_latency_target(device: str = DEVICE) -> Optional[int]:
    """The machine-wide CPU latency target (µs) the kernel enforces now, or None if unreadable.

    It is the lowest request any process holds (2,000,000,000 when none does).
    """
    try:
        with open(device, "rb") as f:
            return struct.unpack("=i", f.read(4))[0]
    except OSError:
        return None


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


def set_realtime_priority(priority: int, warn: Callable[[str], None]) -> int:
    """Put every thread of this process under ``SCHED_FIFO`` at ``priority``.

    Parameters
    ----------
    priority : int
        1 .. 99; 0 leaves the scheduling alone.
    warn : callable(str)
        Called once, with the reason, if the kernel refuses.

    Returns
    -------
    int
        Number of threads changed (0 if ``priority`` is 0 or the kernel refused).

    Raises
    ------
    ValueError
        If ``priority`` is outside 0 .. 99.
    """
    if not 0 <= priority <= 99:
        raise ValueError(f"realtime priority: expected 0 (normal scheduling) or 1 .. 99, "
                         f"got {priority}")
    if priority == 0:
        return 0
    changed = 0
    param = os.sched_param(priority)
    try:
        tids = sorted(int(t) for t in os.listdir("/proc/self/task"))
    except OSError:
        tids = [0]
    for tid in tids:
        try:
            os.sched_setscheduler(tid, os.SCHED_FIFO, param)
        except ProcessLookupError:
            continue   # the thread ended meanwhile
        except OSError as exc:
            warn(f"realtime_priority = {priority}: SCHED_FIFO refused ({exc.strerror or exc}); "
                 "running with normal scheduling, so other load can delay the answers (run "
                 "as root, grant CAP_SYS_NICE, or set an rtprio limit; realtime_priority: 0 "
                 "silences this)")
            return 0
        changed += 1
    return changed
