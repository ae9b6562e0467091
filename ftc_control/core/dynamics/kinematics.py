"""Forward kinematics of a URDF's links, as the transforms of ``/tf`` and ``/tf_static``.

One :class:`Kinematics` per URDF text: Pinocchio's forward kinematics (``forwardKinematics``,
``updateFramePlacements``) gives every link's placement in the root link's frame, ``oMf``;
the transform of a URDF joint from its parent link to its child link is then
``oMf[parent]^-1 oMf[child]``, what robot_state_publisher publishes for that joint. Movable
joints (revolute, continuous, prismatic) go to ``/tf``, fixed joints to ``/tf_static``. The
bags' recorder, ``ftc sim``'s bag, ``ftc bag add-tf``, ``ftc view`` and the report's arm
strip all compute their transforms here.

Joint values come by name (:meth:`Kinematics.selection`): a movable joint of the URDF that a
message does not name (a gripper's fingers) is held at 0, or at its limit nearest to 0, as
:mod:`ftc_control.core.dynamics.urdf` locks it; a name the URDF does not have is refused with
both lists. Pure functions of their inputs: the Pinocchio data is scratch space, and nothing
is kept between calls.
"""
from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from ftc_control.core.dynamics.urdf import UrdfDocument, _parse
from ftc_control.errors import FtcInputError, FtcParameterError

#: URDF joint types whose transform moves with the joint value.
MOVABLE = ("revolute", "continuous", "prismatic")


@dataclass(frozen=True)
class Edge:
    """One URDF joint as a transform: ``parent`` link -> ``child`` link."""

    joint: str
    kind: str
    parent: str
    child: str


@dataclass(frozen=True)
class Transforms:
    """Transforms parent -> child of some edges at K instants.

    Attributes
    ----------
    parents, children : tuple of str, length m
        Link names (no prefix).
    translation : ndarray, shape (K, m, 3)
        Child origin in the parent's frame (m).
    rotation : ndarray, shape (K, m, 4)
        Child axes in the parent's frame as a unit quaternion ``(x, y, z, w)`` (the order of
        geometry_msgs/Quaternion), ``w >= 0``.
    """

    parents: tuple[str, ...]
    children: tuple[str, ...]
    translation: np.ndarray
    rotation: np.ndarray


def _quaternions(R: np.ndarray) -> np.ndarray:
    """Unit quaternions (x, y, z, w), w >= 0, of rotation matrices of shape (..., 3, 3)."""
    import pinocchio as pin

    flat = R.reshape(-1, 3, 3)
    out = np.empty((flat.shape[0], 4))
    for i, r in enumerate(flat):
        c = pin.Quaternion(r).normalized().coeffs()
        out[i] = -c if c[3] < 0 else c
    return out.reshape(R.shape[:-2] + (4,))


