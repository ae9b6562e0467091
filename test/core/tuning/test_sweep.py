"""Sweeps: the grid as --set names it, numbered runs seeded by their index, failed rows."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from ftc_control.core.simulation.closed_loop import simulate
from ftc_control.core.simulation.metrics import compute_metrics
from ftc_control.core.simulation.scenario import (load_scenario_with, node_values,
                                                  read_params_file, scenario_path)
from ftc_control.core.tuning import montecarlo as mc
from ftc_control.core.tuning import sweep as sw
from ftc_control.errors import FtcParameterError

JOINTS = ["joint1", "joint2"]


def study(grid: list[str], **kw) -> sw.Study:  # noqa: ANN003
    path = scenario_path("oftc1")
    items = [it for g in grid for it in sw.parse_grid_item(g)]
    kw.setdefault("duration", 0.3)
    kw.setdefault("transient", 0.1)
    return sw.build_study(node_values(read_params_file(path), path), str(path), items, JOINTS,
                          **kw)


def test_values_split_at_top_level_commas_and_parse_as_yaml() -> None:
    assert sw.split_values("0.7, 0.8") == ["0.7", "0.8"]
    assert sw.split_values("[1.0,2.0],[3.0, 4.0]") == ["[1.0,2.0]", "[3.0, 4.0]"]
    assert sw.parse_grid_item("ftc_controller:k1=[50.0,50.0],[60.0,60.0]") == [
        ("ftc_controller:k1", [[50.0, 50.0], [60.0, 60.0]])]
    assert sw.parse_grid_item("switching=sgn,sat") == [("switching", ["sgn", "sat"])]


def test_a_name_without_node_sets_every_node_that_has_it() -> None:
    s = study(["rate_hz=500.0,1000.0", "ftc_controller:alpha=0.7,0.8"])
    assert s.axes[0].targets == (("plant_simulator", "rate_hz"),
                                 ("velocity_observer", "rate_hz"),
                                 ("ftc_controller", "rate_hz"))
    sc = s.point_scenario((0, 1))
    assert {sc.params[n]["rate_hz"] for n in sc.params} == {500.0}
    assert sc.params["ftc_controller"]["alpha"] == 0.8


@pytest.mark.parametrize("grid, culprit, match", [
    (["ftc_controller:alhpa=0.7"], "ftc_controller:alhpa", "did you mean alpha"),
    (["no_such_thing=1.0"], "no_such_thing", "unknown grid parameter"),
    (["ftc_control:alpha=0.7"], "ftc_control:alpha", "unknown node"),
    (["ftc_controller:alpha=0.7,1.5"], "ftc_controller:alpha", r"1\.5 refused.*\(0, 1\)"),
    (["ftc_controller:k1=[50.0]"], "ftc_controller:k1", "one value per joint"),
    (["ftc_controller:switching=sgn,bang"], "ftc_controller:switching", "one of"),
    (["ftc_controller:alpha=0.7,0.7"], "ftc_controller:alpha", "given twice"),
    (["ftc_controller:alpha=0.7", "ftc_controller:alpha=0.8"], "--grid", "given twice"),
    (["rate_hz=500.0", "ftc_controller:rate_hz=1000.0"], "--grid", "same node parameter"),
    (["ftc_controller:alpha="], "--grid", "expected"),
    (["ftc_controller:alpha=0.7,,0.8"], "--grid", "empty value"),
])
def test_bad_grids_are_refused_naming_the_culprit(grid: list[str], culprit: str,
                                                  match: str) -> None:
    with pytest.raises(FtcParameterError, match=match) as exc:
        study(grid)
    assert exc.value.name == culprit


@pytest.mark.parametrize("kw, culprit", [
    (dict(duration=0.0), "--duration"), (dict(transient=0.3), "--transient"),
    (dict(runs=-1), "--runs"),
])
def test_bad_options_are_refused(kw: dict, culprit: str) -> None:
    with pytest.raises(FtcParameterError) as exc:
        study(["ftc_controller:alpha=0.7"], **kw)
    assert exc.value.name == culprit


def test_grid_from_yaml_data() -> None:
    got = sw.grid_from_data({"grid": {"ftc_controller:alpha": [0.7, 0.8]}}, "g.yaml")
    assert got == [("ftc_controller:alpha", [0.7, 0.8])]
    with pytest.raises(FtcParameterError, match="non-empty list"):
        sw.grid_from_data({"alpha": 0.7}, "g.yaml")


def test_runs_are_numbered_point_major_and_the_key_names_the_study() -> None:
    s = study(["ftc_controller:alpha=0.7,0.8,0.9", "rate_hz=500.0,1000.0"], runs=4)
    assert (s.points, s.per_point, s.total) == (6, 4, 24)
    assert s.locate(0) == ((0, 0), 0)
    assert s.locate(4 * 3 + 2) == ((1, 1), 2)      # point 3 = (alpha 0.8, 1000 Hz)
    assert s.locate(23) == ((2, 1), 3)
    with pytest.raises(FtcParameterError):
        s.locate(24)
    assert study(["ftc_controller:alpha=0.7,0.8,0.9", "rate_hz=500.0,1000.0"], runs=4).key == s.key
    assert study(["ftc_controller:alpha=0.7,0.8,0.9", "rate_hz=500.0,1000.0"], runs=4,
                 seed=1).key != s.key
    assert study(["ftc_controller:alpha=0.7,0.8", "rate_hz=500.0,1000.0"], runs=4).key != s.key


def test_a_row_is_the_point_run_by_set_overrides_on_plant_j_of_montecarlo() -> None:
    """Run k against an independent path: the point's file through --set (apply_overrides,
    parse_scenario), montecarlo's plant j drawn from (seed, j), simulate, compute_metrics."""
    s = study(["ftc_controller:alpha=0.7,0.8", "rate_hz=500.0,1000.0"], runs=3, seed=5)
    k = 2 * 3 + 1                                     # point (alpha 0.8, 500 Hz), plant 1
    row = s.run(k)
    assert row["run"] == k and row["seed"] == 1 and row["status"] == "ok"
    assert row["ftc_controller:alpha"] == 0.8 and row["rate_hz"] == 500.0
    sc = load_scenario_with(scenario_path("oftc1"), ["ftc_controller:alpha=0.8",
                                                     "rate_hz=500.0"])
    sc = mc.with_plant(sc, mc.draw_plant(sc, mc.DEFAULT_RANGES, 5, 1)[0])
    r = simulate(sc, 0.3)
    ref = compute_metrics(r.t, r.q, r.qd, r.tau, JOINTS, v=r.v, v_hat=r.p2, transient=0.1)
    for j in JOINTS:
        for m in sw.METRICS:
            assert row[f"{j}.{m}"] == ref["joints"][j][m], (j, m)
    # the same index gives the same row in any order, with or without a warm cache
    cache: dict = {}
    for i in (5, 1, 7):
        s.run(i, cache)
    assert s.run(k, cache) == row
    assert s.run(k + 1)["seed"] == 2


