"""The plant on MuJoCo (core/dynamics/mujoco_model.py) against the native plant and (49).

Cross-checks: the same model, rotor inertia and viscous friction, no limit reached, the same
torque sequence (gravity compensation plus a sine, 2 s): MuJoCo's RK4 and the native RK4
agree to 1e-6 rad, on the Panda (MuJoCo's model from the URDF) and on the paper's two-link
arm (MuJoCo's from config/two_link.xml, a hand-written MJCF, against the closed form of (49)).
The rules of the file's reading (held joints, actuators, meshes, keyframes, force limits,
model changes) and the refusals, each with its culprit.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from ftc_control.core.dynamics.mujoco_model import MujocoSettings, build_mujoco_model
from ftc_control.core.dynamics.urdf import ModelChanges
from ftc_control.core.simulation.closed_loop import Plant, simulate
from ftc_control.core.simulation.scenario import (build_node_objects, load_scenario_with,
                                                  scenario_path, validate_node)
from ftc_control.errors import FtcNumericalError, FtcParameterError

PANDA = scenario_path("panda_trajectory")
CONFIG = PANDA.parent
QUIET = ["disturbance.amplitude=[0,0,0,0,0,0,0]", "model.coulomb_friction=[0,0,0,0,0,0,0]",
         "model.armature=[0.1,0.1,0.1,0.1,0.1,0.1,0.1]",
         "model.viscous_friction=[1.0,1.0,1.0,1.0,0.5,0.5,0.5]"]


def panda_plants(*mujoco: str) -> tuple[Plant, Plant]:
    """(MuJoCo, native) plants of panda_trajectory with the same armature and damping."""
    common = [f"plant_simulator:{s}" for s in QUIET]
    mj = Plant.from_params(load_scenario_with(PANDA, common + [
        "plant_simulator:engine=mujoco", "plant_simulator:mujoco.integrator=RK4",
        *[f"plant_simulator:{s}" for s in mujoco]]).params["plant_simulator"])
    nat = Plant.from_params(load_scenario_with(PANDA, common).params["plant_simulator"])
    return mj, nat


def drive(mj: Plant, nat: Plant, amp: np.ndarray, seconds: float = 2.0,
          freq: float = 1.0) -> tuple[float, float]:
    """Both plants under the native model's gravity compensation plus a sine; returns the
    largest |q_mujoco - q_native| (rad) and the largest excursion from the start (rad)."""
    sm, sn = mj.init(), nat.init()
    n = sm.q.size
    worst = travel = 0.0
    for k in range(int(round(seconds * 1000))):
        g = nat.arm.gravity(sn.q) if hasattr(nat.arm, "gravity") else 0.0   # (49): none
        tau = g + amp * np.sin(2 * np.pi * freq * k * 1e-3 + np.arange(n))
        sm, sn = mj.step(sm, tau), nat.step(sn, tau)
        worst = max(worst, float(np.max(np.abs(sm.q - sn.q))))
        travel = max(travel, float(np.max(np.abs(sn.q - nat.q0))))
    return worst, travel


def test_panda_mujoco_from_the_urdf_equals_the_native_plant() -> None:
    """Same inertials (MuJoCo merges the hand, the fingers and the payload-free URDF's fixed
    links as Pinocchio does), M(q) and h(q, q̇) to rounding; 2 s of open-loop torque agree to
    1e-6 rad with one MuJoCo RK4 step per period (native: ten)."""
    mj, nat = panda_plants("mujoco.timestep=0.001")
    rng = np.random.default_rng(1)
    for _ in range(5):
        q = rng.uniform(nat.arm.lower, nat.arm.upper)
        v = rng.normal(size=7)
        np.testing.assert_allclose(mj.arm.mass(q), nat.arm.mass(q), rtol=0, atol=1e-12)
        np.testing.assert_allclose(mj.arm.bias(q, v), nat.arm.bias(q, v), rtol=0, atol=1e-10)
    worst, travel = drive(mj, nat, np.array([1, 1, 1, 1, 0.2, 0.2, 0.2]))
    assert travel > 0.2          # the arm moved, inside its limits
    assert worst <= 1e-6, worst
    assert mj.arm.steps_per_period == 1 and mj.arm.contacts(mj.q0) == 0


def test_two_link_mjcf_equals_the_closed_form_of_49() -> None:
    """config/two_link.xml (default classes from an included file, an OBJ mesh, servos, a
    keyframe) on MuJoCo against the native plant of (49) (config/oftc1.yaml's actual
    parameters, closed-form M, C): M and h to rounding, 2 s of torque to 1e-6 rad."""
    sets = ["plant_simulator:model.coulomb_friction=[0.0,0.0]",
            "plant_simulator:model.armature=[0.02,0.01]",
            "plant_simulator:disturbance.amplitude=[0.0,0.0]"]
    closed = Plant.from_params(load_scenario_with(scenario_path("oftc1"), sets)
                               .params["plant_simulator"])
    mj = Plant.from_params(load_scenario_with(scenario_path("oftc1_urdf"), sets + [
        "plant_simulator:engine=mujoco", "plant_simulator:mjcf_path=two_link.xml",
        "plant_simulator:mujoco.timestep=-1"]).params["plant_simulator"])
    assert mj.arm.steps_per_period == 2                     # the file's 0.5 ms
    assert any("2 actuators (position/velocity servos) are switched off" in n
               for n in mj.arm.notes)
    for q in ([0.0, 0.0], [0.7, -1.2], [-2.0, 2.5]):
        q = np.array(q)
        v = np.array([1.5, -0.8])
        np.testing.assert_allclose(mj.arm.mass(q), closed.arm.mass(q), rtol=0, atol=1e-12)
        np.testing.assert_allclose(mj.arm.bias(q, v), closed.arm.bias(q, v), rtol=0,
                                   atol=1e-12)
    worst, travel = drive(mj, closed, np.array([0.3, 0.1]), freq=0.5)
    assert travel > 0.1
    assert worst <= 1e-6, worst


def test_closed_oftc_loop_on_both_engines_agrees() -> None:
    """OFTC1 (22) + (27), the paper's gains, 2 s, Coulomb friction 0 (MuJoCo's dry friction
    is a constraint, not sgn): the MuJoCo plant (two_link.xml) and the native one give
    trajectories within 1e-5 rad RMS."""
    sets = ["plant_simulator:model.coulomb_friction=[0.0,0.0]"]
    nat = simulate(load_scenario_with(scenario_path("oftc1_urdf"), sets), 2.0)
    mj = simulate(load_scenario_with(scenario_path("oftc1_urdf"), sets + [
        "plant_simulator:engine=mujoco", "plant_simulator:mjcf_path=two_link.xml",
        "plant_simulator:mujoco.integrator=RK4"]), 2.0)
    rms = np.sqrt(np.mean((mj.q - nat.q) ** 2, axis=0))
    assert np.all(rms <= 1e-5), rms
    assert np.all(np.isfinite(mj.tau))


# --------------------------------------------------------------------------- reading a file

GRIPPER_ARM = """<mujoco model="arm_with_gripper">
  <compiler angle="radian" meshdir="meshes" autolimits="true"/>
  <option timestep="0.001"/>
  <default>
    <default class="j"><joint type="hinge" axis="0 0 1" damping="0.5" armature="0.05"/></default>
  </default>
  <asset><mesh name="gone" file="missing.stl"/><mesh name="dae" file="picture.dae"/>
    <mesh name="broken" file="broken.stl"/></asset>
  <worldbody>
    <body name="l1">
      <inertial mass="1" pos="0.1 0 0" diaginertia="0.001 0.01 0.01"/>
      <joint name="j1" class="j" range="-2 2" actuatorfrcrange="-30 30"/>
      <geom type="mesh" mesh="gone" contype="0" conaffinity="0"/>
      <body name="l2" pos="0.2 0 0">
        <inertial mass="0.5" pos="0.1 0 0" diaginertia="0.0005 0.005 0.005"/>
        <joint name="j2" class="j"/>
        <geom type="mesh" mesh="dae" contype="0" conaffinity="0"/>
        <geom type="mesh" mesh="broken" contype="0" conaffinity="0"/>
        <body name="finger" pos="0.2 0 0">
          <inertial mass="0.1" pos="0 0 0" diaginertia="1e-5 1e-5 1e-5"/>
          <joint name="slide" type="slide" axis="1 0 0" range="0 0.04"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="m2" joint="j2" gear="2" ctrlrange="-5 5"/>
    <position name="grip" joint="slide" kp="100"/>
  </actuator>
  <keyframe><key name="home" qpos="0.1 0.2 0.03"/></keyframe>
