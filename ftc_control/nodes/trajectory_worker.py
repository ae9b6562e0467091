"""Accepting trajectory commands off the control path (``timing_mode: realtime``).

A JointTrajectory of 1,000 points costs milliseconds to decode, check and spline
(:func:`ftc_control.core.control.trajectory.accept`; bench/bench_trajectory.py): at 1 kHz the
period in which it arrives would be late if the control callback did that work. It is done in
a *worker process* (``python -m ftc_control.nodes.trajectory_worker``, no rclpy), and the
control callback only swaps the prepared trajectory in at a period boundary:

1. the subscription hands the serialized message to the worker (a queue and a writer thread:
   the callback never waits on the pipe) with the last answered stamp;
2. the worker decodes it and accepts it against the trajectory being followed, with now =
   that stamp plus a *lead* (two periods, or 1.5 times the longest of its recent acceptances,
   whichever is longer): the splice instant lies a little ahead, so the samples answered
   meanwhile still follow the old trajectory, which the new one equals up to there;
3. a reader thread receives the prepared trajectory; at the next control period the callback
   swaps it in, provided it was built on the trajectory still being followed and no answered
   sample lies beyond its splice instant; otherwise (the preparation took longer than its
   lead) the worker prepares it again from the newer state. Nothing jumps either way.

Why a process and not a thread: a worker thread shares the interpreter lock with the control
callback. With the node's threads under SCHED_FIFO (``realtime_priority``) and the worker
under normal scheduling, a worker preempted while it holds the lock stalls the control
callback (priority inversion). A first version with a thread made 54 % of the periods late
against 4 % without, streaming 1,000-point trajectories at 10 Hz, in one run on the loaded
2-core VM; that version also wrote a log line inside the callback for every command (an rclpy
log call costs 0.1-0.3 ms), and the two causes were not measured apart. With the process and
the log lines written after the torque, bench/bench_trajectory_stream.py measured 0.18 % and
0.78 % late periods with the stream against 0.34 % and 0.38 % without (two runs, medians of
4 runs per set-up each; docs/trajectories.md). The process runs at
nice 19 under normal scheduling: the control processes always go first. The main process's
two helper threads only block in pipe reads and writes (which release the lock) and
(un)pickle a message.

The worker keeps its own copy of the trajectory being followed: the node sends it whenever it
changes other than by a swap (the hold at the first sample, a reset), and tells it which
prepared trajectory was swapped in. Commands are prepared one at a time, in arrival order.

Lockstep mode needs none of this: nothing waits on a wall clock, and the callback takes in
what arrived at the next sample, with now = its stamp (exactly what ``ftc sim`` does).
"""
from __future__ import annotations

import os
import pickle
import queue
import struct
import subprocess
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass
from typing import IO, Any, Callable

from ftc_control.core.control.trajectory import (Trajectory, TrajectoryCommand,
                                                 TrajectoryConfig, accept)
from ftc_control.errors import FtcTrajectoryError

_HEAD = struct.Struct("<Q")
#: nice value of the worker process.
WORKER_NICE = 19
#: How long the node waits for the worker process to be ready (s).
READY_TIMEOUT = 60.0


def _write_frame(fh: IO[bytes], obj: Any) -> None:
    data = pickle.dumps(obj, protocol=5)
    fh.write(_HEAD.pack(len(data)))
    fh.write(data)
    fh.flush()


def _read_frame(fh: IO[bytes]) -> Any:
    head = fh.read(_HEAD.size)
    if len(head) < _HEAD.size:
        raise EOFError
    (n,) = _HEAD.unpack(head)
    data = fh.read(n)
    if len(data) < n:
        raise EOFError
    return pickle.loads(data)


@dataclass(eq=False)
class Prepared:
    """A command (``described`` as TrajectoryCommand.describe says) accepted by the worker
    against the trajectory of version ``base``, in ``seconds``."""

    seq: int
    described: str
    trajectory: Trajectory
    base: int
    seconds: float


