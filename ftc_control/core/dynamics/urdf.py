"""Robot models from a URDF, with Pinocchio: any fixed-base arm with revolute joints.

A :class:`UrdfModel` is a :class:`ftc_control.core.dynamics.model.RobotModel` for the joints a scenario
names, built from URDF text (``robot_description``, as ros2_control and robot_state_publisher
hand it around) or a file (``urdf_path``; ``package://`` URIs resolve through the ament index or
the Python environment). It gives what the controllers and observers need of eq. (10)::

    M(q) q̈ + h(q, q̇) = τ,   h(q, q̇) = C(q, q̇) q̇ + G(q) + f(q̇) + τ_o,
    f_i = fv_i q̇_i + fc_i sgn(q̇_i)

``M`` from Pinocchio's CRBA (with the rotor inertias ``armature`` on its diagonal, Pinocchio's
``model.armature``), ``C q̇ + G`` from its RNEA (``nonLinearEffects``), forward dynamics from its
ABA, per-joint viscous and Coulomb friction (as in (49)) and a constant torque offset ``τ_o``
(``torque_offset``: what a torque sensor or a motor current reads at zero load) from the
parameters; all default 0, and ``ftc identify`` fits them. The
plant's time integration runs in the compiled kernels of :mod:`ftc_control.core.dynamics.rigid_body`.

Model error is declared the way users think of it (:class:`ModelChanges`): an extra payload on
a named link, scaled link masses and inertias, a link's inertial replaced, other friction. The
changes are made to the URDF text (a payload is a rigid body fixed to its link), so Pinocchio
merges them exactly as it merges the URDF's own fixed links. Section 5's "actual versus
estimated parameters" of the two-link arm is the special case ``config/two_link.urdf``.

Joints the scenario does not name (a gripper's fingers) are locked at 0, or at the limit
nearest to 0 (Pinocchio's ``buildReducedModel``). Refused, each with a message naming the
culprit: text that does not parse, a named joint that is missing, fixed, prismatic, planar or
floating, a floating or planar joint anywhere (a fixed base is assumed), a change naming a
link that does not exist, a non-finite or negative mass or inertia, and a model whose M(q) is
not positive definite.
"""
from __future__ import annotations

import math
import site
import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ftc_control.core.dynamics.rigid_body import (Tree, ordered_forward, ordered_inverse,
                                                 tree_rk4)
from ftc_control.errors import FtcParameterError

#: Name of the link a payload becomes in the edited URDF.
PAYLOAD_LINK = "ftc_payload"
#: Joint types a scenario's joints may have (a continuous joint is a revolute without limits).
REVOLUTE = ("revolute", "continuous")
_BASE_FORBIDDEN = ("floating", "planar")


# --- where the URDF comes from ----------------------------------------------------------------

def resolve_package_uri(uri: str, what: str = "urdf_path") -> Path:
    """The file a ``package://PACKAGE/PATH`` URI names.

    The package's share folder is looked up in the ament index (a ROS installation or a
    sourced colcon workspace), then in the Python environment, where wheels built with cmeel
    (``pin``, ``example-robot-data``) install ROS-style ``cmeel.prefix/share/PACKAGE`` folders.

    Raises
    ------
    FtcParameterError
        Naming ``what`` if the package or the file is not found.
    """
    rest = uri[len("package://"):]
    pkg, _, rel = rest.partition("/")
    if not pkg or not rel:
        raise FtcParameterError(what, f"expected package://PACKAGE/PATH, got {uri!r}")
    bases: list[Path] = []
    try:
        from ament_index_python.packages import get_package_share_directory
        bases.append(Path(get_package_share_directory(pkg)))
    except Exception:  # noqa: BLE001 - not in the ament index (or no ament_index_python)
        pass
    roots = list(site.getsitepackages()) + [site.getusersitepackages()] + list(sys.path)
    for root in dict.fromkeys(roots):
        if root:
            bases.append(Path(root) / "cmeel.prefix" / "share" / pkg)
    for base in bases:
        path = base / rel
        if path.is_file():
            return path
    if not any(b.is_dir() for b in bases):
        raise FtcParameterError(what, f"{uri}: package {pkg!r} not found (looked in the ament "
                                      "index, AMENT_PREFIX_PATH, and cmeel.prefix/share of this "
                                      "Python environment)")
    raise FtcParameterError(what, f"{uri}: no file {rel!r} in package {pkg!r}")


