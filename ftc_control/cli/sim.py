"""``ftc sim``: run a scenario offline (no ROS graph) and write the same outputs as ``ftc demo``."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np

from ftc_control.cli.progress import Progress
from ftc_control.core.simulation.scenario import ScenarioFile, load_scenario_with
from ftc_control.core.simulation.closed_loop import SimResult, simulate
from ftc_control.errors import FtcBagError, FtcError

#: Topics of CONTRACT.md and their types.
TOPICS = {
    "/joint_states": "sensor_msgs/msg/JointState",
    "/plant/ground_truth": "sensor_msgs/msg/JointState",
    "/velocity_observer/joint_states": "sensor_msgs/msg/JointState",
    "/ftc_controller/torque": "sensor_msgs/msg/JointState",
    "/ftc_controller/reference": "sensor_msgs/msg/JointState",
    "/clock": "rosgraph_msgs/msg/Clock",
}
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
    p.add_argument("--no-sensitivity", action="store_true",
                   help="skip the report's offline studies (other control rate, boundary "
                        "layer, payload): each is another simulation of the scenario")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.set_defaults(func=run)


def write_sim_bag(result: SimResult, scenario: ScenarioFile, path: Path) -> int:
    """Write a simulation to a rosbag2 MCAP bag with the contract's topics; returns #messages.

    Each sample ``k`` gives one message per topic, stamped (header and log time) with the
    sample's simulated time, in the order the live graph produces them.
    """
    from ftc_control.bags.writer import BagWriter
    from ftc_control.messages.joint_state import JointStateEncoder, encode_clock

    joints = result.joints
    pub_vel = bool(scenario.params["plant_simulator"]["publish_velocity"])
    pub_eff = bool(scenario.params["plant_simulator"]["publish_effort"])
    enc = JointStateEncoder(joints)
    command = result.tau if result.tau_command is None else result.tau_command
    empty = np.empty(0)
    zero = np.zeros(len(joints))
    count = 0
    commands: dict[int, list[bytes]] = {}
    if result.commands:
        from ftc_control.messages.joint_trajectory import to_cdr
        for stamp, cmd in result.commands:
            commands.setdefault(int(stamp), []).append(to_cdr(cmd))
    with BagWriter(path) as bag:
        for topic, msgtype in TOPICS.items():
            bag.add_topic(topic, msgtype)
        if commands:
            bag.add_topic(TRAJECTORY_TOPIC, TRAJECTORY_TYPE)
        for k in range(result.stamp_ns.shape[0]):
            s = int(result.stamp_ns[k])
            # a command taken in at this sample came after the previous one: written before
            # this sample's /clock (and at its log time), so that a bag reader maps it to the
            # previous sample's time (ftc_control.report.from_bag.trajectory_commands)
            for data in commands.get(s, ()):
                bag.write(TRAJECTORY_TOPIC, s, data)
                count += 1
            msgs = (
                ("/clock", encode_clock(s)),
                ("/joint_states", enc.encode(s, result.q_meas[k],
                                             result.v[k] if pub_vel else empty,
                                             (result.tau[k - 1] if k else zero) if pub_eff
                                             else empty)),
                # as the live plant: effort = the torque applied over the period ending here
                ("/plant/ground_truth", enc.encode(s, result.q[k], result.v[k],
                                                   result.tau[k - 1] if k else zero)),
                ("/velocity_observer/joint_states", enc.encode(s, result.p1[k], result.p2[k])),
                ("/ftc_controller/reference", enc.encode(s, result.qd[k], result.vd[k])),
                ("/ftc_controller/torque", enc.encode(s, empty, empty, command[k])),
            )
            for topic, data in msgs:
                bag.write(topic, s, data)
                count += 1
    return count


def run(args: argparse.Namespace) -> int:
    """Run ``ftc sim``."""
    from ftc_control.report.data import RunData
    from ftc_control.report.markdown import write_report

    events = []
    overrides = list(args.set)
    if args.trajectory:
        from ftc_control.cli.trajectory_input import load_events
        events = load_events(args.trajectory, args.trajectory_topic)
        overrides = ["ftc_controller:reference_type=trajectory"] + overrides
    elif args.trajectory_topic:
        raise FtcError("--trajectory-topic needs --trajectory")
    scenario = load_scenario_with(args.params, overrides)
    out = Path(args.output)
    bag_dir = out / "bag"
    if bag_dir.exists() and not args.no_bag:
        raise FtcBagError(f"{bag_dir} exists already: choose another --output (nothing was "
                          f"overwritten)")
    out.mkdir(parents=True, exist_ok=True)
    progress = Progress(f"ftc sim {scenario.name}", enabled=not args.quiet)
    def outcome(stamp: int, cmd: Any, refusal: str | None) -> None:
        if refusal is not None:     # what the node logs
            print(f"ftc sim: at {stamp * 1e-9:.6g} s: refused a trajectory "
                  f"({cmd.describe()}): {refusal}; the motion goes on unchanged",
                  file=sys.stderr)
        elif not args.quiet:
            print(f"ftc sim: at {stamp * 1e-9:.6g} s: accepted a trajectory "
                  f"({cmd.describe()})", file=sys.stderr)
    result = simulate(scenario, args.duration, progress=progress, trajectories=events,
                      on_outcome=outcome)
    if not args.no_bag:
        n = write_sim_bag(result, scenario, bag_dir)
        if not args.quiet:
            print(f"wrote {n} messages to {bag_dir}", file=sys.stderr)
    run_data = RunData.from_sim(result)
    # the offline studies re-run the scenario's own reference: not for a trajectory run
    studies = not (args.no_sensitivity or args.trajectory)
    files = write_report([run_data], out, mode="offline",
                         params={scenario.name: scenario} if studies else None)
    if not args.quiet:
        for f in files:
            print(f"wrote {f}", file=sys.stderr)
    return 0
