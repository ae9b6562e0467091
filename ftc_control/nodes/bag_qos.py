"""QoS between rclpy and bags: what a recorder offers and what a player asks for.

The version-9 dicts are :mod:`ftc_control.bags.qos`'s; here are the two conversions that need
rclpy: a publisher's profile as a dict (the recorder offers what its publishers offer), and
the rclpy profile a recorder or a player uses against a set of recorded publishers (rosbag2's
rule).
"""
from __future__ import annotations

from typing import Any

from ftc_control.bags.qos import INFINITE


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
    from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness,
                                    QosReliability, QosTime)
    from rosbags.rosbag2.metadata import dump_qos_v9

    def duration(d: Any) -> QosTime:
        ns = int(d.nanoseconds)
        if ns >= 9223372036854775807 or ns < 0:
            return QosTime(INFINITE["sec"], INFINITE["nsec"])
        return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)

    def policy(enum: Any, value: Any) -> Any:
        try:  # rclpy's policy enums and rosbags' both have rmw's integer values
            return enum(int(value))
        except ValueError:
            return enum.UNKNOWN

    qos = Qos(policy(QosHistory, profile.history), int(profile.depth),
              policy(QosReliability, profile.reliability),
              policy(QosDurability, profile.durability), duration(profile.deadline),
              duration(profile.lifespan), policy(QosLiveliness, profile.liveliness),
              duration(profile.liveliness_lease_duration),
              bool(profile.avoid_ros_namespace_conventions))
    return dict(dump_qos_v9([qos])[0])


def adapted_profile(offered: list[dict[str, Any]], *, depth: int) -> Any:
    """Return an rclpy profile compatible with every offered profile.

    Reliable only if every profile is reliable, transient-local only if every
    profile is (rosbag2's rule for recording and playback), history
    ``keep_last`` with ``depth``.

    Parameters
    ----------
    offered : list of dict
        Version-9 offered profiles (may be empty: reliable, volatile).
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
