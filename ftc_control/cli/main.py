"""``ftc``: the command-line tool of ftc_control.

Sub-commands: ``demo`` (the live ROS graph), ``sim`` (the same scenario offline), ``report``
(figures and metrics from a bag), ``observe`` (the velocity observer over a recorded log),
``tune`` (gains from the paper's conditions), ``montecarlo`` (robustness over drawn plants),
``sweep`` (runs over a grid of parameters, on Dask: local or a cluster),
``tune-observer`` (observer gains from a log's positions), ``identify`` (a model from a
log with torques), ``send-trajectory`` (a trajectory to a running controller), ``view`` (a
Foxglove WebSocket server of the live topics), ``bag info`` and ``bag add-tf``. Each sub-command lives in its own module with ``register(subparsers)``; modules
are imported lazily so that ``ftc --help`` is fast and ``ftc sim`` needs no ROS.
"""
from __future__ import annotations

import time

#: When ``ftc`` started (before its imports): the start of its commands' stage timing.
STARTED = time.perf_counter()

import argparse  # noqa: E402
import importlib  # noqa: E402
import sys  # noqa: E402
from typing import Sequence  # noqa: E402

from ftc_control import __version__  # noqa: E402
from ftc_control.errors import FtcError  # noqa: E402

_COMMANDS = (
    ("demo", "ftc_control.cli.demo"),
    ("sim", "ftc_control.cli.sim"),
    ("report", "ftc_control.cli.report"),
    ("observe", "ftc_control.cli.observe"),
    ("tune", "ftc_control.cli.tune"),
    ("montecarlo", "ftc_control.cli.montecarlo"),
    ("sweep", "ftc_control.cli.sweep"),
    ("tune-observer", "ftc_control.cli.tune_observer"),
    ("identify", "ftc_control.cli.identify"),
    ("send-trajectory", "ftc_control.cli.send_trajectory"),
    ("view", "ftc_control.cli.view"),
)


def _register(sub: argparse._SubParsersAction, module: str) -> None:
    try:
        mod = importlib.import_module(module)
    except ModuleNotFoundError as exc:  # a sub-command not built yet
        if exc.name != module:
            raise
        return
    mod.register(sub)


def build_parser() -> argparse.ArgumentParser:
    """The ``ftc`` argument parser with every sub-command."""
    parser = argparse.ArgumentParser(
        prog="ftc",
        description="Observer-based finite-time tracking control for robot manipulators "
                    "(ROS 2 Jazzy). Reproduce the paper's Section 5 live or offline, make "
                    "reports from bags, and run the velocity observer over recorded logs.",
        epilog="Run 'ftc COMMAND --help' for the options of a command.",
    )
    parser.add_argument("--version", action="version", version=f"ftc_control {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for _name, module in _COMMANDS:
        _register(sub, module)
    bag = sub.add_parser("bag", help="inspect rosbag2 bags",
                         description="Inspect rosbag2 bags (MCAP or sqlite3).")
    bag_sub = bag.add_subparsers(dest="bag_command", metavar="BAG_COMMAND")
    _register(bag_sub, "ftc_control.cli.bag_info")
    _register(bag_sub, "ftc_control.cli.bag_add_tf")
    bag.set_defaults(func=lambda args: (bag.print_help(), 2)[1])
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``ftc``; returns the exit status."""
    parser = build_parser()
    words = list(sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(words)
    if getattr(args, "argv", 0) is None:   # a sub-command that records its command line
        args.argv = words[1:]
    func = getattr(args, "func", None)
    if func is None:
        parser.print_help()
        return 2
    try:
        return int(func(args) or 0)
    except FtcError as exc:
        name = " ".join(w for w in (args.command, getattr(args, "bag_command", None)) if w)
        print(f"ftc {name}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"ftc {args.command}: interrupted", file=sys.stderr)
        return 130


def console() -> None:
    """The ``ftc`` executable: :func:`main`, then a quick exit.

    The objects left at the end (the simulation's, numba's, matplotlib's, Pinocchio's) are
    frozen out of the collector's reach first, so the interpreter's last collection does not
    walk them: 0.05 s to exit instead of 0.45 s after ``ftc sim`` here.
    """
    import gc

    status = main()
    gc.freeze()
    sys.exit(status)


if __name__ == "__main__":
    console()
