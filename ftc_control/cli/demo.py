"""``ftc demo``: Section 5 of the paper as a live ROS graph, recorded and reported.

For each scenario: ``velocity_observer`` and ``ftc_controller`` start as separate processes
with the scenario's params file; once the bag recorder has subscribed to their topics,
``plant_simulator`` starts and runs for ``--duration`` seconds of simulated time, then exits;
the other two are stopped with SIGINT. One ``bag_recorder`` records every topic of every
scenario into ``OUTPUT/bag/``. With ``--scenario all`` each scenario runs under its own
namespace (``/oftc1/joint_states`` ...), one after the other. Then ``ftc report`` runs on the
bag: ``OUTPUT/report.md``, ``OUTPUT/metrics.json`` and the figures.

If a node dies, the demo stops the others, names the node, shows the end of its log, and exits
with status 1. Logs of every node are in ``OUTPUT/logs/``.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ftc_control.cli.launch import Graph
from ftc_control.cli.progress import Progress
from ftc_control.core.simulation.metrics import LATE_SHARE_LIMIT
from ftc_control.core.simulation.scenario import config_dir, load_scenario_with, scenario_path
from ftc_control.core.dynamics.urdf import resolve_urdf_path
from ftc_control.errors import FtcBagError, FtcError

SCENARIOS = ("ftc_state", "oftc1", "oftc2", "fidc")
#: Scenarios that follow trajectory commands, with the trajectory file each is sent (config/).
TRAJECTORY_SCENARIOS = {"panda_trajectory": "panda_waypoints.yaml"}
MODULES = {
    "plant_simulator": "ftc_control.nodes.plant_simulator",
    "velocity_observer": "ftc_control.nodes.velocity_observer",
    "ftc_controller": "ftc_control.nodes.ftc_controller",
    "bag_recorder": "ftc_control.nodes.bag_recorder",
}


class NodeDied(FtcError, RuntimeError):
    """A node of the demo ended before its time."""


def late_warnings(latency: dict[str, dict[str, float]] | None,
                  threshold: float = LATE_SHARE_LIMIT) -> list[str]:
    """One warning per scenario whose realtime loop ran late in more than ``threshold`` of
    its periods (the plant's ``/plant/loop_latency``), empty for lockstep runs."""
    out = []
    for name, lat in (latency or {}).items():
        share = float(lat.get("late_share", float("nan")))
        if np.isfinite(share) and share > threshold:
            out.append(f"{name}: the realtime loop ran late in {100 * share:.1f} % of its "
                       f"periods (latency p50 {lat.get('p50_ms', float('nan')):.2f} ms, p99 "
                       f"{lat.get('p99_ms', float('nan')):.2f} ms): this machine did not keep "
                       f"the rate, and the figures include that delay (a lockstep run has none; "
                       f"fewer other processes, or nodes on more cores, help)")
    return out


def register(sub: Any) -> None:
    """Add ``demo`` to the ``ftc`` sub-commands."""
    p = sub.add_parser(
        "demo", help="run the paper's Section 5 as a live ROS graph, record it, report it",
        description="Start plant_simulator, velocity_observer, ftc_controller and bag_recorder "
                    "as separate processes for each scenario, record every topic to "
                    "OUTPUT/bag/ (rosbag2, MCAP), then write OUTPUT/report.md, "
                    "OUTPUT/metrics.json and PNG figures. DDS stays on this machine "
                    "(ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST unless set); set ROS_DOMAIN_ID to "
                    "keep parallel runs apart.",
        epilog="example: ftc demo --scenario all --duration 5 --output runs/demo")
    p.add_argument("--scenario", choices=SCENARIOS + ("all",) + tuple(TRAJECTORY_SCENARIOS),
                   default="all",
                   help="which scenario of config/ to run (default: all: the paper's four, "
                        "compared); panda_trajectory: the Panda following waypoints "
                        "(config/panda_waypoints.yaml, sent as a JointTrajectory)")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="simulated seconds per scenario (default: 3: the transient and two "
                        "periods of the reference; a trajectory scenario: until 1 s after its "
                        "last point)")
    p.add_argument("--trajectory", metavar="TRAJ",
                   help="a trajectory file (or bag) to send to the controller before the run "
                        "starts (sets reference_type: trajectory); default for "
                        "panda_trajectory: config/panda_waypoints.yaml")
    p.add_argument("--output", default="runs/demo", metavar="DIR",
                   help="output folder (default: runs/demo; DIR/bag must not exist)")
    p.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep",
                   help="lockstep (deterministic, as fast as the messages go) or realtime "
                        "(1 kHz on the wall clock)")
    p.add_argument("--params", metavar="FILE",
                   help="a params file to run instead of the shipped scenario (one scenario)")
    p.add_argument("--no-sensitivity", action="store_true",
                   help="skip the offline sensitivity studies in the report")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.set_defaults(func=run)


