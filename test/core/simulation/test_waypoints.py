"""Random waypoints and excitations (core/simulation/waypoints.py): inside the limits, timed
for the velocity limits, away from what the collision check refuses; the excitation starts
and ends at rest at the initial position."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from ftc_control.core.simulation.waypoints import excitation, random_waypoints

MODEL = SimpleNamespace(joints=("a", "b", "c"), lower=np.array([-2.0, -1.0, 0.0]),
                        upper=np.array([2.0, 1.0, 3.0]), velocity_limit=np.array([2.0, 1.0, 3.0]))
Q0 = np.array([0.0, 0.0, 1.0])


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_waypoints_inside_the_limits_and_timed_for_the_speed(seed: int) -> None:
    cmd = random_waypoints(seed, MODEL, Q0)
    span = MODEL.upper - MODEL.lower
    prev, t_prev = Q0, 0
    for p in cmd.points:
        assert np.all(p.positions >= MODEL.lower + 0.05 * span - 1e-12)
        assert np.all(p.positions <= MODEL.upper - 0.05 * span + 1e-12)
        assert p.time_from_start_ns % 1_000_000 == 0
        dt = (p.time_from_start_ns - t_prev) * 1e-9
        # twice the mean speed of a segment within 60 % of the limit (the 1 ms rounding aside)
        assert np.all(2 * np.abs(p.positions - prev) / dt <= 0.6 * MODEL.velocity_limit + 1e-2)
        prev, t_prev = p.positions, p.time_from_start_ns
    assert (len(cmd.points[1].velocities) > 0) == (seed % 2 == 1)


def test_the_collision_check_is_kept() -> None:
    """A check that refuses joint a above 0.5 rad: no segment of the result goes there, and
    the draw is not the unchecked one."""
    def collides(q: np.ndarray) -> bool:
        return bool(q[0] > 0.5)

    free = random_waypoints(4, MODEL, Q0)
    kept = random_waypoints(4, MODEL, Q0, collides=collides)
    prev = Q0
    for p in kept.points:
        for s in np.linspace(0, 1, 40):
            assert not collides(prev + s * (p.positions - prev))
        prev = p.positions
    assert any(p.positions[0] > 0.5 for p in free.points)
    with pytest.raises(RuntimeError, match="collision-free"):
        random_waypoints(4, MODEL, Q0, collides=lambda q: True)


def test_excitation_from_rest_to_rest_inside_the_limits() -> None:
    cmd = excitation(MODEL, Q0, duration=10.0, base_hz=0.1)
    q = np.array([p.positions for p in cmd.points])
    v = np.array([p.velocities for p in cmd.points])
    assert np.all(q >= MODEL.lower) and np.all(q <= MODEL.upper)
    assert np.all(np.abs(v) <= 0.5 * MODEL.velocity_limit + 1e-9)
    np.testing.assert_allclose(q[-1], Q0, atol=1e-9)        # one whole fundamental period
    np.testing.assert_allclose(v[-1], 0.0, atol=1e-9)
    # every joint moves (it excites), and its finite differences match the velocities given
    assert np.all(np.ptp(q, axis=0) > 0.1)
    dq = np.gradient(q, 0.05, axis=0)
    assert np.max(np.abs(dq[2:-2] - v[2:-2])) < 0.02 * np.max(np.abs(v))