def resolve_urdf_path(path: str, base_dirs: Sequence[Path | str] = (), *,
                      what: str = "urdf_path", kind: str = "URDF") -> Path:
    """An existing file for ``urdf_path`` (or another model file parameter, ``what``, such as
    ``mjcf_path``): a ``package://`` URI, an absolute path, or a path relative to one of
    ``base_dirs`` (the params file's folder) or to the working directory.

    Raises
    ------
    FtcParameterError
        Naming ``what`` if no such file exists.
    """
    if path.startswith("package://"):
        return resolve_package_uri(path, what)
    if path.startswith("file://"):
        path = path[len("file://"):]
    p = Path(path).expanduser()
    tried = [p] if p.is_absolute() else [Path(b) / p for b in base_dirs] + [Path.cwd() / p]
    for cand in tried:
        if cand.is_file():
            return cand.resolve()
    raise FtcParameterError(what, f"no {kind} file {path!r} (looked for "
                                  f"{', '.join(str(c) for c in tried)})")


def urdf_text(urdf_path: str, robot_description: str) -> tuple[str, str]:
    """The URDF text and where it came from, from the two parameters (exactly one set).

    ``urdf_path`` must already be resolved (:func:`resolve_urdf_path`).

    Raises
    ------
    FtcParameterError
        If both or neither are given, or the file cannot be read.
    """
    if urdf_path and robot_description:
        raise FtcParameterError("robot_description", "give either robot_description (the "
                                                     "URDF text) or urdf_path (a file), not both")
    if robot_description:
        return robot_description, "robot_description"
    if not urdf_path:
        raise FtcParameterError("urdf_path", "no URDF given (urdf_path or robot_description)")
    try:
        return Path(urdf_path).read_text(), urdf_path
    except OSError as exc:
        raise FtcParameterError("urdf_path", f"cannot read {urdf_path}: {exc.strerror}") from None


# --- the URDF document and the changes to it --------------------------------------------------

@dataclass(frozen=True)
class Inertial:
    """A rigid body's inertial: what a URDF ``<inertial>`` holds.

    Parameters
    ----------
    mass : float
        kg, >= 0.
    com : sequence of 3 floats
        Centre of mass in the link's frame (m).
    inertia : sequence of 6 floats
        ``ixx, ixy, ixz, iyy, iyz, izz`` about the centre of mass, link axes (kg·m²), the
        URDF's order.
    """

    mass: float
    com: tuple[float, float, float] = (0.0, 0.0, 0.0)
    inertia: tuple[float, float, float, float, float, float] = (0.0,) * 6

    def matrix(self) -> np.ndarray:
        """Rotational inertia about the centre of mass, shape (3, 3) (kg·m²)."""
        ixx, ixy, ixz, iyy, iyz, izz = self.inertia
        return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]], dtype=float)

    def check(self, what: str, where: str = "", *, positive_mass: bool = False) -> None:
        """Refuse non-finite values, a negative (or, if asked, zero) mass, and an inertia that
        is not positive semi-definite; the error names the parameter ``what``, the message
        starts with ``where`` (a link, a file)."""
        values = [self.mass, *self.com, *self.inertia]
        pre = f"{where}: " if where else ""
        if len(self.com) != 3 or len(self.inertia) != 6:
            raise FtcParameterError(what, f"{pre}expected a centre of mass of 3 values and an "
                                          f"inertia of 6 (ixx, ixy, ixz, iyy, iyz, izz), got "
                                          f"{list(self.com)} and {list(self.inertia)}")
        if not all(math.isfinite(float(v)) for v in values):
            raise FtcParameterError(what, f"{pre}expected finite mass, centre of mass and inertia, "
                                          f"got mass {self.mass!r}, com {list(self.com)}, "
                                          f"inertia {list(self.inertia)}")
        if self.mass < 0.0 or (positive_mass and self.mass == 0.0):
            raise FtcParameterError(what, f"{pre}expected a mass {'>' if positive_mass else '>='} 0 "
                                          f"kg, got {self.mass!r}")
        eig = np.linalg.eigvalsh(self.matrix())
        if eig[0] < -1e-9 * max(1e-12, float(np.max(np.abs(eig)))):
            raise FtcParameterError(what, f"{pre}the inertia (ixx, ixy, ixz, iyy, iyz, izz) = "
                                          f"{list(self.inertia)} is not positive semi-definite "
                                          f"(eigenvalues {eig.tolist()})")