class TrajectoryPreparer:
    """The node's side of the worker process (module docstring).

    Parameters
    ----------
    period_ns : int
        Nominal control period.
    on_refused : callable(str or None, FtcTrajectoryError)
        Called from the reader thread for a command that cannot be decoded (None) or is
        refused (its description).
    """

    def __init__(self, period_ns: int,
                 on_refused: Callable[[str | None, FtcTrajectoryError], None]) -> None:
        self._on_refused = on_refused
        self._proc = subprocess.Popen(
            [sys.executable, "-m", "ftc_control.nodes.trajectory_worker", str(int(period_ns))],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE)
        self._out: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self._ready: deque[Prepared] = deque()
        self._seq = 0
        self._version = 0
        self._base: Trajectory | None = None      # what the worker has been told
        self._config: TrajectoryConfig | None = None
        self._closed = False
        self._writer = threading.Thread(target=self._write, name="ftc-trajectory-tx",
                                        daemon=True)
        self._reader = threading.Thread(target=self._read, name="ftc-trajectory-rx",
                                        daemon=True)
        self._hello = threading.Event()
        self._writer.start()
        self._reader.start()
        # the worker loads its kernels first (a first acceptance that compiles them would set
        # a lead of a second): the node starts once it is ready
        if not self._hello.wait(READY_TIMEOUT):
            raise FtcTrajectoryError("worker", f"the trajectory worker process did not start "
                                               f"within {READY_TIMEOUT:g} s")

    # --- the control callback's side (never blocks) ------------------------------------------
    def submit(self, data: bytes, last_stamp: int) -> None:
        """Queue a serialized JointTrajectory, with the last answered stamp (ns)."""
        self._seq += 1
        self._out.put(("cmd", self._seq, bytes(data), int(last_stamp)))

    def publish_state(self, trajectory: Trajectory | None, last_stamp: int | None,
                      config: TrajectoryConfig) -> None:
        """After each period: the trajectory being followed; sent to the worker when it
        changed other than by a swap (and the configuration when it changed)."""
        if config is not self._config:
            self._config = config
            self._out.put(("config", config))
        if trajectory is not None and trajectory is not self._base:
            self._base = trajectory
            self._version += 1
            self._out.put(("base", self._version, trajectory))

    @property
    def version(self) -> int:
        """Version of the trajectory being followed, as the worker knows it."""
        return self._version

    def take(self) -> Prepared | None:
        """A prepared command, if one is ready."""
        try:
            return self._ready.popleft()
        except IndexError:
            return None

    def answer(self, prepared: Prepared, swapped: bool, last_stamp: int) -> None:
        """Tell the worker whether ``prepared`` was swapped in; if not, it prepares it again
        from ``last_stamp`` (the last answered stamp, ns)."""
        if swapped:
            self._version += 1
            self._base = prepared.trajectory
            self._out.put(("swapped", prepared.seq, self._version))
        else:
            self._out.put(("stale", prepared.seq, int(last_stamp)))

    def close(self) -> None:
        """Stop the worker process and the helper threads."""
        self._closed = True
        self._out.put(None)
        self._writer.join(timeout=1.0)
        try:
            self._proc.wait(timeout=1.0)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait(timeout=1.0)
        self._reader.join(timeout=1.0)

    # --- the helper threads --------------------------------------------------------------------
    def _write(self) -> None:
        stdin = self._proc.stdin
        assert stdin is not None
        try:
            while True:
                msg = self._out.get()
                if msg is None:
                    break
                _write_frame(stdin, msg)
        except (BrokenPipeError, OSError):
            pass
        finally:
            try:
                stdin.close()
            except OSError:
                pass

    def _read(self) -> None:
        stdout = self._proc.stdout
        assert stdout is not None
        while True:
            try:
                msg = _read_frame(stdout)
            except (EOFError, OSError, pickle.UnpicklingError):
                if not self._closed:
                    self._on_refused(None, FtcTrajectoryError(
                        "worker", "the trajectory worker process ended: no more trajectories "
                                  "are taken in"))
                return
            kind = msg[0]
            if kind == "hello":
                self._hello.set()
            elif kind == "ready":
                _, seq, described, traj, base, seconds = msg
                self._ready.append(Prepared(seq, described, traj, base, seconds))
            elif kind == "refused":
                _, _seq, described, fld, text = msg
                self._on_refused(described, FtcTrajectoryError(fld, text))


