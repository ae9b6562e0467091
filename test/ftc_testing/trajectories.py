"""Test helper: trajectory files for the tests."""
from __future__ import annotations

import math
from pathlib import Path

import yaml

W = 2 * math.pi


def sine_trajectory_file(path: Path, duration: float, rate: float = 50.0,
                         joints: tuple[str, ...] = ("joint1", "joint2")) -> Path:
    """sin(2πt) on every joint as a JointTrajectory file: positions, velocities and
    accelerations every 1/rate s from t = 0 (the paper's reference, sampled)."""
    points = []
    for k in range(int(round(duration * rate)) + 1):
        t = k / rate
        s, c = math.sin(W * t), math.cos(W * t)
        n = len(joints)
        points.append({"positions": [s] * n, "velocities": [W * c] * n,
                       "accelerations": [-W * W * s] * n, "time_from_start": t})
    path.write_text(yaml.safe_dump({"joint_names": list(joints), "points": points}))
    return path
