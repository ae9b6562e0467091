"""Studies for the engine's tests, importable by Dask worker processes (spawned workers get
the test process's sys.path, which has test/)."""
from __future__ import annotations

import os
import time
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Square:
    """Run i sleeps ``pause`` s and returns (i², the worker's pid); ``fail_at`` raises."""

    pause: float = 0.0
    key: str = "square"
    fail_at: int = -1

    def run(self, i: int, cache: Any) -> tuple[int, int]:
        if i == self.fail_at:
            raise RuntimeError(f"run {i} broke")
        time.sleep(self.pause)
        return i * i, os.getpid()
