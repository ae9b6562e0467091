"""core/control/trajectory.py: acceptance (JTC rules, refusals), interpolation, sampling.

The interpolation is checked against independent constructions: the polynomial conditions
solved as a linear system, scipy's clamped CubicSpline, sin(2πt) itself; the rules against
their statement in joint_trajectory_controller's documentation (docs/trajectories.md).
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from ftc_control.core.control import trajectory as tr
from ftc_control.core.control.trajectory import (FollowerState, TrajectoryCommand,
                                                 TrajectoryConfig, TrajectoryPoint, accept,
                                                 follow, hold_trajectory, sample)
from ftc_control.errors import FtcInputError, FtcTrajectoryError

J = ("j1", "j2", "j3")
MS = 1_000_000
S = 1_000_000_000


def pt(p, t_ns, v=(), a=(), e=()) -> TrajectoryPoint:
    return TrajectoryPoint(np.asarray(p, float), np.asarray(v, float), np.asarray(a, float),
                           np.asarray(e, float), int(t_ns))


def cmd(points, names=J, stamp=0) -> TrajectoryCommand:
    return TrajectoryCommand(tuple(names), tuple(points), int(stamp))


def unlimited(**kw) -> TrajectoryConfig:
    return TrajectoryConfig.unlimited(J, stop_deceleration=4.0, **kw)


def limited(**kw) -> TrajectoryConfig:
    n = len(J)
    return TrajectoryConfig(J, np.full(n, -1.0), np.full(n, 1.0), np.full(n, 2.0),
                            np.full(n, 4.0), **kw)


def states(traj, stamps):
    """q, q̇, q̈ at many stamps, vectorized with numpy (beside the compiled sampler: the
    same piecewise polynomials, another evaluation; test_sampler_agrees_with_numpy)."""
    stamps = np.asarray(stamps, dtype=np.int64)
    m = traj.coeffs.shape[0]
    n = traj.n_joints
    q = np.tile(traj.end, (stamps.size, 1))
    v = np.zeros((stamps.size, n))
    a = np.zeros((stamps.size, n))
    if m == 0:
        return q, v, a
    inside = stamps < traj.breaks_ns[-1]
    i = np.clip(np.searchsorted(traj.breaks_ns, stamps[inside], side="right") - 1, 0, m - 1)
    tau = (np.maximum(stamps[inside], traj.breaks_ns[0]) - traj.breaks_ns[i]) * 1e-9
    c = traj.coeffs[i]                                   # (k, n, 6)
    pw = tau[:, None, None] ** np.arange(6)
    q[inside] = np.sum(c * pw, axis=2)
    k = np.arange(6)
    v[inside] = np.sum(c[..., 1:] * k[1:] * pw[..., :5], axis=2)
    a[inside] = np.sum(c[..., 2:] * (k[2:] * (k[2:] - 1)) * pw[..., :4], axis=2)
    return q, v, a


def run_1khz(traj, t0, t1):
    stamps = np.arange(int(t0), int(t1) + 1, MS)
    return stamps, *states(traj, stamps)


def velocity_is_continuous(traj, t0, t1) -> bool:
    """At 1 kHz the velocity changes per period by at most the acceleration bound x dt (the
    bound: max |q̈_d| sampled every 10 µs, and at the breaks)."""
    _, _, v, _ = run_1khz(traj, t0, t1)
    dense = np.arange(int(t0), int(t1) + 1, 10_000)
    b = traj.breaks_ns[(traj.breaks_ns >= t0) & (traj.breaks_ns <= t1)]
    _, _, acc = states(traj, np.concatenate([dense, b, b - 1]))
    bound = np.abs(acc).max(axis=0) * 1e-3 * (1 + 1e-6) + 1e-12
    return bool(np.all(np.abs(np.diff(v, axis=0)) <= bound))


def random_waypoints(rng, m=8, lo=-0.9, hi=0.9):
    dt = rng.uniform(0.3, 1.0, m)
    t_ns = np.round(np.cumsum(dt) * 1e9).astype(np.int64)
    return t_ns, rng.uniform(lo, hi, (m, len(J)))


HOLD0 = hold_trajectory(J, np.zeros(3), 0)


# --------------------------------------------------------------------------- polynomials


def _hermite_solve(p0, v0, a0, p1, v1, a1, h):
    """Quintic through the six conditions by a linear solve (independent of the formulas)."""
    rows = []
    for t in (0.0, h):
        rows.append([t ** k for k in range(6)])
        rows.append([k * t ** (k - 1) if k else 0.0 for k in range(6)])
        rows.append([k * (k - 1) * t ** (k - 2) if k > 1 else 0.0 for k in range(6)])
    rhs = [p0, v0, a0, p1, v1, a1]
    rhs = [rhs[0], rhs[1], rhs[2], rhs[3], rhs[4], rhs[5]]
    return np.linalg.solve(np.array(rows), np.array(rhs))


def test_quintic_and_cubic_hermite_match_their_conditions() -> None:
    rng = np.random.default_rng(0)
    for _ in range(20):
        p0, v0, a0, p1, v1, a1 = rng.normal(size=6)
        h = rng.uniform(0.01, 3.0)
        c = tr._quintic(np.array([p0]), np.array([v0]), np.array([a0]), np.array([p1]),
                        np.array([v1]), np.array([a1]), np.array([h]))[0]
        np.testing.assert_allclose(c, _hermite_solve(p0, v0, a0, p1, v1, a1, h),
                                   rtol=1e-9, atol=1e-9 / h ** 5)
        c3 = tr._cubic(np.array([p0]), np.array([v0]), np.array([p1]), np.array([v1]),
                       np.array([h]))[0]
        poly = np.polynomial.Polynomial(c3)
        assert poly(0) == pytest.approx(p0) and poly(h) == pytest.approx(p1)
        assert poly.deriv()(0) == pytest.approx(v0) and poly.deriv()(h) == pytest.approx(v1)


def test_taylor_shift_is_the_same_polynomial() -> None:
    rng = np.random.default_rng(1)
    c = rng.normal(size=(4, 2, 6))
    d = rng.uniform(0, 1, 4)
    shifted = tr._shift(c, d)
    for s in range(4):
        for j in range(2):
            for x in (0.0, 0.3, 0.7):
                assert np.polyval(shifted[s, j][::-1], x) == pytest.approx(
                    np.polyval(c[s, j][::-1], x + d[s]), rel=1e-12, abs=1e-12)


# --------------------------------------------------------------------------- interpolation


def test_the_papers_sine_as_a_50_hz_quintic_trajectory_is_the_sine() -> None:
    """Positions, velocities and accelerations of sin(2πt) every 20 ms: the quintic Hermite
    reference equals sin(2πt) to 1e-6 rad (the error bound is f⁽⁶⁾ h⁶ / (6! 2⁶) ≈ 8.5e-11)."""
    w = 2 * math.pi
    points = []
    for k in range(151):
        t = k * 0.02
        s, c = math.sin(w * t), math.cos(w * t)
        points.append(pt([s] * 3, k * 20 * MS, [w * c] * 3, [-w * w * s] * 3))
    state = FollowerState()
    worst = worst_v = 0.0
    for k in range(3001):
        step = follow(state, k * MS, np.full(3, 0.2), [cmd(points)] if k == 0 else [],
                      unlimited())
        state = step.state
        worst = max(worst, abs(step.qd[0] - math.sin(w * k * 1e-3)))
        worst_v = max(worst_v, abs(step.vd[0] - w * math.cos(w * k * 1e-3)))
    assert worst < 1e-6
    assert worst <= 1.01 * w ** 6 * 0.02 ** 6 / (math.factorial(6) * 2 ** 6)
    assert worst_v < 1e-6


@pytest.mark.parametrize("seed", range(5))
def test_positions_only_random_waypoints(seed: int) -> None:
    """A C² spline: every waypoint exactly at its time, q̇ continuous (jump per period at
    most max|q̈| dt), q̈ continuous at the knots, at rest at the end; inside the run it is
    scipy's clamped cubic spline through the same points."""
    rng = np.random.default_rng(seed)
    t_ns, P = random_waypoints(rng)
    start = hold_trajectory(J, rng.uniform(-0.5, 0.5, 3), 0)
    traj = accept(start, cmd([pt(P[i], t_ns[i]) for i in range(len(t_ns))]), 0, unlimited())
    for i in range(len(t_ns)):
        q, _, _, _ = sample(traj, int(t_ns[i]))
        np.testing.assert_allclose(q, P[i], rtol=0, atol=1e-9)
    stamps, q, v, a = run_1khz(traj, 0, t_ns[-1] + S)
    assert velocity_is_continuous(traj, 0, t_ns[-1] + S)
    for b in traj.breaks_ns[1:-1]:
        _, _, a_left, _ = sample(traj, int(b) - 1)
        _, _, a_right, _ = sample(traj, int(b))
        _, _, a_left2, _ = sample(traj, int(b) - 2)
        jerk = np.abs(a_left - a_left2)           # what 1 ns of time does anyway
        assert np.all(np.abs(a_right - a_left) <= 2 * jerk + 1e-9)
    np.testing.assert_array_equal(v[-1], 0.0)
    np.testing.assert_array_equal(a[-1], 0.0)
    np.testing.assert_array_equal(q[-1], P[-1])
    # the inner segments are the clamped cubic spline from the start's velocity (0) to rest
    knots = np.concatenate([[0], t_ns]) * 1e-9
    cs = CubicSpline(knots, np.vstack([start.end, P]), bc_type=((1, np.zeros(3)),
                                                                 (1, np.zeros(3))))
    inner = (stamps >= t_ns[0]) & (stamps <= t_ns[-2])
    np.testing.assert_allclose(q[inner], cs(stamps[inner] * 1e-9), rtol=0, atol=1e-9)


