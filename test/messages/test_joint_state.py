"""The CDR codec against rclpy's own serializer (rmw_fastrtps typesupport)."""
from __future__ import annotations

import random
import re
import struct

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rclpy.time import Time
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from ftc_control.errors import FtcInputError
from ftc_control.messages.joint_state import (
    JointSelector,
    JointStateEncoder,
    decode_joint_state,
    encode_clock,
    encode_float64_multi_array,
    encode_joint_state,
    ns_to_stamp,
    peek_stamp,
    stamp_to_ns,
)

ALPHABET = "abcxyz_019äöü関節ß😀 "


def _rand_text(rng: random.Random, max_len: int) -> str:
    return "".join(rng.choice(ALPHABET) for _ in range(rng.randint(0, max_len)))


def _random_case(rng: random.Random):
    n = rng.randint(0, 9)
    names = [_rand_text(rng, 12) for _ in range(n)]
    fields = []
    for _ in range(3):
        if rng.random() < 0.3:
            fields.append(np.zeros(0))
        else:
            fields.append(np.array([rng.uniform(-1e6, 1e6) for _ in range(n)]))
    stamp = rng.randint(-(2**31), 2**31 - 1) * 10**9 + rng.randint(0, 10**9 - 1)
    frame = "" if rng.random() < 0.3 else _rand_text(rng, 20)
    return stamp, frame, names, fields


def _rclpy_message(stamp: int, frame: str, names, fields) -> JointState:
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 10**9)
    msg.header.frame_id = frame
    msg.name = list(names)
    msg.position = fields[0].tolist()
    msg.velocity = fields[1].tolist()
    msg.effort = fields[2].tolist()
    return msg


def _padding_positions(data: bytes) -> set[int]:
    """Alignment-padding byte positions of a JointState, found by walking ``data``.

    A minimal independent walk over the CDR layout (alignment relative to the
    end of the 4-byte encapsulation header), used only to tell padding bytes,
    which rmw leaves uninitialised, from content bytes.
    """
    pads: set[int] = set()
    pos = 4

    def align(a: int) -> None:
        nonlocal pos
        while (pos - 4) % a:
            pads.add(pos)
            pos += 1

    def string() -> None:
        nonlocal pos
        align(4)
        (length,) = struct.unpack_from("<I", data, pos)
        pos += 4 + length

    pos += 8
    string()
    align(4)
    (count,) = struct.unpack_from("<I", data, pos)
    pos += 4
    for _ in range(count):
        string()
    for _ in range(3):
        align(4)
        (count,) = struct.unpack_from("<I", data, pos)
        pos += 4
        if count:
            align(8)
            pos += 8 * count
    assert pos == len(data)
    return pads


def _assert_same_bytes(mine: bytes, theirs: bytes) -> None:
    """Equal byte for byte, except padding (uninitialised in rmw) and rmw's slack at the end."""
    assert len(theirs) >= len(mine)
    pads = _padding_positions(mine)
    diff = [i for i in range(len(mine)) if mine[i] != theirs[i]]
    assert set(diff) <= pads, f"content bytes differ at {sorted(set(diff) - pads)}"
    assert all(mine[i] == 0 for i in pads)


@pytest.mark.parametrize("seed", range(6))
def test_encode_matches_rclpy_serializer(seed: int) -> None:
    rng = random.Random(seed)
    for _ in range(50):
        stamp, frame, names, fields = _random_case(rng)
        mine = encode_joint_state(stamp, frame, names, *fields)
        theirs = serialize_message(_rclpy_message(stamp, frame, names, fields))
        _assert_same_bytes(mine, theirs)
        back = deserialize_message(mine, JointState)
        assert back == _rclpy_message(stamp, frame, names, fields)


@pytest.mark.parametrize("seed", range(6))
def test_decode_matches_rclpy_serializer(seed: int) -> None:
    rng = random.Random(100 + seed)
    for _ in range(50):
        stamp, frame, names, fields = _random_case(rng)
        data = serialize_message(_rclpy_message(stamp, frame, names, fields))
        got = decode_joint_state(data)
        assert got.stamp_ns == stamp
        assert got.frame_id == frame
        assert got.names == tuple(names)
        for arr, want in zip((got.position, got.velocity, got.effort), fields):
            assert arr.dtype == np.float64
            np.testing.assert_array_equal(arr, want)
        # memoryview and bytearray inputs decode the same
        assert decode_joint_state(memoryview(data)).names == tuple(names)
        assert decode_joint_state(bytearray(data)).stamp_ns == stamp


