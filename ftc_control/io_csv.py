"""Load a joint log from a CSV file (time, positions, optional reference velocities).

The columns are given by index, e.g. for the UR10e logs of
``/work/shared/data/ur10e-mamedov2020``::

    log = load_csv(path, time_col=0, position_cols=range(1, 7),
                   velocity_cols=range(7, 13), names=UR_JOINTS)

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

__all__ = ["CsvLog", "load_csv"]


@dataclass(frozen=True, eq=False)
class CsvLog:
    """A joint log read from CSV.

    Attributes
    ----------
    path : pathlib.Path
    t : numpy.ndarray, shape (N,)
        Time [s], non-decreasing (repeated instants are kept: the time base skips them).
    q : numpy.ndarray, shape (N, n)
        Positions [rad] (NaN where a cell says ``nan``).
    v : numpy.ndarray, shape (N, n) or None
        Reference velocities [rad/s] if velocity columns were given.
    names : tuple of str, length n
        Joint names.
    """

    path: Path
    t: np.ndarray
    q: np.ndarray
    v: np.ndarray | None
    names: tuple[str, ...]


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
             header_rows: int = 0, time_scale: float = 1.0) -> CsvLog:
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
    tcol = _columns("time_col", [time_col])[0]
    if isinstance(header_rows, bool) or not isinstance(header_rows, int) or header_rows < 0:
        raise FtcParameterError("header_rows", f"expected an integer >= 0, got {header_rows!r}")
    if not (isinstance(time_scale, (int, float)) and math.isfinite(time_scale)
            and time_scale > 0):
        raise FtcParameterError("time_scale", f"expected a number > 0, got {time_scale!r}")
    need = max([tcol] + pos + (vel or [])) + 1
    try:
        fh = p.open(newline="")
    except OSError as exc:
        raise FtcInputError(f"{p}: cannot open CSV log: {exc.strerror}") from None
    header: list[str] | None = None
    rows_t: list[float] = []
    rows_q: list[list[float]] = []
    rows_v: list[list[float]] = []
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
                if rows_t and t < rows_t[-1]:
                    raise FtcInputError(f"{p}:{line}: time goes backwards: {t!r} s after "
                                        f"{rows_t[-1]!r} s (expected non-decreasing time)")
                rows_t.append(t)
                rows_q.append([num(c) for c in pos])
                if vel is not None:
                    rows_v.append([num(c) for c in vel])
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
                  None if vel is None else np.array(rows_v, dtype=np.float64), joint_names)
