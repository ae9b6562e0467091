"""Read a recorded joint log, a bag or a CSV file, into a :class:`~.log.JointLog`.

:func:`read_log` picks the reader by the input's kind: a rosbag2 bag (directory,
``.mcap`` or ``.db3``) or a ROS 1 ``.bag`` goes to
:func:`ftc_control.offline_observation.bag_input.read_bag`, anything else to
:func:`ftc_control.offline_observation.csv_input.read_csv`. Joints are always selected by
name, in the order asked for.
"""
from __future__ import annotations

from pathlib import Path
from typing import Callable, Sequence

from ftc_control.errors import FtcInputError, FtcParameterError
from ftc_control.offline_observation.bag_input import read_bag
from ftc_control.offline_observation.csv_input import CsvColumns, read_csv
from ftc_control.offline_observation.log import JointLog

__all__ = ["BAG_SUFFIXES", "is_bag", "read_log"]

#: Suffixes of single-file bags.
BAG_SUFFIXES = (".mcap", ".db3", ".bag")


def is_bag(path: str | Path, fmt: str = "auto") -> bool:
    """Whether ``path`` is read as a bag (``fmt`` ``auto``, ``bag`` or ``csv``).

    ``auto``: a directory, or a file ending in ``.mcap``, ``.db3`` or ``.bag`` (ROS 1).
    """
    if fmt not in ("auto", "bag", "csv"):
        raise FtcParameterError("format", f"expected 'auto', 'bag' or 'csv', got {fmt!r}")
    if fmt != "auto":
        return fmt == "bag"
    p = Path(path)
    return p.is_dir() or p.suffix in BAG_SUFFIXES


def read_log(path: str | Path, joints: Sequence[str], *, fmt: str = "auto",
             topic: str = "/joint_states", torque: bool = False, csv: object = None,
             progress: Callable[[float], None] | None = None) -> JointLog:
    """Read the joints of a bag or a CSV log.

    Parameters
    ----------
    path : str or Path
    joints : sequence of str, length n
        Joints to read, in this order (matched by name).
    fmt : {'auto', 'bag', 'csv'}
        Input kind (see :func:`is_bag`).
    topic : str
        JointState topic of a bag.
    torque : bool
        Also read a bag's ``/ftc_controller/torque`` (model-based observers).
    csv : CsvColumns, optional
        Column layout of a CSV log (default: :class:`~.csv_input.CsvColumns()`).
    progress : callable, optional
        Called with the fraction read, in [0, 1] (bags).

    Returns
    -------
    JointLog

    Raises
    ------
    FtcInputError, FtcBagError, FtcParameterError
        Missing input, unreadable bag or CSV, missing joints or topic.
    """
    p = Path(path)
    if not p.exists():
        raise FtcInputError(f"input '{p}': no such file or directory")
    if is_bag(p, fmt):
        return read_bag(p, topic, joints, torque=torque, progress=progress)
    if csv is None:
        csv = CsvColumns()
    if not isinstance(csv, CsvColumns):
        raise FtcParameterError("csv", f"expected CsvColumns, got {type(csv).__name__}")
    return read_csv(p, joints, csv)
