"""The project's one bag writer: rosbag2 (ROS 2 Jazzy) MCAP bags.

A bag written by :class:`BagWriter` is laid out as ``ros2 bag record -s mcap`` lays it out in
Jazzy, so that ``ros2 bag play``/``info``, Foxglove Studio, PlotJuggler, ``rosbags`` and the
``mcap`` tools open it without help::

    <path>/                      the bag directory (refused if it exists, unless overwrite=True)
      metadata.yaml              rosbag2_bagfile_information, version 9, ros_distro jazzy
      <basename>_0.mcap          MCAP, profile "ros2"

The MCAP records are written by ``mcap.writer.Writer`` (mcap 1.6.0): one Schema record per message
type (encoding ``ros2msg``, the text built by :func:`quadsim.bags.schemas.message_definition` exactly
as rosbag2's MCAP plugin builds it), one Channel per topic (message encoding ``cdr``, metadata
``offered_qos_profiles`` -- the QoS list as YAML text -- and ``topic_type_hash`` -- the RIHS01
hash), both inside the chunk that is open when the topic is added; the messages in
zstd-compressed chunks each followed by its Message Index records; the ``rosbag2`` Metadata record
(``serialized_metadata``: the same YAML as ``metadata.yaml`` without its top key, as the Jazzy
plugin's ``update_metadata`` writes it) and a summary section: Schemas, Channels, Statistics,
Chunk Indexes, Metadata Indexes and Summary Offsets, with the chunk CRCs, the summary CRC and the
data-section CRC filled in (rosbag2 leaves the last two 0; readers verify them when non-zero).
This module decides what goes in them and when a chunk ends (by the size of its messages or
their span of log time, below): mcap's writer alone ends a chunk by size only.

Differences from ``ros2 bag record``, all allowed by the formats: MCAP message ``sequence``
numbers count per channel from 1 (Jazzy's recorder writes 0, "not used"), and message payloads
are cut to their true CDR length with zeroed padding (see :mod:`quadsim.bags.schemas` for the
``serialize_message`` length bug this repairs).

Crash safety: the file is unbuffered and mcap's writer hands each finished chunk to it in one
write (its Message Index records in the next), so a crash of the process loses at most the
pending chunk: ``chunk_size`` bytes of Message records (default 256 KiB, about 0.2 s of the
simulation's 1 kHz topic mix) or ``chunk_interval_ns`` of log time (default 1 s), whichever comes
first. :class:`quadsim.bags.reader.BagReader` reads such a truncated bag (no summary, no ``metadata.yaml``) by
scanning it (``recovered`` is then true).

Byte-equal bags: the same messages give the same file, in any process (no clock, no random, no
host name goes into it; zstd is deterministic).

Times: ``log_time = publish_time = stamp_ns`` (ns, the simulation clock). Not thread-safe.
"""

from __future__ import annotations

import contextlib
import errno
import operator
import os
import re
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from mcap.exceptions import UnsupportedCompressionError
from mcap.writer import CompressionType, IndexType, Writer
from rclpy.serialization import serialize_message

from quadsim.bags import schemas
from quadsim.bags.format import (
    DEFAULT_CHUNK_SIZE,
    METADATA_VERSION,
    RELIABLE_KEEP_LAST_10_VOLATILE,
    ROS_DISTRO,
    U64_MAX,
    BagClosedError,
    BagExistsError,
    BagPathError,
    BagWriteError,
    MessageTypeError,
    QosProfile,
    TopicError,
    dump_yaml,
    qos_profiles_yaml,
)

__all__ = ["BagWriter"]

_LIBRARY = "quadsim.bag (rosbag2 jazzy mcap layout)"

# --------------------------------------------------------------------------------------------
# Writer
# --------------------------------------------------------------------------------------------

_NEVER = 1 << 62
"""The ``chunk_size`` handed to mcap's writer: it never closes a chunk by itself (see _finish_chunk)."""
_MESSAGE_RECORD = 31
"""Bytes of a Message record besides its data (opcode, length, channel, sequence, two times)."""
_COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "": CompressionType.NONE}