@dataclass(frozen=True)
class ModelChanges:
    """How a model differs from its URDF (the plant's actual arm, or a controller's belief).

    Parameters
    ----------
    prefix : str
        Parameter prefix for messages (``model`` or ``nominal_model``).
    payload_link : str
        Link carrying an extra rigid body ("" for none).
    payload : Inertial, optional
        The payload's inertial, in ``payload_link``'s frame.
    links : sequence of str
        Links whose inertial is changed: replaced by ``inertials`` (when given), then the mass
        multiplied by ``mass_scale`` and the rotational inertia about the centre of mass by
        ``inertia_scale`` (the centre of mass stays).
    mass_scale, inertia_scale : sequence of float
        One per link of ``links`` (or empty: 1), >= 0.
    inertials : sequence of Inertial
        Empty (keep the URDF's) or one per link of ``links``.
    viscous_friction, coulomb_friction : sequence of float
        Per joint of the scenario (N·m·s/rad, N·m), >= 0.
    armature : sequence of float
        Per joint: rotor inertia reflected to the joint (kg·m²), >= 0, added to M(q)'s
        diagonal; empty: 0.
    torque_offset : sequence of float
        Per joint: constant torque in h (N·m); empty: 0.
    coulomb_velocity : float
        0: the Coulomb term is ``fc sgn(q̇)`` as in (49); > 0 (rad/s): ``fc sat(q̇ / this)``, a
        friction model without the jump at rest (for a controller's or observer's model that
        evaluates it at an estimated velocity, whose sign is uncertain near rest).
    """

    prefix: str = "model"
    payload_link: str = ""
    payload: Inertial | None = None
    links: tuple[str, ...] = ()
    mass_scale: tuple[float, ...] = ()
    inertia_scale: tuple[float, ...] = ()
    inertials: tuple[Inertial, ...] = ()
    viscous_friction: tuple[float, ...] = ()
    coulomb_friction: tuple[float, ...] = ()
    coulomb_velocity: float = 0.0
    armature: tuple[float, ...] = ()
    torque_offset: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        p = self.prefix
        if not (math.isfinite(self.coulomb_velocity) and self.coulomb_velocity >= 0.0):
            raise FtcParameterError(f"{p}.coulomb_velocity", f"expected a finite value >= 0 "
                                                             f"rad/s, got {self.coulomb_velocity!r}")
        if self.payload_link and self.payload is None:
            raise FtcParameterError(f"{p}.payload.mass", "a payload link is given, but no payload")
        if self.payload_link and self.payload is not None:
            self.payload.check(f"{p}.payload", positive_mass=True)
        if len(set(self.links)) != len(self.links):
            raise FtcParameterError(f"{p}.links.names", f"expected distinct links, got "
                                                        f"{list(self.links)}")
        for name, values in (("mass_scale", self.mass_scale),
                             ("inertia_scale", self.inertia_scale)):
            if values and len(values) != len(self.links):
                raise FtcParameterError(f"{p}.links.{name}", f"expected one value per link of "
                                                             f"{p}.links.names "
                                                             f"({len(self.links)}), got "
                                                             f"{len(values)}")
            if any(not (math.isfinite(v) and v >= 0.0) for v in values):
                raise FtcParameterError(f"{p}.links.{name}", f"expected finite values >= 0, "
                                                             f"got {list(values)}")
        if self.inertials and len(self.inertials) != len(self.links):
            raise FtcParameterError(f"{p}.links.inertial", f"expected 10 values (mass, com x y "
                                                           f"z, ixx ixy ixz iyy iyz izz) per link "
                                                           f"of {p}.links.names, or none")
        for link, inertial in zip(self.links, self.inertials):
            inertial.check(f"{p}.links.inertial", f"link {link!r}")

    @property
    def empty(self) -> bool:
        """No change to the URDF's inertials (friction is not part of the URDF)."""
        return not self.payload_link and not self.links


def _floats(elem: ET.Element, attr: str, n: int, what: str, where: str,
            default: str | None = None) -> list[float]:
    text = elem.get(attr, default)
    if text is None:
        raise FtcParameterError(what, f"{where}: <{elem.tag}> has no attribute {attr!r}")
    try:
        values = [float(x) for x in text.split()]
    except ValueError:
        raise FtcParameterError(what, f"{where}: {attr}={text!r} is not {n} numbers") from None
    if len(values) != n:
        raise FtcParameterError(what, f"{where}: {attr}={text!r}: expected {n} numbers")
    return values


