"""The plant on MuJoCo: dynamics this package did not write, from a URDF or an MJCF file.

A :class:`MujocoArm` is a plant model (:class:`ftc_control.core.simulation.closed_loop.PlantModel`)
whose time integration, inertia, bias forces, joint damping, dry friction, joint limits and
contacts are MuJoCo's. It is built from

- the scenario's URDF (``urdf_path`` / ``robot_description``), with the model changes of the
  plant's parameter table applied to the URDF text exactly as the native plant applies them
  (:meth:`ftc_control.core.dynamics.urdf.UrdfDocument.apply`: a payload is a rigid body fixed
  to its link), which MuJoCo's URDF importer then merges as Pinocchio does; or
- an MJCF file (``mjcf_path``) as MuJoCo users write them (default classes, ``<include>``,
  meshes, keyframes), the changes applied to MuJoCo's own model description (``MjSpec``).

The rules, each said once in :attr:`MujocoArm.notes` (the node logs them, ``ftc sim`` prints
them):

- **Joints.** The scenario's ``joints`` are picked by name; each must be a hinge. Every other
  joint (a gripper's fingers, a free object) is *held*: its body is welded to its parent at the
  value the joint has in the file's first keyframe (else at its reference position, clipped
  into its range, as the native plant locks a URDF's other joints at 0 or the limit nearest to
  it), and the joint is removed, so the plant does not move it. Its mass moves with the arm.
- **Actuators.** The file's own actuators are switched off (removed): position servos are
  common in MJCF files and would fight the controller. The torque enters as a generalized
  force (``qfrc_applied``) on the named joints, clipped to the joint's force range: the
  joint's ``actuatorfrcrange`` where the file gives one (a URDF's effort limit), else the
  force range of a motor that drove the joint (``forcerange``, or ``ctrlrange`` times the gear
  of a plain motor), else none.
- **Friction, rotor inertia, offset.** From a URDF, the joints' damping and dry friction are
  the parameter table's ``model.viscous_friction`` and ``model.coulomb_friction`` (the URDF's
  ``<dynamics>`` is not read, as on the native plant), the rotor inertia ``model.armature``.
  From an MJCF, the file's ``damping``, ``frictionloss`` and ``armature`` stay and the table's
  values are *added* to them (all default 0, so the file is used as it is). Dry friction is
  MuJoCo's ``frictionloss`` (a constraint with stiction), not the ``sgn`` term of (49);
  ``model.coulomb_velocity`` has no meaning here. ``model.torque_offset`` is subtracted from
  the applied force, as the native plant adds it to h.
- **Geometry** that cannot be loaded (a mesh file that is missing, a format MuJoCo does not
  read, such as COLLADA ``.dae``) is dropped with its geoms; the bodies' inertials stay (a URDF
  states them; an MJCF body that took its mass from a dropped mesh would not, which the
  compiler then refuses). Contacts are computed wherever collision geometry remains.
- **Time.** The period is split into ``substeps`` MuJoCo steps (``timestep: 0``), or into
  steps of the given ``timestep`` (the period must be a whole number of them); ``-1`` takes the
  file's own ``<option timestep>``. The integrator is the file's (MuJoCo's default, semi-implicit
  Euler, for a URDF) unless ``integrator`` names another. The disturbance ``a sin(ω t)`` of
  Section 5 is held over each step at its value at the step's midpoint.
- **Gravity** is the scenario's ``gravity`` parameter (what the controller's model uses too);
  an MJCF file that states another is overridden, and the note says so.

State in, state out: :meth:`MujocoArm.integrate` sets MuJoCo's state from its arguments and
starts its constraint solver cold on every call, so a run does not depend on what was
integrated before (``ftc sim`` and the lockstep node give the same numbers).
MuJoCo's own warning of a diverging integration (bad ``qacc``, after which it would reset the
state to the model's reference pose) is raised as :class:`ftc_control.errors.FtcNumericalError`.
"""
from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ftc_control.core.dynamics.urdf import (ModelChanges, UrdfDocument, resolve_package_uri,
                                            resolve_urdf_path)
from ftc_control.errors import FtcNumericalError, FtcParameterError

#: Integrators a scenario may name (``file``: the model file's own).
INTEGRATORS = ("file", "Euler", "RK4", "implicit", "implicitfast")
#: Mesh formats MuJoCo reads.
MESH_FORMATS = (".stl", ".obj", ".msh")


_QUIET: list[bool] = []


