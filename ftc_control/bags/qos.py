"""QoS profiles as rosbag2 stores them (``offered_qos_profiles``).

rosbag2 metadata version 9 stores each profile as a mapping with policy names
(``history: keep_last``, ``reliability: reliable`` ...); versions 4 to 8 store a
YAML *string* with the policies as integers (the rmw enum values). This module
reads both into one normal form, a list of dicts in the version-9 layout, and
converts to and from rclpy's :class:`~rclpy.qos.QoSProfile` (imported lazily,
so the bag readers work without rclpy).
"""
from __future__ import annotations

from typing import Any, Iterable, Mapping

import yaml

from ftc_control.errors import FtcBagError

#: ``{sec, nsec}`` of an infinite duration, as rmw writes it in Jazzy.
INFINITE = {"sec": 9223372036, "nsec": 854775807}
#: Other spellings of "infinite" written by older rmw implementations.
_OLD_INFINITES = {(2147483647, 4294967295), (2147483647, 999999999), (9223372036, 854775807)}
ZERO = {"sec": 0, "nsec": 0}

_HISTORY = {0: "system_default", 1: "keep_last", 2: "keep_all", 3: "unknown"}
_RELIABILITY = {0: "system_default", 1: "reliable", 2: "best_effort", 3: "unknown",
                4: "best_available"}
_DURABILITY = {0: "system_default", 1: "transient_local", 2: "volatile", 3: "unknown",
               4: "best_available"}
_LIVELINESS = {0: "system_default", 1: "automatic", 2: "manual_by_node", 3: "manual_by_topic",
               4: "unknown", 5: "best_available"}
_POLICIES = {"history": _HISTORY, "reliability": _RELIABILITY, "durability": _DURABILITY,
             "liveliness": _LIVELINESS}
_TIMES = ("deadline", "lifespan", "liveliness_lease_duration")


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


def _policy(key: str, value: Any, culprit: str) -> str:
    table = _POLICIES[key]
    if isinstance(value, bool):
        raise FtcBagError(f"{culprit}: QoS {key} must be a name or an integer, got {value!r}")
    if isinstance(value, int):
        if value not in table:
            raise FtcBagError(
                f"{culprit}: QoS {key} {value} is not one of {sorted(table)}") from None
        return table[value]
    if isinstance(value, str) and value.lower() in table.values():
        return value.lower()
    raise FtcBagError(
        f"{culprit}: QoS {key} must be one of {sorted(table.values())}, got {value!r}")


def _time(value: Any, key: str, culprit: str) -> dict[str, int]:
    if not isinstance(value, Mapping) or "sec" not in value or "nsec" not in value:
        raise FtcBagError(f"{culprit}: QoS {key} must be a mapping with sec and nsec, "
                          f"got {value!r}")
    try:
        sec, nsec = int(value["sec"]), int(value["nsec"])
    except (TypeError, ValueError):
        raise FtcBagError(f"{culprit}: QoS {key} sec/nsec must be integers, "
                          f"got {value!r}") from None
    if (sec, nsec) in _OLD_INFINITES:
        return dict(INFINITE)
    return {"sec": sec, "nsec": nsec}