def test_encoder_reuse_and_wrong_lengths() -> None:
    enc = JointStateEncoder(["joint1", "joint2"], "base")
    a = enc.encode(5, [1.0, 2.0], [], [3.0, 4.0])
    b = enc.encode(6, np.array([1.0, 2.0]), np.zeros(0), np.array([3, 4]))
    assert decode_joint_state(a).effort.tolist() == [3.0, 4.0]
    assert decode_joint_state(b).stamp_ns == 6
    assert a[12:] == b[12:]  # only the stamp differs
    with pytest.raises(FtcInputError, match="velocity: expected 2 values"):
        enc.encode(0, [1.0, 2.0], [1.0, 2.0, 3.0], [])
    with pytest.raises(FtcInputError, match="position: expected a 1-D array"):
        enc.encode(0, [[1.0, 2.0]], [], [])
    with pytest.raises(FtcInputError, match="NUL"):
        JointStateEncoder(["a\x00b"])
    with pytest.raises(FtcInputError, match="outside the range"):
        enc.encode(2**31 * 10**9, [], [], [])


def test_decoded_arrays_are_read_only() -> None:
    got = decode_joint_state(encode_joint_state(0, "", ["a"], [1.0], [], []))
    with pytest.raises(ValueError):
        got.position[0] = 2.0


# --------------------------------------------------------------------------- bad input

_GOOD = encode_joint_state(1, "f", ["joint1", "joint2"], [1.0, 2.0], [3.0, 4.0], [])


def _patched(data: bytes, offset: int, new: bytes) -> bytes:
    return data[:offset] + new + data[offset + len(new):]


BAD = [
    ("empty", b"", "truncated: 0 bytes"),
    ("header only", b"\x00\x01\x00\x00", "truncated: 4 bytes"),
    ("big endian", _patched(_GOOD, 0, b"\x00\x00"), "expected little-endian"),
    ("xcdr2", _patched(_GOOD, 0, b"\x00\x07"), "expected little-endian"),
    ("frame_id length 0", _patched(_GOOD, 12, struct.pack("<I", 0)), "frame_id has length 0"),
    ("frame_id too long", _patched(_GOOD, 12, struct.pack("<I", 10**6)),
     "frame_id claims 1000000 bytes"),
    ("frame_id without NUL", _patched(_GOOD, 17, b"X"), "frame_id is not NUL-terminated"),
    ("frame_id not UTF-8", _patched(_GOOD, 16, b"\xff"), "frame_id is not valid UTF-8"),
    ("name count huge", _patched(_GOOD, 20, struct.pack("<I", 2**32 - 1)),
     "name claims 4294967295 strings"),
    ("name length huge", _patched(_GOOD, 24, struct.pack("<I", 2**31)),
     r"name\[0\] claims 2147483648 bytes"),
    ("name length 0", _patched(_GOOD, 24, struct.pack("<I", 0)), r"name\[0\] has length 0"),
    ("name without NUL", _patched(_GOOD, 34, b"Z"), r"name\[0\] .* not NUL-terminated"),
    ("name not UTF-8", _patched(_GOOD, 28, b"\xc3\x28"), r"name\[0\] is not valid UTF-8"),
    ("position count huge", _patched(_GOOD, 48, struct.pack("<I", 2**29)),
     "position claims 536870912 float64"),
    ("position cut", _GOOD[:60], "position claims 2 float64"),
    ("velocity count missing", _GOOD[:68], "velocity count needs 4 bytes"),
    ("effort count missing", _GOOD[:-4], "effort count needs 4 bytes"),
]


@pytest.mark.parametrize("data, message", [(d, m) for _, d, m in BAD],
                         ids=[name for name, _, _ in BAD])
def test_bad_input_table(data: bytes, message: str) -> None:
    with pytest.raises(FtcInputError, match=message):
        decode_joint_state(data)