@dataclass(frozen=True)
class JointInfo:
    """A movable joint of the URDF: type and limits (inf where the URDF gives none)."""

    name: str
    kind: str
    lower: float
    upper: float
    velocity: float
    effort: float


class UrdfDocument:
    """A parsed URDF, checked, and editable by :class:`ModelChanges`.

    Parameters
    ----------
    text : str
        URDF XML.
    source : str
        Where it came from, for messages.
    what : str
        The parameter the text came from (``urdf_path`` or ``robot_description``).

    Raises
    ------
    FtcParameterError
        If the text is not XML, not a ``<robot>``, has a floating or planar joint, or a link
        whose inertial is not finite, has a negative mass or a non-PSD inertia.
    """

    def __init__(self, text: str, source: str, what: str = "urdf_path") -> None:
        self.source = source
        self.what = what
        try:
            self.root = ET.fromstring(text)
        except ET.ParseError as exc:
            raise FtcParameterError(what, f"{source} is not valid XML: {exc}") from None
        if self.root.tag != "robot":
            raise FtcParameterError(what, f"{source}: expected a URDF <robot> element, got "
                                          f"<{self.root.tag}>")
        self.links = {e.get("name", ""): e for e in self.root.findall("link")}
        self.joints: dict[str, JointInfo] = {}
        for e in self.root.findall("joint"):
            name = e.get("name", "")
            kind = e.get("type", "")
            if kind in _BASE_FORBIDDEN:
                raise FtcParameterError(what, f"{source}: joint {name!r} is {kind}; "
                                              "ftc_control models fixed-base arms (revolute "
                                              "joints)")
            if kind == "fixed":
                continue
            lim = e.find("limit")
            lo, hi, vel, eff = -math.inf, math.inf, math.inf, math.inf
            if lim is not None:
                where = f"joint {name!r} of {source}"
                if kind == "revolute":
                    lo = _floats(lim, "lower", 1, what, where, "0")[0]
                    hi = _floats(lim, "upper", 1, what, where, "0")[0]
                vel = _floats(lim, "velocity", 1, what, where, "inf")[0]
                eff = _floats(lim, "effort", 1, what, where, "inf")[0]
                vel = vel if vel > 0 else math.inf
                eff = eff if eff > 0 else math.inf
            elif kind == "revolute":
                raise FtcParameterError(what, f"{source}: revolute joint {name!r} has no "
                                              "<limit> (the URDF requires one; use type "
                                              "continuous for a joint without limits)")
            self.joints[name] = JointInfo(name, kind, lo, hi, vel, eff)
        for name in self.links:
            inertial = self.inertial_of(name)
            if inertial is not None:
                inertial.check(what, f"link {name!r} of {source}")

    def inertial_of(self, link: str) -> Inertial | None:
        """The link's inertial in the link frame, or None if it has none.

        A URDF ``<inertial>`` may be rotated (``rpy``); the inertia is rotated into the link
        axes here, so that every :class:`Inertial` is in link axes.
        """
        e = self.links[link].find("inertial")
        if e is None:
            return None
        what, where = self.what, f"link {link!r} of {self.source}"
        origin = e.find("origin")
        zero3 = "0 0 0"
        xyz = [0.0] * 3 if origin is None else _floats(origin, "xyz", 3, what, where, zero3)
        rpy = [0.0] * 3 if origin is None else _floats(origin, "rpy", 3, what, where, zero3)
        mass_e = e.find("mass")
        mass = 0.0 if mass_e is None else _floats(mass_e, "value", 1, what, where)[0]
        ie = e.find("inertia")
        names = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
        vals = [0.0] * 6 if ie is None else [_floats(ie, k, 1, what, where, "0")[0]
                                              for k in names]
        inertial = Inertial(mass, (xyz[0], xyz[1], xyz[2]), tuple(vals))  # type: ignore[arg-type]
        if any(rpy):
            R = _rpy_matrix(*rpy)
            Im = R @ inertial.matrix() @ R.T
            inertial = Inertial(mass, inertial.com, (Im[0, 0], Im[0, 1], Im[0, 2], Im[1, 1],
                                                     Im[1, 2], Im[2, 2]))
        return inertial

    def set_inertial(self, link: str, inertial: Inertial) -> None:
        """Replace (or create) the link's ``<inertial>``."""
        elem = self.links[link]
        old = elem.find("inertial")
        if old is not None:
            elem.remove(old)
        elem.append(_inertial_element(inertial))

    def apply(self, changes: ModelChanges) -> None:
        """Edit the document in place; raises FtcParameterError naming a missing link."""
        p = changes.prefix
        for i, link in enumerate(changes.links):
            if link not in self.links:
                raise FtcParameterError(f"{p}.links.names", f"no link {link!r} in "
                                                            f"{self.source} (links: "
                                                            f"{', '.join(self.links)})")
            inertial = changes.inertials[i] if changes.inertials else self.inertial_of(link)
            ms = changes.mass_scale[i] if changes.mass_scale else 1.0
            js = changes.inertia_scale[i] if changes.inertia_scale else 1.0
            if inertial is None:
                if ms == 1.0 and js == 1.0:
                    continue
                raise FtcParameterError(f"{p}.links.names", f"link {link!r} of {self.source} "
                                                            "has no <inertial> to scale")
            self.set_inertial(link, Inertial(inertial.mass * ms, inertial.com,
                                             tuple(js * x for x in inertial.inertia)))  # type: ignore[arg-type]
        if changes.payload_link:
            link = changes.payload_link
            if link not in self.links:
                raise FtcParameterError(f"{p}.payload.link", f"no link {link!r} in "
                                                             f"{self.source} (links: "
                                                             f"{', '.join(self.links)})")
            assert changes.payload is not None
            name = PAYLOAD_LINK
            while name in self.links:
                name += "_"
            body = ET.SubElement(self.root, "link", {"name": name})
            body.append(_inertial_element(changes.payload))
            joint = ET.SubElement(self.root, "joint", {"name": f"{name}_joint",
                                                      "type": "fixed"})
            ET.SubElement(joint, "parent", {"link": link})
            ET.SubElement(joint, "child", {"link": name})
            ET.SubElement(joint, "origin", {"xyz": "0 0 0", "rpy": "0 0 0"})
            self.links[name] = body

    def revolute_text(self, joints: Sequence[str]) -> str:
        """The XML with the named continuous joints made revolute with unbounded limits
        (same dynamics; one angle per joint, as the controllers expect)."""
        for e in self.root.findall("joint"):
            if e.get("name") in joints and e.get("type") == "continuous":
                e.set("type", "revolute")
                lim = e.find("limit")
                if lim is None:
                    lim = ET.SubElement(e, "limit")
                lim.set("lower", "-1e10")
                lim.set("upper", "1e10")
                lim.set("effort", lim.get("effort", "0"))
                lim.set("velocity", lim.get("velocity", "0"))
        return ET.tostring(self.root, encoding="unicode")


