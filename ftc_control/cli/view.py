"""``ftc view``: the live ROS graph in Foxglove, through a Foxglove WebSocket server.

A WebSocket server of ``foxglove-sdk`` (the Foxglove WebSocket protocol, subprotocol
``foxglove.websocket.v1``) advertises every topic of the graph as a channel with its ROS 2
schema (``ros2msg``: the complete message definition, as rosbag2 stores it) and ``cdr``
encoding, as foxglove_bridge does, and adds per run ``/tf``, ``/tf_static`` and
``/robot_description`` computed as in the bags (:mod:`ftc_control.messages.tf`: the plant's
arm from ``/plant/ground_truth`` or ``/joint_states``, the reference arm under
``reference/``).

What it costs the control loop: a ROS topic is subscribed only while a Foxglove client is
subscribed to its channel (or to the ``/tf`` its arm drives), serialized (``raw=True``:
the bytes go to the socket undecoded), with a QoS matched to its publishers' (transient
local only if all are, as foxglove_bridge does) and a shallow history. Reliability: the
transient-local topics (``/robot_description``: low rate, and their history must arrive)
are reliable when all publishers are; the others best effort unless ``--reliable``: a
reliable subscription of the loop's 1 kHz topics makes their publishers process its
acknowledgements on the loop's critical path, which ``bench/bench_view.py`` measured at
about 10 times the late periods (0.42 % against 0.04 %), best effort at none that runs of
5 s resolve (0.07 % against 0.06 %).
A viewer that falls behind loses messages; it never holds back a publisher. A callback takes
every message already waiting (one wake-up per burst), the process runs at a lower priority
(``--nice``, default 10), and the sockets are served by the SDK's own threads, outside the
GIL.

Transient-local topics (``/robot_description``, ``/tf_static``, and any such topic of the
graph) are sent again when a client subscribes (three times over a second: the SDK may
attach the subscription after telling us), as a late-joining ROS subscriber would get them.
With a root ``/clock`` (lockstep, simulated time) the server also broadcasts that time (the SDK's ``Time`` capability) and logs messages at it, so that
Foxglove's clock is the simulation's.
"""
from __future__ import annotations

import argparse
import os
import re
import sys
import threading
import time
from typing import Any, Sequence

from ftc_control.errors import FtcError, FtcInputError

#: History depth of the view's subscriptions.
DEPTH = 100


def _add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--address", default="127.0.0.1", metavar="A",
                   help="address to listen on (default: 127.0.0.1, where the Foxglove app "
                        "looks first; 0.0.0.0 for every interface)")
    p.add_argument("--port", type=int, default=8765, metavar="P",
                   help="port (default: 8765; 0: any free port, printed)")
    p.add_argument("--urdf", metavar="FILE",
                   help="the robot's URDF for /tf and /robot_description (a path or "
                        "package://...; default: config/two_link.urdf, the arm of eq. (49))")
    p.add_argument("--joints", nargs="+", metavar="NAME",
                   help="URDF joint names of the JointStates' arrays, in their order (for a "
                        "robot whose /joint_states names differ from its URDF's)")
    p.add_argument("--tf-rate", type=float, default=50.0, metavar="HZ",
                   help="rate of /tf per arm (default: 50)")
    p.add_argument("--exclude", metavar="RE",
                   help="do not serve topics matching this regular expression")
    p.add_argument("--duration", type=float, metavar="S",
                   help="stop after S seconds (default: run until Ctrl-C)")
    p.add_argument("--nice", type=int, default=10, metavar="N",
                   help="run at this niceness increment, below the control nodes (default: 10; "
                        "0: unchanged)")
    p.add_argument("--reliable", action="store_true",
                   help="subscribe reliable wherever every publisher is (foxglove_bridge's "
                        "rule); default: only the transient-local topics, the others best "
                        "effort, which spares the control loop's publishers the "
                        "acknowledgements (bench/bench_view.py: reliable made 10 times the "
                        "late periods at 1 kHz)")
    p.add_argument("--max-rate", type=float, default=100.0, metavar="HZ",
                   help="take at most this many messages a second of each topic (the newest "
                        "at each turn), on a timer instead of a wake-up per message, so that a "
                        "view of a 1 kHz loop costs it little (default: 100: a screen's rate, "
                        "twice /tf's; 0: every message, as it arrives). Transient-local topics and "
                        "/clock are always taken as they arrive")
    p.add_argument("--quiet", action="store_true", help="no messages but errors")