</mujoco>
"""


def _arm(tmp_path: Path, text: str = GRIPPER_ARM, joints: tuple[str, ...] = ("j1", "j2"),
         **changes: object) -> object:
    path = tmp_path / "arm.xml"
    path.write_text(text)
    (tmp_path / "meshes").mkdir(exist_ok=True)
    (tmp_path / "meshes" / "broken.stl").write_bytes(b"not an STL file")
    n = len(joints)
    ch = ModelChanges(viscous_friction=(0.0,) * n, coulomb_friction=(0.0,) * n, **changes)
    return build_mujoco_model(joints=joints, changes=ch,
                              settings=MujocoSettings(period=0.001, substeps=4),
                              mjcf_path=str(path))


def test_an_mjcf_as_users_write_it(tmp_path: Path) -> None:
    """The finger is held at the keyframe's 0.03 m (welded: not a degree of freedom); the
    missing, the COLLADA and the corrupt meshes are dropped with their geoms (said once); the
    servo and the motor are switched off; the torque limits come from actuatorfrcrange (j1)
    and the motor's gear times its ctrlrange (j2)."""
    arm = _arm(tmp_path)
    notes = "\n".join(arm.notes)
    assert arm.model.nv == 2 and arm.model.nu == 0
    assert arm.hardware == (("j1", None), ("j2", None), ("slide", pytest.approx(0.03)))
    assert "slide at 0.03" in notes and "first keyframe" in notes
    assert "1 missing (missing.stl)" in notes and "picture.dae" in notes
    assert "could not decode" in notes and "broken.stl" in notes
    assert "2 actuators" in notes
    np.testing.assert_allclose(arm.effort_limit, [30.0, 10.0])
    np.testing.assert_allclose(arm.lower, [-2.0, -np.inf])
    # the file's damping and armature stay (the table's are added: 0 here)
    np.testing.assert_allclose(arm.model.dof_damping, [0.5, 0.5])
    np.testing.assert_allclose(arm.model.dof_armature, [0.05, 0.05])
    # the held finger's mass moves with l2: M22 = l2 + finger about j2 + rotor
    finger = 0.1 * (0.2 + 0.03) ** 2
    l2 = 0.005 + 0.5 * 0.1 ** 2
    assert arm.mass(np.zeros(2))[1, 1] == pytest.approx(l2 + finger + 1e-5 + 0.05, rel=1e-9)


