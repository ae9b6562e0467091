"""Joint trajectories as the controller follows them: trajectory_msgs/JointTrajectory semantics.

A :class:`TrajectoryCommand` is a JointTrajectory message as plain arrays (made by
:mod:`ftc_control.messages.joint_trajectory` from a message, a bag or a YAML file). The
controller's reference is a :class:`Trajectory`: immutable piecewise polynomials in the local
time of each segment, stamps in integer nanoseconds. Three pure functions work on them:

* :func:`accept` splices a command into the current trajectory, or raises
  :class:`~ftc_control.errors.FtcTrajectoryError` naming the field and the point (the current
  trajectory is then unchanged: nothing is half-applied);
* :func:`sample` evaluates q_d, q̇_d, q̈_d at a stamp, with a segment hint, so that a
  control loop walks forward through the segments instead of searching from the first;
* :func:`follow` is one control period of a follower (create the hold at the first sample,
  accept what arrived, sample), the same in the node and in ``ftc sim``.

Semantics (those of ros2_control's joint_trajectory_controller topic, docs/trajectories.md):

* the command starts at ``header.stamp``; 0 means now (the stamp of the measurement being
  answered). Point ``i`` is due at ``start + time_from_start[i]``; times must increase
  strictly, and the first point must not be due before now;
* the new trajectory replaces the current one from ``max(start, now)`` on (the splice
  instant); the first segment starts from the current reference state there (position,
  velocity and acceleration), so the reference never jumps. A first point due exactly at the
  splice instant is dropped as reached, except before the first sample, where nothing has
  been published yet and the command defines where the reference begins;
* joints are matched by name, in any order; with ``allow_partial_joints_goal`` the joints a
  command leaves out stop smoothly and hold (below); otherwise a partial command is refused;
* after the last point the reference holds it. A last point given with a non-zero velocity
  or acceleration is passed as given, then a settling segment brings the reference back to
  rest at that point;
* a command without points stops: every joint decelerates smoothly and holds where it stops.

Interpolation, per segment, from what the points give (the splice state always has
position, velocity and acceleration):

* positions, velocities and accelerations at both ends: the quintic polynomial matching
  them (quintic Hermite interpolation);
* positions and velocities at both ends, no acceleration at either: the cubic polynomial
  matching them (cubic Hermite), as joint_trajectory_controller does; q̈_d jumps where two
  such segments meet, which the points leave no choice about;
* a run of points with positions only: the clamped cubic spline through them (C², the
  velocities at the run's ends as given, de Boor, *A Practical Guide to Splines*, ch. IV)
  gives each point a velocity and an acceleration; each segment is then the quintic Hermite
  polynomial of its two knot states. Inside the run this *is* the cubic spline (a cubic
  matches its own knot states); in the run's end segments it meets the acceleration of the
  neighbouring segment or of the splice state, so q̈_d is continuous there too. A
  positions-only last point is reached at rest (velocity and acceleration 0: the hold).

Where a knot has a velocity but no acceleration and its neighbours do not fix one, its
acceleration is the mean of the one-sided cubic Hermite values, or the spline's. So q̇_d is
continuous everywhere, and q̈_d everywhere except between two cubic segments.

Stops (an empty command, the joints a partial command leaves out) follow a quartic in time
from the state (p, v, a) to rest: velocity ``v h00(s) + a T h10(s)`` with the cubic Hermite
basis (s = τ/T), so the joint stops at ``p + v T/2 + a T²/12``. ``T = 1.5 |v| / d`` for the
configured deceleration ``d`` (the slowest joint sets it for all), at least
:data:`MIN_STOP_S`: its deceleration is at most ``d`` beyond the acceleration it had. The
settling segment after a moving last point is the quintic Hermite polynomial back to
(p, 0, 0), ``T = c |v| / d`` with ``c = max |H1''| ≈ 3.94`` (H1 the quintic Hermite
velocity basis), at least :data:`MIN_STOP_S`.

Refused (each naming the field and the point): unknown or duplicate joint names, a partial
command without ``allow_partial_joints_goal``, array sizes that do not match
``joint_names`` (accelerations need velocities), non-finite values, times that do not
increase, a start in the past beyond the first point, positions outside the joint limits
(at the points, and of the interpolation between them: sampled every 0.5 ms, and at least
:data:`CHECK_SAMPLES` times per segment), and a sampled velocity above the velocity limit.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple, Sequence

import numpy as np
from numba import njit

from ftc_control.errors import FtcTrajectoryError

NS = 1_000_000_000
#: Shortest stop or settling segment (s).
MIN_STOP_S = 0.1
#: Longest (a longer one comes from absurd velocities: refused) (s).
MAX_STOP_S = 3600.0
#: Samples per segment (beyond its ends) at which positions and velocities are checked: at
#: least this many, and at least one every CHECK_STEP_S (a hundred thousand at most).
CHECK_SAMPLES = 16
CHECK_STEP_S = 0.0005
CHECK_MAX_SAMPLES = 100_000
#: max |H1''(s)| on [0, 1] of the quintic Hermite basis H1(s) = s - 6s³ + 8s⁴ - 3s⁵ (the
#: velocity's weight): at s = (16 - √76)/30.
_S_STAR = (16.0 - math.sqrt(76.0)) / 30.0
SETTLE_PEAK = abs(-36.0 * _S_STAR + 96.0 * _S_STAR ** 2 - 60.0 * _S_STAR ** 3)
#: Peak of |h00'(s)| = |6s² - 6s| on [0, 1] (at s = 1/2), the stop's deceleration per |v|/T.
STOP_PEAK = 1.5


# --------------------------------------------------------------------------- commands


class TrajectoryPoint(NamedTuple):
    """One trajectory_msgs/JointTrajectoryPoint as arrays (any length: checked on accept).

    A named tuple: a decoder makes a thousand of them per message (a frozen dataclass costs
    five times as much to build).

    Parameters
    ----------
    positions, velocities, accelerations, effort : ndarray, shape (k,) or (0,)
        rad, rad/s, rad/s², N·m, in the order of the command's ``joint_names``. ``effort`` is
        checked (size, finite) and otherwise not used: the law computes the torque.
    time_from_start_ns : int
        ``time_from_start`` (ns).
    """

    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    effort: np.ndarray
    time_from_start_ns: int


@dataclass(frozen=True, eq=False)
class TrajectoryCommand:
    """A JointTrajectory message as plain data.

    Parameters
    ----------
    joint_names : tuple of str
    points : tuple of TrajectoryPoint
        Empty: stop.
    stamp_ns : int
        ``header.stamp`` (ns since the epoch of the controller's clock); 0: start now.
    """

    joint_names: tuple[str, ...]
    points: tuple[TrajectoryPoint, ...]
    stamp_ns: int = 0

    def describe(self) -> str:
        """``'7 joints, 12 points, start now'`` (for log lines)."""
        start = "start now" if self.stamp_ns == 0 else f"start {self.stamp_ns * 1e-9:.9g} s"
        return f"{len(self.joint_names)} joints, {len(self.points)} points, {start}"


@dataclass(frozen=True, eq=False)
class TrajectoryConfig:
    """What the controller knows about its joints when it accepts a command.

    Parameters
    ----------
    joints : tuple of str
        The controller's joints (its order).
    lower, upper : ndarray, shape (n,)
        Position limits (rad); -inf / inf where none.
    velocity : ndarray, shape (n,)
        Velocity limits (rad/s); inf where none.
    stop_deceleration : ndarray, shape (n,)
        Deceleration of stops and settling (rad/s²), > 0.
    allow_partial_joints_goal : bool
        Accept commands naming only some joints (the others stop and hold).
    check_limits : bool
        Refuse commands leaving the position or velocity limits.
    """

    joints: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    stop_deceleration: np.ndarray
    allow_partial_joints_goal: bool = False
    check_limits: bool = True

    @classmethod
    def unlimited(cls, joints: Sequence[str], stop_deceleration: float = 5.0,
                  **kw: bool) -> TrajectoryConfig:
        """A configuration without limits (a robot model without a URDF)."""
        n = len(joints)
        return cls(tuple(joints), np.full(n, -np.inf), np.full(n, np.inf), np.full(n, np.inf),
                   np.full(n, float(stop_deceleration)), **kw)

    @property
    def n_joints(self) -> int:
        """Number of joints."""
        return len(self.joints)


# --------------------------------------------------------------------------- the trajectory


@dataclass(frozen=True, eq=False)
class Trajectory:
    """The reference: piecewise polynomials over stamps, then a hold.

    Segment ``i`` covers ``[breaks_ns[i], breaks_ns[i+1])`` with
    ``q_d = Σ_k coeffs[i, j, k] τ^k``, ``τ = (stamp - breaks_ns[i]) · 1e-9`` s; from the last
    break on, ``q_d = end`` at rest. Arrays are read-only.

    Attributes
    ----------
    joints : tuple of str
    breaks_ns : ndarray of int64, shape (m + 1,)
    coeffs : ndarray, shape (m, n, 6)
        Power-basis coefficients (rad/s^k).
    end : ndarray, shape (n,)
        Position held after the last break (rad).
    splice_ns : int
        Where this trajectory's own part begins (before it: the trajectory it replaced).
    waypoint_ns : ndarray of int64, shape (K,)
        When the accepted command's points are due.
    waypoints : ndarray, shape (K, n)
        Their positions (rad); NaN for joints the command does not name.
    notes : tuple of str
        What acceptance changed (a first point dropped as reached ...), for the log.
    """

    joints: tuple[str, ...]
    breaks_ns: np.ndarray
    coeffs: np.ndarray
    end: np.ndarray
    splice_ns: int
    waypoint_ns: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    waypoints: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    notes: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        for name in ("breaks_ns", "coeffs", "end", "waypoint_ns", "waypoints"):
            arr = np.ascontiguousarray(getattr(self, name))
            arr.flags.writeable = False
            object.__setattr__(self, name, arr)

    @property
    def n_joints(self) -> int:
        """Number of joints."""
        return len(self.joints)

    @property
    def end_ns(self) -> int:
        """Stamp from which the reference holds :attr:`end` (ns)."""
        return int(self.breaks_ns[-1])


def hold_trajectory(joints: Sequence[str], q: np.ndarray, stamp_ns: int) -> Trajectory:
    """The reference holding ``q`` (rad, shape (n,)) from ``stamp_ns`` on: where a
    controller with ``reference_type: trajectory`` starts (the measured position)."""
    q = np.array(q, dtype=float)
    return Trajectory(tuple(joints), np.array([int(stamp_ns)], dtype=np.int64),
                      np.zeros((0, q.shape[0], 6)), q, int(stamp_ns),
                      waypoints=np.zeros((0, q.shape[0])))


@njit(cache=True)
def _eval_segment(coeffs: np.ndarray, i: int, tau: float, q: np.ndarray, v: np.ndarray,
                  a: np.ndarray) -> None:
    """q, q̇, q̈ of segment ``i``'s quintics (coefficients ``coeffs[i]``, shape (n, 6), in
    powers of the time into the segment) at ``tau`` s into it, written into q, v, a (n,)."""
    for j in range(q.shape[0]):
        c = coeffs[i, j]
        q[j] = c[0] + tau * (c[1] + tau * (c[2] + tau * (c[3] + tau * (c[4] + tau * c[5]))))
        v[j] = c[1] + tau * (2.0 * c[2] + tau * (3.0 * c[3] + tau * (4.0 * c[4]
                                                                     + tau * 5.0 * c[5])))
        a[j] = 2.0 * c[2] + tau * (6.0 * c[3] + tau * (12.0 * c[4] + tau * 20.0 * c[5]))


@njit(cache=True)
def _sample_kernel(breaks: np.ndarray, coeffs: np.ndarray, end: np.ndarray, stamp: int,
                   hint: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    m = coeffs.shape[0]
    n = end.shape[0]
    q = np.empty(n)
    v = np.empty(n)
    a = np.empty(n)
    if m == 0 or stamp >= breaks[m]:
        for j in range(n):
            q[j] = end[j]
            v[j] = 0.0
            a[j] = 0.0
        return q, v, a, m
    if stamp <= breaks[0]:
        i = 0
        tau = 0.0
    else:
        i = hint if 0 <= hint < m else 0
        if stamp < breaks[i] or (i + 8 < m and stamp >= breaks[i + 8]):
            i = int(np.searchsorted(breaks, stamp, side="right")) - 1   # far from the hint
        while stamp >= breaks[i + 1]:
            i += 1
        tau = (stamp - breaks[i]) * 1e-9
    _eval_segment(coeffs, i, tau, q, v, a)
    return q, v, a, i


def sample(traj: Trajectory, stamp_ns: int, hint: int = 0
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """q_d, q̇_d, q̈_d at ``stamp_ns`` (each shape (n,): rad, rad/s, rad/s²) and the new hint.

    ``hint`` is the segment index the last call returned: the search walks forward from it
    (and bisects only after a jump of more than 8 segments, or backwards), so a control loop
    pays O(1) per period whatever the number of points. Before the first break the state at
    the first break is returned, from the last break on the hold.
    """
    return _sample_kernel(traj.breaks_ns, traj.coeffs, traj.end, int(stamp_ns), int(hint))


# --------------------------------------------------------------------------- polynomials


def _quintic(p0: np.ndarray, v0: np.ndarray, a0: np.ndarray, p1: np.ndarray, v1: np.ndarray,
             a1: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Quintic Hermite coefficients, shape (..., 6), of segments of duration ``h`` (s)."""
    h = h[..., None] if np.ndim(h) < np.ndim(p0) else h
    d = p1 - p0
    c = np.empty(np.shape(p0) + (6,))
    c[..., 0] = p0
    c[..., 1] = v0
    c[..., 2] = 0.5 * a0
    c[..., 3] = (20.0 * d - (8.0 * v1 + 12.0 * v0) * h - (3.0 * a0 - a1) * h * h) / (2.0 * h ** 3)
    c[..., 4] = (-30.0 * d + (14.0 * v1 + 16.0 * v0) * h + (3.0 * a0 - 2.0 * a1) * h * h) / (
        2.0 * h ** 4)
    c[..., 5] = (12.0 * d - 6.0 * (v1 + v0) * h + (a1 - a0) * h * h) / (2.0 * h ** 5)
    return c


