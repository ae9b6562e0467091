"""``ftc sim``: run a scenario offline (no ROS graph) and write the same outputs as ``ftc demo``."""
from __future__ import annotations

import argparse
import os
import shutil
import sys
from pathlib import Path
from typing import Any

import numpy as np

from ftc_control.cli.progress import Progress
from ftc_control.core.simulation.scenario import ScenarioFile, load_scenario_with
from ftc_control.core.simulation.closed_loop import SimResult, simulate
from ftc_control.errors import FtcBagError, FtcError
from ftc_control.processes import Forked

#: Topics of CONTRACT.md and their types.
TOPICS = {
    "/joint_states": "sensor_msgs/msg/JointState",
    "/plant/ground_truth": "sensor_msgs/msg/JointState",
    "/velocity_observer/joint_states": "sensor_msgs/msg/JointState",
    "/ftc_controller/torque": "sensor_msgs/msg/JointState",
    "/ftc_controller/reference": "sensor_msgs/msg/JointState",
    "/clock": "rosgraph_msgs/msg/Clock",
}
#: The order in which the live graph publishes a sample's messages.
SAMPLE_ORDER = ("/clock", "/joint_states", "/plant/ground_truth", "/velocity_observer/joint_states",
                "/ftc_controller/reference", "/ftc_controller/torque")
#: The trajectory commands, written when the run followed some.
TRAJECTORY_TOPIC = "/ftc_controller/joint_trajectory"
TRAJECTORY_TYPE = "trajectory_msgs/msg/JointTrajectory"


def register(sub: Any) -> None:
    """Add ``sim`` to the ``ftc`` sub-commands."""
    p = sub.add_parser(
        "sim", help="run a scenario offline and write bag, metrics and figures",
        description="Run one scenario (a params file of config/) without a ROS graph: the "
                    "same core objects as the nodes, the same lockstep order. Writes "
                    "OUTPUT/bag/ (rosbag2, MCAP, the contract's topics in simulated time), "
                    "OUTPUT/metrics.json, OUTPUT/report.md and PNG figures.",
        epilog="example: ftc sim --params config/oftc1.yaml --duration 5 --output runs/oftc1\n"
               "         ftc sim --params config/oftc1.yaml --set rate_hz=10000.0 "
               "--output runs/oftc1_10k\n"
               "         ftc sim --params config/panda_trajectory.yaml --trajectory "
               "config/panda_waypoints.yaml --duration 8 --output runs/panda_traj",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--params", required=True, metavar="FILE",
                   help="ROS 2 params file of the scenario (e.g. config/oftc1.yaml)")
    p.add_argument("--duration", type=float, default=5.0, metavar="S",
                   help="simulated time in seconds (default: 5)")
    p.add_argument("--output", required=True, metavar="DIR",
                   help="output folder (created; DIR/bag must not exist yet)")
    p.add_argument("--set", action="append", default=[], metavar="[NODE:]NAME=VALUE",
                   help="override a parameter, e.g. --set rate_hz=10000.0 or "
                        "--set ftc_controller:switching=sat (repeatable)")
    p.add_argument("--trajectory", metavar="TRAJ",
                   help="follow a trajectory instead of the file's reference (sets "
                        "reference_type: trajectory): a trajectory file (YAML with the fields "
                        "of trajectory_msgs/JointTrajectory, times in seconds; it arrives "
                        "before the first sample) or a bag with JointTrajectory messages (each "
                        "taken in after the sample during which it was recorded, as the live "
                        "controller does); docs/trajectories.md")
    p.add_argument("--trajectory-topic", metavar="TOPIC",
                   help="with a bag: its JointTrajectory topic (default: the only one)")
    p.add_argument("--no-bag", action="store_true", help="skip writing the bag")
    p.add_argument("--tf-rate", type=float, default=50.0, metavar="HZ",
                   help="rate of /tf in the bag (the plant's arm and the reference arm, from "
                        "the scenario's URDF; default: 50)")
    p.add_argument("--no-sensitivity", action="store_true",
                   help="skip the report's offline studies (other control rate, boundary "
                        "layer, payload): each is another simulation of the scenario")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.set_defaults(func=run)


