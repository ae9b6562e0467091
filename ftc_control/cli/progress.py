"""A small progress line for long commands (stderr; quiet when not a terminal)."""
from __future__ import annotations

import sys
import time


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

    def __call__(self, fraction: float) -> None:
        """Report ``fraction`` in [0, 1] done."""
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
            self.stream.write(f"\r{self.label} [{bar}] {100 * fraction:5.1f}%  {elapsed:6.1f} s{end}")
            self.stream.flush()
            return
        for mark in sorted(self._marks - self._done_marks):
            if fraction >= mark:
                self._done_marks.add(mark)
                self.stream.write(f"{self.label}: {100 * mark:.0f}% ({elapsed:.1f} s)\n")
                self.stream.flush()
