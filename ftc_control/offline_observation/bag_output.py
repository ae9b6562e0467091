"""The output bag of offline observation: estimates and a copy of the input, one bag.

:func:`write_estimates` writes

* ``/velocity_observer/joint_states``: p̂1 in ``position`` and p̂2 in ``velocity``, one
  message per accepted input sample, names = the selected joints, ``header.stamp`` =
  the input's stamp (its log time when the input sets no stamps);
* ``/joint_states``: a copy of the input's positions of the same joints (and its
  measured velocity, when it has one), one message per input sample with finite
  positions, so that the two can be plotted together.

Both carry the input's log time. Messages are serialized in batches from one
template (:class:`ftc_control.messages.joint_state.BatchEncoder`). A bag that fails while being written is removed.
"""
from __future__ import annotations

import shutil
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from ftc_control.errors import FtcInputError
from ftc_control.messages.joint_state import BatchEncoder
from ftc_control.offline_observation.bag_input import JOINT_STATE
from ftc_control.offline_observation.log import JointLog

__all__ = ["ESTIMATE_TOPIC", "COPY_TOPIC", "write_estimates"]

#: Output topics (CONTRACT.md).
ESTIMATE_TOPIC = "/velocity_observer/joint_states"
COPY_TOPIC = "/joint_states"

_BATCH = 50_000        # messages encoded per batch


def write_estimates(path: str | Path, joints: Sequence[str], log: JointLog,
                    samples: np.ndarray, p1: np.ndarray, p2: np.ndarray, *,
                    compression: str | None = None, copy: bool = True,
                    progress: Callable[[float], None] | None = None) -> tuple[int, int]:
    """Write the estimates and the input copy to a new bag (removed again on failure).

    Parameters
    ----------
    path : Path
        New bag directory (must not exist).
    joints : sequence of str, length n
    log : JointLog
        The input (N samples).
    samples : numpy.ndarray of intp, shape (M,)
        Input sample of each estimate.
    p1, p2 : numpy.ndarray, shape (M, n)
        Estimated positions [rad] and velocities [rad/s], finite.
    compression : {None, 'zstd'}
        Chunk compression.
    copy : bool
        Also write the copy on ``/joint_states`` (False: the estimates alone, half the
        messages: writing them is most of ``ftc observe``'s time).
    progress : callable, optional
        Called with the fraction written, in [0, 1].

    Returns
    -------
    (copies, estimates) : (int, int)
        Messages written on ``/joint_states`` and on ``/velocity_observer/joint_states``.
    """
    from ftc_control.bags.reader import gc_paused
    from ftc_control.bags.writer import OfflineBagWriter

    path = Path(path)
    n_in = log.t.shape[0]
    has_est = np.full(n_in, -1, dtype=np.int64)
    has_est[samples] = np.arange(samples.size)
    copy_ok = np.isfinite(log.q).all(axis=1) & copy
    vel_ok = (np.isfinite(log.v).all(axis=1) & copy_ok) if log.v is not None \
        else np.zeros(n_in, dtype=bool)
    est_enc = BatchEncoder(joints, ("position", "velocity"))
    pos_enc = BatchEncoder(joints, ("position",))
    vel_enc = BatchEncoder(joints, ("position", "velocity")) if log.v is not None else None
    copies = 0
    writer = OfflineBagWriter(path, compression=compression)
    try:
        with writer as bag, gc_paused():
            if copy:
                bag.add_topic(COPY_TOPIC, JOINT_STATE)
            bag.add_topic(ESTIMATE_TOPIC, JOINT_STATE)
            write = bag.write
            for a in range(0, n_in, _BATCH):
                b = min(n_in, a + _BATCH)
                sl = slice(a, b)
                e_rows = has_est[sl]
                e_sel = e_rows[e_rows >= 0]
                est = memoryview(est_enc.encode(log.stamp_ns[a:b][e_rows >= 0],
                                                position=p1[e_sel], velocity=p2[e_sel]))
                vm = vel_ok[sl]
                pm = copy_ok[sl] & ~vm
                vel_blob = memoryview(vel_enc.encode(log.stamp_ns[sl][vm], position=log.q[sl][vm],
                                                     velocity=log.v[sl][vm])) \
                    if (vel_enc is not None and log.v is not None) else memoryview(b"")
                pos_blob = memoryview(pos_enc.encode(log.stamp_ns[sl][pm], position=log.q[sl][pm]))
                es, ps = est_enc.size, pos_enc.size
                vs = vel_enc.size if vel_enc else 0
                ie = ip = iv = 0
                logs = log.log_ns[sl].tolist()
                for k, (lt, e, c_v, c_p) in enumerate(zip(logs, (e_rows >= 0).tolist(),
                                                          vm.tolist(), pm.tolist())):
                    if c_v:
                        write(COPY_TOPIC, lt, vel_blob[iv:iv + vs])
                        iv += vs
                    elif c_p:
                        write(COPY_TOPIC, lt, pos_blob[ip:ip + ps])
                        ip += ps
                    if e:
                        write(ESTIMATE_TOPIC, lt, est[ie:ie + es])
                        ie += es
                copies += int(vm.sum() + pm.sum())
                if progress is not None:
                    progress(b / n_in)
    except BaseException:
        shutil.rmtree(path, ignore_errors=True)  # no half-written bag
        raise
    return copies, int(samples.size)


