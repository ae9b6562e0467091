"""Monte Carlo draws and runs: ranges as data, reproducible draws, paired versions."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from ftc_control.cli.main import main
from ftc_control.core.tuning import montecarlo as mc
from ftc_control.core.simulation.scenario import load_scenario, scenario_path
from ftc_control.errors import FtcParameterError


@pytest.fixture(scope="module")
def sc1():  # noqa: ANN201
    return load_scenario(scenario_path("oftc1_implicit"))


def test_draws_stay_in_their_ranges_and_do_not_depend_on_order(sc1) -> None:  # noqa: ANN001
    base = sc1.params["plant_simulator"]
    draws = [mc.draw_plant(sc1, mc.DEFAULT_RANGES, 7, k) for k in range(40)]
    again = mc.draw_plant(sc1, mc.DEFAULT_RANGES, 7, 23)
    assert again[0] == draws[23][0] and again[1] == draws[23][1]
    assert mc.draw_plant(sc1, mc.DEFAULT_RANGES, 8, 23)[1] != draws[23][1]
    for params, drawn, _ in draws:
        for r in mc.DEFAULT_RANGES:
            new = np.asarray(params[r.name], float)
            if r.mode == "scale":
                ratio = new / np.asarray(base[r.name], float)
                assert np.all((ratio >= r.low - 1e-12) & (ratio <= r.high + 1e-12))
            else:   # around q_d(0) = 0
                assert np.all((new >= r.low) & (new <= r.high))
            np.testing.assert_allclose(drawn[r.name], new)
        p = np.asarray(params["model.inertia"])
        assert p[0] * p[1] > p[2] ** 2 + p[3] ** 2        # M(q) > 0 for every q


def test_infeasible_ranges_are_reported(sc1) -> None:  # noqa: ANN001
    ranges = (mc.ParamRange("model.inertia", "scale", -1.0, -0.5),)
    with pytest.raises(FtcParameterError, match="draws in a row"):
        mc.draw_plant(sc1, ranges, 0, 0)


@pytest.mark.parametrize("item, match", [
    (dict(name="no_such", mode="scale", low=0, high=1), "not a numeric parameter"),
    (dict(name="joints", mode="scale", low=0, high=1), "not a numeric parameter"),
    (dict(name="model.inertia", mode="double", low=0, high=1), "mode"),
    (dict(name="model.inertia", mode="scale", low=2, high=1), "low <= high"),
    (dict(name="model.inertia", mode="around_reference", low=0, high=1), "initial_position"),
    (dict(name="model.inertia", mode="scale", low="a", high=1), "numbers"),
    (dict(name="model.inertia", mode="scale", low=0), "name, mode, low, high"),
])
def test_bad_ranges_are_named(item: dict, match: str) -> None:
    with pytest.raises(FtcParameterError, match=match) as exc:
        mc.ranges_from_data([item])
    assert exc.value.name == "ranges"


def test_ranges_from_yaml_data() -> None:
    got = mc.ranges_from_data({"ranges": [{"name": "disturbance.amplitude", "mode": "scale",
                                           "low": 0, "high": 2}]})
    assert got == (mc.ParamRange("disturbance.amplitude", "scale", 0.0, 2.0),)


def test_a_diverging_run_is_reported_not_raised(sc1) -> None:  # noqa: ANN001
    plant = dict(sc1.params["plant_simulator"])
    plant["disturbance.amplitude"] = [400.0, 400.0]
    res = mc.run_one(mc.with_plant(sc1, mc.draw_plant(
        mc.with_plant(sc1, plant), (), 0, 0)[0]), 1.5)
    assert not res["settled"]
    ok = mc.run_one(sc1, 1.5)
    assert ok["settled"] and not ok["diverged"]
    assert max(ok["rms_error_rad"]) < 0.01


def test_summary_counts_and_orders() -> None:
    runs = [{"run": k, "drawn": {}, "settled": k % 2 == 0, "diverged": k == 3,
             "rms_error_rad": [0.001 * (k + 1), 0.0], "max_error_rad": [0.0, 0.0],
             "torque_variation_nm_s": [10.0 * k, 1.0], "rms_velocity_error_rad_s": [0.1, 0.1]}
            for k in range(5)]
    s = mc.summarize(runs, ["a", "b"], worst=2)
    assert s["settled"] == 3 and s["share_settled"] == 0.6 and s["diverged"] == 1
    assert [w["run"] for w in s["worst"]] == [3, 4]
    assert s["joints"]["a"]["torque_variation_nm_s"]["median"] == 20.0


@pytest.mark.slow
def test_cli_pairs_the_versions_on_the_same_plants(tmp_path: Path,
                                                    capsys: pytest.CaptureFixture) -> None:
    """A few plants: files written, runs.csv and metrics.json agree, the versions ran on the
    same plants, and the implicit version tracks better than the shipped explicit OFTC1 on
    most of them (not on every one: some drawn plants leave its design range)."""
    out = tmp_path / "mc"
    assert main(["montecarlo", "--params", str(scenario_path("oftc1_implicit")), "--runs", "6",
                 "--duration", "2", "--seed", "3", "--output", str(out), "--workers", "2"]) == 0
    err = capsys.readouterr().err
    assert "settled" in err and "12 runs" in err
    for name in ("metrics.json", "runs.csv", "summary.md", "montecarlo_rms_error.png",
                 "montecarlo_torque_variation.png"):
        assert (out / name).is_file()
    doc = json.loads((out / "metrics.json").read_text())
    versions = list(doc["versions"])
    assert versions == ["oftc1_implicit", "oftc1 (oftc1.yaml)"]
    runs = doc["all_runs"]
    better = 0
    for k in range(6):
        imp, exp = runs[versions[0]][k], runs[versions[1]][k]
        assert imp["drawn"] == exp["drawn"]
        better += max(imp["rms_error_rad"]) < max(exp["rms_error_rad"])
    assert better >= 4
    lines = (out / "runs.csv").read_text().splitlines()
    assert len(lines) == 1 + 12
    assert doc["versions"][versions[0]]["runs"] == 6


@pytest.mark.parametrize("extra, name", [
    (["--runs", "0"], "--runs"), (["--runs", "2", "--workers", "-1"], "--workers"),
    (["--runs", "2", "--band", "0"], "--band"), (["--runs", "2", "--duration", "0.5"],
                                                 "--duration"),
])
def test_cli_bad_arguments_are_named(extra: list, name: str, tmp_path: Path,
                                     capsys: pytest.CaptureFixture) -> None:
    assert main(["montecarlo", "--params", str(scenario_path("oftc1_implicit")),
                 "--output", str(tmp_path / "o"), *extra]) == 2
    assert f"'{name}'" in capsys.readouterr().err
