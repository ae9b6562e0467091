"""URDF robot models (core/dynamics/urdf.py): the two-link URDF is eq. (49), the Panda's M(q), payloads
by the parallel-axis theorem, joint order, and every bad input refused with its name."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from ftc_control.core.dynamics.model import PAPER_ACTUAL, PAPER_ESTIMATED, TwoLinkArm
from ftc_control.core.simulation.scenario import config_dir, load_scenario, validate_node
from ftc_control.core.dynamics.urdf import (Inertial, ModelChanges, build_urdf_model,
                                            movable_joints, resolve_package_uri, resolve_urdf_path)
from ftc_control.errors import FtcParameterError

pin = pytest.importorskip("pinocchio")

PANDA_URI = "package://example-robot-data/robots/panda_description/urdf/panda.urdf"
PANDA_JOINTS = [f"panda_joint{i}" for i in range(1, 8)]
TWO_LINK = config_dir() / "two_link.urdf"


def panda(changes: ModelChanges | None = None, joints: list[str] | None = None):  # noqa: ANN201
    joints = joints or PANDA_JOINTS
    changes = changes or ModelChanges(viscous_friction=(0.0,) * len(joints),
                                      coulomb_friction=(0.0,) * len(joints))
    path = resolve_package_uri(PANDA_URI)
    return build_urdf_model(path.read_text(), str(path), joints, changes)


def two_link(values: dict) -> object:
    return build_urdf_model(TWO_LINK.read_text(), str(TWO_LINK), ["joint1", "joint2"],
                            ModelChanges(viscous_friction=tuple(values["viscous_friction"]),
                                         coulomb_friction=tuple(values["coulomb_friction"])))


def _states(n: int, count: int, seed: int = 0) -> list[tuple[np.ndarray, ...]]:
    rng = np.random.default_rng(seed)
    return [(rng.uniform(-3, 3, n), rng.uniform(-4, 4, n), rng.uniform(-20, 20, n))
            for _ in range(count)]


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / max(1.0, float(np.max(np.abs(b)))))


# --- the paper's arm -----------------------------------------------------------------------

def test_two_link_urdf_is_eq_49() -> None:
    """M, h and the forward dynamics of config/two_link.urdf equal (49) with Section 5's actual
    parameters, over many random states (h includes the friction given per joint)."""
    model = two_link(PAPER_ACTUAL)
    arm = TwoLinkArm.paper_actual()
    for q, v, tau in _states(2, 500):
        assert _rel(model.mass(q), arm.mass(q)) < 1e-12
        assert _rel(model.bias(q, v), arm.bias(q, v)) < 1e-12
        assert _rel(model.forward(q, v, tau), arm.forward(q, v, tau)) < 1e-12
        assert _rel(model.inverse(q, v, tau), arm.inverse(q, v, tau)) < 1e-12
        np.testing.assert_allclose(model.gravity(q), 0.0, atol=1e-15)   # horizontal


def test_estimated_parameters_are_a_changed_inertial_of_the_same_urdf() -> None:
    """config/oftc1_urdf.yaml's nominal model (both links' inertials replaced) is (49) with
    Section 5's estimated parameters."""
    sc = load_scenario(config_dir() / "oftc1_urdf.yaml")
    from ftc_control.core.simulation.scenario import model_of
    model = model_of(sc.params["ftc_controller"], "nominal_model")
    arm = TwoLinkArm.paper_estimated()
    for q, v, tau in _states(2, 200, seed=3):
        assert _rel(model.mass(q), arm.mass(q)) < 1e-12
        assert _rel(model.bias(q, v), arm.bias(q, v)) < 1e-12
    assert PAPER_ESTIMATED["inertia"][1] == pytest.approx(model.mass(np.zeros(2))[1, 1], rel=1e-12)


# --- the Panda -----------------------------------------------------------------------------

def test_panda_model_from_the_installed_package() -> None:
    model = panda()
    assert model.joints == tuple(PANDA_JOINTS) and model.n_joints == 7
    assert movable_joints(resolve_package_uri(PANDA_URI).read_text(), "panda")[:7] == PANDA_JOINTS
    np.testing.assert_array_equal(model.effort_limit, [87, 87, 87, 87, 12, 12, 12])
    np.testing.assert_array_equal(model.velocity_limit, [2.175] * 4 + [2.61] * 3)
    assert model.lower[3] == -3.0718 and model.upper[3] == -0.0698
    for q, v, tau in _states(7, 50):
        M = model.mass(q)
        np.testing.assert_array_equal(M, M.T)
        assert np.linalg.eigvalsh(M)[0] > 1e-4
        # inverse and forward dynamics invert each other
        a = model.forward(q, v, tau)
        assert _rel(model.inverse(q, v, a), tau) < 1e-10
        # h = C v + G: G alone at v = 0, and h - G is quadratic in v
        np.testing.assert_allclose(model.bias(q, 0 * v), model.gravity(q), atol=1e-12)
        c1 = model.bias(q, v) - model.gravity(q)
        c2 = model.bias(q, 2 * v) - model.gravity(q)
        np.testing.assert_allclose(c2, 4 * c1, rtol=1e-9, atol=1e-9)


