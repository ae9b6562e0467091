"""Joint logs from CSV files: time, positions, optional velocities and efforts.

:func:`load_csv` reads the columns given by index, e.g. for a UR10e log with the
time, then six positions, then six measured velocities::

    log = load_csv(path, time_col=0, position_cols=range(1, 7),
                   velocity_cols=range(7, 13), names=UR_JOINTS)

:func:`read_csv` does that for a :class:`CsvColumns` layout and selects joints
by name into a :class:`~ftc_control.offline_observation.log.JointLog`.
Errors name the file and the line (1-based, as an editor shows it).
"""
from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ftc_control.errors import FtcInputError, FtcParameterError
from ftc_control.offline_observation.log import JointLog

__all__ = ["CsvLog", "CsvColumns", "load_csv", "read_csv"]


@dataclass(frozen=True, eq=False)
class CsvLog:
    """A joint log read from CSV.

    Attributes
    ----------
    path : pathlib.Path
    t : numpy.ndarray, shape (N,)
        Time [s], as the file has it: repeated instants are kept (the time base skips
        them), and so are times that go back (the time base resets at a jump back, and
        takes a host's out-of-order stamps for jitter once it has recovered the clock).
    q : numpy.ndarray, shape (N, n)
        Positions [rad] (NaN where a cell says ``nan``).
    v : numpy.ndarray, shape (N, n) or None
        Reference velocities [rad/s] if velocity columns were given.
    names : tuple of str, length n
        Joint names.
    effort : numpy.ndarray, shape (N, n) or None
        Measured efforts [N·m] if effort columns were given.
    """

    path: Path
    t: np.ndarray
    q: np.ndarray
    v: np.ndarray | None
    names: tuple[str, ...]
    effort: np.ndarray | None = None


def _columns(name: str, cols: Any) -> list[int]:
    if isinstance(cols, (str, bytes)):
        raise FtcParameterError(name, f"expected a list of column indices, got {cols!r}")
    try:
        items = list(cols)
    except TypeError:
        raise FtcParameterError(name, f"expected a list of column indices, got {cols!r}") \
            from None
    for c in items:
        if isinstance(c, bool) or not isinstance(c, (int, np.integer)) or c < 0:
            raise FtcParameterError(name, f"expected integer column indices >= 0, got {c!r}")
    return [int(c) for c in items]


def load_csv(path: str | Path, *, time_col: int = 0, position_cols: Sequence[int],
             velocity_cols: Sequence[int] | None = None,
             names: Sequence[str] | None = None, delimiter: str = ",",
             header_rows: int = 0, time_scale: float = 1.0,
             effort_cols: Sequence[int] | None = None) -> CsvLog:
    """Read a CSV joint log.

    Parameters
    ----------
    path : str or Path
    time_col : int
        Index of the time column (0-based).
    position_cols : sequence of int
        Indices of the position columns, one per joint [rad].
    velocity_cols : sequence of int, optional
        Indices of reference velocity columns, same length as ``position_cols``.
    effort_cols : sequence of int, optional
        Indices of measured effort (torque) columns [N·m], same length as
        ``position_cols``.
    names : sequence of str, optional
        Joint names; default: the header cells of the position columns if
        ``header_rows >= 1``, else ``joint1 ... jointn``.
    delimiter : str
        Cell separator.
    header_rows : int
        Lines to skip at the top (the last one is read as the header). Blank lines
        and lines starting with ``#`` are skipped anywhere.
    time_scale : float
        Factor to seconds (e.g. 1e-9 for nanosecond stamps).

    Returns
    -------
    CsvLog

    Raises
    ------
    FtcInputError
        Missing file, no data, ragged rows, columns out of range, non-numeric cells,
        non-finite or decreasing time; the message names the file and line.
    FtcParameterError
        Bad column lists or names.
    """
    p = Path(path)
    pos = _columns("position_cols", position_cols)
    if not pos:
        raise FtcParameterError("position_cols", "expected at least one column")
    vel = None if velocity_cols is None else _columns("velocity_cols", velocity_cols)
    if vel is not None and len(vel) != len(pos):
        raise FtcParameterError("velocity_cols", f"expected {len(pos)} columns (one per "
                                                 f"position column), got {len(vel)}")
    eff = None if effort_cols is None else _columns("effort_cols", effort_cols)
    if eff is not None and len(eff) != len(pos):
        raise FtcParameterError("effort_cols", f"expected {len(pos)} columns (one per "
                                               f"position column), got {len(eff)}")
    tcol = _columns("time_col", [time_col])[0]
    if isinstance(header_rows, bool) or not isinstance(header_rows, int) or header_rows < 0:
        raise FtcParameterError("header_rows", f"expected an integer >= 0, got {header_rows!r}")
    if not (isinstance(time_scale, (int, float)) and math.isfinite(time_scale)
            and time_scale > 0):
        raise FtcParameterError("time_scale", f"expected a number > 0, got {time_scale!r}")
    need = max([tcol] + pos + (vel or []) + (eff or [])) + 1
    try:
        fh = p.open(newline="")
    except OSError as exc:
        raise FtcInputError(f"{p}: cannot open CSV log: {exc.strerror}") from None
    header: list[str] | None = None
    rows_t: list[float] = []
    rows_q: list[list[float]] = []
    rows_v: list[list[float]] = []
    rows_e: list[list[float]] = []
    width: int | None = None
    with fh:
        reader = csv.reader(fh, delimiter=delimiter)
        try:
            for cells in reader:
                line = reader.line_num
                if line <= header_rows:
                    header = cells
                    continue
                if not cells or not "".join(cells).strip() or cells[0].lstrip().startswith("#"):
                    continue
                if cells[-1].strip() == "":  # tolerate a trailing delimiter
                    cells = cells[:-1]
                if width is None:
                    width = len(cells)
                    if width < need:
                        raise FtcInputError(
                            f"{p}:{line}: expected at least {need} columns (largest index "
                            f"asked is {need - 1}), got {width}")
                elif len(cells) != width:
                    raise FtcInputError(f"{p}:{line}: ragged row: expected {width} cells like "
                                        f"the first data row, got {len(cells)}")

                def num(col: int) -> float:
                    text = cells[col].strip()
                    try:
                        return float(text)
                    except ValueError:
                        raise FtcInputError(f"{p}:{line}: column {col}: expected a number, "
                                            f"got {text!r}") from None

                t = num(tcol) * time_scale
                if not math.isfinite(t):
                    raise FtcInputError(f"{p}:{line}: column {tcol}: expected a finite time, "
                                        f"got {cells[tcol].strip()!r}")
                rows_t.append(t)
                rows_q.append([num(c) for c in pos])
                if vel is not None:
                    rows_v.append([num(c) for c in vel])
                if eff is not None:
                    rows_e.append([num(c) for c in eff])
        except csv.Error as exc:
            raise FtcInputError(f"{p}:{reader.line_num}: malformed CSV: {exc}") from None
        except UnicodeDecodeError:
            raise FtcInputError(f"{p}: not a text CSV file (cannot decode)") from None
    if not rows_t:
        raise FtcInputError(f"{p}: no data rows")
    n = len(pos)
    if names is None:
        if header is not None and len(header) >= need:
            joint_names = tuple(header[c].strip() for c in pos)
        else:
            joint_names = tuple(f"joint{i + 1}" for i in range(n))
    else:
        joint_names = tuple(names)
        if len(joint_names) != n or not all(isinstance(s, str) and s for s in joint_names):
            raise FtcParameterError("names", f"expected {n} non-empty names, got {names!r}")
    if len(set(joint_names)) != n:
        raise FtcParameterError("names", f"expected distinct names, got {joint_names!r}")
    return CsvLog(p, np.array(rows_t), np.array(rows_q, dtype=np.float64),
                  None if vel is None else np.array(rows_v, dtype=np.float64), joint_names,
                  None if eff is None else np.array(rows_e, dtype=np.float64))


