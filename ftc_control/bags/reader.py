"""Read rosbag2 bags: MCAP or sqlite3 storage, metadata versions 4 to 9, bare .mcap files.

:class:`BagReader` reads the MCAP files itself (record by record, with the
``mcap`` library for the summary), so that

* a bag whose metadata.yaml QoS do not match its MCAP channels (the rosbag2
  ``talker`` test bag, from which ``rosbags`` silently reads 0 messages) plays
  all its messages, with a warning;
* an MCAP file without summary (the writer was killed) is read up to its last
  complete chunk, with a warning;
* messages come in log-time order across chunks and split files.

sqlite3 bags are read with the standard ``sqlite3`` module. Messages are
deserialized with a ``rosbags`` type store built from the bag's own message
definitions, completed by the ROS 2 Jazzy types.
"""
from __future__ import annotations

import sqlite3
import struct
import tempfile
import warnings
from dataclasses import dataclass, field
from operator import itemgetter
from pathlib import Path
from typing import Any, BinaryIO, Iterable, Iterator, NamedTuple

import yaml

from ftc_control.bags import msgdefs
from ftc_control.bags.qos import normalize_profiles
from ftc_control.errors import FtcBagError

MAGIC = b"\x89MCAP0\r\n"
_REC_HEAD = struct.Struct("<BQ")
_MSG = struct.Struct("<HIQQ")
_MAX_TIME = 2**63 - 1
_CHUNK, _MESSAGE, _SCHEMA, _CHANNEL, _MESSAGE_INDEX = 0x06, 0x05, 0x03, 0x04, 0x07
_DATA_END, _FOOTER = 0x0F, 0x02


class BagWarning(UserWarning):
    """Something in a bag is off but the bag can still be read (the message says what)."""


class TopicInfo(NamedTuple):
    """One topic of a bag (unpacks as ``(topic, msgtype, count, qos)``)."""

    topic: str
    msgtype: str
    count: int  # type: ignore[assignment]  # the message count shadows tuple.count
    qos: list[dict[str, Any]]


class BagMessage(NamedTuple):
    """One message of a bag."""

    topic: str
    msgtype: str
    log_time_ns: int
    publish_time_ns: int
    data: bytes


@dataclass
class _Topic:
    name: str
    msgtype: str
    count: int
    qos: list[dict[str, Any]]
    type_hash: str = ""
    serialization_format: str = "cdr"
    definition: str = ""
    encoding: str = ""


@dataclass
class _Chunk:
    start: int
    end: int
    offset: int  # of the chunk record; -1 for loose messages held in ``records``
    source: _McapFile
    channels: frozenset[int] | None = None
    records: list[tuple[int, int, int, bytes]] | None = None


@dataclass
class _McapFile:
    path: Path
    fh: BinaryIO
    schemas: dict[int, tuple[str, str, bytes]] = field(default_factory=dict)
    channels: dict[int, tuple[str, int, str, dict[str, str]]] = field(default_factory=dict)
    counts: dict[int, int] = field(default_factory=dict)
    chunks: list[_Chunk] = field(default_factory=list)
    start: int = _MAX_TIME
    end: int = 0
    complete: bool = True
    library: str = ""
    rosbag2_metadata: str = ""


def _chunk_records(body: memoryview | bytes, culprit: str) -> bytes:
    """Decompress the records of a chunk record's body."""
    (_, _, usize, _, clen) = struct.unpack_from("<QQQII", body, 0)
    compression = bytes(body[32:32 + clen]).decode()
    (rlen,) = struct.unpack_from("<Q", body, 32 + clen)
    data = body[40 + clen:40 + clen + rlen]
    if compression == "":
        return bytes(data)
    if compression == "zstd":
        import zstandard

        return zstandard.ZstdDecompressor().decompress(data, max_output_size=usize)
    if compression == "lz4":
        import lz4.frame  # type: ignore[import-untyped]

        return lz4.frame.decompress(bytes(data))
    raise FtcBagError(f"{culprit}: chunk compression '{compression}' is not supported "
                      "(expected '', 'zstd' or 'lz4')")


