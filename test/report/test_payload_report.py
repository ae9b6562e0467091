"""The report says what an unknown payload costs (URDF scenarios whose plant carries one)."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from ftc_control.core.simulation.scenario import config_dir, load_scenario
from ftc_control.core.simulation.closed_loop import simulate
from ftc_control.report.data import RunData
from ftc_control.report.markdown import write_report

pytest.importorskip("pinocchio")


def test_report_compares_with_and_without_the_payload(tmp_path: Path) -> None:
    sc = load_scenario(config_dir() / "panda_oftc1.yaml")
    run = RunData.from_sim(simulate(sc, 1.5))
    write_report([run], tmp_path, params={sc.name: sc}, sensitivity_duration=1.5)
    doc = json.loads((tmp_path / "metrics.json").read_text())
    s = doc["sensitivity_offline"]["panda_oftc1"]
    assert s["payload"] == {"link": "panda_hand", "mass_kg": 1.5}
    with_, without = s["same_rate"]["joints"], s["no_payload"]["joints"]
    # the payload's weight is carried by the shoulder and elbow: more torque there without
    # the model knowing why
    for j in ("panda_joint2", "panda_joint4"):
        assert with_[j]["peak_torque_nm"] > without[j]["peak_torque_nm"] + 5.0
    text = (tmp_path / "report.md").read_text()
    section = text.split("### What the unknown payload costs")[1].split("###")[0]
    assert "1.5 kg on panda_hand" in section
    assert all(f"| panda_joint{i} |" in section for i in range(1, 8))