def _rpy_matrix(r: float, p: float, y: float) -> np.ndarray:
    """URDF's fixed-axis roll-pitch-yaw rotation, Rz(y) Ry(p) Rx(r)."""
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), \
        math.cos(y), math.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def _inertial_element(inertial: Inertial) -> ET.Element:
    e = ET.Element("inertial")
    ET.SubElement(e, "origin", {"xyz": " ".join(repr(float(x)) for x in inertial.com),
                                "rpy": "0 0 0"})
    ET.SubElement(e, "mass", {"value": repr(float(inertial.mass))})
    ixx, ixy, ixz, iyy, iyz, izz = (repr(float(x)) for x in inertial.inertia)
    ET.SubElement(e, "inertia", {"ixx": ixx, "ixy": ixy, "ixz": ixz, "iyy": iyy, "iyz": iyz,
                                 "izz": izz})
    return e


# --- the model -------------------------------------------------------------------------------

def movable_joints(text: str, source: str, what: str = "urdf_path") -> list[str]:
    """The URDF's movable joints in Pinocchio's tree order (the default ``joints``).

    Raises
    ------
    FtcParameterError
        If the URDF does not parse (see :class:`UrdfDocument`).
    """
    doc = UrdfDocument(text, source, what)
    model = _parse(doc.revolute_text(list(doc.joints)), doc)
    return [model.names[i] for i in range(1, model.njoints)]


def _parse(xml: str, doc: UrdfDocument) -> Any:
    import pinocchio as pin
    try:
        return pin.buildModelFromXML(xml)
    except (ValueError, RuntimeError) as exc:
        raise FtcParameterError(doc.what, f"{doc.source} is not a URDF that Pinocchio can read "
                                          f"({exc}; urdfdom's messages above say why)") from None