def test_cubic_segments_with_positions_and_velocities() -> None:
    """Points with positions and velocities: cubic Hermite between them (JTC's cubic): the
    velocities are met, and the polynomial has degree 3."""
    pts = [pt([0.1, 0.2, 0.3], 1 * S, [0.1, 0.0, -0.1]),
           pt([0.4, 0.1, 0.0], 2 * S, [0.2, -0.1, 0.0]),
           pt([0.0, 0.0, 0.0], 3 * S, [0.0, 0.0, 0.0])]
    traj = accept(HOLD0, cmd(pts), 0, unlimited())
    for p in pts:
        q, v, _, _ = sample(traj, p.time_from_start_ns)
        np.testing.assert_allclose(q, p.positions, atol=1e-12)
        np.testing.assert_allclose(v, p.velocities, atol=1e-12)
    i = int(np.searchsorted(traj.breaks_ns, 1 * S, side="right")) - 1
    np.testing.assert_array_equal(traj.coeffs[i, :, 4:], 0.0)


def test_quintic_segments_meet_positions_velocities_and_accelerations() -> None:
    pts = [pt([0.1, 0.2, 0.3], 1 * S, [0.1, 0.0, -0.1], [1.0, -1.0, 0.5]),
           pt([0.4, 0.1, 0.0], 2 * S, [0.2, -0.1, 0.0], [0.0, 0.3, -0.2])]
    traj = accept(HOLD0, cmd(pts), 0, unlimited())
    for p in pts:
        q, v, a, _ = sample(traj, p.time_from_start_ns)
        np.testing.assert_allclose(np.concatenate([q, v, a]),
                                   np.concatenate([p.positions, p.velocities,
                                                   p.accelerations]), atol=1e-9)


