"""``ftc sim``: the bag written beside the report, the studies beside the loop, and the time
each stage took."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from ftc_control.bags.reader import BagReader
from ftc_control.cli import sim as S
from ftc_control.cli.main import main
from ftc_control.core.simulation.closed_loop import simulate
from ftc_control.core.simulation.scenario import load_scenario, scenario_path


def messages(bag: Path) -> list[tuple[str, int, bytes]]:
    with BagReader(bag) as r:
        return [(topic, t, bytes(data)) for topic, _, t, data in r.messages()]


def test_sim_writes_the_bag_of_the_loop_and_says_where_the_time_went(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["sim", "--params", str(scenario_path("oftc1")), "--duration", "0.5",
                 "--output", str(out)]) == 0
    err = capsys.readouterr().err
    line = [ln for ln in err.splitlines() if ln.startswith("ftc sim: 0.5 s simulated")]
    assert len(line) == 1, err
    for stage in ("start-up", "set-up", "closed loop", "report", "studies", "bag"):
        assert stage in line[0]
    # the bag the child wrote is the one written here, message for message
    sc = load_scenario(scenario_path("oftc1"))
    S.write_sim_bag(simulate(sc, 0.5), sc, tmp_path / "here")
    got = messages(out / "bag")
    # 6 topics x 501 samples, /tf of both arms at 50 Hz (26 samples), /tf_static and
    # /robot_description
    assert len(got) == 6 * 501 + 2 * 26 + 2 and got == messages(tmp_path / "here")
    doc = json.loads((out / "metrics.json").read_text())
    assert {"other_rate", "same_rate", "sat"} <= set(doc["sensitivity_offline"]["oftc1"])
    assert (out / "report.md").is_file() and (out / "implicit_vs_explicit.png").is_file()


def test_a_bag_that_fails_in_the_child_is_an_error_naming_it_and_leaves_no_bag(
        tmp_path, capsys, monkeypatch):
    from ftc_control.bags.writer import BagWriter

    def full_disk(self, topics, log_time_ns, rows):
        raise OSError(28, "No space left on device")
    monkeypatch.setattr(BagWriter, "write_rows", full_disk)   # the forked child has it too
    out = tmp_path / "run"
    assert main(["sim", "--params", str(scenario_path("ftc_state")), "--duration", "0.2",
                 "--output", str(out), "--no-sensitivity", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert f"writing the bag {out / 'bag'}" in err and "No space left on device" in err
    assert not (out / "bag").exists()


@pytest.mark.parametrize("argv, message", [
    (["--duration", "-1"], "expected a positive number of seconds"),
])
def test_bad_options_are_named(tmp_path, capsys, argv, message):
    code = main(["sim", "--params", str(scenario_path("oftc1")), "--output",
                 str(tmp_path / "x"), "--quiet", *argv])
    assert code == 2 and message in capsys.readouterr().err


@pytest.mark.parametrize("scenario, tip", [("oftc1", "link2_tip"), ("panda_oftc1", "panda_hand_tcp")])
def test_sim_bag_tf_is_the_forward_kinematics_of_the_recorded_states(tmp_path, scenario, tip):
    """Every /tf frame of the bag against Pinocchio's FK of the recorded ground truth and
    reference at its stamp; /robot_description parses back into the scenario's model (the
    two-link arm's URDF, the Panda's with its finger joints held at 0)."""
    import numpy as np
    import pinocchio as pin

    from ftc_control.messages.tf import decode
    from ftc_testing.tf_check import check_bag_tf

    sc = load_scenario(scenario_path(scenario))
    result = simulate(sc, 0.3)
    S.write_sim_bag(result, sc, tmp_path / "bag", tf_rate_hz=100.0)
    counts = check_bag_tf(tmp_path / "bag")
    n = len(result.joints) if scenario == "oftc1" else 9     # the Panda's fingers move too
    assert counts == {"plant": n * 31, "reference": n * 31}
    with BagReader(tmp_path / "bag") as r:
        (desc,) = list(r.messages(["/robot_description"]))
        (static,) = list(r.messages(["/tf_static"]))
    text = decode(desc[3], "std_msgs/msg/String").data
    assert text == S.scenario_urdf(sc)[0]
    model = pin.buildModelFromXML(text)
    want = pin.buildModelFromXML(Path(S.scenario_urdf(sc)[1]).read_text())
    assert list(model.names) == list(want.names)
    assert all(np.allclose(a.inertia, b.inertia) and np.isclose(a.mass, b.mass)
               for a, b in zip(model.inertias, want.inertias))
    children = {t.child_frame_id for t in decode(static[3]).transforms}
    assert {tip, "reference/" + tip} <= children
