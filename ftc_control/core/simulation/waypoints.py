"""Random positions-only waypoints inside a robot's limits, for robustness studies.

The studies of docs/robustness.md, ``bench/eval_robustness.py`` and the tests draw the
motions they check with :func:`random_waypoints`: five waypoints inside the joint limits,
timed for a share of the velocity limits, optionally away from collisions (a motion through
the robot's own base is blocked by MuJoCo's contacts, as on the real arm, and says nothing of
the controller).
"""
from __future__ import annotations

import copy
from typing import Any, Callable

import numpy as np

from ftc_control.core.control.trajectory import TrajectoryCommand, TrajectoryPoint

#: Tries per waypoint before :func:`random_waypoints` gives up on a collision-free one.
TRIES = 200


def random_waypoints(seed: int, model: Any, q0: np.ndarray, *, count: int = 5,
                     margin: float = 0.05, speed: float = 0.6,
                     with_velocities: bool | None = None,
                     collides: Callable[[np.ndarray], bool] | None = None,
                     checks_per_segment: int = 40) -> TrajectoryCommand:
    """A JointTrajectory command of ``count`` random waypoints.

    Parameters
    ----------
    seed : int
        Seed of the draw.
    model : RobotModel
        Its ``joints``, ``lower``, ``upper`` and ``velocity_limit`` (rad, rad/s).
    q0 : ndarray, shape (n,)
        Where the arm starts (rad).
    count : int
        Waypoints.
    margin : float
        Share of each joint's range kept free at both ends.
    speed : float
        Share of the velocity limits a segment may need at its peak (a quintic-like profile
        peaks at about twice the mean speed).
    with_velocities : bool, optional
        Velocities at the inner points (a fifth of the neighbours' central difference);
        default: for odd seeds.
    collides : callable, optional
        ``collides(q) -> bool``; each segment's straight joint-space line is checked at
        ``checks_per_segment`` points and a waypoint redrawn while it collides.
    checks_per_segment : int
        Points checked per segment.

    Returns
    -------
    TrajectoryCommand
        Times on the 1 kHz grid, the first point at least 0.8 s after the start.

    Raises
    ------
    RuntimeError
        When no collision-free waypoint was found in :data:`TRIES` draws.
    """
    rng = np.random.default_rng(seed)
    lo = np.asarray(model.lower, float)
    hi = np.asarray(model.upper, float)
    lo = np.where(np.isfinite(lo), lo, -np.pi)
    hi = np.where(np.isfinite(hi), hi, np.pi)
    vmax = np.asarray(model.velocity_limit, float)
    vmax = np.where(np.isfinite(vmax), vmax, 2.0)
    span = hi - lo
    prev = np.asarray(q0, float)
    pts: list[np.ndarray] = []
    for i in range(count):
        for _ in range(TRIES):
            p = lo + span * (margin + (1.0 - 2.0 * margin) * rng.uniform(size=lo.size))
            if collides is None or not _segment_collides(prev, p, collides,
                                                         checks_per_segment):
                break
        else:
            raise RuntimeError(f"no collision-free waypoint {i} in {TRIES} draws (seed {seed})")
        pts.append(p)
        prev = p
    vel = (seed % 2 == 1) if with_velocities is None else with_velocities
    out = []
    t = 0.0
    prev = np.asarray(q0, float)
    for i, p in enumerate(pts):
        t += max(0.8, float(np.max(2.0 * np.abs(p - prev) / (speed * vmax))))
        v = (0.2 * (pts[i + 1] - pts[i - 1]) / 2.0 if (vel and 0 < i < count - 1)
             else np.zeros(0))
        out.append(TrajectoryPoint(p, v, np.zeros(0), np.zeros(0),
                                   int(round(t * 1e3)) * 1_000_000))
        prev = p
    return TrajectoryCommand(tuple(model.joints), tuple(out))


def _segment_collides(a: np.ndarray, b: np.ndarray, collides: Callable[[np.ndarray], bool],
                      checks: int) -> bool:
    return any(collides(a + s * (b - a)) for s in np.linspace(0.0, 1.0, checks))


def mujoco_collision_check(arm: Any, clearance: float = 0.005) -> Callable[[np.ndarray], bool]:
    """``collides(q)`` for a :class:`~ftc_control.core.dynamics.mujoco_model.MujocoArm`:
    whether two geoms that may collide come closer than ``clearance`` (m) at ``q`` (MuJoCo's
    contact margin on a copy of the model). Pairs of a body and its parent are not checked,
    the world and the first links included (MuJoCo leaves those to its own filter, which
    spares parent and child but not the world's children, whose meshes touch at the joint)."""
    import mujoco
    m = copy.copy(arm.model)
    m.geom_margin[:] = clearance
    d = mujoco.MjData(m)
    parent = m.body_parentid

    def collides(q: np.ndarray) -> bool:
        d.qpos[arm.qadr] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_collision(m, d)
        for c in d.contact[:d.ncon]:
            b1, b2 = m.geom_bodyid[c.geom1], m.geom_bodyid[c.geom2]
            if parent[b1] != b2 and parent[b2] != b1:
                return True
        return False

    return collides