def test_mixed_points_keep_the_acceleration_continuous_where_they_allow() -> None:
    """Positions-only points next to a cubic segment take its end accelerations, so q̈ is
    continuous everywhere but between two cubic segments."""
    pts = [pt([0.2, 0.0, 0.1], 1 * S), pt([0.5, 0.3, 0.0], 2 * S, [0.1, 0.2, 0.0]),
           pt([0.3, 0.5, -0.2], 3 * S, [-0.2, 0.1, 0.0]), pt([0.0, 0.2, 0.0], 4 * S),
           pt([0.1, 0.1, 0.1], 5 * S)]
    traj = accept(HOLD0, cmd(pts), 0, unlimited())
    for b in traj.breaks_ns[1:-1]:
        a_l = sample(traj, int(b) - 1)[2]
        a_r = sample(traj, int(b))[2]
        np.testing.assert_allclose(a_l, a_r, atol=1e-6)


# --------------------------------------------------------------------------- the rules


def test_first_sample_holds_the_measured_position_until_a_trajectory_arrives() -> None:
    q0 = np.array([0.3, -0.2, 0.1])
    state = FollowerState()
    for k in range(5):
        step = follow(state, k * MS, q0 + k, [], unlimited())    # later measurements differ
        state = step.state
        np.testing.assert_array_equal(step.qd, q0)
        np.testing.assert_array_equal(step.vd, 0.0)


