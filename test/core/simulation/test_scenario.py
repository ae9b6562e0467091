"""Scenario files: the shipped ones load, bad ones are rejected naming the parameter."""
from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from ftc_control.core.dynamics.model import PAPER_ACTUAL, PAPER_ESTIMATED
from ftc_control.core.simulation.scenario import (apply_overrides, load_scenario,
                                                  load_scenario_with, node_values,
                                                  scenario_path)
from ftc_control.errors import FtcParameterError

SHIPPED = ["ftc_state", "oftc1", "oftc2", "fidc"]


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_scenarios_hold_the_papers_values(name: str) -> None:
    sc = load_scenario(scenario_path(name))
    plant = sc.params["plant_simulator"]
    ctrl = sc.params["ftc_controller"]
    assert sc.name == name
    assert plant["model.inertia"] == list(PAPER_ACTUAL["inertia"])
    assert plant["initial_position"] == [0.2, 0.2]
    assert ctrl["reference.amplitude"] == [1.0, 1.0] and ctrl["reference.frequency"] == 1.0
    nominal = PAPER_ACTUAL if name == "ftc_state" else PAPER_ESTIMATED
    assert ctrl["nominal_model.inertia"] == list(nominal["inertia"])
    assert sc.params["velocity_observer"]["nominal_model.inertia"] == list(nominal["inertia"])
    dist = [0.0, 0.0] if name == "ftc_state" else [0.2, 0.1]
    assert plant["disturbance.amplitude"] == dist and plant["disturbance.frequency"] == 10.0


def test_shipped_yaml_writes_doubles_with_a_point() -> None:
    """rclpy refuses an int for a double parameter: every double in the files is a float."""
    from ftc_control.core.simulation.scenario import TABLES
    for name in SHIPPED:
        doc = yaml.safe_load(scenario_path(name).read_text())
        for node, table in TABLES.items():
            kinds = {s.name: s.kind for s in table}
            from ftc_control.core.spec import flatten
            values = flatten(doc.get(node, {}).get("ros__parameters", {}))
            values.update(flatten(doc["/**"]["ros__parameters"]))
            for key, value in values.items():
                if kinds.get(key) == "double":
                    assert isinstance(value, float), (name, node, key, value)
                if kinds.get(key) == "double_array":
                    assert all(isinstance(x, float) for x in value), (name, node, key, value)


BAD = [
    ("ftc_controller:alpha=1.5", "alpha"),
    ("ftc_controller:alpha=0.0", "alpha"),
    ("ftc_controller:k1=[50.0, -50.0]", "k1"),
    ("ftc_controller:k2=[50.0]", "k2"),
    ("ftc_controller:k3=[20.0, .nan]", "k3"),
    ("ftc_controller:law=pid", "law"),
    ("ftc_controller:law=fidc", "velocity_source"),
    ("ftc_controller:boundary_layer=-1", "boundary_layer"),
    ("ftc_controller:k3=[20, \"x\"]", "k3"),
    ("velocity_observer:beta1=0.9", "beta1"),
    ("velocity_observer:l2=[500.0, 0.0]", "l2"),
    ("velocity_observer:observer_type=luenberger", "observer_type"),
    ("velocity_observer:kalman.process_noise=[1.0, 0.0]", "kalman.process_noise"),
    ("velocity_observer:clock_recovery=maybe", "clock_recovery"),
    ("plant_simulator:model.inertia=[0.04, 0.0026]", "model.inertia"),
    ("plant_simulator:substeps=0", "substeps"),
    ("plant_simulator:initial_position=[0.2, 0.2, 0.2]", "initial_position"),
    ("plant_simulator:unknown_gain=3.0", "unknown_gain"),
    ("rate_hz=-5.0", "rate_hz"),
    ("cpu_dma_latency_us=-2", "cpu_dma_latency_us"),
    ("realtime_priority=100", "realtime_priority"),
    ("plant_simulator:wait_for_nodes=[bag_recorder@tf]", "wait_for_nodes"),
    ("plant_simulator:wait_for_nodes=[\"@joint_states\"]", "wait_for_nodes"),
    ("plant_simulator:wait_for_nodes=[velocity_observer@]", "wait_for_nodes"),
    ("plant_simulator:wait_for_nodes=[a/b]", "wait_for_nodes"),
    ("joints=[a, a]", "joints"),
    ("joints=[a, b, c]", "model.viscous_friction"),
    ("scenario_typo=oftc1", "scenario_typo"),
]


@pytest.mark.parametrize("override, culprit", BAD)
def test_bad_files_are_rejected_naming_the_parameter(tmp_path: Path, override: str,
                                                     culprit: str) -> None:
    doc = apply_overrides(yaml.safe_load(scenario_path("oftc1").read_text()), [override])
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(FtcParameterError) as info:
        load_scenario(path)
    assert info.value.name == culprit, str(info.value)
    assert culprit in str(info.value)


