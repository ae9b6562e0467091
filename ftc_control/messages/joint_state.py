"""Fast CDR codec for the hot topics: ``sensor_msgs/msg/JointState`` <-> numpy.

rclpy turns every received message into a Python object field by field; for a
JointState of a few joints that conversion costs more than the transport
itself. The lockstep loop therefore takes and publishes its hot topics
*serialized* (``raw=True``) and maps the bytes straight to numpy arrays here.

Wire format
-----------
Plain little-endian CDR (XCDR1) as Fast DDS writes it for ROS 2: a 4-byte
encapsulation header ``00 01 00 00`` followed by the fields in declaration
order. Each primitive is aligned to its own size (strings' and sequences'
``uint32`` lengths to 4, ``float64`` to 8), with alignment counted from the
first byte *after* the encapsulation header. Strings carry their length
including the terminating NUL. ``sensor_msgs/msg/JointState`` is::

    std_msgs/Header header        # int32 sec, uint32 nanosec, string frame_id
    string[]  name
    float64[] position
    float64[] velocity
    float64[] effort

Decoding never trusts a length: every count is checked against the bytes that
remain before anything is read or allocated, and malformed input raises
:class:`~ftc_control.errors.FtcInputError`. Trailing bytes after the last field
are ignored (rmw serializers may over-allocate the buffer).

Joints are matched by name, never by array index: use :class:`JointSelector` to
bring an incoming message into the order a node wants.
"""
from __future__ import annotations

import struct
from typing import NamedTuple, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ftc_control.errors import FtcInputError

__all__ = [
    "ENCAPSULATION_LE",
    "BatchEncoder",
    "JointStateArrays",
    "JointStateEncoder",
    "JointSelector",
    "encode_joint_state",
    "decode_joint_state",
    "encode_clock",
    "encode_clocks",
    "encode_float64_multi_array",
    "decode_float64_multi_array",
    "ns_to_stamp",
    "stamp_to_ns",
]

#: Encapsulation header of little-endian plain CDR (representation id CDR_LE, options 0).
ENCAPSULATION_LE = b"\x00\x01\x00\x00"

_NS_PER_S = 1_000_000_000
_INT32_MIN = -(2**31)
_INT32_MAX = 2**31 - 1

_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")
_HEAD = struct.Struct("<4siII")  # encapsulation, sec, nanosec, frame_id length
_EMPTY_F64 = np.zeros(0, dtype=np.float64)
_EMPTY_F64.setflags(write=False)

# Byte positions below are absolute (they include the 4-byte encapsulation
# header); CDR alignment is relative to the end of that header, hence the
# ``- 4`` / ``+ 4`` in the padding helpers.


def _pad(abs_pos: int, align: int) -> int:
    """Padding bytes needed at absolute position ``abs_pos`` for ``align``."""
    return (-(abs_pos - 4)) % align


# --------------------------------------------------------------------------- stamps


def ns_to_stamp(stamp_ns: int) -> tuple[int, int]:
    """Split integer nanoseconds into a ``builtin_interfaces/Time`` pair.

    Parameters
    ----------
    stamp_ns : int
        Time in nanoseconds; may be negative.

    Returns
    -------
    sec, nanosec : int
        ``sec = floor(stamp_ns / 1e9)`` and ``nanosec`` in ``[0, 1e9)``, so
        that ``stamp_ns == sec * 10**9 + nanosec`` (the ROS convention:
        ``nanosec`` is never negative).

    Raises
    ------
    FtcInputError
        If ``sec`` does not fit in an int32 or ``stamp_ns`` is not an integer.
    """
    if isinstance(stamp_ns, bool) or not isinstance(stamp_ns, (int, np.integer)):
        raise FtcInputError(f"stamp: expected integer nanoseconds, got {stamp_ns!r}")
    sec, nanosec = divmod(int(stamp_ns), _NS_PER_S)
    if not _INT32_MIN <= sec <= _INT32_MAX:
        raise FtcInputError(
            f"stamp: {stamp_ns} ns is outside the range of builtin_interfaces/Time "
            f"(int32 seconds, [{_INT32_MIN}, {_INT32_MAX}] s)")
    return sec, nanosec