class _Topic:
    __slots__ = ("cls", "count", "fix", "id", "name", "qos", "schema_id", "seq", "type_name")

    def __init__(self, name: str, type_name: str, qos: tuple[QosProfile, ...], cid: int, sid: int) -> None:
        self.name = name
        self.type_name = type_name
        self.qos = qos
        self.id = cid
        self.schema_id = sid
        self.cls: type = type(None)
        self.fix: Any = None
        self.seq = 0
        self.count = 0


class _Output:
    """The bag file as mcap's writer sees it: every ``write`` reaches the operating system whole
    (the file is unbuffered), ``tell`` counts the bytes written, ``flush`` has nothing to do."""

    __slots__ = ("file", "on_error", "position")

    def __init__(self, file: Any, on_error: Callable[[OSError], None]) -> None:
        self.file = file
        self.on_error = on_error
        self.position = 0

    def write(self, data: bytes | bytearray | memoryview) -> int:
        view = memoryview(data)
        try:
            while view:
                n = self.file.write(view)
                if n is None:  # pragma: no cover - non-blocking files only
                    continue
                view = view[n:]
        except OSError as exc:
            self.on_error(exc)
        self.position += len(data)
        return len(data)

    def tell(self) -> int:
        return self.position

    def flush(self) -> None:
        pass


_TOPIC_RE = re.compile(r"^(/[A-Za-z_][A-Za-z0-9_]*)+$")
_BAG_FILE_RE = re.compile(r".*\.(mcap|db3)(\.zstd)?$|^metadata\.yaml$")