def _namespaced_params(src: Path, dst: Path, mode: str, follows: bool = False) -> Path:
    """The params file with node keys that match under any namespace (``/**/node``);
    ``follows``: with ``reference_type: trajectory`` for the controller."""
    doc = yaml.safe_load(src.read_text())
    out = {}
    for key, value in doc.items():
        out[key if key.startswith("/") else f"/**/{key}"] = value
    shared = out.setdefault("/**", {}).setdefault("ros__parameters", {})
    shared["timing_mode"] = mode
    if follows:
        ctl = out.setdefault("/**/ftc_controller", {}).setdefault("ros__parameters", {})
        ctl["reference_type"] = "trajectory"
    # the copy lives elsewhere: a urdf_path relative to the original file must stay valid
    for section in out.values():
        params = section.get("ros__parameters", {}) if isinstance(section, dict) else {}
        path = params.get("urdf_path")
        if isinstance(path, str) and path and not path.startswith("package://"):
            params["urdf_path"] = str(resolve_urdf_path(path, [src.resolve().parent]))
    dst.write_text(yaml.safe_dump(out, sort_keys=False))
    return dst


class Monitor:
    """An in-process rclpy node that watches the graph: subscriptions and simulated time."""

    def __init__(self) -> None:
        import rclpy
        from rclpy.context import Context
        self.rclpy = rclpy
        self.ctx = Context()
        rclpy.init(context=self.ctx, args=[])
        self.node = rclpy.create_node("ftc_demo_monitor", context=self.ctx)
        from rclpy.executors import SingleThreadedExecutor
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.stamp_ns = 0
        self.sub = None

    def subscribed(self, edges: dict[str, list[str]]) -> bool:
        """Has each listed node subscribed to its topic (``{topic: [node names]}``)?"""
        for topic, nodes in edges.items():
            names = {i.node_name for i in self.node.get_subscriptions_info_by_topic(topic)}
            if not set(nodes) <= names:
                return False
        return True

    def watch(self, topic: str) -> None:
        """Follow the stamps on a JointState topic (best effort, newest only)."""
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState

        from ftc_control.messages.joint_state import decode_joint_state
        if self.sub is not None:
            self.node.destroy_subscription(self.sub)
        self.stamp_ns = 0

        def cb(data: bytes) -> None:
            self.stamp_ns = max(self.stamp_ns, decode_joint_state(data).stamp_ns)
        self.sub = self.node.create_subscription(
            JointState, topic, cb, QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT),
            raw=True)

    def trajectory_publisher(self, topic: str) -> Any:
        """A reliable JointTrajectory publisher on ``topic`` (as the controller subscribes)."""
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
        from trajectory_msgs.msg import JointTrajectory
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
        return self.node.create_publisher(JointTrajectory, topic, qos)

    def spin(self, seconds: float) -> None:
        """Serve callbacks for about ``seconds``."""
        self.executor.spin_once(timeout_sec=seconds)

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=0)
        self.node.destroy_node()
        self.ctx.try_shutdown()


def _check_alive(graph: Graph, names: list[str]) -> None:
    ended = graph.poll()
    for name in names:
        if name in ended:
            node = graph.nodes[name]
            raise NodeDied(f"node {name} died with exit status {ended[name]} "
                           f"(log: {node.log_path}); last lines:\n{node.tail()}")


