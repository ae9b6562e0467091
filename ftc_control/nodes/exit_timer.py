"""End the process at a deadline even while the interpreter is stuck (Linux, glibc).

A Python timer thread needs the GIL to run; a node stuck in C code that holds it (Fast DDS
destroying a participant while a discovery callback of a peer that left at the same moment
is still running, seen here: the two wait on each other) would keep it from ever running.
:class:`ExitTimer` arms a POSIX timer (``timer_create`` with ``SIGEV_THREAD``) whose
notification calls the C library's ``_exit(status)`` directly, from a thread the C library
starts: no Python code, no GIL.
"""
from __future__ import annotations

import ctypes
import ctypes.util
from typing import Any, Optional

CLOCK_MONOTONIC = 1     # the clock of time.monotonic() on Linux
SIGEV_THREAD = 2
TIMER_ABSTIME = 1


class _Timespec(ctypes.Structure):
    _fields_ = [("tv_sec", ctypes.c_long), ("tv_nsec", ctypes.c_long)]


class _Itimerspec(ctypes.Structure):
    _fields_ = [("it_interval", _Timespec), ("it_value", _Timespec)]


class _Sigevent(ctypes.Structure):
    """glibc's ``struct sigevent`` (64 bytes) as ``SIGEV_THREAD`` uses it."""

    _fields_ = [("sigev_value", ctypes.c_void_p),             # union sigval: the status
                ("sigev_signo", ctypes.c_int),
                ("sigev_notify", ctypes.c_int),
                ("sigev_notify_function", ctypes.c_void_p),   # void (*)(union sigval)
                ("sigev_notify_attributes", ctypes.c_void_p),
                ("_pad", ctypes.c_int * 8)]


def _libc() -> Optional[Any]:
    for name in (None, ctypes.util.find_library("rt")):   # timer_* moved into libc in 2.34
        try:
            lib = ctypes.CDLL(name, use_errno=True)
        except OSError:
            continue
        if all(hasattr(lib, f) for f in ("timer_create", "timer_settime", "timer_delete",
                                         "_exit")):
            lib.timer_create.argtypes = [ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p]
            lib.timer_settime.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_void_p,
                                          ctypes.c_void_p]
            lib.timer_delete.argtypes = [ctypes.c_void_p]
            return lib
    return None


class ExitTimer:
    """``_exit(status)`` at a deadline on the monotonic clock, with or without the GIL.

    Examples
    --------
    >>> import time
    >>> t = ExitTimer()
    >>> t.arm(time.monotonic() + 2.0, status=1)    # doctest: +SKIP
    True
    >>> t.cancel()                                  # doctest: +SKIP
    """

    def __init__(self) -> None:
        self._lib = _libc()
        self._timer: Optional[ctypes.c_void_p] = None
        self.deadline: Optional[float] = None

    @property
    def available(self) -> bool:
        """Can this process arm one (POSIX timers found in the C library)?"""
        return self._lib is not None

    def arm(self, deadline: float, status: int) -> bool:
        """End the process with ``status`` at ``deadline`` (s, :func:`time.monotonic`).

        Replaces a timer armed before. Returns False if no timer could be armed.
        """
        if self._lib is None:
            return False
        self.cancel()
        ev = _Sigevent()
        ev.sigev_notify = SIGEV_THREAD
        ev.sigev_value = status or None   # union sigval; _exit reads its int
        ev.sigev_notify_function = ctypes.cast(self._lib._exit, ctypes.c_void_p).value
        timer = ctypes.c_void_p()
        if self._lib.timer_create(CLOCK_MONOTONIC, ctypes.byref(ev), ctypes.byref(timer)) != 0:
            return False
        spec = _Itimerspec()
        sec = int(deadline)
        spec.it_value = _Timespec(sec, int((deadline - sec) * 1e9))
        if self._lib.timer_settime(timer, TIMER_ABSTIME, ctypes.byref(spec), None) != 0:
            self._lib.timer_delete(timer)
            return False
        self._timer, self.deadline = timer, deadline
        return True

    def cancel(self) -> None:
        """Disarm the timer (nothing happens if none is armed)."""
        if self._timer is not None and self._lib is not None:
            self._lib.timer_delete(self._timer)
        self._timer, self.deadline = None, None