def test_bad_table_offsets_hit_what_they_claim() -> None:
    # The table patches fixed offsets of _GOOD; check the layout they assume.
    assert struct.unpack_from("<I", _GOOD, 12)[0] == 2  # "f\0"
    assert _GOOD[16:18] == b"f\x00"
    assert struct.unpack_from("<I", _GOOD, 20)[0] == 2  # two names
    assert struct.unpack_from("<I", _GOOD, 24)[0] == 7 and _GOOD[28:35] == b"joint1\x00"
    assert struct.unpack_from("<I", _GOOD, 48)[0] == 2  # position count
    assert struct.unpack_from("<I", _GOOD, 68)[0] == 2  # velocity count
    assert len(_GOOD) == 96


def test_every_proper_prefix_is_rejected() -> None:
    data = serialize_message(_rclpy_message(
        123, "frame", ["a", "bb", "ccc"], [np.ones(3), np.zeros(0), np.arange(3.0)]))
    full = len(encode_joint_state(123, "frame", ["a", "bb", "ccc"], np.ones(3), [],
                                  np.arange(3.0)))
    decode_joint_state(data[:full])
    for cut in range(full):
        with pytest.raises(FtcInputError):
            decode_joint_state(data[:cut])


def test_fuzz_never_crashes() -> None:
    rng = random.Random(7)
    base = bytearray(_GOOD)
    for i in range(3000):
        if i % 3 == 0:
            data = bytes(rng.getrandbits(8) for _ in range(rng.randint(0, 120)))
        else:
            data = bytearray(base)
            for _ in range(rng.randint(1, 4)):
                data[rng.randrange(len(data))] = rng.getrandbits(8)
            data = bytes(data[:rng.randint(0, len(data))]) if rng.random() < 0.3 else bytes(data)
        try:
            got = decode_joint_state(data)
        except FtcInputError:
            continue
        for arr in (got.position, got.velocity, got.effort):
            assert arr.dtype == np.float64


# --------------------------------------------------------------------------- other messages


@pytest.mark.parametrize("ns", [0, 1, 999_999_999, 10**9, -1, -(10**9), -1_500_000_001,
                                (2**31 - 1) * 10**9 + 999_999_999, -(2**31) * 10**9])
def test_clock_and_stamps(ns: int) -> None:
    msg = deserialize_message(encode_clock(ns), Clock)
    assert stamp_to_ns(msg.clock.sec, msg.clock.nanosec) == ns
    assert 0 <= msg.clock.nanosec < 10**9
    assert ns_to_stamp(ns) == (msg.clock.sec, msg.clock.nanosec)
    if ns >= 0:
        assert Time(nanoseconds=ns).seconds_nanoseconds() == ns_to_stamp(ns)
    ref = Clock()
    ref.clock.sec, ref.clock.nanosec = ns_to_stamp(ns)
    assert serialize_message(ref) == encode_clock(ns)


@pytest.mark.parametrize("bad", [2**31 * 10**9, -(2**31) * 10**9 - 1, 1.5, True, "1"])
def test_stamp_out_of_range(bad) -> None:
    with pytest.raises(FtcInputError, match="stamp"):
        ns_to_stamp(bad)


@pytest.mark.parametrize("values", [[], [1.5], [1.0, -2.0, 3.25, 1e300], list(range(9))])
def test_float64_multi_array(values) -> None:
    mine = encode_float64_multi_array(values)
    msg = deserialize_message(mine, Float64MultiArray)
    assert list(msg.data) == [float(v) for v in values]
    assert list(msg.layout.dim) == [] and msg.layout.data_offset == 0
    ref = Float64MultiArray()
    ref.data = [float(v) for v in values]
    theirs = serialize_message(ref)
    pad = set(range(16, 20)) if values else set()  # alignment of the data to 8
    assert len(theirs) >= len(mine)
    assert all(mine[i] == theirs[i] for i in range(len(mine)) if i not in pad)


# --------------------------------------------------------------------------- selection

ARM = [f"panda_joint{i}" for i in range(1, 8)]
FINGERS = ["panda_finger_joint1", "panda_finger_joint2"]


def _arm_message(order):
    """A message whose values encode the joint: position = joint number, velocity = -number."""
    number = {name: float(i) for i, name in enumerate(ARM + FINGERS, start=1)}
    pos = [number[n] for n in order]
    return decode_joint_state(encode_joint_state(0, "", order, pos, [-p for p in pos], []))