def test_payload_moves_m_as_the_parallel_axis_theorem_says() -> None:
    """A point-free payload (mass m at c with inertia I_c about c, on a link) adds to M(q)
    Jvᵀ m Jv + Jωᵀ R I_c Rᵀ Jω at the payload's centre, the Jacobians taken of that point;
    about joint 7's own axis that is I_zz + m d² (d: distance of c from the axis)."""
    mass, com = 1.5, (0.02, -0.03, 0.1)
    inertia = (0.003, 0.0002, -0.0001, 0.0025, 0.0003, 0.002)
    base = panda()
    loaded = panda(ModelChanges(payload_link="panda_hand", payload=Inertial(mass, com, inertia),
                                viscous_friction=(0.0,) * 7, coulomb_friction=(0.0,) * 7))
    m = base.pin_model
    data = m.createData()
    hand = m.getFrameId("panda_hand")
    point = pin.SE3(np.eye(3), np.array(com))
    fid = m.addFrame(pin.Frame("payload_centre", m.frames[hand].parentJoint, hand,
                               m.frames[hand].placement * point, pin.FrameType.OP_FRAME))
    data = m.createData()
    ic = Inertial(mass, com, inertia).matrix()
    for q, _, _ in _states(7, 20, seed=5):
        pin.computeJointJacobians(m, data, q)
        pin.updateFramePlacements(m, data)
        J = pin.getFrameJacobian(m, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        R = data.oMf[fid].rotation
        expected = mass * J[:3].T @ J[:3] + J[3:].T @ (R @ ic @ R.T) @ J[3:]
        np.testing.assert_allclose(loaded.mass(q) - base.mass(q), expected, atol=1e-12)
    # the hand's axis is joint 7's z axis (the hand is turned about it by -45°): I_zz + m d²
    d2 = com[0] ** 2 + com[1] ** 2
    q = np.zeros(7)
    rot = m.frames[hand].placement.rotation
    izz = (rot @ ic @ rot.T)[2, 2]
    assert loaded.mass(q)[6, 6] - base.mass(q)[6, 6] == pytest.approx(izz + mass * d2, rel=1e-10)


def test_link_scale_and_replaced_inertial() -> None:
    """Scaling a link's mass by s changes M by (s - 1) times that link's mass-only part; an
    inertial replaced by the URDF's own leaves M unchanged."""
    path = resolve_package_uri(PANDA_URI)
    doc_inertial = None
    from ftc_control.core.dynamics.urdf import UrdfDocument
    doc_inertial = UrdfDocument(path.read_text(), "panda").inertial_of("panda_link5")
    zero = (0.0,) * 7
    same = panda(ModelChanges(links=("panda_link5",), inertials=(doc_inertial,),
                              viscous_friction=zero, coulomb_friction=zero))
    base = panda()
    twice = panda(ModelChanges(links=("panda_link5",), mass_scale=(2.0,), inertia_scale=(2.0,),
                               viscous_friction=zero, coulomb_friction=zero))
    thrice = panda(ModelChanges(links=("panda_link5",), mass_scale=(3.0,), inertia_scale=(3.0,),
                                viscous_friction=zero, coulomb_friction=zero))
    for q, _, _ in _states(7, 10, seed=7):
        np.testing.assert_allclose(same.mass(q), base.mass(q), atol=1e-14)
        # M is linear in a link's inertial: the steps base -> 2x -> 3x are equal
        np.testing.assert_allclose(thrice.mass(q) - twice.mass(q), twice.mass(q) - base.mass(q),
                                   atol=1e-12)
        assert np.abs(twice.mass(q) - base.mass(q)).max() > 1e-3


def test_joint_order_of_the_scenario_is_kept() -> None:
    """The scenario may list the joints in another order than the URDF: arrays follow it."""
    order = [6, 0, 3, 1, 5, 2, 4]
    joints = [PANDA_JOINTS[i] for i in order]
    base, perm = panda(), panda(joints=joints)
    for q, v, tau in _states(7, 20, seed=9):
        qp, vp, tp = q[order], v[order], tau[order]
        np.testing.assert_allclose(perm.mass(qp), base.mass(q)[np.ix_(order, order)], atol=1e-13)
        np.testing.assert_allclose(perm.bias(qp, vp), base.bias(q, v)[order], atol=1e-12)
        np.testing.assert_allclose(perm.forward(qp, vp, tp), base.forward(q, v, tau)[order],
                                   atol=1e-10)
        qa, va = perm.integrate(qp, vp, tp, 0.0, 1e-3, 10, np.zeros(7), 10.0)
        qb, vb = base.integrate(q, v, tau, 0.0, 1e-3, 10, np.zeros(7), 10.0)
        np.testing.assert_allclose(qa, qb[order], atol=1e-13)
        np.testing.assert_allclose(va, vb[order], atol=1e-11)


def test_fewer_joints_lock_the_others() -> None:
    """Joints left out are locked at 0 (or the limit nearest to it): joint 4 of the Panda at
    its upper limit -0.0698, so the 6-joint model is the 7-joint one at q4 = -0.0698."""
    joints = [j for j in PANDA_JOINTS if j != "panda_joint4"]
    six, seven = panda(joints=joints), panda()
    rng = np.random.default_rng(11)
    for _ in range(10):
        q6 = rng.uniform(-1, 1, 6)
        q7 = np.insert(q6, 3, -0.0698)
        keep = [0, 1, 2, 4, 5, 6]
        np.testing.assert_allclose(six.mass(q6), seven.mass(q7)[np.ix_(keep, keep)], atol=1e-12)
        np.testing.assert_allclose(six.gravity(q6), seven.gravity(q7)[keep], atol=1e-10)


def test_robot_description_text_equals_the_file(tmp_path: Path) -> None:
    text = resolve_package_uri(PANDA_URI).read_text()
    flat = {"urdf_path": "", "robot_description": text, "joints": PANDA_JOINTS}
    p = validate_node("ftc_controller", dict(flat, **{
        "reference.amplitude": [0.1] * 7, "reference.offset": [0.0, 0.0, 0.0, -1.5, 0.0, 1.5, 0.0],
        "reference.phase": [0.0] * 7}))
    assert p["max_effort"] == [87.0] * 4 + [12.0] * 3   # from the URDF
    assert p["nominal_model.viscous_friction"] == [0.0] * 7
    local = tmp_path / "robot.urdf"
    local.write_text(text)
    assert resolve_urdf_path("robot.urdf", [tmp_path]) == local.resolve()
    assert resolve_urdf_path(str(local)) == local.resolve()


# --- bad input: each refused at start, with a message naming it ------------------------------

_GOOD_LINK = '<link name="{n}"><inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ' \
             'ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>'


def _urdf(joint_type: str = "revolute", extra: str = "", inertia: str = "0.01",
          limit: str = '<limit lower="-3" upper="3" effort="10" velocity="2"/>') -> str:
    return (f'<robot name="r"><link name="base"/>{_GOOD_LINK.format(n="l1")}'
            f'<link name="l2"><inertial><mass value="1"/><inertia ixx="{inertia}" ixy="0" '
            'ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>'
            f'<joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>'
            f'<axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="10" velocity="2"/></joint>'
            f'<joint name="j2" type="{joint_type}"><parent link="l1"/><child link="l2"/>'
            f'<origin xyz="0.3 0 0"/><axis xyz="0 1 0"/>{limit}</joint>{extra}</robot>')


BAD = [
    # (what, URDF text, joints, changes, parameter named, words in the message)
    ("not XML", "<robot><link", ["j1"], {}, "robot_description", "not valid XML"),
    ("not a robot", "<sdf version='1.6'/>", ["j1"], {}, "robot_description", "<robot>"),
    ("revolute without limits", _urdf(limit=""), ["j1", "j2"], {}, "robot_description",
     "'j2' has no <limit>"),
    ("unknown joint", _urdf(), ["j1", "elbow"], {}, "joints", "'elbow' is not"),
    ("fixed joint", _urdf("fixed", limit=""), ["j1", "j2"], {}, "joints", "'j2' is fixed"),
    ("prismatic joint", _urdf("prismatic"), ["j1", "j2"], {}, "joints", "'j2' of robot_description is prismatic"),
    ("floating joint", _urdf(extra='<link name="x"/><joint name="fly" type="floating">'
                                   '<parent link="l2"/><child link="x"/></joint>'),
     ["j1"], {}, "robot_description", "'fly' is floating"),
    ("non-finite inertia in the URDF", _urdf(inertia="nan"), ["j1", "j2"], {},
     "robot_description", "link 'l2'"),
    ("payload on a missing link", _urdf(), ["j1", "j2"],
     {"payload_link": "gripper", "payload": Inertial(1.0)}, "model.payload.link", "'gripper'"),
    ("payload with a non-finite inertia", _urdf(), ["j1", "j2"],
     {"payload_link": "l2", "payload": Inertial(1.0, (0, 0, 0), (math.inf, 0, 0, 1, 0, 1))},
     "model.payload", "finite"),
    ("payload of negative mass", _urdf(), ["j1", "j2"],
     {"payload_link": "l2", "payload": Inertial(-1.0)}, "model.payload", "mass > 0"),
    ("scaled link that is not there", _urdf(), ["j1", "j2"],
     {"links": ("l9",), "mass_scale": (2.0,)}, "model.links.names", "'l9'"),
    ("inertia that is not PSD", _urdf(), ["j1", "j2"],
     {"links": ("l2",), "inertials": (Inertial(1.0, (0, 0, 0), (1, 0, 0, -1, 0, 1)),)},
     "model.links.inertial", "positive semi-definite"),
    ("a joint that moves no mass", _urdf(extra=""), ["j1", "j2"],
     {"links": ("l2",), "inertials": (Inertial(0.0),)}, "model", "not positive definite"),
]


@pytest.mark.parametrize("what,text,joints,changes,name,words", BAD, ids=[b[0] for b in BAD])
def test_bad_models_are_refused_naming_the_culprit(what: str, text: str, joints: list[str],
                                                   changes: dict, name: str, words: str) -> None:
    zero = (0.0,) * len(joints)
    with pytest.raises(FtcParameterError) as info:
        build_urdf_model(text, "robot_description", joints,
                         ModelChanges(viscous_friction=zero, coulomb_friction=zero, **changes),
                         what="robot_description")
    assert info.value.name == name, str(info.value)
    assert words in str(info.value), str(info.value)


def test_continuous_joints_become_revolute() -> None:
    """A continuous joint (two configuration values in Pinocchio) is one angle here, with the
    same dynamics as a revolute joint without limits."""
    cont = _urdf("continuous", limit='<limit effort="5" velocity="3"/>')
    rev = _urdf("revolute", limit='<limit lower="-1e10" upper="1e10" effort="5" velocity="3"/>')
    zero = (0.0, 0.0)
    a = build_urdf_model(cont, "c", ["j1", "j2"], ModelChanges(viscous_friction=zero,
                                                                coulomb_friction=zero))
    b = build_urdf_model(rev, "r", ["j1", "j2"], ModelChanges(viscous_friction=zero,
                                                               coulomb_friction=zero))
    assert a.effort_limit[1] == 5.0 and a.lower[1] == -math.inf
    for q, v, tau in _states(2, 20):
        np.testing.assert_array_equal(a.mass(q), b.mass(q))
        np.testing.assert_array_equal(a.forward(q, v, tau), b.forward(q, v, tau))


PARAM_BAD = [
    ({"urdf_path": "no_such_robot.urdf"}, "urdf_path", "no URDF file"),
    ({"urdf_path": "package://no_such_package/robot.urdf"}, "urdf_path", "not found"),
    ({"urdf_path": "package://example-robot-data/robots/none.urdf"}, "urdf_path", "no file"),
    ({"urdf_path": "two_link.urdf", "robot_description": "<robot/>"}, "robot_description",
     "not both"),
    ({"urdf_path": "two_link.urdf", "joints": ["joint1", "joint3"]}, "joints", "'joint3'"),
    ({"urdf_path": "two_link.urdf", "model.payload.link": "link3", "model.payload.mass": 1.0},
     "model.payload.link", "'link3'"),
    ({"urdf_path": "two_link.urdf", "model.payload.link": "link2", "model.payload.mass": 1.0,
      "model.payload.inertia": [float("nan"), 0.0, 0.0, 1.0, 0.0, 1.0]},
     "model.payload.inertia", "finite"),
    ({"urdf_path": "two_link.urdf", "model.links.names": ["link2"],
      "model.links.inertial": [1.0, 0.0]}, "model.links.inertial", "10 values"),
    ({"model.payload.link": "link2", "model.payload.mass": 1.0}, "model.payload.link",
     "need a URDF model"),
    ({"joints": ["a", "b", "c"]}, "joints", "give its URDF"),
]


@pytest.mark.parametrize("values,name,words", PARAM_BAD, ids=[b[1] + ":" + b[2] for b in PARAM_BAD])
def test_bad_parameters_are_refused_naming_them(values: dict, name: str, words: str) -> None:
    with pytest.raises(FtcParameterError) as info:
        validate_node("plant_simulator", values, [config_dir()])
    assert info.value.name == name, str(info.value)
    assert words in str(info.value), str(info.value)
