"""A small progress line for long commands (stderr; quiet when not a terminal), and the
time each stage of a command took."""
from __future__ import annotations

import sys
import time
from contextlib import contextmanager
from typing import Iterator


class Progress:
    """Prints ``label [#####.....]  42%  1.2 s`` on stderr, at most every 0.2 s.

    On a non-terminal stream it prints one line at 0 %, 50 % and 100 % only, so logs stay short.
    """

    def __init__(self, label: str, *, stream=None, enabled: bool = True) -> None:  # noqa: ANN001
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = enabled
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.t0 = time.monotonic()
        self._last = -1.0
        self._marks = {0.0, 0.5, 1.0}
        self._done_marks: set[float] = set()

    def __call__(self, fraction: float, detail: str = "") -> None:
        """Report ``fraction`` in [0, 1] done, and ``detail`` after it (runs done, rate ...)."""
        if not self.enabled:
            return
        now = time.monotonic()
        elapsed = now - self.t0
        if self.tty:
            if fraction < 1.0 and now - self._last < 0.2:
                return
            self._last = now
            bar = "#" * int(30 * fraction) + "." * (30 - int(30 * fraction))
            end = "\n" if fraction >= 1.0 else ""
            tail = f"  {detail}" if detail else ""
            self.stream.write(f"\r{self.label} [{bar}] {100 * fraction:5.1f}%  {elapsed:6.1f} s"
                              f"{tail}\x1b[K{end}")
            self.stream.flush()
            return
        for mark in sorted(self._marks - self._done_marks):
            if fraction >= mark:
                self._done_marks.add(mark)
                tail = f", {detail}" if detail else ""
                self.stream.write(f"{self.label}: {100 * mark:.0f}% ({elapsed:.1f} s{tail})\n")
                self.stream.flush()


class Stages:
    """Wall time of a command's stages, said in one line at the end (:meth:`line`), counted
    from the start of ``ftc`` (its imports are the first stage).

    Stages run one after the other (:meth:`stage`) or beside them, in other processes
    (:meth:`beside`: their own time, which overlaps the others).
    """

    def __init__(self) -> None:
        from ftc_control.cli.main import STARTED

        now = time.perf_counter()
        self.t0 = min(STARTED, now)
        # what came before this object: the interpreter's imports and the command line
        self.items: list[tuple[str, float, bool]] = [("start-up", now - self.t0, False)]

    @contextmanager
    def stage(self, name: str) -> Iterator[None]:
        """Time the ``with`` block as the stage ``name``."""
        t = time.perf_counter()
        try:
            yield
        finally:
            self.items.append((name, time.perf_counter() - t, False))

    def beside(self, name: str, seconds: float) -> None:
        """A stage that ran in another process for ``seconds``."""
        self.items.append((name, seconds, True))

    @property
    def total(self) -> float:
        """Seconds since this object was made."""
        return time.perf_counter() - self.t0

    def line(self, head: str) -> str:
        """``head in T s: a 0.10 s, b 1.20 s, c 0.90 s (beside)``."""
        parts = [f"{name} {s:.2f} s" + (" (beside)" if beside else "")
                 for name, s, beside in self.items]
        return f"{head} in {self.total:.2f} s: " + ", ".join(parts)
