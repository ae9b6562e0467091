"""Node ``bag_recorder``: record topics to a rosbag2 bag with MCAP storage.

Command line (plain options before ``--ros-args``)::

    bag_recorder -o DIR [TOPIC ...] [--regex RE] [--exclude RE] [--max-duration S]
                 [--compression zstd] [--max-bag-size BYTES] [--max-bag-duration S]

With no TOPIC and no ``--regex`` every topic is recorded, including topics that
appear later (the graph is polled every ``--discovery-period`` seconds).

Each topic is subscribed *serialized* (``raw=True``): the bytes go to the bag
untouched. The subscription's QoS matches the publishers (reliable only if all
are, transient-local only if all are) with a deep history, so that bursts are
buffered by DDS. A callback drains its subscription completely (one executor
wake-up per burst, not per message). Each message is stamped with its receive
time (rmw's ``received_timestamp``; the node clock if ``use_sim_time``) as log
time and the publisher's ``source_timestamp`` as publish time.

On SIGINT or SIGTERM the recorder drains every subscription once more and
finalizes the bag (last chunk, summary, metadata.yaml); exit status 0.

Beside the recorded topics it writes ``/tf``, ``/tf_static`` and ``/robot_description``
(:mod:`ftc_control.messages.tf`): the plant's arm from ``/plant/ground_truth`` (or
``/joint_states`` where a namespace has no ground truth) and the reference arm from
``/ftc_controller/reference`` under the frame prefix ``reference/``, each at
``tf_rate_hz`` (default 50 Hz) of header stamps, with the log time of the JointState it
comes from. The URDF is ``robot_description`` / ``urdf_path``, else the two-link arm's
``config/two_link.urdf``. ROS parameters: ``record_tf``, ``tf_rate_hz``, ``urdf_path``,
``robot_description`` (``messages.tf.TF_PARAMETERS``). JointStates whose names do not match
the URDF get no TF (said once); the recording goes on.
"""
from __future__ import annotations

import argparse
import importlib
import re
import sys
import time
from pathlib import Path
from typing import Any, Callable, Sequence

from rclpy.context import Context
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.utilities import remove_ros_args

from ftc_control.nodes import bag_qos
from ftc_control.bags.gaps import GapTracker
from ftc_control.bags.qos import default_profile
from ftc_control.bags.writer import BagWriter
from ftc_control.errors import FtcBagError, FtcInputError, FtcParameterError
from ftc_control.nodes.common import Throttle
from ftc_control.messages.joint_state import peek_stamp

#: History depth of the recording subscriptions (messages buffered per topic).
DEPTH = 10000
#: Write the open chunk when it is older than this (bounds a crash's loss in time).
FLUSH_PERIOD_S = 1.0


def message_class(msgtype: str) -> Any:
    """Import the rclpy message class of ``pkg/msg/Type``.

    Parameters
    ----------
    msgtype : str
        Type name.

    Returns
    -------
    type
        The generated Python class.

    Raises
    ------
    FtcBagError
        If the package or the type is not installed.
    """
    parts = msgtype.split("/")
    if len(parts) == 2:
        parts = [parts[0], "msg", parts[1]]
    if len(parts) != 3:
        raise FtcBagError(f"message type '{msgtype}': expected 'pkg/msg/Type'")
    try:
        module = importlib.import_module(f"{parts[0]}.{parts[1]}")
        return getattr(module, parts[2])
    except (ImportError, AttributeError):
        raise FtcBagError(f"message type '{msgtype}': no Python module '{parts[0]}.{parts[1]}' "
                          f"with class '{parts[2]}' is installed") from None


def type_hash_text(type_hash: Any) -> str:
    """Return an rclpy ``TypeHash`` as rosbag2 writes it (``RIHS01_<hex>``), ``""`` if unset.

    Parameters
    ----------
    type_hash : rclpy.type_hash.TypeHash or None
        E.g. ``TopicEndpointInfo.topic_type_hash``.

    Returns
    -------
    str
    """
    version = getattr(type_hash, "version", -1)
    value = getattr(type_hash, "value", b"")
    if not isinstance(version, int) or version < 1 or not value:
        return ""
    return f"RIHS{version:02d}_{bytes(value).hex()}"


