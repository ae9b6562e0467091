"""Write rosbag2 bags with MCAP storage (metadata version 9).

A bag is a directory ``NAME/`` holding ``NAME_0.mcap`` (``NAME_1.mcap`` ... when
split) and, once the bag is closed, ``metadata.yaml``. Each MCAP file has the
``ros2`` profile, one ``ros2msg`` schema per message type (with all its
dependencies) and one ``cdr`` channel per topic whose metadata holds the
offered QoS profiles and the type hash, as rosbag2's MCAP storage plugin writes
them.

The MCAP encoder here is written for the hot path: a message is one
``struct.pack`` and a ``bytearray`` append. Schema and channel records go to
the data section as soon as a topic is added; messages are collected in a chunk
that is written (and flushed to the operating system) when it reaches
``chunk_size`` bytes or spans ``chunk_duration_s`` of log time, or on
:meth:`BagWriter.flush`. A process killed while writing therefore loses only the
open chunk; everything before it can be read (see :mod:`ftc_control.bags.reader`
and ``docs/bags.md``).
"""
from __future__ import annotations

import os
import struct
import zlib
from pathlib import Path
from types import TracebackType
from typing import Any, Mapping

import yaml

from ftc_control import __version__
from ftc_control.bags import msgdefs
from ftc_control.bags.qos import default_profile, dump_profiles, normalize_profiles
from ftc_control.errors import FtcBagError, FtcParameterError

MAGIC = b"\x89MCAP0\r\n"
#: Library string written into each MCAP header.
LIBRARY = f"ftc_control {__version__} bag writer"
#: Default chunk size in bytes (that of rosbag2's MCAP plugin).
DEFAULT_CHUNK_SIZE = 768 * 1024
_MAX_TIME = 2**63 - 1

# opcodes
_HEADER, _FOOTER, _SCHEMA, _CHANNEL, _MESSAGE, _CHUNK, _MESSAGE_INDEX, _CHUNK_INDEX = range(1, 9)
_STATISTICS, _METADATA, _METADATA_INDEX, _SUMMARY_OFFSET, _DATA_END = 0x0B, 0x0C, 0x0D, 0x0E, 0x0F

_MSG_HEAD = struct.Struct("<BQHIQQ")  # opcode, length, channel, sequence, log, publish
_INDEX_ENTRY = struct.Struct("<QQ")
_REC_HEAD = struct.Struct("<BQ")


def _s(text: str) -> bytes:
    raw = text.encode("utf-8")
    return struct.pack("<I", len(raw)) + raw


def _map(items: Mapping[str, str]) -> bytes:
    body = b"".join(_s(k) + _s(v) for k, v in items.items())
    return struct.pack("<I", len(body)) + body


def _record(opcode: int, body: bytes) -> bytes:
    return _REC_HEAD.pack(opcode, len(body)) + body


class _Topic:
    __slots__ = ("name", "msgtype", "channel_id", "schema_id", "qos", "type_hash", "count",
                 "file_count", "channel_record")

    def __init__(self, name: str, msgtype: str, channel_id: int, schema_id: int,
                 qos: list[dict[str, Any]], type_hash: str) -> None:
        self.name = name
        self.msgtype = msgtype
        self.channel_id = channel_id
        self.schema_id = schema_id
        self.qos = qos
        self.type_hash = type_hash
        self.count = 0
        self.file_count = 0
        self.channel_record = _record(_CHANNEL, struct.pack("<HH", channel_id, schema_id)
                                      + _s(name) + _s("cdr")
                                      + _map({"offered_qos_profiles": dump_profiles(qos),
                                              "topic_type_hash": type_hash}))


class _FileStats:
    __slots__ = ("path", "start", "end", "count")

    def __init__(self, path: Path) -> None:
        self.path = path
        self.start = _MAX_TIME
        self.end = 0
        self.count = 0