@dataclass(frozen=True)
class CsvColumns:
    """The column layout of a CSV log (indices 0-based).

    Attributes
    ----------
    time_col : int
        Time column.
    position_cols : sequence of int, optional
        Position columns [rad]; default: the n columns after the time column, n = the
        number of joints asked for.
    velocity_cols, effort_cols : sequence of int, optional
        Measured velocity [rad/s] and effort [N·m] columns, one per position column.
    names : sequence of str, optional
        Joint names of the position columns; default: the joints asked for when the
        counts match and there is no header row, else the header cells.
    delimiter : str
    header_rows : int
        Lines at the top to skip; the last one names the columns.
    time_scale : float
        Factor from the time column to seconds.
    """

    time_col: int = 0
    position_cols: Sequence[int] | None = None
    velocity_cols: Sequence[int] | None = None
    effort_cols: Sequence[int] | None = None
    names: Sequence[str] | None = None
    delimiter: str = ","
    header_rows: int = 0
    time_scale: float = 1.0


def read_csv(path: str | Path, joints: Sequence[str],
             columns: CsvColumns | None = None) -> JointLog:
    """Read a CSV log and select ``joints`` by name.

    Parameters
    ----------
    path : str or Path
    joints : sequence of str, length n
        Joints to read, in this order.
    columns : CsvColumns, optional
        The layout (default: time in column 0, then the n positions).

    Returns
    -------
    JointLog
        ``stamp_ns = log_ns`` = the time column in ns; no torque commands.

    Raises
    ------
    FtcInputError
        Unreadable CSV (see :func:`load_csv`), missing joints, negative times.
    FtcParameterError
        Bad column lists or names (``name`` is the :class:`CsvColumns` field).
    """
    from ftc_control.messages.joint_state import JointSelector

    c = CsvColumns() if columns is None else columns
    p = Path(path)
    n = len(joints)
    pos = (list(c.position_cols) if c.position_cols is not None
           else list(range(c.time_col + 1, c.time_col + 1 + n)))
    names = None
    if c.names is not None:
        names = list(c.names)
    elif c.header_rows == 0 and len(pos) == n:
        names = list(joints)  # the columns are the params file's joints, in its order
    log = load_csv(p, time_col=c.time_col, position_cols=pos, velocity_cols=c.velocity_cols,
                   effort_cols=c.effort_cols, names=names, delimiter=c.delimiter,
                   header_rows=c.header_rows, time_scale=c.time_scale)
    try:
        idx = JointSelector(joints).index(log.names)
    except FtcInputError as exc:
        raise FtcInputError(f"{p}: {exc} (name the CSV's columns with --names)") from None

    def pick(a: np.ndarray | None) -> np.ndarray | None:
        if a is None:
            return None
        return np.ascontiguousarray(a if idx is None else a[:, idx])

    stamp = np.round(log.t * 1e9).astype(np.int64)
    if stamp[0] < 0:
        raise FtcInputError(f"{p}: time starts at {log.t[0]!r} s; a bag's log time "
                            "cannot be negative (expected times >= 0)")
    q = pick(log.q)
    assert q is not None
    return JointLog(t=log.t, stamp_ns=stamp, log_ns=stamp, q=q, v=pick(log.v),
                    effort=pick(log.effort))
