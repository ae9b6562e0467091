"""The report's realtime latency section says when the loop did not keep its rate."""
from __future__ import annotations

from pathlib import Path

import pytest

from ftc_control.core.simulation.scenario import load_scenario, scenario_path
from ftc_control.core.simulation.closed_loop import simulate
from ftc_control.report.data import RunData
from ftc_control.report.markdown import write_report


@pytest.fixture(scope="module")
def run() -> RunData:
    return RunData.from_sim(simulate(load_scenario(scenario_path("oftc1")), 1.2))


@pytest.mark.parametrize("late, said", [(0.01, False), (0.3, True)])
def test_late_loop_is_said(run: RunData, tmp_path: Path, late: float, said: bool) -> None:
    latency = {run.scenario: {"p50_ms": 1.0, "p99_ms": 4.0, "late_share": late,
                              "count": 1000.0}}
    write_report([run], tmp_path, mode="realtime", latency=latency)
    md = (tmp_path / "report.md").read_text()
    section = md.split("### 6. Realtime loop latency")[1].split("## Files")[0]
    assert f"| {run.scenario} | 1 | 4 |" in section
    assert ("did not keep its rate" in section) is said
