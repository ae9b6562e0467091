"""Read bags: rosbag2 (MCAP or sqlite3 storage, metadata versions 4 to 9), bare ``.mcap`` and
``.db3`` files, and ROS 1 ``.bag`` files, through ``rosbags`` and ``mcap``.

Which library reads what:

* a rosbag2 directory (with ``metadata.yaml``) and ``.db3`` files:
  :class:`rosbags.rosbag2.Reader`;
* a ROS 1 ``.bag`` file: :class:`rosbags.highlevel.AnyReader`. Its messages come out as
  ROS 2 CDR (``Typestore.ros1_to_cdr`` with the ROS 2 ``std_msgs/Header``, as
  ``rosbags-convert`` does), so that the player publishes them and ``ftc observe``
  decodes them like any other;
* MCAP files outside a ``metadata.yaml`` directory (bare files, a bag whose recorder was
  killed before it wrote ``metadata.yaml``), and bags that ``rosbags`` reads wrongly:
  :mod:`mcap` (its seeking reader when a file has a summary, its stream reader when not).

What is kept here is what neither library does:

* the ``talker`` pitfall: when the QoS of ``metadata.yaml`` differ from those of the MCAP
  channels, ``rosbags`` matches no channel and reads 0 messages without an error. The
  QoS are compared when the bag is opened; such a bag is read with ``mcap``, with a
  :class:`BagWarning`;
* a file without summary (the writer was killed) is read up to its last complete chunk,
  in log-time order and with bounded memory (``mcap``'s stream reader yields records in
  file order, and its non-seeking reader sorts the whole file in memory);
* one view over several files (a directory of ``.mcap`` files without
  ``metadata.yaml``), and the errors and warnings, which name the bag.

Messages are deserialized with a ``rosbags`` type store built from the bag's own message
definitions, completed by the ROS 2 Jazzy types.
"""
from __future__ import annotations

import gc
import heapq
import warnings
from contextlib import contextmanager
from dataclasses import dataclass
from itertools import accumulate, islice
from operator import attrgetter, itemgetter
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, NamedTuple

import yaml

from ftc_control.bags import msgdefs
from ftc_control.bags.qos import default_profile, normalize_profiles
from ftc_control.errors import FtcBagError

MCAP_SUFFIX, DB3_SUFFIX, ROS1_SUFFIX = ".mcap", ".db3", ".bag"
_NEVER = 2**63 - 1
_TUPLE = itemgetter(0, 1, 2, 4)  # BagMessage -> (topic, msgtype, log_time_ns, data)


@contextmanager
def gc_paused() -> Iterator[None]:
    """No cyclic garbage collection in the block (reference counting still frees).

    Building a batch keeps tens of thousands of new objects alive (a tuple and the bytes of
    each message), and the collector would walk them again and again: 40 % of a batched read
    here (``bench/bench_ftc_observe.py``). Messages make no reference cycles. Writers of
    whole bags use it too.
    """
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


class BagWarning(UserWarning):
    """Something in a bag is off but the bag can still be read (the message says what)."""


class TopicInfo(NamedTuple):
    """One topic of a bag (unpacks as ``(topic, msgtype, count, qos)``)."""

    topic: str
    msgtype: str
    count: int  # type: ignore[assignment]  # the message count shadows tuple.count
    qos: list[dict[str, Any]]


class BagMessage(NamedTuple):
    """One message of a bag.

    ``publish_time_ns`` is the recorded publish time where the file holds one and the
    library returns it (``mcap``), else the log time (``rosbags`` returns log times only).
    """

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


Warn = Callable[[str], None]


# --------------------------------------------------------------------------- rosbags

def _encoding(msgdef: Any) -> str:
    return {"MSG": "ros2msg", "IDL": "ros2idl"}.get(msgdef.format.name, "")