def test_selector_reorders_by_name_and_ignores_extras() -> None:
    rng = random.Random(3)
    incoming = ARM + FINGERS
    rng.shuffle(incoming)
    wanted = list(ARM)
    rng.shuffle(wanted)
    sel = JointSelector(wanted)
    msg = _arm_message(incoming)
    want = [float(ARM.index(w) + 1) for w in wanted]
    assert sel.select(msg, "position").tolist() == want
    assert sel.select(msg, "velocity").tolist() == [-w for w in want]
    assert sel.select(msg, "effort") is None
    # cached map is reused for the same names, and a new order gets its own
    assert sel.select(_arm_message(incoming), "position").tolist() == want
    assert sel.select(_arm_message(list(reversed(incoming))), "position").tolist() == want


def test_selector_same_order_returns_values() -> None:
    sel = JointSelector(ARM)
    assert sel.select(_arm_message(ARM), "position").tolist() == [1.0 * i for i in range(1, 8)]


def test_selector_missing_joint() -> None:
    sel = JointSelector(ARM)
    with pytest.raises(FtcInputError, match=r"lacks joints \['panda_joint4'\]"):
        sel.select(_arm_message([n for n in ARM + FINGERS if n != "panda_joint4"]), "position")


def test_selector_duplicate_in_message() -> None:
    sel = JointSelector(ARM)
    names = ARM + ["panda_joint3"]
    msg = decode_joint_state(encode_joint_state(0, "", names, np.arange(8.0), [], []))
    with pytest.raises(FtcInputError, match=r"duplicate joint names \['panda_joint3'\]"):
        sel.select(msg, "position")


def test_selector_duplicate_wanted_and_wrong_field_length() -> None:
    with pytest.raises(FtcInputError, match="duplicate joint names"):
        JointSelector(["a", "b", "a"])
    with pytest.raises(FtcInputError, match="the string"):
        JointSelector("joint1")
    # a raw message whose position has fewer values than names (rclpy allows it)
    msg = JointState()
    msg.name = ["a", "b"]
    msg.position = [1.0]
    arrays = decode_joint_state(serialize_message(msg))
    with pytest.raises(FtcInputError, match="position has 1 values for 2 names"):
        JointSelector(["b"]).select(arrays, "position")


def test_repeated_shapes_take_the_fast_path_and_decode_the_same(monkeypatch) -> None:
    """Messages of one byte length but other names, counts or frame ids never share a layout.

    The reference is rclpy's deserializer; the layout cache must be hit (counted) and never
    answer for a message of another shape.
    """
    import ftc_control.messages.joint_state as js
    hits = []
    read = js._Layout.read

    def counting(self, buf):
        got = read(self, buf)
        if got is not None:
            hits.append(1)
        return got
    monkeypatch.setattr(js._Layout, "read", counting)
    js._LAYOUTS.clear()
    two, none = np.array([1.5, -2.5]), np.zeros(0)
    shapes = [  # all of one encoded length
        ("", ["ab", "cd"], (two, none, none)),
        ("", ["ab", "cd"], (none, none, two)),      # the same names, effort instead of position
        ("", ["ab", "ce"], (two, none, none)),      # one name byte differs
        ("x", ["a", "cd"], (two, none, none)),      # frame id and first name swap a byte
    ]
    rng = random.Random(7)
    lengths = set()
    for k in range(400):
        frame, names, fields = shapes[rng.randrange(len(shapes))]
        fields = tuple(f * (k + 1) for f in fields)
        data = encode_joint_state(k * 1_000_000 + 3, frame, names, *fields)
        lengths.add(len(data))
        for blob in (data, serialize_message(_rclpy_message(k * 1_000_000 + 3, frame, names,
                                                            fields))):
            got = decode_joint_state(blob)
            want = deserialize_message(blob, JointState)
            assert got.stamp_ns == want.header.stamp.sec * 10**9 + want.header.stamp.nanosec
            assert got.frame_id == want.header.frame_id
            assert got.names == tuple(want.name)
            for arr, ref in zip((got.position, got.velocity, got.effort),
                                (want.position, want.velocity, want.effort)):
                np.testing.assert_array_equal(arr, np.asarray(ref, dtype=float))
                assert not arr.flags.writeable
    assert len(lengths) == 1
    assert len(hits) > 600   # nearly every message after the first of each shape


def test_peek_stamp_reads_only_the_header() -> None:
    data = encode_joint_state(-3 * 10**9 + 17, "frame", ["a"], [1.0], [], [])
    assert peek_stamp(data) == decode_joint_state(data).stamp_ns == -3 * 10**9 + 17
    assert peek_stamp(memoryview(data)) == -3 * 10**9 + 17
    assert peek_stamp(data[:11]) is None
    assert peek_stamp(b"\x00\x00" + data[2:]) is None          # big-endian CDR