def test_start_from_the_current_state() -> None:
    """Spliced mid-motion, the new trajectory starts at the reference's position, velocity
    and acceleration at that instant: nothing jumps."""
    a = accept(HOLD0, cmd([pt([0.8, -0.5, 0.3], 2 * S)]), 0, unlimited())
    now = 700 * MS
    before = sample(a, now)
    b = accept(a, cmd([pt([-0.4, 0.4, 0.0], 1 * S)]), now, unlimited())
    after = sample(b, now)
    for x, y in zip(before[:3], after[:3]):
        np.testing.assert_allclose(x, y, rtol=0, atol=1e-12)
    assert velocity_is_continuous(b, now - 50 * MS, now + 50 * MS)


def test_replace_mid_motion() -> None:
    """A new trajectory replaces the not-yet-executed part from its start: the reference is
    the old one before now, passes the new points after."""
    a = accept(HOLD0, cmd([pt([0.8, -0.5, 0.3], 1 * S), pt([0.0, 0.2, 0.6], 2 * S)]), 0,
               unlimited())
    now = 1200 * MS
    b = accept(a, cmd([pt([-0.4, 0.4, 0.0], 1 * S)]), now, unlimited())
    for x, y in zip(sample(a, now)[:3], sample(b, now)[:3]):
        np.testing.assert_array_equal(x, y)
    assert b.splice_ns == now and b.breaks_ns[0] <= now     # the past is not kept
    np.testing.assert_allclose(sample(b, now + S)[0], [-0.4, 0.4, 0.0], atol=1e-12)
    # the old trajectory's second point is not visited
    assert not np.allclose(sample(b, 2 * S)[0], [0.0, 0.2, 0.6], atol=0.05)


def test_future_start() -> None:
    """header.stamp in the future: the current reference goes on until then; the points are
    due at stamp + time_from_start."""
    a = accept(HOLD0, cmd([pt([0.5, 0.5, 0.5], 1 * S)]), 0, unlimited())
    start = 3 * S
    b = accept(a, cmd([pt([-0.5, 0.0, 0.2], 1 * S)], stamp=start), 100 * MS, unlimited())
    for s in range(100 * MS, start + 1, 50 * MS):
        for x, y in zip(sample(a, s)[:3], sample(b, s)[:3]):
            np.testing.assert_array_equal(x, y)
    np.testing.assert_allclose(sample(b, start + S)[0], [-0.5, 0.0, 0.2], atol=1e-12)
    assert b.splice_ns == start and list(b.waypoint_ns) == [start + S]


def test_empty_message_stops_smoothly_and_holds() -> None:
    """An empty trajectory: from now the reference decelerates (no velocity jump, at most the
    stop deceleration beyond the acceleration it had) and holds where it stops."""
    cfg = unlimited()
    a = accept(HOLD0, cmd([pt([2.0, -2.0, 1.0], 2 * S)]), 0, cfg)
    now = 900 * MS
    q0, v0, a0, _ = sample(a, now)
    assert np.all(np.abs(v0) > 0.5)
    b = accept(a, cmd([], names=()), now, cfg)
    stamps, q, v, acc = run_1khz(b, now, now + 2 * S)
    np.testing.assert_allclose(v[0], v0, atol=1e-12)
    np.testing.assert_allclose(acc[0], a0, atol=1e-9)
    assert velocity_is_continuous(b, now, now + 2 * S)
    assert np.all(np.abs(acc) <= 4.0 + np.abs(a0) + 1e-9)
    t_stop = max(tr.MIN_STOP_S, 1.5 * np.max(np.abs(v0)) / 4.0)
    rest = stamps >= now + int(t_stop * S) + MS
    assert rest.any()
    np.testing.assert_array_equal(v[rest], 0.0)
    assert np.all(q[rest] == q[rest][0])
    # where it stops: p + v T/2 + a T²/12
    np.testing.assert_allclose(q[rest][0], q0 + v0 * t_stop / 2 + a0 * t_stop ** 2 / 12,
                               atol=1e-6)


