"""The output bag of offline observation: estimates and a copy of the input, one bag.

:func:`write_estimates` writes

* ``/velocity_observer/joint_states``: p̂1 in ``position`` and p̂2 in ``velocity``, one
  message per accepted input sample, names = the selected joints, ``header.stamp`` =
  the input's stamp (its log time when the input sets no stamps);
* ``/joint_states``: a copy of the input's positions of the same joints (and its
  measured velocity, when it has one), one message per input sample with finite
  positions, so that the two can be plotted together.

Both carry the input's log time. Messages are serialized in batches from one
template (:class:`BatchEncoder`). A bag that fails while being written is removed.
"""
from __future__ import annotations

import shutil
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from ftc_control.errors import FtcInputError
from ftc_control.offline_observation.bag_input import JOINT_STATE, _view_offset
from ftc_control.offline_observation.log import JointLog

__all__ = ["ESTIMATE_TOPIC", "COPY_TOPIC", "BatchEncoder", "write_estimates"]

#: Output topics (CONTRACT.md).
ESTIMATE_TOPIC = "/velocity_observer/joint_states"
COPY_TOPIC = "/joint_states"

_BATCH = 50_000        # messages encoded per batch


class BatchEncoder:
    """Serialize many JointStates of fixed names from arrays, from one template.

    Parameters
    ----------
    names : sequence of str, length n
    with_velocity : bool
        Fill ``velocity`` too (else it is left empty).
    """

    def __init__(self, names: Sequence[str], with_velocity: bool) -> None:
        from ftc_control.messages.joint_state import JointStateEncoder, decode_joint_state

        n = len(names)
        tmpl = JointStateEncoder(names).encode(0, np.zeros(n),
                                               np.zeros(n) if with_velocity else np.zeros(0))
        msg = decode_joint_state(tmpl)
        self.n = n
        self.size = len(tmpl)
        self.template = np.frombuffer(tmpl, np.uint8)
        self.pos_off = _view_offset(msg.position, tmpl)
        self.vel_off = _view_offset(msg.velocity, tmpl) if with_velocity else -1

    def encode(self, stamp_ns: np.ndarray, position: np.ndarray,
               velocity: np.ndarray | None = None) -> bytes:
        """Messages back to back, ``self.size`` bytes each.

        Parameters
        ----------
        stamp_ns : numpy.ndarray of int64, shape (K,)
        position : numpy.ndarray, shape (K, n) [rad]
        velocity : numpy.ndarray, shape (K, n) [rad/s], if ``with_velocity``

        Raises
        ------
        FtcInputError
            A stamp outside builtin_interfaces/Time's int32 seconds.
        """
        k = stamp_ns.shape[0]
        sec, nsec = np.divmod(stamp_ns.astype(np.int64), 1_000_000_000)
        if k and (sec.min() < -(2**31) or sec.max() > 2**31 - 1):
            raise FtcInputError("stamp: outside the int32 seconds of builtin_interfaces/Time")
        block = np.tile(self.template, (k, 1))
        block[:, 4:8] = sec.astype("<i4").view(np.uint8).reshape(k, 4)
        block[:, 8:12] = nsec.astype("<u4").view(np.uint8).reshape(k, 4)
        n8 = 8 * self.n
        block[:, self.pos_off:self.pos_off + n8] = np.ascontiguousarray(
            position, dtype="<f8").view(np.uint8).reshape(k, n8)
        if self.vel_off >= 0:
            block[:, self.vel_off:self.vel_off + n8] = np.ascontiguousarray(
                velocity, dtype="<f8").view(np.uint8).reshape(k, n8)
        return block.tobytes()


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
    from ftc_control.bags.writer import OfflineBagWriter

    path = Path(path)
    n_in = log.t.shape[0]
    has_est = np.full(n_in, -1, dtype=np.int64)
    has_est[samples] = np.arange(samples.size)
    copy_ok = np.isfinite(log.q).all(axis=1) & copy
    vel_ok = (np.isfinite(log.v).all(axis=1) & copy_ok) if log.v is not None \
        else np.zeros(n_in, dtype=bool)
    est_enc = BatchEncoder(joints, True)
    pos_enc = BatchEncoder(joints, False)
    vel_enc = BatchEncoder(joints, True) if log.v is not None else None
    copies = 0
    writer = OfflineBagWriter(path, compression=compression)
    try:
        with writer as bag:
            if copy:
                bag.add_topic(COPY_TOPIC, JOINT_STATE)
            bag.add_topic(ESTIMATE_TOPIC, JOINT_STATE)
            write = bag.write
            for a in range(0, n_in, _BATCH):
                b = min(n_in, a + _BATCH)
                sl = slice(a, b)
                e_rows = has_est[sl]
                e_sel = e_rows[e_rows >= 0]
                est = memoryview(est_enc.encode(log.stamp_ns[a:b][e_rows >= 0], p1[e_sel],
                                                p2[e_sel]))
                vm = vel_ok[sl]
                pm = copy_ok[sl] & ~vm
                vel_blob = memoryview(vel_enc.encode(log.stamp_ns[sl][vm], log.q[sl][vm],
                                                     log.v[sl][vm])) \
                    if (vel_enc is not None and log.v is not None) else memoryview(b"")
                pos_blob = memoryview(pos_enc.encode(log.stamp_ns[sl][pm], log.q[sl][pm]))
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