def register(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``view`` to the ``ftc`` sub-commands."""
    p = subparsers.add_parser(
        "view", help="serve the live topics to Foxglove (WebSocket), with /tf of the arm",
        description="A Foxglove WebSocket server for the running ROS graph: every topic with "
                    "its ROS 2 schema (ros2msg, cdr), plus /tf, /tf_static and "
                    "/robot_description of the arm (the plant's and the reference's) computed "
                    "from the URDF. Start it beside 'ftc demo' (lockstep or --mode realtime), "
                    "the nodes started by hand, or a real robot, then in Foxglove: Open "
                    "connection > Foxglove WebSocket > ws://ADDRESS:PORT, and load "
                    "layouts/single.foxglove.json. Topics are "
                    "subscribed only while a client watches them.",
        epilog="example: ftc view                                  # the demo's two-link arm\n"
               "         ftc view --urdf ur10e.urdf --port 8766     # a real UR10e's "
               "/joint_states",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    _add_arguments(p)
    p.set_defaults(func=run)
    return p


class _Listener:
    """The server's callbacks (SDK threads): which channels clients want, under a lock."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.watchers: dict[str, int] = {}
        self.fresh: set[str] = set()

    def on_subscribe(self, client: Any, channel: Any) -> None:
        with self.lock:
            self.watchers[channel.topic] = self.watchers.get(channel.topic, 0) + 1
            self.fresh.add(channel.topic)

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        with self.lock:
            n = self.watchers.get(channel.topic, 0) - 1
            if n > 0:
                self.watchers[channel.topic] = n
            else:
                self.watchers.pop(channel.topic, None)

    def snapshot(self) -> tuple[set[str], set[str]]:
        """(topics watched, topics newly subscribed since the last call)."""
        with self.lock:
            fresh, self.fresh = self.fresh, set()
            return set(self.watchers), fresh


def subscription_qos(offered: list[dict[str, Any]], reliable: bool = False) -> Any:
    """The view's rclpy QoS for a topic whose publishers offer ``offered`` (version-9 dicts).

    Transient local only if every publisher is (then reliable if every publisher is: the
    history must arrive); a volatile topic best effort, or with ``reliable`` reliable if every
    publisher is (foxglove_bridge's rule); keep last :data:`DEPTH`.
    """
    from rclpy.qos import ReliabilityPolicy

    from ftc_control.nodes import bag_qos

    qos = bag_qos.adapted_profile(offered, depth=DEPTH)
    latched = bool(offered) and all(p["durability"] == "transient_local" for p in offered)
    if not (reliable or latched):
        qos.reliability = ReliabilityPolicy.BEST_EFFORT
    return qos


def start_server(address: str, port: int, context: Any, listener: Any) -> Any:
    """Start the SDK's WebSocket server; a port in use is an FtcError naming it."""
    import foxglove
    from foxglove.websocket import Capability

    try:
        return foxglove.start_server(name="ftc view", host=address, port=port,
                                     capabilities=[Capability.Time], server_listener=listener,
                                     supported_encodings=["cdr"], context=context)
    except RuntimeError as exc:
        text = str(exc)
        if "in use" in text or "os error 98" in text:
            raise FtcError(f"--port {port}: {address}:{port} is in use (another ftc view or "
                           "foxglove_bridge?); stop it or choose another --port") from None
        raise FtcError(f"--address {address} --port {port}: cannot listen there "
                       f"({text})") from None


class _View:
    """The view's work on the node it is given (topics found, channels served, /tf
    added); :func:`make_view_node` builds the rclpy node around it."""

    def __init__(self, node: Any, options: argparse.Namespace, kin: Any, fox: Any,
                 server: Any, listener: _Listener) -> None:
        self.node, self.options, self.kin, self.fox = node, options, kin, fox
        self.server, self.listener = server, listener
        self.exclude = re.compile(self.options.exclude) if self.options.exclude else None
        self.started = time.monotonic()
        self.channels: dict[str, Any] = {}      # topic -> foxglove Channel
        self.types: dict[str, str] = {}         # ROS topic -> type
        self.latched: dict[str, bytes] = {}     # topic -> last transient-local message
        self.latching: set[str] = set()          # ROS topics offered transient local
        self.subs: dict[str, Any] = {}
        self.runs: dict[str, Any] = {}          # namespace -> RunTf
        self.roles: dict[str, tuple[str, str, int]] = {}   # ROS topic -> role
        self.skipped: set[str] = set()
        self.sim_ns = 0                          # latest root /clock (0: none)
        self.last_time_broadcast = 0.0
        self.pending: dict[str, list[float]] = {}   # latched topic -> when to resend
        self.sent = 0
        # polled topics: subscribed on a node no executor spins (DDS keeps the newest message
        # in the reader; nothing wakes this process), taken on one timer at --max-rate
        self.polled: dict[str, tuple[Any, Any, Any]] = {}   # topic -> (sub, class, handler)
        self.poll_node: Any = None
        self.discover()
        self.node.create_timer(0.5, self.discover)
        self.node.create_timer(0.05, self.service)
        if options.max_rate > 0:
            from rclpy.node import Node
            self.poll_node = Node("ftc_view_polled", context=node.context)
            self.node.create_timer(1.0 / options.max_rate, self.poll)

    # ---------------------------------------------------------------- channels
    def _channel(self, topic: str, msgtype: str) -> Any:
        from ftc_control.bags import msgdefs
        import foxglove
        ch = self.channels.get(topic)
        if ch is None:
            schema = foxglove.Schema(name=msgtype, encoding="ros2msg",
                                     data=msgdefs.message_definition(msgtype).encode())
            ch = self.channels[topic] = foxglove.Channel(
                topic, schema=schema, message_encoding="cdr", context=self.fox)
        return ch

    def discover(self) -> None:
        from ftc_control.bags import msgdefs
        from ftc_control.messages import tf
        from ftc_control.nodes import bag_qos
        ours = {t for run in self.runs.values() for t in tf.topics_of(run.namespace)}
        for topic, types in self.node.get_topic_names_and_types():
            if topic in self.types or topic in self.skipped or topic in ours:
                continue
            if self.exclude is not None and self.exclude.search(topic):
                continue
            if len(types) != 1:
                self._skip(topic, f"it has {len(types)} types {types}")
                continue
            infos = self.node.get_publishers_info_by_topic(topic)
            if not infos:
                continue
            msgtype = msgdefs.normalize_type_name(types[0])
            try:
                self._channel(topic, msgtype)
            except FtcError as exc:
                self._skip(topic, str(exc))
                continue
            self.types[topic] = msgtype
            offered = [bag_qos.from_rclpy(i.qos_profile) for i in infos]
            if all(p["durability"] == "transient_local" for p in offered):
                self.latching.add(topic)
            role = tf.role_of(topic) if msgtype == "sensor_msgs/msg/JointState" else None
            if role is not None and self.kin is not None:
                self._arm(topic, role)

    def _arm(self, topic: str, role: tuple[str, str, int]) -> None:
        from ftc_control.messages import tf
        ns, kind, rank = role
        run = self.runs.get(ns)
        if run is None:
            mine = tf.topics_of(ns)
            if clash := [t for t in mine if t in self.types]:
                self._skip(topic, f"the graph publishes {clash}: serving those as they "
                                  "are, no TF of ours")
                return
            run = self.runs[ns] = tf.RunTf(self.kin, ns, self.options.tf_rate, self.options.joints)
            run.started = True          # /tf_static, /robot_description: latched here
            self._channel(run.tf_topic, tf.TF_TYPE)
            self._channel(run.static_topic, tf.TF_TYPE)
            self._channel(run.description_topic, tf.STRING_TYPE)
            self.latched[run.static_topic] = tf.static_message(self.kin, 0, ns)
            self.latched[run.description_topic] = tf.encode_string(self.kin.text)
        self.roles[topic] = role

    def _skip(self, topic: str, why: str) -> None:
        self.skipped.add(topic)
        if not self.options.quiet:
            self.node.get_logger().warning(f"not serving '{topic}': {why}")

    # ---------------------------------------------------------------- subscriptions
    def _drives(self, topic: str) -> Any:
        """The RunTf this JointState topic drives (the best source of its arm), or None."""
        role = self.roles.get(topic)
        if role is None:
            return None
        ns, kind, rank = role
        if kind == "truth" and rank != min(r[2] for r in self.roles.values()
                                           if r[0] == ns and r[1] == "truth"):
            return None
        return self.runs.get(ns)

    def _needed(self, watched: set[str]) -> set[str]:
        need = {t for t in watched if t in self.types}
        for topic in self.roles:
            run = self._drives(topic)
            if run is not None and run.tf_topic in watched:
                need.add(topic)
        if "/clock" in self.types:
            need.add("/clock")
        return need

    def service(self) -> None:
        watched, fresh = self.listener.snapshot()
        need = self._needed(watched)
        for topic in list(self.subs):
            if topic not in need:
                owner = self.poll_node if topic in self.polled else self.node
                self.polled.pop(topic, None)
                owner.destroy_subscription(self.subs.pop(topic))
        for topic in need - set(self.subs):
            self._subscribe(topic, watched)
        now = time.monotonic()
        for topic in fresh & set(self.latched):
            # now and again a little later: the subscription may reach the server's
            # sink after its callback has run
            self.pending[topic] = [now, now + 0.3, now + 1.0]
        for topic, due in list(self.pending.items()):
            if due and now >= due[0]:
                due.pop(0)
                if topic in self.latched:
                    self.channels[topic].log(self.latched[topic], log_time=self._now())
            if not due:
                del self.pending[topic]
        if self.options.duration is not None and now - self.started >= self.options.duration:
            raise KeyboardInterrupt   # ends the spin like a signal; exit status 0

    def _now(self) -> int:
        return self.sim_ns if self.sim_ns else time.time_ns()

    def _subscribe(self, topic: str, watched: set[str]) -> None:
        from ftc_control.nodes import bag_qos
        from ftc_control.nodes.bag_recorder import message_class
        try:
            cls = message_class(self.types[topic])
        except FtcError as exc:
            self._skip(topic, str(exc))
            return
        infos = self.node.get_publishers_info_by_topic(topic)
        offered = [bag_qos.from_rclpy(i.qos_profile) for i in infos]
        holder: list[Any] = []
        qos = subscription_qos(offered, self.options.reliable)
        on_message = self._callback(topic, cls, holder)
        if self.poll_node is not None and topic not in self.latching and topic != "/clock":
            from rclpy.qos import HistoryPolicy, QoSProfile
            newest = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                                reliability=qos.reliability, durability=qos.durability)
            sub = self.poll_node.create_subscription(cls, topic, lambda _m: None, newest,
                                                     raw=True)
            self.polled[topic] = (sub, cls, on_message)
        else:
            sub = self.node.create_subscription(cls, topic, on_message, qos, raw=True)
        holder.append(sub)
        self.subs[topic] = sub

    def poll(self) -> None:
        """Each polled topic's newest message, if one came since the last turn."""
        for sub, cls, on_message in list(self.polled.values()):
            got = sub.handle.take_message(cls, True)
            if got is not None:
                on_message(*got)

    def _callback(self, topic: str, cls: Any, holder: list[Any]) -> Any:
        from ftc_control.messages.joint_state import peek_stamp
        channel = self.channels[topic]
        role = self.roles.get(topic)
        run0 = self._drives(topic)
        tf_channel = self.channels[run0.tf_topic] if run0 is not None else None
        latching = topic in self.latching
        is_clock = topic == "/clock"

        def one(data: bytes, info: dict[str, Any]) -> None:
            if is_clock:
                stamp = peek_stamp(data)
                if stamp is not None:
                    self.sim_ns = stamp
            log = self.sim_ns if self.sim_ns else (
                info.get("received_timestamp") or time.time_ns())
            channel.log(data, log_time=log)
            if latching:
                self.latched[topic] = data
            # the arm's best source may have appeared since (ground truth after
            # /joint_states): asked again each time, a few dict lookups
            run = self._drives(topic) if role is not None else None
            if run is not None and tf_channel is not None and tf_channel.has_sinks():
                try:
                    out = run.messages(role[1], data)
                except FtcInputError as exc:
                    self.runs.pop(role[0], None)
                    self.node.get_logger().warning(f"no /tf from '{topic}': {exc}")
                    return
                for _, blob in out:
                    tf_channel.log(blob, log_time=log)

        def on_message(data: bytes, info: dict[str, Any]) -> None:
            one(data, info)
            handle = holder[0].handle
            while True:   # every message that is already there, in one wake-up
                got = handle.take_message(cls, True)
                if got is None:
                    break
                one(got[0], got[1])
            if is_clock and self.sim_ns:
                wall = time.monotonic()
                if wall - self.last_time_broadcast >= 0.05:
                    self.last_time_broadcast = wall
                    self.server.broadcast_time(self.sim_ns)

        return on_message

    def before_shutdown(self) -> None:
        self.server.stop()
        if self.poll_node is not None:
            self.poll_node.destroy_node()