class _Rosbag2Source:
    """A rosbag2 directory or a ``.db3`` file, read by ``rosbags.rosbag2.Reader``."""

    def __init__(self, path: Path) -> None:
        from rosbags.rosbag2 import Reader, ReaderError

        self.path = path
        self.complete = True
        try:
            self.reader = Reader(path)
            self.reader.open()
        except (ReaderError, OSError) as exc:
            raise FtcBagError(f"bag '{path}': {exc}") from None
        r = self.reader
        self.topics: dict[str, _Topic] = {}
        for c in r.connections:
            t = self.topics.get(c.topic)
            if t is None:
                t = self.topics[c.topic] = _Topic(
                    c.topic, msgdefs.normalize_type_name(c.msgtype), 0,
                    _dump(c.ext.offered_qos_profiles),
                    c.digest or "", c.ext.serialization_format, c.msgdef.data,
                    _encoding(c.msgdef))
            t.count += c.msgcount
        empty = not r.message_count
        self.start = _NEVER if empty else r.start_time
        self.end = 0 if empty else r.end_time - 1  # rosbags' end time is exclusive
        self.distro = r.ros_distro or ""

    def entries(self, wanted: set[str] | None, start_ns: int | None) -> Iterator[BagMessage]:
        conns = [c for c in self.reader.connections if wanted is None or c.topic in wanted]
        if not conns:
            return  # rosbags reads every connection when given none
        types = {t.name: t.msgtype for t in self.topics.values()}
        for c, log, data in self.reader.messages(conns, start=start_ns):
            yield BagMessage(c.topic, types[c.topic], log, log, data)

    def batches(self, wanted: set[str] | None, size: int, start_ns: int | None,
                stop_ns: int | None
                ) -> Iterator[tuple[list[str], tuple[int, ...], tuple[bytes, ...]]]:
        """``(topics, log times, data)`` of up to ``size`` messages at a time, straight from
        rosbags' reader (no object per message: see :meth:`BagReader.batches`)."""
        conns = [c for c in self.reader.connections if wanted is None or c.topic in wanted]
        if not conns:
            return
        it = self.reader.messages(conns, start=start_ns, stop=stop_ns)
        while True:
            with gc_paused():
                chunk = list(islice(it, size))
                if not chunk:
                    return
                cs, logs, datas = zip(*chunk)
                topics = [c.topic for c in cs]
            yield topics, logs, datas

    def close(self) -> None:
        if self.reader.is_open:
            self.reader.close()


def _dump(profiles: list[Any]) -> list[dict[str, Any]]:
    from rosbags.rosbag2.metadata import dump_qos_v9

    return [dict(p) for p in dump_qos_v9(profiles)]


class _Ros1Source:
    """A ROS 1 ``.bag`` file, read by ``rosbags.highlevel.AnyReader``, as ROS 2 CDR."""

    def __init__(self, path: Path, warn: Warn) -> None:
        from rosbags.highlevel import AnyReader, AnyReaderError
        from rosbags.typesys import Stores, get_typestore

        self.path = path
        self.complete = True
        self.distro = "ros1"
        try:
            self.reader = AnyReader([path])
            self.reader.open()
        except (AnyReaderError, OSError) as exc:
            raise FtcBagError(f"bag '{path}': not a readable ROS 1 bag ({exc})") from None
        r = self.reader
        # ROS 1 types with ROS 2's Header (no seq): what ros1_to_cdr needs for ROS 2 bytes
        self.store = get_typestore(Stores.EMPTY)
        self.store.register({**r.typestore.fielddefs, "std_msgs/msg/Header": get_typestore(
            Stores.ROS2_JAZZY).fielddefs["std_msgs/msg/Header"]})
        self.topics = {}
        for c in r.connections:
            t = self.topics.get(c.topic)
            if t is None:
                try:
                    text = self.store.generate_msgdef(c.msgtype, ros_version=2)[0]
                    hash_ = self.store.hash_rihs01(c.msgtype)
                except Exception as exc:  # noqa: BLE001 - rosbags raises assorted errors
                    warn(f"bag '{path}': no ROS 2 definition of '{c.msgtype}' ({exc})")
                    text, hash_ = "", ""
                latched = bool(getattr(c.ext, "latching", 0))
                t = self.topics[c.topic] = _Topic(
                    c.topic, msgdefs.normalize_type_name(c.msgtype), 0,
                    [default_profile(transient_local=latched)], hash_, "cdr", text,
                    "ros2msg" if text else "")
            t.count += c.msgcount
        empty = not r.message_count
        self.start = _NEVER if empty else r.start_time
        self.end = 0 if empty else r.end_time - 1

    def entries(self, wanted: set[str] | None, start_ns: int | None) -> Iterator[BagMessage]:
        conns = [c for c in self.reader.connections if wanted is None or c.topic in wanted]
        if not conns:
            return
        to_cdr = self.store.ros1_to_cdr
        for c, log, raw in self.reader.messages(conns, start=start_ns):
            try:
                data = bytes(to_cdr(raw, c.msgtype))
            except Exception as exc:  # noqa: BLE001 - rosbags raises assorted errors
                raise FtcBagError(f"bag '{self.path}': a '{c.msgtype}' message on {c.topic} at "
                                  f"{log} ns does not convert to ROS 2 ({exc})") from None
            yield BagMessage(c.topic, self.topics[c.topic].msgtype, log, log, data)

    def close(self) -> None:
        if self.reader.stack is not None:
            self.reader.close()