def _mujoco() -> Any:
    try:
        import mujoco
    except ImportError as exc:   # pragma: no cover - pinned in requirements.txt
        raise FtcParameterError("engine", "engine 'mujoco' needs the mujoco package "
                                          f"(pip install mujoco): {exc}") from None
    if not _QUIET:
        # MuJoCo's default handler appends every warning to MUJOCO_LOG.TXT in the working
        # directory; the plant reads the warning counters itself (a diverging integration is
        # raised as FtcNumericalError), so nothing is written there
        mujoco.set_mju_user_warning(lambda _message: None)
        _QUIET.append(True)
    return mujoco


def resolve_mjcf_path(path: str, base_dirs: Sequence[Path | str] = ()) -> Path:
    """An existing file for ``mjcf_path``, found as ``urdf_path`` is
    (:func:`ftc_control.core.dynamics.urdf.resolve_urdf_path`).

    Raises
    ------
    FtcParameterError
        Naming ``mjcf_path`` if no such file exists.
    """
    return resolve_urdf_path(path, base_dirs, what="mjcf_path", kind="MJCF")


@dataclass(frozen=True)
class MujocoSettings:
    """How the plant steps MuJoCo.

    Parameters
    ----------
    period : float
        Control period (s).
    substeps : int
        MuJoCo steps per period when ``timestep`` is 0.
    timestep : float
        0: ``period / substeps``; > 0: this step (s), a whole number of which make a period;
        -1: the model file's own ``<option timestep>``.
    integrator : str
        One of :data:`INTEGRATORS`.
    """

    period: float
    substeps: int = 10
    timestep: float = 0.0
    integrator: str = "file"