def _stamped(cls: Any, msgtype: str) -> bool:
    """Whether a message type starts with a stamp (a std_msgs/Header, or a Clock's time),
    so that :func:`peek_stamp` reads it."""
    if msgtype == "rosgraph_msgs/msg/Clock":
        return True
    try:
        fields = list(cls.get_fields_and_field_types().values())
    except AttributeError:
        return False
    return bool(fields) and fields[0] == "std_msgs/Header"


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of the plain (non-ROS) options."""
    p = argparse.ArgumentParser(
        prog="bag_recorder",
        description="Record ROS 2 topics to a rosbag2 bag (metadata v9, MCAP storage, "
                    "serialized CDR messages). Stop with Ctrl-C or SIGTERM: the bag is "
                    "finalized. ROS arguments go after --ros-args.",
        epilog="It also writes /tf (the plant's arm and the reference arm, from the URDF), "
               "/tf_static and /robot_description; ROS parameters record_tf (true), "
               "tf_rate_hz (50), urdf_path, robot_description (default: the two-link arm's "
               "config/two_link.urdf).\n"
               "example: bag_recorder -o run1/bag --exclude '^/rosout$' --compression zstd\n"
               "         bag_recorder -o run1/bag --ros-args -p urdf_path:=robot.urdf",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("-o", "--output", required=True, metavar="DIR",
                   help="bag directory to create (must not exist)")
    p.add_argument("topics", nargs="*", metavar="TOPIC",
                   help="topics to record (default: all, including ones that appear later)")
    p.add_argument("--regex", metavar="RE",
                   help="also record topics matching this regular expression (re.search)")
    p.add_argument("--exclude", metavar="RE",
                   help="do not record topics matching this regular expression")
    p.add_argument("--max-duration", type=float, metavar="S",
                   help="stop recording after S seconds and exit")
    p.add_argument("--compression", choices=["none", "zstd"], default="none",
                   help="MCAP chunk compression (default: none)")
    p.add_argument("--max-bag-size", type=int, metavar="BYTES",
                   help="split: start a new .mcap file after BYTES bytes")
    p.add_argument("--max-bag-duration", type=float, metavar="S",
                   help="split: start a new .mcap file after S seconds of messages")
    p.add_argument("--discovery-period", type=float, default=0.5, metavar="S",
                   help="look for new topics every S seconds (default 0.5)")
    p.add_argument("--include-hidden-topics", action="store_true",
                   help="also record hidden topics (a name part starting with '_')")
    return p


class BagRecorder(Node):
    """The recorder node (see the module docstring).

    Parameters
    ----------
    context : Context
        rclpy context.
    options : argparse.Namespace
        Parsed plain options (:func:`build_parser`).

    Raises
    ------
    FtcBagError
        If the output exists or cannot be created.
    FtcParameterError
        If an option is invalid.
    """

    def __init__(self, context: Context, options: argparse.Namespace) -> None:
        try:
            self._regex = re.compile(options.regex) if options.regex else None
        except re.error as exc:
            raise FtcParameterError("--regex", f"not a regular expression: {exc}") from None
        try:
            self._exclude = re.compile(options.exclude) if options.exclude else None
        except re.error as exc:
            raise FtcParameterError("--exclude", f"not a regular expression: {exc}") from None
        if options.max_duration is not None and not options.max_duration > 0:
            raise FtcParameterError("--max-duration", f"expected S > 0, got {options.max_duration}")
        if not options.discovery_period > 0:
            raise FtcParameterError("--discovery-period",
                                    f"expected S > 0, got {options.discovery_period}")
        super().__init__("bag_recorder", context=context)
        self._warn = Throttle(self)
        self._explicit = {t if t.startswith("/") else "/" + t for t in options.topics}
        self._all = not self._explicit and self._regex is None
        self._hidden = options.include_hidden_topics
        self._writer = BagWriter(
            options.output, compression=None if options.compression == "none" else "zstd",
            split_size=options.max_bag_size, split_duration_s=options.max_bag_duration)
        self._subs: dict[str, Any] = {}
        #: per stamped topic: gaps in its header stamps; per topic: what DDS says was lost
        self._gaps: dict[str, GapTracker] = {}
        self._lost: dict[str, int] = {}
        self._skipped: set[str] = set()
        self._sim_time = bool(self.get_parameter("use_sim_time").value)
        self._stopped = False
        self._last_flush = time.monotonic()
        self._count_at_flush = 0
        self._started = time.monotonic()
        self._max_duration = options.max_duration
        self._setup_tf()
        self.discover()
        self.create_timer(options.discovery_period, self.discover)
        self.create_timer(0.25, self._housekeeping)
        self.get_logger().info(
            f"recording to '{options.output}' "
            f"({'all topics' if self._all else 'selected topics'}"
            f"{', zstd' if options.compression == 'zstd' else ''})")

    # -------------------------------------------------------------- TF
    def _setup_tf(self) -> None:
        """Declare the TF parameters and load the URDF (FtcParameterError if it is bad)."""
        from ftc_control.core.simulation.scenario import config_dir
        from ftc_control.messages import tf
        from ftc_control.nodes.params import declare_table

        def validate(values: dict[str, Any]) -> Any:
            tf.check_rate(values["tf_rate_hz"])
            if not values["record_tf"]:
                return None
            from ftc_control.core.dynamics.kinematics import Kinematics
            from ftc_control.core.dynamics.urdf import resolve_urdf_path

            if values["urdf_path"]:
                values = {**values, "urdf_path": str(resolve_urdf_path(values["urdf_path"]))}
            return Kinematics(*tf.urdf_of(values, config_dir() / "two_link.urdf"))

        binding = declare_table(self, tf.TF_PARAMETERS, validate)
        self._kin = binding.current
        self._tf_rate = float(binding.values["tf_rate_hz"])
        self._tf_runs: dict[str, Any] = {}
        self._tf_rank: dict[str, int] = {}     # per namespace: the plant arm's best source
        self._tf_off: set[str] = set()         # namespaces whose names do not match
        self._hooks: dict[str, Callable[[int, bytes], None]] = {}
        self._tf_declared: set[str] = set()

    def _tf_hook(self, topic: str, msgtype: str) -> Callable[[int, bytes], None] | None:
        """What writes the TF of a JointState topic that drives an arm (None for others)."""
        from ftc_control.messages import tf

        role = tf.role_of(topic) if msgtype == "sensor_msgs/msg/JointState" else None
        if self._kin is None or role is None:
            return None
        ns, kind, rank = role
        if kind == "truth" and rank < self._tf_rank.get(ns, 99):
            self._tf_rank[ns] = rank
        write = self._writer.write
        declared = self._tf_declared

        def hook(log: int, data: bytes) -> None:
            if ns in self._tf_off or (kind == "truth" and rank != self._tf_rank[ns]):
                return
            run = self._tf_runs.get(ns)
            if run is None:
                run = self._tf_runs[ns] = tf.RunTf(self._kin, ns, self._tf_rate)
                mine = (run.tf_topic, run.static_topic, run.description_topic)
                if clash := [t for t in mine if t in self._subs]:
                    self._tf_off.add(ns)
                    self.get_logger().warning(f"not writing TF for '{ns or '/'}': the graph "
                                              f"publishes {clash} (recorded as they are)")
                    return
            try:
                out = run.messages(kind, data)
            except FtcInputError as exc:
                self._tf_off.add(ns)
                self.get_logger().warning(f"no TF for '{ns or '/'}' from '{topic}': {exc}")
                return
            for name, blob in out:
                if name not in declared:
                    declared.add(name)
                    latched, depth = tf.qos_of(name)
                    self._writer.add_topic(name, tf.STRING_TYPE if name.endswith(
                        tf.DESCRIPTION_TOPIC) else tf.TF_TYPE, qos=[default_profile(
                            transient_local=latched, depth=depth)])
                write(name, log, blob)

        return hook

    # -------------------------------------------------------------- topic selection
    def wanted(self, topic: str) -> bool:
        """Whether ``topic`` is to be recorded under the options."""
        if self._exclude is not None and self._exclude.search(topic):
            return False
        if topic in self._explicit:
            return True
        if self._regex is not None:
            return bool(self._regex.search(topic))
        if not self._all:
            return False
        return self._hidden or not any(part.startswith("_") for part in topic.split("/"))

    def discover(self) -> None:
        """Subscribe to every wanted topic that has publishers and is not yet recorded."""
        if self._stopped:
            return
        for topic, types in self.get_topic_names_and_types():
            if topic in self._subs or topic in self._skipped or not self.wanted(topic):
                continue
            if len(types) != 1:
                self._skip(topic, f"it has {len(types)} types {types}")
                continue
            infos = self.get_publishers_info_by_topic(topic)
            if not infos:
                continue  # only subscribers so far
            self._subscribe(topic, types[0], infos)

    def _skip(self, topic: str, why: str) -> None:
        self._skipped.add(topic)
        self.get_logger().warning(f"not recording '{topic}': {why}")

    def _subscribe(self, topic: str, msgtype: str, infos: list[Any]) -> None:
        try:
            cls = message_class(msgtype)
        except FtcBagError as exc:
            self._skip(topic, str(exc))
            return
        offered = [bag_qos.from_rclpy(i.qos_profile) for i in infos]
        hashes = {type_hash_text(getattr(i, "topic_type_hash", None)) for i in infos}
        hash_ = hashes.pop() if len(hashes) == 1 else None
        if not hash_:
            hash_ = None  # unknown or ambiguous: the writer looks it up
        try:
            self._writer.add_topic(topic, msgtype, qos=offered, type_hash=hash_)
        except FtcBagError as exc:
            self._skip(topic, str(exc))
            return
        holder: list[Any] = []
        self._subs[topic] = holder  # reserved before the callback can run
        # /diagnostics: every node's status at 1 Hz on one topic, no sampled stream to have gaps
        if _stamped(cls, msgtype) and msgtype != "diagnostic_msgs/msg/DiagnosticArray":
            self._gaps[topic] = GapTracker()
        hook = self._tf_hook(topic, msgtype)
        if hook is not None:
            self._hooks[topic] = hook
        events = SubscriptionEventCallbacks(
            message_lost=lambda info, topic=topic: self._on_lost(topic, info))
        sub = self.create_subscription(cls, topic, self._make_callback(topic, cls, holder),
                                       bag_qos.adapted_profile(offered, depth=DEPTH), raw=True,
                                       event_callbacks=events)
        holder.append(sub)
        self.get_logger().info(f"subscribed to '{topic}' ({msgtype})")

    def _stamp(self, info: dict[str, Any]) -> tuple[int, int]:
        """(log, publish) time of a message from its rmw message info."""
        if self._sim_time:
            log = self.get_clock().now().nanoseconds
        else:
            log = info.get("received_timestamp") or time.time_ns()
        return log, info.get("source_timestamp") or log

    def _make_callback(self, topic: str, cls: Any, holder: list[Any]) -> Callable[..., None]:
        write = self._writer.write
        stamp = self._stamp
        tracker = self._gaps.get(topic)
        hook = self._hooks.get(topic)

        def on_message(data: bytes, info: dict[str, Any]) -> None:
            if self._stopped:
                return
            log, pub = stamp(info)
            write(topic, log, data, publish_time_ns=pub)
            if tracker is not None:
                self._track(topic, tracker, data)
            if hook is not None:
                hook(log, data)
            handle = holder[0].handle
            while True:  # drain: every message that is already there, in one wake-up
                got = handle.take_message(cls, True)
                if got is None:
                    return
                log, pub = stamp(got[1])
                write(topic, log, got[0], publish_time_ns=pub)
                if tracker is not None:
                    self._track(topic, tracker, got[0])
                if hook is not None:
                    hook(log, got[0])

        return on_message

    # -------------------------------------------------------------- what was missed
    def _track(self, topic: str, tracker: GapTracker, data: bytes) -> None:
        gap = tracker.observe(peek_stamp(data))
        if gap is not None:
            self._warn.warn(f"gap{topic}", f"bag_recorder: '{topic}': no message for stamps "
                                            f"{gap.text()}: not published, or lost on the way")

    def _on_lost(self, topic: str, info: Any) -> None:
        """DDS's message_lost event: samples a writer sent that never reached us."""
        self._lost[topic] = int(info.total_count)
        self._warn.warn(f"lost{topic}", f"bag_recorder: '{topic}': {info.total_count_change} "
                                         f"messages lost in transport ({info.total_count} so "
                                         "far)")

    def missed(self) -> dict[str, dict[str, Any]]:
        """Per topic with anything missed: gaps in its stamps and DDS's lost count."""
        out: dict[str, dict[str, Any]] = {}
        for topic in sorted(set(self._gaps) | set(self._lost)):
            tracker = self._gaps.get(topic)
            lost = self._lost.get(topic, 0)
            if (tracker is None or not tracker.gaps) and not lost:
                continue
            out[topic] = {"gaps": tracker.summary() if tracker else "not stamped",
                          "gap_samples": tracker.missing if tracker else 0,
                          "lost_in_transport": lost}
        return out

    # -------------------------------------------------------------- life cycle
    def _housekeeping(self) -> None:
        if self._stopped:
            return
        now = time.monotonic()
        if now - self._last_flush >= FLUSH_PERIOD_S:
            if self._writer.message_count != self._count_at_flush:
                self._writer.flush()
            self._count_at_flush = self._writer.message_count
            self._last_flush = now
        if self._max_duration is not None and now - self._started >= self._max_duration:
            self.get_logger().info(f"--max-duration {self._max_duration} s reached")
            raise KeyboardInterrupt  # ends the spin like a signal; run_node exits 0

    def drain(self) -> None:
        """Take and write every message already received on every subscription."""
        for topic, holder in list(self._subs.items()):
            if not holder:
                continue
            sub = holder[0]
            try:
                while True:
                    got = sub.handle.take_message(sub.msg_type, True)
                    if got is None:
                        break
                    log, pub = self._stamp(got[1])
                    self._writer.write(topic, log, got[0], publish_time_ns=pub)
                    if (hook := self._hooks.get(topic)) is not None:
                        hook(log, got[0])
            except Exception as exc:  # noqa: BLE001 - finalizing the bag matters more
                self.get_logger().error(f"draining '{topic}' failed: {exc}")

    def before_shutdown(self) -> None:
        """Called by run_node after the spin ends: drain, then finalize the bag."""
        self.finish()

    def finish(self) -> None:
        """Drain the subscriptions (if the context is alive) and close the bag. Idempotent."""
        if self._stopped:
            return
        if self.context.ok():
            self.drain()
        self._stopped = True
        self._writer.close()
        counts = self._writer.topic_counts
        self.get_logger().info(
            f"bag '{self._writer.path}' closed: {self._writer.message_count} messages on "
            f"{len(counts)} topics")
        missed = self.missed()
        if not missed:
            self.get_logger().info("bag_recorder: nothing missed (no gaps in the stamped "
                                   "topics, no message lost in transport)")
        for topic, m in missed.items():
            self.get_logger().warning(
                f"bag_recorder: missed on '{topic}': {m['gaps']}; {m['lost_in_transport']} "
                "lost in transport")

    def destroy_node(self) -> None:
        """Finalize the bag (also when the context was shut down from outside), then destroy."""
        try:
            self.finish()
        finally:
            super().destroy_node()


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``bag_recorder``.

    Parameters
    ----------
    args : sequence of str, optional
        Command line without the program name (default: ``sys.argv[1:]``).

    Returns
    -------
    int
        Exit status (0 after SIGINT/SIGTERM or --max-duration; 2 on a bad
        option or an existing output).
    """
    from ftc_control.nodes.runtime import STOP_DEADLINE, run_node

    argv = list(sys.argv[1:] if args is None else args)
    options = build_parser().parse_args(remove_ros_args(["bag_recorder", *argv])[1:])
    if Path(options.output).exists():
        print(f"error: bag '{options.output}' exists already; refusing to overwrite it "
              "(choose a new output directory)", file=sys.stderr)
        return 2
    # no stop deadline: closing a bag must not be cut short; once it is closed (the end of
    # before_shutdown), the DDS teardown gets the control nodes' deadline
    return run_node(lambda context: BagRecorder(context, options), argv,
                    teardown_deadline=STOP_DEADLINE)


if __name__ == "__main__":
    sys.exit(main())
