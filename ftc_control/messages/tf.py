"""``/tf``, ``/tf_static`` and ``/robot_description`` as CDR bytes, without rclpy.

The transforms come from :mod:`ftc_control.core.dynamics.kinematics`; the messages
(``tf2_msgs/msg/TFMessage``, ``std_msgs/msg/String``) are built and serialized with the ROS 2
Jazzy types of ``rosbags``' type store, so no tf2_msgs package is needed. Frame names are the
URDF's link names after a prefix: ``""`` for the plant's arm, :data:`REFERENCE_PREFIX` for the
reference arm (both in one scene: ``/tf_static`` also carries the identity from the root link
to the reference's root). A namespaced run (``ftc demo --scenario all``) puts its namespace in
front of both (``oftc1/``, ``oftc1/reference/``).

:class:`TfSource` is what a recorder or a live view runs per JointState: it maps the message's
joints by name once per name list, thins the stream to a rate (by header stamp: a 1 kHz run
gives ``/tf`` at 50 Hz by default) and returns the serialized TFMessage.
"""
from __future__ import annotations

from functools import lru_cache
from typing import Any, Sequence

import numpy as np

from ftc_control.core.dynamics.kinematics import Kinematics, Transforms
from ftc_control.errors import FtcParameterError

TF_TOPIC = "/tf"
TF_STATIC_TOPIC = "/tf_static"
DESCRIPTION_TOPIC = "/robot_description"
TF_TYPE = "tf2_msgs/msg/TFMessage"
STRING_TYPE = "std_msgs/msg/String"
#: Frame prefix of the reference arm (q_d of ``/ftc_controller/reference``).
REFERENCE_PREFIX = "reference/"
#: Default rate of ``/tf`` (Hz).
DEFAULT_TF_RATE_HZ = 50.0


@lru_cache(maxsize=None)
def _store() -> Any:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def frame_prefix(namespace: str, reference: bool = False) -> str:
    """The frame prefix of a run's arm: ``""``, ``reference/``, ``oftc1/``, ``oftc1/reference/``.

    Parameters
    ----------
    namespace : str
        The run's topic namespace (``""`` at the root, ``/oftc1``).
    reference : bool
        The reference arm.
    """
    ns = namespace.strip("/")
    return (f"{ns}/" if ns else "") + (REFERENCE_PREFIX if reference else "")


def encode_tf(transforms: Transforms, stamp_ns: Sequence[int] | np.ndarray,
              prefix: str = "", parent_prefix: str | None = None) -> list[bytes]:
    """One serialized ``tf2_msgs/msg/TFMessage`` per instant.

    Parameters
    ----------
    transforms : Transforms
        K instants of m transforms.
    stamp_ns : sequence of int, length K
        ``header.stamp`` of each instant (ns).
    prefix : str
        Put in front of every frame name (``child_frame_id`` and ``header.frame_id``).
    parent_prefix : str, optional
        Prefix of the parents' names instead (e.g. ``""`` for an edge from the plant's root
        to the reference's root).

    Returns
    -------
    list of bytes
        CDR with the encapsulation header, as rclpy's ``raw=True`` gives it.
    """
    store = _store()
    T = store.types
    Header, Time = T["std_msgs/msg/Header"], T["builtin_interfaces/msg/Time"]
    Stamped, Tr = T["geometry_msgs/msg/TransformStamped"], T["geometry_msgs/msg/Transform"]
    V3, Q = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Quaternion"]
    TF = T[TF_TYPE]
    pp = prefix if parent_prefix is None else parent_prefix
    parents = [pp + p for p in transforms.parents]
    children = [prefix + c for c in transforms.children]
    out = []
    trans = transforms.translation.tolist()
    rot = transforms.rotation.tolist()
    for k, stamp in enumerate(np.asarray(stamp_ns, dtype=np.int64).tolist()):
        sec, nsec = divmod(int(stamp), 1_000_000_000)
        t = Time(sec=sec, nanosec=nsec)
        msgs = [Stamped(header=Header(stamp=t, frame_id=p), child_frame_id=c,
                        transform=Tr(translation=V3(x=x[0], y=x[1], z=x[2]),
                                     rotation=Q(x=r[0], y=r[1], z=r[2], w=r[3])))
                for p, c, x, r in zip(parents, children, trans[k], rot[k])]
        out.append(bytes(store.serialize_cdr(TF(transforms=msgs), TF_TYPE)))
    return out