def _wait(monitor: Monitor, graph: Graph, until: Any, alive: list[str], timeout: float,
          what: str) -> None:
    deadline = time.monotonic() + timeout
    while not until():
        _check_alive(graph, alive)
        if time.monotonic() > deadline:
            raise NodeDied(f"timed out after {timeout:g} s waiting for {what}")
        monitor.spin(0.05)


def run_scenario(graph: Graph, monitor: Monitor, name: str, params: Path, ns: str,
                 duration: float, progress: Progress, done: float, share: float,
                 trajectory: list[Any] | None = None) -> None:
    """One scenario in the running graph (the recorder is already up); ``trajectory``: the
    commands (arrival, TrajectoryCommand) to publish before the plant starts."""
    ros = ["--ros-args", "--params-file", str(params)]
    if ns:
        ros += ["-r", f"__ns:={ns}", "-r", f"/clock:={ns}/clock"]
    obs, ctl, plant = (f"{name}.velocity_observer", f"{name}.ftc_controller",
                       f"{name}.plant_simulator")
    graph.start(obs, MODULES["velocity_observer"], ros)
    graph.start(ctl, MODULES["ftc_controller"], ros)
    sc = load_scenario_with(params)
    edges = {f"{ns}/velocity_observer/joint_states": ["bag_recorder"],
             f"{ns}/ftc_controller/torque": ["bag_recorder"],
             f"{ns}/ftc_controller/reference": ["bag_recorder"]}
    if sc.params["ftc_controller"]["velocity_source"] == "observer":
        edges[f"{ns}/velocity_observer/joint_states"].append("ftc_controller")
    if sc.params["velocity_observer"]["observer_type"] != "model_free":
        edges[f"{ns}/ftc_controller/torque"].append("velocity_observer")
    pub = None
    if trajectory:
        # published before the first sample: the controller takes it in at sample 0, as
        # ftc sim --trajectory does; the recorder subscribes once it sees this publisher
        pub = monitor.trajectory_publisher(f"{ns}/ftc_controller/joint_trajectory")
        edges[f"{ns}/ftc_controller/joint_trajectory"] = ["bag_recorder", "ftc_controller"]
    alive = ["bag_recorder", obs, ctl]
    # lockstep loses nothing only if every subscription is up before the first sample
    _wait(monitor, graph, lambda: monitor.subscribed(edges), alive, 60,
          f"the recorder, observer and controller of {name} to connect")
    monitor.spin(0.3)   # announced is not yet matched: give the matching a moment
    if pub is not None and trajectory:
        from rclpy.duration import Duration
        from ftc_control.messages.joint_trajectory import to_cdr
        for _arrival, cmd in trajectory:
            pub.publish(to_cdr(cmd))
        if not pub.wait_for_all_acked(Duration(seconds=5.0)):
            raise NodeDied(f"the trajectory of {name} was not acknowledged by the controller "
                           f"and the recorder within 5 s")
        monitor.spin(0.3)
    monitor.watch(f"{ns}/plant/ground_truth")
    graph.start(plant, MODULES["plant_simulator"],
                ros + ["-p", f"max_duration:={float(duration)}",
                       "-p", "wait_for_nodes:=[bag_recorder,velocity_observer@joint_states]"])
    target = int(round(duration * 1e9))
    while True:
        status = graph.poll().get(plant)
        if status is not None:
            if status != 0:
                _check_alive(graph, [plant])
            break
        _check_alive(graph, alive)
        monitor.spin(0.1)
        progress(done + share * min(monitor.stamp_ns / target, 1.0))
    stopped = graph.stop([obs, ctl])
    bad = {n: c for n, c in stopped.items() if c != 0}
    if bad:
        raise NodeDied(f"nodes did not stop cleanly: {bad} (logs in {graph.log_dir})")


