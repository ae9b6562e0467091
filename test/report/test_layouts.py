"""The shipped Foxglove / PlotJuggler layouts: made by the generator, and every series they
plot exists in a bag with the contract's topics (here ``ftc sim``'s; the all-scenario file
is checked on the demo's own bag in test/cli/test_demo.py)."""
from __future__ import annotations

from pathlib import Path

from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from ftc_control.report.layouts import write_layouts
from ftc_testing.layout_check import foxglove_problems, plotjuggler_problems

ROOT = Path(__file__).resolve().parents[2]


def test_shipped_layouts_are_the_generators(tmp_path):
    for made in write_layouts(tmp_path):
        shipped = ROOT / "layouts" / made.name
        assert shipped.read_text() == made.read_text(), (
            f"{shipped} is stale: run python -m ftc_control.report.layouts layouts")


def _sim_bag_messages(tmp_path: Path) -> dict[str, list]:
    from ftc_control.cli.sim import write_sim_bag
    from ftc_control.core.simulation.scenario import load_scenario
    from ftc_control.core.simulation.closed_loop import simulate

    sc = load_scenario(ROOT / "config" / "oftc1.yaml")
    write_sim_bag(simulate(sc, 0.05), sc, tmp_path / "bag")
    msgs: dict[str, list] = {}
    with AnyReader([tmp_path / "bag"], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as r:
        for c, _, raw in r.messages():
            msgs.setdefault(c.topic, []).append(r.deserialize(raw, c.msgtype))
    return msgs


def test_single_scenario_layouts_match_a_sim_bag(tmp_path):
    msgs = _sim_bag_messages(tmp_path)
    assert foxglove_problems(ROOT / "layouts" / "single.foxglove.json", msgs) == []
    assert plotjuggler_problems(ROOT / "layouts" / "single.plotjuggler.xml", msgs) == []


def test_the_checks_catch_a_wrong_layout(tmp_path):
    """The checker is not a rubber stamp: a bag without the estimate topic, and one whose
    joints are named otherwise, both fail."""
    msgs = _sim_bag_messages(tmp_path)
    no_est = {k: v for k, v in msgs.items() if k != "/velocity_observer/joint_states"}
    assert any("velocity_observer" in p for p in foxglove_problems(
        ROOT / "layouts" / "single.foxglove.json", no_est))
    assert any("velocity_observer" in p for p in plotjuggler_problems(
        ROOT / "layouts" / "single.plotjuggler.xml", no_est))
    for m in msgs["/ftc_controller/torque"]:
        m.name[0] = "elbow"
    assert any("torque" in p for p in foxglove_problems(
        ROOT / "layouts" / "single.foxglove.json", msgs))
    assert any("torque" in p for p in plotjuggler_problems(
        ROOT / "layouts" / "single.plotjuggler.xml", msgs))
    # a bag without the reference arm's frames, and one without /robot_description
    for m in msgs["/tf"]:
        m.transforms = [t for t in m.transforms if not t.child_frame_id.startswith("reference/")]
    msgs["/tf_static"] = []
    problems = foxglove_problems(ROOT / "layouts" / "single.foxglove.json", msgs)
    assert any("no TF frame for ['reference/base_link'" in p for p in problems), problems
    del msgs["/robot_description"]
    problems = foxglove_problems(ROOT / "layouts" / "single.foxglove.json", msgs)
    assert any("topic /robot_description not in the bag" in p for p in problems), problems


def test_the_layout_has_a_3d_panel_with_both_arms_and_torque_limits():
    import json
    doc = json.loads((ROOT / "layouts" / "single.foxglove.json").read_text())
    arms = doc["configById"]["3D!run"]["layers"]
    prefixes = sorted(x["framePrefix"] for x in arms.values() if x["layerId"] == "foxglove.Urdf")
    assert prefixes == ["", "reference/"]
    limits = doc["userNodes"]["torque_limits_run"]["sourceCode"]
    assert "const limit = [100.0, 100.0];" in limits