class BagWriter:
    """Write a rosbag2 (Jazzy, MCAP) bag directory.

    Args:
        path: bag directory; created with its parents. The MCAP file is ``<path>/<name>_0.mcap``
            with ``name`` the directory's base name.
        overwrite: replace an existing bag directory (one holding only ``metadata.yaml`` and
            ``.mcap``/``.db3`` files); a directory with anything else is never removed.
        chunk_size: uncompressed bytes of Message records at which a chunk is finished and
            written (> 0).
        chunk_interval_ns: log-time span at which a chunk is finished and written, ns (> 0).
        compression: chunk compression, ``"zstd"`` (default, zstandard's level 3), ``"lz4"``
            (needs the lz4 package) or ``""``.
        custom_data: ``str -> str`` pairs for ``metadata.yaml``'s ``custom_data`` and the MCAP
            ``rosbag2`` metadata (e.g. the scenario); more can be set before :meth:`close`.
        zero_padding: cut every payload to its true CDR length and zero its padding (default;
            makes the bag's bytes reproducible). When false only types affected by the
            ``serialize_message`` length bug are cut, and padding keeps whatever bytes it had.

    Raises:
        BagExistsError: ``path`` exists and ``overwrite`` is false, or it is not a bag directory.
        BagPathError: the directory or file cannot be created (not writable, parent is a file...).
        ValueError, TypeError: invalid arguments (nothing is created then).

    Use as a context manager: the bag is closed (summary, ``metadata.yaml``) also when the block
    raises.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        overwrite: bool = False,
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        chunk_interval_ns: int = 1_000_000_000,
        compression: str = "zstd",
        custom_data: Mapping[str, str] | None = None,
        zero_padding: bool = True,
    ) -> None:
        self._closed = False
        for name, value in (("chunk_size", chunk_size), ("chunk_interval_ns", chunk_interval_ns)):
            if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        if compression not in _COMPRESSION:
            raise ValueError(f"compression must be 'zstd', 'lz4' or '', got {compression!r}")
        self._custom: dict[str, str] = {}
        for key, value in (custom_data or {}).items():
            self.set_custom_data(key, value)
        self._chunk_size = chunk_size
        self._chunk_interval = chunk_interval_ns
        self._zero_padding = bool(zero_padding)

        self.path = Path(os.fspath(path))
        self.mcap_path = self.path / f"{self.path.name}_0.mcap"
        """The MCAP file, ``<path>/<basename>_0.mcap``."""
        self.failed: BagWriteError | None = None
        """Set when a write failed (the writer is then closed)."""
        self._file: Any = None
        self._output = _Output(None, self._fail)
        try:
            self._open_records(_COMPRESSION[compression])  # before the directory: nothing made
        except UnsupportedCompressionError as exc:
            raise ValueError(
                f"compression {compression!r} needs a package that is not installed ({exc})"
            ) from None
        self._prepare_directory(overwrite)
        try:
            fd = os.open(
                self.mcap_path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0), 0o644
            )
        except OSError as exc:
            self._remove_created_directory()
            raise BagPathError(
                exc.errno, f"cannot create bag file: {exc.strerror}", str(self.mcap_path)
            ) from None
        self._file = open(fd, "wb", buffering=0)  # noqa: SIM115 - closed in close()
        self._output.file = self._file

        self._topics: dict[str, _Topic] = {}
        self._schemas: dict[str, int] = {}
        self._pending = 0  # bytes of Message records in the unfinished chunk
        self._chunk_start = U64_MAX
        self._chunk_end = 0
        self._start = U64_MAX
        self._end = 0
        # The custom data known at open (e.g. the scenario) also goes first, in its own metadata
        # record "quadsim": a bag whose writer never closed it still says where it came from.
        self._start_records(dict(self._custom))

    # -- the MCAP records: mcap's writer ------------------------------------------------------

    def _open_records(self, compression: CompressionType) -> None:
        """Make the record writer (no I/O yet); ``self._add(channel, log_time, data, publish_time,
        sequence)`` appends a Message to the unfinished chunk."""
        self._mcap = Writer(
            self._output,
            chunk_size=_NEVER,
            compression=compression,
            index_types=IndexType.ALL,
            repeat_channels=True,
            repeat_schemas=True,
            use_chunking=True,
            use_statistics=True,
            use_summary_offsets=True,
            enable_crcs=True,
            enable_data_crcs=True,
        )
        self._add = self._mcap.add_message

    def _start_records(self, early: dict[str, str]) -> None:
        """Magic, Header and, with ``early`` custom data, the ``quadsim`` Metadata record."""
        self._mcap.start(profile="ros2", library=_LIBRARY)
        if early:
            self._mcap.add_metadata("quadsim", early)

    def _schema_record(self, type_name: str, encoding: str, text: bytes) -> int:
        return self._mcap.register_schema(type_name, encoding, text)

    def _channel_record(self, topic: str, schema_id: int, metadata: dict[str, str]) -> int:
        return self._mcap.register_channel(topic, "cdr", schema_id, metadata)

    def _chunk_records(self) -> None:
        """The unfinished chunk (compressed, CRC) and its Message Index records, written."""
        self._mcap.flush()

    def _end_records(self, serialized_metadata: str) -> None:
        """The ``rosbag2`` Metadata record, Data End (CRC) and the summary section, written."""
        self._mcap.add_metadata("rosbag2", {"serialized_metadata": serialized_metadata})
        self._mcap.finish()

    # -- set-up ------------------------------------------------------------------------------

    def _prepare_directory(self, overwrite: bool) -> None:
        path = self.path
        self._created_dir = False
        if path.exists() or path.is_symlink():
            if not overwrite:
                raise BagExistsError(
                    errno.EEXIST, "bag directory exists (pass overwrite=True to replace it)", str(path)
                )
            if not path.is_dir() or path.is_symlink():
                raise BagExistsError(
                    errno.EEXIST, "exists and is not a bag directory, not replacing it", str(path)
                )
            entries = list(path.iterdir())
            foreign = [e.name for e in entries if not (e.is_file() and _BAG_FILE_RE.match(e.name))]
            if foreign:
                raise BagExistsError(
                    errno.EEXIST,
                    f"exists and holds files that are not bag files ({', '.join(sorted(foreign)[:5])}), "
                    "not replacing it",
                    str(path),
                )
            try:
                for entry in entries:
                    entry.unlink()
            except OSError as exc:
                raise BagPathError(
                    exc.errno, f"cannot remove the old bag: {exc.strerror}", str(path)
                ) from None
            return
        try:
            path.mkdir(parents=True)
        except OSError as exc:
            raise BagPathError(exc.errno, f"cannot create bag directory: {exc.strerror}", str(path)) from None
        self._created_dir = True

    def _remove_created_directory(self) -> None:
        if self._created_dir:
            with contextlib.suppress(OSError):
                self.path.rmdir()  # only the empty directory this writer made

    def _fail(self, exc: OSError) -> None:
        """A write failed: close the file (what is on disk stays readable up to its last complete
        chunk), refuse everything from now on, raise :class:`BagWriteError`."""
        self._closed = True
        self.failed = BagWriteError(
            exc.errno,
            f"cannot write the bag: {exc.strerror} after {self._output.position} bytes",
            str(self.mcap_path),
        )
        with contextlib.suppress(OSError):
            self._file.close()
        raise self.failed from None

    def set_custom_data(self, key: str, value: str) -> None:
        """Set one ``custom_data`` entry (written at :meth:`close`)."""
        self._check_open()
        if not isinstance(key, str) or not isinstance(value, str):
            raise TypeError(f"custom_data must map str to str, got {key!r}: {type(value).__name__}")
        self._custom[key] = value

    def add_topic(
        self,
        name: str,
        type_name: str,
        qos: QosProfile | Sequence[QosProfile] = RELIABLE_KEEP_LAST_10_VOLATILE,
    ) -> int:
        """Declare topic ``name`` of type ``type_name`` (``pkg/msg/Type``); returns its channel id.

        ``qos`` is the offered QoS profile (or a list, one per publisher). Adding the same topic
        again with the same type and QoS returns the same id.

        Raises:
            TopicError: invalid (not fully qualified) name, or re-added with another type or QoS.
            UnknownMessageTypeError: the type's definition, hash or class is not installed
                (raised before anything is written).
            BagClosedError: the writer is closed.
        """
        self._check_open()
        profiles = (qos,) if isinstance(qos, QosProfile) else tuple(qos)
        if not all(isinstance(p, QosProfile) for p in profiles):
            raise TypeError(f"qos must be a QosProfile or a sequence of them, got {qos!r}")
        if not isinstance(name, str) or not _TOPIC_RE.match(name):
            raise TopicError(f"topic name {name!r} is not a fully qualified ROS name like /a/b_c")
        old = self._topics.get(name)
        if old is not None:
            if old.type_name != type_name or old.qos != profiles:
                raise TopicError(
                    f"topic {name} already added as {old.type_name} with QoS {old.qos}, "
                    f"not {type_name} with {profiles}"
                )
            return old.id
        definition = schemas.message_definition(type_name)
        rihs = schemas.type_hash(type_name)
        cls = schemas.message_class(type_name)
        fix = None
        if self._zero_padding or schemas.has_length_bug(type_name):
            fix = schemas.cdr_fixer(type_name, zero_padding=self._zero_padding)

        sid = self._schemas.get(type_name)
        if sid is None:
            sid = self._schema_record(type_name, definition.encoding, definition.text.encode("utf-8"))
            self._schemas[type_name] = sid
        metadata = {"offered_qos_profiles": qos_profiles_yaml(profiles), "topic_type_hash": rihs}
        topic = _Topic(name, type_name, profiles, self._channel_record(name, sid, metadata), sid)
        topic.cls = cls
        topic.fix = fix
        self._topics[name] = topic
        return topic.id

    # -- writing -----------------------------------------------------------------------------

    def write(self, topic: str, stamp_ns: int, message: Any, *, exact: bool = False) -> None:
        """Append ``message`` on ``topic`` with log and publish time ``stamp_ns`` (ns, >= 0).

        ``message`` is an instance of the topic's rclpy message class (serialised here) or
        CDR bytes of that type (encapsulation header included). ``exact``: the bytes are known to
        be exactly the payload with zeroed padding (quad_common.cdr's encoder writes them so), so
        they are not cut and re-padded.

        Raises:
            TopicError: ``topic`` was not added.
            MessageTypeError: ``message`` is of another class.
            CdrError: bytes shorter than the type needs, or not plain CDR.
            ValueError: ``stamp_ns`` outside ``[0, 2**64)``.
            BagClosedError: the writer is closed.
            BagWriteError: the file cannot be written (see :attr:`failed`).
        """
        if self._closed:
            if self.failed is not None:
                raise self.failed
            raise BagClosedError(f"bag {self.path} is closed")
        entry = self._topics.get(topic)
        if entry is None:
            raise TopicError(f"topic {topic!r} was not added (add_topic) to bag {self.path}")
        if type(message) is entry.cls:
            data = serialize_message(message)
        elif isinstance(message, (bytes, bytearray, memoryview)):
            data = message
        else:
            raise MessageTypeError(
                f"topic {topic} carries {entry.type_name}, "
                f"got {type(message).__module__}.{type(message).__name__}"
            )
        fix = entry.fix
        if fix is not None and not exact:
            data = fix(data)
        if type(stamp_ns) is not int:
            stamp_ns = operator.index(stamp_ns)
        if stamp_ns < 0 or stamp_ns > U64_MAX:
            raise ValueError(f"stamp_ns must lie in [0, 2**64), got {stamp_ns}")
        seq = entry.seq + 1
        if seq > 0xFFFFFFFF:
            seq = 0
        entry.seq = seq
        entry.count += 1
        self._add(entry.id, stamp_ns, data, stamp_ns, seq)
        self._pending += _MESSAGE_RECORD + len(data)
        if stamp_ns < self._chunk_start:
            self._chunk_start = stamp_ns
        if stamp_ns > self._chunk_end:
            self._chunk_end = stamp_ns
        if self._pending >= self._chunk_size or self._chunk_end - self._chunk_start >= self._chunk_interval:
            self._finish_chunk()

    def flush(self) -> None:
        """Finish and write the pending chunk now."""
        self._check_open()
        self._finish_chunk()

    def _finish_chunk(self) -> None:
        # The chunk boundaries are this writer's (size of the messages, span of log time): mcap's
        # writer closes a chunk by size only, counting the Schema and Channel records in it.
        if not self._pending:
            return
        self._chunk_records()
        self._start = min(self._start, self._chunk_start)
        self._end = max(self._end, self._chunk_end)
        self._pending = 0
        self._chunk_start, self._chunk_end = U64_MAX, 0

    # -- closing -----------------------------------------------------------------------------

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` has run."""
        return self._closed

    @property
    def topic_counts(self) -> dict[str, int]:
        """Messages written so far per topic."""
        return {name: t.count for name, t in self._topics.items()}

    def _check_open(self) -> None:
        if self._closed:
            raise BagClosedError(f"bag {self.path} is closed")

    def _bag_metadata(self) -> dict[str, Any]:
        count = sum(t.count for t in self._topics.values())
        if count:
            start, duration = self._start, self._end - self._start
        else:  # rosbag2 leaves starting_time at time_point::max() when nothing was recorded
            start, duration = (1 << 63) - 1, 0
        rel = self.mcap_path.name
        return {
            "version": METADATA_VERSION,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": count,
            "topics_with_message_count": [
                {
                    "topic_metadata": {
                        "name": t.name,
                        "type": t.type_name,
                        "serialization_format": "cdr",
                        "offered_qos_profiles": [p.rosbag2_mapping() for p in t.qos],
                        "type_description_hash": schemas.type_hash(t.type_name),
                    },
                    "message_count": t.count,
                }
                for t in self._topics.values()
            ],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [rel],
            "files": [
                {
                    "path": rel,
                    "starting_time": {"nanoseconds_since_epoch": start},
                    "duration": {"nanoseconds": duration},
                    "message_count": count,
                }
            ],
            "custom_data": dict(self._custom) or None,
            "ros_distro": ROS_DISTRO,
        }

    def close(self) -> None:
        """Write the last chunk, the rosbag2 metadata, the summary and ``metadata.yaml``.

        Idempotent. The file is closed even when writing fails.
        """
        if self._closed:
            return
        self._closed = True
        try:
            self._finish_chunk()
            info = self._bag_metadata()
            self._end_records(dump_yaml(info))
        finally:
            self._file.close()
        text = dump_yaml({"rosbag2_bagfile_information": info}) + "\n"
        target = self.path / "metadata.yaml"
        tmp = self.path / "metadata.yaml.tmp"
        try:
            tmp.write_text(text, encoding="utf-8")
            os.replace(tmp, target)
        except OSError as exc:
            raise BagPathError(exc.errno, f"cannot write metadata: {exc.strerror}", str(target)) from None

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