def make_view_node(context: Any, options: argparse.Namespace, kin: Any, fox: Any,
                   server: Any, listener: _Listener) -> Any:
    """The rclpy node of ``ftc view`` (built here so that rclpy is imported only to run)."""
    from rclpy.node import Node

    node = Node("ftc_view", context=context)
    view = _View(node, options, kin, fox, server, listener)
    node.before_shutdown = view.before_shutdown   # type: ignore[attr-defined]
    node.ftc_view = view                          # type: ignore[attr-defined]
    return node


def load_kinematics(urdf: str | None) -> Any:
    """The URDF of ``--urdf`` (default ``config/two_link.urdf``) as Kinematics."""
    from ftc_control.core.dynamics.kinematics import Kinematics
    from ftc_control.core.dynamics.urdf import resolve_urdf_path
    from ftc_control.core.simulation.scenario import config_dir
    from ftc_control.errors import FtcParameterError

    if urdf:
        try:
            path = resolve_urdf_path(urdf)
        except FtcParameterError as exc:
            raise FtcParameterError("--urdf", str(exc).split(": ", 1)[-1]) from None
        what = "--urdf"
    else:
        path, what = config_dir() / "two_link.urdf", "robot_description"
    return Kinematics(path.read_text(encoding="utf-8"), str(path), what)


