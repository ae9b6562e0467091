"""Accepting trajectory commands off the control path (``timing_mode: realtime``).

A JointTrajectory of 1,000 points costs milliseconds to decode (rosbags' CDR decoder), check
and spline (:func:`ftc_control.core.control.trajectory.accept`): at 1 kHz the period in which
it arrives would be late if the control callback did that work. So a worker thread does it,
and the control callback only swaps the prepared trajectory in at a period boundary:

1. the worker decodes the serialized message and accepts it against the trajectory being
   followed, with now = the last answered stamp plus a *lead* (two periods, or 1.5 times the
   longest of the recent acceptances, whichever is longer): the splice instant lies a little
   ahead, so the samples answered meanwhile still follow the old trajectory, which the new
   one equals up to its splice instant;
2. at the next control period the callback swaps it in, provided it was built on the
   trajectory still being followed and no answered sample lies beyond its splice instant;
   otherwise (the preparation took longer than its lead) the worker prepares it again from
   the newer state. Nothing jumps either way.

Commands are prepared one at a time, in arrival order. The worker runs under normal
scheduling (a SCHED_FIFO node's threads inherit its policy, and a busy worker at real-time
priority would take the CPU from the plant's or observer's process), and the node lowers the
interpreter's thread switch interval, so that the control callback waits at most about
0.1 ms for the GIL while the worker runs Python code.

Lockstep mode needs none of this: nothing waits on a wall clock, and the callback takes in
what arrived at the next sample, with now = its stamp (exactly what ``ftc sim`` does).
"""
from __future__ import annotations

import os
import queue
import threading
import time
from dataclasses import dataclass, field
from typing import Callable

from ftc_control.core.control.trajectory import (Trajectory, TrajectoryCommand,
                                                 TrajectoryConfig, accept)
from ftc_control.errors import FtcTrajectoryError
from ftc_control.messages.joint_trajectory import from_cdr

#: Interpreter switch interval while a node prepares trajectories on a thread (s); Python's
#: default of 5 ms would let the worker hold the GIL for most of a 1 ms period.
SWITCH_INTERVAL = 1e-4


@dataclass(eq=False)
class Prepared:
    """A command accepted against ``base``; the control callback answers :meth:`done`."""

    command: TrajectoryCommand
    trajectory: Trajectory
    base: Trajectory
    seconds: float
    _answer: threading.Event = field(default_factory=threading.Event)
    swapped: bool = False

    def done(self, swapped: bool) -> None:
        """Tell the worker whether the trajectory was swapped in (else it prepares again)."""
        self.swapped = swapped
        self._answer.set()


class TrajectoryPreparer:
    """The worker thread (module docstring).

    Parameters
    ----------
    period_ns : int
        Nominal control period.
    on_refused : callable(TrajectoryCommand or None, FtcTrajectoryError)
        Called from the worker thread for a command that cannot be decoded (None) or is
        refused.
    """

    def __init__(self, period_ns: int,
                 on_refused: Callable[[TrajectoryCommand | None, FtcTrajectoryError], None]
                 ) -> None:
        self.period_ns = int(period_ns)
        self._on_refused = on_refused
        self._queue: queue.SimpleQueue[bytes | None] = queue.SimpleQueue()
        self._ready: Prepared | None = None
        self._lock = threading.Lock()
        self._base: tuple[Trajectory | None, int | None, TrajectoryConfig | None] = (None,
                                                                                     None, None)
        self._recent: list[float] = []
        self._closed = False
        self._thread = threading.Thread(target=self._run, name="ftc-trajectory", daemon=True)
        self._thread.start()

    # --- the control callback's side -----------------------------------------------------
    def submit(self, data: bytes) -> None:
        """Queue a serialized JointTrajectory."""
        self._queue.put(bytes(data))

    def publish_state(self, trajectory: Trajectory | None, last_stamp: int | None,
                      config: TrajectoryConfig) -> None:
        """The trajectory being followed and the last answered stamp (after each period)."""
        self._base = (trajectory, last_stamp, config)

    def take(self) -> Prepared | None:
        """A prepared command, if one is ready (never blocks)."""
        with self._lock:
            out, self._ready = self._ready, None
        return out

    def lead_ns(self) -> int:
        """How far ahead of the last answered stamp the next splice is placed."""
        longest = max(self._recent, default=0.0)
        return max(2 * self.period_ns, int(1.5 * longest * 1e9))

    def close(self) -> None:
        """Stop the worker (it finishes the command at hand, or gives it up)."""
        self._closed = True
        self._queue.put(None)
        with self._lock:
            pending, self._ready = self._ready, None
        if pending is not None:
            pending.done(False)
        self._thread.join(timeout=1.0)

    # --- the worker ------------------------------------------------------------------------
    def _run(self) -> None:
        try:   # normal scheduling, whatever the node's threads run under
            os.sched_setscheduler(threading.get_native_id(), os.SCHED_OTHER, os.sched_param(0))
        except (OSError, AttributeError):
            pass
        while True:
            data = self._queue.get()
            if data is None or self._closed:
                return
            try:
                cmd = from_cdr(data)
            except FtcTrajectoryError as exc:
                self._on_refused(None, exc)
                continue
            # the lead covers the acceptance, which starts from the state at the splice (the
            # decoding above does not: it happens once, whatever the splice instant)
            self._prepare(cmd, time.perf_counter())

    def _prepare(self, cmd: TrajectoryCommand, start: float) -> None:
        while not self._closed:
            base, last, config = self._base
            if base is None or last is None or config is None:
                time.sleep(0.001)       # no sample answered yet
                continue
            try:
                traj = accept(base, cmd, last + self.lead_ns(), config, started=True)
            except FtcTrajectoryError as exc:
                self._on_refused(cmd, exc)
                return
            took = time.perf_counter() - start
            prepared = Prepared(cmd, traj, base, took)
            with self._lock:
                self._ready = prepared
            while not prepared._answer.wait(0.1):
                if self._closed:
                    return
            if prepared.swapped:
                self._recent = (self._recent + [took])[-5:]
                return
            self._recent = (self._recent + [time.perf_counter() - start])[-5:]
            start = time.perf_counter()