def scenario_urdf(scenario: ScenarioFile) -> tuple[str, str]:
    """``(text, source)`` of the scenario's robot: its URDF, else ``config/two_link.urdf``."""
    from ftc_control.core.simulation.scenario import config_dir
    from ftc_control.messages.tf import urdf_of

    return urdf_of(scenario.params["plant_simulator"], config_dir() / "two_link.urdf")


def tf_messages(result: SimResult, scenario: ScenarioFile, rate_hz: float
                ) -> dict[int, list[tuple[str, bytes]]]:
    """The bag's ``/tf`` (plant and reference arm), ``/tf_static`` and ``/robot_description``:
    per sample index, the messages written after that sample's (at its stamp), ``rate_hz``
    samples a second of ``/tf`` per arm."""
    from ftc_control.core.dynamics.kinematics import Kinematics
    from ftc_control.messages import tf

    text, source = scenario_urdf(scenario)
    kin = Kinematics(text, source)
    stamps = result.stamp_ns
    keep = tf.thin(stamps, rate_hz)
    if not keep.size:
        return {}
    sel = kin.selection(result.joints, f"the joints of {scenario.name}")
    at = stamps[keep]
    truth = tf.encode_tf(kin.moving_transforms(kin.full(result.q[keep], sel)), at)
    ref = tf.encode_tf(kin.moving_transforms(kin.full(result.qd[keep], sel)), at,
                       tf.REFERENCE_PREFIX)
    out = {int(k): [(tf.TF_TOPIC, a), (tf.TF_TOPIC, b)] for k, a, b in zip(keep, truth, ref)}
    out[int(keep[0])] = tf.RunTf(kin).opening(int(at[0])) + out[int(keep[0])]
    return out