def test_without_runs_each_point_runs_the_files_own_plant() -> None:
    s = study(["ftc_controller:alpha=0.8"])
    row = s.run(0)
    assert row["seed"] is None and s.total == 1
    r = simulate(load_scenario_with(scenario_path("oftc1"), ["ftc_controller:alpha=0.8"]), 0.3)
    e = r.q - r.qd
    m = r.t >= r.t[0] + 0.1 - 1e-12
    assert math.isclose(row["joint1.rms_tracking_error_rad"],
                        float(np.sqrt(np.mean(e[m, 0] ** 2))), rel_tol=1e-12)


def test_failing_runs_are_rows_with_their_reason() -> None:
    """M(q) not positive definite at a point (p1 p2 < p3² + p4²), and a NaN (a disturbance
    of 1e300 N·m): failed rows with the reason; the other point runs."""
    s = study(["plant_simulator:model.inertia=[1.0,1.0,2.0,2.0],[2.351,0.084,0.102,0.038]",
               "plant_simulator:disturbance.amplitude=[0.2,0.1],[1.0e+300,1.0e+300]"])
    rows = [s.run(k) for k in range(s.total)]
    assert [r["status"] for r in rows] == ["failed", "failed", "ok", "failed"]
    assert "positive definite" in rows[0]["reason"] and "model.inertia" in rows[0]["reason"]
    assert "finite" in rows[3]["reason"]
    assert rows[2]["reason"] == "" and rows[3]["joint1.rms_tracking_error_rad"] is None
    assert rows[2]["joint1.rms_tracking_error_rad"] > 0


