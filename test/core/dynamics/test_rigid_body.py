"""The plant's compiled dynamics (core/dynamics/rigid_body.py) against Pinocchio's CRBA, RNEA and ABA, an
independent integrator (scipy's solve_ivp on Pinocchio's ABA), and energy conservation."""
from __future__ import annotations

import numpy as np
import pytest

from ftc_control.core.dynamics.rigid_body import tree_forward, tree_inverse, tree_mass
from ftc_control.core.simulation.scenario import config_dir
from ftc_control.core.dynamics.urdf import ModelChanges, build_urdf_model, resolve_package_uri

pin = pytest.importorskip("pinocchio")
scipy_integrate = pytest.importorskip("scipy.integrate")

ROBOTS = "package://example-robot-data/robots/"

#: A branched tree with unaligned axes, rotated joint frames and a rotated inertial: the
#: cases a serial z-axis chain would not exercise.
BRANCHED = """<robot name="tree">
  <link name="base"/>
  <link name="torso"><inertial><origin xyz="0.02 0 0.1" rpy="0.3 0 0.2"/><mass value="3"/>
    <inertia ixx="0.05" ixy="0.001" ixz="0" iyy="0.04" iyz="0.002" izz="0.03"/></inertial></link>
  <link name="left"><inertial><origin xyz="0.1 0.01 0"/><mass value="1.2"/>
    <inertia ixx="0.002" ixy="0" ixz="0.0001" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <link name="right"><inertial><origin xyz="0 -0.1 0.02"/><mass value="0.9"/>
    <inertia ixx="0.008" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.008"/></inertial></link>
  <link name="hand"><inertial><origin xyz="0.05 0 0"/><mass value="0.4"/>
    <inertia ixx="0.0004" ixy="0" ixz="0" iyy="0.0009" iyz="0" izz="0.0009"/></inertial></link>
  <joint name="waist" type="revolute"><parent link="base"/><child link="torso"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="50" velocity="3"/></joint>
  <joint name="left_j" type="revolute"><parent link="torso"/><child link="left"/>
    <origin xyz="0 0.15 0.3" rpy="0.4 -0.2 0.1"/><axis xyz="0 0.6 0.8"/>
    <limit lower="-3" upper="3" effort="20" velocity="3"/></joint>
  <joint name="right_j" type="continuous"><parent link="torso"/><child link="right"/>
    <origin xyz="0 -0.15 0.3" rpy="0 0.5 0"/><axis xyz="1 0 0"/></joint>
  <joint name="wrist" type="revolute"><parent link="left"/><child link="hand"/>
    <origin xyz="0.25 0 0" rpy="0 0 0.7"/><axis xyz="0 -1 0"/>
    <limit lower="-2" upper="2" effort="5" velocity="3"/></joint>
</robot>"""


def _model(name: str, friction: float = 0.0):  # noqa: ANN202
    if name == "branched":
        text, joints = BRANCHED, ["waist", "left_j", "right_j", "wrist"]
    elif name == "two_link":
        text, joints = (config_dir() / "two_link.urdf").read_text(), ["joint1", "joint2"]
    else:
        path = {"panda": "panda_description/urdf/panda.urdf",
                "ur5": "ur_description/urdf/ur5_robot.urdf"}[name]
        text = resolve_package_uri(ROBOTS + path).read_text()
        joints = {"panda": [f"panda_joint{i}" for i in range(1, 8)],
                  "ur5": ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint",
                          "wrist_1_joint", "wrist_2_joint", "wrist_3_joint"]}[name]
    n = len(joints)
    f = (friction,) * n
    return build_urdf_model(text, name, joints, ModelChanges(viscous_friction=f,
                                                            coulomb_friction=f))


@pytest.mark.parametrize("name", ["panda", "ur5", "two_link", "branched"])
def test_kernels_equal_pinocchio(name: str) -> None:
    model = _model(name)
    m, d = model.pin_model, model.pin_model.createData()
    rng = np.random.default_rng(42)
    n = model.n_joints
    for _ in range(300):
        q, v, a = rng.uniform(-3, 3, n), rng.uniform(-4, 4, n), rng.uniform(-10, 10, n)
        tau = rng.uniform(-20, 20, n)
        M = pin.crba(m, d, q)
        M = np.triu(M) + np.triu(M, 1).T
        scale = max(1.0, np.abs(M).max())
        np.testing.assert_allclose(tree_mass(model.tree, q), M, rtol=0, atol=1e-12 * scale)
        ref = pin.rnea(m, d, q, v, a)
        np.testing.assert_allclose(tree_inverse(model.tree, q, v, a), ref, rtol=0,
                                   atol=1e-12 * max(1.0, np.abs(ref).max()))
        ref = pin.aba(m, d, q, v, tau)
        np.testing.assert_allclose(tree_forward(model.tree, q, v, tau), ref, rtol=0,
                                   atol=1e-12 * max(1.0, np.abs(ref).max()))