def run(args: argparse.Namespace) -> int:
    """Run ``ftc view`` until Ctrl-C (or ``--duration``)."""
    import foxglove

    from ftc_control.messages.tf import check_rate
    from ftc_control.nodes.runtime import run_node

    check_rate(args.tf_rate, "--tf-rate")
    if args.exclude:
        try:
            re.compile(args.exclude)
        except re.error as exc:
            raise FtcError(f"--exclude: not a regular expression ({exc})") from None
    if not 0 <= args.port <= 65535:
        raise FtcError(f"--port: expected 0 to 65535, got {args.port}")
    kin = load_kinematics(args.urdf)
    foxglove.set_log_level("WARN")
    fox = foxglove.Context()
    listener = _Listener()
    server = start_server(args.address, args.port, fox, listener)
    if args.nice:
        try:
            os.nice(args.nice)
        except OSError:
            pass
    if not args.quiet:
        print(f"ftc view: serving the ROS graph (domain {os.environ.get('ROS_DOMAIN_ID', '0')})"
              f" on ws://{args.address}:{server.port}; in Foxglove: Open connection > Foxglove "
              "WebSocket, then load layouts/single.foxglove.json", file=sys.stderr, flush=True)
    try:
        status = run_node(lambda context: make_view_node(context, args, kin, fox, server,
                                                         listener), [])
    finally:
        server.stop()
    return status


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m ftc_control.cli.view``."""
    p = argparse.ArgumentParser(prog="ftc view")
    _add_arguments(p)
    args = p.parse_args(argv)
    try:
        return run(args)
    except FtcError as exc:
        print(f"ftc view: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