# --------------------------------------------------------------------------- mcap

def _is_mcap(path: Path) -> bool:
    """Whether the file starts with the MCAP magic (checked by mcap)."""
    from mcap.data_stream import ReadDataStream
    from mcap.stream_reader import read_magic

    try:
        with open(path, "rb") as fh:
            read_magic(ReadDataStream(fh))
    except OSError as exc:
        raise FtcBagError(f"bag file '{path}': cannot open it ({exc.strerror})") from None
    except Exception:  # noqa: BLE001 - mcap raises assorted errors on other files
        return False
    return True


class _McapSource:
    """One MCAP file, read by the ``mcap`` library (seeking with a summary, else streaming)."""

    def __init__(self, path: Path, warn: Warn) -> None:
        from mcap.reader import make_reader

        self.path = path
        self.complete = True
        self.distro = ""
        if not _is_mcap(path):
            raise FtcBagError(f"bag file '{path}': not an MCAP file (expected the MCAP magic "
                              "bytes at its start)")
        self.fh = open(path, "rb")
        self.topics: dict[str, _Topic] = {}
        self._cid: dict[int, str] = {}
        self.reader = make_reader(self.fh)
        try:
            summary = self.reader.get_summary()
        except Exception:  # noqa: BLE001 - a cut or damaged end: no usable summary
            summary = None
        stats = None if summary is None else summary.statistics
        if stats is not None and (summary.chunk_indexes or not stats.message_count):
            for cid, ch in summary.channels.items():
                schema = summary.schemas.get(ch.schema_id)
                self._add_channel(cid, ch, schema, stats.channel_message_counts.get(cid, 0))
            self.start = stats.message_start_time if stats.message_count else _NEVER
            self.end = stats.message_end_time if stats.message_count else 0
            self._spans: list[tuple[int, int]] | None = None
        else:
            self._scan(warn)

    def _add_channel(self, cid: int, ch: Any, schema: Any, count: int) -> None:
        self._cid[cid] = ch.topic
        t = self.topics.get(ch.topic)
        if t is None:
            name = schema.name if schema is not None else "unknown/msg/Unknown"
            t = self.topics[ch.topic] = _Topic(
                ch.topic, msgdefs.normalize_type_name(name), 0,
                normalize_profiles(ch.metadata.get("offered_qos_profiles", ""),
                                   f"{self.path}, channel {ch.topic}"),
                ch.metadata.get("topic_type_hash", ""), ch.message_encoding,
                "" if schema is None else schema.data.decode("utf-8", "replace"),
                "" if schema is None else schema.encoding)
        t.count += count

    def _units(self) -> Iterator[list[Any]]:
        """Records in file order, a chunk's as one list, up to the first cut or damage.

        Sets ``self.complete`` (the data section ended with its data-end record).
        """
        from mcap.records import Chunk, DataEnd, Footer
        from mcap.stream_reader import StreamReader, breakup_chunk

        self.complete = False
        with open(self.path, "rb") as fh:
            records = StreamReader(fh, emit_chunks=True).records
            while True:
                try:
                    rec = next(records)
                    if isinstance(rec, Chunk):
                        if not rec.compression and len(rec.data) != rec.uncompressed_size:
                            return  # cut inside the chunk
                        unit = breakup_chunk(rec, validate_crc=True)
                    else:
                        unit = [rec]
                except Exception:  # noqa: BLE001 - a cut or damaged record ends the readable part
                    return
                if isinstance(rec, (DataEnd, Footer)):
                    self.complete = True
                    return
                yield unit

    def _scan(self, warn: Warn) -> None:
        """Topics, counts and the log-time span of each message unit, by a first pass."""
        from mcap.records import Channel, Message, Schema

        schemas: dict[int, Any] = {}
        counts: dict[int, int] = {}
        spans: list[tuple[int, int]] = []
        for unit in self._units():
            times = []
            for rec in unit:
                if isinstance(rec, Schema):
                    schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    if rec.id not in self._cid:
                        self._add_channel(rec.id, rec, schemas.get(rec.schema_id), 0)
                elif isinstance(rec, Message):
                    counts[rec.channel_id] = counts.get(rec.channel_id, 0) + 1
                    times.append(rec.log_time)
            if times:
                spans.append((min(times), max(times)))
        for cid, n in counts.items():
            if cid in self._cid:
                self.topics[self._cid[cid]].count += n
        self._spans = spans
        self.start = min((s for s, _ in spans), default=_NEVER)
        self.end = max((e for _, e in spans), default=0)
        n = sum(counts.values())
        if not self.complete:
            warn(f"bag file '{self.path}' is truncated (no summary: the writer did not finish, "
                 f"e.g. it was killed); reading the {n} messages of its {len(spans)} complete "
                 "chunks")
        else:
            warn(f"bag file '{self.path}' has no usable summary; read all {n} messages by a scan")

    def entries(self, wanted: set[str] | None, start_ns: int | None) -> Iterator[BagMessage]:
        types = {t.name: t.msgtype for t in self.topics.values()}
        if self._spans is None:  # the summary indexes the chunks: mcap's seeking reader
            if wanted is not None and not wanted:
                return
            for _, ch, m in self.reader.iter_messages(
                    topics=None if wanted is None else sorted(wanted), starting_at=start_ns,
                    log_time_order=True):
                yield BagMessage(ch.topic, types[ch.topic], m.log_time, m.publish_time,
                                 bytes(m.data))
            return
        yield from self._scanned_entries(wanted, start_ns, types)

    def _scanned_entries(self, wanted: set[str] | None, start_ns: int | None,
                         types: dict[str, str]) -> Iterator[BagMessage]:
        """Messages of a file without summary in log-time order, one group at a time.

        A group ends before unit i when every later unit starts at or after the end of
        every earlier one, so sorting within groups sorts the file.
        """
        from mcap.records import Message

        spans = self._spans or []
        later = list(accumulate((s for s, _ in reversed(spans)), min))[::-1] + [_NEVER]
        lo = -1 if start_ns is None else start_ns
        group: list[BagMessage] = []
        seen_end = -1
        i = 0
        for unit in self._units():
            msgs = [r for r in unit if isinstance(r, Message)]
            if not msgs:
                continue
            if i == len(spans):
                break  # the file grew after the first pass
            if group and seen_end <= later[i]:
                group.sort(key=attrgetter("log_time_ns"))
                yield from group
                group = []
            seen_end = max(seen_end, spans[i][1])
            i += 1
            for m in msgs:
                topic = self._cid.get(m.channel_id)
                if topic is None or m.log_time < lo or (
                        wanted is not None and topic not in wanted):
                    continue
                group.append(BagMessage(topic, types[topic], m.log_time, m.publish_time,
                                        bytes(m.data)))
        group.sort(key=attrgetter("log_time_ns"))
        yield from group

    def close(self) -> None:
        self.fh.close()