def stamp_to_ns(sec: int, nanosec: int) -> int:
    """Join a ``builtin_interfaces/Time`` pair into integer nanoseconds.

    Parameters
    ----------
    sec : int
        Seconds (int32, may be negative).
    nanosec : int
        Nanoseconds (uint32; values of 1e9 and above are added as they are).

    Returns
    -------
    int
        ``sec * 10**9 + nanosec``.
    """
    return int(sec) * _NS_PER_S + int(nanosec)


# --------------------------------------------------------------------------- encoding


def _cdr_string(text: str, abs_pos: int) -> bytes:
    """Encode ``text`` as a CDR string at ``abs_pos`` (leading pad, length, bytes, NUL)."""
    raw = text.encode("utf-8")
    if b"\x00" in raw:
        raise FtcInputError(f"string {text!r} contains a NUL character, which CDR cannot carry")
    return b"\x00" * _pad(abs_pos, 4) + _U32.pack(len(raw) + 1) + raw + b"\x00"


def _as_f64(values: ArrayLike, n: int, field: str) -> NDArray[np.float64]:
    arr = np.ascontiguousarray(values, dtype=np.float64)
    if arr.ndim != 1:
        raise FtcInputError(f"JointState.{field}: expected a 1-D array, got shape {arr.shape}")
    if arr.shape[0] not in (0, n):
        raise FtcInputError(
            f"JointState.{field}: expected {n} values (one per name) or none, got {arr.shape[0]}")
    return arr


class JointStateEncoder:
    """Encoder for JointState messages with fixed joint names and frame id.

    The header's frame id and the name block are encoded once; each
    :meth:`encode` only packs the stamp and the three arrays.

    Parameters
    ----------
    names : sequence of str
        Joint names, in the order of the arrays passed to :meth:`encode`.
    frame_id : str
        ``header.frame_id`` (may be empty).
    """

    __slots__ = ("names", "frame_id", "_n", "_middle", "_tails", "_frame_len")

    def __init__(self, names: Sequence[str], frame_id: str = "") -> None:
        if isinstance(names, str):
            raise FtcInputError(f"names: expected a sequence of strings, got the string {names!r}")
        self.names: tuple[str, ...] = tuple(str(n) for n in names)
        self.frame_id = str(frame_id)
        self._n = len(self.names)
        # Everything from frame_id's length field to the end of the name block.
        frame = _cdr_string(self.frame_id, 12)  # starts right after sec/nanosec: aligned
        pos = 12 + len(frame)
        parts = [frame, b"\x00" * _pad(pos, 4)]
        pos += _pad(pos, 4)
        parts.append(_U32.pack(self._n))
        pos += 4
        for name in self.names:
            chunk = _cdr_string(name, pos)
            parts.append(chunk)
            pos += len(chunk)
        self._middle = b"".join(parts)[4:]  # frame_id length goes into the _HEAD struct
        # Precomputed "[pad4] count [pad8]" prefixes for each array, for the
        # 8 combinations of (position, velocity, effort) being empty or full.
        self._tails: dict[tuple[bool, bool, bool], tuple[bytes, bytes, bytes]] = {}
        for mask in range(8):
            full = (bool(mask & 1), bool(mask & 2), bool(mask & 4))
            p = pos
            prefixes = []
            for is_full in full:
                count = self._n if is_full else 0
                pre = b"\x00" * _pad(p, 4)
                p += len(pre)
                pre += _U32.pack(count)
                p += 4
                if count:
                    pad8 = _pad(p, 8)
                    pre += b"\x00" * pad8
                    p += pad8 + 8 * count
                prefixes.append(pre)
            self._tails[full] = (prefixes[0], prefixes[1], prefixes[2])
        self._frame_len = len(self.frame_id.encode("utf-8")) + 1

    def encode(self, stamp_ns: int, position: ArrayLike = _EMPTY_F64,
               velocity: ArrayLike = _EMPTY_F64, effort: ArrayLike = _EMPTY_F64) -> bytes:
        """Serialize one message.

        Parameters
        ----------
        stamp_ns : int
            ``header.stamp`` in nanoseconds.
        position, velocity, effort : array_like of float, shape (n,) or (0,)
            Joint positions [rad], velocities [rad/s] and efforts [N·m], in the
            order of ``names``; an empty array leaves the field empty.

        Returns
        -------
        bytes
            The CDR message, encapsulation header included.

        Raises
        ------
        FtcInputError
            If an array has the wrong length or the stamp is out of range.
        """
        n = self._n
        pos = _as_f64(position, n, "position")
        vel = _as_f64(velocity, n, "velocity")
        eff = _as_f64(effort, n, "effort")
        sec, nanosec = ns_to_stamp(stamp_ns)
        tp, tv, te = self._tails[(pos.shape[0] != 0, vel.shape[0] != 0, eff.shape[0] != 0)]
        return b"".join((
            _HEAD.pack(ENCAPSULATION_LE, sec, nanosec, self._frame_len), self._middle,
            tp, pos.tobytes(), tv, vel.tobytes(), te, eff.tobytes(),
        ))