@dataclass(frozen=True, eq=False)
class MujocoArm:
    """A MuJoCo model of the scenario's joints: the plant's dynamics and integrator.

    Build it with :func:`build_mujoco_model`. Arrays are in the order of :attr:`joints`.

    Attributes
    ----------
    joints : tuple of str
    n_joints : int
    model : mujoco.MjModel
        The compiled model (held joints welded, the file's actuators removed).
    lower, upper : ndarray, shape (n,)
        Joint ranges where the model limits the joint, else -inf / inf (rad).
    velocity_limit : ndarray, shape (n,)
        inf: MuJoCo has none.
    effort_limit : ndarray, shape (n,)
        The force range the applied torque is clipped to (N·m), inf where none.
    hardware : tuple of (str, float or None)
        Every hinge and slide joint of the file, in its order, as a driver reports them: the
        named ones with None, the held ones with the value they are held at.
    notes : tuple of str
        What was done to the file (held joints, actuators, dropped meshes, gravity).
    source : str
        Where the model came from.
    steps_per_period : int
        MuJoCo steps in one full control period.
    """

    model: Any
    joints: tuple[str, ...]
    qadr: np.ndarray
    dadr: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    effort_limit: np.ndarray
    offset: np.ndarray
    hardware: tuple[tuple[str, float | None], ...]
    notes: tuple[str, ...]
    source: str
    steps_per_period: int
    fixed_step: bool
    n_joints: int = field(init=False)
    velocity_limit: np.ndarray = field(init=False)
    _data: Any = field(init=False, repr=False)

    def __post_init__(self) -> None:
        mj = _mujoco()
        n = len(self.joints)
        object.__setattr__(self, "n_joints", n)
        object.__setattr__(self, "velocity_limit", np.full(n, np.inf))
        object.__setattr__(self, "_data", mj.MjData(self.model))

    # --- state in -----------------------------------------------------------------------
    def _set(self, q: np.ndarray, v: np.ndarray, t: float = 0.0) -> Any:
        d = self._data
        d.qpos[self.qadr] = q
        d.qvel[self.dadr] = v
        d.qacc_warmstart[:] = 0.0
        d.qfrc_applied[:] = 0.0
        d.time = t
        return d

    def _forward(self, q: np.ndarray, v: np.ndarray) -> Any:
        d = self._set(np.asarray(q, float), np.asarray(v, float))
        _mujoco().mj_forward(self.model, d)
        return d

    # --- RobotModel ---------------------------------------------------------------------
    def mass(self, q: np.ndarray) -> np.ndarray:
        """M(q) with the rotor inertias (``armature``) on its diagonal, shape (n, n)."""
        mj = _mujoco()
        d = self._forward(q, np.zeros(self.n_joints))
        full = np.zeros((self.model.nv, self.model.nv))
        mj.mj_fullM(self.model, d, full)
        return full[np.ix_(self.dadr, self.dadr)]

    def friction(self, v: np.ndarray) -> np.ndarray:
        """Joint damping plus dry friction as ``frictionloss · sgn(v)``, shape (n,) (N·m).

        MuJoCo's dry friction is a constraint (it holds the joint at rest up to the
        ``frictionloss``); this is its value in motion, for bounds and safe stops.
        """
        v = np.asarray(v, dtype=float)
        damping = self.model.dof_damping[self.dadr]
        return damping * v + self.model.dof_frictionloss[self.dadr] * np.sign(v)

    def bias(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """h(q, v) = C(q, v) v + G(q) + friction + τ_o, shape (n,) (N·m)."""
        d = self._forward(q, v)
        return np.asarray(d.qfrc_bias[self.dadr]) + self.friction(v) + self.offset

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """G(q), shape (n,) (N·m)."""
        d = self._forward(q, np.zeros(self.n_joints))
        return np.asarray(d.qfrc_bias[self.dadr]).copy()

    def forward(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """q̈ = M(q)^-1 (τ - h(q, v)), shape (n,), without constraints (rad/s²)."""
        return np.linalg.solve(self.mass(q), np.asarray(tau, float) - self.bias(q, v))

    def inverse(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """τ = M(q) a + h(q, v), shape (n,) (N·m)."""
        return self.mass(q) @ np.asarray(a, float) + self.bias(q, v)

    def kinetic_energy(self, q: np.ndarray, v: np.ndarray) -> float:
        """½ q̇ᵀ M(q) q̇ (J), rotors included."""
        v = np.asarray(v, float)
        return float(0.5 * v @ self.mass(q) @ v)

    def potential_energy(self, q: np.ndarray) -> float:
        """Gravitational potential energy (J), MuJoCo's ``energy[0]`` (zero at the world's
        origin height)."""
        mj = _mujoco()
        d = self._set(np.asarray(q, float), np.zeros(self.n_joints))
        mj.mj_kinematics(self.model, d)
        mj.mj_comPos(self.model, d)
        mj.mj_energyPos(self.model, d)
        return float(d.energy[0])

    # --- the plant's integrator ---------------------------------------------------------
    def integrate(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, t0: float, dt: float,
                  nsub: int, dist_amp: np.ndarray, dist_omega: float
                  ) -> tuple[np.ndarray, np.ndarray]:
        """Integrate ``dt`` seconds from ``t0`` with ``τ`` held (zero-order hold).

        Parameters
        ----------
        q, v : ndarray, shape (n,)
            State at ``t0`` (rad, rad/s).
        tau : ndarray, shape (n,)
            Commanded torque (N·m), clipped to :attr:`effort_limit`.
        t0, dt : float
            Start and length of the interval (s).
        nsub : int
            Steps (``timestep: 0``: the plant scales ``substeps`` to the interval); with a
            fixed MuJoCo step the number of steps is ``round(dt / step)`` instead.
        dist_amp : ndarray, shape (n,)
            Disturbance amplitude a (N·m) of ``a sin(ω t)``, held over each step at its
            midpoint value.
        dist_omega : float
            ω (rad/s).

        Returns
        -------
        (q, v) at ``t0 + dt``.

        Raises
        ------
        FtcNumericalError
            When MuJoCo reports a diverging integration, or the state is not finite.
        """
        mj = _mujoco()
        m = self.model
        if self.fixed_step:
            nsub = max(1, int(round(dt * self.steps_per_period / self._period())))
        h = dt / nsub
        saved = m.opt.timestep
        m.opt.timestep = h
        d = self._set(np.asarray(q, float), np.asarray(v, float), t0)
        applied = np.clip(np.asarray(tau, float), -self.effort_limit, self.effort_limit) \
            - self.offset
        amp = np.asarray(dist_amp, float)
        bad = d.warning[mj.mjtWarning.mjWARN_BADQACC].number
        try:
            if not np.any(amp):
                d.qfrc_applied[self.dadr] = applied
                mj.mj_step(m, d, nsub)
            else:
                for i in range(nsub):
                    d.qfrc_applied[self.dadr] = applied + amp * math.sin(
                        dist_omega * (t0 + (i + 0.5) * h))
                    mj.mj_step(m, d)
        finally:
            m.opt.timestep = saved
        qo = np.array(d.qpos[self.qadr])
        vo = np.array(d.qvel[self.dadr])
        if d.warning[mj.mjtWarning.mjWARN_BADQACC].number != bad or \
                not (np.all(np.isfinite(qo)) and np.all(np.isfinite(vo))):
            raise FtcNumericalError(f"MuJoCo's integration of {self.source} diverged between "
                                    f"t = {t0:.6g} s and {t0 + dt:.6g} s (bad acceleration) "
                                    f"from q = {np.round(q, 4).tolist()} rad, q̇ = "
                                    f"{np.round(v, 4).tolist()} rad/s, τ = "
                                    f"{np.round(tau, 4).tolist()} N·m")
        return qo, vo

    def _period(self) -> float:
        return float(self.model.opt.timestep) * self.steps_per_period

    def contacts(self, q: np.ndarray) -> int:
        """Number of contacts MuJoCo finds at ``q`` (the arm at rest)."""
        d = self._forward(q, np.zeros(self.n_joints))
        return int(d.ncon)


# --- building ---------------------------------------------------------------------------------

def build_mujoco_model(*, joints: Sequence[str], changes: ModelChanges,
                       settings: MujocoSettings, gravity: Sequence[float] = (0.0, 0.0, -9.81),
                       urdf: tuple[str, str, str] | None = None,
                       mjcf_path: str = "") -> MujocoArm:
    """A :class:`MujocoArm` of ``joints`` from an MJCF file or URDF text, ``changes`` applied.

    Parameters
    ----------
    joints : sequence of str
        The scenario's joints (hinges of the model), in its order.
    changes : ModelChanges
        The plant's model changes (payload, links, friction, armature, offset).
    settings : MujocoSettings
    gravity : sequence of 3 floats
        m/s², in the world frame.
    urdf : (text, source, parameter), optional
        The URDF, when the model is built from it.
    mjcf_path : str
        An MJCF file (resolved); when given, it is the model.

    Raises
    ------
    FtcParameterError
        Naming the culprit: an MJCF that does not compile (MuJoCo's message, with the file
        and line), a joint that is not in the model or not a hinge, a change naming a link
        that is not a body, an integrator or timestep that does not fit.
    """
    mj = _mujoco()
    notes: list[str] = []
    n = len(joints)
    _check_joint_terms(changes, n)
    if mjcf_path:
        source, what = mjcf_path, "mjcf_path"
        try:
            spec = mj.MjSpec.from_file(mjcf_path)
        except Exception as exc:  # noqa: BLE001 - MuJoCo raises ValueError with its message
            raise FtcParameterError("mjcf_path", f"MuJoCo could not read {mjcf_path}: "
                                                 f"{_clean(exc)}") from None
        base = Path(mjcf_path).parent
    else:
        if urdf is None:
            raise FtcParameterError("engine", "engine 'mujoco' needs a model: mjcf_path, or "
                                              "urdf_path / robot_description (the two-link arm "
                                              "of (49) is config/two_link.urdf)")
        text, source, what = urdf
        doc = UrdfDocument(text, source, what)
        doc.apply(changes)
        try:
            spec = mj.MjSpec.from_string(ET.tostring(doc.root, encoding="unicode"))
        except Exception as exc:  # noqa: BLE001
            raise FtcParameterError(what, f"MuJoCo could not read the URDF {source}: "
                                          f"{_clean(exc)}") from None
        base = Path(source).parent if Path(source).is_file() else Path.cwd()
    _drop_unloadable_meshes(mj, spec, base, notes)
    # every body of the file as it is written (no fusing of static bodies) while the held
    # joints are welded: a body's new pose is relative to the parent the file gives it
    fuse = spec.compiler.fusestatic
    spec.compiler.fusestatic = False
    original = _compile_dropping_meshes(mj, spec, source, what, notes)
    _check_joints(mj, original, joints, source)
    limits = _force_limits(mj, original, joints)
    hardware, held = _held_values(mj, original, joints, notes)
    _remove_actuators(mj, spec, original, notes)
    _weld_held(mj, spec, original, held, notes)
    if mjcf_path:
        _apply_changes(mj, spec, changes, source, notes)
    spec.compiler.fusestatic = fuse
    _set_joint_terms(spec, joints, changes, from_urdf=not mjcf_path)
    g = np.asarray(gravity, float)
    file_g = np.array(spec.option.gravity, float)
    if mjcf_path and not np.allclose(file_g, g):
        notes.append(f"gravity {file_g.tolist()} of {source} replaced by the scenario's "
                     f"{g.tolist()} m/s² (what the controller's model uses)")
    spec.option.gravity = g
    steps, fixed = _timing(mj, spec, settings, source)
    model = _compile(spec, source, what)
    qadr = np.array([model.jnt_qposadr[model.joint(j).id] for j in joints], dtype=np.int64)
    dadr = np.array([model.jnt_dofadr[model.joint(j).id] for j in joints], dtype=np.int64)
    lower = np.full(n, -np.inf)
    upper = np.full(n, np.inf)
    for i, j in enumerate(joints):
        jid = model.joint(j).id
        if model.jnt_limited[jid]:
            lower[i], upper[i] = model.jnt_range[jid]
    integ = {"EULER": "Euler", "IMPLICIT": "implicit", "IMPLICITFAST": "implicitfast"}.get(
        *(str(mj.mjtIntegrator(model.opt.integrator).name).removeprefix("mjINT_"),) * 2)
    notes.append(f"MuJoCo {mj.__version__}: {integ} integrator, {steps} steps of "
                 f"{model.opt.timestep * 1e3:.4g} ms per period; torque enters as a generalized "
                 f"force on {', '.join(joints)}, clipped to "
                 f"{_fmt_limits(limits)} N·m")
    if model.ngeom:
        notes.append(f"{model.ngeom} geoms: contacts are computed where they collide")
    return MujocoArm(model=model, joints=tuple(joints), qadr=qadr, dadr=dadr, lower=lower,
                     upper=upper, effort_limit=limits,
                     offset=np.array(changes.torque_offset or (0.0,) * n, float),
                     hardware=tuple(hardware), notes=tuple(notes), source=source,
                     steps_per_period=steps, fixed_step=fixed)


def _clean(exc: BaseException) -> str:
    return " ".join(str(exc).split())


def _compile(spec: Any, source: str, what: str) -> Any:
    try:
        return spec.compile()
    except Exception as exc:  # noqa: BLE001 - MuJoCo's compiler raises ValueError
        raise FtcParameterError(what, f"MuJoCo could not compile {source}: "
                                      f"{_clean(exc)}") from None


_ELEMENT = re.compile(r"Element name '([^']*)'")


def _compile_dropping_meshes(mj: Any, spec: Any, source: str, what: str,
                             notes: list[str]) -> Any:
    """Compile; a mesh file MuJoCo cannot decode (a corrupt or truncated file) is dropped
    with its geoms, as a missing one is, and the compile tried again."""
    dropped: list[str] = []
    for _ in range(len(spec.meshes) + 1):
        try:
            model = spec.compile()
        except Exception as exc:  # noqa: BLE001 - MuJoCo's compiler raises ValueError
            text = _clean(exc)
            m = _ELEMENT.search(text)
            mesh = next((me for me in spec.meshes if m and me.name == m.group(1)), None)
            if mesh is None or "decoder" not in text and "mesh" not in text.lower():
                raise FtcParameterError(what, f"MuJoCo could not compile {source}: "
                                              f"{text}") from None
            dropped.append(f"{Path(str(mesh.file)).name} ({text.split(' Element')[0]})")
            for geom in list(spec.geoms):
                if geom.type == mj.mjtGeom.mjGEOM_MESH and geom.meshname == mesh.name:
                    spec.delete(geom)
            spec.delete(mesh)
            continue
        if dropped:
            notes.append(f"dropped {len(dropped)} mesh(es) MuJoCo could not decode with their "
                         f"geoms: {'; '.join(dropped)}; the bodies' inertials stay")
        return model
    raise FtcParameterError(what, f"MuJoCo could not compile {source}")  # pragma: no cover


def _check_joint_terms(changes: ModelChanges, n: int) -> None:
    for name, values, low in (("viscous_friction", changes.viscous_friction, 0.0),
                              ("coulomb_friction", changes.coulomb_friction, 0.0),
                              ("armature", changes.armature or (0.0,) * n, 0.0),
                              ("torque_offset", changes.torque_offset or (0.0,) * n, -math.inf)):
        if len(values) != n or any(not (math.isfinite(x) and x >= low) for x in values):
            raise FtcParameterError(f"{changes.prefix}.{name}", f"expected {n} finite values "
                                                                f"(one per joint), got "
                                                                f"{list(values)}")


def _mesh_file(mesh: Any, spec: Any, base: Path) -> Path | None:
    f = str(mesh.file)
    if not f:
        return None
    if f.startswith("package://"):
        try:
            return resolve_package_uri(f, "mesh")
        except FtcParameterError:
            return Path(f)
    p = Path(f)
    if not p.is_absolute():
        meshdir = Path(str(spec.meshdir)) if spec.meshdir else Path()
        p = (meshdir if meshdir.is_absolute() else base / meshdir) / p
    return p


def _drop_unloadable_meshes(mj: Any, spec: Any, base: Path, notes: list[str]) -> None:
    """Delete meshes MuJoCo cannot load (missing file, unreadable format) with their geoms;
    point the others at absolute paths (a URDF's ``package://`` resolved)."""
    missing: list[str] = []
    unreadable: list[str] = []
    for mesh in list(spec.meshes):
        path = _mesh_file(mesh, spec, base)
        if path is None:
            continue   # a mesh given by its vertices
        if path.suffix.lower() not in MESH_FORMATS:
            unreadable.append(Path(str(mesh.file)).name)
        elif not path.is_file():
            missing.append(str(mesh.file))
        else:
            mesh.file = str(path.resolve())
            continue
        for geom in list(spec.geoms):
            if geom.type == mj.mjtGeom.mjGEOM_MESH and geom.meshname == mesh.name:
                spec.delete(geom)
        spec.delete(mesh)
    if missing or unreadable:
        parts = []
        if missing:
            parts.append(f"{len(missing)} missing ({', '.join(missing[:4])}"
                         f"{' ...' if len(missing) > 4 else ''})")
        if unreadable:
            parts.append(f"{len(unreadable)} in formats MuJoCo does not read "
                         f"({', '.join(unreadable[:4])}{' ...' if len(unreadable) > 4 else ''})")
        notes.append(f"dropped meshes {' and '.join(parts)} with their geoms: that geometry is "
                     "gone (no contacts, no picture), the bodies' inertials stay")


def _check_joints(mj: Any, model: Any, joints: Sequence[str], source: str) -> None:
    names = [model.joint(i).name for i in range(model.njnt)]
    for j in joints:
        if j not in names:
            raise FtcParameterError("joints", f"joint {j!r} is not in {source} (its joints: "
                                              f"{', '.join(names) or 'none'})")
        kind = mj.mjtJoint(model.jnt_type[model.joint(j).id])
        if kind != mj.mjtJoint.mjJNT_HINGE:
            raise FtcParameterError("joints", f"joint {j!r} of {source} is "
                                              f"{kind.name.removeprefix('mjJNT_').lower()}; "
                                              "ftc_control controls hinge (revolute) joints")


def _force_limits(mj: Any, model: Any, joints: Sequence[str]) -> np.ndarray:
    """Per named joint: its actuatorfrcrange, else the force range of a motor on it."""
    out = np.full(len(joints), np.inf)
    for i, j in enumerate(joints):
        jid = model.joint(j).id
        if model.jnt_actfrclimited[jid]:
            lo, hi = model.jnt_actfrcrange[jid]
            out[i] = min(-lo, hi)
            continue
        for a in range(model.nu):
            if model.actuator_trntype[a] != mj.mjtTrn.mjTRN_JOINT or \
                    model.actuator_trnid[a, 0] != jid:
                continue
            gear = abs(float(model.actuator_gear[a, 0]))
            if model.actuator_forcelimited[a]:
                lo, hi = model.actuator_forcerange[a]
                out[i] = min(out[i], gear * min(-lo, hi))
            elif model.actuator_ctrllimited[a] and \
                    model.actuator_biastype[a] == mj.mjtBias.mjBIAS_NONE and \
                    model.actuator_gaintype[a] == mj.mjtGain.mjGAIN_FIXED:
                lo, hi = model.actuator_ctrlrange[a]
                out[i] = min(out[i], gear * abs(model.actuator_gainprm[a, 0]) * min(-lo, hi))
    return out


def _held_values(mj: Any, model: Any, joints: Sequence[str], notes: list[str]
                 ) -> tuple[list[tuple[str, float | None]], dict[int, np.ndarray]]:
    """The value each joint that is not named is held at: the first keyframe's, else its
    reference position clipped into its range."""
    keep = set(joints)
    qpos = np.array(model.key_qpos[0] if model.nkey else model.qpos0, float)
    hardware: list[tuple[str, float | None]] = []
    held: dict[int, np.ndarray] = {}
    said = []
    for jid in range(model.njnt):
        name = model.joint(jid).name
        kind = mj.mjtJoint(model.jnt_type[jid])
        adr = model.jnt_qposadr[jid]
        width = {mj.mjtJoint.mjJNT_FREE: 7, mj.mjtJoint.mjJNT_BALL: 4}.get(kind, 1)
        if name in keep:
            hardware.append((name, None))
            continue
        value = qpos[adr:adr + width].copy()
        if width == 1 and model.jnt_limited[jid]:
            lo, hi = model.jnt_range[jid]
            value[0] = min(max(value[0], lo), hi)
        held[jid] = value
        if width == 1:
            hardware.append((name, float(value[0])))
            said.append(f"{name or f'joint {jid}'} at {value[0]:.4g}")
        else:
            said.append(f"{name or f'joint {jid}'} ({kind.name.removeprefix('mjJNT_').lower()})")
    if said:
        where = "the file's first keyframe" if model.nkey else "their reference positions"
        notes.append(f"held joints (not in joints): {', '.join(said)}, welded to their parents "
                     f"at {where}; the plant does not move them")
    return hardware, held


def _remove_actuators(mj: Any, spec: Any, model: Any, notes: list[str]) -> None:
    if not model.nu:
        return
    kinds = sorted({_actuator_kind(mj, model, a) for a in range(model.nu)})
    for act in list(spec.actuators):
        spec.delete(act)
    notes.append(f"the file's {model.nu} actuators ({', '.join(kinds)}) are switched off: the "
                 "controller's torque is the only drive")


def _actuator_kind(mj: Any, model: Any, a: int) -> str:
    if model.actuator_biastype[a] == mj.mjtBias.mjBIAS_AFFINE:
        return "position/velocity servos"
    return "motors" if model.actuator_gaintype[a] == mj.mjtGain.mjGAIN_FIXED else "others"


def _weld_held(mj: Any, spec: Any, model: Any, held: dict[int, np.ndarray],
               notes: list[str]) -> None:
    """Weld each held joint's body to its parent at the held value and remove the joint
    (and equality constraints or tendons that name it)."""
    if not held:
        return
    data = mj.MjData(model)
    qpos = np.array(model.key_qpos[0] if model.nkey else model.qpos0, float)
    for jid, value in held.items():
        adr = model.jnt_qposadr[jid]
        qpos[adr:adr + value.size] = value
    data.qpos[:] = qpos
    mj.mj_kinematics(model, data)
    bodies = {int(model.jnt_bodyid[j]) for j in held}
    for b in bodies:
        mine = [j for j in range(model.njnt) if model.jnt_bodyid[j] == b]
        if any(j not in held for j in mine):
            raise FtcParameterError("joints", f"body {model.body(b).name!r} carries named and "
                                              "other joints: name all of its joints or none")
        parent = int(model.body_parentid[b])
        Rp = data.xmat[parent].reshape(3, 3)
        R = data.xmat[b].reshape(3, 3)
        pos = Rp.T @ (data.xpos[b] - data.xpos[parent])
        quat = np.zeros(4)
        mj.mju_mat2Quat(quat, (Rp.T @ R).reshape(9))
        body = spec.body(model.body(b).name) if model.body(b).name else None
        if body is None:
            raise FtcParameterError("joints", f"body {b} with a held joint has no name: name it "
                                              "in the file")
        body.pos = pos
        body.quat = quat
        body.alt.type = mj.mjtOrientation.mjORIENTATION_QUAT   # the quaternion, not an euler
    names = {model.joint(j).name for j in held}
    for eq in list(spec.equalities):
        if eq.name1 in names or eq.name2 in names:
            spec.delete(eq)
            notes.append(f"equality constraint {eq.name or eq.name1!r} on a held joint removed")
    for joint in list(spec.joints):
        if joint.name in names:
            spec.delete(joint)
    unnamed = [j for j in held if not model.joint(j).name]
    if unnamed:
        raise FtcParameterError("joints", f"{len(unnamed)} joints that are not in joints have "
                                          "no name: name them in the file")


def _apply_changes(mj: Any, spec: Any, changes: ModelChanges, source: str,
                   notes: list[str]) -> None:
    """Payload and link changes on an MJCF's bodies (a URDF's go through its text)."""
    p = changes.prefix
    if changes.empty:
        return
    model = spec.compile()
    names = [model.body(i).name for i in range(model.nbody)]

    def body_of(link: str, what: str) -> Any:
        if link not in names:
            raise FtcParameterError(what, f"no body {link!r} in {source} (bodies: "
                                          f"{', '.join(n for n in names if n)})")
        return spec.body(link)

    for i, link in enumerate(changes.links):
        body = body_of(link, f"{p}.links.names")
        bid = names.index(link)
        ms = changes.mass_scale[i] if changes.mass_scale else 1.0
        js = changes.inertia_scale[i] if changes.inertia_scale else 1.0
        if changes.inertials:
            new = changes.inertials[i]
            body.mass = new.mass
            body.ipos = list(new.com)
            ixx, ixy, ixz, iyy, iyz, izz = new.inertia
            body.fullinertia = [ixx, iyy, izz, ixy, ixz, iyz]
            body.explicitinertial = True
            mass = new.mass
        else:
            mass = float(model.body_mass[bid])
            body.mass = mass
            body.ipos = model.body_ipos[bid].copy()
            body.iquat = model.body_iquat[bid].copy()
            body.inertia = model.body_inertia[bid].copy()
            body.fullinertia = [np.nan] * 6
            body.explicitinertial = True
        body.mass = mass * ms
        if changes.inertials:
            body.fullinertia = [js * x for x in body.fullinertia]
        else:
            body.inertia = [js * x for x in body.inertia]
    if changes.payload_link:
        parent = body_of(changes.payload_link, f"{p}.payload.link")
        assert changes.payload is not None
        pay = parent.add_body(name="ftc_payload")
        pay.mass = changes.payload.mass
        pay.ipos = list(changes.payload.com)
        ixx, ixy, ixz, iyy, iyz, izz = changes.payload.inertia
        pay.fullinertia = [ixx, iyy, izz, ixy, ixz, iyz]
        pay.explicitinertial = True
        notes.append(f"payload of {changes.payload.mass:g} kg fixed to body "
                     f"{changes.payload_link!r}")


def _set_joint_terms(spec: Any, joints: Sequence[str], changes: ModelChanges, *,
                     from_urdf: bool) -> None:
    """Damping, dry friction and rotor inertia of the named joints: the table's values (a
    URDF), or the file's plus the table's (an MJCF)."""
    n = len(joints)
    arm = changes.armature or (0.0,) * n
    for i, name in enumerate(joints):
        j = spec.joint(name)
        damping = np.array(j.damping, float).reshape(-1)
        if from_urdf:
            damping[:] = 0.0
            j.frictionloss = 0.0
            j.armature = 0.0
        damping[0] += changes.viscous_friction[i]
        j.damping = damping if damping.size > 1 else float(damping[0])
        j.frictionloss = float(j.frictionloss) + changes.coulomb_friction[i]
        j.armature = float(j.armature) + arm[i]


def _timing(mj: Any, spec: Any, settings: MujocoSettings, source: str) -> tuple[int, bool]:
    """Steps per period and whether the step is fixed (not scaled by ``substeps``)."""
    if settings.integrator != "file":
        if settings.integrator not in INTEGRATORS:
            raise FtcParameterError("mujoco.integrator", f"expected one of "
                                                         f"{', '.join(INTEGRATORS)}, got "
                                                         f"{settings.integrator!r}")
        key = {"Euler": "mjINT_EULER", "RK4": "mjINT_RK4", "implicit": "mjINT_IMPLICIT",
               "implicitfast": "mjINT_IMPLICITFAST"}[settings.integrator]
        spec.option.integrator = getattr(mj.mjtIntegrator, key)
    if settings.timestep == 0.0:
        spec.option.timestep = settings.period / settings.substeps
        return settings.substeps, False
    step = float(spec.option.timestep) if settings.timestep < 0 else float(settings.timestep)
    if not (math.isfinite(step) and step > 0):
        raise FtcParameterError("mujoco.timestep", f"expected 0, -1 or a step > 0 s, got "
                                                   f"{settings.timestep!r}")
    ratio = settings.period / step
    steps = int(round(ratio))
    if steps < 1 or abs(ratio - steps) > 1e-6 * ratio:
        what = f"the file's timestep {step:g} s of {source}" if settings.timestep < 0 else \
            f"mujoco.timestep {step:g} s"
        raise FtcParameterError("mujoco.timestep", f"{what} does not divide the control "
                                                   f"period {settings.period:g} s into whole "
                                                   "steps")
    spec.option.timestep = settings.period / steps
    return steps, True


def _fmt_limits(limits: np.ndarray) -> str:
    return "[" + ", ".join("none" if not np.isfinite(x) else f"{x:g}" for x in limits) + "]"