def test_ranges_that_no_plant_meets_fail_the_run_not_the_study() -> None:
    s = study(["ftc_controller:alpha=0.8"], runs=2,
              ranges=(mc.ParamRange("model.inertia", "scale", -1.0, -0.5),))
    row = s.run(1)
    assert row["status"] == "failed" and "draws in a row" in row["reason"]


def test_nonfinite_names_the_first_sample() -> None:
    t = np.arange(4) * 0.1
    q = np.zeros((4, 2))
    tau = np.zeros((4, 2))
    assert sw.nonfinite(t, {"q": q, "torque": tau}, JOINTS) == ""
    q[3, 0] = np.nan
    tau[2, 1] = np.inf
    assert sw.nonfinite(t, {"q": q, "torque": tau}, JOINTS) == \
        "non-finite torque at t = 0.2 s (joint2)"


def test_cells_round_trip() -> None:
    assert sw.cell(0.1 + 0.2) == "0.30000000000000004" and float(sw.cell(1 / 3)) == 1 / 3
    assert sw.cell(None) == "" and sw.cell(True) == "true" and sw.cell([1.0, 2.0]) == "[1.0, 2.0]"
    assert json.loads(sw.cell([50.0, 60.0])) == [50.0, 60.0]


def test_per_point_worst_and_median_and_the_best_point() -> None:
    s = study(["ftc_controller:alpha=0.7,0.8"], runs=3)

    def row(k: int, e: float, tv: float, status: str = "ok") -> dict:
        r = {"run": k, "status": status, "reason": ""}
        for j, f in zip(JOINTS, (1.0, 0.5)):
            for m in sw.METRICS:
                r[f"{j}.{m}"] = None if status != "ok" else (
                    e * f if m == "rms_tracking_error_rad" else tv * f)
        return r

    rows = [row(0, 1.0, 10.0), row(1, 3.0, 30.0), row(2, 2.0, 20.0),
            row(3, 0.5, 100.0), row(4, 0.6, 200.0), row(5, 0.7, 300.0)]
    pts = sw.per_point(s, rows)
    assert pts[0]["rms_tracking_error_rad"] == {"worst": 3.0, "median": 2.0}
    assert pts[1]["torque_total_variation_nm"] == {"worst": 300.0, "median": 200.0}
    best, ranked = sw.best_point(pts, "rms_tracking_error_rad", [])
    assert best["point"] == 1 and [p["point"] for p in ranked] == [1, 0]
    best, _ = sw.best_point(pts, "rms_tracking_error_rad",
                            [sw.Constraint.parse("torque_total_variation_nm<=250")])
    assert best["point"] == 0
    rows[1] = row(1, 0.0, 0.0, "failed")
    best, _ = sw.best_point(sw.per_point(s, rows), "rms_tracking_error_rad",
                            [sw.Constraint.parse("torque_total_variation_nm<=250")])
    assert best is None
    with pytest.raises(FtcParameterError, match="METRIC<=VALUE"):
        sw.Constraint.parse("torque<=3")