def test_the_table_adds_to_the_file_and_changes_the_bodies(tmp_path: Path) -> None:
    """model.* friction and rotor inertia add to the file's; a payload is a body fixed to its
    link; a link's mass scaled; the torque is clipped to the limits."""
    from ftc_control.core.dynamics.urdf import Inertial
    plain = _arm(tmp_path)
    arm = _arm(tmp_path, armature=(0.1, 0.2), payload_link="l2",
               payload=Inertial(0.4, (0.1, 0.0, 0.0), (1e-4, 0, 0, 1e-4, 0, 1e-4)),
               links=("l1",), mass_scale=(2.0,))
    np.testing.assert_allclose(arm.model.dof_armature, [0.15, 0.25])
    q = np.array([0.3, 0.4])
    dm = arm.mass(q) - plain.mass(q)
    # payload 0.4 kg at 0.1 m on l2, l1's mass doubled (1 kg more at 0.1 m)
    m22 = 1e-4 + 0.4 * 0.1 ** 2 + 0.2
    assert dm[1, 1] == pytest.approx(m22, rel=1e-9)
    # on joint 1: the payload 0.1 m out on l2 (0.2 m from joint 1, at angle q2), the extra
    # kilogram of l1 at its centre of mass (mass_scale leaves the inertia about it as it is)
    d11 = (1e-4 + 0.4 * (0.2 ** 2 + 0.1 ** 2 + 2 * 0.2 * 0.1 * math.cos(0.4))) + 0.1 \
        + 1.0 * 0.1 ** 2
    assert dm[0, 0] == pytest.approx(d11, rel=1e-9)
    qo, _ = arm.integrate(q, np.zeros(2), np.array([1e3, 1e3]), 0.0, 0.001, 4, np.zeros(2), 0.0)
    qc, _ = arm.integrate(q, np.zeros(2), np.array([30.0, 10.0]), 0.0, 0.001, 4, np.zeros(2),
                          0.0)
    np.testing.assert_array_equal(qo, qc)


def test_state_in_state_out(tmp_path: Path) -> None:
    """integrate depends on its arguments only: the same call after other calls gives the
    same numbers to the bit."""
    arm = _arm(tmp_path)
    args = (np.array([0.1, -0.3]), np.array([0.5, 0.2]), np.array([1.0, -0.5]), 0.2, 0.001, 4,
            np.array([0.3, 0.1]), 10.0)
    first = arm.integrate(*args)
    arm.integrate(np.array([1.0, 1.0]), np.array([-3.0, 2.0]), np.array([5.0, 5.0]), 1.0,
                  0.001, 4, np.zeros(2), 0.0)
    again = arm.integrate(*args)
    np.testing.assert_array_equal(first[0], again[0])
    np.testing.assert_array_equal(first[1], again[1])