# --------------------------------------------------------------------------- the bag

def _load_metadata(path: Path) -> dict[str, Any]:
    """The ``rosbag2_bagfile_information`` of a metadata.yaml, checked enough to name errors."""
    try:
        doc = yaml.safe_load(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise FtcBagError(f"'{path}': cannot read it ({exc.strerror})") from None
    except yaml.YAMLError as exc:
        raise FtcBagError(f"'{path}': not valid YAML ({exc})") from None
    info = doc.get("rosbag2_bagfile_information") if isinstance(doc, dict) else None
    if not isinstance(info, dict):
        raise FtcBagError(f"'{path}': expected a mapping 'rosbag2_bagfile_information'")
    version = info.get("version")
    if not isinstance(version, int) or not 1 <= version <= 9:
        raise FtcBagError(f"'{path}': metadata version {version!r} is not supported "
                          "(expected 1 to 9)")
    storage = info.get("storage_identifier")
    if storage not in ("mcap", "sqlite3"):
        raise FtcBagError(f"bag '{path.parent}': storage '{storage}' is not supported "
                          "(expected mcap or sqlite3)")
    return info


def _file_order(path: Path) -> tuple[int, str]:
    tail = path.name.split(".")[0].rsplit("_", 1)[-1]
    return (int(tail) if tail.isdigit() else -1, path.name)


class BagReader:
    """Read a bag (rosbag2 directory or file, or ROS 1 ``.bag``).

    Parameters
    ----------
    path : str or Path
        A rosbag2 bag directory (``metadata.yaml`` with MCAP or sqlite3 files; or, when
        metadata.yaml is missing, the ``.mcap`` / ``.db3`` files in it), a single
        ``.mcap`` / ``.db3`` file, or a ROS 1 ``.bag`` file.

    Attributes
    ----------
    path : Path
    storage : str
        ``'mcap'``, ``'sqlite3'`` or ``'rosbag1'``.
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
        self.storage = ""
        self.files: list[Path] = []
        self._sources: list[Any] = []
        self._topics: dict[str, _Topic] = {}
        self._distro = ""
        self._typestore: Any = None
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
            self.files = [p]
            self._sources = [self._file_source(p)]
        elif (p / "metadata.yaml").is_file():
            self._open_rosbag2(p)
        else:
            mcaps = sorted(p.glob(f"*{MCAP_SUFFIX}"), key=_file_order)
            dbs = sorted(p.glob(f"*{DB3_SUFFIX}"), key=_file_order)
            if not mcaps and not dbs:
                raise FtcBagError(f"bag '{p}': not a bag (no metadata.yaml, no .mcap or .db3 "
                                  "file in it)")
            self.files = mcaps or dbs
            self._sources = [self._file_source(f) for f in self.files]
            if not all(s.complete for s in self._sources):
                self._warn(f"bag '{p}' has no metadata.yaml and truncated files: it was not "
                           "closed (writer killed?); see docs/bags.md to recover it")
        for s in self._sources:
            for t in s.topics.values():
                have = self._topics.get(t.name)
                if have is None:
                    self._topics[t.name] = _Topic(**vars(t))
                else:
                    have.count += t.count
        self._distro = self._distro or next((s.distro for s in self._sources if s.distro), "")

    def _file_source(self, f: Path) -> Any:
        if f.suffix == ROS1_SUFFIX:
            self.storage = "rosbag1"
            return _Ros1Source(f, self._warn)
        if f.suffix == DB3_SUFFIX:
            self.storage = "sqlite3"
            try:
                return _Rosbag2Source(f)
            except FtcBagError as exc:
                raise FtcBagError(f"bag file '{f}': not a readable sqlite3 database "
                                  f"({str(exc).split(': ', 1)[-1]})") from None
        if f.suffix != MCAP_SUFFIX and not _is_mcap(f):
            raise FtcBagError(f"bag file '{f}': expected a .mcap, .db3 or ROS 1 .bag file")
        self.storage = "mcap"
        return _McapSource(f, self._warn)

    def _open_rosbag2(self, p: Path) -> None:
        info = _load_metadata(p / "metadata.yaml")
        self.version = int(info["version"])
        self.storage = str(info["storage_identifier"])
        self._distro = str(info.get("ros_distro", "") or "")
        names = [p / Path(str(x)).name for x in info.get("relative_file_paths") or []]
        self.files = names
        if missing := [str(x) for x in names if not x.is_file()]:
            raise FtcBagError(f"bag '{p}': files listed in metadata.yaml are missing: {missing}")
        src = _Rosbag2Source(p)
        self._sources = [src]
        compressed = str(info.get("compression_mode", "") or "").lower() == "file"
        if self.storage != "mcap" or compressed:
            return
        differ = self._qos_differ(src, names)
        if differ:
            self._warn(f"bag '{p}': offered_qos_profiles in metadata.yaml differ from those of "
                       f"the MCAP channels for {differ} (rosbags reads 0 messages from such a bag "
                       "directory); reading the MCAP files with the mcap library instead")
            src.close()
            self._sources = [_McapSource(f, self._warn) for f in names]
            for name, t in src.topics.items():  # topics metadata.yaml lists but no file has
                if not any(name in s.topics for s in self._sources):
                    self._sources[0].topics[name] = _Topic(**{**vars(t), "count": 0})

    @staticmethod
    def _qos_differ(src: _Rosbag2Source, files: list[Path]) -> list[str]:
        """Topics of metadata.yaml whose QoS no MCAP channel of that topic has.

        ``rosbags`` pairs the two by topic, type and QoS; an unpaired topic yields no
        messages. Compared in the version-9 form, after ``rosbags``' own parsing.
        """
        from mcap.reader import make_reader

        channels: dict[str, list[list[dict[str, Any]]]] = {}
        for f in files:
            try:
                with open(f, "rb") as fh:
                    summary = make_reader(fh).get_summary()
            except Exception:  # noqa: BLE001 - rosbags has read the file: nothing to compare
                return []
            for ch in (summary.channels.values() if summary else ()):
                channels.setdefault(ch.topic, []).append(normalize_profiles(
                    ch.metadata.get("offered_qos_profiles", ""), f"{f}, channel {ch.topic}"))
        return sorted(t.name for t in src.topics.values()
                      if t.name in channels and t.qos not in channels[t.name])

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
        return self._distro

    @property
    def message_count(self) -> int:
        """Number of messages in the bag."""
        return sum(t.count for t in self._topics.values())

    @property
    def start_ns(self) -> int:
        """Log time of the first message (ns); 0 for an empty bag."""
        return min((s.start for s in self._sources if s.start <= s.end), default=0)

    @property
    def end_ns(self) -> int:
        """Log time of the last message (ns); 0 for an empty bag."""
        return max((s.end for s in self._sources if s.start <= s.end), default=0)

    @property
    def duration_s(self) -> float:
        """``end_ns - start_ns`` in seconds."""
        return (self.end_ns - self.start_ns) / 1e9

    @property
    def complete(self) -> bool:
        """False if a storage file was truncated (read up to its last complete chunk)."""
        return all(s.complete for s in self._sources)

    @property
    def size_bytes(self) -> int:
        """Total size of the storage files."""
        return sum(f.stat().st_size for f in self.files if f.exists())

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
        yield from map(_TUPLE, self.entries(topics, start_ns))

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
        streams = [s.entries(wanted, start_ns) for s in self._sources]
        if len(streams) == 1:
            yield from streams[0]
        else:
            yield from heapq.merge(*streams, key=attrgetter("log_time_ns"))

    @property
    def spans_by_time(self) -> bool:
        """Whether :meth:`batches` reads a span of log time without the rest of the bag (one
        rosbag2 storage file, read through its chunk index)."""
        return len(self._sources) == 1 and isinstance(self._sources[0], _Rosbag2Source)

    def batches(self, topics: Iterable[str] | None = None, size: int = 50_000, *,
                start_ns: int | None = None, stop_ns: int | None = None
                ) -> Iterator[tuple[list[str], tuple[int, ...], tuple[bytes, ...]]]:
        """The messages of :meth:`messages` in batches: ``(topics, log times, data)`` of up
        to ``size`` messages each, in log-time order, ``start_ns <= log time < stop_ns``.

        For reading whole topics into arrays (``ftc observe``): a bag of one rosbag2 storage
        file hands rosbags' messages on in batches, without an object per message, which
        brings the read close to rosbags' own loop (``bench/bench_ftc_observe.py``); other
        bags go through :meth:`entries`.
        """
        wanted = None if topics is None else set(topics)
        if self.spans_by_time:
            source = self._sources[0]
            assert isinstance(source, _Rosbag2Source)
            yield from source.batches(wanted, size, start_ns, stop_ns)
            return
        it = (m for m in self.entries(wanted, start_ns)
              if stop_ns is None or m.log_time_ns < stop_ns)
        while True:
            with gc_paused():
                chunk = list(islice(it, size))
                if not chunk:
                    return
                batch = ([m.topic for m in chunk], tuple(m.log_time_ns for m in chunk),
                         tuple(m.data for m in chunk))
            yield batch

    # ---------------------------------------------------------------- decoding
    @property
    def typestore(self) -> Any:
        """The rosbags type store: the bag's own definitions, then ROS 2 Jazzy's."""
        if self._typestore is None:
            self._typestore = msgdefs.store_of(
                ((t.msgtype, t.encoding, t.definition) for t in self._topics.values()),
                lambda m: self._warn(f"bag '{self.path}': {m}"))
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
        for s in self._sources:
            s.close()
        self._sources = []

    def __enter__(self) -> BagReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
