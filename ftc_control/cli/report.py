"""``ftc report``: figures, metrics and report.md from any bag with the contract's topics."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any


def register(sub: Any) -> None:
    """Add ``report`` to the ``ftc`` sub-commands."""
    p = sub.add_parser(
        "report", help="figures and metrics from a bag",
        description="Make the figures (PNG), metrics.json and report.md of every run in a "
                    "bag: /plant/ground_truth, /ftc_controller/reference and "
                    "/velocity_observer/joint_states, at the root or under one namespace per "
                    "scenario (as 'ftc demo --scenario all' records them). Works for bags of "
                    "lockstep and realtime runs and for replayed ones. With /diagnostics in "
                    "the bag, report.md has a table of each node's worst health level.",
        epilog="example: ftc report runs/demo/bag --output runs/demo_report")
    p.add_argument("bag", metavar="BAG_DIR", help="rosbag2 bag directory (or .mcap file)")
    p.add_argument("--output", metavar="DIR",
                   help="output folder (default: the folder holding BAG_DIR if it is named "
                        "'bag', else BAG_DIR_report)")
    p.add_argument("--params", metavar="FILE", action="append", default=[],
                   help="the scenario's params file, to add the offline sensitivity studies "
                        "(control rate, boundary layer); repeatable")
    p.set_defaults(func=run)


def default_output(bag: Path) -> Path:
    """Where ``ftc report`` writes when no --output is given."""
    bag = bag.resolve()
    return bag.parent if bag.name == "bag" else bag.with_name(bag.name + "_report")


def run(args: argparse.Namespace) -> int:
    """Run ``ftc report``."""
    from ftc_control.core.simulation.scenario import load_scenario
    from ftc_control.report.from_bag import runs_from_bag
    from ftc_control.report.markdown import write_report

    bag = Path(args.bag)
    out = Path(args.output) if args.output else default_output(bag)
    from ftc_control.report.health import health_from_bag
    runs, latency = runs_from_bag(bag)
    health = health_from_bag(bag)
    params = {}
    for f in args.params:
        sc = load_scenario(f)
        params[sc.name] = sc
    mode = "realtime" if latency else "bag"
    files = write_report(runs, out, params=params or None, mode=mode, latency=latency or None,
                         health=health)
    for f in files:
        print(f"wrote {f}", file=sys.stderr)
    return 0
