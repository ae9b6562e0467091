"""``ftc observe``: the velocity observer over a recorded bag or CSV log, faster than real time.

``ftc observe INPUT OUTPUT_BAG --params FILE [--topic /joint_states]`` reads the joint
positions of ``INPUT`` (a rosbag2 bag, MCAP or sqlite3, or a CSV log), runs the time base
and the observer of ``FILE``'s ``velocity_observer`` section over them and writes a new
bag with ``/velocity_observer/joint_states`` (the estimates) and ``/joint_states`` (a copy
of the input's positions, to plot both together; ``--no-copy`` leaves it out).

This module parses the command line and prints; the work is done by
:mod:`ftc_control.offline_observation` (:func:`~ftc_control.offline_observation.observe_file`).
:func:`add_input_arguments` and :func:`csv_columns` give other commands the same input
options.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from ftc_control.errors import FtcParameterError

#: CsvColumns field -> the option that sets it (errors name the option).
_OPTION_OF = {"names": "--names", "velocity_cols": "--velocity-cols",
              "effort_cols": "--effort-cols", "position_cols": "--position-cols",
              "time_scale": "--time-scale", "header_rows": "--header-rows",
              "time_col": "--time-col", "format": "--format"}


def register(sub: Any) -> None:
    """Add ``observe`` to the ``ftc`` sub-commands."""
    p = sub.add_parser(
        "observe", help="run the velocity observer over a recorded bag or CSV log",
        description="Run the velocity observer of a params file over a recorded bag (rosbag2,\n"
                    "MCAP or sqlite3; ROS 1 .bag) or a CSV log, faster than real time. Writes a\n"
                    "new bag with /velocity_observer/joint_states (estimated position and\n"
                    "velocity of the params file's joints) and, to plot both together,\n"
                    "/joint_states (the input's positions of those joints, with its measured\n"
                    "velocity when it has one). Stamps and log times are the input's; when a\n"
                    "topic sets no stamps (all zero) its log times stand in. What the time base\n"
                    "did (repeated samples skipped, host stamps repaired by the recovered clock,\n"
                    "resets on a backwards jump or a gap > max_gap) is summarized at the end,\n"
                    "per joint. Gains from the log itself: ftc tune-observer.",
        epilog="examples:\n"
               "  ftc observe runs/oftc1/bag out_bag --params config/oftc1.yaml\n"
               "  ftc observe robot.bag out_bag --params config/ur10e_observer.yaml   # ROS 1\n"
               "  ftc observe log.csv out_bag --params config/ur10e_observer.yaml \\\n"
               "      --time-col 0 --position-cols 1-6 --velocity-cols 7-12\n"
               "CSV columns are 0-based; ranges are inclusive ('1-6' = 1,2,3,4,5,6).",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("input", metavar="INPUT",
                   help="bag directory, .mcap, .db3 or ROS 1 .bag file, or CSV log")
    p.add_argument("output", metavar="OUTPUT_BAG", help="bag directory to create (must not exist)")
    p.add_argument("--params", required=True, metavar="FILE",
                   help="ROS 2 params file with a velocity_observer section "
                        "(e.g. config/ur10e_observer.yaml)")
    add_input_arguments(p)
    p.add_argument("--compression", choices=("none", "zstd"), default="none",
                   help="MCAP chunk compression of the output (default none)")
    p.add_argument("--no-copy", action="store_true",
                   help="write the estimates only, not the copy of the input on /joint_states "
                        "(half the messages: about 1.3x faster on a bag input)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def add_input_arguments(p: argparse.ArgumentParser) -> None:
    """Add the input options (``--topic``, ``--format`` and the CSV group) to ``p``."""
    p.add_argument("--topic", default="/joint_states",
                   help="JointState topic of the input bag (default: /joint_states)")
    p.add_argument("--format", choices=("auto", "bag", "csv"), default="auto",
                   help="input kind (default auto: a directory, .mcap, .db3 or .bag is a bag, "
                        "anything else CSV)")
    g = p.add_argument_group("CSV input")
    g.add_argument("--time-col", type=int, default=0, metavar="C",
                   help="time column (default 0)")
    g.add_argument("--position-cols", metavar="COLS",
                   help="position columns, e.g. 1-6 or 1,2,5 (default: the n columns after "
                        "the time column, n = number of joints in the params file)")
    g.add_argument("--velocity-cols", metavar="COLS",
                   help="measured velocity columns, one per position column (optional)")
    g.add_argument("--effort-cols", metavar="COLS",
                   help="measured effort (torque) columns, one per position column (optional)")
    p.add_argument("--effort-scale", metavar="K1,K2,...",
                   help="factor(s) from the log's efforts to joint torque [N·m], one per joint "
                        "or one for all (e.g. drive gains [N·m/A] when the efforts are motor "
                        "currents); default 1")
    g.add_argument("--names", metavar="A,B,...",
                   help="joint names of the position columns (default: the params file's "
                        "joints when the counts match and there is no header row, else the "
                        "header cells)")
    g.add_argument("--delimiter", default=",", help="cell separator (default ',')")
    g.add_argument("--header-rows", type=int, default=0, metavar="K",
                   help="lines at the top to skip; the last one names the columns (default 0)")
    g.add_argument("--time-scale", type=float, default=1.0, metavar="F",
                   help="factor from the time column to seconds, e.g. 1e-9 (default 1)")



def parse_columns(text: str, option: str) -> list[int]:
    """``"1-6"``, ``"1,3,5"`` or ``"1-3,7"`` -> column indices (0-based, ranges inclusive).

    Raises
    ------
    FtcParameterError
        Naming ``option`` for anything else.
    """
    cols: list[int] = []
    for part in text.split(","):
        part = part.strip()
        lo, sep, hi = part.partition("-")
        try:
            a = int(lo)
            b = int(hi) if sep else a
        except ValueError:
            raise FtcParameterError(option, f"expected column indices like '1-6' or "
                                            f"'1,3,5' (0-based), got {text!r}") from None
        if a < 0 or b < a:
            raise FtcParameterError(option, f"expected ranges 'a-b' with 0 <= a <= b, got "
                                            f"{part!r} in {text!r}")
        cols.extend(range(a, b + 1))
    if len(set(cols)) != len(cols):
        raise FtcParameterError(option, f"a column is listed twice in {text!r}")
    return cols


def csv_columns(args: argparse.Namespace) -> Any:
    """The :class:`~ftc_control.offline_observation.CsvColumns` of the parsed options.

    Raises
    ------
    FtcParameterError
        Naming the option whose column list is malformed.
    """
    from ftc_control.offline_observation import CsvColumns

    def cols(text: str | None, option: str) -> list[int] | None:
        return parse_columns(text, option) if text else None

    return CsvColumns(
        time_col=args.time_col, position_cols=cols(args.position_cols, "--position-cols"),
        velocity_cols=cols(args.velocity_cols, "--velocity-cols"),
        effort_cols=cols(args.effort_cols, "--effort-cols"),
        names=[s.strip() for s in args.names.split(",")] if args.names else None,
        delimiter=args.delimiter, header_rows=args.header_rows, time_scale=args.time_scale)


def run(args: argparse.Namespace) -> int:
    """Run ``ftc observe``."""
    from ftc_control.cli.progress import Progress
    from ftc_control.core.observers import timebase as T
    from ftc_control.offline_observation import load_observer_settings, observe_file

    from ftc_control.offline_observation.identify import parse_scale

    settings = load_observer_settings(args.params)
    progress = Progress(f"ftc observe {Path(args.input).name}", enabled=not args.quiet)
    scale = (None if args.effort_scale is None
             else parse_scale(args.effort_scale, len(settings.joints)))
    try:
        done = observe_file(args.input, args.output, settings, fmt=args.format,
                            topic=args.topic, csv=csv_columns(args),
                            compression=None if args.compression == "none" else "zstd",
                            copy=not args.no_copy, progress=progress, effort_scale=scale)
    except FtcParameterError as exc:
        if exc.name in _OPTION_OF:  # a CSV layout field: name the option that set it
            raise FtcParameterError(_OPTION_OF[exc.name], str(exc).split(": ", 1)[-1]) \
                from None
        raise
    for line in done.warnings:
        print(f"ftc observe: warning: {line}", file=sys.stderr)
    elapsed = done.elapsed_s
    rate = done.samples_in / elapsed if elapsed > 0 else float("inf")
    span = done.span_s
    times = f", {span / elapsed:.0f}x real time" if span > 0 and elapsed > 0 else ""
    origin = f", t from {done.log.origin_ns * 1e-9:.9f} s" if done.is_bag else ""
    print(f"{done.source} -> {done.output} ({settings.observer_type}, "
          f"{len(settings.joints)} joints{origin})")
    print(f"  samples in {done.samples_in}, estimates out {done.estimates_out}, copies out "
          f"{done.copies}, skipped {done.skipped}, resets {done.resets}")
    for line in T.format_tally(settings.joints, done.tally):
        print(f"  {line}")
    print(f"  {elapsed:.2f} s: {rate:,.0f} samples/s{times}")
    return 0
