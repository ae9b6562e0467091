"""The report's explicit-versus-implicit section (ftc demo and ftc sim write it)."""
from __future__ import annotations

import json
from pathlib import Path

from ftc_control.cli.main import main
from ftc_control.core.simulation.scenario import load_scenario, scenario_path
from ftc_control.report.studies import implicit_pairs


def test_pairs_go_both_ways_and_once() -> None:
    ex, im = load_scenario(scenario_path("oftc1")), load_scenario(scenario_path("oftc1_implicit"))
    for params in ({"oftc1": ex}, {"oftc1_implicit": im}, {"oftc1": ex, "oftc1_implicit": im}):
        pairs = implicit_pairs(params)
        assert [(p[0], p[1].name, p[2].name) for p in pairs] == [
            ("oftc1", "oftc1", "oftc1_implicit")]
    assert implicit_pairs({"fidc": load_scenario(scenario_path("fidc"))}) == []


def test_sim_report_has_the_section_table_and_figure(tmp_path: Path) -> None:
    out = tmp_path / "r"
    assert main(["sim", "--params", str(scenario_path("oftc2_implicit")), "--duration", "1.2",
                 "--output", str(out), "--no-bag", "--quiet"]) == 0
    md = (out / "report.md").read_text()
    section = md.split("### 5. Explicit versus implicit")[1].split("## Files")[0]
    for label in ("| explicit |", "| explicit, delay 1 |", "| implicit |",
                  "| implicit, delay 1 |"):
        assert label in section
    assert (out / "implicit_vs_explicit.png").is_file()
    doc = json.loads((out / "metrics.json").read_text())
    rows = doc["implicit_offline"]["oftc2"]
    assert set(rows) == {"explicit", "explicit, delay 1", "implicit", "implicit, delay 1"}
    # the implicit version tracks better than the paper's explicit one, at 1 kHz
    for j in ("joint1", "joint2"):
        assert (rows["implicit"][j]["rms_tracking_error_rad"]
                < 0.5 * rows["explicit"][j]["rms_tracking_error_rad"])
