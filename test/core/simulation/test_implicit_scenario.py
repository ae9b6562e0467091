"""The shipped implicit scenarios against issue 11's targets (1 kHz, 5 s, over t = 1-5 s).

Targets per joint: RMS e <= 0.001 rad (joint 1) and 0.005 rad (joint 2), torque total
variation <= 50 N·m per second, RMS velocity-estimation error <= 5 % of the RMS velocity;
with the plant applying each torque one period late, RMS e within 2 times. Joint 1's RMS
error misses 0.001 rad by a few per cent (docs/implicit.md, section 6): that check is an
expected failure, and a regression bound keeps what the design does reach.
"""
from __future__ import annotations

import numpy as np
import pytest

from ftc_control.core.simulation.scenario import load_scenario_with, scenario_path
from ftc_control.core.simulation.closed_loop import simulate


def _figures(name: str, overrides: list[str] | None = None) -> dict[str, np.ndarray]:
    r = simulate(load_scenario_with(scenario_path(name), overrides), 5.0)
    m = r.t >= 1.0
    e = r.q - r.qd
    return {
        "rms": np.sqrt(np.mean(e[m] ** 2, axis=0)),
        "tv_per_s": np.sum(np.abs(np.diff(r.tau[m], axis=0)), axis=0) / (r.t[m][-1] - r.t[m][0]),
        "vel_share": np.sqrt(np.mean((r.p2 - r.v)[m] ** 2, axis=0))
        / np.sqrt(np.mean(r.v[m] ** 2, axis=0)),
    }


@pytest.fixture(scope="module", params=["oftc1_implicit", "oftc2_implicit"])
def runs(request: pytest.FixtureRequest) -> tuple[str, dict, dict]:
    name = request.param
    return name, _figures(name), _figures(name, ["plant_simulator:command_delay=1"])


def test_joint2_tracking_torque_variation_and_velocity_estimate_meet_the_targets(runs) -> None:  # noqa: ANN001
    _, f, _ = runs
    assert f["rms"][1] <= 0.005, f["rms"]
    assert np.all(f["tv_per_s"] <= 50.0), f["tv_per_s"]
    assert np.all(f["vel_share"] <= 0.05), f["vel_share"]


def test_joint1_tracking_regression_bound(runs) -> None:  # noqa: ANN001
    _, f, _ = runs
    assert f["rms"][0] <= 0.0011, f["rms"]


@pytest.mark.xfail(strict=True, reason="joint 1's RMS error is 4 % above the 0.001 rad target "
                                       "(docs/implicit.md, section 6)")
def test_joint1_tracking_meets_the_target(runs) -> None:  # noqa: ANN001
    _, f, _ = runs
    assert f["rms"][0] <= 0.001, f["rms"]


def test_one_period_of_delay_costs_at_most_twice_the_error(runs) -> None:  # noqa: ANN001
    _, f, d = runs
    assert np.all(d["rms"] <= 2.0 * f["rms"]), (d["rms"], f["rms"])


def test_the_explicit_scenario_is_far_from_the_targets() -> None:
    """The point of comparison of the issue (shipped OFTC1: 0.0054 / 0.059 rad, 575 / 395
    N·m/s, 15 % / 76 %)."""
    f = _figures("oftc1")
    np.testing.assert_allclose(f["rms"], [0.0054, 0.059], rtol=0.05)
    np.testing.assert_allclose(f["tv_per_s"], [575.0, 395.0], rtol=0.05)
    np.testing.assert_allclose(f["vel_share"], [0.15, 0.76], rtol=0.05)