def test_partial_joints() -> None:
    """allow_partial_joints_goal: the named joints follow, the others stop smoothly and
    hold; without it such a command is refused."""
    a = accept(HOLD0, cmd([pt([1.0, 1.0, 1.0], 2 * S)]), 0, unlimited())
    now = S
    _, v0, _, _ = sample(a, now)
    partial = cmd([pt([-0.3], S)], names=("j2",))
    b = accept(a, partial, now, unlimited(allow_partial_joints_goal=True))
    np.testing.assert_allclose(sample(b, 2 * S)[0][1], -0.3, atol=1e-12)
    stamps, q, v, acc = run_1khz(b, now, now + 3 * S)
    np.testing.assert_allclose(v[0], v0, atol=1e-12)
    assert velocity_is_continuous(b, now, now + 3 * S)
    for j in (0, 2):
        assert v[-1, j] == 0.0 and np.all(q[-500:, j] == q[-1, j])
    with pytest.raises(FtcTrajectoryError) as err:
        accept(a, partial, now, unlimited())
    assert err.value.field == "joint_names" and "allow_partial_joints_goal" in str(err.value)


def test_joints_in_any_order() -> None:
    pts = [pt([0.1, 0.2, 0.3], S, [0.0, 0.1, 0.0]), pt([0.3, -0.2, 0.0], 2 * S)]
    a = accept(HOLD0, cmd(pts), 0, unlimited())
    order = [2, 0, 1]
    swapped = [p._replace(positions=p.positions[order],
                          velocities=p.velocities[order] if p.velocities.size else p.velocities)
               for p in pts]
    b = accept(HOLD0, cmd(swapped, names=[J[i] for i in order]), 0, unlimited())
    np.testing.assert_array_equal(a.coeffs, b.coeffs)


def test_hold_at_the_end() -> None:
    """After the last point the reference holds it; a last point given with a velocity is
    passed as given, then the reference settles back to it and holds it."""
    a = accept(HOLD0, cmd([pt([0.5, 0.1, -0.2], S)]), 0, unlimited())
    for s in (S, 2 * S, 100 * S):
        q, v, acc, _ = sample(a, s)
        np.testing.assert_array_equal(q, [0.5, 0.1, -0.2])
        assert not v.any() and not acc.any()
    moving = accept(HOLD0, cmd([pt([0.5, 0.1, -0.2], S, [0.4, -0.2, 0.0])]), 0, unlimited())
    np.testing.assert_allclose(sample(moving, S)[1], [0.4, -0.2, 0.0], atol=1e-12)
    stamps, q, v, acc = run_1khz(moving, S, 3 * S)
    assert np.all(np.abs(acc) <= 4.0 + 1e-9)
    assert velocity_is_continuous(moving, S - 10 * MS, 3 * S)
    np.testing.assert_array_equal(q[-1], [0.5, 0.1, -0.2])


