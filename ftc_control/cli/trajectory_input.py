"""``TRAJ`` of ``ftc sim --trajectory`` and ``ftc send-trajectory``: a trajectory file or a bag.

A YAML file (``.yaml``/``.yml``, or any file that is not a bag) holds one command
(docs/trajectories.md), which arrives before the first sample. A bag (a rosbag2 directory,
``.mcap``, ``.db3`` or ROS 1 ``.bag``) gives every message of its JointTrajectory topic, each
arriving when it was recorded (:func:`ftc_control.report.from_bag.trajectory_commands`).
"""
from __future__ import annotations

from pathlib import Path

from ftc_control.core.control.trajectory import TrajectoryCommand
from ftc_control.errors import FtcBagError, FtcTrajectoryError
from ftc_control.messages.joint_trajectory import load_yaml

BAG_SUFFIXES = (".mcap", ".db3", ".bag")


def is_bag(path: Path) -> bool:
    """Whether ``path`` is a bag rather than a trajectory file."""
    return path.is_dir() or path.suffix in BAG_SUFFIXES


def load_events(path: str | Path, topic: str | None = None
                ) -> list[tuple[int, TrajectoryCommand]]:
    """The commands of ``path`` with their arrival (ns, -1: before the first sample).

    Raises
    ------
    FtcTrajectoryError
        For a file that is not a trajectory, or a bag message that cannot be decoded.
    FtcBagError
        For a bag without (or, without ``topic``, with several) JointTrajectory topics.
    """
    path = Path(path)
    if not path.exists():
        raise FtcTrajectoryError(str(path), "no such file or bag")
    if not is_bag(path):
        return [(-1, load_yaml(path))]
    from ftc_control.bags.reader import BagReader
    from ftc_control.report.from_bag import trajectory_commands, trajectory_topics

    with BagReader(path) as reader:
        topics = trajectory_topics(reader)
        if topic is None:
            if len(topics) != 1:
                raise FtcBagError(f"{path}: expected one topic of "
                                  f"trajectory_msgs/msg/JointTrajectory, found "
                                  f"{len(topics)}{': ' + ', '.join(topics) if topics else ''} "
                                  f"(choose one with --trajectory-topic)")
            topic = topics[0]
        elif topic not in topics:
            raise FtcBagError(f"{path}: no JointTrajectory topic {topic!r} (it has "
                              f"{', '.join(topics) or 'none'})")
        events = trajectory_commands(reader, topic)
    out = []
    for i, (arrival, cmd) in enumerate(events):
        if isinstance(cmd, FtcTrajectoryError):
            raise FtcTrajectoryError(f"{path}: {topic} message {i}", str(cmd))
        out.append((arrival, cmd))
    return out