class BagWriter:
    """Write a rosbag2 bag directory with MCAP storage.

    Parameters
    ----------
    path : str or Path
        Bag directory to create. It must not exist (nothing is overwritten);
        missing parents are created.
    compression : {None, 'none', 'zstd'}
        Chunk compression (rosbag2's ``zstd`` storage presets). The
        ``compression_*`` fields of metadata.yaml stay empty, as rosbag2 writes
        them for MCAP chunk compression.
    chunk_size : int
        A chunk is written once it holds this many bytes (uncompressed).
    split_size : int, optional
        Start a new file once the current one reaches this many bytes.
    split_duration_s : float, optional
        Start a new file once the current one spans this much log time.
    chunk_duration_s : float, optional
        Write a chunk once it spans this much log time (bounds what a crash
        can lose at low message rates); ``None``: only by size.
    fsync : bool
        ``os.fsync`` after every chunk (survives power loss, costs throughput);
        the file is always fsynced on close.

    Raises
    ------
    FtcBagError
        If ``path`` exists or cannot be created.
    FtcParameterError
        If an option is out of range.

    Notes
    -----
    Not thread-safe: call from one thread (or hold a lock). Use as a context
    manager, or call :meth:`close`; the bag is finalized (summary, index,
    metadata.yaml) on close, also when the ``with`` block raises.
    """

    def __init__(self, path: str | Path, *, compression: str | None = None,
                 chunk_size: int = DEFAULT_CHUNK_SIZE, split_size: int | None = None,
                 split_duration_s: float | None = None,
                 chunk_duration_s: float | None = 1.0, fsync: bool = False) -> None:
        if compression not in (None, "none", "zstd"):
            raise FtcParameterError("compression", f"expected None, 'none' or 'zstd', got "
                                                   f"{compression!r}")
        if not isinstance(chunk_size, int) or isinstance(chunk_size, bool) or chunk_size < 1:
            raise FtcParameterError("chunk_size", f"expected a positive int, got {chunk_size!r}")
        if split_size is not None and (not isinstance(split_size, int) or split_size < 1):
            raise FtcParameterError("split_size", f"expected a positive int or None, "
                                                  f"got {split_size!r}")
        for name, value in (("split_duration_s", split_duration_s),
                            ("chunk_duration_s", chunk_duration_s)):
            if value is not None and not (isinstance(value, (int, float)) and value > 0):
                raise FtcParameterError(name, f"expected a positive number or None, "
                                              f"got {value!r}")
        self.path = Path(path)
        self.compression = "zstd" if compression == "zstd" else ""
        self.chunk_size = chunk_size
        self.split_size = split_size
        self._split_ns = None if split_duration_s is None else int(split_duration_s * 1e9)
        self._chunk_ns = _MAX_TIME if chunk_duration_s is None else int(chunk_duration_s * 1e9)
        self._fsync = fsync
        self._compressor: Any = None
        if self.compression:
            import zstandard

            self._compressor = zstandard.ZstdCompressor(level=1)
        try:
            self.path.mkdir(parents=True, exist_ok=False)
        except FileExistsError:
            raise FtcBagError(f"bag '{self.path}' exists already; refusing to overwrite it "
                              "(choose a new output directory)") from None
        except OSError as exc:
            raise FtcBagError(f"bag '{self.path}': cannot create the directory "
                              f"({exc.strerror})") from None
        self._topics: dict[str, _Topic] = {}
        self._schemas: dict[str, tuple[int, bytes]] = {}  # msgtype -> (id, record)
        self._files: list[_FileStats] = []
        self._closed = False
        self._f: Any = None
        self._start = _MAX_TIME
        self._end = 0
        self._count = 0
        self._open_file()

    # ------------------------------------------------------------------ files
    def _open_file(self) -> None:
        index = len(self._files)
        path = self.path / f"{self.path.name}_{index}.mcap"
        try:
            self._f = open(path, "xb", buffering=0)
        except OSError as exc:
            raise FtcBagError(f"bag file '{path}': cannot create it ({exc.strerror})") from None
        self._files.append(_FileStats(path))
        self._file = self._files[-1]
        self._pos = 0
        self._crc = 0
        self._schema_index: list[bytes] = []
        self._channel_index: list[bytes] = []
        self._chunk_indexes: list[bytes] = []
        self._metadata_indexes: list[bytes] = []
        self._chunk_count = 0
        self._channel_counts: dict[int, int] = {}
        self._new_chunk()
        self._split_deadline = _MAX_TIME
        self._emit(MAGIC + _record(_HEADER, _s("ros2") + _s(LIBRARY)))
        self._write_metadata_record()
        for sid, rec in self._schemas.values():
            self._emit(rec)
            self._schema_index.append(rec)
        for topic in self._topics.values():
            self._emit(topic.channel_record)
            self._channel_index.append(topic.channel_record)
            topic.file_count = 0

    def _emit(self, data: bytes | bytearray | memoryview) -> None:
        view = memoryview(data)
        self._crc = zlib.crc32(view, self._crc)
        self._pos += len(view)
        while view:
            written = self._f.write(view)
            view = view[written:]

    def _new_chunk(self) -> None:
        self._chunk = bytearray()
        self._chunk_start = _MAX_TIME
        self._chunk_end = 0
        self._chunk_index: dict[int, bytearray] = {}
        self._chunk_deadline = _MAX_TIME

    def _write_chunk(self, may_split: bool = True) -> None:
        if not self._chunk:
            return
        records = bytes(self._chunk)
        ucrc = zlib.crc32(records)
        data = self._compressor.compress(records) if self._compressor else records
        comp = _s(self.compression)
        body_len = 8 + 8 + 8 + 4 + len(comp) + 8 + len(data)
        start = self._pos
        head = (_REC_HEAD.pack(_CHUNK, body_len)
                + struct.pack("<QQQI", self._chunk_start, self._chunk_end, len(records), ucrc)
                + comp + struct.pack("<Q", len(data)))
        chunk_length = len(head) + len(data)
        index_parts = []
        offsets = []
        pos = start + chunk_length
        for cid, entries in self._chunk_index.items():
            rec = _REC_HEAD.pack(_MESSAGE_INDEX, 6 + len(entries)) + struct.pack(
                "<HI", cid, len(entries)) + entries
            offsets.append(struct.pack("<HQ", cid, pos))
            pos += len(rec)
            index_parts.append(rec)
        index_blob = b"".join(index_parts)
        self._emit(head + data + index_blob)
        if self._fsync:
            os.fsync(self._f.fileno())
        offsets_blob = b"".join(offsets)
        self._chunk_indexes.append(_record(
            _CHUNK_INDEX,
            struct.pack("<QQQQ", self._chunk_start, self._chunk_end, start, chunk_length)
            + struct.pack("<I", len(offsets_blob)) + offsets_blob
            + struct.pack("<Q", len(index_blob)) + comp
            + struct.pack("<QQ", len(data), len(records))))
        self._chunk_count += 1
        self._new_chunk()
        if may_split and self.split_size is not None and self._pos >= self.split_size:
            self._rotate()

    def _write_metadata_record(self) -> None:
        body = _s("rosbag2") + _map({"serialized_metadata": yaml.safe_dump(
            self._metadata()["rosbag2_bagfile_information"], sort_keys=False)})
        offset = self._pos
        rec = _record(_METADATA, body)
        self._emit(rec)
        self._metadata_indexes.append(_record(
            _METADATA_INDEX, struct.pack("<QQ", offset, len(rec)) + _s("rosbag2")))

    def _finish_file(self) -> None:
        self._write_chunk(may_split=False)
        self._write_metadata_record()
        self._emit(_record(_DATA_END, struct.pack("<I", self._crc)))
        summary_start = self._pos
        self._crc = 0  # the summary CRC covers the summary section and the footer's start
        groups: list[tuple[int, int, int]] = []

        def group(opcode: int, records: list[bytes]) -> None:
            if records:
                start = self._pos
                self._emit(b"".join(records))
                groups.append((opcode, start, self._pos - start))

        file = self._file
        counts = {t.channel_id: t.file_count for t in self._topics.values()}
        counts_blob = b"".join(struct.pack("<HQ", k, v) for k, v in counts.items())
        stats = _record(_STATISTICS, struct.pack(
            "<QHIIIIQQ", file.count, len(self._schemas), len(self._topics), 0,
            len(self._metadata_indexes), self._chunk_count,
            file.start if file.count else 0, file.end if file.count else 0)
            + struct.pack("<I", len(counts_blob)) + counts_blob)
        group(_SCHEMA, self._schema_index)
        group(_CHANNEL, self._channel_index)
        group(_STATISTICS, [stats])
        group(_METADATA_INDEX, self._metadata_indexes)
        group(_CHUNK_INDEX, self._chunk_indexes)
        offset_start = self._pos
        self._emit(b"".join(_record(_SUMMARY_OFFSET, struct.pack("<BQQ", *g)) for g in groups))
        footer_head = _REC_HEAD.pack(_FOOTER, 20) + struct.pack("<QQ", summary_start,
                                                                offset_start)
        summary_crc = zlib.crc32(footer_head, self._crc)
        self._emit(footer_head + struct.pack("<I", summary_crc) + MAGIC)
        os.fsync(self._f.fileno())
        self._f.close()
        self._f = None

    def _rotate(self) -> None:
        self._finish_file()
        self._open_file()

    # ------------------------------------------------------------------ API
    def add_topic(self, topic: str, msgtype: str, *,
                  qos: list[dict[str, Any]] | str | None = None,
                  type_hash: str | None = None, definition: str | None = None) -> int:
        """Declare a topic; its schema and channel are written at once.

        Parameters
        ----------
        topic : str
            Topic name, e.g. ``/joint_states``.
        msgtype : str
            Message type, ``pkg/msg/Type`` (``pkg/Type`` is accepted).
        qos : list of dict or str, optional
            Offered QoS profiles (version-9 dicts, or a version-4..8 YAML
            string). ``None``: one reliable, volatile, keep-last-10 profile.
        type_hash : str, optional
            ``RIHS01_...``; looked up from the installed interfaces if ``None``.
        definition : str, optional
            Complete ros2msg definition; generated from the installed ``.msg``
            files (or the rosbags type store) if ``None``.

        Returns
        -------
        int
            The MCAP channel id.

        Raises
        ------
        FtcBagError
            If the type is unknown, or the topic was added with another type.
        """
        self._check_open()
        name = msgdefs.normalize_type_name(msgtype)
        if (have := self._topics.get(topic)) is not None:
            if have.msgtype != name:
                raise FtcBagError(f"bag '{self.path}': topic '{topic}' was added with type "
                                  f"'{have.msgtype}', now '{name}'")
            return have.channel_id
        profiles = ([default_profile()] if qos is None
                    else normalize_profiles(qos, f"QoS of topic '{topic}'"))
        if name not in self._schemas:
            text = definition if definition is not None else msgdefs.message_definition(name)
            sid = len(self._schemas) + 1
            rec = _record(_SCHEMA, struct.pack("<H", sid) + _s(name) + _s("ros2msg")
                          + struct.pack("<I", len(text.encode("utf-8")))
                          + text.encode("utf-8"))
            self._schemas[name] = (sid, rec)
            self._emit(rec)
            self._schema_index.append(rec)
        sid = self._schemas[name][0]
        hash_ = msgdefs.type_hash(name) if type_hash is None else type_hash
        entry = _Topic(topic, name, len(self._topics) + 1, sid, profiles, hash_)
        self._topics[topic] = entry
        self._emit(entry.channel_record)
        self._channel_index.append(entry.channel_record)
        return entry.channel_id

    def write(self, topic: str, log_time_ns: int, data: bytes | memoryview, *,
              publish_time_ns: int | None = None, sequence: int = 0) -> None:
        """Append one serialized message.

        Parameters
        ----------
        topic : str
            A topic declared with :meth:`add_topic`.
        log_time_ns : int
            Receive time, ns since the epoch (rosbag2's ``recv_timestamp``).
        data : bytes or memoryview
            CDR bytes as rclpy gives them with ``raw=True`` (with the 4-byte
            encapsulation header).
        publish_time_ns : int, optional
            Send time (``send_timestamp``); ``log_time_ns`` if ``None``.
        sequence : int
            MCAP sequence number (rosbag2 writes 0).

        Raises
        ------
        FtcBagError
            If the topic was not added or the writer is closed.
        """
        try:
            t = self._topics[topic]
        except KeyError:
            self._check_open()
            raise FtcBagError(f"bag '{self.path}': topic '{topic}' was not added "
                              "(call add_topic first)") from None
        if self._f is None:
            self._check_open()
        if log_time_ns >= self._split_deadline:
            self._rotate()
        chunk = self._chunk
        if log_time_ns < self._chunk_start:
            if not chunk:
                self._chunk_deadline = log_time_ns + self._chunk_ns
            self._chunk_start = log_time_ns
        if log_time_ns > self._chunk_end:
            self._chunk_end = log_time_ns
        entries = self._chunk_index.get(t.channel_id)
        if entries is None:
            entries = self._chunk_index[t.channel_id] = bytearray()
        entries += _INDEX_ENTRY.pack(log_time_ns, len(chunk))
        chunk += _MSG_HEAD.pack(_MESSAGE, 22 + len(data), t.channel_id, sequence, log_time_ns,
                                log_time_ns if publish_time_ns is None else publish_time_ns)
        chunk += data
        t.count += 1
        t.file_count += 1
        file = self._file
        if file.count == 0:
            file.start = log_time_ns
            if self._split_ns is not None:
                self._split_deadline = log_time_ns + self._split_ns
        file.count += 1
        if log_time_ns < file.start:
            file.start = log_time_ns
        if log_time_ns > file.end:
            file.end = log_time_ns
        if log_time_ns < self._start:
            self._start = log_time_ns
        if log_time_ns > self._end:
            self._end = log_time_ns
        self._count += 1
        if len(chunk) >= self.chunk_size or log_time_ns >= self._chunk_deadline:
            self._write_chunk()

    def flush(self) -> None:
        """Write the open chunk now (so that a crash cannot lose it)."""
        self._check_open()
        self._write_chunk()

    @property
    def message_count(self) -> int:
        """Messages written so far."""
        return self._count

    @property
    def topic_counts(self) -> dict[str, int]:
        """Messages written so far, per topic."""
        return {name: t.count for name, t in self._topics.items()}

    @property
    def files(self) -> list[Path]:
        """The MCAP files of the bag, in order."""
        return [f.path for f in self._files]

    def _check_open(self) -> None:
        if self._closed:
            raise FtcBagError(f"bag '{self.path}' is closed")

    def _metadata(self) -> dict[str, Any]:
        count = self._count
        files = []
        for f in self._files:
            files.append({
                "path": f.path.name,
                "starting_time": {"nanoseconds_since_epoch": f.start},
                "duration": {"nanoseconds": f.end - f.start if f.count else 0},
                "message_count": f.count,
            })
        return {"rosbag2_bagfile_information": {
            "version": 9,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": self._end - self._start if count else 0},
            "starting_time": {"nanoseconds_since_epoch": self._start},
            "message_count": count,
            "topics_with_message_count": [
                {"topic_metadata": {"name": t.name, "type": t.msgtype,
                                    "serialization_format": "cdr",
                                    "offered_qos_profiles": t.qos,
                                    "type_description_hash": t.type_hash},
                 "message_count": t.count}
                for t in self._topics.values()],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [f.path.name for f in self._files],
            "files": files,
            "custom_data": None,
            "ros_distro": os.environ.get("ROS_DISTRO", "jazzy") or "jazzy",
        }}

    def close(self) -> None:
        """Finalize the bag: last chunk, summary and index, metadata.yaml. Idempotent."""
        if self._closed:
            return
        self._closed = True
        if self._f is not None:
            self._finish_file()
        text = yaml.safe_dump(self._metadata(), sort_keys=False)
        tmp = self.path / ".metadata.yaml.part"
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, self.path / "metadata.yaml")

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()