def encode_string(text: str) -> bytes:
    """A serialized ``std_msgs/msg/String``."""
    store = _store()
    return bytes(store.serialize_cdr(store.types[STRING_TYPE](data=text), STRING_TYPE))


def decode(data: bytes, msgtype: str = TF_TYPE) -> Any:
    """Deserialize a TFMessage (or a String) with the Jazzy type store (for tests, tools)."""
    return _store().deserialize_cdr(data, msgtype)


def static_message(kin: Kinematics, stamp_ns: int, namespace: str = "",
                   reference: bool = True) -> bytes:
    """The ``/tf_static`` message: the fixed joints of the plant's arm and, with
    ``reference``, those of the reference arm and the identity from the plant's root link to
    the reference's root (so both arms are in one tree)."""
    fixed = kin.fixed_transforms()
    plant = frame_prefix(namespace)
    parts = [(fixed, plant, None)]
    if reference:
        ref = frame_prefix(namespace, True)
        ident = Transforms((kin.root,), (kin.root,), np.zeros((1, 1, 3)),
                           np.array([[[0.0, 0.0, 0.0, 1.0]]]))
        parts += [(ident, ref, plant), (fixed, ref, None)]
    store = _store()
    merged = []
    for tr, prefix, parent_prefix in parts:
        if not tr.parents:
            continue
        merged += list(store.deserialize_cdr(
            encode_tf(tr, [stamp_ns], prefix, parent_prefix)[0], TF_TYPE).transforms)
    return bytes(store.serialize_cdr(store.types[TF_TYPE](transforms=merged), TF_TYPE))


def check_rate(rate_hz: float, name: str = "tf_rate_hz") -> float:
    """A rate of ``/tf``: > 0 and finite (Hz).

    Raises
    ------
    FtcParameterError
        Naming ``name``.
    """
    try:
        value = float(rate_hz)
    except (TypeError, ValueError):
        raise FtcParameterError(name, f"expected a rate in Hz, got {rate_hz!r}") from None
    if not (np.isfinite(value) and value > 0):
        raise FtcParameterError(name, f"expected a rate > 0 Hz, got {rate_hz!r}")
    return value


class TfSource:
    """``/tf`` messages of one arm from its JointState stream, at a bounded rate.

    Parameters
    ----------
    kinematics : Kinematics
    prefix : str
        Frame prefix (:func:`frame_prefix`).
    rate_hz : float
        At most this many messages per second of header stamps: a message is made for a
        stamp at least ``1 / rate_hz`` after the last one made (the first always).
    joints : sequence of str, optional
        Names to use instead of the messages' own (in the order of their arrays).
    culprit : str
        Named in errors (the topic).
    """

    def __init__(self, kinematics: Kinematics, prefix: str = "",
                 rate_hz: float = DEFAULT_TF_RATE_HZ, joints: Sequence[str] | None = None,
                 culprit: str = "JointState") -> None:
        self.kin = kinematics
        self.prefix = prefix
        self.period_ns = int(round(1e9 / check_rate(rate_hz)))
        self.joints = None if joints is None else tuple(joints)
        self.culprit = culprit
        self._names: tuple[str, ...] | None = None
        self._sel: np.ndarray | None = None
        self._next = -(2**63)

    def due(self, stamp_ns: int) -> bool:
        """Whether a message at this stamp would be made (the rate's test)."""
        return stamp_ns >= self._next

    def selection(self, names: Sequence[str], n_values: int) -> np.ndarray:
        """The index map of :meth:`Kinematics.selection` for these names (cached).

        Raises
        ------
        FtcInputError
            Names that do not match the URDF, or ``joints`` of another length than the
            message's positions.
        """
        use = tuple(names) if self.joints is None else self.joints
        if self.joints is not None and len(self.joints) != n_values:
            from ftc_control.errors import FtcInputError
            raise FtcInputError(f"{self.culprit}: --joints names {len(self.joints)} joints "
                                f"{list(self.joints)}, the message has {n_values} positions")
        if use != self._names or self._sel is None:
            self._sel = self.kin.selection(use, self.culprit)
            self._names = use
        return self._sel

    def message(self, stamp_ns: int, names: Sequence[str], position: np.ndarray) -> bytes | None:
        """The TFMessage for one JointState, or None if not due or without positions.

        Raises
        ------
        FtcInputError
            See :meth:`selection`.
        """
        if stamp_ns < self._next or len(position) == 0 or not np.all(np.isfinite(position)):
            return None
        sel = self.selection(names, len(position))
        q = self.kin.full(position, sel)
        self._next = stamp_ns + self.period_ns
        return encode_tf(self.kin.moving_transforms(q), [stamp_ns], self.prefix)[0]


