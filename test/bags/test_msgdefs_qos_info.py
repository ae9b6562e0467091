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
    """The stored text is one rosbags and rosbag2 parse back to the same types."""
    text = msgdefs.message_definition(msgtype)
    types = get_types_from_msg(text, msgtype)
    assert msgtype in types
    for name, (consts, fields) in types.items():
        assert [f[0] for f in fields] == [f[0] for f in STORE.fielddefs[name][1]]
        assert [c[0] for c in consts] == [c[0] for c in STORE.fielddefs[name][0]]


def test_definition_layout_is_rosbag2s():
    text = msgdefs.message_definition("sensor_msgs/msg/JointState")
    assert text.startswith("std_msgs/Header header\n")
    assert "\n" + "=" * 80 + "\nMSG: std_msgs/Header\n" in text
    assert "\n" + "=" * 80 + "\nMSG: builtin_interfaces/Time\n" in text


def test_a_robots_own_type_comes_from_its_installed_msg_files(tmp_path, monkeypatch):
    """A type the Jazzy store lacks is read from <prefix>/share/<pkg>/msg, with the types
    it uses, and its hash is the one rosbags computes from the same text."""
    share = tmp_path / "share" / "ftc_probe_msgs" / "msg"
    share.mkdir(parents=True)
    (share / "Probe.msg").write_text("std_msgs/Header header\nInner[] inner\nuint8 MODE=3\n")
    (share / "Inner.msg").write_text("float64 torque\nstring joint\n")
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(tmp_path))
    text = msgdefs.message_definition("ftc_probe_msgs/msg/Probe")
    assert "\nMSG: ftc_probe_msgs/Inner\nfloat64 torque\nstring joint" in text
    ref = get_typestore(Stores.ROS2_JAZZY)
    ref.register(get_types_from_msg((share / "Inner.msg").read_text(), "ftc_probe_msgs/msg/Inner"))
    ref.register(get_types_from_msg((share / "Probe.msg").read_text(), "ftc_probe_msgs/msg/Probe"))
    assert msgdefs.type_hash("ftc_probe_msgs/msg/Probe") == ref.hash_rihs01("ftc_probe_msgs/msg/Probe")
    with pytest.raises(FtcBagError, match=r"'ftc_probe_msgs/msg/Missing' \(used by "
                                          r"'ftc_probe_msgs/msg/Broken'\)"):
        (share / "Broken.msg").write_text("Missing m\n")
        msgdefs.message_definition("ftc_probe_msgs/msg/Broken")


@pytest.mark.parametrize("msgtype", ["sensor_msgs/msg/JointState", "rosgraph_msgs/msg/Clock",
                                     "rcl_interfaces/msg/Log"])
def test_type_hash_matches_the_installed_type_description(msgtype):
    """Independent of rosbags: the hash rosidl wrote into the installed .json description."""
    import json
    import sys
    from pathlib import Path
    pkg, _, name = msgtype.split("/")
    desc = json.loads((Path(sys.prefix) / "share" / pkg / "msg" / f"{name}.json").read_text())
    (want,) = [h["hash_string"] for h in desc["type_hashes"] if h["type_name"] == msgtype]
    assert msgdefs.type_hash(msgtype) == want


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
                 "durability": "transient_local",
                 "deadline": {"sec": 2147483647, "nsec": 4294967295},
                 "lifespan": {"sec": 10, "nsec": 0}, "liveliness": "automatic",
                 "liveliness_lease_duration": {"sec": 0, "nsec": 0},
                 "avoid_ros_namespace_conventions": False}
    assert qos.normalize_profiles(qos.dump_profiles([p])) == [p]
    assert qos.normalize_profiles(V8.replace("history: 1", "history: 9"))[0]["history"] == \
        "unknown"   # a policy rosbags does not know is read, as 'unknown'


@pytest.mark.parametrize("bad, message", [
    ("- history: [", "not valid YAML"),
    ("history: 1", "expected a list of QoS profiles"),
    ("- 3", "expected a QoS mapping"),
    ("- history: 1\n  reliability: 1\n  durability: 1", "lacks 'depth'"),
    ("- history: 1\n  depth: 1\n  reliability: 1\n  durability: 1", "lacks 'deadline'"),
    ("- history: 1\n  depth: 1\n  reliability: 1\n  durability: 1\n  deadline: 5",
     "not a QoS profile"),
])
def test_bad_qos(bad, message):
    with pytest.raises(FtcBagError, match=f"topic /x: .*{message}"):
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
