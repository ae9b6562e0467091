"""Message definitions and hashes, QoS normal form, and `ftc bag info`."""
from __future__ import annotations

import argparse

import pytest
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from ftc_control.bags import msgdefs, qos
from ftc_control.cli import bag_info
from ftc_control.errors import FtcBagError

STORE = get_typestore(Stores.ROS2_JAZZY)


@pytest.mark.parametrize("msgtype", ["sensor_msgs/msg/JointState", "rosgraph_msgs/msg/Clock",
                                     "rcl_interfaces/msg/ParameterEvent", "std_msgs/msg/String"])
def test_definition_parses_to_the_jazzy_types(msgtype):
    text = msgdefs.message_definition(msgtype)
    parts = msgdefs.split_definition(text, msgtype)
    assert parts[0][0] == msgtype
    for name, body in parts:  # each part is the same type as rosbags' own Jazzy definition
        (got,) = get_types_from_msg(body, name).values()
        assert [f[0] for f in got[1]] == [f[0] for f in STORE.fielddefs[name][1]]
    assert len({n for n, _ in parts}) == len(parts)  # each dependency once


def test_definition_layout_is_rosbag2s():
    text = msgdefs.message_definition("sensor_msgs/msg/JointState")
    assert text.startswith("# This is a message that holds data")
    assert "\n" + "=" * 80 + "\nMSG: std_msgs/Header\n" in text
    assert "\n" + "=" * 80 + "\nMSG: builtin_interfaces/Time\n" in text


@pytest.mark.parametrize("msgtype", ["sensor_msgs/msg/JointState", "rosgraph_msgs/msg/Clock",
                                     "rcl_interfaces/msg/Log"])
def test_type_hash_matches_rosbags_computation(msgtype):
    assert msgdefs.type_hash(msgtype) == STORE.hash_rihs01(msgtype)


@pytest.mark.parametrize("name, expected", [
    ("sensor_msgs/msg/JointState", "sensor_msgs/msg/JointState"),
    ("test_msgs/BasicTypes", "test_msgs/msg/BasicTypes"),
])
def test_normalize_type_name(name, expected):
    assert msgdefs.normalize_type_name(name) == expected


@pytest.mark.parametrize("name", ["JointState", "a/b/c/d", "sensor msgs/JointState", ""])
def test_bad_type_names(name):
    with pytest.raises(FtcBagError, match="expected 'pkg/msg/Type' or 'pkg/Type'"):
        msgdefs.normalize_type_name(name)


def test_unknown_type_definition_names_it():
    with pytest.raises(FtcBagError, match="'nope_msgs/msg/Thing'"):
        msgdefs.message_definition("nope_msgs/msg/Thing")


V8 = ("- history: 1\n  depth: 5\n  reliability: 2\n  durability: 1\n  deadline:\n    sec: "
      "2147483647\n    nsec: 4294967295\n  lifespan:\n    sec: 10\n    nsec: 0\n  liveliness: 1\n"
      "  liveliness_lease_duration:\n    sec: 0\n    nsec: 0\n"
      "  avoid_ros_namespace_conventions: false")


def test_qos_v8_string_to_v9():
    (p,) = qos.normalize_profiles(V8)
    assert p == {"history": "keep_last", "depth": 5, "reliability": "best_effort",
                 "durability": "transient_local", "deadline": qos.INFINITE,
                 "lifespan": {"sec": 10, "nsec": 0}, "liveliness": "automatic",
                 "liveliness_lease_duration": {"sec": 0, "nsec": 0},
                 "avoid_ros_namespace_conventions": False}
    assert qos.normalize_profiles(qos.dump_profiles([p])) == [p]


@pytest.mark.parametrize("bad, message", [
    ("- history: [", "not valid YAML"),
    ("history: 1", "expected a list of QoS profiles"),
    ("- 3", "expected a QoS mapping"),
    ("- history: 9\n  reliability: 1\n  durability: 1", r"QoS history 9 is not one of"),
    ("- history: keep_last\n  reliability: sometimes\n  durability: 1",
     "QoS reliability must be one of"),
    ("- history: 1\n  durability: 1", "lacks 'reliability'"),
    ("- history: 1\n  reliability: 1\n  durability: 1\n  deadline: 5", "QoS deadline must be"),
])
def test_bad_qos(bad, message):
    with pytest.raises(FtcBagError, match=message):
        qos.normalize_profiles(bad, "topic /x")


def test_bag_info_register_and_run(testbags, capsys):
    parser = argparse.ArgumentParser(prog="ftc bag")
    bag_info.register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["info", str(testbags / "cdr_test")])
    assert args.func is bag_info.run
    assert args.func(args) == 0
    out = capsys.readouterr().out
    assert "Files:             cdr_test_0.mcap" in out
    assert "Storage id:        mcap" in out
    assert "Duration:          0.151137181s" in out
    assert "Messages:          7" in out
    assert "Topic: /array_topic | Type: test_msgs/msg/Arrays     | Count: 4 | " \
           "Serialization Format: cdr" in out


def test_bag_info_missing(tmp_path, capsys):
    assert bag_info.main([str(tmp_path / "nope")]) == 1
    assert f"bag '{tmp_path / 'nope'}': no such file or directory" in capsys.readouterr().err