def thin(stamp_ns: np.ndarray, rate_hz: float) -> np.ndarray:
    """Indices of the samples :class:`TfSource` would turn into messages at ``rate_hz``.

    Parameters
    ----------
    stamp_ns : ndarray of int64, shape (K,)
        Nondecreasing stamps.

    Returns
    -------
    ndarray of intp
    """
    period = int(round(1e9 / check_rate(rate_hz)))
    keep = []
    nxt = -(2**63)
    for k, s in enumerate(np.asarray(stamp_ns, dtype=np.int64).tolist()):
        if s >= nxt:
            keep.append(k)
            nxt = s + period
    return np.asarray(keep, dtype=np.intp)


# --------------------------------------------------------------------------- one run's TF

#: Suffixes of the JointState topics that drive the arms, and their role (CONTRACT.md's
#: names): the plant's true state, its measurement where there is no ground truth, the
#: reference. Lower rank wins for the plant's arm.
SOURCES = (("/plant/ground_truth", "truth", 0), ("/ftc_controller/reference", "reference", 0),
           ("/joint_states", "truth", 1))


def role_of(topic: str) -> tuple[str, str, int] | None:
    """``(namespace, role, rank)`` of a JointState topic that drives an arm, else None.

    ``/oftc1/plant/ground_truth`` -> ``("/oftc1", "truth", 0)``; ``/joint_states`` ->
    ``("", "truth", 1)``; the observer's ``.../velocity_observer/joint_states`` -> None.
    """
    for suffix, role, rank in SOURCES:
        if topic.endswith(suffix):
            ns = topic[: -len(suffix)]
            if ns.endswith("/velocity_observer") or ns.endswith("velocity_observer"):
                return None
            return ns, role, rank
    return None


def topics_of(namespace: str) -> tuple[str, str, str]:
    """``(tf, tf_static, robot_description)`` topic names of a run's namespace."""
    ns = namespace.rstrip("/")
    return f"{ns}{TF_TOPIC}", f"{ns}{TF_STATIC_TOPIC}", f"{ns}{DESCRIPTION_TOPIC}"


