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
from ftc_control.errors import FtcBagError

#: Topics of CONTRACT.md and their types.
TOPICS = {
    "/joint_states": "sensor_msgs/msg/JointState",
    "/plant/ground_truth": "sensor_msgs/msg/JointState",
    "/velocity_observer/joint_states": "sensor_msgs/msg/JointState",
    "/ftc_controller/torque": "sensor_msgs/msg/JointState",
    "/ftc_controller/reference": "sensor_msgs/msg/JointState",
    "/clock": "rosgraph_msgs/msg/Clock",
}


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
               "--output runs/oftc1_10k",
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
    with BagWriter(path) as bag:
        for topic, msgtype in TOPICS.items():
            bag.add_topic(topic, msgtype)
        for k in range(result.stamp_ns.shape[0]):
            s = int(result.stamp_ns[k])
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

    scenario = load_scenario_with(args.params, args.set)
    out = Path(args.output)
    bag_dir = out / "bag"
    if bag_dir.exists() and not args.no_bag:
        raise FtcBagError(f"{bag_dir} exists already: choose another --output (nothing was "
                          f"overwritten)")
    out.mkdir(parents=True, exist_ok=True)
    progress = Progress(f"ftc sim {scenario.name}", enabled=not args.quiet)
    result = simulate(scenario, args.duration, progress=progress)
    if not args.no_bag:
        n = write_sim_bag(result, scenario, bag_dir)
        if not args.quiet:
            print(f"wrote {n} messages to {bag_dir}", file=sys.stderr)
    run_data = RunData.from_sim(result)
    files = write_report([run_data], out, mode="offline",
                         params=None if args.no_sensitivity else {scenario.name: scenario})
    if not args.quiet:
        for f in files:
            print(f"wrote {f}", file=sys.stderr)
    return 0