def normalize_profiles(profiles: Iterable[Mapping[str, Any]] | str | None,
                       culprit: str = "offered_qos_profiles") -> list[dict[str, Any]]:
    """Return QoS profiles in the version-9 layout.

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
        One dict per profile, keys in rosbag2's order; infinite durations of
        older rmw versions mapped to Jazzy's ``INFINITE``.

    Raises
    ------
    FtcBagError
        If the text is not YAML or a profile lacks a policy.
    """
    if profiles is None or profiles == "" or profiles == []:
        return []
    if isinstance(profiles, str):
        try:
            loaded = yaml.safe_load(profiles)
        except yaml.YAMLError as exc:
            raise FtcBagError(f"{culprit}: not valid YAML ({exc})") from None
        if loaded is None:
            return []
        profiles = loaded
    if isinstance(profiles, Mapping) or not isinstance(profiles, Iterable):
        raise FtcBagError(f"{culprit}: expected a list of QoS profiles, got {profiles!r}")
    out: list[dict[str, Any]] = []
    for item in profiles:
        if not isinstance(item, Mapping):
            raise FtcBagError(f"{culprit}: expected a QoS mapping, got {item!r}")
        try:
            prof = {
                "history": _policy("history", item["history"], culprit),
                "depth": int(item.get("depth", 0)),
                "reliability": _policy("reliability", item["reliability"], culprit),
                "durability": _policy("durability", item["durability"], culprit),
                "deadline": _time(item.get("deadline", ZERO), "deadline", culprit),
                "lifespan": _time(item.get("lifespan", ZERO), "lifespan", culprit),
                "liveliness": _policy("liveliness", item.get("liveliness", 1), culprit),
                "liveliness_lease_duration": _time(
                    item.get("liveliness_lease_duration", ZERO), "liveliness_lease_duration",
                    culprit),
                "avoid_ros_namespace_conventions": bool(
                    item.get("avoid_ros_namespace_conventions", False)),
            }
        except KeyError as exc:
            raise FtcBagError(f"{culprit}: QoS profile lacks {exc.args[0]!r}: {dict(item)}") \
                from None
        out.append(prof)
    return out


def dump_profiles(profiles: list[dict[str, Any]]) -> str:
    """Serialize profiles as the YAML text rosbag2 puts in an MCAP channel's metadata.

    Parameters
    ----------
    profiles : list of dict
        Normalized profiles (see :func:`normalize_profiles`).

    Returns
    -------
    str
        ``""`` for no profiles, else a YAML list.
    """
    if not profiles:
        return ""
    return yaml.safe_dump(profiles, sort_keys=False, default_flow_style=False).rstrip("\n")


def from_rclpy(profile: Any) -> dict[str, Any]:
    """Return the version-9 dict of an rclpy :class:`~rclpy.qos.QoSProfile`.

    Parameters
    ----------
    profile : rclpy.qos.QoSProfile
        A profile, e.g. from ``Node.get_publishers_info_by_topic``.

    Returns
    -------
    dict
        The profile in the layout of :func:`normalize_profiles`.
    """
    def duration(d: Any) -> dict[str, int]:
        ns = int(d.nanoseconds)
        if ns >= 9223372036854775807 or ns < 0:
            return dict(INFINITE)
        return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}

    return {
        "history": _HISTORY.get(int(profile.history), "unknown"),
        "depth": int(profile.depth),
        "reliability": _RELIABILITY.get(int(profile.reliability), "unknown"),
        "durability": _DURABILITY.get(int(profile.durability), "unknown"),
        "deadline": duration(profile.deadline),
        "lifespan": duration(profile.lifespan),
        "liveliness": _LIVELINESS.get(int(profile.liveliness), "unknown"),
        "liveliness_lease_duration": duration(profile.liveliness_lease_duration),
        "avoid_ros_namespace_conventions": bool(profile.avoid_ros_namespace_conventions),
    }


def adapted_profile(offered: list[dict[str, Any]], *, depth: int) -> Any:
    """Return an rclpy profile compatible with every offered profile.

    Reliable only if every profile is reliable, transient-local only if every
    profile is (rosbag2's rule for recording and playback), history
    ``keep_last`` with ``depth``.

    Parameters
    ----------
    offered : list of dict
        Normalized offered profiles (may be empty: reliable, volatile).
    depth : int
        History depth of the returned profile.

    Returns
    -------
    rclpy.qos.QoSProfile
    """
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    reliable = all(p["reliability"] == "reliable" for p in offered)
    transient = bool(offered) and all(p["durability"] == "transient_local" for p in offered)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if transient
                    else DurabilityPolicy.VOLATILE),
    )