def _cubic(p0: np.ndarray, v0: np.ndarray, p1: np.ndarray, v1: np.ndarray, h: np.ndarray
           ) -> np.ndarray:
    """Cubic Hermite coefficients, shape (..., 6) (the top two zero), durations ``h`` (s)."""
    d = (p1 - p0) / h
    c = np.zeros(np.shape(p0) + (6,))
    c[..., 0] = p0
    c[..., 1] = v0
    c[..., 2] = (3.0 * d - 2.0 * v0 - v1) / h
    c[..., 3] = (-2.0 * d + v0 + v1) / (h * h)
    return c


_BINOM = np.array([[math.comb(j, k) for j in range(6)] for k in range(6)], dtype=float)
_POW = np.array([[j - k if j >= k else 0 for j in range(6)] for k in range(6)])
_UPPER = np.array([[j >= k for j in range(6)] for k in range(6)])


def _shift(c: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Coefficients of ``p(τ + d)``: ``c`` shape (s, n, 6), ``d`` shape (s,) (s)."""
    if c.shape[0] == 0:
        return c.copy()
    mat = np.where(_UPPER, _BINOM * np.asarray(d, float)[:, None, None] ** _POW, 0.0)
    return np.einsum("skj,snj->snk", mat, c)


def _on_breaks(breaks: np.ndarray, coeffs: np.ndarray, end: np.ndarray, union: np.ndarray
               ) -> np.ndarray:
    """The piecewise polynomial (breaks, coeffs, then the constant ``end``) on the finer
    breaks ``union`` (``union[0] >= breaks[0]``): coefficients, shape (len(union) - 1, n, 6)."""
    if breaks.shape[0] == union.shape[0]:      # the same breaks: nothing to split
        return coeffs
    starts = union[:-1]
    out = np.zeros((starts.shape[0], end.shape[0], 6))
    idx = np.searchsorted(breaks, starts, side="right") - 1
    inside = idx < breaks.shape[0] - 1
    if inside.any():
        seg = idx[inside]
        out[inside] = _shift(coeffs[seg], (starts[inside] - breaks[seg]) * 1e-9)
    out[~inside, :, 0] = end
    return out


def _stop(p: np.ndarray, v: np.ndarray, a: np.ndarray, decel: np.ndarray
          ) -> tuple[float, np.ndarray, np.ndarray]:
    """The smooth stop from (p, v, a): duration (s), coefficients (n, 6), stop position."""
    if not (np.any(v) or np.any(a)):
        return 0.0, np.zeros((p.shape[0], 6)), p.copy()
    t = max(MIN_STOP_S, float(np.max(STOP_PEAK * np.abs(v) / decel)))
    pf = p + v * t / 2.0 + a * t * t / 12.0
    zero = np.zeros_like(p)
    return t, _quintic(p, v, a, pf, zero, zero, np.full(p.shape, t)), pf


def _settle_time(v: np.ndarray, a: np.ndarray, decel: np.ndarray) -> float:
    if not (np.any(v) or np.any(a)):
        return 0.0
    return max(MIN_STOP_S, float(np.max(SETTLE_PEAK * np.abs(v) / decel)))


# --------------------------------------------------------------------------- the checks


@njit(cache=True)
def _check_kernel(breaks: np.ndarray, coeffs: np.ndarray, first: int, lower: np.ndarray,
                  upper: np.ndarray, vmax: np.ndarray, p_slack: np.ndarray,
                  v_slack: np.ndarray, samples: int, limits: bool
                  ) -> tuple[int, int, int, float, float]:
    """First violation among segments ``first..``: (kind, segment, joint, value, τ);
    kind 0 none, 1 non-finite, 2 position, 3 velocity. The slacks apply to segment
    ``first`` only (a start state already beyond a limit may not go further)."""
    m = coeffs.shape[0]
    n = coeffs.shape[1]
    for i in range(first, m):
        h = (breaks[i + 1] - breaks[i]) * 1e-9
        # at least every CHECK_STEP_S (denser than any control period that samples it), at
        # most CHECK_MAX_SAMPLES per segment
        k = min(max(samples, int(h / CHECK_STEP_S)), CHECK_MAX_SAMPLES)
        for j in range(n):
            c = coeffs[i, j]
            ps = p_slack[j] if i == first else 0.0
            vs = v_slack[j] if i == first else 0.0
            for s in range(k + 2):
                tau = h * s / (k + 1)
                q = c[0] + tau * (c[1] + tau * (c[2] + tau * (c[3] + tau * (c[4]
                                                                            + tau * c[5]))))
                v = c[1] + tau * (2.0 * c[2] + tau * (3.0 * c[3] + tau * (4.0 * c[4]
                                                                          + tau * 5.0 * c[5])))
                a = 2.0 * c[2] + tau * (6.0 * c[3] + tau * (12.0 * c[4] + tau * 20.0 * c[5]))
                if not (np.isfinite(q) and np.isfinite(v) and np.isfinite(a)):
                    return 1, i, j, q, tau
                if limits:
                    if q < lower[j] - ps - 1e-12 or q > upper[j] + ps + 1e-12:
                        return 2, i, j, q, tau
                    if abs(v) > vmax[j] + vs + 1e-12:
                        return 3, i, j, v, tau
    return 0, -1, -1, 0.0, 0.0


def _fmt(x: float) -> str:
    return f"{x:.6g}"


# --------------------------------------------------------------------------- acceptance


class _Points(NamedTuple):
    """A command's points as dense arrays (after the size checks)."""

    t_ns: np.ndarray        # (m,) time_from_start
    p: np.ndarray           # (m, k)
    v: np.ndarray           # (m, k), zeros where not given
    a: np.ndarray
    has_v: np.ndarray       # (m,) bool
    has_a: np.ndarray


def _check_names(cmd: TrajectoryCommand, cfg: TrajectoryConfig) -> np.ndarray:
    """Indices of the command's joints in the controller's order."""
    known = {name: i for i, name in enumerate(cfg.joints)}
    seen: dict[str, int] = {}
    idx = []
    for i, name in enumerate(cmd.joint_names):
        if name in seen:
            raise FtcTrajectoryError(f"joint_names[{i}]", f"joint {name!r} is named twice "
                                                          f"(also joint_names[{seen[name]}])")
        seen[name] = i
        if name not in known:
            raise FtcTrajectoryError(f"joint_names[{i}]", f"unknown joint {name!r} (the "
                                                          f"controller's joints: "
                                                          f"{', '.join(cfg.joints)})")
        idx.append(known[name])
    if cmd.points and not cmd.joint_names:
        raise FtcTrajectoryError("joint_names", f"empty, with {len(cmd.points)} points")
    if cmd.points and not cfg.allow_partial_joints_goal and len(idx) != len(cfg.joints):
        missing = [j for j in cfg.joints if j not in seen]
        raise FtcTrajectoryError("joint_names", f"joints {', '.join(missing)} are missing and "
                                                f"allow_partial_joints_goal is false (expected "
                                                f"all of {', '.join(cfg.joints)})")
    return np.array(idx, dtype=np.int64)


def _dense(cmd: TrajectoryCommand) -> _Points:
    k = len(cmd.joint_names)
    m = len(cmd.points)
    pts = cmd.points
    fields = ("positions", "velocities", "accelerations", "effort")
    arrays = {f: [getattr(pt, f) for pt in pts] for f in fields}
    sizes = {f: np.fromiter(map(len, arrays[f]), dtype=np.int64, count=m) for f in fields}
    bad_rows = np.flatnonzero(sizes["positions"] != k)
    if bad_rows.size:
        i = int(bad_rows[0])
        raise FtcTrajectoryError(f"points[{i}].positions",
                                 f"expected {k} values (one per joint_names), got "
                                 f"{sizes['positions'][i]}")
    for name in fields[1:]:
        bad = np.flatnonzero((sizes[name] != 0) & (sizes[name] != k))
        if bad.size:
            i = int(bad[0])
            raise FtcTrajectoryError(f"points[{i}].{name}",
                                     f"expected {k} values (one per joint_names) or none, got "
                                     f"{sizes[name][i]}")
    has_v = sizes["velocities"] > 0
    has_a = sizes["accelerations"] > 0
    bad = np.flatnonzero(has_a & ~has_v)
    if bad.size:
        raise FtcTrajectoryError(f"points[{int(bad[0])}].accelerations",
                                 "given without velocities (give velocities too, or neither)")
    t = np.fromiter((pt.time_from_start_ns for pt in pts), dtype=np.int64, count=m)
    bad = np.flatnonzero(t < 0)
    if bad.size:
        i = int(bad[0])
        raise FtcTrajectoryError(f"points[{i}].time_from_start",
                                 f"expected a time >= 0, got {t[i] * 1e-9:.9g} s")
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        raise FtcTrajectoryError(f"points[{i}].time_from_start",
                                 f"{t[i] * 1e-9:.9g} s is not after points[{i - 1}]'s "
                                 f"{t[i - 1] * 1e-9:.9g} s (times must increase strictly)")
    p = np.array(arrays["positions"], dtype=float).reshape(m, k)
    v = np.zeros((m, k))
    a = np.zeros((m, k))
    if has_v.any():
        v[has_v] = np.array([arrays["velocities"][i] for i in np.flatnonzero(has_v)], float)
    if has_a.any():
        a[has_a] = np.array([arrays["accelerations"][i] for i in np.flatnonzero(has_a)], float)
    checks = [("positions", p), ("velocities", v), ("accelerations", a)]
    has_e = sizes["effort"] > 0
    if has_e.any():
        e = np.zeros((m, k))
        e[has_e] = np.array([arrays["effort"][i] for i in np.flatnonzero(has_e)], float)
        checks.append(("effort", e))
    for name, arr in checks:
        where = np.argwhere(~np.isfinite(arr))
        if where.size:
            i, j = (int(x) for x in where[0])
            raise FtcTrajectoryError(f"points[{i}].{name}[{j}]",
                                     f"joint {cmd.joint_names[j]}: expected a finite number, "
                                     f"got {arr[i, j]!r}")
    return _Points(t, p, v, a, has_v, has_a)


def _shape_preserving(ts: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Knot velocities and accelerations of the inner knots of a positions-only run that keep
    each segment monotone (between its two waypoints).

    Velocities: Fritsch and Butland's weighted harmonic mean of the neighbouring slopes (the
    PCHIP rule; 0 where the slope changes sign: at a turning point the reference stops),
    limited to twice the smaller of the two slopes; accelerations 0. A quintic Hermite
    segment with zero end accelerations and end slopes in [0, 2Δ] (Δ its mean slope) is
    monotone (checked on a grid of the slope pairs in the tests), so the interpolation never
    leaves the range of its two waypoints, and with them the joint limits.
    """
    h = np.diff(ts)[:, None]
    d = np.diff(p, axis=0) / h
    dl, dr = d[:-1], d[1:]
    hl, hr = h[:-1], h[1:]
    w1 = 2.0 * hr + hl
    w2 = hr + 2.0 * hl
    same = dl * dr > 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        v = np.where(same, (w1 + w2) / (w1 / dl + w2 / dr), 0.0)
    cap = 2.0 * np.minimum(np.abs(dl), np.abs(dr))
    v = np.clip(v, -cap, cap)
    return v, np.zeros_like(v)


def _knot_segments(ts: np.ndarray, p: np.ndarray, v: np.ndarray, a: np.ndarray,
                   has_v: np.ndarray, has_a: np.ndarray, shape_preserving: bool = False
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Segment coefficients (K-1, k, 6) through knots at ``ts`` (s) (module docstring), and
    the velocity and acceleration at the last knot.

    ``has_v[0]``, ``has_v[-1]`` must be true (the splice state; the end, at rest when the
    last point has positions only). ``v``, ``a`` are filled where missing (copies). With
    ``shape_preserving`` the positions-only runs take :func:`_shape_preserving` knot states
    instead of the cubic spline's.
    """
    from scipy.interpolate import CubicSpline

    n_knots = ts.shape[0]
    v = v.copy()
    a = a.copy()
    h = np.diff(ts)
    cubic = has_v[:-1] & has_v[1:] & ~has_a[:-1] & ~has_a[1:]
    known_a = has_a.copy()
    # 1. runs of positions-only knots: the clamped cubic spline
    spline_a: dict[int, list[np.ndarray]] = {}
    i = 1
    while i < n_knots - 1:
        if has_v[i]:
            i += 1
            continue
        b = i - 1
        e = i
        while not has_v[e]:
            e += 1
        if shape_preserving:
            v[b + 1:e], a[b + 1:e] = _shape_preserving(ts[b:e + 1], p[b:e + 1])
            ends = (np.zeros(p.shape[1]), np.zeros(p.shape[1]))
        else:
            cs = CubicSpline(ts[b:e + 1], p[b:e + 1], bc_type=((1, v[b]), (1, v[e])))
            inner = ts[b + 1:e]
            v[b + 1:e] = cs(inner, 1)
            a[b + 1:e] = cs(inner, 2)
            ends = (cs(ts[b], 2), cs(ts[e], 2))
        known_a[b + 1:e] = True
        spline_a.setdefault(b, []).append(ends[0])
        spline_a.setdefault(e, []).append(ends[1])
        i = e + 1
    # 2. the cubic Hermite end accelerations of every segment (the knot velocities are all
    #    known now): the cubic segments' own, and the one-sided values for step 3
    hs = h[:, None]
    d = (p[1:] - p[:-1]) / hs
    acc0 = (6.0 * d - 4.0 * v[:-1] - 2.0 * v[1:]) / hs
    acc1 = (-6.0 * d + 2.0 * v[:-1] + 4.0 * v[1:]) / hs
    # 3. knots with a velocity and no acceleration: from a cubic neighbour, else the spline,
    #    else the mean of the one-sided cubic Hermite values
    pending = has_v & ~known_a
    if pending.any():
        left = np.zeros(n_knots, dtype=bool)
        right = np.zeros(n_knots, dtype=bool)
        left[1:] = True
        right[:-1] = True
        lc = np.zeros(n_knots, dtype=bool)
        rc = np.zeros(n_knots, dtype=bool)
        lc[1:] = cubic
        rc[:-1] = cubic
        use_l = np.where((lc | rc)[:, None], lc[:, None], left[:, None])
        use_r = np.where((lc | rc)[:, None], rc[:, None], right[:, None])
        total = np.zeros_like(a)
        count = np.zeros((n_knots, 1))
        total[1:] += np.where(use_l[1:], acc1, 0.0)
        total[:-1] += np.where(use_r[:-1], acc0, 0.0)
        count[1:] += use_l[1:]
        count[:-1] += use_r[:-1]
        mean = total / np.maximum(count, 1.0)
        for k_, values in spline_a.items():
            if pending[k_] and not (lc[k_] or rc[k_]):
                mean[k_] = np.mean(values, axis=0)
        a[pending] = mean[pending]
    # 4. the segments: cubic Hermite where both ends have a velocity and neither an
    #    acceleration, quintic Hermite of the knot states elsewhere
    coeffs = _quintic(p[:-1], v[:-1], a[:-1], p[1:], v[1:], a[1:], hs)
    if cubic.any():
        coeffs[cubic] = _cubic(p[:-1][cubic], v[:-1][cubic], p[1:][cubic], v[1:][cubic],
                               hs[cubic])
    a_end = acc1[-1] if cubic[-1] else a[-1]
    return coeffs, v[-1], a_end


def _commanded(kt: np.ndarray, kp: np.ndarray, kv: np.ndarray, ka: np.ndarray,
               hv: np.ndarray, ha: np.ndarray, decel: np.ndarray, shape_preserving: bool
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The commanded joints' piece: breaks (the knots, then the end of the settling segment
    if the last knot moves), coefficients and the held end position."""
    k = kp.shape[1]
    ts = (kt - kt[0]) * 1e-9
    if kt.size > 1:
        try:
            seg, v_end, a_end = _knot_segments(ts, kp, kv, ka, hv, ha, shape_preserving)
        except (ValueError, np.linalg.LinAlgError) as exc:   # values too large to spline
            raise FtcTrajectoryError("points", f"the interpolation cannot be computed "
                                               f"({exc})") from None
    else:
        seg, v_end, a_end = np.zeros((0, k, 6)), kv[-1], ka[-1]
    cb = kt.astype(np.int64)
    ce = kp[-1].copy()
    t_set = _settle_time(v_end, a_end, decel)
    if not t_set < MAX_STOP_S:
        raise FtcTrajectoryError(f"points[{kt.size - 2 if kt.size > 1 else 0}]",
                                 f"the last point's velocity {_fmt(float(np.max(np.abs(v_end))))}"
                                 f" rad/s would take {t_set:.3g} s to settle (expected less "
                                 f"than {MAX_STOP_S:g} s)")
    if t_set > 0.0:
        zero = np.zeros(k)
        settle = _quintic(ce, v_end, a_end, ce, zero, zero, np.full(k, t_set))
        seg = np.concatenate([seg, settle[None]])
        cb = np.concatenate([cb, [cb[-1] + int(round(t_set * NS))]])
    return cb, seg, ce


def _state_at(traj: Trajectory, stamp: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    q, v, a, _ = sample(traj, stamp, 0)
    return q, v, a


def _prefix(current: Trajectory, now: int, splice: int
            ) -> tuple[np.ndarray, np.ndarray]:
    """The current trajectory's segments over [now, splice): breaks (ending at splice) and
    coefficients; the hold after its end becomes a constant segment."""
    br = current.breaks_ns
    m = current.coeffs.shape[0]
    i0 = max(0, min(int(np.searchsorted(br, now, side="right")) - 1, m))
    keep_b = [br[i0:m + 1]] if i0 < m else [br[m:m + 1]]
    keep_c = [current.coeffs[i0:m]]
    if splice > br[m]:
        hold = np.zeros((1, current.n_joints, 6))
        hold[0, :, 0] = current.end
        keep_b.append(np.array([splice], dtype=np.int64))
        keep_c.append(hold)
    b = np.concatenate(keep_b)
    c = np.concatenate(keep_c)
    # cut at the splice instant
    j = int(np.searchsorted(b, splice, side="left"))
    if j == 0:
        return np.array([splice], dtype=np.int64), np.zeros((0, current.n_joints, 6))
    b = np.concatenate([b[:j], [splice]])
    return b.astype(np.int64), c[:j]


def _check_points(command: TrajectoryCommand, pts: _Points, idx: np.ndarray, start: int,
                  now: int, config: TrajectoryConfig) -> None:
    """Refuse a command whose first point is in the past, or (``check_limits``) a point
    outside the joint limits."""
    if pts.t_ns.size and start + int(pts.t_ns[0]) < now:
        raise FtcTrajectoryError(
            "header.stamp", f"the trajectory starts at {start * 1e-9:.9g} s, "
                            f"{(now - start) * 1e-9:.6g} s before now ({now * 1e-9:.9g} s), "
                            f"beyond its first point (time_from_start "
                            f"{pts.t_ns[0] * 1e-9:.9g} s): its first point is in the past")
    if config.check_limits and pts.p.size:
        lo, hi = config.lower[idx], config.upper[idx]
        bad = np.argwhere((pts.p < lo - 1e-12) | (pts.p > hi + 1e-12))
        if bad.size:
            i, j = (int(x) for x in bad[0])
            raise FtcTrajectoryError(
                f"points[{i}].positions[{j}]",
                f"joint {command.joint_names[j]}: {_fmt(pts.p[i, j])} rad is outside the "
                f"joint limits [{_fmt(lo[j])}, {_fmt(hi[j])}] rad")


def _knots(pts: _Points, idx: np.ndarray, t_abs: np.ndarray, splice: int, direct: bool,
           p_s: np.ndarray, v_s: np.ndarray, a_s: np.ndarray
           ) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                    np.ndarray] | None]:
    """The points kept (a point due at the splice instant is dropped unless ``direct``) and
    the knots of the commanded part: the splice state (unless ``direct``), then those points,
    as (t, p, v, a, has_v, has_a); None without points."""
    keep = np.arange(t_abs.size)
    if t_abs.size and t_abs[0] == splice and not direct:
        keep = keep[1:]
    if not keep.size:
        return keep, None
    if direct:
        kt = t_abs[keep]
        kp, kv, ka = pts.p[keep], pts.v[keep], pts.a[keep]
        hv, ha = pts.has_v[keep].copy(), pts.has_a[keep].copy()
        if not hv[0]:          # begins at rest at its first point
            hv[0] = ha[0] = True
    else:
        kt = np.concatenate([[splice], t_abs[keep]])
        kp = np.vstack([p_s[idx], pts.p[keep]])
        kv = np.vstack([v_s[idx], pts.v[keep]])
        ka = np.vstack([a_s[idx], pts.a[keep]])
        hv = np.concatenate([[True], pts.has_v[keep]])
        ha = np.concatenate([[True], pts.has_a[keep]])
    if not hv[-1]:             # a positions-only last point is reached at rest
        hv[-1] = ha[-1] = True
    return keep, (kt, kp, kv, ka, hv, ha)


def accept(current: Trajectory, command: TrajectoryCommand, now_ns: int,
           config: TrajectoryConfig, *, started: bool = True,
           keep_from_ns: int | None = None) -> Trajectory:
    """Splice ``command`` into ``current`` at ``now_ns``: the new reference.

    Parameters
    ----------
    current : Trajectory
        The reference being followed.
    command : TrajectoryCommand
    now_ns : int
        The controller's now: the stamp of the sample it answers next (ns).
    config : TrajectoryConfig
    started : bool
        Whether a reference sample has been published (False before the first one: a first
        point due now then defines where the reference begins).
    keep_from_ns : int, optional
        The earliest stamp the result may still be sampled at (default ``now_ns``): the
        current trajectory is kept from there to the splice. A caller that accepts ahead of
        time (now = a predicted stamp, the realtime worker) passes the last answered stamp.

    Returns
    -------
    Trajectory
        Equal to ``current`` before the splice instant ``max(start, now)``.

    Raises
    ------
    FtcTrajectoryError
        Naming the field and the point; ``current`` stays what it was.
    """
    now = int(now_ns)
    if command.stamp_ns < 0:
        raise FtcTrajectoryError("header.stamp", f"expected a time >= 0 (0: start now), got "
                                                 f"{command.stamp_ns * 1e-9:.9g} s")
    idx = _check_names(command, config)
    pts = _dense(command)
    start = int(command.stamp_ns) if command.stamp_ns else now
    splice = max(start, now)
    n = config.n_joints
    notes: list[str] = []
    _check_points(command, pts, idx, start, now, config)
    p_s, v_s, a_s = _state_at(current, splice)
    # the command's own knots: the splice state, then its points
    t_abs = start + pts.t_ns
    direct = False
    if t_abs.size and t_abs[0] == splice:
        if not started and splice == now:
            direct = True      # nothing published yet: the first point is where it begins
        else:
            notes.append("points[0] is due at the splice instant: dropped as reached (the "
                         "reference starts from where it is)")
            if t_abs.size == 1:
                raise FtcTrajectoryError("points[0].time_from_start",
                                         "the only point is due now: nothing to follow after "
                                         "it (give it a time_from_start after the start)")
    keep, knots = _knots(pts, idx, t_abs, splice, direct, p_s, v_s, a_s)
    k = idx.size
    missing = np.setdiff1d(np.arange(n), idx)
    # the joints the command leaves out (all of them for an empty command): stop and hold
    t_stop, c_stop, p_stop = _stop(p_s[missing], v_s[missing], a_s[missing],
                                   config.stop_deceleration[missing])
    if not t_stop < MAX_STOP_S:
        raise FtcTrajectoryError("joint_names", f"stopping the joints the command leaves out "
                                                f"would take {t_stop:.3g} s")
    mb = np.array([splice] if t_stop == 0.0 else [splice, splice + int(round(t_stop * NS))],
                  dtype=np.int64)
    mc = c_stop[None] if t_stop > 0.0 else np.zeros((0, missing.size, 6))
    if direct:
        pre_b, pre_c = np.array([t_abs[0]], dtype=np.int64), np.zeros((0, n, 6))
    else:
        kept_from = now if keep_from_ns is None else min(now, int(keep_from_ns))
        pre_b, pre_c = _prefix(current, kept_from, splice)
    first_new = pre_c.shape[0]
    lo, hi, vm = config.lower, config.upper, config.velocity
    p_slack = np.maximum(0.0, np.maximum(lo - p_s, p_s - hi)) if not direct else np.zeros(n)
    v_slack = np.maximum(0.0, np.abs(v_s) - vm) if not direct else np.zeros(n)
    # positions-only runs: the C² cubic spline; if that leaves the position limits, the
    # shape-preserving knot states (which stay between the waypoints), else refused
    may_retry = knots is not None and not knots[4].all()
    for shape_preserving in (False, True):
        if knots is not None:
            with np.errstate(all="ignore"):    # overflow is caught by the finite checks
                cb, seg, ce = _commanded(*knots, config.stop_deceleration[idx],
                                         shape_preserving)
        else:
            cb, seg, ce = np.array([splice], dtype=np.int64), np.zeros((0, k, 6)), p_s[idx]
        # both on common breaks, over the joints in the controller's order
        union = np.union1d(cb, mb)
        new = np.zeros((union.size - 1, n, 6))
        end = np.empty(n)
        if k:
            new[:, idx] = _on_breaks(cb, seg, ce, union)
            end[idx] = ce
        if missing.size:
            new[:, missing] = _on_breaks(mb, mc, p_stop, union)
            end[missing] = p_stop
        breaks = np.concatenate([pre_b[:-1], union]).astype(np.int64)
        coeffs = np.concatenate([pre_c, new])
        # sampled checks of the new part: finite, inside the limits
        kind, s, j, value, tau = _check_kernel(breaks, coeffs, first_new, lo, hi, vm, p_slack,
                                               v_slack, CHECK_SAMPLES,
                                               bool(config.check_limits))
        if kind == 0:
            if shape_preserving:
                notes.append("the C² spline through the positions-only points leaves the "
                             "joint limits: shape-preserving knot velocities (0 where the "
                             "motion turns) and accelerations (0 at the points) used instead")
            break
        if kind == 2 and may_retry and not shape_preserving:
            first_error = (kind, s, j, value, tau, breaks)
            continue
        if not shape_preserving:
            _refuse_sampled(kind, s, j, value, tau, breaks, first_new, command, idx, t_abs,
                            splice, config, keep, direct)
        try:                     # name what the spline did, and what the alternative would
            _refuse_sampled(kind, s, j, value, tau, breaks, first_new, command, idx, t_abs,
                            splice, config, keep, direct)
        except FtcTrajectoryError as alternative:
            try:
                _refuse_sampled(*first_error[:5], first_error[5], first_new, command, idx,
                                t_abs, splice, config, keep, direct)
            except FtcTrajectoryError as exc:
                raise FtcTrajectoryError(exc.field, f"{str(exc)[len(exc.field) + 2:]} (a "
                                                    f"shape-preserving interpolation would "
                                                    f"not do either: {alternative})") from None
    if not np.all(np.isfinite(end)) or not np.all(np.isfinite(coeffs)):
        raise FtcTrajectoryError("points", "the interpolation is not finite (values too "
                                           "large)")
    wp = np.full((keep.size, n), np.nan)
    if keep.size:
        wp[:, idx] = pts.p[keep]
    return Trajectory(config.joints, breaks, coeffs, end, splice,
                      waypoint_ns=t_abs[keep].astype(np.int64), waypoints=wp,
                      notes=tuple(notes))


def _refuse_sampled(kind: int, s: int, j: int, value: float, tau: float, breaks: np.ndarray,
                    first_new: int, command: TrajectoryCommand, idx: np.ndarray,
                    t_abs: np.ndarray, splice: int, config: TrajectoryConfig,
                    keep: np.ndarray, direct: bool) -> None:
    """Raise the refusal of a sampled check, naming the point the segment leads to."""
    at = int(breaks[s]) + int(round(tau * NS))
    joint = config.joints[j]
    # which point does the segment lead to?
    seg_end = int(breaks[s + 1])
    due = t_abs[keep] if keep.size else t_abs[:0]
    later = np.flatnonzero(due >= seg_end)
    if joint not in command.joint_names:
        where = (f"joint_names (joint {joint} is not in the command: it stops from its "
                 f"current motion)")
    elif later.size:
        i = int(keep[later[0]])
        where = f"points[{i}]"
    else:
        where = f"points[{len(command.points) - 1}]"
    when = f"at {at * 1e-9:.6g} s ({(at - splice) * 1e-9:.6g} s after the start)"
    if joint in command.joint_names and not later.size:
        when += ", settling after the last point"
    if kind == 1:
        raise FtcTrajectoryError(where, f"the interpolation is not finite for joint {joint} "
                                        f"{when}")
    if kind == 2:
        raise FtcTrajectoryError(where, f"the interpolation reaches {_fmt(value)} rad on joint "
                                        f"{joint} {when}, outside the joint limits "
                                        f"[{_fmt(config.lower[j])}, {_fmt(config.upper[j])}] rad")
    raise FtcTrajectoryError(where, f"the interpolation reaches {_fmt(value)} rad/s on joint "
                                    f"{joint} {when}, above the velocity limit "
                                    f"{_fmt(config.velocity[j])} rad/s")


# --------------------------------------------------------------------------- the follower


@dataclass(frozen=True, eq=False)
class FollowerState:
    """What a trajectory follower carries from one control period to the next.

    Attributes
    ----------
    trajectory : Trajectory or None
        None before the first sample (the hold is made from the first measurement).
    hint : int
        Segment of the last sample (:func:`sample`).
    started : bool
        A reference sample has been taken.
    """

    trajectory: Trajectory | None = None
    hint: int = 0
    started: bool = False


class Outcome(NamedTuple):
    """What became of one command: accepted (``error`` None, ``trajectory`` the new
    reference) or refused."""

    command: TrajectoryCommand
    error: FtcTrajectoryError | None
    trajectory: Trajectory | None


class FollowStep(NamedTuple):
    """One control period of :func:`follow`."""

    state: FollowerState
    qd: np.ndarray
    vd: np.ndarray
    ad: np.ndarray
    outcomes: tuple[Outcome, ...]


def follow(state: FollowerState, stamp_ns: int, q_measured: np.ndarray,
           commands: Sequence[TrajectoryCommand], config: TrajectoryConfig) -> FollowStep:
    """One control period: the reference at ``stamp_ns`` after the commands that arrived.

    At the first sample the reference becomes the hold of ``q_measured`` (rad, shape (n,)).
    Then each command that arrived since the last sample is accepted with now = ``stamp_ns``,
    in order (a refused one changes nothing), and the reference is sampled. ``ftc sim`` and
    the node both run exactly this, so they agree bit for bit.
    """
    traj = state.trajectory
    if traj is None:
        traj = hold_trajectory(config.joints, q_measured, stamp_ns)
    hint = state.hint
    outcomes = []
    for cmd in commands:
        try:
            traj = accept(traj, cmd, stamp_ns, config, started=state.started)
        except FtcTrajectoryError as exc:
            outcomes.append(Outcome(cmd, exc, None))
            continue
        hint = 0
        outcomes.append(Outcome(cmd, None, traj))
    q, v, a, hint = sample(traj, stamp_ns, hint)
    return FollowStep(FollowerState(traj, hint, True), q, v, a, tuple(outcomes))
