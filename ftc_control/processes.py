"""Work beside a command's main line: a function run in a forked process.

``ftc sim`` writes its bag while it draws its figures, and ``ftc observe`` reads the second
half of a bag while it reads the first: bag reading and writing are pure Python (rosbags' and
mcap's records), so a thread would only take turns with the main line for the interpreter; a
forked child has the parent's data at once (copy on write, nothing is sent) and its own core.
"""
from __future__ import annotations

import multiprocessing
import signal
import sys
import time
import traceback
from typing import Any, Callable

from ftc_control.errors import FtcError


def _child(send: Any, fn: Callable[..., Any], args: tuple[Any, ...]) -> None:
    # a SIGTERM (the parent giving up) unwinds like SIGINT, so that fn's own clean-up runs
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    t0 = time.perf_counter()
    try:
        value = fn(*args)
        send.send((True, value, time.perf_counter() - t0))
    except BaseException as exc:  # noqa: BLE001 - everything goes back to the parent
        text = "".join(traceback.format_exception_only(type(exc), exc)).strip()
        send.send((False, text, time.perf_counter() - t0))
    finally:
        send.close()


class Forked:
    """``fn(*args)`` in a forked child process.

    Parameters
    ----------
    what : str
        What the child does, for the error message.
    fn : callable
        Its return value must pickle.
    *args
        Passed as they are (the child has the parent's memory as it was at the fork).
    """

    def __init__(self, what: str, fn: Callable[..., Any], *args: Any) -> None:
        self.what = what
        ctx = multiprocessing.get_context("fork")
        self._recv, send = ctx.Pipe(duplex=False)
        self._proc = ctx.Process(target=_child, args=(send, fn, args), daemon=True)
        self._proc.start()
        send.close()
        #: Seconds the child spent in ``fn`` (set by :meth:`result`).
        self.seconds = 0.0

    def result(self) -> Any:
        """Wait for the child; its value, or :class:`FtcError` with its error.

        Raises
        ------
        FtcError
            The child raised (its message), or died without an answer (its exit code).
        """
        try:
            ok, value, self.seconds = self._recv.recv()
        except EOFError:
            self._proc.join()
            raise FtcError(f"{self.what}: the process died (exit code "
                           f"{self._proc.exitcode})") from None
        finally:
            self._recv.close()
        self._proc.join()
        if not ok:
            raise FtcError(f"{self.what}: {value}")
        return value

    def stop(self) -> None:
        """End the child (SIGTERM, its clean-up runs) and wait for it."""
        if self._proc.is_alive():
            self._proc.terminate()
        self._proc.join()