@dataclass(frozen=True, eq=False)
class UrdfModel:
    """A URDF arm for the scenario's joints: a RobotModel plus the plant's integrator.

    Build it with :func:`build_urdf_model`. Arrays are in the order of :attr:`joints` (the
    scenario's), whatever the URDF's order.

    Attributes
    ----------
    joints : tuple of str
    n_joints : int
    lower, upper, velocity_limit, effort_limit : ndarray, shape (n,)
        From the URDF (inf where it gives none) (rad, rad/s, N·m).
    fv, fc : ndarray, shape (n,)
        Viscous (N·m·s/rad) and Coulomb (N·m) friction.
    fs : float
        Velocity scale of the Coulomb term (rad/s); 0: ``sgn``.
    armature : ndarray, shape (n,)
        Rotor inertia on M(q)'s diagonal (kg·m²); set on the Pinocchio model too.
    offset : ndarray, shape (n,)
        Constant torque offset in h (N·m).
    source : str
        Where the URDF came from.
    """

    pin_model: Any
    joints: tuple[str, ...]
    order: np.ndarray            # Pinocchio velocity index of each of our joints
    fv: np.ndarray
    fc: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    velocity_limit: np.ndarray
    effort_limit: np.ndarray
    source: str
    fs: float = 0.0
    armature: np.ndarray | None = None
    offset: np.ndarray | None = None
    tree: Tree = field(init=False, repr=False)
    n_joints: int = field(init=False)
    _data: Any = field(init=False, repr=False)
    _identity: bool = field(init=False, repr=False)

    def __post_init__(self) -> None:
        import pinocchio as pin
        m = self.pin_model
        n = len(self.joints)
        object.__setattr__(self, "n_joints", n)
        object.__setattr__(self, "_data", m.createData())
        object.__setattr__(self, "_identity", bool(np.array_equal(self.order, np.arange(n))))
        arm = np.zeros(n) if self.armature is None else np.asarray(self.armature, float)
        off = np.zeros(n) if self.offset is None else np.asarray(self.offset, float)
        object.__setattr__(self, "armature", arm)
        object.__setattr__(self, "offset", off)
        pin_arm = np.empty(n)
        pin_arm[self.order] = arm
        m.armature = pin_arm      # Pinocchio's CRBA, RNEA and ABA add it to M's diagonal
        data = m.createData()
        pin.forwardKinematics(m, data, pin.neutral(m))
        axes = []
        for i in range(1, m.njoints):
            s = np.asarray(data.joints[i].S).reshape(6)     # [linear; angular] motion subspace
            axes.append(s[3:] / np.linalg.norm(s[3:]))
        fv = np.empty(n)
        fc = np.empty(n)
        fv[self.order] = self.fv
        fc[self.order] = self.fc
        to = np.empty(n)
        to[self.order] = off
        tree = Tree(
            parent=np.array([m.parents[i] - 1 for i in range(1, m.njoints)], dtype=np.int64),
            Rp=np.array([m.jointPlacements[i].rotation for i in range(1, m.njoints)]),
            pp=np.array([m.jointPlacements[i].translation for i in range(1, m.njoints)]),
            axis=np.array(axes),
            mass=np.array([m.inertias[i].mass for i in range(1, m.njoints)]),
            com=np.array([m.inertias[i].lever for i in range(1, m.njoints)]),
            Ic=np.array([m.inertias[i].inertia for i in range(1, m.njoints)]),
            gravity=np.array(m.gravity.linear, dtype=float), fv=fv, fc=fc, armature=pin_arm,
            offset=to, fs=float(self.fs))
        object.__setattr__(self, "tree", tree)

    # ours <-> Pinocchio's joint order
    def _in(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if self._identity:
            return x
        out = np.empty_like(x)
        out[self.order] = x
        return out

    def _out(self, x: np.ndarray) -> np.ndarray:
        return np.asarray(x) if self._identity else np.asarray(x)[self.order]

    def friction(self, v: np.ndarray) -> np.ndarray:
        """f(v) = fv v + fc sgn(v) of (49) (``sat(v / fs)`` for ``fs > 0``), shape (n,) (N·m)."""
        v = np.asarray(v, dtype=float)
        if self.fs > 0.0:
            return self.fv * v + self.fc * np.clip(v / self.fs, -1.0, 1.0)
        return self.fv * v + self.fc * np.sign(v)

    def mass(self, q: np.ndarray) -> np.ndarray:
        """M(q) + diag(armature), shape (n, n) (CRBA; symmetric)."""
        import pinocchio as pin
        M = pin.crba(self.pin_model, self._data, self._in(q))
        M = np.triu(M) + np.triu(M, 1).T
        return M if self._identity else M[np.ix_(self.order, self.order)]

    def bias(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """h(q, v) = C(q, v) v + G(q) + f(v) + τ_o, shape (n,) (N·m)."""
        import pinocchio as pin
        h = pin.nonLinearEffects(self.pin_model, self._data, self._in(q), self._in(v))
        return self._out(h) + self.friction(v) + self.offset

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """G(q), shape (n,) (N·m)."""
        import pinocchio as pin
        return self._out(pin.computeGeneralizedGravity(self.pin_model, self._data, self._in(q)))

    def forward(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """q̈ = M(q)^-1 (τ - h(q, v)), shape (n,) (ABA)."""
        import pinocchio as pin
        tau = np.asarray(tau, dtype=float) - self.friction(v) - self.offset
        return self._out(pin.aba(self.pin_model, self._data, self._in(q), self._in(v),
                                 self._in(tau)))

    def inverse(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """τ = (M(q) + diag(armature)) a + h(q, v), shape (n,) (RNEA)."""
        import pinocchio as pin
        tau = pin.rnea(self.pin_model, self._data, self._in(q), self._in(v), self._in(a))
        return self._out(tau) + self.friction(v) + self.offset

    def kinetic_energy(self, q: np.ndarray, v: np.ndarray) -> float:
        """½ q̇ᵀ (M(q) + diag(armature)) q̇ (J): the bodies' and the rotors' (Pinocchio counts
        its ``model.armature``)."""
        import pinocchio as pin
        return float(pin.computeKineticEnergy(self.pin_model, self._data, self._in(q),
                                              self._in(v)))

    def potential_energy(self, q: np.ndarray) -> float:
        """Gravitational potential energy (J), zero at the base's height."""
        import pinocchio as pin
        return float(pin.computePotentialEnergy(self.pin_model, self._data, self._in(q)))

    def integrate(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, t0: float, dt: float,
                  nsub: int, dist_amp: np.ndarray, dist_omega: float
                  ) -> tuple[np.ndarray, np.ndarray]:
        """One control period with ZOH torque and disturbance; see
        :func:`ftc_control.core.dynamics.rigid_body.tree_rk4`."""
        qo, vo = tree_rk4(self.tree, self._in(q), self._in(v), self._in(tau), float(t0),
                          float(dt), int(nsub), self._in(dist_amp), float(dist_omega))
        return self._out(qo).copy(), self._out(vo).copy()

    def compiled_inverse(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """:meth:`inverse` by the compiled kernel of
        :mod:`ftc_control.core.dynamics.rigid_body` (equal to Pinocchio's RNEA to rounding):
        what the controller calls, in the nodes and in the compiled closed loop alike."""
        return ordered_inverse(self.tree, self.order, np.asarray(q, dtype=float),
                               np.asarray(v, dtype=float), np.asarray(a, dtype=float))

    def compiled_forward(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """:meth:`forward` by the compiled kernel (equal to Pinocchio's ABA to rounding; NaN
        where M(q) is not positive definite): what the observer's input calls."""
        return ordered_forward(self.tree, self.order, np.asarray(q, dtype=float),
                               np.asarray(v, dtype=float), np.asarray(tau, dtype=float))


def build_urdf_model(text: str, source: str, joints: Sequence[str], changes: ModelChanges, *,
                     gravity: Sequence[float] = (0.0, 0.0, -9.81),
                     what: str = "urdf_path") -> UrdfModel:
    """A :class:`UrdfModel` of ``joints`` from URDF text with ``changes`` applied.

    Parameters
    ----------
    text : str
        URDF XML.
    source : str
        Where it came from (a path, or ``robot_description``), for messages.
    joints : sequence of str
        The scenario's joints, in its order; every other movable joint is locked.
    changes : ModelChanges
        Payload, link changes and friction (friction has one value per joint of ``joints``).
    gravity : sequence of 3 floats
        Acceleration of gravity in the base frame (m/s²).
    what : str
        The parameter the text came from, for messages.

    Raises
    ------
    FtcParameterError
        Naming the culprit (see the module docstring).
    """
    import pinocchio as pin

    doc = UrdfDocument(text, source, what)
    for name in joints:
        info = doc.joints.get(name)
        if info is None:
            fixed = any(e.get("name") == name for e in doc.root.findall("joint"))
            movable = ", ".join(doc.joints) or "none"
            raise FtcParameterError("joints", f"joint {name!r} is "
                                              f"{'fixed' if fixed else 'not'} in {source} "
                                              f"(movable joints: {movable})")
        if info.kind not in REVOLUTE:
            raise FtcParameterError("joints", f"joint {name!r} of {source} is {info.kind}; "
                                              "ftc_control models revolute joints only (leave "
                                              "it out of joints to lock it)")
    n = len(joints)
    for name, values, low in (("viscous_friction", changes.viscous_friction, 0.0),
                              ("coulomb_friction", changes.coulomb_friction, 0.0),
                              ("armature", changes.armature or (0.0,) * n, 0.0),
                              ("torque_offset", changes.torque_offset or (0.0,) * n, -math.inf)):
        if len(values) != n or any(not (math.isfinite(x) and x >= low) for x in values):
            bound = " >= 0" if low == 0.0 else ""
            raise FtcParameterError(f"{changes.prefix}.{name}", f"expected {n} finite values"
                                                                f"{bound} (one per joint), got "
                                                                f"{list(values)}")
    g = np.asarray(gravity, dtype=float)
    if g.shape != (3,) or not np.all(np.isfinite(g)):
        raise FtcParameterError("gravity", f"expected 3 finite values (m/s²), got {list(gravity)}")
    doc.apply(changes)
    full = _parse(doc.revolute_text(joints), doc)
    full.gravity.linear = g
    keep = set(joints)
    lock = []
    q_ref = pin.neutral(full)
    for jid in range(1, full.njoints):
        if full.names[jid] in keep:
            continue
        lock.append(jid)
        i0, nq = full.joints[jid].idx_q, full.joints[jid].nq
        if nq == 1:   # the locked position: 0, or the limit nearest to it
            lo, hi = full.lowerPositionLimit[i0], full.upperPositionLimit[i0]
            q_ref[i0] = min(max(0.0, lo), hi) if lo <= hi else 0.0
    model = pin.buildReducedModel(full, lock, q_ref) if lock else full
    model.gravity.linear = g
    names = [model.names[i] for i in range(1, model.njoints)]
    for i in range(1, model.njoints):
        if model.joints[i].nq != 1 or model.joints[i].nv != 1:
            raise FtcParameterError("joints", f"joint {model.names[i]!r} of {source} has "
                                              f"{model.joints[i].nq} configuration values; "
                                              "expected a revolute joint")
    order = np.array([names.index(j) for j in joints], dtype=np.int64)
    limits = [doc.joints[j] for j in joints]
    result = UrdfModel(
        pin_model=model, joints=tuple(joints), order=order,
        fv=np.array(changes.viscous_friction, dtype=float),
        fc=np.array(changes.coulomb_friction, dtype=float),
        lower=np.array([j.lower for j in limits]), upper=np.array([j.upper for j in limits]),
        velocity_limit=np.array([j.velocity for j in limits]),
        effort_limit=np.array([j.effort for j in limits]), source=source,
        fs=changes.coulomb_velocity,
        armature=np.array(changes.armature or (0.0,) * n, dtype=float),
        offset=np.array(changes.torque_offset or (0.0,) * n, dtype=float))
    _check_inertia(result, changes.prefix)
    return result


def _check_inertia(model: UrdfModel, prefix: str) -> None:
    """Refuse a model whose M(q) is not positive definite (a joint that moves no mass)."""
    rng = np.random.default_rng(0)
    lo = np.where(np.isfinite(model.lower), model.lower, -math.pi)
    hi = np.where(np.isfinite(model.upper), model.upper, math.pi)
    for k in range(4):
        q = np.zeros(model.n_joints) if k == 0 else rng.uniform(lo, hi)
        q = np.clip(q, lo, hi)
        M = model.mass(q)
        if not np.all(np.isfinite(M)):
            raise FtcParameterError(prefix, f"M(q) of {model.source} is not finite at q = "
                                            f"{q.round(4).tolist()}")
        if np.linalg.eigvalsh(M)[0] <= 1e-12 * max(1.0, float(np.max(np.abs(M)))):
            weak = [model.joints[i] for i in range(model.n_joints) if M[i, i] <= 1e-12]
            hint = (f" (joints that move no inertia: {', '.join(weak)})" if weak else "")
            raise FtcParameterError(prefix, f"M(q) of {model.source} is not positive definite "
                                            f"at q = {q.round(4).tolist()}{hint}")
