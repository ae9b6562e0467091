"""Write rosbag2 bags with MCAP storage (metadata version 9), through the ``mcap`` writer.

A bag is a directory ``NAME/`` holding ``NAME_0.mcap`` (``NAME_1.mcap`` ... when
split) and, once the bag is closed, ``metadata.yaml``. Each MCAP file has the
``ros2`` profile, one ``ros2msg`` schema per message type and one ``cdr`` channel per
topic whose metadata holds the offered QoS profiles and the type hash, as rosbag2's
MCAP storage plugin writes them.

The records, chunks, indexes and summary are :class:`mcap.writer.Writer`'s. It is
used rather than ``rosbags.rosbag2.Writer`` because that one has no chunk size, no
flush and no split, writes no type hash into the channels and no publish time, and
puts the schemas and channels inside its first chunk. What is kept here is what
neither library does:

* time-bounded chunks: the open chunk is written when it spans ``chunk_duration_s``
  of log time, or on :meth:`BagWriter.flush` (the recorder calls it once a second),
  so that a process killed while writing loses only the open chunk;
* a file object that hands every write to the operating system at once
  (:class:`_DirectFile`), so that a written chunk and its message indexes never wait
  in a user-space buffer;
* splitting into several files, and ``metadata.yaml`` (``rosbags`` writes it only for
  its own storage writer).

:class:`OfflineBagWriter` writes a bag from data at hand (``ftc observe``) with
``rosbags.rosbag2.Writer`` instead, which is faster per message and needs none of that.
"""
from __future__ import annotations

import os
from pathlib import Path
from types import TracebackType
from typing import Any, Sequence

import numpy as np
import yaml

from ftc_control import __version__
from ftc_control.bags import msgdefs
from ftc_control.bags.qos import default_profile, dump_profiles, normalize_profiles
from ftc_control.bags.reader import gc_paused
from ftc_control.errors import FtcBagError, FtcParameterError

#: Library string written into each MCAP header.
LIBRARY = f"ftc_control {__version__} bag writer"
#: Default chunk size in bytes (that of rosbag2's MCAP plugin).
DEFAULT_CHUNK_SIZE = 768 * 1024
_NEVER = 2**63 - 1


class _DirectFile:
    """The binary file object the mcap writer writes to: each write reaches the OS at once.

    A buffered file would keep the tail of a chunk's message indexes in user space,
    and a killed process would leave a cut record after its last chunk.
    """

    def __init__(self, path: Path, fsync: bool) -> None:
        self.fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        self.pos = 0
        self.fsync = fsync

    def write(self, data: bytes | bytearray | memoryview) -> int:
        view = memoryview(data)
        while view:
            view = view[os.write(self.fd, view):]
        self.pos += len(data)
        return len(data)

    def tell(self) -> int:
        return self.pos

    def flush(self) -> None:  # the mcap writer calls it after each flushed chunk
        if self.fsync:
            os.fsync(self.fd)

    def close(self) -> None:
        os.fsync(self.fd)
        os.close(self.fd)


class _Topic:
    __slots__ = ("name", "msgtype", "qos", "type_hash", "definition", "channel", "count")

    def __init__(self, name: str, msgtype: str, qos: list[dict[str, Any]], type_hash: str,
                 definition: str) -> None:
        self.name = name
        self.msgtype = msgtype
        self.qos = qos
        self.type_hash = type_hash
        self.definition = definition
        self.channel = 0
        self.count = 0