@pytest.mark.parametrize("text, culprit", [
    ("[1, 2, 3]", "file"),
    ("plant_simulatr:\n  ros__parameters: {}\n", "plant_simulatr"),
    ("plant_simulator:\n  params: {}\n", "plant_simulator"),
    ("a: [\n", "params"),
])
def test_malformed_files(tmp_path: Path, text: str, culprit: str) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(FtcParameterError) as info:
        load_scenario(path)
    assert info.value.name == culprit


def test_missing_file_is_named(tmp_path: Path) -> None:
    with pytest.raises(FtcParameterError, match="nope.yaml"):
        load_scenario(tmp_path / "nope.yaml")


def test_overrides_round_trip(tmp_path: Path) -> None:
    sc = load_scenario_with(scenario_path("oftc1"),
                            ["rate_hz=500.0", "ftc_controller:switching=sat",
                             "ftc_controller:reference.frequency=0.5"])
    assert all(p["rate_hz"] == 500.0 for p in sc.params.values())
    assert sc.params["ftc_controller"]["switching"] == "sat"
    assert sc.params["ftc_controller"]["reference.frequency"] == 0.5
    # integers for doubles are converted (the nodes do the same; plain rclpy would refuse)
    ints = load_scenario_with(scenario_path("oftc1"), ["rate_hz=500", "ftc_controller:k1=[40, 40]"])
    assert ints.params["ftc_controller"]["rate_hz"] == 500.0
    assert all(isinstance(x, float) for x in ints.params["ftc_controller"]["k1"])
    with pytest.raises(FtcParameterError, match="NAME=VALUE"):
        load_scenario_with(scenario_path("oftc1"), ["rate_hz"])


def test_wait_for_nodes_forms() -> None:
    from ftc_control.core.simulation.scenario import PLANT_TOPICS, wait_for_nodes
    assert wait_for_nodes([]) == {}
    assert wait_for_nodes(["bag_recorder", "velocity_observer@joint_states",
                           "probe@/clock", "probe @ plant/ground_truth", "probe@clock"]) == {
        "bag_recorder": PLANT_TOPICS, "velocity_observer": ("joint_states",),
        "probe": ("clock", "plant/ground_truth")}


def test_node_values_read_sections_under_every_key_ros_matches() -> None:
    """'/**/node' (what ftc demo writes so that a section matches in any namespace), '/node'
    and 'node' are one section; a later /** value is overridden by the node's own; every=False
    leaves out the nodes without a section (an observer's file)."""
    doc = {"/**": {"ros__parameters": {"rate_hz": 500.0, "joints": ["a", "b"]}},
           "/**/ftc_controller": {"ros__parameters": {"reference_type": "trajectory",
                                                      "rate_hz": 250.0}},
           "/velocity_observer": {"ros__parameters": {"observer_type": "model_free"}}}
    given = node_values(doc, "f.yaml", every=False)
    assert sorted(given) == ["ftc_controller", "velocity_observer"]
    assert given["ftc_controller"]["reference_type"] == "trajectory"
    assert given["ftc_controller"]["rate_hz"] == 250.0
    assert given["velocity_observer"]["rate_hz"] == 500.0
    every = node_values(doc, "f.yaml")
    assert every["plant_simulator"] == {"rate_hz": 500.0, "joints": ["a", "b"]}
    with pytest.raises(FtcParameterError, match="given twice"):
        node_values({"ftc_controller": {}, "/**/ftc_controller": {}}, "f.yaml")
    with pytest.raises(FtcParameterError, match="unknown node"):
        node_values({"/**/joint_trajectory_controller": {}}, "f.yaml")


def test_the_demos_trajectory_copy_of_a_file_validates_as_a_trajectory_scenario(
        tmp_path: Path) -> None:
    """panda_trajectory's sine (the paper's, never followed) leaves the Panda's velocity
    limits; the copy ftc demo writes (keys '/**/node', reference_type: trajectory) must be read
    as a trajectory scenario, as the nodes read it (a regression: the kernels' warm-up read
    the plain 'node' keys only and refused it)."""
    from ftc_control.cli.demo import _namespaced_params
    from ftc_control.core.simulation.scenario import scenario_path, validate_node

    copy = _namespaced_params(scenario_path("panda_trajectory"), tmp_path / "p.yaml",
                              "lockstep", follows=True)
    values = node_values(yaml.safe_load(copy.read_text()), copy, every=False)
    p = validate_node("ftc_controller", values["ftc_controller"], (copy.parent,))
    assert p["reference_type"] == "trajectory"
    with pytest.raises(FtcParameterError, match="velocity limit"):
        validate_node("ftc_controller", dict(values["ftc_controller"], reference_type="sine"),
                      (copy.parent,))