def test_a_diverging_integration_is_an_error_not_a_nan(tmp_path: Path) -> None:
    text = GRIPPER_ARM.replace('actuatorfrcrange="-30 30"', "").replace(
        'ctrlrange="-5 5"', "")
    arm = _arm(tmp_path, text)
    with pytest.raises(FtcNumericalError, match="diverged"):
        arm.integrate(np.zeros(2), np.zeros(2), np.array([1e30, 1e30]), 0.0, 0.001, 4,
                      np.zeros(2), 0.0)


BAD_MODELS = [
    ("does not compile", '<body name="l1">', '<body name="l1" bogus="1">',
     ("j1", "j2"), r"arm\.xml.*bogus"),
    ("joint not in the model", "", "", ("j1", "elbow"), r"joint 'elbow' is not in .*j1, j2, slide"),
    ("joint not a hinge", "", "", ("j1", "slide"), r"joint 'slide' .* is slide"),
]


@pytest.mark.parametrize("old, new, joints, error", [c[1:] for c in BAD_MODELS],
                         ids=[c[0] for c in BAD_MODELS])
def test_bad_models_are_refused_naming_the_culprit(tmp_path: Path, old: str, new: str,
                                                   joints: tuple[str, ...], error: str) -> None:
    text = GRIPPER_ARM.replace(old, new) if old else GRIPPER_ARM
    with pytest.raises(FtcParameterError, match=error):
        _arm(tmp_path, text, joints)


def test_mjcf_line_is_in_the_compile_error(tmp_path: Path) -> None:
    text = GRIPPER_ARM.replace('<body name="l2" pos="0.2 0 0">', '<body name="l2" pos="0.2 0">')
    with pytest.raises(FtcParameterError) as err:
        _arm(tmp_path, text)
    assert "mjcf_path" in str(err.value) and "line" in str(err.value).lower()


def test_plant_parameters_of_the_mujoco_engine(tmp_path: Path) -> None:
    """Through the parameter table: an initial position outside the model's joint ranges, an
    MJCF without engine mujoco, a timestep that does not divide the period, a missing file."""
    base = {"joints": ["j1", "j2"], "engine": "mujoco", "initial_position": [0.0, 0.0],
            "initial_velocity": [0.0, 0.0], "disturbance.amplitude": [0.0, 0.0]}
    (tmp_path / "arm.xml").write_text(GRIPPER_ARM)
    ok = validate_node("plant_simulator", {**base, "mjcf_path": "arm.xml"}, (tmp_path,))
    assert ok["mjcf_path"] == str((tmp_path / "arm.xml").resolve())
    cases = [({"initial_position": [2.5, 0.0]}, "initial_position", "joint limits"),
             ({"engine": "native"}, "mjcf_path", "needs engine 'mujoco'"),
             ({"mujoco.timestep": 0.0003}, "mujoco.timestep", "does not divide"),
             ({"mjcf_path": "nowhere.xml"}, "mjcf_path", "no MJCF file")]
    for change, name, text in cases:
        with pytest.raises(FtcParameterError, match=text) as err:
            validate_node("plant_simulator", {**base, "mjcf_path": "arm.xml", **change},
                          (tmp_path,))
        assert err.value.name == name


def test_plant_model_serves_bounds_and_safe_stops() -> None:
    """The RobotModel side (ftc tune's bounds, the realtime safe stop): inverse(forward) is the
    identity, and the potential energy falls by the work of gravity."""
    sc = load_scenario_with(scenario_path("panda_mujoco"))
    arm = build_node_objects("plant_simulator", sc.params["plant_simulator"])["plant"]
    q = np.asarray(sc.params["plant_simulator"]["initial_position"], float)
    v = np.linspace(-0.5, 0.5, 7)
    tau = np.linspace(-3, 3, 7)
    np.testing.assert_allclose(arm.inverse(q, v, arm.forward(q, v, tau)), tau, atol=1e-9)
    dq = 1e-6 * np.ones(7)
    dv = (arm.potential_energy(q + dq) - arm.potential_energy(q - dq)) / 2
    assert dv == pytest.approx(float(arm.gravity(q) @ dq), rel=1e-5)
    assert CONFIG.is_dir()