def run(args: argparse.Namespace) -> int:
    """Run ``ftc demo``."""
    from ftc_control.report.from_bag import runs_from_bag
    from ftc_control.report.markdown import write_report

    if args.duration is not None and not (args.duration > 0):
        raise FtcError(f"--duration: expected a positive number of seconds, got {args.duration}")
    out = Path(args.output)
    bag = out / "bag"
    if bag.exists():
        raise FtcBagError(f"{bag} exists already: choose another --output (nothing was "
                          f"overwritten)")
    if args.params:
        sc = load_scenario_with(args.params)
        chosen = [(sc.name, Path(args.params))]
    else:
        names = list(SCENARIOS) if args.scenario == "all" else [args.scenario]
        chosen = [(n, scenario_path(n)) for n in names]
    traj_file = args.trajectory
    if traj_file is None and len(chosen) == 1 and chosen[0][0] in TRAJECTORY_SCENARIOS:
        traj_file = str(config_dir() / TRAJECTORY_SCENARIOS[chosen[0][0]])
    trajectory = None
    if traj_file:
        from ftc_control.cli.trajectory_input import load_events
        if len(chosen) != 1:
            raise FtcError("--trajectory: one scenario at a time (--scenario NAME or --params)")
        trajectory = load_events(traj_file)
    duration = args.duration
    if duration is None:
        duration = 3.0 if not trajectory else 1.0 + max(
            (c.stamp_ns + (c.points[-1].time_from_start_ns if c.points else 0)) * 1e-9
            for _t, c in trajectory)
    out.mkdir(parents=True, exist_ok=True)
    (out / "params").mkdir(exist_ok=True)
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    progress = Progress(f"ftc demo ({args.mode})", enabled=not args.quiet)
    started = time.monotonic()
    namespaced = len(chosen) > 1
    monitor = Monitor()
    graph = Graph(out / "logs", env)
    try:
        graph.start("bag_recorder", MODULES["bag_recorder"],
                    ["-o", str(bag), "--exclude", r"(^|/)(rosout|parameter_events)$"])
        progress(0.0)
        for i, (name, src) in enumerate(chosen):
            params = _namespaced_params(src, out / "params" / f"{name}.yaml", args.mode,
                                        follows=trajectory is not None)
            run_scenario(graph, monitor, name, params, f"/{name}" if namespaced else "",
                         duration, progress, i / len(chosen), 1 / len(chosen), trajectory)
        progress(1.0)
        codes = graph.stop(["bag_recorder"], grace=10.0)
        if codes["bag_recorder"] != 0:
            raise NodeDied(f"bag_recorder ended with status {codes['bag_recorder']}:\n"
                           f"{graph.nodes['bag_recorder'].tail()}")
    except NodeDied as exc:
        graph.stop()
        print(f"ftc demo: error: {exc}", file=sys.stderr)
        print("ftc demo: stopped every node; nothing was reported", file=sys.stderr)
        return 1
    except BaseException:
        graph.stop()   # never leave a node behind, whatever went wrong
        raise
    finally:
        monitor.close()
    wall = time.monotonic() - started
    labels = {(f"/{n}" if namespaced else ""): n for n, _ in chosen}
    runs, latency = runs_from_bag(bag, labels=labels)
    for r in runs:
        have = int(r.estimated.sum())
        if have < r.t.shape[0]:
            print(f"ftc demo: warning: {r.scenario}: the bag has velocity estimates for {have} "
                  f"of {r.t.shape[0]} samples (see {out / 'logs'})", file=sys.stderr)
    for text in late_warnings(latency):
        print(f"ftc demo: warning: {text}", file=sys.stderr)
    params = None
    if not args.no_sensitivity and trajectory is None:   # the studies re-run the sine
        params = {n: load_scenario_with(p) for n, p in chosen}
    files = write_report(runs, out, params=params, mode=args.mode, latency=latency or None)
    if not args.quiet:
        sim = duration * len(chosen)
        print(f"ftc demo: {len(chosen)} scenario(s), {sim:g} s simulated in {wall:.1f} s; "
              f"wrote {bag}, {out / 'report.md'}, {out / 'metrics.json'} and "
              f"{sum(f.suffix == '.png' for f in files)} figures", file=sys.stderr)
    return 0