def _read_string(buf: bytes | memoryview, pos: int) -> tuple[str, int]:
    (n,) = struct.unpack_from("<I", buf, pos)
    return bytes(buf[pos + 4:pos + 4 + n]).decode("utf-8"), pos + 4 + n


def _read_map(buf: bytes | memoryview, pos: int) -> tuple[dict[str, str], int]:
    (n,) = struct.unpack_from("<I", buf, pos)
    end = pos + 4 + n
    pos += 4
    out = {}
    while pos < end:
        key, pos = _read_string(buf, pos)
        value, pos = _read_string(buf, pos)
        out[key] = value
    return out, end


def _parse_schema(body: bytes | memoryview) -> tuple[int, tuple[str, str, bytes]]:
    (sid,) = struct.unpack_from("<H", body, 0)
    name, pos = _read_string(body, 2)
    encoding, pos = _read_string(body, pos)
    (n,) = struct.unpack_from("<I", body, pos)
    return sid, (name, encoding, bytes(body[pos + 4:pos + 4 + n]))


def _parse_channel(body: bytes | memoryview) -> tuple[int, tuple[str, int, str, dict[str, str]]]:
    cid, sid = struct.unpack_from("<HH", body, 0)
    topic, pos = _read_string(body, 4)
    encoding, pos = _read_string(body, pos)
    meta, _ = _read_map(body, pos)
    return cid, (topic, sid, encoding, meta)


def _split_records(buf: bytes, mf: _McapFile | None) -> list[tuple[int, int, int, bytes]]:
    """Messages ``(log, publish, channel, data)`` of decompressed chunk records.

    Schema and channel records found on the way are added to ``mf``.
    """
    out: list[tuple[int, int, int, bytes]] = []
    append = out.append
    pos = 0
    n = len(buf)
    unpack_head = _REC_HEAD.unpack_from
    unpack_msg = _MSG.unpack_from
    while pos + 9 <= n:
        op, length = unpack_head(buf, pos)
        pos += 9
        end = pos + length
        if op == _MESSAGE:
            cid, _, log, pub = unpack_msg(buf, pos)
            append((log, pub, cid, buf[pos + 22:end]))
        elif mf is not None and op == _SCHEMA:
            sid, schema = _parse_schema(memoryview(buf)[pos:end])
            mf.schemas.setdefault(sid, schema)
        elif mf is not None and op == _CHANNEL:
            cid, channel = _parse_channel(memoryview(buf)[pos:end])
            mf.channels.setdefault(cid, channel)
        pos = end
    return out


def _open_mcap(path: Path, warn: Any) -> _McapFile:
    try:
        fh = open(path, "rb")
    except OSError as exc:
        raise FtcBagError(f"bag file '{path}': cannot open it ({exc.strerror})") from None
    if fh.read(8) != MAGIC:
        fh.close()
        raise FtcBagError(f"bag file '{path}': not an MCAP file (expected the MCAP magic "
                          "bytes at its start)")
    mf = _McapFile(path, fh)
    if not _load_summary(mf):
        _scan(mf, warn)
    return mf


def _load_summary(mf: _McapFile) -> bool:
    """Fill ``mf`` from the file's summary; False if it has no usable one."""
    from mcap.reader import SeekingReader

    try:
        mf.fh.seek(0)
        reader = SeekingReader(mf.fh)
        header = reader.get_header()
        summary = reader.get_summary()
    except Exception:  # noqa: BLE001 - any failure means: no usable summary, so scan
        return False
    if summary is None or summary.statistics is None:
        return False
    stats = summary.statistics
    if stats.message_count and not summary.chunk_indexes:
        return False  # unchunked file: its messages are only found by a scan
    mf.library = header.library
    for sid, s in summary.schemas.items():
        mf.schemas[sid] = (s.name, s.encoding, bytes(s.data))
    for cid, c in summary.channels.items():
        mf.channels[cid] = (c.topic, c.schema_id, c.message_encoding, dict(c.metadata))
    mf.counts = dict(stats.channel_message_counts)
    if stats.message_count:
        mf.start, mf.end = stats.message_start_time, stats.message_end_time
    for ci in summary.chunk_indexes:
        mf.chunks.append(_Chunk(ci.message_start_time, ci.message_end_time,
                                ci.chunk_start_offset, mf,
                                frozenset(ci.message_index_offsets) or None))
    try:
        for meta in reader.iter_metadata():
            if meta.name == "rosbag2":
                mf.rosbag2_metadata = meta.metadata.get("serialized_metadata", "")
    except Exception:  # noqa: BLE001 - the rosbag2 metadata record is optional
        pass
    return True


