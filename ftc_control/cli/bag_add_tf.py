"""``ftc bag add-tf IN OUT --urdf FILE``: a bag with ``/tf``, ``/tf_static`` and
``/robot_description`` added.

OUT is a new rosbag2 bag (MCAP) holding every message of IN with its topic, type, QoS, log
and publish time and its bytes unchanged (a ROS 1 ``.bag`` comes out as ROS 2 CDR, as
``bags.reader`` reads it), plus the transforms of the URDF's links computed from a JointState
topic of IN (:mod:`ftc_control.messages.tf`, the recorder's and ``ftc sim``'s): the plant's
arm from ``/plant/ground_truth``, else ``/joint_states``, else the bag's only JointState
topic (``--topic`` chooses), and the reference arm under ``reference/`` from
``/ftc_controller/reference`` when IN has it. Each TF message follows the JointState it
comes from, at its log time. Also ``python -m ftc_control.cli.bag_add_tf``.
"""
from __future__ import annotations

import argparse
import shutil
import sys
import warnings
from pathlib import Path
from typing import Any, Sequence

from ftc_control.errors import FtcBagError, FtcError, FtcParameterError

JOINT_STATE = "sensor_msgs/msg/JointState"


def _add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("input", metavar="IN", help="a rosbag2 bag (directory, .mcap, .db3) or a "
                                               "ROS 1 .bag file")
    p.add_argument("output", metavar="OUT", help="the new bag directory (must not exist)")
    p.add_argument("--urdf", metavar="FILE",
                   help="the robot's URDF (a path or package://...); default: the bag's own "
                        "/robot_description, else config/two_link.urdf (the arm of eq. (49))")
    p.add_argument("--joints", nargs="+", metavar="NAME",
                   help="URDF joint names of the JointState arrays, in their order (for a "
                        "log whose names differ from the URDF's, or are empty)")
    p.add_argument("--topic", metavar="T",
                   help="the JointState topic of the arm (default: /plant/ground_truth, else "
                        "/joint_states, else the only JointState topic)")
    p.add_argument("--reference-topic", metavar="T",
                   help="the reference arm's JointState topic (default: "
                        "/ftc_controller/reference in the arm's namespace, if present)")
    p.add_argument("--tf-rate", type=float, default=50.0, metavar="HZ",
                   help="rate of /tf per arm, by header stamp (default: 50)")
    p.add_argument("--quiet", action="store_true", help="no progress output")