def encode_joint_state(stamp_ns: int, frame_id: str, names: Sequence[str],
                       position: ArrayLike, velocity: ArrayLike, effort: ArrayLike) -> bytes:
    """Serialize a ``sensor_msgs/msg/JointState`` (one-off; see :class:`JointStateEncoder`).

    Parameters
    ----------
    stamp_ns : int
        ``header.stamp`` in nanoseconds.
    frame_id : str
        ``header.frame_id``.
    names : sequence of str, length n
        Joint names.
    position, velocity, effort : array_like of float, shape (n,) or (0,)
        Positions [rad], velocities [rad/s], efforts [N·m].

    Returns
    -------
    bytes
        The CDR message.
    """
    return JointStateEncoder(names, frame_id).encode(stamp_ns, position, velocity, effort)


def encode_clock(stamp_ns: int) -> bytes:
    """Serialize a ``rosgraph_msgs/msg/Clock`` for ``stamp_ns`` nanoseconds."""
    sec, nanosec = ns_to_stamp(stamp_ns)
    return ENCAPSULATION_LE + _STAMP.pack(sec, nanosec)


# encapsulation, layout.dim count (0), layout.data_offset (0), data count
_F64MA_HEAD = struct.Struct("<4sIII")


def encode_float64_multi_array(values: ArrayLike) -> bytes:
    """Serialize a ``std_msgs/msg/Float64MultiArray`` with an empty layout.

    Parameters
    ----------
    values : array_like of float, shape (m,)
        The ``data`` field (e.g. joint torques [N·m] for a ros2_control
        forward command controller).

    Returns
    -------
    bytes
        The CDR message (``layout.dim`` empty, ``layout.data_offset`` 0).
    """
    arr = np.ascontiguousarray(values, dtype=np.float64)
    if arr.ndim != 1:
        raise FtcInputError(f"Float64MultiArray.data: expected a 1-D array, got shape {arr.shape}")
    head = _F64MA_HEAD.pack(ENCAPSULATION_LE, 0, 0, arr.shape[0])
    if arr.shape[0] == 0:
        return head
    # the data count ends at absolute 16 (relative 12): 4 bytes of padding to 8
    return head + b"\x00\x00\x00\x00" + arr.tobytes()


def decode_float64_multi_array(data: bytes | bytearray | memoryview) -> NDArray[np.float64]:
    """The ``data`` field of a serialized ``std_msgs/msg/Float64MultiArray``.

    The layout (``dim`` labels, sizes, strides and ``data_offset``) is read past, as
    ros2_control's forward command controllers ignore it too.

    Parameters
    ----------
    data : bytes
        The CDR message, encapsulation header first (little or big endian is refused
        unless little: every DDS vendor here writes little endian).

    Returns
    -------
    ndarray of float64, shape (m,)
        A read-only view of the message's values.

    Raises
    ------
    FtcInputError
        For a truncated or malformed message, naming the field.
    """
    buf = bytes(data)
    end = len(buf)
    if end < 8 or buf[:2] != ENCAPSULATION_LE[:2]:
        raise FtcInputError(f"Float64MultiArray CDR: expected a little-endian CDR message of "
                            f"at least 8 bytes, got {end} bytes starting {buf[:4].hex()}")
    pos = 4
    (ndim,) = _U32.unpack_from(buf, pos)
    pos += 4
    if ndim > (end - pos) // 12:
        raise FtcInputError(f"Float64MultiArray CDR: layout.dim claims {ndim} entries, "
                            f"only {end - pos} bytes remain")
    for i in range(ndim):
        try:
            _, pos = _read_string(buf, pos, end, f"layout.dim[{i}].label")
        except FtcInputError as exc:
            raise FtcInputError(str(exc).replace("JointState CDR", "Float64MultiArray CDR")) \
                from None
        pos += _pad(pos, 4)
        if pos + 8 > end:
            raise FtcInputError(f"Float64MultiArray CDR: truncated in layout.dim[{i}]")
        pos += 8                                   # size, stride (uint32 each)
    pos += _pad(pos, 4)
    if pos + 4 > end:
        raise FtcInputError("Float64MultiArray CDR: truncated before layout.data_offset")
    pos += 4                                       # data_offset
    try:
        values, _ = _read_f64_seq(buf, pos, end, "data")
    except FtcInputError as exc:
        raise FtcInputError(str(exc).replace("JointState CDR", "Float64MultiArray CDR")) \
            from None
    return values


