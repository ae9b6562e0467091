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


def excitation(model: Any, q0: np.ndarray, *, duration: float = 20.0, base_hz: float = 0.1,
               harmonics: int = 5, reach: float = 0.6, speed: float = 0.5,
               every: float = 0.05, seed: int = 0,
               collides: Callable[[np.ndarray], bool] | None = None) -> TrajectoryCommand:
    """An excitation trajectory for identification (``ftc identify``): per joint a sum of
    ``harmonics`` cosines of the fundamental ``base_hz``, ``q_i(t) = q0_i + s_i Σ_k a_ik (1 -
    cos(2π k f t))``, which starts at rest at ``q0`` and moves into the joint's range (``s_i``
    towards the farther limit), as points every ``every`` s with their velocities and
    accelerations (the controller's quintic segments then follow it exactly).

    Parameters
    ----------
    model : RobotModel
        ``joints``, ``lower``, ``upper``, ``velocity_limit``.
    q0 : ndarray, shape (n,)
        The start (rad), at rest.
    duration : float
        Seconds; a whole number of fundamental periods returns to ``q0`` at rest.
    base_hz, harmonics : float, int
        The fundamental and the number of its harmonics.
    reach : float
        Share of the room between ``q0`` and the farther limit (5 % kept free) the motion may
        use.
    speed : float
        Share of the velocity limits the motion may reach.
    every : float
        Seconds between points.
    seed : int
        Seed of the harmonics' weights.
    collides : callable, optional
        ``collides(q) -> bool``: the amplitudes shrink by a fifth until no sample collides.

    Raises
    ------
    RuntimeError
        When no amplitude keeps the motion free of collisions.
    """
    rng = np.random.default_rng(seed)
    n = len(model.joints)
    q0 = np.asarray(q0, float)
    lo = np.asarray(model.lower, float)
    hi = np.asarray(model.upper, float)
    lo = np.where(np.isfinite(lo), lo, q0 - np.pi)
    hi = np.where(np.isfinite(hi), hi, q0 + np.pi)
    vmax = np.asarray(model.velocity_limit, float)
    vmax = np.where(np.isfinite(vmax), vmax, 2.0)
    span = hi - lo
    up, down = hi - 0.05 * span - q0, q0 - (lo + 0.05 * span)
    sign = np.where(up >= down, 1.0, -1.0)
    room = reach * np.maximum(np.maximum(up, down), 0.0)
    k = np.arange(1, harmonics + 1)
    w = 2.0 * np.pi * base_hz * k
    weights = rng.uniform(0.3, 1.0, size=(n, harmonics)) / k      # less at the harmonics
    # the largest excursion of Σ a (1 - cos) is at most 2 Σ a; the peak speed Σ a ω
    scale = np.minimum(room / (2.0 * weights.sum(axis=1)), speed * vmax / (weights @ w))
    t = np.arange(0.0, duration + 1e-9, every)
    for _ in range(12):
        a = weights * scale[:, None]
        q = q0 + sign * ((a[:, None, :] * (1.0 - np.cos(w[None, None, :] * t[None, :, None])))
                         .sum(axis=2)).T
        if collides is None or not any(collides(x) for x in q[::2]):
            break
        scale *= 0.8
    else:
        raise RuntimeError("no excitation amplitude keeps the motion free of collisions")
    v = sign * ((a[:, None, :] * w * np.sin(w[None, None, :] * t[None, :, None])).sum(axis=2)).T
    acc = sign * ((a[:, None, :] * w ** 2 * np.cos(w[None, None, :] * t[None, :, None]))
                  .sum(axis=2)).T
    pts = tuple(TrajectoryPoint(q[i], v[i], acc[i], np.zeros(0),
                                int(round(t[i] * 1e3)) * 1_000_000)
                for i in range(1, t.size))
    return TrajectoryCommand(tuple(model.joints), pts)
