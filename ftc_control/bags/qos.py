"""QoS profiles of bags: the version-9 dicts of ``offered_qos_profiles``.

Parsing and dumping are ``rosbags``' (:func:`rosbags.rosbag2.metadata.parse_qos` reads
version-9 lists and the YAML strings with integer policies of versions 4 to 8;
:func:`~rosbags.rosbag2.metadata.dump_qos_v9` writes the version-9 layout). What is
kept here is what neither ``rosbags`` nor ``mcap`` has: the normal form of a profile and
the default one. The conversions to and from rclpy's profiles are the nodes'
(:mod:`ftc_control.nodes.bag_qos`): nothing below ``nodes/`` imports rclpy.
"""
from __future__ import annotations

from typing import Any, Iterable, Mapping

import yaml

from ftc_control.errors import FtcBagError

#: ``{sec, nsec}`` of an infinite duration, as rmw writes it in Jazzy.
INFINITE = {"sec": 9223372036, "nsec": 854775807}


def normalize_profiles(profiles: Iterable[Mapping[str, Any]] | str | None,
                       culprit: str = "offered_qos_profiles") -> list[dict[str, Any]]:
    """Return QoS profiles in the version-9 layout (policy names, ``{sec, nsec}`` times).

    Parameters
    ----------
    profiles : list of dict, str or None
        Version-9 list, a version-4..8 YAML string (integer policies), or
        ``None``/``""`` (no profiles).
    culprit : str
        Named in error messages (e.g. the topic and file).

    Returns
    -------
    list of dict
        One dict per profile, as rosbag2 writes them; a policy ``rosbags`` does not
        know reads ``unknown``.

    Raises
    ------
    FtcBagError
        If the text is not YAML, not a list of mappings, or a profile lacks a field.
    """
    from rosbags.rosbag2.errors import ReaderError
    from rosbags.rosbag2.metadata import dump_qos_v9, parse_qos

    if not profiles:
        return []
    if isinstance(profiles, str):
        try:  # rosbags parses the YAML too, but its error would not name the topic
            profiles = yaml.safe_load(profiles)
        except yaml.YAMLError as exc:
            raise FtcBagError(f"{culprit}: not valid YAML ({exc})") from None
        if not profiles:
            return []
    if isinstance(profiles, (str, Mapping)) or not isinstance(profiles, Iterable):
        raise FtcBagError(f"{culprit}: expected a list of QoS profiles, got {profiles!r}")
    items = list(profiles)
    for item in items:
        if not isinstance(item, Mapping):
            raise FtcBagError(f"{culprit}: expected a QoS mapping, got {item!r}")
    try:
        return [dict(p) for p in dump_qos_v9(parse_qos(items))]  # type: ignore[arg-type]
    except KeyError as exc:
        raise FtcBagError(f"{culprit}: QoS profile lacks {exc.args[0]!r}") from None
    except (ReaderError, TypeError, ValueError) as exc:
        raise FtcBagError(f"{culprit}: not a QoS profile ({exc})") from None


def default_profile(*, reliable: bool = True, transient_local: bool = False,
                    depth: int = 10) -> dict[str, Any]:
    """Return one offered profile in the version-9 layout.

    Parameters
    ----------
    reliable : bool
        Reliability ``reliable`` (else ``best_effort``).
    transient_local : bool
        Durability ``transient_local`` (else ``volatile``).
    depth : int
        History depth (``keep_last``).

    Returns
    -------
    dict
        The profile; durations infinite as a Jazzy publisher offers them.
    """
    return {
        "history": "keep_last",
        "depth": int(depth),
        "reliability": "reliable" if reliable else "best_effort",
        "durability": "transient_local" if transient_local else "volatile",
        "deadline": dict(INFINITE),
        "lifespan": dict(INFINITE),
        "liveliness": "automatic",
        "liveliness_lease_duration": dict(INFINITE),
        "avoid_ros_namespace_conventions": False,
    }


def dump_profiles(profiles: list[dict[str, Any]]) -> str:
    """Serialize profiles as the YAML text rosbag2 puts in an MCAP channel's metadata.

    Parameters
    ----------
    profiles : list of dict
        Version-9 profiles (see :func:`normalize_profiles`).

    Returns
    -------
    str
        ``""`` for no profiles, else a YAML list.
    """
    if not profiles:
        return ""
    return yaml.safe_dump(profiles, sort_keys=False, default_flow_style=False).rstrip("\n")