class _File:
    __slots__ = ("path", "start", "end", "count")

    def __init__(self, path: Path) -> None:
        self.path = path
        self.start = _NEVER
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
        Chunk compression. The ``compression_*`` fields of metadata.yaml stay empty,
        as rosbag2 writes them for MCAP chunk compression.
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
        self._split_ns = _NEVER if split_duration_s is None else int(split_duration_s * 1e9)
        self._chunk_ns = _NEVER if chunk_duration_s is None else int(chunk_duration_s * 1e9)
        self._fsync = fsync
        try:
            self.path.mkdir(parents=True, exist_ok=False)
        except FileExistsError:
            raise FtcBagError(f"bag '{self.path}' exists already; refusing to overwrite it "
                              "(choose a new output directory)") from None
        except OSError as exc:
            raise FtcBagError(f"bag '{self.path}': cannot create the directory "
                              f"({exc.strerror})") from None
        self._topics: dict[str, _Topic] = {}
        self._schemas: dict[str, int] = {}  # msgtype -> schema id in the open file
        self._files: list[_File] = []
        self._closed = False
        self._mcap: Any = None
        self._out: _DirectFile | None = None
        self._start = _NEVER
        self._end = 0
        self._count = 0
        self._open_file()

    # ------------------------------------------------------------------ files
    def _open_file(self) -> None:
        from mcap.writer import CompressionType, Writer

        path = self.path / f"{self.path.name}_{len(self._files)}.mcap"
        try:
            self._out = _DirectFile(path, self._fsync)
        except OSError as exc:
            raise FtcBagError(f"bag file '{path}': cannot create it ({exc.strerror})") from None
        self._files.append(_File(path))
        self._file = self._files[-1]
        self._mcap = Writer(self._out, chunk_size=self.chunk_size,  # type: ignore[arg-type]
                            compression=CompressionType.ZSTD if self.compression
                            else CompressionType.NONE)
        self._mcap.start(profile="ros2", library=LIBRARY)
        self._schemas = {}
        for topic in self._topics.values():
            self._register(topic)
        self._chunk_deadline = _NEVER   # log time at which the open chunk is written
        self._split_deadline = _NEVER

    def _register(self, topic: _Topic) -> None:
        sid = self._schemas.get(topic.msgtype)
        if sid is None:
            sid = self._schemas[topic.msgtype] = self._mcap.register_schema(
                topic.msgtype, "ros2msg", topic.definition.encode("utf-8"))
        topic.channel = self._mcap.register_channel(
            topic.name, "cdr", sid, {"offered_qos_profiles": dump_profiles(topic.qos),
                                     "topic_type_hash": topic.type_hash})

    def _finish_file(self) -> None:
        assert self._out is not None
        # rosbag2 closes each file with a "rosbag2" metadata record of the bag so far
        self._mcap.add_metadata("rosbag2", {"serialized_metadata": yaml.safe_dump(
            self._metadata()["rosbag2_bagfile_information"], sort_keys=False)})
        self._mcap.finish()
        self._out.close()
        self._out = None

    def _rotate(self) -> None:
        self._finish_file()
        self._open_file()

    # ------------------------------------------------------------------ API
    def add_topic(self, topic: str, msgtype: str, *,
                  qos: list[dict[str, Any]] | str | None = None,
                  type_hash: str | None = None, definition: str | None = None) -> int:
        """Declare a topic (its schema and channel go into the open chunk).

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
            ``RIHS01_...``; computed by the rosbags type store if ``None``.
        definition : str, optional
            Complete ros2msg definition; generated by the rosbags type store (with
            the installed ``.msg`` files) if ``None``.

        Returns
        -------
        int
            The MCAP channel id in the open file.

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
            return have.channel
        profiles = ([default_profile()] if qos is None
                    else normalize_profiles(qos, f"QoS of topic '{topic}'"))
        entry = _Topic(topic, name, profiles,
                       msgdefs.type_hash(name) if type_hash is None else type_hash,
                       msgdefs.message_definition(name) if definition is None else definition)
        self._register(entry)
        self._topics[topic] = entry
        return entry.channel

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
        if self._out is None:
            self._check_open()
        if log_time_ns >= self._split_deadline:
            self._rotate()
        file = self._file
        if not file.count:
            self._split_deadline = log_time_ns + self._split_ns
        if self._chunk_deadline == _NEVER:
            self._chunk_deadline = log_time_ns + self._chunk_ns
        self._mcap.add_message(t.channel, log_time_ns, data,
                               log_time_ns if publish_time_ns is None else publish_time_ns,
                               sequence)
        t.count += 1
        file.count += 1
        if log_time_ns < file.start:
            file.start = log_time_ns
        if log_time_ns > file.end:
            file.end = log_time_ns
        self._count += 1
        if log_time_ns >= self._chunk_deadline:
            self.flush()
        elif self.split_size is not None and self._file_size() >= self.split_size:
            self._rotate()

    def write_rows(self, topics: Sequence[str], log_time_ns: np.ndarray,
                   rows: Sequence[np.ndarray]) -> None:
        """Append one message per topic per sample, sample by sample.

        Message ``k`` of ``topics[i]`` is row ``k`` of the byte matrix ``rows[i]``, logged at
        ``log_time_ns[k]``; the messages of a sample follow each other in the order of
        ``topics`` (the order a live graph publishes them). The bag is the one :meth:`write`
        per message gives (chunk and split bounds are checked once per sample, before and
        after its messages, so a chunk may end one sample later): this is the path of
        whole simulations, where the per-message work of :meth:`write` would cost about as
        much as the mcap writer itself.

        Parameters
        ----------
        topics : sequence of str, length m
            Topics declared with :meth:`add_topic`.
        log_time_ns : numpy.ndarray of int64, shape (K,)
            Nondecreasing log times.
        rows : sequence of m numpy.ndarray of uint8, shape (K, size_i)
            The serialized messages (CDR with the encapsulation header), one per row.

        Raises
        ------
        FtcBagError
            A topic not added, rows that do not match the log times, a closed writer.
        """
        self._check_open()
        missing = [t for t in topics if t not in self._topics]
        if missing:
            raise FtcBagError(f"bag '{self.path}': topics {missing} were not added "
                              "(call add_topic first)")
        k_n = int(np.asarray(log_time_ns).shape[0])
        for topic, block in zip(topics, rows):
            if block.ndim != 2 or block.shape[0] != k_n or block.dtype != np.uint8:
                raise FtcBagError(f"bag '{self.path}': messages of '{topic}': expected a "
                                  f"uint8 matrix of {k_n} rows, got {block.dtype} "
                                  f"{block.shape}")
        entries = [self._topics[t] for t in topics]
        with gc_paused():
            blobs = []
            for block in rows:
                data = np.ascontiguousarray(block).tobytes()
                size = block.shape[1]
                blobs.append([data[i:i + size] for i in range(0, len(data), size)])
            self._write_samples(entries, log_time_ns, blobs)

    def _write_samples(self, entries: list[_Topic], log_time_ns: np.ndarray,
                       blobs: list[list[bytes]]) -> None:
        k_n = len(blobs[0]) if blobs else 0
        add = self._mcap.add_message
        channels = [e.channel for e in entries]
        m = len(entries)
        for k, t in enumerate(np.asarray(log_time_ns, dtype=np.int64).tolist()):
            if t >= self._split_deadline:
                self._rotate()
                add = self._mcap.add_message
                channels = [e.channel for e in entries]
            file = self._file
            if not file.count:
                self._split_deadline = t + self._split_ns
            if self._chunk_deadline == _NEVER:
                self._chunk_deadline = t + self._chunk_ns
            for ch, msgs in zip(channels, blobs):
                add(ch, t, msgs[k], t, 0)
            file.count += m
            if t < file.start:
                file.start = t
            if t > file.end:
                file.end = t
            if t >= self._chunk_deadline:
                self.flush()
            elif self.split_size is not None and self._file_size() >= self.split_size:
                self._rotate()
        for e in entries:
            e.count += k_n
        self._count += m * k_n

    def flush(self) -> None:
        """Write the open chunk now (so that a crash cannot lose it)."""
        self._check_open()
        self._mcap.flush()
        self._chunk_deadline = _NEVER
        if self.split_size is not None and self._file_size() >= self.split_size:
            self._rotate()

    def _file_size(self) -> int:
        return 0 if self._out is None else self._out.pos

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
        files = [{"path": f.path.name,
                  "starting_time": {"nanoseconds_since_epoch": f.start if f.count else 0},
                  "duration": {"nanoseconds": f.end - f.start if f.count else 0},
                  "message_count": f.count} for f in self._files]
        start = min((f.start for f in self._files if f.count), default=0)
        end = max((f.end for f in self._files if f.count), default=0)
        return {"rosbag2_bagfile_information": {
            "version": 9,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": end - start},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": self._count,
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
        if self._out is not None:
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


class OfflineBagWriter:
    """Write a whole bag from data at hand (``ftc sim``, ``ftc observe``) with ``rosbags``' writer.

    A rosbag2 directory with MCAP storage and metadata version 9, like :class:`BagWriter`'s,
    written by :class:`rosbags.rosbag2.Writer`: per message about 1.2 to 1.5 times as fast as
    the ``mcap`` writer here (``bench/bench_ftc_observe.py``), which is what ``ftc observe``'s
    throughput rests on. It lacks what only a live recording needs: no chunk bound in time
    (a run that fails removes its bag), no split, no publish time (= log time), and the type
    hash is in metadata.yaml only (rosbags writes none into the channels).

    Parameters
    ----------
    path : str or Path
        Bag directory to create; it must not exist.
    compression : {None, 'none', 'zstd'}
        Chunk compression.

    Raises
    ------
    FtcBagError
        If ``path`` exists or cannot be created.
    """

    def __init__(self, path: str | Path, *, compression: str | None = None) -> None:
        from rosbags.rosbag2 import StoragePlugin, Writer, WriterError
        from rosbags.rosbag2.enums import CompressionFormat, CompressionMode

        if compression not in (None, "none", "zstd"):
            raise FtcParameterError("compression", f"expected None, 'none' or 'zstd', got "
                                                   f"{compression!r}")
        self.path = Path(path)
        if self.path.exists():
            raise FtcBagError(f"bag '{self.path}' exists already; refusing to overwrite it "
                              "(choose a new output directory)")
        self._writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        if compression == "zstd":
            self._writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._writer.open()
        except (WriterError, OSError) as exc:
            raise FtcBagError(f"bag '{self.path}': cannot create it ({exc})") from None
        self._conns: dict[str, Any] = {}
        self._closed = False

    def add_topic(self, topic: str, msgtype: str, *,
                  qos: list[dict[str, Any]] | str | None = None) -> None:
        """Declare a topic (see :meth:`BagWriter.add_topic`).

        Raises
        ------
        FtcBagError
            If the type is unknown.
        """
        from rosbags.rosbag2.metadata import parse_qos

        name = msgdefs.normalize_type_name(msgtype)
        profiles = ([default_profile()] if qos is None
                    else normalize_profiles(qos, f"QoS of topic '{topic}'"))
        self._conns[topic] = self._writer.add_connection(
            topic, name, msgdef=msgdefs.message_definition(name), rihs01=msgdefs.type_hash(name),
            offered_qos_profiles=parse_qos(profiles))  # type: ignore[arg-type]

    def write(self, topic: str, log_time_ns: int, data: bytes | memoryview) -> None:
        """Append one serialized message (CDR with its encapsulation header)."""
        self._writer.write(self._conns[topic], log_time_ns, data)

    def close(self) -> None:
        """Finalize the bag (summary, metadata.yaml). Idempotent."""
        if not self._closed:
            self._closed = True
            self._writer.close()

    def __enter__(self) -> OfflineBagWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()