class Kinematics:
    """The links of a URDF and their transforms.

    Parameters
    ----------
    text : str
        URDF XML (``robot_description``).
    source : str
        Where it came from, for messages (a path, ``robot_description``).
    what : str
        The parameter or option that gave it, named in errors.

    Attributes
    ----------
    text : str
        The URDF text as given (what ``/robot_description`` carries).
    joints : tuple of str, length n
        The movable joints, in Pinocchio's tree order (the order of ``q``).
    root : str
        The root link (the frame of ``oMf``).
    moving, fixed : tuple of Edge
        The movable and the fixed joints, in the URDF's order.
    locked : ndarray, shape (n,)
        The value of a joint no message names: 0 clipped to its limits.

    Raises
    ------
    FtcParameterError
        If the text is not a URDF that Pinocchio reads (naming ``robot_description``),
        or a movable joint has more than one degree of freedom.
    """

    def __init__(self, text: str, source: str = "robot_description",
                 what: str = "robot_description") -> None:
        import pinocchio as pin

        doc = UrdfDocument(text, source, what)
        xml = doc.revolute_text(list(doc.joints))
        self.text = text
        self.source = source
        self._model = _parse(xml, doc)
        model = self._model
        if model.nq != model.nv or model.nq != model.njoints - 1:
            raise FtcParameterError(what, f"{source}: expected joints of one "
                                                         f"degree of freedom each, got nq = "
                                                         f"{model.nq} for {model.njoints - 1} "
                                                         "joints")
        self.joints = tuple(str(model.names[i]) for i in range(1, model.njoints))
        root = ET.fromstring(xml)
        edges = []
        for e in root.findall("joint"):
            parent, child = e.find("parent"), e.find("child")
            if parent is None or child is None:
                raise FtcParameterError(what, f"{source}: joint "
                                                             f"{e.get('name')!r} lacks a parent "
                                                             "or a child link")
            edges.append(Edge(e.get("name", ""), e.get("type", ""), parent.get("link", ""),
                              child.get("link", "")))
        self.moving = tuple(x for x in edges if x.kind in MOVABLE)
        self.fixed = tuple(x for x in edges if x.kind not in MOVABLE)
        children = {x.child for x in edges}
        roots = [name for name in doc.links if name not in children]
        self.root = roots[0] if roots else next(iter(doc.links), "")
        self._frame = {}
        for name in doc.links:
            if model.existFrame(name, pin.FrameType.BODY):
                self._frame[name] = model.getFrameId(name, pin.FrameType.BODY)
        lo = np.asarray(model.lowerPositionLimit, dtype=float)
        hi = np.asarray(model.upperPositionLimit, dtype=float)
        self.locked = np.clip(np.zeros(len(self.joints)), np.minimum(lo, hi), np.maximum(lo, hi))
        self._data = model.createData()

    @property
    def n_joints(self) -> int:
        """Movable joints of the URDF."""
        return len(self.joints)

    # ------------------------------------------------------------------ joints by name
    def selection(self, names: Sequence[str], culprit: str = "joint names") -> np.ndarray:
        """Where each movable joint's value is in an array of joints named ``names``.

        Parameters
        ----------
        names : sequence of str
            The joints of a message (JointState ``name``), in its order.
        culprit : str
            Named in the error (a topic, an option).

        Returns
        -------
        ndarray of intp, shape (n,)
            Index into ``names`` per joint of :attr:`joints`, -1 for a joint ``names``
            lacks (held at :attr:`locked`).

        Raises
        ------
        FtcInputError
            If a name is not a movable joint of the URDF, or ``names`` has none of them;
            the message lists both.
        """
        names = list(names)
        unknown = [n for n in names if n not in self.joints]
        if unknown or not names:
            raise FtcInputError(
                f"{culprit} {names} do not match the URDF {self.source}: "
                f"{'not in it: ' + str(unknown) if unknown else 'no joint named'}; its movable "
                f"joints are {list(self.joints)} (give the URDF of this robot, or the names "
                "with --joints)")
        where = {n: i for i, n in enumerate(names)}
        return np.array([where.get(j, -1) for j in self.joints], dtype=np.intp)

    def full(self, values: np.ndarray, selection: np.ndarray) -> np.ndarray:
        """Joint values in the order of :attr:`joints` from a message's arrays.

        Parameters
        ----------
        values : ndarray, shape (..., len(names))
            Positions in the order of the message's names (rad or m).
        selection : ndarray of intp, shape (n,)
            From :meth:`selection`.

        Returns
        -------
        ndarray, shape (..., n)
        """
        values = np.asarray(values, dtype=float)
        out = np.broadcast_to(self.locked, values.shape[:-1] + (self.n_joints,)).copy()
        have = selection >= 0
        out[..., have] = values[..., selection[have]]
        return out

    # ------------------------------------------------------------------ placements
    def placements(self, q: np.ndarray) -> dict[str, Any]:
        """Every link's placement in the root's frame at one configuration.

        Parameters
        ----------
        q : ndarray, shape (n,)
            In the order of :attr:`joints`.

        Returns
        -------
        dict
            Link name -> ``pinocchio.SE3`` (copies).

        Raises
        ------
        FtcInputError
            If ``q`` has the wrong length or a non-finite value.
        """
        import pinocchio as pin

        q = np.asarray(q, dtype=float)
        if q.shape != (self.n_joints,) or not np.all(np.isfinite(q)):
            raise FtcInputError(f"joint positions for {list(self.joints)}: expected "
                                f"{self.n_joints} finite values, got {q.tolist()}")
        pin.forwardKinematics(self._model, self._data, q)
        pin.updateFramePlacements(self._model, self._data)
        return {name: pin.SE3(self._data.oMf[fid]) for name, fid in self._frame.items()}

    def link_positions(self, q: np.ndarray, links: Sequence[str] | None = None) -> np.ndarray:
        """Origins of links in the root's frame (for drawing the arm).

        Parameters
        ----------
        q : ndarray, shape (K, n) or (n,)
        links : sequence of str, optional
            Default: every link, in the URDF's order.

        Returns
        -------
        ndarray, shape (K, len(links), 3) (or (len(links), 3) for one configuration), m.
        """
        q = np.asarray(q, dtype=float)
        one = q.ndim == 1
        qs = q[None] if one else q
        names = list(self._frame) if links is None else list(links)
        out = np.empty((qs.shape[0], len(names), 3))
        for k, row in enumerate(qs):
            placed = self.placements(row)
            for i, name in enumerate(names):
                out[k, i] = placed[name].translation
        return out[0] if one else out

    def _edges(self, edges: Sequence[Edge], q: np.ndarray) -> Transforms:
        q = np.asarray(q, dtype=float)
        qs = q[None] if q.ndim == 1 else q
        m = len(edges)
        t = np.empty((qs.shape[0], m, 3))
        R = np.empty((qs.shape[0], m, 3, 3))
        for k, row in enumerate(qs):
            placed = self.placements(row)
            for i, e in enumerate(edges):
                rel = placed[e.parent].actInv(placed[e.child])
                t[k, i] = rel.translation
                R[k, i] = rel.rotation
        return Transforms(tuple(e.parent for e in edges), tuple(e.child for e in edges), t,
                          _quaternions(R))

    def moving_transforms(self, q: np.ndarray) -> Transforms:
        """The transforms of the movable joints (``/tf``) at each configuration.

        Parameters
        ----------
        q : ndarray, shape (K, n) or (n,)
            In the order of :attr:`joints` (rad, m).

        Returns
        -------
        Transforms
            K instants (1 for a single configuration).
        """
        return self._edges(self.moving, q)

    def fixed_transforms(self) -> Transforms:
        """The transforms of the fixed joints (``/tf_static``), one instant."""
        return self._edges(self.fixed, self.locked)