def write_sim_bag(result: SimResult, scenario: ScenarioFile, path: Path,
                  tf_rate_hz: float | None = 50.0) -> int:
    """Write a simulation to a rosbag2 MCAP bag with the contract's topics; returns #messages.

    Each sample ``k`` gives one message per topic, stamped (header and log time) with the
    sample's simulated time, in the order the live graph produces them. The messages are
    serialized topic by topic in batches (:class:`~ftc_control.messages.joint_state.BatchEncoder`)
    and handed to the mcap writer sample by sample (:meth:`BagWriter.write_rows`):
    ``bench/bench_sim_bag.py`` compares the whole with the mcap writer alone. ``/tf``,
    ``/tf_static`` and ``/robot_description`` (:func:`tf_messages`) follow their sample's
    messages (none with ``tf_rate_hz=None``). A bag that fails while being written is
    removed.
    """
    from ftc_control.bags.qos import default_profile
    from ftc_control.bags.writer import BagWriter
    from ftc_control.messages import tf
    from ftc_control.messages.joint_state import BatchEncoder, encode_clocks

    joints = result.joints
    pub_vel = bool(scenario.params["plant_simulator"]["publish_velocity"])
    pub_eff = bool(scenario.params["plant_simulator"]["publish_effort"])
    command = result.tau if result.tau_command is None else result.tau_command
    # as the live plant: effort = the torque applied over the period ending here
    applied = np.vstack([np.zeros((1, len(joints))), result.tau[:-1]])
    stamps = result.stamp_ns
    measured = {"position": result.q_meas}
    if pub_vel:
        measured["velocity"] = result.v
    if pub_eff:
        measured["effort"] = applied
    pp = scenario.params["plant_simulator"]
    command_topic = str(pp["command_topic"])
    names = joints
    if command_topic:   # ros2_control's interface: every hardware joint, every field
        from ftc_control.core.simulation.scenario import build_node_objects, hardware_joints
        hw = hardware_joints(pp, build_node_objects("plant_simulator", pp)["plant"])
        names = [name for name, _ in hw]
        idx = [names.index(j) for j in joints]
        held = np.array([0.0 if v is None else v for _, v in hw])
        full = {f: np.zeros((stamps.shape[0], len(names))) for f in ("position", "velocity",
                                                                     "effort")}
        full["position"][:] = held
        for f, values in (("position", result.q_meas), ("velocity", result.v),
                          ("effort", applied)):
            full[f][:, idx] = values
        measured = full
    rows = {
        "/clock": encode_clocks(stamps),
        "/joint_states": BatchEncoder(names, tuple(measured)).encode_rows(stamps, **measured),
        "/plant/ground_truth": BatchEncoder(joints, ("position", "velocity", "effort"))
        .encode_rows(stamps, position=result.q, velocity=result.v, effort=applied),
        "/velocity_observer/joint_states": BatchEncoder(joints, ("position", "velocity"))
        .encode_rows(stamps, position=result.p1, velocity=result.p2),
        "/ftc_controller/reference": BatchEncoder(joints, ("position", "velocity"))
        .encode_rows(stamps, position=result.qd, velocity=result.vd),
        "/ftc_controller/torque": BatchEncoder(joints, ("effort",))
        .encode_rows(stamps, effort=command),
    }
    # a command taken in at sample k came after sample k - 1: written before sample k's
    # /clock (and at its log time), so that a bag reader maps it to the previous sample's
    # time (ftc_control.report.from_bag.trajectory_commands)
    commands: dict[int, list[bytes]] = {}
    if result.commands:
        from ftc_control.messages.joint_trajectory import to_cdr
        for stamp, cmd in result.commands:
            k = int(np.searchsorted(stamps, int(stamp)))
            commands.setdefault(k, []).append(to_cdr(cmd))
    order = SAMPLE_ORDER
    topics = dict(TOPICS)
    if command_topic:   # what ftc_controller's command_topic publishes after its torque
        from ftc_control.messages.joint_state import encode_float64_multi_array
        name = command_topic if command_topic.startswith("/") else f"/{command_topic}"
        rows[name] = np.array([np.frombuffer(encode_float64_multi_array(row), np.uint8)
                               for row in command])
        order = SAMPLE_ORDER + (name,)
        topics[name] = "std_msgs/msg/Float64MultiArray"
    after = {} if tf_rate_hz is None else tf_messages(result, scenario, tf_rate_hz)
    try:
        with BagWriter(path, chunk_duration_s=None) as bag:
            for topic, msgtype in topics.items():
                bag.add_topic(topic, msgtype)
            if commands:
                bag.add_topic(TRAJECTORY_TOPIC, TRAJECTORY_TYPE)
            if after:
                for topic, msgtype in ((tf.TF_TOPIC, tf.TF_TYPE),
                                       (tf.TF_STATIC_TOPIC, tf.TF_TYPE),
                                       (tf.DESCRIPTION_TOPIC, tf.STRING_TYPE)):
                    latched, depth = tf.qos_of(topic)
                    bag.add_topic(topic, msgtype, qos=[default_profile(
                        transient_local=latched, depth=depth)])
            done = 0
            bounds = sorted(set(commands) | {k + 1 for k in after} | {stamps.shape[0]})
            for k in bounds:
                if k > done:
                    bag.write_rows(order, stamps[done:k], [rows[t][done:k] for t in order])
                for topic, data in after.get(k - 1, ()):
                    bag.write(topic, int(stamps[k - 1]), data)
                for data in commands.get(k, ()):
                    bag.write(TRAJECTORY_TOPIC, int(stamps[k]), data)
                done = k
            return bag.message_count
    except BaseException:
        shutil.rmtree(path, ignore_errors=True)  # no half-written bag
        raise


#: Simulated time of each of the report's offline studies (s).
STUDY_DURATION = 3.0