def register(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``add-tf`` to the ``ftc bag`` sub-commands."""
    p = subparsers.add_parser(
        "add-tf", help="a copy of a bag with /tf, /tf_static and /robot_description added",
        description="Write OUT: every message of IN unchanged (topic, type, QoS, log and "
                    "publish time, bytes), plus /tf (the links of the URDF, from a JointState "
                    "topic: the plant's arm, and the reference arm under the frame prefix "
                    "'reference/' when the bag has /ftc_controller/reference), /tf_static "
                    "(fixed joints) and /robot_description (the URDF text, transient local), "
                    "so that Foxglove's 3D panel draws the arm.",
        epilog="example: ftc bag add-tf robot_log.bag robot_log_tf --urdf ur10e.urdf\n"
               "         ftc bag add-tf run/bag run/bag_tf --urdf robot.urdf --joints j1 j2 j3",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    _add_arguments(p)
    p.set_defaults(func=run)
    return p


def _pick(reader: Any, wanted: str | None) -> str:
    from ftc_control.messages import tf

    joint_topics = [t.topic for t in reader.topics if t.msgtype == JOINT_STATE]
    if wanted is not None:
        if wanted not in joint_topics:
            raise FtcError(f"--topic {wanted}: not a {JOINT_STATE} topic of '{reader.path}' "
                           f"(its JointState topics: {joint_topics or 'none'})")
        return wanted
    if not joint_topics:
        raise FtcBagError(f"bag '{reader.path}' has no {JOINT_STATE} topic to compute /tf from "
                          f"(its topics: {[t.topic for t in reader.topics]})")
    ranked = sorted((role[2], t) for t in joint_topics
                    if (role := tf.role_of(t)) is not None and role[1] == "truth")
    if ranked and (len(ranked) == 1 or ranked[0][0] < ranked[1][0]):
        return ranked[0][1]
    if len(joint_topics) == 1:
        return joint_topics[0]
    raise FtcError(f"bag '{reader.path}' has several JointState topics {joint_topics}: choose "
                   "the arm's with --topic")


def add_tf(input_path: str | Path, output_path: str | Path, *, urdf: str | None = None,
           joints: Sequence[str] | None = None, topic: str | None = None,
           reference_topic: str | None = None, rate_hz: float = 50.0,
           progress: Any = None) -> dict[str, int]:
    """Write OUT = IN + ``/tf``, ``/tf_static``, ``/robot_description``; returns the counts
    of the added topics.

    Raises
    ------
    FtcBagError
        IN unreadable or without a JointState topic, OUT existing, IN with TF already.
    FtcInputError
        The JointState's joints do not match the URDF (both lists named).
    FtcParameterError
        A bad URDF or rate.
    """
    from ftc_control.bags.qos import default_profile
    from ftc_control.bags.reader import BagReader
    from ftc_control.bags.writer import BagWriter
    from ftc_control.core.dynamics.kinematics import Kinematics
    from ftc_control.core.dynamics.urdf import resolve_urdf_path
    from ftc_control.core.simulation.scenario import config_dir
    from ftc_control.messages import tf
    from ftc_control.messages.joint_state import decode_joint_state

    tf.check_rate(rate_hz, "--tf-rate")
    out = Path(output_path)
    if out.exists():
        raise FtcBagError(f"bag '{out}' exists already; refusing to overwrite it (choose a new "
                          "output directory)")
    with BagReader(input_path) as reader:
        truth = _pick(reader, topic)
        role = tf.role_of(truth)
        ns = role[0] if role is not None else ""
        names = {t.topic: t for t in reader.topics}
        if reference_topic is None:
            guess = f"{ns}/ftc_controller/reference"
            reference_topic = guess if names.get(guess, None) is not None and \
                names[guess].msgtype == JOINT_STATE else None
        elif names.get(reference_topic) is None or names[reference_topic].msgtype != JOINT_STATE:
            raise FtcError(f"--reference-topic {reference_topic}: not a {JOINT_STATE} topic of "
                           f"'{reader.path}'")
        added = tf.topics_of(ns)
        if have := [t for t in added if t in names]:
            raise FtcBagError(f"bag '{reader.path}' has {have} already: nothing to add (OUT "
                              "would hold two of them)")
        if urdf:
            try:
                path = resolve_urdf_path(urdf)
            except FtcParameterError as exc:
                raise FtcParameterError("--urdf", str(exc).split(": ", 1)[-1]) from None
            kin = Kinematics(path.read_text(encoding="utf-8"), str(path), "--urdf")
        elif "/robot_description" in names:
            data = next(reader.messages(["/robot_description"]))[3]
            kin = Kinematics(reader.deserialize(data, tf.STRING_TYPE).data,
                             f"/robot_description of '{reader.path}'")
        else:
            path = config_dir() / "two_link.urdf"
            kin = Kinematics(path.read_text(encoding="utf-8"), str(path))
        roles = {truth: "truth"}
        if reference_topic is not None:
            roles[reference_topic] = "reference"
        run = tf.RunTf(kin, ns, rate_hz, joints, {v: k for k, v in roles.items()})
        # the names are checked before anything is written
        for t in (truth, reference_topic):
            if t is None or not names[t].count:
                continue
            first = decode_joint_state(next(reader.messages([t]))[3])
            run.sources["truth" if t == truth else "reference"].selection(
                first.names, len(first.position))
        total = max(1, reader.message_count)
        try:
            with BagWriter(out, chunk_duration_s=None) as bag:
                for t in reader.topics:
                    meta = reader.topic_metadata(t.topic)
                    bag.add_topic(t.topic, t.msgtype, qos=t.qos or None,
                                  type_hash=meta["type_hash"] or None,
                                  definition=meta["definition"] or None)
                for name, msgtype in zip(added, (tf.TF_TYPE, tf.TF_TYPE, tf.STRING_TYPE)):
                    latched, depth = tf.qos_of(name)
                    bag.add_topic(name, msgtype, qos=[default_profile(transient_local=latched,
                                                                      depth=depth)])
                for i, m in enumerate(reader.entries()):
                    bag.write(m.topic, m.log_time_ns, m.data, publish_time_ns=m.publish_time_ns)
                    kind = roles.get(m.topic)
                    if kind is not None:
                        for name, blob in run.messages(kind, m.data):
                            bag.write(name, m.log_time_ns, blob)
                    if progress is not None and not i % 20000:
                        progress(i / total)
                counts = {t: bag.topic_counts.get(t, 0) for t in added}
        except BaseException:
            shutil.rmtree(out, ignore_errors=True)   # no half-written bag
            raise
    if progress is not None:
        progress(1.0)
    return counts


def run(args: argparse.Namespace) -> int:
    """Run ``ftc bag add-tf``."""
    from ftc_control.bags.reader import BagWarning
    from ftc_control.cli.progress import Progress

    progress = Progress("ftc bag add-tf", enabled=not args.quiet)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", BagWarning)
        counts = add_tf(args.input, args.output, urdf=args.urdf, joints=args.joints,
                        topic=args.topic, reference_topic=args.reference_topic,
                        rate_hz=args.tf_rate, progress=progress)
    if not args.quiet:
        print(f"wrote {args.output}: every message of {args.input}, plus "
              + ", ".join(f"{n} on {t}" for t, n in counts.items()), file=sys.stderr)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m ftc_control.cli.bag_add_tf``."""
    p = argparse.ArgumentParser(prog="ftc bag add-tf")
    _add_arguments(p)
    args = p.parse_args(argv)
    try:
        return run(args)
    except FtcError as exc:
        print(f"ftc bag add-tf: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
