"""Parameter tables on a real rclpy node (own Context, own domain id)."""
from __future__ import annotations

import math
from pathlib import Path

import pytest
import rclpy
from rcl_interfaces.msg import ParameterType
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter

from ftc_control.core.spec import ParamSpec, validate
from ftc_control.errors import FtcParameterError
from ftc_control.nodes.params import declare_table, descriptor_for, read_values

TABLE = (
    ParamSpec("joints", "string_array", ["joint1", "joint2"], "joint names", read_only=True),
    ParamSpec("timing", "string", "lockstep", "timing mode", choices=("lockstep", "realtime"),
              read_only=True),
    ParamSpec("gains.k1", "double", 10.0, "gain k1 [1/s^2]", low=0.0, low_open=True),
    ParamSpec("gains.alpha", "double", 0.5, "exponent alpha [-]", low=0.0, high=1.0,
              low_open=True, high_open=True),
    ParamSpec("max_effort", "double_array", [50.0, 50.0], "torque limit per joint [N m]",
              low=0.0, length=-1),
    ParamSpec("substeps", "int", 4, "RK4 substeps per period", low=1, high=100),
    ParamSpec("offsets", "double_array", [], "free list [rad]"),
    ParamSpec("publish_velocity", "bool", False, "also publish velocity"),
)


def _validator(values: dict) -> dict:
    return validate(TABLE, values, n_joints=len(values.get("joints", ["joint1", "joint2"])))


@pytest.fixture
def context():
    ctx = Context()
    rclpy.init(context=ctx, domain_id=132)
    yield ctx
    rclpy.try_shutdown(context=ctx)


def _node(context, name="ftc_test", cli=None):
    node = Node(name, context=context, cli_args=cli)
    return node


def test_descriptors() -> None:
    by = {s.name: descriptor_for(s) for s in TABLE}
    alpha = by["gains.alpha"]
    assert alpha.type == ParameterType.PARAMETER_DOUBLE
    assert "exponent alpha [-]" in alpha.description and "(0, 1)" in alpha.description
    rng = alpha.floating_point_range[0]
    assert (rng.from_value, rng.to_value) == (0.0, 1.0)
    assert by["gains.k1"].floating_point_range[0].to_value == math.inf
    sub = by["substeps"].integer_range[0]
    assert (sub.from_value, sub.to_value, by["substeps"].type) == (
        1, 100, ParameterType.PARAMETER_INTEGER)
    assert by["joints"].read_only and "read-only" in by["joints"].description
    assert not by["gains.k1"].read_only
    assert by["max_effort"].type == ParameterType.PARAMETER_DOUBLE_ARRAY
    assert "one value per joint" in by["max_effort"].description
    assert "one of lockstep, realtime" in by["timing"].description


def test_declare_defaults_and_read_back(context) -> None:
    node = _node(context)
    binding = declare_table(node, TABLE, _validator)
    assert read_values(node, TABLE) == _validator({})
    assert binding.current == _validator({})
    # descriptors are what rclpy reports
    (desc,) = node.describe_parameters(["gains.alpha"])
    assert desc.floating_point_range[0].to_value == 1.0
    assert node.get_parameter("offsets").type_ == Parameter.Type.DOUBLE_ARRAY
    node.destroy_node()


def test_live_change_good_set_applies_whole_object(context) -> None:
    node = _node(context)
    seen = []
    declare_table(node, TABLE, _validator, seen.append)
    result = node.set_parameters_atomically([Parameter("gains.k1", value=20.0),
                                             Parameter("max_effort", value=[10.0, 20.0])])
    assert result.successful, result.reason
    assert len(seen) == 1 and seen[0]["gains.k1"] == 20.0 and seen[0]["max_effort"] == [10.0, 20.0]
    assert seen[0]["gains.alpha"] == 0.5  # untouched values are part of the object
    assert node.get_parameter("gains.k1").value == 20.0
    node.destroy_node()


BAD_LIVE = [
    ("gains.alpha", 1.0, "gains.alpha"),          # open bound: rclpy's closed range lets it pass
    ("gains.alpha", 1.5, "gains.alpha"),          # rclpy's range rejects it
    ("gains.k1", 0.0, "gains.k1"),                # open lower bound
    ("max_effort", [10.0], "max_effort"),         # wrong length (one per joint)
    ("max_effort", [10.0, -1.0], "max_effort"),   # negative element
    ("gains.k1", "big", "gains.k1"),              # wrong type
    ("substeps", 0, "substeps"),                  # below IntegerRange
]


@pytest.mark.parametrize("name, value, culprit", BAD_LIVE)
def test_live_change_bad_set_rejected_and_old_kept(context, name, value, culprit) -> None:
    node = _node(context)
    seen = []
    declare_table(node, TABLE, _validator, seen.append)
    before = read_values(node, TABLE)
    (result,) = node.set_parameters([Parameter(name, value=value)])
    assert not result.successful
    assert culprit in result.reason
    assert read_values(node, TABLE) == before
    assert seen == []
    node.destroy_node()


