"""Node ``bag_player``: replay a rosbag2 bag (MCAP or sqlite3, metadata v4..v9) or a ROS 1 bag.

Command line (plain options before ``--ros-args``)::

    bag_player BAG [--rate R] [--loop] [--topics TOPIC ...] [--remap FROM:=TO ...]
               [--clock] [--start-offset S] [--delay S] [--wait-for-subscribers S]

Messages are published serialized, exactly as recorded (a ROS 1 ``.bag``'s converted to
ROS 2 CDR as they are read, see :mod:`ftc_control.bags.reader`), at their recorded
log-time offsets divided by ``--rate``: the player sleeps until about 0.5 ms
before a message is due, then busy-waits, so that at 1 kHz each message leaves
within a fraction of a millisecond of its schedule (``bench/bench_bag_player.py``
measures it). A reader thread decodes chunks ahead of time. Each topic is
offered with the QoS recorded in the bag (reliable / transient-local only if
every recorded publisher was). A topic whose message type is not installed is
skipped with a warning naming the type; the rest plays. ``--clock`` publishes
``/clock`` (rosgraph_msgs/Clock) with the bag time, at ``--clock-rate`` Hz.

SIGINT and SIGTERM stop the playback; exit status 0.
"""
from __future__ import annotations

import argparse
import os
import queue
import signal
import sys
import threading
import time
from typing import Any, Iterator, Sequence

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from ftc_control.nodes import bag_qos
from ftc_control.bags.reader import BagReader, BagWarning
from ftc_control.errors import FtcBagError, FtcError, FtcParameterError
from ftc_control.nodes.bag_recorder import message_class

