"""Fixtures of the bag tests: the shared rosbag2 test bags and serialized JointState data."""
from __future__ import annotations

import os
from pathlib import Path

import pytest


def shared_data() -> Path:
    """The shared data folder (env FTC_SHARED_DATA, else ../shared/data beside the repo)."""
    default = Path(__file__).resolve().parents[2] / ".." / "shared" / "data"
    return Path(os.environ.get("FTC_SHARED_DATA", default))


@pytest.fixture(scope="session")
def testbags() -> Path:
    """Folder of the real rosbag2 test bags; the test is skipped if it is absent."""
    path = shared_data() / "rosbag2-testbags"
    if not path.is_dir():
        pytest.skip(f"rosbag2 test bags not found at {path} (set FTC_SHARED_DATA)")
    return path

