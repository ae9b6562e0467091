"""``ftc observe``: the velocity observer over a recorded bag or CSV log, faster than real time.

``ftc observe INPUT OUTPUT_BAG --params FILE [--topic /joint_states]`` reads the joint
positions of ``INPUT`` (a rosbag2 bag, MCAP or sqlite3, or a CSV log), runs the time base
and the observer of ``FILE``'s ``velocity_observer`` section over them
(:func:`ftc_control.observe_offline.observe`) and writes a new bag with

* ``/velocity_observer/joint_states``: p̂1 in ``position`` and p̂2 in ``velocity``, one
  message per accepted input sample (skipped samples give none), names = the selected
  joints, ``header.stamp`` = the input's stamp;
* ``/joint_states``: a copy of the input's positions of the same joints (and its measured
  velocity, when it has one), one message per input sample with finite positions, so
  that the two can be plotted together.

Both carry the input's log time. A zero ``header.stamp`` is replaced by the message's
log time (the instant the observer used) in both output topics. Nothing is ever
overwritten: an existing ``OUTPUT_BAG`` is an error, and a run that fails while writing
removes the partial bag.

Bags are decoded in vectorized batches: messages of one layout (same length, names and
frame id, which is what every driver sends) are stacked into one byte matrix and their
stamps and arrays are read as columns; other messages go through
:func:`ftc_control.nodes.joint_state.decode_joint_state` one by one. Output messages are
built the same way from one template.
"""
from __future__ import annotations

import argparse
import shutil
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from ftc_control.errors import FtcBagError, FtcInputError, FtcParameterError

#: Output topics (CONTRACT.md).
ESTIMATE_TOPIC = "/velocity_observer/joint_states"
COPY_TOPIC = "/joint_states"
TORQUE_TOPIC = "/ftc_controller/torque"
JOINT_STATE = "sensor_msgs/msg/JointState"

_BATCH = 50_000        # messages decoded / encoded per batch
_MAX_TEMPLATES = 8     # layouts tried per message length before decoding one by one


