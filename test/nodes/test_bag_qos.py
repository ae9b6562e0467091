"""QoS between rclpy and bags' version-9 dicts (the recorder's offer, the player's request)."""
from __future__ import annotations

from ftc_control.bags import qos
from ftc_control.nodes import bag_qos


def test_qos_from_rclpy_round_trips_through_rosbags():
    from rclpy.duration import Duration
    from rclpy.qos import (DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile,
                           ReliabilityPolicy)
    prof = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=7,
                      reliability=ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL,
                      deadline=Duration(seconds=1, nanoseconds=5),
                      liveliness=LivelinessPolicy.MANUAL_BY_TOPIC)
    d = bag_qos.from_rclpy(prof)  # durations not set are 0 in rclpy (a publisher's are infinite)
    assert d == {"history": "keep_last", "depth": 7, "reliability": "best_effort",
                 "durability": "transient_local", "deadline": {"sec": 1, "nsec": 5},
                 "lifespan": {"sec": 0, "nsec": 0}, "liveliness": "manual_by_topic",
                 "liveliness_lease_duration": {"sec": 0, "nsec": 0},
                 "avoid_ros_namespace_conventions": False}
    assert qos.normalize_profiles([d]) == [d]
    back = bag_qos.adapted_profile([d], depth=3)
    assert (back.reliability, back.durability, back.depth) == (
        ReliabilityPolicy.BEST_EFFORT, DurabilityPolicy.TRANSIENT_LOCAL, 3)
    both = bag_qos.adapted_profile([d, qos.default_profile()], depth=3)
    assert (both.reliability, both.durability) == (ReliabilityPolicy.BEST_EFFORT,
                                                   DurabilityPolicy.VOLATILE)
