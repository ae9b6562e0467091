"""``ftc send-trajectory``: publish a trajectory file (or a bag's trajectories) to a controller.

The command a user, a script or a test gives a running ``ftc_controller`` (with
``reference_type: trajectory``), as one would publish to a joint_trajectory_controller's
``~/joint_trajectory``. The message is published reliable (as the controller subscribes) once
the topic has a subscriber, and the command waits until every subscriber acknowledged it.
"""
from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from typing import Any

from ftc_control.errors import FtcError

DEFAULT_TOPIC = "/ftc_controller/joint_trajectory"


def register(sub: Any) -> None:
    """Add ``send-trajectory`` to the ``ftc`` sub-commands."""
    p = sub.add_parser(
        "send-trajectory", help="publish a trajectory file to a running ftc_controller",
        description="Publish TRAJ as trajectory_msgs/msg/JointTrajectory to a running "
                    "ftc_controller (reference_type: trajectory), as one publishes to "
                    "ros2_control's joint_trajectory_controller. TRAJ is a trajectory file "
                    "(YAML: joint_names, points with positions [velocities, accelerations] "
                    "and time_from_start in seconds; optional header.stamp) or a bag, whose "
                    "JointTrajectory messages are published with their recorded spacing. "
                    "header.stamp 0 means: start when the controller takes it in (its now: "
                    "the measurement it answers next); a stamp in the controller's time "
                    "(simulated time in lockstep) starts it then. Uses ROS_DOMAIN_ID; DDS "
                    "stays on this machine unless ROS_AUTOMATIC_DISCOVERY_RANGE says "
                    "otherwise.",
        epilog="example: ftc send-trajectory config/panda_waypoints.yaml\n"
               "         ftc send-trajectory traj.yaml --stamp 2.0 --topic "
               "/panda/ftc_controller/joint_trajectory\n"
               "see docs/trajectories.md for the semantics",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("trajectory", metavar="TRAJ", help="trajectory file (YAML) or bag")
    p.add_argument("--topic", default=DEFAULT_TOPIC,
                   help=f"topic to publish on (default: {DEFAULT_TOPIC})")
    p.add_argument("--stamp", type=float, metavar="S",
                   help="header.stamp in seconds of the controller's clock (default: the "
                        "file's header.stamp, else 0: start when it is taken in)")
    p.add_argument("--trajectory-topic", metavar="TOPIC",
                   help="with a bag: its JointTrajectory topic (default: the only one)")
    p.add_argument("--wait", type=float, default=10.0, metavar="S",
                   help="wait up to S seconds for the subscribers (default: 10)")
    p.add_argument("--subscribers", type=int, default=1, metavar="N",
                   help="publish once the topic has N subscribers (default: 1; e.g. 2: the "
                        "controller and a bag_recorder that should record it)")
    p.add_argument("--quiet", action="store_true", help="say nothing on success")
    p.set_defaults(func=run)


#: A Fast DDS profile for this process's writers: a heartbeat every 50 ms (Fast DDS's default
#: is 3 s, and a reliable reader acknowledges on a heartbeat, so the wait for the
#: acknowledgment of a command took 3 s; with this, 0.05 s here).
QUICK_HEARTBEAT = """<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="ftc_quick_heartbeat" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>50000000</nanosec></heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
"""


def quick_acknowledgments() -> None:
    """Make the Fast DDS writers this process creates from now on send heartbeats every
    50 ms (:data:`QUICK_HEARTBEAT`), unless a profiles file is set already (the user's own
    wins). Call it before the process's first rclpy context; child processes started with
    an environment copied before it are not affected."""
    import atexit
    import os
    import tempfile

    if os.environ.get("FASTRTPS_DEFAULT_PROFILES_FILE") or \
            os.environ.get("FASTDDS_DEFAULT_PROFILES_FILE"):
        return
    fd, path = tempfile.mkstemp(prefix="ftc_quick_heartbeat_", suffix=".xml")
    with os.fdopen(fd, "w") as f:
        f.write(QUICK_HEARTBEAT)
    atexit.register(os.unlink, path)
    os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = path


def run(args: argparse.Namespace) -> int:
    """Run ``ftc send-trajectory``."""
    from ftc_control.cli.trajectory_input import load_events
    from ftc_control.messages.joint_trajectory import to_cdr

    if args.subscribers < 1:
        raise FtcError(f"--subscribers: expected a count >= 1, got {args.subscribers}")
    if not (args.wait >= 0):
        raise FtcError(f"--wait: expected seconds >= 0, got {args.wait}")
    if args.stamp is not None and not (args.stamp >= 0):
        raise FtcError(f"--stamp: expected seconds >= 0, got {args.stamp}")
    events = load_events(args.trajectory, args.trajectory_topic)
    if args.stamp is not None:
        events = [(t, replace(cmd, stamp_ns=int(round(args.stamp * 1e9)))) for t, cmd in events]
    quick_acknowledgments()   # the wait for the acknowledgment below: 0.05 s, not 3 s
    import rclpy
    from rclpy.context import Context
    from rclpy.duration import Duration
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from trajectory_msgs.msg import JointTrajectory

    ctx = Context()
    rclpy.init(context=ctx, args=[])
    node = rclpy.create_node("ftc_send_trajectory", context=ctx)
    try:
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=max(10, len(events)),
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
        pub = node.create_publisher(JointTrajectory, args.topic, qos)
        deadline = time.monotonic() + args.wait
        while pub.get_subscription_count() < args.subscribers:
            if time.monotonic() > deadline:
                print(f"ftc send-trajectory: error: {pub.get_subscription_count()} of "
                      f"{args.subscribers} subscriber(s) on {pub.topic_name} within "
                      f"{args.wait:g} s (is ftc_controller running, on this ROS_DOMAIN_ID, "
                      f"with this topic?)", file=sys.stderr)
                return 1
            time.sleep(0.02)
        time.sleep(0.2)    # announced is not yet matched: give the matching a moment
        first = events[0][0] if events else 0
        t0 = time.monotonic()
        for arrival, cmd in events:
            wait = (arrival - first) * 1e-9 - (time.monotonic() - t0)
            if wait > 0:
                time.sleep(wait)
            pub.publish(to_cdr(cmd))
            if not args.quiet:
                print(f"ftc send-trajectory: published a trajectory ({cmd.describe()}) on "
                      f"{pub.topic_name} to {pub.get_subscription_count()} subscriber(s)",
                      file=sys.stderr)
        if not pub.wait_for_all_acked(Duration(seconds=5.0)):
            print("ftc send-trajectory: warning: not every subscriber acknowledged the "
                  "trajectory within 5 s", file=sys.stderr)
            return 1
        return 0
    finally:
        node.destroy_node()
        ctx.try_shutdown()