#: The player sleeps until this long before a message is due, then busy-waits.
SPIN_NS = 500_000
#: History depth of the playback publishers.
DEPTH = 1000
_END = object()


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of the plain (non-ROS) options."""
    p = argparse.ArgumentParser(
        prog="bag_player",
        description="Replay a rosbag2 bag (MCAP or sqlite3 storage, metadata versions 4 to 9, "
                    "or a bare .mcap file) or a ROS 1 .bag file with its recorded timing and "
                    "QoS. Stop with Ctrl-C "
                    "or SIGTERM. ROS arguments go after --ros-args.",
        epilog="example: bag_player run1/bag --rate 2 --topics /joint_states "
               "--remap /joint_states:=/replay/joint_states --clock")
    p.add_argument("bag", metavar="BAG", help="bag directory, or a .mcap/.db3/ROS 1 .bag file")
    p.add_argument("--rate", type=float, default=1.0, metavar="R",
                   help="playback speed factor (default 1.0)")
    p.add_argument("--loop", action="store_true", help="play again from the start when done")
    p.add_argument("--topics", nargs="+", metavar="TOPIC", help="play only these topics")
    p.add_argument("--remap", nargs="+", default=[], metavar="FROM:=TO",
                   help="publish topic FROM of the bag on TO")
    p.add_argument("--clock", action="store_true",
                   help="publish /clock with the bag time (for use_sim_time nodes)")
    p.add_argument("--clock-rate", type=float, default=100.0, metavar="HZ",
                   help="/clock messages per second of wall time with --clock (default 100)")
    p.add_argument("--start-offset", type=float, default=0.0, metavar="S",
                   help="start S seconds after the first message of the bag")
    p.add_argument("--delay", type=float, default=0.0, metavar="S",
                   help="wait S seconds after creating the publishers before playing")
    p.add_argument("--wait-for-subscribers", type=float, default=0.0, metavar="S",
                   help="wait up to S seconds until every topic with messages has a "
                        "subscriber")
    p.add_argument("--busy-wait-us", type=float, default=SPIN_NS / 1000, metavar="US",
                   help="busy-wait this long before each message is due (default 500)")
    p.add_argument("--realtime", action="store_true",
                   help="play from a SCHED_FIFO thread (needs CAP_SYS_NICE): keeps the timing "
                        "on a busy machine")
    p.add_argument("--timing-log", metavar="FILE", help=argparse.SUPPRESS)
    return p


def split_ros_args(argv: Sequence[str]) -> tuple[list[str], list[str]]:
    """Split a command line into plain options and ROS arguments.

    ROS arguments are the tokens from each ``--ros-args`` up to the next ``--``
    (or the end). Unlike ``rclpy.utilities.remove_ros_args`` this keeps plain
    ``FROM:=TO`` values (of ``--remap``), which rcl would otherwise take for
    deprecated global remapping rules.

    Parameters
    ----------
    argv : sequence of str
        Arguments without the program name.

    Returns
    -------
    (list of str, list of str)
        Plain arguments, and ROS arguments (each block with its ``--ros-args``).
    """
    plain: list[str] = []
    ros: list[str] = []
    inside = False
    for token in argv:
        if token == "--ros-args":
            inside = True
            ros.append(token)
        elif inside and token == "--":
            inside = False
        elif inside:
            ros.append(token)
        else:
            plain.append(token)
    return plain, ros


def parse_remaps(items: Sequence[str]) -> dict[str, str]:
    """Parse ``FROM:=TO`` items.

    Parameters
    ----------
    items : sequence of str
        Command-line values.

    Returns
    -------
    dict
        FROM -> TO.

    Raises
    ------
    FtcParameterError
        If an item has no ``:=`` or an empty side.
    """
    out = {}
    for item in items:
        src, sep, dst = item.partition(":=")
        if not sep or not src or not dst:
            raise FtcParameterError("--remap", f"expected FROM:=TO, got '{item}'")
        out[src] = dst
    return out


class BagPlayer(Node):
    """The player node (see the module docstring).

    Parameters
    ----------
    context : rclpy.context.Context
        rclpy context.
    options : argparse.Namespace
        Parsed plain options (:func:`build_parser`).

    Raises
    ------
    FtcBagError
        If the bag cannot be opened.
    FtcParameterError
        If an option is invalid.
    """

    def __init__(self, context: Any, options: argparse.Namespace) -> None:
        if not options.rate > 0:
            raise FtcParameterError("--rate", f"expected R > 0, got {options.rate}")
        if options.start_offset < 0:
            raise FtcParameterError("--start-offset", f"expected S >= 0, got "
                                                      f"{options.start_offset}")
        if options.busy_wait_us < 0:
            raise FtcParameterError("--busy-wait-us", f"expected US >= 0, got "
                                                      f"{options.busy_wait_us}")
        if options.clock and not options.clock_rate > 0:
            raise FtcParameterError("--clock-rate", f"expected HZ > 0, got {options.clock_rate}")
        remaps = parse_remaps(options.remap)
        super().__init__("bag_player", context=context)
        self.options = options
        self.reader = BagReader(options.bag)
        for note in self.reader.warnings:
            self.get_logger().warning(note)
        known = {t.topic for t in self.reader.topics}
        if options.topics:
            if unknown := sorted(set(options.topics) - known):
                self.get_logger().warning(f"topics {unknown} are not in bag '{options.bag}' "
                                          f"(it has {sorted(known)})")
        self.publishers_by_topic: dict[str, Any] = {}
        self._counts = {t.topic: t.count for t in self.reader.topics}
        for t in self.reader.topics:
            if options.topics and t.topic not in options.topics:
                continue
            if options.clock and t.topic == "/clock":
                self.get_logger().warning("--clock: not replaying the recorded /clock")
                continue
            try:
                cls = message_class(t.msgtype)
            except FtcBagError as exc:
                self.get_logger().warning(f"skipping topic '{t.topic}' of bag "
                                          f"'{options.bag}': {exc}")
                continue
            name = remaps.get(t.topic, t.topic)
            qos = bag_qos.adapted_profile(t.qos, depth=DEPTH)
            self.publishers_by_topic[t.topic] = self.create_publisher(cls, name, qos)
        self.clock_pub = None
        if options.clock:
            from rosgraph_msgs.msg import Clock  # type: ignore[import-untyped]

            self.clock_pub = self.create_publisher(Clock, "/clock", 10)
        self.start_ns = self.reader.start_ns + int(round(options.start_offset * 1e9))
        self.timing: list[tuple[int, int]] | None = [] if options.timing_log else None
        self._stop = threading.Event()
        self._realtime = False

    # ---------------------------------------------------------------- reading ahead
    def _prefetch(self, out: queue.Queue, stop: threading.Event) -> None:
        wanted = list(self.publishers_by_topic)
        try:
            for m in self.reader.entries(wanted, self.start_ns):
                while not stop.is_set():
                    try:
                        out.put((m.log_time_ns, m.topic, m.data), timeout=0.1)
                        break
                    except queue.Full:
                        continue
                if stop.is_set():
                    return
        except FtcError as exc:
            out.put(exc)
            return
        out.put(_END)

    def _messages(self) -> Iterator[tuple[int, str, bytes]]:
        q: queue.Queue = queue.Queue(maxsize=20000)
        stop = threading.Event()
        thread = threading.Thread(target=self._prefetch, args=(q, stop), daemon=True,
                                  name="bag-prefetch")
        was_realtime = self._realtime
        self._set_realtime(False)  # the prefetch thread inherits the policy: keep it normal
        thread.start()
        self._set_realtime(was_realtime)
        try:
            while True:
                item = q.get()
                if item is _END:
                    return
                if isinstance(item, FtcError):
                    raise item
                yield item
        finally:
            stop.set()
            thread.join(timeout=1.0)

    # ---------------------------------------------------------------- playing
    def _set_realtime(self, on: bool) -> bool:
        """Switch the calling thread to SCHED_FIFO (priority 10) or back; False if refused."""
        if on == self._realtime:
            return True
        try:
            if on:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))
            else:
                os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        except (OSError, AttributeError) as exc:
            self.get_logger().warning(f"--realtime: cannot change the scheduling policy "
                                      f"({exc}); playing with normal priority")
            return False
        self._realtime = on
        return True

    def _publish_clock(self, bag_ns: int) -> None:
        from rosgraph_msgs.msg import Clock

        assert self.clock_pub is not None
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(int(bag_ns), 1_000_000_000)
        self.clock_pub.publish(msg)

    def wait_before_play(self) -> None:
        """``--wait-for-subscribers`` and ``--delay``."""
        if self.options.wait_for_subscribers > 0:
            deadline = time.monotonic() + self.options.wait_for_subscribers
            while time.monotonic() < deadline and not self._stop.is_set():
                if all(pub.get_subscription_count() > 0
                       for topic, pub in self.publishers_by_topic.items()
                       if self._counts.get(topic, 0) > 0):
                    break
                time.sleep(0.02)
        if self.options.delay > 0:
            time.sleep(self.options.delay)

    def play(self) -> int:
        """Play the bag (again and again with ``--loop``).

        Returns
        -------
        int
            Number of messages published.
        """
        if not self.publishers_by_topic:
            self.get_logger().warning(f"bag '{self.options.bag}': nothing to play")
            return 0
        self.wait_before_play()
        if self.options.realtime:
            self._set_realtime(True)
        rate = self.options.rate
        clock_period_ns = int(1e9 / self.options.clock_rate) if self.clock_pub else 0
        pubs = {topic: pub.publish for topic, pub in self.publishers_by_topic.items()}
        count = 0
        now = time.monotonic_ns
        clock = self.clock_pub is not None
        spin_ns = int(self.options.busy_wait_us * 1000)
        while True:
            messages = self._messages()
            first = next(messages, None)  # the first chunk is read before the clock starts
            if first is None:
                break
            if self.clock_pub is not None:
                self._publish_clock(first[0])
            # the schedule starts when the first message has left: a publisher's first write
            # can take milliseconds, which must not shift the first message against the rest
            t_first = now()
            pubs[first[1]](first[2])
            count += 1
            wall0 = now() - int((first[0] - self.start_ns) / rate)
            if self.timing is not None:
                self.timing.append((t_first, t_first))
            next_clock = wall0 + clock_period_ns
            for log_ns, topic, data in messages:
                due = wall0 + int((log_ns - self.start_ns) / rate)
                while True:
                    if self._stop.is_set():
                        return count
                    t = now()
                    if clock and next_clock <= t and next_clock <= due:
                        self._publish_clock(self.start_ns + int((next_clock - wall0) * rate))
                        next_clock += clock_period_ns
                        continue
                    target = min(due, next_clock) if clock else due
                    if target <= t:
                        if target == due:
                            break
                        continue
                    if target - t > spin_ns:  # sleep, then busy-wait the last 0.5 ms
                        time.sleep(min((target - t - spin_ns) / 1e9, 0.1))
                if self.timing is not None:
                    self.timing.append((due, now()))
                pubs[topic](data)
                count += 1
            if not self.options.loop:
                break
        self._settle()
        return count

    def _settle(self, timeout_s: float = 2.0) -> None:
        """Give reliable subscribers the last messages before the publishers go away."""
        deadline = rclpy.duration.Duration(seconds=timeout_s)
        for pub in self.publishers_by_topic.values():
            try:
                pub.wait_for_all_acked(deadline)
            except Exception:  # noqa: BLE001 - best effort publishers cannot be acked
                pass

    def stop(self) -> None:
        """Ask :meth:`play` to return (thread-safe)."""
        self._stop.set()

    def write_timing(self) -> None:
        """Write ``--timing-log``: one ``scheduled_ns,actual_ns`` line per message."""
        if self.timing is None:
            return
        with open(self.options.timing_log, "w", encoding="utf-8") as fh:
            fh.write("scheduled_ns,actual_ns\n")
            fh.writelines(f"{a},{b}\n" for a, b in self.timing)

    def destroy_node(self) -> None:
        """Close the bag and destroy the node."""
        self.reader.close()
        super().destroy_node()


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``bag_player``.

    Parameters
    ----------
    args : sequence of str, optional
        Command line without the program name (default: ``sys.argv[1:]``).

    Returns
    -------
    int
        0 when the bag was played or playback was stopped by SIGINT/SIGTERM,
        2 on a bad option or an unreadable bag.
    """
    argv = list(sys.argv[1:] if args is None else args)
    plain, ros_args = split_ros_args(argv)
    options = build_parser().parse_args(plain)
    context = rclpy.context.Context()

    def on_signal(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    node: BagPlayer | None = None
    try:
        rclpy.init(args=["bag_player", *ros_args], context=context,
                   signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", BagWarning)  # logged by the node instead
            node = BagPlayer(context, options)
        sys.setswitchinterval(1e-4)  # the prefetch thread must not hold the GIL for long
        n = node.play()
        node.get_logger().info(f"played {n} messages from '{options.bag}'")
        return 0
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    except FtcError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)
        if node is not None:
            node.write_timing()
            node.destroy_node()
        rclpy.try_shutdown(context=context)


if __name__ == "__main__":
    sys.exit(main())