def run(args: argparse.Namespace) -> int:
    """Run ``ftc sim``.

    The report's offline studies run in worker processes beside the closed loop, the bag is
    written by a forked child beside the figures, and each stage's time is said at the end.
    """
    from ftc_control.cli.progress import Stages
    from ftc_control.report import studies as ST
    from ftc_control.report.data import RunData
    from ftc_control.report.markdown import write_report

    stages = Stages()
    with stages.stage("set-up"):
        events = []
        overrides = list(args.set)
        if args.trajectory:
            from ftc_control.cli.trajectory_input import load_events
            events = load_events(args.trajectory, args.trajectory_topic)
            overrides = ["ftc_controller:reference_type=trajectory"] + overrides
        elif args.trajectory_topic:
            raise FtcError("--trajectory-topic needs --trajectory")
        scenario = load_scenario_with(args.params, overrides)
        from ftc_control.messages.tf import check_rate
        check_rate(args.tf_rate, "--tf-rate")
        out = Path(args.output)
        bag_dir = out / "bag"
        if bag_dir.exists() and not args.no_bag:
            raise FtcBagError(f"{bag_dir} exists already: choose another --output (nothing "
                              f"was overwritten)")
        out.mkdir(parents=True, exist_ok=True)
    # the offline studies re-run the scenario's own reference: not for a trajectory run
    params = None if (args.no_sensitivity or args.trajectory) else {scenario.name: scenario}
    running = None
    if params:
        running = ST.start(ST.plan(params, STUDY_DURATION), workers=_workers(),
                           main=[(scenario, args.duration)])

    def outcome(stamp: int, cmd: Any, refusal: str | None) -> None:
        if refusal is not None:     # what the node logs
            print(f"ftc sim: at {stamp * 1e-9:.6g} s: refused a trajectory "
                  f"({cmd.describe()}): {refusal}; the motion goes on unchanged",
                  file=sys.stderr)
        elif not args.quiet:
            print(f"ftc sim: at {stamp * 1e-9:.6g} s: accepted a trajectory "
                  f"({cmd.describe()})", file=sys.stderr)
    writer = None
    try:
        progress = Progress(f"ftc sim {scenario.name}", enabled=not args.quiet)
        with stages.stage("closed loop"):
            result = simulate(scenario, args.duration, progress=progress, trajectories=events,
                              on_outcome=outcome)
        if not args.no_bag:
            writer = Forked(f"writing the bag {bag_dir}", write_sim_bag, result, scenario,
                            bag_dir, args.tf_rate)
        with stages.stage("report"):
            # the figures are drawn while the studies finish
            studies = None if running is None else (
                lambda: running.results(main=[(scenario, result)]))
            run_data = RunData.from_sim(result)
            run_data.robot_description = scenario_urdf(scenario)[0]
            files = write_report([run_data], out, mode="offline",
                                 params=params, sensitivity_duration=STUDY_DURATION,
                                 studies=studies)
        if running is not None:
            stages.beside(f"{running.simulations} studies", running.seconds)
        if writer is not None:
            with stages.stage("waiting for the bag"):
                n = writer.result()
            stages.beside("bag", writer.seconds)
            files.insert(0, bag_dir)
            writer = None
    finally:
        if running is not None:
            running.close()
        if writer is not None:
            writer.stop()
    if not args.quiet:
        if not args.no_bag:
            print(f"wrote {n} messages to {bag_dir}", file=sys.stderr)
        for f in files[1:] if not args.no_bag else files:
            print(f"wrote {f}", file=sys.stderr)
        rate = args.duration / max(stages.total, 1e-9)
        print(stages.line(f"ftc sim: {args.duration:g} s simulated ({rate:.1f}x real time)"),
              file=sys.stderr)
    return 0


def _workers() -> int:
    """Worker processes for the studies: the cores but the one of the closed loop (at
    least one)."""
    return max(1, (os.cpu_count() or 2) - 1)