def test_atomic_set_with_one_bad_value_changes_nothing(context) -> None:
    node = _node(context)
    declare_table(node, TABLE, _validator)
    result = node.set_parameters_atomically([Parameter("gains.k1", value=99.0),
                                             Parameter("gains.alpha", value=0.0)])
    assert not result.successful and "gains.alpha" in result.reason
    assert node.get_parameter("gains.k1").value == 10.0
    node.destroy_node()


def test_read_only_rejected_live(context) -> None:
    node = _node(context)
    declare_table(node, TABLE, _validator)
    (result,) = node.set_parameters([Parameter("joints", value=["a", "b"])])
    assert not result.successful
    assert "read-only" in result.reason and "joints" in result.reason
    assert node.get_parameter("joints").value == ["joint1", "joint2"]
    node.destroy_node()


def test_integer_for_double_accepted_live(context) -> None:
    node = _node(context)
    declare_table(node, TABLE, _validator)
    (result,) = node.set_parameters([Parameter("gains.k1", value=50)])
    assert result.successful, result.reason
    assert node.get_parameter("gains.k1").value == 50.0
    assert node.get_parameter("gains.k1").type_ == Parameter.Type.DOUBLE
    node.destroy_node()


def _write(tmp_path: Path, text: str) -> str:
    path = tmp_path / "params.yaml"
    path.write_text(text)
    return str(path)


def test_params_file_loading(context, tmp_path) -> None:
    path = _write(tmp_path, """
/**:
  ros__parameters:
    joints: [a, b, c]
ftc_test:
  ros__parameters:
    gains:
      k1: 50          # an integer for a double: accepted as 50.0
      alpha: 0.75
    max_effort: [1, 2, 3]
    substeps: 8
    offsets: [1.5, -2.0]
""")
    node = _node(context, cli=["--ros-args", "--params-file", path])
    binding = declare_table(node, TABLE, _validator)
    values = read_values(node, TABLE)
    assert values["joints"] == ["a", "b", "c"]
    assert values["gains.k1"] == 50.0 and node.get_parameter("gains.k1").type_ == Parameter.Type.DOUBLE
    assert values["gains.alpha"] == 0.75
    assert values["max_effort"] == [1.0, 2.0, 3.0]
    assert values["offsets"] == [1.5, -2.0]
    assert values["substeps"] == 8
    assert binding.current == values
    node.destroy_node()


def test_command_line_override(context) -> None:
    node = _node(context, cli=["--ros-args", "-p", "gains.k1:=7", "-p", "timing:=realtime"])
    declare_table(node, TABLE, _validator)
    assert node.get_parameter("gains.k1").value == 7.0
    assert node.get_parameter("timing").value == "realtime"
    node.destroy_node()


BAD_FILES = [
    ("gains:\n      alpha: 1.0", "parameter 'gains.alpha': expected a value in (0, 1)"),
    ("gains:\n      k1: -3.0", "parameter 'gains.k1'"),
    ("timing: fast", "parameter 'timing': expected one of lockstep, realtime"),
    ("max_effort: [1.0, 2.0, 3.0]", "parameter 'max_effort': expected one value per joint"),
    ("gains:\n      k1: fifty", "parameter 'gains.k1': expected a number (double, e.g. 50.0)"),
    ("substeps: 2.5", "parameter 'substeps': expected a int"),
    ("joints: [a, '']", "parameter 'joints': expected non-empty strings"),
]


@pytest.mark.parametrize("body, message", BAD_FILES)
def test_invalid_params_file_stops_startup(context, tmp_path, body, message) -> None:
    path = _write(tmp_path, f"ftc_test:\n  ros__parameters:\n    {body}\n")
    node = _node(context, cli=["--ros-args", "--params-file", path])
    with pytest.raises(FtcParameterError) as info:
        declare_table(node, TABLE, _validator)
    assert message in str(info.value)
    assert not node.has_parameter("gains.k1")  # nothing declared from a bad set
    node.destroy_node()


def test_unknown_parameter_policy(context, tmp_path) -> None:
    path = _write(tmp_path, "ftc_test:\n  ros__parameters:\n    gains:\n      kk1: 1.0\n")
    node = _node(context, cli=["--ros-args", "--params-file", path])
    with pytest.raises(FtcParameterError, match="'gains.kk1': unknown parameter"):
        declare_table(node, TABLE, _validator, unknown="error")
    declare_table(node, TABLE, _validator)  # default: a warning, and the table's defaults
    assert node.get_parameter("gains.k1").value == 10.0
    node.destroy_node()


def test_required_parameter_missing(context) -> None:
    table = TABLE + (ParamSpec("scenario", "string", None, "scenario name"),)
    node = _node(context)
    with pytest.raises(FtcParameterError, match="'scenario': required"):
        declare_table(node, table, lambda v: validate(table, v, n_joints=2))
    node.destroy_node()
