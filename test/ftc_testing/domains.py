"""ROS domain ids for tests: each test that starts nodes claims one with an flock.

The lock is released when the holder closes it or its process ends (even on a crash), so
parallel test runs on one machine never share a domain.
"""
from __future__ import annotations

import fcntl
import os
from pathlib import Path

_LOCK_DIR = Path(os.environ.get("FTC_DOMAIN_LOCK_DIR", "/tmp/ftc_control_domains"))
_FIRST, _LAST = 20, 99  # domain ids handed out to tests


def claim_domain_id() -> tuple[int, int]:
    """Claim a free ROS domain id; returns (id, fd of the held lock)."""
    _LOCK_DIR.mkdir(parents=True, exist_ok=True)
    for did in range(_FIRST, _LAST + 1):
        fd = os.open(_LOCK_DIR / f"{did}.lock", os.O_CREAT | os.O_RDWR, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue
        return did, fd
    raise RuntimeError(f"no free ROS domain id in {_FIRST}..{_LAST}")