class RunTf:
    """``/tf``, ``/tf_static`` and ``/robot_description`` of one run from its JointStates.

    Parameters
    ----------
    kinematics : Kinematics
    namespace : str
        The run's namespace (``""``: the contract's topics and frames at the root).
    rate_hz : float
        Rate of each arm's ``/tf`` (Hz).
    joints : sequence of str, optional
        Names for the JointStates' arrays instead of their own.
    topics : dict, optional
        ``{"truth": topic, "reference": topic}`` of the JointStates, named in errors.

    Notes
    -----
    :meth:`messages` returns what to write for one JointState: nothing while it is not due,
    else its ``/tf``, preceded (the first time) by ``/tf_static`` and ``/robot_description``
    with the same stamp.
    """

    def __init__(self, kinematics: Kinematics, namespace: str = "",
                 rate_hz: float = DEFAULT_TF_RATE_HZ, joints: Sequence[str] | None = None,
                 topics: dict[str, str] | None = None) -> None:
        self.kin = kinematics
        named = topics or {}
        self.namespace = namespace.rstrip("/")
        self.tf_topic, self.static_topic, self.description_topic = topics_of(self.namespace)
        self.sources = {
            role: TfSource(kinematics, frame_prefix(self.namespace, role == "reference"),
                           rate_hz, joints,
                           culprit=named.get(role, f"{self.namespace}{suffix}"))
            for suffix, role, _ in SOURCES[:2]}
        self.started = False

    def opening(self, stamp_ns: int) -> list[tuple[str, bytes]]:
        """``/tf_static`` and ``/robot_description`` (once)."""
        if self.started:
            return []
        self.started = True
        return [(self.static_topic, static_message(self.kin, stamp_ns, self.namespace)),
                (self.description_topic, encode_string(self.kin.text))]

    def messages(self, role: str, data: bytes) -> list[tuple[str, bytes]]:
        """What to write for one serialized JointState of ``role`` (``truth``/``reference``).

        Raises
        ------
        FtcInputError
            The message does not decode, or its joints do not match the URDF.
        """
        from ftc_control.messages.joint_state import decode_joint_state, peek_stamp

        src = self.sources[role]
        stamp = peek_stamp(data)
        if stamp is None or not src.due(stamp):
            return []
        js = decode_joint_state(data)
        msg = src.message(js.stamp_ns, js.names, js.position)
        if msg is None:
            return []
        return self.opening(js.stamp_ns) + [(self.tf_topic, msg)]


def qos_of(topic: str) -> tuple[bool, int]:
    """``(transient_local, depth)`` a TF topic is offered with: ``/tf`` volatile, depth 100;
    the static ones transient local, depth 1 (as robot_state_publisher offers them); all
    reliable."""
    return (False, 100) if topic.endswith(TF_TOPIC) else (True, 1)


def urdf_of(params: Any, default: Any) -> tuple[str, str]:
    """``(text, source)`` of a parameter set's robot: ``robot_description``, else the file
    ``urdf_path``, else the file ``default`` (the two-link arm's ``config/two_link.urdf``).

    Raises
    ------
    FtcParameterError
        If the file cannot be read.
    """
    from pathlib import Path

    text = str(params.get("robot_description", "") or "")
    if text:
        return text, "robot_description"
    path = Path(str(params.get("urdf_path", "") or default))
    try:
        return path.read_text(encoding="utf-8"), str(path)
    except OSError as exc:
        raise FtcParameterError("urdf_path", f"cannot read the URDF {path}: "
                                             f"{exc.strerror}") from None


def _parameter_table() -> list[Any]:
    from ftc_control.core.spec import ParamSpec

    return [
        ParamSpec("record_tf", "bool", True,
                  "write /tf (the plant's arm from /plant/ground_truth, or /joint_states where "
                  "there is none, and the reference arm under the frame prefix 'reference/' "
                  "from /ftc_controller/reference), /tf_static and /robot_description; a "
                  "namespaced run gets NS/tf ... with frames prefixed NS/", read_only=True),
        ParamSpec("tf_rate_hz", "double", DEFAULT_TF_RATE_HZ,
                  "rate of /tf per arm, by header stamp (Hz)", low=0.0, low_open=True,
                  read_only=True),
        ParamSpec("urdf_path", "string", "",
                  "the robot's URDF file for /tf and /robot_description; with "
                  "robot_description also '': config/two_link.urdf, the arm of eq. (49)",
                  read_only=True),
        ParamSpec("robot_description", "string", "",
                  "the robot's URDF as text, instead of urdf_path", read_only=True),
    ]


#: Parameters of the recorder's and the live view's TF (a table as in
#: ``core/simulation/scenario.py``).
TF_PARAMETERS = _parameter_table()