# --- batches -------------------------------------------------------------------------------

ARM = [f"panda_joint{i}" for i in range(1, 8)]


def _stamp(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


@pytest.mark.parametrize("fields", [("position",), ("position", "velocity"), ("effort",),
                                    ("position", "velocity", "effort")])
def test_batch_encoder_gives_the_messages_of_the_encoder_and_of_rclpy(fields):
    from ftc_control.messages.joint_state import BatchEncoder

    rng = np.random.default_rng(4)
    stamps = np.array([0, 5, 10**9 + 7, -3, 2**40], dtype=np.int64)
    values = {f: rng.standard_normal((5, 7)) for f in fields}
    enc = BatchEncoder(ARM, fields, frame_id="base")
    rows = enc.encode_rows(stamps, **values)
    assert rows.shape == (5, enc.size)
    one = JointStateEncoder(ARM, "base")
    for k in range(5):
        want = one.encode(int(stamps[k]), **{f: v[k] for f, v in values.items()})
        assert rows[k].tobytes() == want
        m = deserialize_message(rows[k].tobytes(), JointState)
        assert _stamp(m) == stamps[k] and list(m.name) == ARM and m.header.frame_id == "base"
        for f in ("position", "velocity", "effort"):
            np.testing.assert_array_equal(getattr(m, f), values[f][k] if f in fields else [])
    assert enc.encode(stamps, **values) == rows.tobytes()


@pytest.mark.parametrize("bad, message", [
    (dict(fields=("position", "speed")), "unknown fields ['speed']"),
    (dict(values={"velocity": np.zeros((2, 7))}), "expected the fields ('position',)"),
    (dict(values={"position": np.zeros((2, 6))}), "JointState.position: expected shape (2, 7)"),
    (dict(stamps=np.array([2**31 * 10**9, 0])), "outside the int32 seconds"),
])
def test_batch_encoder_refuses_what_it_cannot_write(bad, message):
    from ftc_control.messages.joint_state import BatchEncoder

    with pytest.raises(FtcInputError, match=re.escape(message)):
        enc = BatchEncoder(ARM, bad.get("fields", ("position",)))
        enc.encode_rows(bad.get("stamps", np.zeros(2, dtype=np.int64)),
                        **bad.get("values", {"position": np.zeros((2, 7))}))


def test_clock_batches_equal_rclpy():
    from ftc_control.messages.joint_state import encode_clocks

    stamps = np.array([0, 1, 10**9 - 1, 123 * 10**9 + 456], dtype=np.int64)
    rows = encode_clocks(stamps)
    for k, s in enumerate(stamps):
        assert rows[k].tobytes() == encode_clock(int(s))
        m = deserialize_message(rows[k].tobytes(), Clock)
        assert m.clock.sec * 10**9 + m.clock.nanosec == s


def test_float64_multi_array_against_rclpy() -> None:
    """decode_float64_multi_array reads what rclpy's serializer writes, layout dims included
    (labels of several lengths shift the alignment of data), and refuses what is no message."""
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension

    from ftc_control.errors import FtcInputError
    from ftc_control.messages.joint_state import (decode_float64_multi_array,
                                                  encode_float64_multi_array)

    for labels in ([], ["j"], ["joints", "x"], ["abc", "defgh", ""]):
        for data in ([], [1.5], [0.25, -3.0, 7.0e10]):
            msg = Float64MultiArray()
            msg.layout.dim = [MultiArrayDimension(label=lab, size=len(data), stride=1)
                              for lab in labels]
            msg.layout.data_offset = 3
            msg.data = data
            got = decode_float64_multi_array(serialize_message(msg))
            assert got.tolist() == data, (labels, data)
    assert decode_float64_multi_array(encode_float64_multi_array([2.0, -1.0])).tolist() == \
        [2.0, -1.0]
    bad = [(b"", "at least 8 bytes"),
           (b"\x00\x00\x00\x00" + b"\x00" * 12, "little-endian"),      # big-endian header
           (serialize_message(Float64MultiArray(data=[1.0, 2.0]))[:-12], "truncated")]
    for raw, text in bad:
        with pytest.raises(FtcInputError, match=text):
            decode_float64_multi_array(raw)