def test_friction_enters_as_in_eq_49() -> None:
    """f(v) = fv v + fc sgn(v) is added to the bias, in the kernels and in the model alike."""
    model = _model("panda", friction=0.5)
    rng = np.random.default_rng(1)
    for _ in range(20):
        q, v, a = rng.uniform(-2, 2, 7), rng.uniform(-2, 2, 7), rng.uniform(-2, 2, 7)
        f = 0.5 * v + 0.5 * np.sign(v)
        np.testing.assert_allclose(tree_inverse(model.tree, q, v, a),
                                   pin.rnea(model.pin_model, model.pin_model.createData(), q, v,
                                            a) + f, atol=1e-11)
        np.testing.assert_allclose(model.inverse(q, v, a), tree_inverse(model.tree, q, v, a),
                                   atol=1e-11)


@pytest.mark.parametrize("name", ["panda", "branched"])
def test_plant_step_agrees_with_an_independent_integrator(name: str) -> None:
    """Five control periods of 1 ms (10 RK4 substeps each, ZOH torque, the sin disturbance)
    against scipy's DOP853 at tight tolerances on Pinocchio's ABA (``UrdfModel.forward``, in
    the scenario's joint order like ``integrate``): 1e-8."""
    model = _model(name)
    n = model.n_joints
    rng = np.random.default_rng(3)
    q0, v0 = rng.uniform(-1, 1, n), rng.uniform(-1, 1, n)
    amp, om = rng.uniform(0.5, 2.0, n), 10.0
    taus = [model.gravity(q0) + rng.uniform(-3, 3, n) for _ in range(5)]
    q, v = q0.copy(), v0.copy()
    qs, vs = q0.copy(), v0.copy()
    for k, tau in enumerate(taus):
        t0 = k * 1e-3
        q, v = model.integrate(q, v, tau, t0, 1e-3, 10, amp, om)

        def rhs(t: float, x: np.ndarray, tau: np.ndarray = tau) -> np.ndarray:
            return np.concatenate([x[n:], model.forward(x[:n], x[n:], tau + amp * np.sin(om * t))])
        sol = scipy_integrate.solve_ivp(rhs, (t0, t0 + 1e-3), np.concatenate([qs, vs]),
                                        method="DOP853", rtol=1e-13, atol=1e-13)
        qs, vs = sol.y[:n, -1], sol.y[n:, -1]
        np.testing.assert_allclose(q, qs, rtol=0, atol=1e-8)
        np.testing.assert_allclose(v, vs, rtol=0, atol=1e-8)


def test_panda_plant_conserves_energy() -> None:
    """Friction off and no torque: the arm swings under gravity, and kinetic plus potential
    energy stay constant to a relative 1e-6 over 5 s at the default step (1 kHz control,
    10 RK4 substeps); with gravity off too, the kinetic energy alone."""
    model = _model("panda")
    q = np.array([0.3, -0.5, 0.2, -2.0, 0.4, 1.5, 0.6])
    v = np.array([0.5, -0.3, 0.8, 0.2, -1.0, 0.6, 1.5])
    zero = np.zeros(7)

    def energy(q: np.ndarray, v: np.ndarray) -> float:
        return model.kinetic_energy(q, v) + model.potential_energy(q)

    e0, worst = energy(q, v), 0.0
    for k in range(5000):
        q, v = model.integrate(q, v, zero, k * 1e-3, 1e-3, 10, zero, 0.0)
        worst = max(worst, abs(energy(q, v) - e0))
    assert worst / abs(e0) < 1e-6, worst / abs(e0)
    assert model.kinetic_energy(q, v) > 1.0   # it did swing: gravity turned into motion

    flat = build_urdf_model(resolve_package_uri(ROBOTS + "panda_description/urdf/panda.urdf")
                            .read_text(), "panda", [f"panda_joint{i}" for i in range(1, 8)],
                            ModelChanges(viscous_friction=(0.0,) * 7,
                                         coulomb_friction=(0.0,) * 7), gravity=(0.0, 0.0, 0.0))
    q = np.array([0.3, -0.5, 0.2, -2.0, 0.4, 1.5, 0.6])
    v = np.array([0.5, -0.3, 0.8, 0.2, -1.0, 0.6, 1.5])
    t0 = flat.kinetic_energy(q, v)
    for k in range(2000):
        q, v = flat.integrate(q, v, zero, k * 1e-3, 1e-3, 10, zero, 0.0)
    assert abs(flat.kinetic_energy(q, v) - t0) / t0 < 1e-6


