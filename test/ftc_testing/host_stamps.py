"""Streams as a host logs them: a fixed-tick source stamped with the host's clock.

The source samples on an exact tick; each sample reaches the host after a random delay
and is stamped with the host's clock then. Some ticks never arrive, and the host writes
some rows twice (the latest sample again, under a new stamp). This is what the clock
recovery of ``ftc_control.core.observers.timebase`` must undo.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class HostLog:
    """Rows of a host-stamped log (R rows) of a source with N ticks.

    Attributes
    ----------
    tick : numpy.ndarray of int, shape (R,)
        The source tick each row carries.
    stamp : numpy.ndarray, shape (R,)
        Host stamps [s].
    repeat : numpy.ndarray of bool, shape (R,)
        Rows that repeat the row before (same sample, new stamp).
    """

    tick: np.ndarray
    stamp: np.ndarray
    repeat: np.ndarray


def delays(rng: np.random.Generator, n: int) -> np.ndarray:
    """Heavy-tailed delays in [0.05, 3] ms: 0.05 ms plus a lognormal of median 0.1 ms and
    log-deviation 1 (about 6 % above 0.5 ms, 1.5 % above 1 ms), clipped at 3 ms."""
    return np.clip(0.05e-3 + rng.lognormal(np.log(0.1e-3), 1.0, n), 0.05e-3, 3e-3)


def host_log(t_tick: np.ndarray, rng: np.random.Generator, *, drop: float = 0.05,
             repeat: float = 0.05, fifo: bool = False) -> HostLog:
    """Rows for ticks at ``t_tick`` [s]: ``drop`` of the ticks lost, ``repeat`` of the rows
    written twice (the second 0.2-1 ms later), each stamped tick + :func:`delays`.

    ``fifo``: a stamp is never earlier than the row before (a host reading one queue);
    else the delays are independent and stamps may go back a little.
    """
    n = t_tick.size
    keep = rng.random(n) >= drop
    keep[0] = True
    ticks = np.flatnonzero(keep)
    st = t_tick[ticks] + delays(rng, ticks.size)
    if fifo:
        st = np.maximum.accumulate(st)
    rep = rng.random(ticks.size) < repeat
    rows = np.repeat(np.arange(ticks.size), np.where(rep, 2, 1))
    second = np.zeros(rows.size, dtype=bool)
    second[1:] = rows[1:] == rows[:-1]
    stamp = st[rows] + np.where(second, rng.uniform(0.2e-3, 1.0e-3, rows.size), 0.0)
    return HostLog(ticks[rows], stamp, second)
