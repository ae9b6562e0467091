"""Forward kinematics as TF transforms: against the planar arm's closed form, and the errors."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ftc_control.core.dynamics.kinematics import Kinematics
from ftc_control.errors import FtcInputError, FtcParameterError

CONFIG = Path(__file__).resolve().parents[3] / "config"
TWO_LINK = (CONFIG / "two_link.urdf").read_text()

PRISMATIC = """<robot name="slide">
  <link name="base"/><link name="cart"/><link name="arm"/><link name="tool"/>
  <joint name="rail" type="prismatic"><parent link="base"/><child link="cart"/>
    <axis xyz="1 0 0"/><limit lower="0.1" upper="1" effort="1" velocity="1"/></joint>
  <joint name="turn" type="revolute"><parent link="cart"/><child link="arm"/>
    <origin xyz="0 0 0.5" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2" upper="2" effort="1" velocity="1"/></joint>
  <joint name="mount" type="fixed"><parent link="arm"/><child link="tool"/>
    <origin xyz="0 0 0.3" rpy="0.3 0 0"/></joint>
</robot>"""


def test_two_link_arm_matches_the_planar_closed_form():
    kin = Kinematics(TWO_LINK)
    assert kin.joints == ("joint1", "joint2") and kin.root == "base_link"
    rng = np.random.default_rng(3)
    q = rng.uniform(-4, 4, size=(25, 2))
    pos = kin.link_positions(q, ["link1", "link2", "link2_tip"])
    l1 = l2 = 0.2
    elbow = np.stack([l1 * np.cos(q[:, 0]), l1 * np.sin(q[:, 0]), 0 * q[:, 0]], axis=1)
    tip = elbow + np.stack([l2 * np.cos(q[:, 0] + q[:, 1]), l2 * np.sin(q[:, 0] + q[:, 1]),
                            0 * q[:, 0]], axis=1)
    assert np.allclose(pos[:, 0], 0) and np.allclose(pos[:, 1], elbow, atol=1e-12)
    assert np.allclose(pos[:, 2], tip, atol=1e-12)
    tr = kin.moving_transforms(q)
    assert tr.parents == ("base_link", "link1") and tr.children == ("link1", "link2")
    # joint2's transform: 0.2 m along x, then a turn of q2 about z: quaternion (0,0,sin,cos)
    assert np.allclose(tr.translation[:, 1], [0.2, 0, 0])
    half = q[:, 1] / 2
    want = np.stack([0 * half, 0 * half, np.sin(half), np.cos(half)], axis=1)
    want[want[:, 3] < 0] *= -1
    assert np.allclose(tr.rotation[:, 1], want, atol=1e-12)
    fixed = kin.fixed_transforms()
    assert fixed.children == ("link2_tip",) and np.allclose(fixed.translation[0, 0], [0.2, 0, 0])


def test_prismatic_joint_fixed_joint_and_locked_joint():
    kin = Kinematics(PRISMATIC, "slide")
    assert kin.joints == ("rail", "turn")
    assert np.allclose(kin.locked, [0.1, 0.0])          # 0 clipped into [0.1, 1]
    sel = kin.selection(["turn"])                       # the rail is not in the message
    q = kin.full(np.array([[np.pi / 2]]), sel)
    assert np.allclose(q, [[0.1, np.pi / 2]])
    tool = kin.link_positions(q[0], ["tool"])[0]
    # cart at x = 0.1, arm 0.5 up, turned 90 degrees about y: its z axis points along +x
    assert np.allclose(tool, [0.1 + 0.3, 0, 0.5], atol=1e-12)
    fixed = kin.fixed_transforms()
    assert np.allclose(fixed.rotation[0, 0], [np.sin(0.15), 0, 0, np.cos(0.15)])
    assert np.allclose(np.linalg.norm(kin.moving_transforms(q).rotation, axis=-1), 1.0)


@pytest.mark.parametrize("names, fragment", [
    (["joint1", "elbow"], "not in it: ['elbow']"),
    ([], "no joint named"),
    (["shoulder_pan_joint"], "its movable joints are ['joint1', 'joint2']"),
])
def test_names_that_do_not_match_are_refused_with_both_lists(names, fragment):
    with pytest.raises(FtcInputError, match="do not match the URDF") as err:
        Kinematics(TWO_LINK, "two_link.urdf").selection(names, "/joint_states")
    assert fragment in str(err.value) and "/joint_states" in str(err.value)


@pytest.mark.parametrize("text, fragment", [
    ("<robot", "not valid XML"),
    ("<model/>", "expected a URDF <robot>"),
])
def test_bad_urdf_names_its_option(text, fragment):
    with pytest.raises(FtcParameterError, match=fragment) as err:
        Kinematics(text, "x.urdf", "--urdf")
    assert err.value.name == "--urdf"


def test_bad_positions_are_refused():
    kin = Kinematics(TWO_LINK)
    with pytest.raises(FtcInputError, match="expected 2 finite values"):
        kin.placements(np.array([0.0, np.nan]))
    with pytest.raises(FtcInputError, match="expected 2 finite values"):
        kin.placements(np.zeros(3))