# --------------------------------------------------------------------------- batches

#: The float64 fields of a JointState, in wire order.
FIELDS = ("position", "velocity", "effort")


def view_offset(arr: np.ndarray, buf: bytes) -> int:
    """Byte offset of a ``numpy.frombuffer`` view ``arr`` inside ``buf``."""
    return int(arr.__array_interface__["data"][0]
               - np.frombuffer(buf, np.uint8).__array_interface__["data"][0])


def _stamp_bytes(stamp_ns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    sec, nsec = np.divmod(np.asarray(stamp_ns, dtype=np.int64), _NS_PER_S)
    if sec.size and (sec.min() < _INT32_MIN or sec.max() > _INT32_MAX):
        raise FtcInputError("stamp: outside the int32 seconds of builtin_interfaces/Time")
    k = sec.shape[0]
    return (sec.astype("<i4").view(np.uint8).reshape(k, 4),
            nsec.astype("<u4").view(np.uint8).reshape(k, 4))


class BatchEncoder:
    """Serialize many JointStates of fixed names and field sizes at once, from one template.

    The messages differ only in their stamps and float64 values, so they are rows of one
    byte matrix: the template repeated, the stamps and values written in by column (the
    bytes :class:`JointStateEncoder` gives, message by message, at a fraction of the cost).

    Parameters
    ----------
    names : sequence of str, length n
    fields : tuple of {'position', 'velocity', 'effort'}
        The fields that hold n values; the others are left empty.
    frame_id : str
    """

    def __init__(self, names: Sequence[str], fields: Sequence[str] = ("position",),
                 frame_id: str = "") -> None:
        unknown = [f for f in fields if f not in FIELDS]
        if unknown:
            raise FtcInputError(f"BatchEncoder: unknown fields {unknown}; expected some of "
                                f"{FIELDS}")
        n = len(names)
        values = {f: np.zeros(n) if f in fields else _EMPTY_F64 for f in FIELDS}
        tmpl = JointStateEncoder(names, frame_id).encode(0, **values)
        msg = decode_joint_state(tmpl)
        self.n = n
        self.fields = tuple(f for f in FIELDS if f in fields)
        self.size = len(tmpl)
        self.template = np.frombuffer(tmpl, np.uint8)
        self.offsets = {f: view_offset(getattr(msg, f), tmpl) for f in self.fields}

    def encode_rows(self, stamp_ns: np.ndarray, **values: np.ndarray) -> np.ndarray:
        """The messages as rows of a byte matrix, shape (K, ``self.size``).

        Parameters
        ----------
        stamp_ns : numpy.ndarray of int64, shape (K,)
        **values : numpy.ndarray, shape (K, n)
            One array per field of ``self.fields`` (rad, rad/s, N·m).

        Raises
        ------
        FtcInputError
            A stamp outside builtin_interfaces/Time's int32 seconds, a field missing or
            of another shape.
        """
        k = np.asarray(stamp_ns).shape[0]
        if set(values) != set(self.fields):
            raise FtcInputError(f"BatchEncoder: expected the fields {self.fields}, got "
                                f"{tuple(values)}")
        block = np.tile(self.template, (k, 1))
        block[:, 4:8], block[:, 8:12] = _stamp_bytes(stamp_ns)
        n8 = 8 * self.n
        for f in self.fields:
            arr = np.ascontiguousarray(values[f], dtype="<f8")
            if arr.shape != (k, self.n):
                raise FtcInputError(f"JointState.{f}: expected shape {(k, self.n)}, got "
                                    f"{arr.shape}")
            off = self.offsets[f]
            block[:, off:off + n8] = arr.view(np.uint8).reshape(k, n8)
        return block

    def encode(self, stamp_ns: np.ndarray, **values: np.ndarray) -> bytes:
        """:meth:`encode_rows`, back to back: ``self.size`` bytes per message."""
        return self.encode_rows(stamp_ns, **values).tobytes()


def encode_clocks(stamp_ns: np.ndarray) -> np.ndarray:
    """``rosgraph_msgs/msg/Clock`` messages as rows of a byte matrix, shape (K, 12)."""
    k = np.asarray(stamp_ns).shape[0]
    block = np.empty((k, 12), dtype=np.uint8)
    block[:, 0:4] = np.frombuffer(ENCAPSULATION_LE, np.uint8)
    block[:, 4:8], block[:, 8:12] = _stamp_bytes(stamp_ns)
    return block


# --------------------------------------------------------------------------- decoding


class JointStateArrays(NamedTuple):
    """A decoded JointState.

    Attributes
    ----------
    stamp_ns : int
        ``header.stamp`` in nanoseconds.
    frame_id : str
        ``header.frame_id``.
    names : tuple of str, length n
        Joint names as they came.
    position, velocity, effort : ndarray of float64, shape (n,) or (0,)
        Read-only arrays in the order of ``names`` [rad, rad/s, N·m]; empty
        when the field was empty.
    """

    stamp_ns: int
    frame_id: str
    names: tuple[str, ...]
    position: NDArray[np.float64]
    velocity: NDArray[np.float64]
    effort: NDArray[np.float64]


# Name blocks repeat message after message: cache their decoded form, keyed by
# the raw bytes (count + strings). Bounded so that a hostile stream cannot grow it.
_NAME_CACHE: dict[bytes, tuple[str, ...]] = {}
_FRAME_CACHE: dict[bytes, str] = {}
_CACHE_LIMIT = 64


def _bad(what: str) -> FtcInputError:
    return FtcInputError(f"JointState CDR: {what}")


def _read_string(buf: bytes, pos: int, end: int, what: str) -> tuple[bytes, int]:
    """Raw bytes (without NUL) of the CDR string at ``pos`` (already 4-aligned)."""
    if pos + 4 > end:
        raise _bad(f"truncated: {what} length needs 4 bytes at offset {pos}, "
                   f"message has {end}")
    (length,) = _U32.unpack_from(buf, pos)
    pos += 4
    if length == 0:
        raise _bad(f"{what} has length 0 at offset {pos - 4} (a CDR string holds at least its NUL)")
    if length > end - pos:
        raise _bad(f"truncated: {what} claims {length} bytes at offset {pos}, "
                   f"only {end - pos} remain")
    stop = pos + length - 1
    if buf[stop] != 0:
        raise _bad(f"{what} at offset {pos} is not NUL-terminated")
    return buf[pos:stop], stop + 1


def _decode_text(raw: bytes, what: str) -> str:
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise _bad(f"{what} is not valid UTF-8 ({exc.reason} at byte {exc.start})") from None


def _read_f64_seq(buf: bytes, pos: int, end: int, what: str) -> tuple[NDArray[np.float64], int]:
    pos += _pad(pos, 4)
    if pos + 4 > end:
        raise _bad(f"truncated: {what} count needs 4 bytes at offset {pos}, message has {end}")
    (count,) = _U32.unpack_from(buf, pos)
    pos += 4
    if count == 0:
        return _EMPTY_F64, pos
    pos += _pad(pos, 8)
    nbytes = 8 * count
    if nbytes > end - pos:
        raise _bad(f"truncated: {what} claims {count} float64 at offset {pos}, "
                   f"only {max(end - pos, 0)} bytes remain")
    return np.frombuffer(buf, dtype="<f8", count=count, offset=pos), pos + nbytes


def peek_stamp(data: bytes | bytearray | memoryview) -> int | None:
    """``header.stamp`` (ns) of a serialized message that starts with a std_msgs/Header
    (JointState, Clock ...), without decoding the rest; None if too short or not plain
    little-endian CDR."""
    if len(data) < 12 or bytes(data[:2]) != b"\x00\x01":
        return None
    return stamp_to_ns(*_STAMP.unpack_from(data, 4))


def decode_joint_state(data: bytes | bytearray | memoryview) -> JointStateArrays:
    """Decode a serialized ``sensor_msgs/msg/JointState``.

    Parameters
    ----------
    data : bytes-like
        The CDR message, encapsulation header included (what a raw
        subscription delivers).

    Returns
    -------
    JointStateArrays
        Stamp, frame id, names and read-only float64 arrays.

    Raises
    ------
    FtcInputError
        If the message is truncated, has a foreign encapsulation (big endian,
        XCDR2), a string that is not NUL-terminated or not UTF-8, or a count
        larger than the bytes that remain.
    """
    buf = data if type(data) is bytes else bytes(data)
    end = len(buf)
    layouts = _LAYOUTS.get(end)
    if layouts is not None and buf[:2] == b"\x00\x01":
        for layout in layouts:
            fast = layout.read(buf)
            if fast is not None:
                return fast
    if end < 20:  # header(4) sec(4) nanosec(4) frame length(4) NUL ... name count
        raise _bad(f"truncated: {end} bytes, a JointState needs at least 36")
    encaps, sec, nanosec, flen = _HEAD.unpack_from(buf, 0)
    if encaps[:2] != b"\x00\x01":
        raise _bad(f"expected little-endian plain CDR (encapsulation 00 01), "
                   f"got {encaps[:2].hex(' ')}")
    # frame_id
    if flen == 0:
        raise _bad("header.frame_id has length 0 (a CDR string holds at least its NUL)")
    pos = 16
    if flen > end - pos:
        raise _bad(f"truncated: header.frame_id claims {flen} bytes at offset 16, "
                   f"only {end - pos} remain")
    stop = pos + flen - 1
    if buf[stop] != 0:
        raise _bad("header.frame_id is not NUL-terminated")
    raw_frame = buf[pos:stop]
    frame_id = _FRAME_CACHE.get(raw_frame)
    if frame_id is None:
        frame_id = _decode_text(raw_frame, "header.frame_id")
        if len(_FRAME_CACHE) >= _CACHE_LIMIT:
            _FRAME_CACHE.clear()
        _FRAME_CACHE[raw_frame] = frame_id
    pos = stop + 1
    # names
    pos += _pad(pos, 4)
    if pos + 4 > end:
        raise _bad(f"truncated: name count needs 4 bytes at offset {pos}, message has {end}")
    (count,) = _U32.unpack_from(buf, pos)
    block_start = pos
    pos += 4
    if count > (end - pos) // 5:  # each string: 4-byte length + at least its NUL
        raise _bad(f"truncated: name claims {count} strings at offset {block_start}, "
                   f"only {end - pos} bytes remain")
    raw_names = []
    for i in range(count):
        pos += _pad(pos, 4)
        raw, pos = _read_string(buf, pos, end, f"name[{i}]")
        raw_names.append(raw)
    block = buf[block_start:pos]
    names = _NAME_CACHE.get(block)
    if names is None:
        names = tuple(_decode_text(r, f"name[{i}]") for i, r in enumerate(raw_names))
        if len(_NAME_CACHE) >= _CACHE_LIMIT:
            _NAME_CACHE.clear()
        _NAME_CACHE[block] = names
    names_end = pos
    fields = []
    arrays = []
    for what in ("position", "velocity", "effort"):
        count_at = pos + _pad(pos, 4)
        values, pos = _read_f64_seq(buf, pos, end, what)
        fields.append((count_at, values.shape[0], pos - 8 * values.shape[0]))
        arrays.append(values)
    # the next message of this shape and length takes the fast path; one length can have
    # several shapes (2 positions, or 2 efforts): keep a few per length
    if len(_LAYOUTS) >= _CACHE_LIMIT:
        _LAYOUTS.clear()
    shapes = _LAYOUTS.setdefault(end, [])
    if len(shapes) >= 4:
        del shapes[0]
    shapes.append(_Layout(buf[12:names_end], frame_id, names, fields))
    return JointStateArrays(stamp_to_ns(sec, nanosec), frame_id, names, *arrays)


class _Layout:
    """Where the fields of one message shape lie, to decode its successors quickly.

    Publishers send the same frame id and names with arrays of the same lengths message after
    message. A message of the same byte length whose bytes from the frame id up to the end of
    the names are equal, and whose three array counts are equal, has its arrays at the same
    offsets: only the stamp and the numbers need reading. Anything else falls through to the
    full decoder.
    """

    __slots__ = ("head", "head_end", "frame_id", "names", "counts", "offsets")

    def __init__(self, head: bytes, frame_id: str, names: tuple[str, ...],
                 fields: list[tuple[int, int, int]]) -> None:
        self.head = head
        self.head_end = 12 + len(head)
        self.frame_id = frame_id
        self.names = names
        self.counts = tuple((at, _U32.pack(c)) for at, c, _ in fields)
        self.offsets = tuple((c, o) for _, c, o in fields)

    def read(self, buf: bytes) -> JointStateArrays | None:
        if buf[12:self.head_end] != self.head:
            return None
        for at, word in self.counts:
            if buf[at:at + 4] != word:
                return None
        sec, nanosec = _STAMP.unpack_from(buf, 4)
        (p, v, e) = (np.frombuffer(buf, dtype="<f8", count=c, offset=o) if c else _EMPTY_F64
                     for c, o in self.offsets)
        return JointStateArrays(stamp_to_ns(sec, nanosec), self.frame_id, self.names, p, v, e)


_LAYOUTS: dict[int, list[_Layout]] = {}


# --------------------------------------------------------------------------- selection


class JointSelector:
    """Brings JointState arrays into a wanted joint order, matching by name.

    Parameters
    ----------
    wanted : sequence of str, length m
        The joints a node works with, in its own order.

    Notes
    -----
    The index map is computed once per distinct incoming ``names`` tuple and
    cached (publishers send the same names every time). Extra joints in the
    message are ignored; missing or duplicated ones raise.
    """

    __slots__ = ("wanted", "_cache")

    def __init__(self, wanted: Sequence[str]) -> None:
        if isinstance(wanted, str):
            raise FtcInputError(f"joints: expected a sequence of names, got the string {wanted!r}")
        self.wanted: tuple[str, ...] = tuple(wanted)
        dup = sorted({w for w in self.wanted if self.wanted.count(w) > 1})
        if dup:
            raise FtcInputError(f"joints: duplicate joint names {dup} in {list(self.wanted)}")
        if not self.wanted:
            raise FtcInputError("joints: expected at least one joint name, got none")
        self._cache: dict[tuple[str, ...], NDArray[np.intp] | None] = {}

    def index(self, names: tuple[str, ...]) -> NDArray[np.intp] | None:
        """Indices into ``names`` of the wanted joints, or None if already in order.

        Raises
        ------
        FtcInputError
            Naming the missing joints, or the duplicated names in ``names``.
        """
        try:
            return self._cache[names]
        except KeyError:
            pass
        position = {}
        dups = set()
        for i, name in enumerate(names):
            if name in position:
                dups.add(name)
            position[name] = i
        if dups:
            raise FtcInputError(
                f"JointState has duplicate joint names {sorted(dups)} in {list(names)}")
        missing = [w for w in self.wanted if w not in position]
        if missing:
            raise FtcInputError(
                f"JointState lacks joints {missing}: expected {list(self.wanted)}, "
                f"got {list(names)}")
        idx = np.array([position[w] for w in self.wanted], dtype=np.intp)
        result = None if names == self.wanted else idx
        if len(self._cache) >= _CACHE_LIMIT:
            self._cache.clear()
        self._cache[names] = result
        return result

    def select(self, arrays: JointStateArrays, field: str) -> NDArray[np.float64] | None:
        """One field of ``arrays`` in the wanted order.

        Parameters
        ----------
        arrays : JointStateArrays
            A decoded message.
        field : {'position', 'velocity', 'effort'}
            Which array.

        Returns
        -------
        ndarray of float64, shape (m,), or None
            The wanted joints' values, or None if the field is empty.

        Raises
        ------
        FtcInputError
            If joints are missing or duplicated, or the field's length differs
            from the number of names.
        """
        if field not in ("position", "velocity", "effort"):
            raise ValueError(f"field: expected 'position', 'velocity' or 'effort', got {field!r}")
        values = getattr(arrays, field)
        idx = self.index(arrays.names)
        if values.shape[0] == 0:
            return None
        if values.shape[0] != len(arrays.names):
            raise FtcInputError(
                f"JointState.{field} has {values.shape[0]} values for {len(arrays.names)} names")
        if idx is None:
            return values
        return values[idx]