# --------------------------------------------------------------------------- the worker process


def _warm_up() -> None:
    """Decode and accept a small command once (numba loads the kernels on first use)."""
    import numpy as np

    from ftc_control.core.control.trajectory import TrajectoryPoint, hold_trajectory
    from ftc_control.messages.joint_trajectory import from_cdr, to_cdr

    joints = ("a", "b")
    cfg = TrajectoryConfig.unlimited(joints)
    pts = tuple(TrajectoryPoint(np.full(2, 0.1 * i), np.zeros(0), np.zeros(0), np.zeros(0),
                                i * 100_000_000) for i in (1, 2, 3))
    cmd = from_cdr(to_cdr(TrajectoryCommand(joints, pts)))
    accept(hold_trajectory(joints, np.zeros(2), 0), cmd, 0, cfg)


def serve(period_ns: int, inp: IO[bytes], out: IO[bytes]) -> int:
    """The worker process's loop: read frames from ``inp``, answer on ``out``."""
    from ftc_control.messages.joint_trajectory import from_cdr

    base: Trajectory | None = None
    version = 0
    config: TrajectoryConfig | None = None
    recent: list[float] = []
    waiting: deque[tuple[int, Any, int]] = deque()      # (seq, command or bytes, last)
    inflight: dict[int, tuple[TrajectoryCommand, Trajectory, int]] = {}

    def lead() -> int:
        return max(2 * period_ns, int(1.5 * max(recent, default=0.0) * 1e9))

    def prepare(seq: int, cmd: TrajectoryCommand, last: int) -> None:
        start = time.perf_counter()
        try:
            assert base is not None and config is not None
            traj = accept(base, cmd, last + lead(), config, started=True, keep_from_ns=last)
        except FtcTrajectoryError as exc:
            _write_frame(out, ("refused", seq, cmd.describe(), exc.field,
                               str(exc)[len(exc.field) + 2:]))
            return
        took = time.perf_counter() - start
        recent.append(took)
        del recent[:-5]
        inflight[seq] = (cmd, traj, last)
        _write_frame(out, ("ready", seq, cmd.describe(), traj, version, took))

    _warm_up()
    _write_frame(out, ("hello",))

    def next_command() -> None:
        while waiting and not inflight and base is not None and config is not None:
            seq, item, last = waiting.popleft()
            if isinstance(item, bytes):
                try:
                    item = from_cdr(item)
                except FtcTrajectoryError as exc:
                    _write_frame(out, ("refused", seq, None, exc.field,
                                       str(exc)[len(exc.field) + 2:]))
                    continue
            prepare(seq, item, last)

    while True:
        try:
            msg = _read_frame(inp)
        except EOFError:
            return 0
        kind = msg[0]
        if kind == "config":
            config = msg[1]
        elif kind == "base":
            version, base = msg[1], msg[2]
            for seq in list(inflight):        # built on an older base: prepared again
                cmd, _traj, last = inflight.pop(seq)
                waiting.appendleft((seq, cmd, last))
        elif kind == "cmd":
            waiting.append((msg[1], msg[2], msg[3]))
        elif kind == "swapped":
            got = inflight.pop(msg[1], None)
            if got is not None:
                base, version = got[1], msg[2]
        elif kind == "stale":
            got = inflight.pop(msg[1], None)
            if got is not None:
                waiting.appendleft((msg[1], got[0], msg[2]))
        next_command()


def main(argv: list[str] | None = None) -> int:
    """Entry point of the worker process: ``python -m ftc_control.nodes.trajectory_worker
    PERIOD_NS`` (started by :class:`TrajectoryPreparer`; frames on stdin and stdout)."""
    args = sys.argv[1:] if argv is None else argv
    try:   # normal scheduling at the lowest priority, whatever the node runs under
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except (OSError, AttributeError):
        pass
    try:
        os.nice(WORKER_NICE)
    except OSError:
        pass
    return serve(int(args[0]), sys.stdin.buffer, sys.stdout.buffer)


if __name__ == "__main__":
    sys.exit(main())