@dataclass(frozen=True, eq=False)
class JointLog:
    """Input samples of the selected joints (N samples, n joints).

    Attributes
    ----------
    t : numpy.ndarray, shape (N,)
        Instants for the observer [s] (bags: from ``origin_ns``; CSV: its time column).
    stamp_ns : numpy.ndarray of int64, shape (N,)
        Output ``header.stamp`` [ns]: the input stamp, or the log time where it is zero.
    log_ns : numpy.ndarray of int64, shape (N,)
        Log (receive) time [ns].
    q : numpy.ndarray, shape (N, n)
        Positions [rad] (NaN where the input has none).
    v : numpy.ndarray, shape (N, n) or None
        Measured velocity [rad/s] (NaN where a message has none); None if no sample has one.
    zero_stamps : int
        Samples whose ``header.stamp`` was zero.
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
    zero_stamps: int = 0
    origin_ns: int = 0
    tau_t: np.ndarray | None = None
    tau: np.ndarray | None = None


# --------------------------------------------------------------------------- decoding

def _view_offset(arr: np.ndarray, buf: bytes) -> int:
    """Byte offset of a frombuffer view ``arr`` inside ``buf``."""
    return arr.__array_interface__["data"][0] - np.frombuffer(buf, np.uint8).__array_interface__[
        "data"][0]


def _columns_f64(block: np.ndarray, start: int, count: int) -> np.ndarray:
    """float64 columns ``count`` wide at byte ``start`` of every row of a uint8 matrix."""
    return np.ascontiguousarray(block[:, start:start + 8 * count]).view("<f8")


def decode_joint_states(datas: Sequence[bytes], joints: Sequence[str],
                        fields: tuple[str, ...] = ("position", "velocity"),
                        what: str = "JointState") -> tuple[np.ndarray, list[np.ndarray]]:
    """Decode many serialized JointStates into arrays of the wanted joints.

    Parameters
    ----------
    datas : sequence of bytes, length K
        CDR messages.
    joints : sequence of str, length n
        Joints to extract, in this order (matched by name).
    fields : tuple of str
        Which of ``position``, ``velocity``, ``effort`` to return.
    what : str
        Names the stream in error messages.

    Returns
    -------
    stamp_ns : numpy.ndarray of int64, shape (K,)
        ``header.stamp`` [ns].
    arrays : list of numpy.ndarray, shape (K, n) each
        One per field; NaN rows where a message leaves the field empty.

    Raises
    ------
    FtcInputError
        A malformed message, or one that lacks a wanted joint (the message lists the
        names it has).
    """
    from ftc_control.nodes.joint_state import JointSelector, decode_joint_state

    sel = JointSelector(joints)
    n = len(sel.wanted)
    k_all = len(datas)
    stamp = np.zeros(k_all, dtype=np.int64)
    out = [np.full((k_all, n), np.nan) for _ in fields]

    def one(i: int) -> None:
        try:
            msg = decode_joint_state(datas[i])
            stamp[i] = msg.stamp_ns
            for f, arr in zip(fields, out):
                vals = sel.select(msg, f)
                if vals is not None:
                    arr[i] = vals
        except FtcInputError as exc:
            raise FtcInputError(f"{what}, message {i}: {exc}") from None

    lengths = np.fromiter(map(len, datas), dtype=np.int64, count=k_all)
    for length in np.unique(lengths):
        rows = np.flatnonzero(lengths == length)
        block = np.frombuffer(b"".join([datas[i] for i in rows.tolist()]), np.uint8).reshape(
            rows.size, int(length))
        todo = np.arange(rows.size)
        for _ in range(_MAX_TEMPLATES):
            if not todo.size:
                break
            r0 = int(todo[0])
            buf = datas[int(rows[r0])]
            one(int(rows[r0]))  # validates the template fully (and fills its row)
            msg = decode_joint_state(buf)
            idx = sel.index(msg.names)
            fixed = np.ones(int(length), dtype=bool)
            fixed[4:12] = False  # the stamp
            spans = {}
            for f in ("position", "velocity", "effort"):
                arr = getattr(msg, f)
                if arr.size:
                    off = _view_offset(arr, buf)
                    fixed[off:off + 8 * arr.size] = False
                    spans[f] = (off, arr.size)
            sub = block[todo]
            same = (sub[:, fixed] == block[r0, fixed]).all(axis=1)
            members = rows[todo[same]]
            sub = sub[same]
            stamp[members] = (np.ascontiguousarray(sub[:, 4:8]).view("<i4")[:, 0].astype(np.int64)
                              * 1_000_000_000
                              + np.ascontiguousarray(sub[:, 8:12]).view("<u4")[:, 0])
            for f, arr in zip(fields, out):
                if f in spans:
                    cols = _columns_f64(sub, *spans[f])
                    arr[members] = cols if idx is None else cols[:, idx]
            todo = todo[~same]
        for r in todo:  # many layouts of one length: one by one
            one(int(rows[r]))
    return stamp, out


# --------------------------------------------------------------------------- encoding

class BatchEncoder:
    """Serialize many JointStates of fixed names from arrays, from one template.

    Parameters
    ----------
    names : sequence of str, length n
    with_velocity : bool
        Fill ``velocity`` too (else it is left empty).
    """

    def __init__(self, names: Sequence[str], with_velocity: bool) -> None:
        from ftc_control.nodes.joint_state import JointStateEncoder, decode_joint_state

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


# --------------------------------------------------------------------------- inputs

def _is_bag(path: Path, fmt: str) -> bool:
    if fmt != "auto":
        return fmt == "bag"
    return path.is_dir() or path.suffix in (".mcap", ".db3")


def read_bag(path: Path, topic: str, joints: Sequence[str], *, torque: bool = False,
             progress: Callable[[float], None] | None = None) -> JointLog:
    """Read the joint states of ``topic`` (and the torques, if asked) from a bag.

    Raises
    ------
    FtcBagError
        Unreadable bag, missing topic (the message lists the bag's topics) or a topic of
        another type.
    FtcInputError
        No messages, malformed ones, or missing joints.
    """
    from ftc_control.bags.reader import BagReader

    with BagReader(path) as bag:
        info = {t.topic: t for t in bag.topics}
        if topic not in info:
            listing = ", ".join(f"{t.topic} ({t.msgtype})" for t in bag.topics) or "none"
            raise FtcBagError(f"bag '{path}' has no topic '{topic}' (choose one with "
                              f"--topic; its topics: {listing})")
        if info[topic].msgtype != JOINT_STATE:
            raise FtcBagError(f"bag '{path}': topic '{topic}' is {info[topic].msgtype}, "
                              f"expected {JOINT_STATE}")
        use_tau = torque and TORQUE_TOPIC in info and info[TORQUE_TOPIC].msgtype == JOINT_STATE
        total = info[topic].count + (info[TORQUE_TOPIC].count if use_tau else 0)
        wanted = [topic] + ([TORQUE_TOPIC] if use_tau else [])
        parts: list[tuple[np.ndarray, np.ndarray, list[np.ndarray]]] = []
        tau_parts: list[tuple[np.ndarray, np.ndarray, list[np.ndarray]]] = []
        datas: list[bytes] = []
        logs: list[int] = []
        tdatas: list[bytes] = []
        tlogs: list[int] = []
        seen = 0

        def flush() -> None:
            if datas:
                st, arrs = decode_joint_states(datas, joints, what=f"topic {topic}")
                parts.append((np.array(logs, dtype=np.int64), st, arrs))
                datas.clear()
                logs.clear()
            if tdatas:
                st, arrs = decode_joint_states(tdatas, joints, ("effort",),
                                               what=f"topic {TORQUE_TOPIC}")
                tau_parts.append((np.array(tlogs, dtype=np.int64), st, arrs))
                tdatas.clear()
                tlogs.clear()

        for name, _type, log, data in bag.messages(wanted):
            if name == topic:
                datas.append(data)
                logs.append(log)
            else:
                tdatas.append(data)
                tlogs.append(log)
            seen += 1
            if len(datas) >= _BATCH or len(tdatas) >= _BATCH:
                flush()
                if progress is not None and total:
                    progress(min(1.0, seen / total))
        flush()
    if not parts:
        raise FtcInputError(f"bag '{path}': topic '{topic}' has no messages")
    log_ns = np.concatenate([p[0] for p in parts])
    stamp = np.concatenate([p[1] for p in parts])
    q = np.concatenate([p[2][0] for p in parts])
    v = np.concatenate([p[2][1] for p in parts])
    zero = stamp == 0
    stamp = np.where(zero, log_ns, stamp)
    origin = int(stamp[0])
    tau_t = tau = None
    if tau_parts:
        tl = np.concatenate([p[0] for p in tau_parts])
        ts = np.concatenate([p[1] for p in tau_parts])
        tau = np.concatenate([p[2][0] for p in tau_parts])
        tau_t = (np.where(ts == 0, tl, ts) - origin) * 1e-9
    return JointLog(t=(stamp - origin) * 1e-9, stamp_ns=stamp, log_ns=log_ns, q=q,
                    v=v if np.isfinite(v).any() else None, zero_stamps=int(zero.sum()),
                    origin_ns=origin, tau_t=tau_t, tau=tau)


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


def read_csv(path: Path, joints: Sequence[str], args: argparse.Namespace) -> JointLog:
    """Read a CSV log and select ``joints`` by name (see ``ftc observe --help``)."""
    from ftc_control.io_csv import load_csv
    from ftc_control.nodes.joint_state import JointSelector

    n = len(joints)
    pos = (parse_columns(args.position_cols, "--position-cols") if args.position_cols
           else list(range(args.time_col + 1, args.time_col + 1 + n)))
    vel = parse_columns(args.velocity_cols, "--velocity-cols") if args.velocity_cols else None
    names = None
    if args.names:
        names = [s.strip() for s in args.names.split(",")]
    elif args.header_rows == 0 and len(pos) == n:
        names = list(joints)  # the columns are the params file's joints, in its order
    try:
        log = load_csv(path, time_col=args.time_col, position_cols=pos, velocity_cols=vel,
                       names=names, delimiter=args.delimiter, header_rows=args.header_rows,
                       time_scale=args.time_scale)
    except FtcParameterError as exc:
        opt = {"names": "--names", "velocity_cols": "--velocity-cols",
               "position_cols": "--position-cols", "time_scale": "--time-scale",
               "header_rows": "--header-rows"}.get(exc.name, exc.name)
        raise FtcParameterError(opt, str(exc).split(": ", 1)[-1]) from None
    try:
        idx = JointSelector(joints).index(log.names)
    except FtcInputError as exc:
        raise FtcInputError(f"{path}: {exc} (name the CSV's columns with --names)") from None
    q = log.q if idx is None else log.q[:, idx]
    v = None if log.v is None else (log.v if idx is None else log.v[:, idx])
    stamp = np.round(log.t * 1e9).astype(np.int64)
    if stamp[0] < 0:
        raise FtcInputError(f"{path}: time starts at {log.t[0]!r} s; a bag's log time "
                            "cannot be negative (expected times >= 0)")
    return JointLog(t=log.t, stamp_ns=stamp, log_ns=stamp, q=np.ascontiguousarray(q),
                    v=None if v is None else np.ascontiguousarray(v))


# --------------------------------------------------------------------------- output

def write_output(path: Path, joints: Sequence[str], log: JointLog, samples: np.ndarray,
                 p1: np.ndarray, p2: np.ndarray, *, compression: str | None = None,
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

    Returns
    -------
    (copies, estimates) : (int, int)
        Messages written on ``/joint_states`` and on ``/velocity_observer/joint_states``.
    """
    from ftc_control.bags.writer import BagWriter

    n_in = log.t.shape[0]
    has_est = np.full(n_in, -1, dtype=np.int64)
    has_est[samples] = np.arange(samples.size)
    copy_ok = np.isfinite(log.q).all(axis=1)
    vel_ok = (np.isfinite(log.v).all(axis=1) & copy_ok) if log.v is not None \
        else np.zeros(n_in, dtype=bool)
    est_enc = BatchEncoder(joints, True)
    pos_enc = BatchEncoder(joints, False)
    vel_enc = BatchEncoder(joints, True) if log.v is not None else None
    copies = 0
    writer = BagWriter(path, compression=compression)
    try:
        with writer as bag:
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


# --------------------------------------------------------------------------- command

def register(sub: Any) -> None:
    """Add ``observe`` to the ``ftc`` sub-commands."""
    p = sub.add_parser(
        "observe", help="run the velocity observer over a recorded bag or CSV log",
        description="Run the velocity observer of a params file over a recorded bag (rosbag2,\n"
                    "MCAP or sqlite3) or a CSV log, faster than real time. Writes a new bag with\n"
                    "/velocity_observer/joint_states (estimated position and velocity of the\n"
                    "params file's joints) and, to plot both together, /joint_states (the\n"
                    "input's positions of those joints, with its measured velocity when it has\n"
                    "one). Stamps and log times are the input's; a zero header.stamp is\n"
                    "replaced by the log time. Time-base events (skipped repeated samples,\n"
                    "resets on a backwards jump or a gap > max_gap) are summarized at the end.",
        epilog="examples:\n"
               "  ftc observe recorded_bag/ out_bag --params config/ur10e_observer.yaml\n"
               "  ftc observe log.csv out_bag --params config/ur10e_observer.yaml \\\n"
               "      --time-col 0 --position-cols 1-6 --velocity-cols 7-12\n"
               "CSV columns are 0-based; ranges are inclusive ('1-6' = 1,2,3,4,5,6).",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("input", metavar="INPUT", help="bag directory, .mcap or .db3 file, or CSV log")
    p.add_argument("output", metavar="OUTPUT_BAG", help="bag directory to create (must not exist)")
    p.add_argument("--params", required=True, metavar="FILE",
                   help="ROS 2 params file with a velocity_observer section "
                        "(e.g. config/ur10e_observer.yaml)")
    p.add_argument("--topic", default="/joint_states",
                   help="JointState topic of the input bag (default: /joint_states)")
    p.add_argument("--format", choices=("auto", "bag", "csv"), default="auto",
                   help="input kind (default auto: a directory, .mcap or .db3 is a bag, "
                        "anything else CSV)")
    p.add_argument("--compression", choices=("none", "zstd"), default="none",
                   help="MCAP chunk compression of the output (default none)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    g = p.add_argument_group("CSV input")
    g.add_argument("--time-col", type=int, default=0, metavar="C",
                   help="time column (default 0)")
    g.add_argument("--position-cols", metavar="COLS",
                   help="position columns, e.g. 1-6 or 1,2,5 (default: the n columns after "
                        "the time column, n = number of joints in the params file)")
    g.add_argument("--velocity-cols", metavar="COLS",
                   help="measured velocity columns, one per position column (optional)")
    g.add_argument("--names", metavar="A,B,...",
                   help="joint names of the position columns (default: the params file's "
                        "joints when the counts match and there is no header row, else the "
                        "header cells)")
    g.add_argument("--delimiter", default=",", help="cell separator (default ',')")
    g.add_argument("--header-rows", type=int, default=0, metavar="K",
                   help="lines at the top to skip; the last one names the columns (default 0)")
    g.add_argument("--time-scale", type=float, default=1.0, metavar="F",
                   help="factor from the time column to seconds, e.g. 1e-9 (default 1)")
    p.set_defaults(func=run)


def _stage(progress: Callable[[float], None], lo: float, hi: float) -> Callable[[float], None]:
    return lambda f: progress(lo + (hi - lo) * min(max(f, 0.0), 1.0))


def run(args: argparse.Namespace) -> int:
    """Run ``ftc observe``."""
    from ftc_control.cli.progress import Progress
    from ftc_control.core import timebase as T
    from ftc_control.observe_offline import load_observer_settings, observe, plan_summary

    src = Path(args.input)
    out = Path(args.output)
    settings = load_observer_settings(args.params)
    if out.exists():
        raise FtcBagError(f"output bag '{out}' exists already: choose another OUTPUT_BAG "
                          "(nothing was overwritten)")
    if not src.exists():
        raise FtcInputError(f"input '{src}': no such file or directory")
    joints = settings.joints
    progress = Progress(f"ftc observe {src.name}", enabled=not args.quiet)
    t0 = time.perf_counter()
    is_bag = _is_bag(src, args.format)
    if is_bag:
        log = read_bag(src, args.topic, joints, torque=settings.model_based,
                       progress=_stage(progress, 0.0, 0.4))
    else:
        log = read_csv(src, joints, args)
    warn = []
    if log.zero_stamps:
        warn.append(f"{log.zero_stamps} of {log.t.size} samples have a zero header.stamp: "
                    "their log time was used")
    if settings.model_based and log.tau is None:
        warn.append(f"no {TORQUE_TOPIC} in the input: F̂ = 0 in the {settings.observer_type} "
                    "observer (its model term needs the torque command)")
    est = observe(settings, log.t, log.q, tau_t=log.tau_t, tau=log.tau,
                  progress=_stage(progress, 0.4, 0.5))
    copies, written = write_output(out, joints, log, est.samples, est.p1, est.p2,
                                   compression=None if args.compression == "none" else "zstd",
                                   progress=_stage(progress, 0.5, 1.0))
    elapsed = time.perf_counter() - t0
    origin = log.origin_ns * 1e-9 if is_bag else 0.0
    events = plan_summary(est.plan)
    for line in warn + events:
        print(f"ftc observe: warning: {line}", file=sys.stderr)
    plan = est.plan
    resets = int(np.sum((plan.action == T.RESET) & (plan.reason != T.R_FIRST)))
    skipped = int(np.sum(plan.action == T.SKIP))
    n_in = int(log.t.size)
    span = float(np.nanmax(log.t) - np.nanmin(log.t)) if n_in > 1 else 0.0
    rate = n_in / elapsed if elapsed > 0 else float("inf")
    times = f", {span / elapsed:.0f}x real time" if span > 0 and elapsed > 0 else ""
    print(f"{src} -> {out} ({settings.observer_type}, {len(joints)} joints"
          f"{', t from ' + format(origin, '.9f') + ' s' if is_bag else ''})")
    print(f"  samples in {n_in}, estimates out {written}, copies out {copies}, "
          f"skipped {skipped}, resets {resets}")
    print(f"  {elapsed:.2f} s: {rate:,.0f} samples/s{times}")
    return 0
