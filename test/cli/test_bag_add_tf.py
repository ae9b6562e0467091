"""``ftc bag add-tf``: a real robot's log (the UR10e), a ROS 1 bag, and the bad inputs."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from ftc_control.bags.reader import BagReader
from ftc_control.bags.writer import BagWriter
from ftc_control.cli.main import main
from ftc_control.messages.joint_state import encode_joint_state
from ftc_testing.bagdata import write_ros1_bag
from ftc_testing.tf_check import check_bag_tf

ROOT = Path(__file__).resolve().parents[2]
UR_PARAMS = ROOT / "config" / "ur10e_observer.yaml"
UR_CSV = "ur10e-mamedov2020/ur-20_01_17-ptp_10_points.csv"
TF_TOPICS = ("/tf", "/tf_static", "/robot_description")


def entries(path: Path) -> tuple[list[tuple], dict[str, tuple]]:
    """Every message (topic, log, publish, bytes) and per topic (type, QoS)."""
    with BagReader(path) as r:
        msgs = [(m.topic, m.log_time_ns, m.publish_time_ns, m.data) for m in r.entries()]
        meta = {t.topic: (t.msgtype, t.qos) for t in r.topics}
    return msgs, meta


def assert_kept(src: Path, out: Path) -> None:
    before, meta_in = entries(src)
    after, meta_out = entries(out)
    kept = [m for m in after if m[0] not in TF_TOPICS]
    assert kept == before            # every message, in order, byte for byte
    assert {k: v for k, v in meta_out.items() if k not in TF_TOPICS} == meta_in


@pytest.fixture
def ur10e_bag(tmp_path, shared_data):
    """The bag ftc observe writes from the first 1,500 rows (16 s) of a UR10e log."""
    d = tmp_path / "ur10e"
    d.mkdir()
    rows = (shared_data / UR_CSV).read_text().splitlines()[:1500]
    csv = d / "ur10e.csv"
    csv.write_text("\n".join(rows) + "\n")
    bag = d / "observed"
    assert main(["observe", str(csv), str(bag), "--params", str(UR_PARAMS), "--position-cols",
                 "1-6", "--velocity-cols", "7-12"]) == 0
    return bag


def test_ur10e_log_keeps_every_message_and_gets_tf(ur10e_bag, shared_data, tmp_path, capsys):
    urdf = shared_data / "ur10e-mamedov2020" / "ur10e.urdf"
    out = tmp_path / "with_tf"
    assert main(["bag", "add-tf", str(ur10e_bag), str(out), "--urdf", str(urdf)]) == 0
    assert "on /tf" in capsys.readouterr().err
    assert_kept(ur10e_bag, out)
    counts = check_bag_tf(out, truth="/joint_states", reference=None)
    # 6 movable joints, about 50 messages a second over the log's 16 s
    assert counts["reference"] == 0 and 6 * 45 * 15 < counts["plant"] < 6 * 55 * 17
    with BagReader(out) as r:
        (desc,) = [m for m in r.messages(["/robot_description"])]
        text = r.deserialize(desc[3], "std_msgs/msg/String").data
        assert r.topic_metadata("/robot_description")["qos"][0]["durability"] == \
            "transient_local"
    assert text == urdf.read_text()
    a, b = pin.buildModelFromXML(text), pin.buildModelFromUrdf(str(urdf))
    assert list(a.names) == list(b.names) and a.nq == b.nq
    assert all(np.allclose(x.inertia, y.inertia) for x, y in zip(a.inertias, b.inertias))


def test_ros1_bag_as_input(tmp_path, capsys):
    src = tmp_path / "old.bag"
    write_ros1_bag(src, 120, joints=("joint2", "joint1"))   # the two-link arm, names shuffled
    out = tmp_path / "old_tf"
    assert main(["bag", "add-tf", str(src), str(out), "--quiet"]) == 0   # config/two_link.urdf
    assert_kept(src, out)
    counts = check_bag_tf(out, truth="/joint_states", reference=None)
    assert counts["plant"] == 2 * 30           # 120 samples at 200 Hz: one in four at 50 Hz


def test_joints_option_renames_the_arrays_and_reference_gets_its_prefix(tmp_path):
    src = tmp_path / "plain"
    with BagWriter(src) as w:
        for t in ("/plant/ground_truth", "/ftc_controller/reference"):
            w.add_topic(t, "sensor_msgs/msg/JointState")
        for k in range(100):
            for i, t in enumerate(("/plant/ground_truth", "/ftc_controller/reference")):
                w.write(t, k * 10**6 + i, encode_joint_state(
                    k * 10**6, "", ["a", "b"], [0.01 * k, i - 0.5], [], []))
    out = tmp_path / "out"
    assert main(["bag", "add-tf", str(src), str(out), "--joints", "joint1", "joint2",
                 "--tf-rate", "100", "--quiet"]) == 0
    counts = check_bag_tf(out, joints=["joint1", "joint2"])
    assert counts == {"plant": 2 * 10, "reference": 2 * 10}


def _string_bag(path: Path) -> Path:
    from ftc_control.messages.tf import encode_string
    with BagWriter(path) as w:
        w.add_topic("/robot_mode", "std_msgs/msg/String")
        w.write("/robot_mode", 1, encode_string("RUNNING"))
    return path


@pytest.mark.parametrize("case, args, fragment", [
    ("names", ["--urdf", str(ROOT / "config" / "two_link.urdf")],
     "['shoulder', 'elbow', 'wrist', 'gripper'] do not match the URDF"),
    ("names", [], "its movable joints are ['joint1', 'joint2']"),
    ("joints", ["--joints", "joint1"], "--joints names 1 joints"),
    ("no_joint_state", [], "has no sensor_msgs/msg/JointState topic"),
    ("exists", [], "exists already"),
    ("has_tf", [], "has ['/tf', '/tf_static', '/robot_description'] already"),
    ("names", ["--topic", "/nope"], "--topic /nope: not a sensor_msgs/msg/JointState topic"),
    ("names", ["--urdf", str(ROOT / "config" / "oftc1.yaml")], "'--urdf'"),
    ("names", ["--tf-rate", "0"], "--tf-rate"),
])
def test_bad_input_is_refused_and_nothing_is_left(tmp_path, capsys, case, args, fragment):
    src = tmp_path / "in.bag"
    out = tmp_path / "out"
    if case in ("names", "joints", "exists"):
        write_ros1_bag(src, 20)
    elif case == "no_joint_state":
        src = _string_bag(tmp_path / "strings")
    elif case == "has_tf":
        write_ros1_bag(tmp_path / "two.bag", 20, joints=("joint1", "joint2"))
        assert main(["bag", "add-tf", str(tmp_path / "two.bag"), str(src), "--quiet"]) == 0
    if case == "exists":
        out.mkdir()
    assert main(["bag", "add-tf", str(src), str(out), "--quiet", *args]) == 2
    err = capsys.readouterr().err
    assert fragment in err, err
    assert out.exists() == (case == "exists")