def _scan(mf: _McapFile, warn: Any) -> None:
    """Read a file without (usable) summary record by record, up to its first damage."""
    fh = mf.fh
    fh.seek(0, 2)
    size = fh.tell()
    pos = 8
    fh.seek(pos)
    loose: list[tuple[int, int, int, bytes]] = []
    complete = False
    while True:
        head = fh.read(9)
        if len(head) < 9:
            break
        op, length = _REC_HEAD.unpack(head)
        if pos + 9 + length > size:
            break
        body = fh.read(length)
        if op == _CHUNK:
            try:
                records = _split_records(_chunk_records(body, str(mf.path)), mf)
            except Exception:  # noqa: BLE001 - a damaged chunk ends the readable part
                break
            if records:
                for rec in records:
                    mf.counts[rec[2]] = mf.counts.get(rec[2], 0) + 1
                start = min(r[0] for r in records)
                end = max(r[0] for r in records)
                mf.chunks.append(_Chunk(start, end, pos, mf,
                                        frozenset(r[2] for r in records)))
                mf.start, mf.end = min(mf.start, start), max(mf.end, end)
        elif op == _MESSAGE:
            cid, _, log, pub = _MSG.unpack_from(body, 0)
            loose.append((log, pub, cid, body[22:]))
            mf.counts[cid] = mf.counts.get(cid, 0) + 1
            mf.start, mf.end = min(mf.start, log), max(mf.end, log)
        elif op == _SCHEMA:
            sid, schema = _parse_schema(body)
            mf.schemas.setdefault(sid, schema)
        elif op == _CHANNEL:
            cid, channel = _parse_channel(body)
            mf.channels.setdefault(cid, channel)
        elif op == 0x01:
            _, p = _read_string(body, 0)
            mf.library, _ = _read_string(body, p)
        elif op == 0x0C:
            name, p = _read_string(body, 0)
            if name == "rosbag2":
                mf.rosbag2_metadata = _read_map(body, p)[0].get("serialized_metadata", "")
        elif op in (_DATA_END, _FOOTER):
            complete = True
            break
        pos += 9 + length
    if loose:
        mf.chunks.append(_Chunk(min(r[0] for r in loose), max(r[0] for r in loose), -1, mf,
                                frozenset(r[2] for r in loose), loose))
    mf.complete = complete
    n = sum(mf.counts.values())
    if not complete:
        warn(f"bag file '{mf.path}' is truncated (no summary: the writer did not finish, "
             f"e.g. it was killed); reading the {n} messages of its {len(mf.chunks)} "
             f"complete chunks, up to byte {pos} of {size}")
    else:
        warn(f"bag file '{mf.path}' has no usable summary (truncated after its data section, "
             f"or written without one); read all {n} messages by a scan")


def _read_chunk(chunk: _Chunk) -> list[tuple[int, int, int, bytes]]:
    if chunk.records is not None:
        return chunk.records
    fh = chunk.source.fh
    fh.seek(chunk.offset)
    op, length = _REC_HEAD.unpack(fh.read(9))
    if op != _CHUNK:
        raise FtcBagError(f"bag file '{chunk.source.path}': expected a chunk record at byte "
                          f"{chunk.offset}, found opcode {op:#x}")
    body = fh.read(length)
    if len(body) < length:
        raise FtcBagError(f"bag file '{chunk.source.path}': chunk at byte {chunk.offset} is "
                          f"cut short ({len(body)} of {length} bytes)")
    return _split_records(_chunk_records(body, str(chunk.source.path)), None)


