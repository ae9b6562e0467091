"""A recorded joint log as arrays (:class:`JointLog`): what every reader returns.

The readers (:mod:`.bag_input`, :mod:`.csv_input`) build it; :func:`.read.read_log` picks
the reader by the input's kind. This module imports neither, so imports run one way:
``log`` <- readers <- ``read``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["JointLog"]


@dataclass(frozen=True, eq=False)
class JointLog:
    """Input samples of the selected joints (N samples, n joints).

    Attributes
    ----------
    t : numpy.ndarray, shape (N,)
        Instants for the observer [s] (bags: from ``origin_ns``; CSV: its time column).
    stamp_ns : numpy.ndarray of int64, shape (N,)
        Output ``header.stamp`` [ns]: the input stamp, or the log time when the input
        sets no stamps (all zero).
    log_ns : numpy.ndarray of int64, shape (N,)
        Log (receive) time [ns].
    q : numpy.ndarray, shape (N, n)
        Positions [rad] (NaN where the input has none).
    v : numpy.ndarray, shape (N, n) or None
        Measured velocity [rad/s] (NaN where a sample has none); None if no sample has one.
    effort : numpy.ndarray, shape (N, n) or None
        Measured effort [N·m] (JointState ``effort``, CSV effort columns; NaN where a
        sample has none); None if no sample has one.
    zero_stamps : int
        Samples given their log time for a ``header.stamp`` that was not set.
    origin_ns : int
        ``t = (stamp_ns - origin_ns) * 1e-9`` for bags; 0 for CSV.
    tau_t, tau : numpy.ndarray, shapes (K,) and (K, n), or None
        Torque commands of ``/ftc_controller/torque`` [N·m] and their instants [s].
    """

    t: np.ndarray
    stamp_ns: np.ndarray
    log_ns: np.ndarray
    q: np.ndarray
    v: np.ndarray | None
    effort: np.ndarray | None = None
    zero_stamps: int = 0
    origin_ns: int = 0
    tau_t: np.ndarray | None = None
    tau: np.ndarray | None = None