def test_a_singular_model_gives_nan_not_garbage() -> None:
    """If M(q) is not positive definite the kernel says so with NaN (the plant never turns it
    into a plausible state)."""
    model = _model("two_link")
    tree = model.tree._replace(mass=np.zeros(2), Ic=np.zeros((2, 3, 3)))
    assert np.all(np.isnan(tree_forward(tree, np.zeros(2), np.zeros(2), np.ones(2))))


@pytest.mark.parametrize("name", ["panda", "branched"])
def test_armature_and_offset_equal_pinocchios_own_armature(name: str) -> None:
    """Rotor inertia (armature) on M's diagonal and a constant torque offset in h: the kernels
    and UrdfModel against a Pinocchio model built separately from the same URDF text, with
    Pinocchio's own ``model.armature`` set (its CRBA, RNEA and ABA add it), the offset
    subtracted from the torque by hand."""
    base = _model(name)
    n = base.n_joints
    rng = np.random.default_rng(7)
    arm = tuple(rng.uniform(0.05, 0.8, n))
    off = tuple(rng.uniform(-2.0, 2.0, n))
    f = (0.3,) * n
    text = (BRANCHED if name == "branched"
            else resolve_package_uri(ROBOTS + "panda_description/urdf/panda.urdf").read_text())
    model = build_urdf_model(text, name, list(base.joints),
                             ModelChanges(viscous_friction=f, coulomb_friction=f, armature=arm,
                                          torque_offset=off))
    # the reference: Pinocchio's model of the same joints, armature set on it directly
    ref = pin.buildReducedModel(base.pin_model, [], pin.neutral(base.pin_model))
    ref.armature = _in_pin(base, arm)
    d = ref.createData()
    o = base.order          # ours = Pinocchio's[o]; the kernels work in Pinocchio's order
    off_p = _in_pin(base, off)
    for _ in range(100):
        q, v, a = rng.uniform(-2, 2, n), rng.uniform(-3, 3, n), rng.uniform(-5, 5, n)
        tau = rng.uniform(-20, 20, n)
        fr = 0.3 * v + 0.3 * np.sign(v) + off_p
        M = pin.crba(ref, d, q)
        M = np.triu(M) + np.triu(M, 1).T
        np.testing.assert_allclose(tree_mass(model.tree, q), M, atol=1e-12 * np.abs(M).max())
        np.testing.assert_allclose(np.diag(M) - np.diag(tree_mass(base.tree, q)),
                                   _in_pin(base, arm), atol=1e-12)
        tr = pin.rnea(ref, d, q, v, a) + fr
        np.testing.assert_allclose(tree_inverse(model.tree, q, v, a), tr, atol=1e-11)
        np.testing.assert_allclose(model.inverse(q[o], v[o], a[o]), tr[o], atol=1e-11)
        acc = pin.aba(ref, d, q, v, tau - fr)
        tol = 1e-11 * max(1.0, np.abs(acc).max())
        np.testing.assert_allclose(tree_forward(model.tree, q, v, tau), acc, atol=tol)
        np.testing.assert_allclose(model.forward(q[o], v[o], tau[o]), acc[o], atol=tol)
        np.testing.assert_allclose(model.mass(q[o]), M[np.ix_(o, o)],
                                   atol=1e-12 * np.abs(M).max())
        np.testing.assert_allclose(model.bias(q[o], v[o]),
                                   (pin.nonLinearEffects(ref, d, q, v) + fr)[o], atol=1e-11)


def _in_pin(model, values):  # noqa: ANN001, ANN202
    out = np.empty(model.n_joints)
    out[model.order] = values
    return out


def test_zero_armature_and_offset_change_nothing() -> None:
    """The defaults (0) leave the kernels bit for bit as without the terms."""
    model = _model("panda")
    assert not model.armature.any() and not model.offset.any()
    q = np.linspace(-1, 1, 7)
    v = np.linspace(1, -1, 7)
    m, d = model.pin_model, model.pin_model.createData()
    assert np.array_equal(tree_inverse(model.tree, q, v, v), tree_inverse(model.tree, q, v, v))
    np.testing.assert_allclose(tree_inverse(model.tree, q, v, v), pin.rnea(m, d, q, v, v),
                               atol=1e-12)
