"""The report's offline studies: each simulation once, prefixes of a main run, worker processes,
and the same numbers every way."""
from __future__ import annotations

import numpy as np
import pytest

from ftc_control.core.simulation.closed_loop import sample_count, simulate
from ftc_control.core.simulation.scenario import load_scenario, scenario_path
from ftc_control.report import studies as ST


def same_run(a, b) -> None:
    for f in ("t", "q", "v", "qd", "vd", "p2", "tau"):
        x, y = getattr(a, f), getattr(b, f)
        assert x.shape == y.shape and x.tobytes() == y.tobytes(), f


@pytest.mark.parametrize("name, overrides", [
    ("oftc1", []),
    ("oftc1_implicit", []),                                # the implicit law carries state
    ("oftc2", ["plant_simulator:command_delay=2"]),        # and a queue of delayed torques
])
def test_a_prefix_of_a_longer_run_is_the_shorter_run(name, overrides):
    from ftc_control.report.data import RunData

    sc = ST.with_overrides(load_scenario(scenario_path(name)), overrides)
    long = simulate(sc, 0.9)
    n = sample_count(sc, 0.4)
    same_run(RunData.from_sim(ST.prefix(long, n)), RunData.from_sim(simulate(sc, 0.4)))


def test_the_plan_names_every_study_and_shares_the_same_simulation():
    sc = load_scenario(scenario_path("oftc1"))
    plan = ST.plan({"oftc1": sc}, 0.3)
    keys = [s.key for s in plan]
    assert keys[:5] == [("sensitivity", "oftc1", "same_rate"),
                        ("sensitivity", "oftc1", "other_rate"),
                        ("sensitivity", "oftc1", "sat", 0.05),
                        ("sensitivity", "oftc1", "sat", 0.5),
                        ("implicit", "oftc1", "explicit")]
    assert [k[2] for k in keys[4:]] == [label for label, _ in ST.VERSIONS]
    ids = {s.key: s.identity for s in plan}
    # the scenario as it is, at the study length: its "same rate" row and its explicit row
    assert ids[("sensitivity", "oftc1", "same_rate")] == ids[("implicit", "oftc1", "explicit")]
    assert len(set(ids.values())) == len(plan) - 1
    other = next(s for s in plan if s.key[2] == "other_rate").scenario.params
    assert other["ftc_controller"]["rate_hz"] == 10000.0
    assert other["plant_simulator"]["substeps"] == 1      # the plant keeps its 10 kHz step


def test_workers_and_main_run_prefixes_give_the_numbers_of_one_by_one_runs():
    sc = load_scenario(scenario_path("oftc1"))
    plan = ST.plan({"oftc1": sc}, 0.3)
    serial = ST.start(plan).results()
    assert set(serial) == {s.key for s in plan}
    main = simulate(sc, 0.5)
    running = ST.start(plan, workers=2, main=[(sc, 0.5)])
    parallel = running.results(main=[(sc, main)])
    assert running.simulations == len(plan) - 2          # shared, and one from the main run
    for s in plan:
        same_run(parallel[s.key], serial[s.key])
        fresh, _ = ST.run_study(s.scenario, s.duration)
        same_run(serial[s.key], fresh)


def test_a_study_left_to_a_main_run_that_is_too_short_is_run_after_all():
    sc = load_scenario(scenario_path("oftc1"))
    plan = [s for s in ST.plan({"oftc1": sc}, 0.3) if s.key[-1] == "same_rate"]
    running = ST.start(plan, workers=1, main=[(sc, 0.5)])     # promised 0.5 s ...
    got = running.results(main=[(sc, simulate(sc, 0.1))])     # ... and gave 0.1 s
    same_run(got[plan[0].key], ST.run_study(sc, 0.3)[0])
    assert running.simulations == 1