def test_a_first_point_due_now() -> None:
    """Before the first sample a first point due now is where the reference begins; later it
    is dropped as reached (the reference never jumps)."""
    point0 = pt([0.3, 0.3, 0.3], 0, [1.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    c = cmd([point0, pt([0.5, 0.5, 0.5], S)])
    first = follow(FollowerState(), 0, np.zeros(3), [c], unlimited())
    np.testing.assert_array_equal(first.qd, [0.3, 0.3, 0.3])
    np.testing.assert_array_equal(first.vd, [1.0, 0.0, 0.0])
    later = accept(HOLD0, c, 5 * MS, unlimited(), started=True)
    np.testing.assert_array_equal(sample(later, 5 * MS)[0], np.zeros(3))
    assert later.notes and "dropped" in later.notes[0]
    with pytest.raises(FtcTrajectoryError, match="nothing to follow"):
        accept(HOLD0, cmd([point0]), 5 * MS, unlimited())


# --------------------------------------------------------------------------- refusals

GOOD = [pt([0.1, 0.2, 0.3], S), pt([0.2, 0.1, 0.0], 2 * S)]
REFUSED = [
    ("unknown joint", cmd(GOOD, names=("j1", "j2", "elbow")), 0, "joint_names[2]", "unknown"),
    ("duplicate joint", cmd(GOOD, names=("j1", "j2", "j1")), 0, "joint_names[2]", "twice"),
    ("partial", cmd([pt([0.1], S)], names=("j1",)), 0, "joint_names", "missing"),
    ("no joint names", cmd(GOOD, names=()), 0, "joint_names", "empty"),
    ("positions size", cmd([GOOD[0], pt([0.1, 0.2], 2 * S)]), 0, "points[1].positions",
     "expected 3"),
    ("velocities size", cmd([pt([0.1, 0.2, 0.3], S, [0.0])]), 0, "points[0].velocities",
     "expected 3"),
    ("accelerations size", cmd([pt([0.1, 0.2, 0.3], S, [0, 0, 0], [0, 0])]), 0,
     "points[0].accelerations", "expected 3"),
    ("effort size", cmd([pt([0.1, 0.2, 0.3], S, e=[1.0])]), 0, "points[0].effort",
     "expected 3"),
    ("accelerations without velocities", cmd([pt([0.1, 0.2, 0.3], S, (), [0, 0, 0])]), 0,
     "points[0].accelerations", "without velocities"),
    ("nan position", cmd([GOOD[0], pt([0.1, math.nan, 0.0], 2 * S)]), 0,
     "points[1].positions[1]", "finite"),
    ("inf velocity", cmd([pt([0.1, 0.2, 0.3], S, [0.0, 0.0, math.inf])]), 0,
     "points[0].velocities[2]", "finite"),
    ("nan acceleration", cmd([pt([0.1, 0.2, 0.3], S, [0, 0, 0], [math.nan, 0, 0])]), 0,
     "points[0].accelerations[0]", "finite"),
    ("nan effort", cmd([pt([0.1, 0.2, 0.3], S, e=[0.0, math.nan, 0.0])]), 0,
     "points[0].effort[1]", "finite"),
    ("equal times", cmd([GOOD[0], GOOD[1]._replace(time_from_start_ns=S)]), 0,
     "points[1].time_from_start", "not after"),
    ("decreasing times", cmd([GOOD[1], GOOD[0]]), 0, "points[1].time_from_start",
     "not after"),
    ("negative time", cmd([pt([0.1, 0.2, 0.3], -1)]), 0, "points[0].time_from_start",
     ">= 0"),
    ("start in the past", cmd(GOOD, stamp=1 * S), 2500 * MS, "header.stamp", "in the past"),
    ("position outside the limits", cmd([GOOD[0], pt([0.1, 1.2, 0.0], 2 * S)]), 0,
     "points[1].positions[1]", "outside the joint limits"),
    ("interpolation outside the limits",       # a cubic segment overshooting to 1.14 rad
     cmd([pt([0.9, 0.0, 0.0], 1 * S, [1.5, 0.0, 0.0]), pt([0.95, 0.0, 0.0], 2 * S,
                                                         [0.0, 0.0, 0.0])]),
     0, "points[1]", "outside the joint limits"),
    ("velocity above the limit", cmd([pt([0.9, 0.0, 0.0], 400 * MS)]), 0, "points[0]",
     "above the velocity limit"),
]


@pytest.mark.parametrize("what, command, now, field, words", REFUSED,
                         ids=[r[0] for r in REFUSED])
def test_refusals_name_the_field_and_leave_the_motion(what: str, command: TrajectoryCommand,
                                                      now: int, field: str, words: str) -> None:
    cfg = limited()
    current = accept(hold_trajectory(J, np.zeros(3), 0),
                     cmd([pt([0.5, -0.5, 0.2], 2 * S), pt([0.0, 0.0, 0.0], 4 * S)]), 0, cfg)
    state = FollowerState(current, 0, True)
    step = follow(state, now, np.zeros(3), [command], cfg)
    (out,) = step.outcomes
    assert isinstance(out.error, FtcTrajectoryError) and isinstance(out.error, FtcInputError)
    assert out.error.field == field, str(out.error)
    assert str(out.error).startswith(field + ":") and words in str(out.error)
    assert step.state.trajectory is current                   # nothing half-applied
    for x, y in zip(sample(current, now)[:3], (step.qd, step.vd, step.ad)):
        np.testing.assert_array_equal(x, y)


def test_shape_preserving_interpolation_near_a_limit() -> None:
    """Waypoints next to a limit, where the C² spline overshoots it: accepted with knot
    states that keep each segment between its waypoints (said in the notes), still C²."""
    cfg = replace(limited(), velocity=np.full(3, 4.0))
    times = np.array([1000, 1600, 2200, 3500])
    pts = [pt([0.99, 0.0, 0.0], 1000 * MS), pt([0.2, 0.0, 0.0], 1600 * MS),
           pt([0.99, 0.0, 0.0], 2200 * MS), pt([0.0, 0.0, 0.0], 3500 * MS)]
    knots = np.concatenate([[0], times]) * 1e-3
    cs = CubicSpline(knots, [0.0, 0.99, 0.2, 0.99, 0.0], bc_type=((1, 0.0), (1, 0.0)))
    assert cs(np.linspace(0, 3.5, 3501)).max() > 1.0          # the spline would leave it
    traj = accept(HOLD0, cmd(pts), 0, cfg)
    assert any("shape-preserving" in n for n in traj.notes)
    stamps, q, v, acc = run_1khz(traj, 0, 4000 * MS)
    assert q[:, 0].max() <= 0.99 + 1e-12
    for p in pts:
        np.testing.assert_allclose(sample(traj, p.time_from_start_ns)[0], p.positions,
                                   atol=1e-12)
    assert velocity_is_continuous(traj, 0, 4000 * MS)
    with pytest.raises(FtcTrajectoryError, match="shape-preserving interpolation would not"):
        accept(HOLD0, cmd(pts), 0, limited())          # at 2 rad/s neither fits


def test_monotone_quintic_lemma() -> None:
    """The claim behind the shape-preserving knot states: a quintic Hermite segment with zero
    end accelerations and end slopes in [0, 2Δ] is monotone (checked on a grid)."""
    s = np.linspace(0.0, 1.0, 801)
    for v0 in np.linspace(0.0, 2.0, 21):
        for v1 in np.linspace(0.0, 2.0, 21):
            c = tr._quintic(np.zeros(1), np.array([v0]), np.zeros(1), np.ones(1),
                            np.array([v1]), np.zeros(1), np.ones(1))[0]
            slope = np.polyval(np.polynomial.polynomial.polyder(c)[::-1], s)
            assert slope.min() >= -1e-12, (v0, v1)


def test_nothing_non_finite_whatever_comes() -> None:
    """Random commands, some absurd: each is either refused with an FtcTrajectoryError or
    gives a finite reference everywhere."""
    rng = np.random.default_rng(7)
    for cfg in (unlimited(), limited()):
        current = HOLD0
        for _ in range(60):
            m = int(rng.integers(0, 4))
            scale = float(rng.choice([1.0, 1e3, 1e150, 1e300]))
            times = np.sort(rng.integers(0, 3 * S, m))
            pts = [pt(rng.normal(size=3) * scale, int(t),
                      rng.normal(size=3) * scale if rng.random() < 0.5 else ())
                   for t in times]
            c = cmd(pts, stamp=int(rng.integers(0, 2)) * S)
            try:
                current = accept(current, c, 0, cfg)
            except FtcTrajectoryError:
                continue
            _, q, v, a = run_1khz(current, 0, 4 * S)
            assert np.all(np.isfinite(q)) and np.all(np.isfinite(v)) and np.all(np.isfinite(a))


# --------------------------------------------------------------------------- sampling


def test_sampler_agrees_with_numpy() -> None:
    rng = np.random.default_rng(5)
    t_ns, P = random_waypoints(rng, m=12)
    traj = accept(HOLD0, cmd([pt(P[i], t_ns[i], P[i] * 0.1 if i % 3 else ())
                              for i in range(12)]), 0, unlimited())
    stamps = np.sort(rng.integers(-S, t_ns[-1] + 2 * S, 2000))
    q, v, a = states(traj, stamps)
    for k, s in enumerate(stamps):
        got = sample(traj, int(s))
        np.testing.assert_allclose(np.concatenate(got[:3]), np.concatenate([q[k], v[k], a[k]]),
                                   rtol=1e-12, atol=1e-9)


def test_the_segment_hint_changes_nothing() -> None:
    rng = np.random.default_rng(3)
    t_ns, P = random_waypoints(rng, m=40)
    traj = accept(HOLD0, cmd([pt(P[i], t_ns[i]) for i in range(40)]), 0, unlimited())
    stamps = np.concatenate([np.arange(0, t_ns[-1] + S, 7 * MS),
                             rng.integers(0, t_ns[-1] + S, 300)])     # forward, then jumps
    hint = 0
    for s in stamps:
        q, v, a, hint = sample(traj, int(s), hint)
        q0, v0, a0, _ = sample(traj, int(s), 0)
        np.testing.assert_array_equal(np.concatenate([q, v, a]), np.concatenate([q0, v0, a0]))
        assert 0 <= hint <= traj.coeffs.shape[0]


def test_trajectories_are_immutable() -> None:
    traj = accept(HOLD0, cmd(GOOD), 0, unlimited())
    with pytest.raises(ValueError):
        traj.coeffs[0, 0, 0] = 1.0
    with pytest.raises(ValueError):
        traj.breaks_ns[0] = 1


def test_accepted_ahead_of_time_keeps_the_stamps_before_its_now() -> None:
    """The realtime worker accepts with now = a predicted stamp (a lead ahead): with
    keep_from_ns the result still equals the current trajectory from the last answered stamp
    on, across the current trajectory's breaks in between."""
    a = accept(HOLD0, cmd([pt([0.3, 0.1, 0.0], 200 * MS), pt([0.0, 0.4, 0.2], 210 * MS),
                           pt([0.5, 0.5, 0.5], S)]), 0, unlimited())
    last, ahead = 195 * MS, 215 * MS          # a break of `a` (200, 210 ms) lies between
    b = accept(a, cmd([pt([-0.2, 0.0, 0.1], S)]), ahead, unlimited(), keep_from_ns=last)
    for s in range(last, ahead + 1, MS):
        for x, y in zip(sample(a, s)[:3], sample(b, s)[:3]):
            np.testing.assert_array_equal(x, y)
    without = accept(a, cmd([pt([-0.2, 0.0, 0.1], S)]), ahead, unlimited())
    assert without.breaks_ns[0] > last                   # what keep_from_ns is for


def test_the_velocity_check_finds_a_peak_between_coarse_samples() -> None:
    """A segment whose speed peaks 0.1 % above the limit between the 16 coarse samples:
    refused (the interpolation is checked every 0.5 ms); just below the limit: accepted."""
    cfg = TrajectoryConfig(J, np.full(3, -10.0), np.full(3, 10.0), np.full(3, 2.0),
                           np.full(3, 4.0))
    # a smoothstep of height d over T peaks at 1.875 d / T at its middle
    T = 2 * S
    for factor, refused in ((1.001, True), (0.999, False)):
        d = factor * 2.0 * 2.0 / 1.875
        c = cmd([pt([d, 0.0, 0.0], T)])
        if refused:
            with pytest.raises(FtcTrajectoryError, match="above the velocity limit"):
                accept(HOLD0, c, 0, cfg)
        else:
            traj = accept(HOLD0, c, 0, cfg)
            _, v, _ = states(traj, np.arange(0, T + 1, 100_000))
            assert np.abs(v).max() <= 2.0