def _load_metadata(path: Path) -> dict[str, Any]:
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise FtcBagError(f"'{path}': cannot read it ({exc.strerror})") from None
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise FtcBagError(f"'{path}': not valid YAML ({exc})") from None
    if not isinstance(doc, dict) or not isinstance(
            doc.get("rosbag2_bagfile_information"), dict):
        raise FtcBagError(f"'{path}': expected a mapping 'rosbag2_bagfile_information', got "
                          f"{type(doc).__name__}")
    info = doc["rosbag2_bagfile_information"]
    for key in ("version", "storage_identifier", "relative_file_paths",
                "topics_with_message_count"):
        if key not in info:
            raise FtcBagError(f"'{path}': rosbag2_bagfile_information lacks '{key}'")
    version = info["version"]
    if not isinstance(version, int) or not 1 <= version <= 9:
        raise FtcBagError(f"'{path}': metadata version {version!r} is not supported "
                          "(expected 1 to 9)")
    return info


def _sort_key_name(path: Path) -> tuple[int, str]:
    stem = path.name.split(".")[0]
    tail = stem.rsplit("_", 1)[-1]
    return (int(tail) if tail.isdigit() else -1, path.name)


class BagReader:
    """Read a rosbag2 bag.

    Parameters
    ----------
    path : str or Path
        A bag directory (``metadata.yaml`` with MCAP or sqlite3 files; or, when
        metadata.yaml is missing, the ``.mcap`` / ``.db3`` files in it), or a
        single ``.mcap`` / ``.db3`` file.

    Attributes
    ----------
    path : Path
    storage : str
        ``'mcap'`` or ``'sqlite3'``.
    version : int or None
        metadata.yaml version (``None`` when there is none).
    files : list of Path
        The storage files, in order.
    warnings : list of str
        Every warning issued while opening (also sent through :mod:`warnings`
        as :class:`BagWarning`).

    Raises
    ------
    FtcBagError
        If the path is missing, is not a bag, or its metadata or files are
        unreadable.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.warnings: list[str] = []
        self.version: int | None = None
        self._mcaps: list[_McapFile] = []
        self._dbs: list[sqlite3.Connection] = []
        self._tmp: tempfile.TemporaryDirectory[str] | None = None
        self._typestore: Any = None
        self._meta: dict[str, Any] | None = None
        self._meta_embedded = False
        try:
            self._open()
        except BaseException:
            self.close()
            raise

    # ---------------------------------------------------------------- opening
    def _warn(self, message: str) -> None:
        self.warnings.append(message)
        warnings.warn(message, BagWarning, stacklevel=4)

    def _open(self) -> None:
        p = self.path
        if not p.exists():
            raise FtcBagError(f"bag '{p}': no such file or directory")
        if p.is_file():
            files = [p]
            storage = self._storage_of(p)
        else:
            meta_path = p / "metadata.yaml"
            if meta_path.is_file():
                self._meta = _load_metadata(meta_path)
                self.version = int(self._meta["version"])
                storage = str(self._meta["storage_identifier"])
                if storage not in ("mcap", "sqlite3"):
                    raise FtcBagError(f"bag '{p}': storage '{storage}' is not supported "
                                      "(expected mcap or sqlite3)")
                files = [p / Path(str(x)).name for x in self._meta["relative_file_paths"]]
                if missing := [str(x) for x in files if not x.is_file()]:
                    raise FtcBagError(f"bag '{p}': files listed in metadata.yaml are "
                                      f"missing: {missing}")
                mode = str(self._meta.get("compression_mode", "") or "").lower()
                if mode == "file":
                    files = self._decompress(files)
                elif mode not in ("", "none"):
                    raise FtcBagError(f"bag '{p}': compression_mode '{mode}' is not "
                                      "supported (expected '' or 'file')")
            else:
                mcaps = sorted(p.glob("*.mcap"), key=_sort_key_name)
                dbs = sorted(p.glob("*.db3"), key=_sort_key_name)
                if not mcaps and not dbs:
                    raise FtcBagError(f"bag '{p}': not a bag (no metadata.yaml, no .mcap or "
                                      ".db3 file in it)")
                files, storage = (mcaps, "mcap") if mcaps else (dbs, "sqlite3")
        self.storage = storage
        self.files = files
        if storage == "mcap":
            self._mcaps = [_open_mcap(f, self._warn) for f in files]
            if self._meta is None and p.is_dir() and not all(m.complete for m in self._mcaps):
                self._warn(f"bag '{p}' has no metadata.yaml and truncated files: it was not "
                           "closed (writer killed?); see docs/bags.md to recover it")
            if self._meta is None:
                self._meta = self._embedded_metadata()
        else:
            for f in files:
                try:
                    db = sqlite3.connect(f"file:{f}?mode=ro", uri=True)
                    db.execute("SELECT count(*) FROM sqlite_master").fetchone()
                except sqlite3.Error as exc:
                    raise FtcBagError(f"bag file '{f}': not a readable sqlite3 database "
                                      f"({exc})") from None
                self._dbs.append(db)
        self._build_topics()

    def _embedded_metadata(self) -> dict[str, Any] | None:
        """The last 'rosbag2' metadata record of the MCAP files (rosbag2 writes one)."""
        for mf in reversed(self._mcaps):
            if mf.rosbag2_metadata:
                try:
                    info = yaml.safe_load(mf.rosbag2_metadata)
                except yaml.YAMLError:
                    return None
                if isinstance(info, dict) and isinstance(info.get(
                        "topics_with_message_count"), list):
                    self._meta_embedded = True
                    return info
        return None

    def _storage_of(self, f: Path) -> str:
        if f.suffix == ".mcap":
            return "mcap"
        if f.suffix == ".db3":
            return "sqlite3"
        with open(f, "rb") as fh:
            if fh.read(8) == MAGIC:
                return "mcap"
        raise FtcBagError(f"bag file '{f}': expected a .mcap or .db3 file")

    def _decompress(self, files: list[Path]) -> list[Path]:
        import zstandard

        self._tmp = tempfile.TemporaryDirectory(prefix="ftc_bag_")
        out = []
        for f in files:
            target = Path(self._tmp.name) / (f.name[:-5] if f.name.endswith(".zstd") else f.name)
            try:
                with open(f, "rb") as src, open(target, "wb") as dst:
                    zstandard.ZstdDecompressor().copy_stream(src, dst)
            except zstandard.ZstdError as exc:
                raise FtcBagError(f"bag file '{f}': cannot decompress it ({exc})") from None
            out.append(target)
        return out

    def _build_topics(self) -> None:
        topics: dict[str, _Topic] = {}
        qos_mismatch: list[str] = []
        storage_topics = (self._mcap_topics() if self.storage == "mcap"
                          else self._sqlite_topics())
        if self._meta is not None:
            for entry in self._meta["topics_with_message_count"]:
                try:
                    tm = entry["topic_metadata"]
                    name = str(tm["name"])
                    topic = _Topic(
                        name, msgdefs.normalize_type_name(str(tm["type"])),
                        int(entry.get("message_count", 0)),
                        normalize_profiles(tm.get("offered_qos_profiles"),
                                           f"{self.path} metadata, topic {name}"),
                        str(tm.get("type_description_hash", "") or ""),
                        str(tm.get("serialization_format", "cdr")))
                except (KeyError, TypeError) as exc:
                    raise FtcBagError(f"bag '{self.path}': metadata.yaml topic entry lacks "
                                      f"{exc}: {entry!r}") from None
                topics[name] = topic
                have = storage_topics.get(name)
                if have is None:
                    if self._meta_embedded:
                        topic.count = 0
                    elif topic.count:
                        self._warn(f"bag '{self.path}': metadata.yaml lists {topic.count} "
                                   f"messages on '{name}' but the {self.storage} files have "
                                   "no such topic")
                    continue
                topic.definition, topic.encoding = have.definition, have.encoding
                if have.qos and have.qos != topic.qos:
                    qos_mismatch.append(name)
                if have.count != topic.count:
                    if not self._meta_embedded:
                        self._warn(f"bag '{self.path}': metadata.yaml says {topic.count} "
                                   f"messages on '{name}', the {self.storage} files hold "
                                   f"{have.count}; using the files' count")
                    topic.count = have.count
            for name, have in storage_topics.items():
                if name not in topics:
                    topics[name] = have
            if qos_mismatch and not self._meta_embedded:
                self._warn(
                    f"bag '{self.path}': offered_qos_profiles in metadata.yaml differ from "
                    f"those of the {self.storage} channels for {qos_mismatch} (rosbags reads 0 "
                    "messages from such a bag directory); reading the storage files directly")
        else:
            topics = storage_topics
        self._topics = topics

    def _mcap_topics(self) -> dict[str, _Topic]:
        out: dict[str, _Topic] = {}
        for mf in self._mcaps:
            for cid, (topic, sid, encoding, meta) in mf.channels.items():
                sname, sencoding, sdata = mf.schemas.get(sid, ("", "", b""))
                if not sname:
                    self._warn(f"bag file '{mf.path}': channel '{topic}' has no schema; "
                               "its type is unknown")
                    sname = "unknown/msg/Unknown"
                entry = out.get(topic)
                if entry is None:
                    try:
                        qos = normalize_profiles(meta.get("offered_qos_profiles", ""),
                                                 f"{mf.path}, channel {topic}")
                    except FtcBagError as exc:
                        self._warn(str(exc))
                        qos = []
                    entry = out[topic] = _Topic(
                        topic, msgdefs.normalize_type_name(sname), 0, qos,
                        meta.get("topic_type_hash", ""), encoding,
                        sdata.decode("utf-8", "replace"), sencoding)
                entry.count += mf.counts.get(cid, 0)
        return out

    def _sqlite_topics(self) -> dict[str, _Topic]:
        out: dict[str, _Topic] = {}
        for f, db in zip(self.files, self._dbs):
            cols = {r[1] for r in db.execute("PRAGMA table_info(topics)")}
            if not cols:
                raise FtcBagError(f"bag file '{f}': no 'topics' table (not a rosbag2 "
                                  "database)")
            qcol = "offered_qos_profiles" if "offered_qos_profiles" in cols else "''"
            hcol = "type_description_hash" if "type_description_hash" in cols else "''"
            defs: dict[str, tuple[str, str]] = {}
            if db.execute("SELECT name FROM sqlite_master WHERE name='message_definitions'"
                          ).fetchone():
                for typ, enc, text in db.execute(
                        "SELECT topic_type, encoding, encoded_message_definition "
                        "FROM message_definitions"):
                    defs[typ] = (text, enc)
            counts = dict(db.execute("SELECT topic_id, count(*) FROM messages GROUP BY topic_id"))
            for tid, name, typ, fmt, qos, hash_ in db.execute(
                    f"SELECT id, name, type, serialization_format, {qcol}, {hcol} FROM topics"):
                entry = out.get(name)
                if entry is None:
                    text, enc = defs.get(typ, ("", ""))
                    entry = out[name] = _Topic(
                        name, msgdefs.normalize_type_name(typ), 0,
                        normalize_profiles(qos or "", f"{f}, topic {name}"), hash_ or "", fmt,
                        text, enc)
                entry.count += counts.get(tid, 0)
        return out

    # ---------------------------------------------------------------- properties
    @property
    def topics(self) -> list[TopicInfo]:
        """Topics as ``(topic, msgtype, count, qos)``; msgtype in ``pkg/msg/Type`` form."""
        return [TopicInfo(t.name, t.msgtype, t.count, t.qos) for t in self._topics.values()]

    def topic_metadata(self, topic: str) -> dict[str, Any]:
        """Everything known of one topic.

        Parameters
        ----------
        topic : str
            Topic name.

        Returns
        -------
        dict
            Keys ``name, type, count, qos, type_hash, serialization_format,
            definition, encoding``.
        """
        try:
            t = self._topics[topic]
        except KeyError:
            raise FtcBagError(f"bag '{self.path}': no topic '{topic}' (topics: "
                              f"{sorted(self._topics)})") from None
        return {"name": t.name, "type": t.msgtype, "count": t.count, "qos": t.qos,
                "type_hash": t.type_hash, "serialization_format": t.serialization_format,
                "definition": t.definition, "encoding": t.encoding}

    @property
    def ros_distro(self) -> str:
        """``ros_distro`` of the metadata (``""`` if not recorded)."""
        return str((self._meta or {}).get("ros_distro", "") or "")

    @property
    def message_count(self) -> int:
        """Number of messages in the bag."""
        return sum(t.count for t in self._topics.values())

    @property
    def start_ns(self) -> int:
        """Log time of the first message (ns); 0 for an empty bag."""
        return self._time_range()[0]

    @property
    def end_ns(self) -> int:
        """Log time of the last message (ns); 0 for an empty bag."""
        return self._time_range()[1]

    @property
    def duration_s(self) -> float:
        """``end_ns - start_ns`` in seconds."""
        start, end = self._time_range()
        return (end - start) / 1e9

    @property
    def complete(self) -> bool:
        """False if a storage file was truncated (read up to its last complete chunk)."""
        return all(mf.complete for mf in self._mcaps)

    @property
    def size_bytes(self) -> int:
        """Total size of the storage files."""
        return sum(f.stat().st_size for f in self.files)

    def _time_range(self) -> tuple[int, int]:
        if self.storage == "mcap":
            starts = [mf.start for mf in self._mcaps if mf.start != _MAX_TIME]
            ends = [mf.end for mf in self._mcaps if mf.start != _MAX_TIME]
        else:
            starts, ends = [], []
            for db in self._dbs:
                lo, hi = db.execute("SELECT min(timestamp), max(timestamp) FROM messages"
                                    ).fetchone()
                if lo is not None:
                    starts.append(lo)
                    ends.append(hi)
        if not starts:
            return 0, 0
        return min(starts), max(ends)

    # ---------------------------------------------------------------- messages
    def messages(self, topics: Iterable[str] | None = None,
                 start_ns: int | None = None) -> Iterator[tuple[str, str, int, bytes]]:
        """Yield ``(topic, msgtype, log_time_ns, data)`` in log-time order.

        Parameters
        ----------
        topics : iterable of str, optional
            Only these topics (default: all).
        start_ns : int, optional
            Only messages with ``log_time_ns >= start_ns``.

        Yields
        ------
        tuple
            Topic, type (``pkg/msg/Type``), log time in ns, CDR bytes.
        """
        for m in self.entries(topics, start_ns):
            yield m[0], m[1], m[2], m[4]

    def entries(self, topics: Iterable[str] | None = None,
                start_ns: int | None = None) -> Iterator[BagMessage]:
        """Like :meth:`messages`, as :class:`BagMessage` with the publish time too.

        Parameters
        ----------
        topics : iterable of str, optional
            Only these topics (default: all).
        start_ns : int, optional
            Only messages with ``log_time_ns >= start_ns``.

        Yields
        ------
        BagMessage
        """
        wanted = None if topics is None else set(topics)
        if self.storage == "mcap":
            yield from self._mcap_entries(wanted, start_ns)
        else:
            yield from self._sqlite_entries(wanted, start_ns)

    def _mcap_entries(self, wanted: set[str] | None, start_ns: int | None
                      ) -> Iterator[BagMessage]:
        # per file: channel id -> (topic, type), or None when the topic is not wanted
        chans: dict[int, dict[int, tuple[str, str] | None]] = {}
        chunks: list[_Chunk] = []
        for i, mf in enumerate(self._mcaps):
            table: dict[int, tuple[str, str] | None] = {}
            for cid, (topic, _, _, _) in mf.channels.items():
                keep = wanted is None or topic in wanted
                table[cid] = (topic, self._topics[topic].msgtype) if keep else None
            chans[i] = table
            keep_ids = {cid for cid, v in table.items() if v is not None}
            for c in mf.chunks:
                if start_ns is not None and c.end < start_ns:
                    continue
                if c.channels is not None and not (c.channels & keep_ids):
                    continue
                chunks.append(c)
        index_of = {id(mf): i for i, mf in enumerate(self._mcaps)}
        chunks.sort(key=lambda c: (c.start, index_of[id(c.source)], c.offset))
        lo = -1 if start_ns is None else start_ns
        i = 0
        while i < len(chunks):
            group = [chunks[i]]
            group_end = chunks[i].end
            i += 1
            while i < len(chunks) and chunks[i].start <= group_end:
                group.append(chunks[i])
                group_end = max(group_end, chunks[i].end)
                i += 1
            rows: list[tuple[int, int, str, str, bytes]] = []
            for c in group:
                table = chans[index_of[id(c.source)]]
                for log, pub, cid, data in _read_chunk(c):
                    if log < lo:
                        continue
                    tt = table.get(cid)
                    if tt is None:
                        continue
                    rows.append((log, pub, tt[0], tt[1], data))
            rows.sort(key=itemgetter(0))
            for log, pub, topic, msgtype, data in rows:
                yield BagMessage(topic, msgtype, log, pub, data)

    def _sqlite_entries(self, wanted: set[str] | None, start_ns: int | None
                        ) -> Iterator[BagMessage]:
        import heapq

        def one(db: sqlite3.Connection) -> Iterator[BagMessage]:
            ids = {}
            for tid, name in db.execute("SELECT id, name FROM topics"):
                if wanted is None or name in wanted:
                    ids[tid] = (name, self._topics[name].msgtype)
            cur = db.execute("SELECT topic_id, timestamp, data FROM messages "
                             "WHERE timestamp >= ? ORDER BY timestamp, id",
                             (-(2**63) if start_ns is None else start_ns,))
            for tid, ts, data in cur:
                tt = ids.get(tid)
                if tt is not None:
                    yield BagMessage(tt[0], tt[1], ts, ts, bytes(data))

        yield from heapq.merge(*(one(db) for db in self._dbs), key=itemgetter(2))

    # ---------------------------------------------------------------- decoding
    @property
    def typestore(self) -> Any:
        """The rosbags type store: the bag's own definitions, then ROS 2 Jazzy's."""
        if self._typestore is None:
            from rosbags.typesys import Stores, TypesysError, get_types_from_msg, get_typestore

            store = get_typestore(Stores.EMPTY)
            for t in self._topics.values():
                # an empty ros2msg text is a message without fields; no text and no
                # encoding means the bag did not store a definition
                if t.encoding != "ros2msg" and not (t.definition and not t.encoding):
                    continue
                try:
                    parts = msgdefs.split_definition(t.definition, t.msgtype)
                    types: dict[str, Any] = {}
                    for name, text in parts:
                        types.update(get_types_from_msg(text, name))
                    store.register(types)
                except (FtcBagError, TypesysError, ValueError) as exc:
                    self._warn(f"bag '{self.path}': cannot use the stored definition of "
                               f"'{t.msgtype}' (topic '{t.name}'): {exc}")
            base = get_typestore(Stores.ROS2_JAZZY)
            store.register({k: v for k, v in base.fielddefs.items()
                            if k not in store.fielddefs})
            self._typestore = store
        return self._typestore

    def deserialize(self, data: bytes | memoryview, msgtype: str) -> Any:
        """Deserialize CDR bytes of a message of this bag.

        Parameters
        ----------
        data : bytes or memoryview
            CDR bytes with encapsulation header.
        msgtype : str
            ``pkg/msg/Type`` or ``pkg/Type``.

        Returns
        -------
        object
            A rosbags message object.

        Raises
        ------
        FtcBagError
            If the type has no definition, or the bytes do not decode.
        """
        name = msgdefs.normalize_type_name(msgtype)
        store = self.typestore
        if name not in store.fielddefs:
            raise FtcBagError(f"bag '{self.path}': no definition of message type '{msgtype}' "
                              "(not stored in the bag, not a ROS 2 Jazzy type)")
        try:
            return store.deserialize_cdr(data, name)
        except Exception as exc:  # noqa: BLE001 - rosbags raises assorted errors on bad data
            raise FtcBagError(f"bag '{self.path}': {len(data)} bytes do not decode as "
                              f"'{name}' ({type(exc).__name__}: {exc})") from None

    # ---------------------------------------------------------------- closing
    def close(self) -> None:
        """Close the storage files. Idempotent."""
        for mf in self._mcaps:
            mf.fh.close()
        for db in self._dbs:
            db.close()
        self._mcaps, self._dbs = [], []
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None

    def __enter__(self) -> BagReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
