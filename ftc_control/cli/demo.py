"""``ftc demo``: Section 5 of the paper as a live ROS graph, recorded and reported.

For each scenario: ``velocity_observer`` and ``ftc_controller`` start as separate processes
with the scenario's params file; once the bag recorder has subscribed to their topics,
``plant_simulator`` starts and runs for ``--duration`` seconds of simulated time, then exits;
the other two are stopped with SIGINT. One ``bag_recorder`` records every topic of every
scenario into ``OUTPUT/bag/``. With ``--scenario all`` each scenario runs under its own
namespace (``/oftc1/joint_states`` ...), one after the other. Then ``ftc report`` runs on the
bag: ``OUTPUT/report.md``, ``OUTPUT/metrics.json`` and the figures.

With ``--managed`` the three nodes start unconfigured (``autostart: false``) and the demo is
their supervisor: it configures all three, activates the plant and the observer, and activates
the controller once the observer's residual max |q - p̂1| (from its ``/diagnostics``) has stayed
at most ``--settle-bound`` (default 1e-3 rad) for ``--settle-time`` (default 1 s); each
transition is printed with its duration, and written to ``OUTPUT/logs/supervisor.log``.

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
TRAJECTORY_SCENARIOS = {"panda_trajectory": "panda_waypoints.yaml",
                        "panda_mujoco": "panda_waypoints.yaml"}
MODULES = {
    "plant_simulator": "ftc_control.nodes.plant_simulator",
    "velocity_observer": "ftc_control.nodes.velocity_observer",
    "ftc_controller": "ftc_control.nodes.ftc_controller",
    "bag_recorder": "ftc_control.nodes.bag_recorder",
}


#: ``--managed``: the observer's residual bound (rad) and how long it must hold (s).
SETTLE_BOUND = 1e-3
SETTLE_TIME = 1.0
#: ``--managed``: seconds the observer may take to settle once the plant's samples flow.
SETTLE_TIMEOUT = 60.0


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
                        "(config/panda_waypoints.yaml, sent as a JointTrajectory); "
                        "panda_mujoco: the same on MuJoCo, with drive inertia the controller is "
                        "not told, wired as ros2_control (Float64MultiArray commands)")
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
    p.add_argument("--managed", action="store_true",
                   help="start the nodes unconfigured (autostart false) and bring them up in "
                        "order through lifecycle_msgs: configure all three, activate the plant "
                        "and the observer, then the controller once the observer's residual "
                        "has settled (--settle-bound, --settle-time); each transition is "
                        "printed with its duration")
    p.add_argument("--settle-bound", type=float, default=SETTLE_BOUND, metavar="RAD",
                   help=f"--managed: the observer's residual max |q - p̂1| (rad) must stay at "
                        f"most this (default {SETTLE_BOUND:g})")
    p.add_argument("--settle-time", type=float, default=SETTLE_TIME, metavar="S",
                   help=f"--managed: ... for this long, by its /diagnostics (default "
                        f"{SETTLE_TIME:g} s; they come at 1 Hz)")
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


#: The demo's own node: it watches the graph, and its subscription to a plant's ground truth
#: is that plant's go.
MONITOR = "ftc_demo_monitor"


class Monitor:
    """An in-process rclpy node that watches the graph: subscriptions and simulated time."""

    def __init__(self) -> None:
        import rclpy
        from rclpy.context import Context
        self.rclpy = rclpy
        self.ctx = Context()
        rclpy.init(context=self.ctx, args=[])
        self.node = rclpy.create_node(MONITOR, context=self.ctx)
        from rclpy.executors import SingleThreadedExecutor
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        #: Newest stamp seen per watched topic (ns).
        self.stamps: dict[str, int] = {}
        self.subs: dict[str, Any] = {}
        #: newest /diagnostics status per node (fully qualified name): (arrival, key/values)
        self.health: dict[str, list[tuple[float, dict[str, str]]]] = {}

    def watch_diagnostics(self) -> None:
        """Keep the /diagnostics statuses of the nodes (``health``)."""
        if "/diagnostics" in self.subs:
            return
        from diagnostic_msgs.msg import DiagnosticArray

        def cb(msg: Any) -> None:
            now = time.monotonic()
            for st in msg.status:
                self.health.setdefault(st.name, []).append(
                    (now, {kv.key: kv.value for kv in st.values}))
        self.subs["/diagnostics"] = self.node.create_subscription(DiagnosticArray,
                                                                  "/diagnostics", cb, 50)

    def subscribed(self, edges: dict[str, list[str]]) -> bool:
        """Has each listed node subscribed to its topic (``{topic: [node names]}``)?"""
        for topic, nodes in edges.items():
            names = {i.node_name for i in self.node.get_subscriptions_info_by_topic(topic)}
            if not set(nodes) <= names:
                return False
        return True

    def watch(self, topic: str) -> None:
        """Follow the stamps on a JointState topic (best effort, newest only): ``stamps``."""
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState

        from ftc_control.messages.joint_state import peek_stamp
        self.stamps[topic] = 0

        def cb(data: bytes) -> None:
            self.stamps[topic] = max(self.stamps[topic], peek_stamp(data) or 0)
        self.subs[topic] = self.node.create_subscription(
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


class Scenario:
    """One scenario of the demo in the running graph: its nodes, what they must be connected
    to before its plant starts, and where it is (``waiting``, ``connecting``, ``running``,
    ``done``)."""

    def __init__(self, name: str, params: Path, ns: str, duration: float,
                 trajectory: list[Any] | None, managed: bool = False) -> None:
        self.name, self.params, self.ns, self.trajectory = name, params, ns, trajectory
        self.managed = managed
        self.ros = ["--ros-args", "--params-file", str(params)]
        if ns:
            self.ros += ["-r", f"__ns:={ns}", "-r", f"/clock:={ns}/clock"]
        if managed:
            self.ros += ["-p", "autostart:=false"]
        self.gate: Any = None     # --managed: the observer's ResidualGate
        self.obs, self.ctl, self.plant = (f"{name}.velocity_observer", f"{name}.ftc_controller",
                                          f"{name}.plant_simulator")
        sc = load_scenario_with(params)
        command = str(sc.params["plant_simulator"]["command_topic"])
        if command and ns and command.startswith("/"):   # an absolute topic, per scenario
            self.ros += ["-r", f"{command}:={ns}{command}"]
        self.edges = {f"{ns}/velocity_observer/joint_states": ["bag_recorder"],
                      f"{ns}/ftc_controller/torque": ["bag_recorder"],
                      f"{ns}/ftc_controller/reference": ["bag_recorder"]}
        if sc.params["ftc_controller"]["velocity_source"] == "observer":
            self.edges[f"{ns}/velocity_observer/joint_states"].append("ftc_controller")
        if sc.params["velocity_observer"]["observer_type"] != "model_free":
            self.edges[f"{ns}/ftc_controller/torque"].append("velocity_observer")
        if command:   # ros2_control's interface: the plant's torque input
            topic = f"{ns}{command}" if command.startswith("/") else f"{ns}/{command}"
            self.edges[topic] = ["bag_recorder"]
        if trajectory:
            self.edges[f"{ns}/ftc_controller/joint_trajectory"] = ["bag_recorder",
                                                                  "ftc_controller"]
        self.target_ns = int(round(duration * 1e9))
        self.duration = duration
        self.state = "waiting"
        self.since = 0.0          # when the state began (monotonic s)
        self.connected = 0.0      # when every edge was first seen (0: not yet)
        self.pub: Any = None
        self.sent = 0.0           # when the trajectory went out (0: not yet)

    def progress(self, monitor: Monitor) -> float:
        if self.state == "done":
            return 1.0
        if self.state != "running":
            return 0.0
        return min(monitor.stamps.get(f"{self.ns}/plant/ground_truth", 0) / self.target_ns,
                   1.0)


#: Seconds a scenario may take to connect (its processes start and are discovered).
CONNECT_TIMEOUT = 60.0


def warm_kernels(params_files: list[Path]) -> None:
    """Load numba's kernels once in this process before the nodes start (compile them, the
    first time after a checkout, and write numba's cache).

    A fresh clone has no cache yet: a dozen node processes compiling the same kernels at
    once took more than the minute a scenario is given to connect. The warm-ups are the
    nodes' own (:meth:`Estimator.warm_up`, :meth:`Law.warm_up`) and one plant period, for
    each node the file has a section of (an observer's file: the observer alone).
    """
    from ftc_control.core.simulation.closed_loop import Plant
    from ftc_control.core.simulation.scenario import node_values, read_params_file
    from ftc_control.core.simulation.scenario import validate_node
    from ftc_control.nodes.ftc_controller import Law
    from ftc_control.nodes.velocity_observer import Estimator

    for path in params_files:
        path = Path(path)
        for node, values in node_values(read_params_file(path), path, every=False).items():
            p = validate_node(node, values, (path.resolve().parent,))
            n = len(p["joints"])
            if node == "velocity_observer":
                Estimator(p).warm_up(n)
            elif node == "ftc_controller":
                Law(p).warm_up(n)
            else:
                plant = Plant.from_params(p)
                plant.step(plant.init(), np.zeros(n))


def warm_shipped_kernels() -> list[Path]:
    """:func:`warm_kernels` of every shipped scenario (the files of config/ that describe all
    three nodes); the files warmed. ``make test`` calls it before its parallel runs, whose
    node processes would otherwise compile the same kernels at once after a fresh clone."""
    from ftc_control.core.simulation.scenario import config_dir

    done = []
    for path in sorted(config_dir().glob("*.yaml")):
        try:
            warm_kernels([path])
        except FtcError:   # an observer's file, a trajectory: not a scenario
            continue
        done.append(path)
    return done
#: What announced is not yet matched: a moment between seeing the edges and the first sample.
MATCH_MARGIN = 0.3


class Supervisor:
    """``--managed``: the lifecycle transitions of each scenario's nodes, through the
    monitor's node; each is reported (stderr unless quiet, and ``log``) with its duration."""

    def __init__(self, monitor: Monitor, log: Path, *, quiet: bool, bound: float,
                 hold: float) -> None:
        self.monitor, self.quiet, self.bound, self.hold = monitor, quiet, bound, hold
        self.log = open(log, "a", encoding="utf-8")
        self.t0 = time.monotonic()
        self.clients: dict[str, Any] = {}
        monitor.watch_diagnostics()

    def say(self, text: str) -> None:
        line = f"[{time.monotonic() - self.t0:8.3f} s] {text}"
        self.log.write(line + "\n")
        self.log.flush()
        if not self.quiet:
            print(f"\nftc demo --managed: {text}", file=sys.stderr)

    def client(self, target: str) -> Any:
        from ftc_control.nodes.lifecycle_client import LifecycleClient
        if target not in self.clients:
            self.clients[target] = LifecycleClient(self.monitor.node, self.monitor.executor,
                                                   target)
        return self.clients[target]

    def change(self, target: str, transition: str) -> None:
        client = self.client(target)
        if not client.wait(CONNECT_TIMEOUT):
            raise NodeDied(f"{target}: its lifecycle services did not come up within "
                           f"{CONNECT_TIMEOUT:g} s")
        before = client.state()
        ok, seconds = client.change(transition, timeout=CONNECT_TIMEOUT)
        after = client.state()
        self.say(f"{target}: {transition}: {before} -> {after} in {seconds:.3f} s"
                 + ("" if ok else " (FAILED)"))
        if not ok:
            raise NodeDied(f"{target}: {transition} failed (state {after}); see its log")

    def bring_up(self, s: Scenario) -> None:
        """Configure the three, activate the plant and the observer."""
        ns = s.ns
        for node in ("plant_simulator", "velocity_observer", "ftc_controller"):
            self.change(f"{ns}/{node}", "configure")
        self.change(f"{ns}/plant_simulator", "activate")
        self.change(f"{ns}/velocity_observer", "activate")
        from ftc_control.nodes.lifecycle_client import ResidualGate
        s.gate = ResidualGate(self.bound, self.hold)

    def settled(self, s: Scenario) -> bool:
        """Feed the observer's new statuses to the gate; once it holds, activate the
        controller (True)."""
        name = f"{s.ns}/velocity_observer"
        statuses = self.monitor.health.get(name, [])
        while statuses:
            now, values = statuses.pop(0)
            if s.gate.feed(values, now):
                self.say(f"{name}: residual {s.gate.last:.3g} rad <= {self.bound:g} rad for "
                         f"{self.hold:g} s: the observer has settled")
                self.change(f"{s.ns}/ftc_controller", "activate")
                return True
        return False

    def close(self) -> None:
        self.log.close()


def run_scenarios(graph: Graph, monitor: Monitor, scenarios: list[Scenario],
                  progress: Progress, *, side_by_side: bool,
                  supervisor: Supervisor | None = None) -> None:
    """Run the scenarios in the graph (the recorder is up): their observers and controllers
    start, then each plant once its scenario is connected; ``side_by_side`` (lockstep) runs
    them all at once, else one after the other (a realtime loop has the machine to itself).

    A lockstep run does not depend on its timing, so scenarios beside each other give the
    numbers they give alone, while the start-up of one overlaps the run of another.
    """
    from rclpy.duration import Duration

    from ftc_control.messages.joint_trajectory import to_cdr

    def begin(s: Scenario) -> None:
        graph.start(s.obs, MODULES["velocity_observer"], s.ros)
        graph.start(s.ctl, MODULES["ftc_controller"], s.ros)
        # the plant starts now too (its start-up beside the others'), and holds its first
        # sample until this monitor subscribes to its ground truth: the go of launch()
        graph.start(s.plant, MODULES["plant_simulator"],
                    s.ros + ["-p", f"max_duration:={float(s.duration)}",
                             "-p", "wait_for_nodes:=[bag_recorder,velocity_observer@joint_states,"
                                   f"{MONITOR}@plant/ground_truth]"])
        if supervisor is not None:
            supervisor.bring_up(s)
        if s.trajectory:
            # published before the first sample: the controller takes it in at sample 0, as
            # ftc sim --trajectory does; the recorder subscribes once it sees this publisher
            s.pub = monitor.trajectory_publisher(f"{s.ns}/ftc_controller/joint_trajectory")
        s.state, s.since = "connecting", time.monotonic()

    def launch(s: Scenario) -> None:
        monitor.watch(f"{s.ns}/plant/ground_truth")   # the plant's go
        s.state = "settling" if supervisor is not None else "running"
        s.since = time.monotonic()

    while any(s.state != "done" for s in scenarios):
        busy = any(s.state in ("connecting", "running") for s in scenarios)
        for s in scenarios:
            if s.state == "waiting" and (side_by_side or not busy):
                begin(s)
                busy = True
        now = time.monotonic()
        for s in scenarios:
            if s.state == "connecting":
                _check_alive(graph, ["bag_recorder", s.obs, s.ctl, s.plant])
                if not s.connected:
                    # lockstep loses nothing only if every subscription is up before the
                    # first sample
                    if monitor.subscribed(s.edges):
                        s.connected = now
                    elif now - s.since > CONNECT_TIMEOUT:
                        raise NodeDied(f"timed out after {CONNECT_TIMEOUT:g} s waiting for the "
                                       f"recorder, observer and controller of {s.name} to "
                                       f"connect")
                elif now - s.connected >= MATCH_MARGIN:
                    if s.pub is not None and not s.sent:
                        for _arrival, cmd in s.trajectory or ():
                            s.pub.publish(to_cdr(cmd))
                        s.sent = now
                    if s.pub is not None and not s.pub.wait_for_all_acked(Duration(seconds=0)):
                        if now - s.sent > 5.0:
                            raise NodeDied(f"the trajectory of {s.name} was not acknowledged "
                                           f"by the controller and the recorder within 5 s")
                        continue
                    launch(s)
            elif s.state == "settling":
                assert supervisor is not None
                _check_alive(graph, ["bag_recorder", s.obs, s.ctl, s.plant])
                if supervisor.settled(s):
                    s.state, s.since = "running", time.monotonic()
                elif now - s.since > SETTLE_TIMEOUT:
                    raise NodeDied(f"{s.name}: the observer's residual did not stay below "
                                   f"{supervisor.bound:g} rad for {supervisor.hold:g} s within "
                                   f"{SETTLE_TIMEOUT:g} s (last {s.gate.last:.3g} rad)")
            elif s.state == "running":
                status = graph.poll().get(s.plant)
                if status is None:
                    _check_alive(graph, ["bag_recorder", s.obs, s.ctl])
                    continue
                if status != 0:
                    _check_alive(graph, [s.plant])
                stopped = graph.stop([s.obs, s.ctl])
                bad = {n: c for n, c in stopped.items() if c != 0}
                if bad:
                    raise NodeDied(f"nodes did not stop cleanly: {bad} (logs in "
                                   f"{graph.log_dir})")
                s.state = "done"
        monitor.spin(0.05)
        progress(sum(s.progress(monitor) for s in scenarios) / len(scenarios))


def _recorder_urdf(files: Any) -> list[str]:
    """The recorder's ``--ros-args`` for the scenarios' URDF (its /tf, /robot_description):
    the first scenario's ``urdf_path``, none for the two-link arm (the recorder's default)."""
    for path in files:
        urdf = load_scenario_with(path).params["plant_simulator"].get("urdf_path", "")
        if urdf:
            return ["--ros-args", "-p", f"urdf_path:={urdf}"]
    return []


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
    from ftc_control.cli.progress import Stages
    from ftc_control.report import studies as ST

    stages = Stages()
    namespaced = len(chosen) > 1
    files_of = {name: _namespaced_params(src, out / "params" / f"{name}.yaml", args.mode,
                                         follows=trajectory is not None)
                for name, src in chosen}
    with stages.stage("kernels"):
        # before the nodes and the studies' workers, so that none of them compiles
        warm_kernels(list(files_of.values()))
    params = None
    if not args.no_sensitivity and trajectory is None:   # the studies re-run the sine
        params = {n: load_scenario_with(p) for n, p in chosen}
    running = None
    if params:
        # the report's offline studies, at the lowest priority beside a lockstep graph (the
        # graph keeps the cores it needs, its numbers do not depend on its speed); after a
        # realtime run, which should have the machine to itself
        running = ST.start(ST.plan(params, 3.0), workers=os.cpu_count() or 1, nice=19) \
            if args.mode == "lockstep" else None
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    if trajectory is not None:
        # the monitor's trajectory is acknowledged in 0.05 s, not 3 s (the nodes, started
        # with the environment copied above, keep Fast DDS's defaults)
        from ftc_control.cli.send_trajectory import quick_acknowledgments
        quick_acknowledgments()
    progress = Progress(f"ftc demo ({args.mode})", enabled=not args.quiet)
    started = time.monotonic()
    monitor = Monitor()
    graph = Graph(out / "logs", env)
    supervisor = (Supervisor(monitor, out / "logs" / "supervisor.log", quiet=args.quiet,
                             bound=getattr(args, "settle_bound", SETTLE_BOUND),
                             hold=getattr(args, "settle_time", SETTLE_TIME))
                  if getattr(args, "managed", False) else None)
    live = stages.stage("live graph")
    live.__enter__()
    try:
        graph.start("bag_recorder", MODULES["bag_recorder"],
                    ["-o", str(bag), "--exclude", r"(^|/)(rosout|parameter_events)$",
                     *_recorder_urdf(files_of.values())])
        progress(0.0)
        scenarios = [Scenario(name, files_of[name], f"/{name}" if namespaced else "",
                              duration, trajectory, managed=supervisor is not None)
                     for name, _src in chosen]
        run_scenarios(graph, monitor, scenarios, progress,
                      side_by_side=args.mode == "lockstep", supervisor=supervisor)
        progress(1.0)
        codes = graph.stop(["bag_recorder"], grace=10.0)
        if codes["bag_recorder"] != 0:
            raise NodeDied(f"bag_recorder ended with status {codes['bag_recorder']}:\n"
                           f"{graph.nodes['bag_recorder'].tail()}")
    except NodeDied as exc:
        graph.stop()
        if running is not None:
            running.close()
        print(f"ftc demo: error: {exc}", file=sys.stderr)
        print("ftc demo: stopped every node; nothing was reported", file=sys.stderr)
        return 1
    except BaseException:
        graph.stop()   # never leave a node behind, whatever went wrong
        if running is not None:
            running.close()
        raise
    finally:
        if supervisor is not None:
            supervisor.close()
        monitor.close()
        live.__exit__(None, None, None)
    wall = time.monotonic() - started
    labels = {(f"/{n}" if namespaced else ""): n for n, _ in chosen}
    with stages.stage("reading the bag"):
        runs, latency = runs_from_bag(bag, labels=labels)
        from ftc_control.report.health import health_from_bag
        health = health_from_bag(bag)
    for r in runs:
        have = int(r.estimated.sum())
        if have < r.t.shape[0]:
            print(f"ftc demo: warning: {r.scenario}: the bag has velocity estimates for {have} "
                  f"of {r.t.shape[0]} samples (see {out / 'logs'})", file=sys.stderr)
    for text in late_warnings(latency):
        print(f"ftc demo: warning: {text}", file=sys.stderr)
    with stages.stage("report"):
        if params and running is None:
            running = ST.start(ST.plan(params, 3.0), workers=os.cpu_count() or 1)
        # the figures are drawn while the studies finish
        files = write_report(runs, out, params=params, mode=args.mode, latency=latency or None,
                             studies=None if running is None else running.results,
                             health=health)
    if running is not None:
        stages.beside(f"{running.simulations} studies", running.seconds)
    if not args.quiet:
        sim = duration * len(chosen)
        print(f"ftc demo: {len(chosen)} scenario(s), {sim:g} s simulated in {wall:.1f} s; "
              f"wrote {bag}, {out / 'report.md'}, {out / 'metrics.json'} and "
              f"{sum(f.suffix == '.png' for f in files)} figures", file=sys.stderr)
        print(stages.line("ftc demo"), file=sys.stderr)
    return 0
