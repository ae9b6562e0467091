"""Test data shared by the bag tests (imported as ``bagdata``)."""
from __future__ import annotations


def joint_state(i: int):
    """A JointState whose content depends on ``i`` (rclpy message)."""
    from sensor_msgs.msg import JointState

    msg = JointState()
    msg.header.stamp.sec = 1000 + i // 1000
    msg.header.stamp.nanosec = (i % 1000) * 1_000_000
    msg.header.frame_id = f"f{i % 7}"
    msg.name = ["joint1", "joint2"]
    msg.position = [0.001 * i, -0.5 * i]
    msg.velocity = [float(i), 2.0] if i % 2 else []
    msg.effort = [1.5, float(-i)]
    return msg


def joint_state_bytes(i: int) -> bytes:
    """CDR bytes of :func:`joint_state` ``(i)``, exactly as a typed publisher sends them.

    rclpy's ``serialize_message`` pads its result to the *estimated* size (8
    zero bytes more for a JointState with an empty float64 array), which
    rosbags refuses ("CDR message size mismatch"); a typed rclpy publisher
    puts the exact bytes on the wire. The exact bytes are made here with the
    rosbags serializer and checked against rclpy's deserializer by the tests.
    """
    import numpy as np
    from rosbags.typesys import Stores, get_typestore

    store = _STORE.get("jazzy")
    if store is None:
        store = _STORE["jazzy"] = get_typestore(Stores.ROS2_JAZZY)
    m = joint_state(i)
    T = store.types
    obj = T["sensor_msgs/msg/JointState"](
        header=T["std_msgs/msg/Header"](
            stamp=T["builtin_interfaces/msg/Time"](sec=m.header.stamp.sec,
                                                   nanosec=m.header.stamp.nanosec),
            frame_id=m.header.frame_id),
        name=list(m.name), position=np.array(m.position, dtype=np.float64),
        velocity=np.array(m.velocity, dtype=np.float64),
        effort=np.array(m.effort, dtype=np.float64))
    return bytes(store.serialize_cdr(obj, "sensor_msgs/msg/JointState"))


_STORE: dict = {}
