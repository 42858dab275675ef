"""The project's one bag writer and reader: rosbag2 (ROS 2 Jazzy) MCAP bags.

A bag written by :class:`BagWriter` is laid out as ``ros2 bag record -s mcap`` lays it out in
Jazzy, so that ``ros2 bag play``/``info``, Foxglove Studio, PlotJuggler, ``rosbags`` and the
``mcap`` tools open it without help::

    <path>/                      the bag directory (refused if it exists, unless overwrite=True)
      metadata.yaml              rosbag2_bagfile_information, version 9, ros_distro jazzy
      <basename>_0.mcap          MCAP, profile "ros2"

The MCAP records are written by ``mcap.writer.Writer`` (mcap 1.6.0): one Schema record per message
type (encoding ``ros2msg``, the text built by :func:`quadsim.schemas.message_definition` exactly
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
are cut to their true CDR length with zeroed padding (see :mod:`quadsim.schemas` for the
``serialize_message`` length bug this repairs).

Crash safety: the file is unbuffered and mcap's writer hands each finished chunk to it in one
write (its Message Index records in the next), so a crash of the process loses at most the
pending chunk: ``chunk_size`` bytes of Message records (default 256 KiB, about 0.2 s of the
simulation's 1 kHz topic mix) or ``chunk_interval_ns`` of log time (default 1 s), whichever comes
first. :class:`BagReader` reads such a truncated bag (no summary, no ``metadata.yaml``) by
scanning it (``recovered`` is then true).

Byte-equal bags: the same messages give the same file, in any process (no clock, no random, no
host name goes into it; zstd is deterministic).

Times: ``log_time = publish_time = stamp_ns`` (ns, the simulation clock). Not thread-safe.
"""

from __future__ import annotations

import contextlib
import errno
import heapq
import operator
import os
import re
import struct
import zlib
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from io import BytesIO
from pathlib import Path
from typing import Any, Literal, NamedTuple

import yaml
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import UnsupportedCompressionError
from mcap.reader import SeekingReader
from mcap.records import Channel, Chunk, DataEnd, Header, Message, Metadata, Schema
from mcap.stream_reader import breakup_chunk
from mcap.writer import CompressionType, IndexType, Writer
from rclpy.serialization import deserialize_message, serialize_message

from quad_common.params import ParameterError, Params
from quadsim import schemas
from quadsim.schemas import CdrError, UnknownMessageTypeError

__all__ = [
    "BEST_EFFORT_KEEP_LAST_1_VOLATILE",
    "BEST_EFFORT_KEEP_LAST_5_VOLATILE",
    "DEFAULT_CHUNK_SIZE",
    "METADATA_VERSION",
    "RELIABLE_KEEP_LAST_1_TRANSIENT_LOCAL",
    "RELIABLE_KEEP_LAST_10_VOLATILE",
    "ROS_DISTRO",
    "BagClosedError",
    "BagError",
    "BagExistsError",
    "BagFormatError",
    "BagPathError",
    "BagReader",
    "BagWriteError",
    "BagWriter",
    "CdrError",
    "Damage",
    "MessageTypeError",
    "QosProfile",
    "TopicError",
    "TopicInfo",
    "UnknownMessageTypeError",
    "qos_profiles_yaml",
]

METADATA_VERSION = 9
"""rosbag2 metadata version written by Jazzy."""
ROS_DISTRO = "jazzy"
DEFAULT_CHUNK_SIZE = 256 * 1024
"""Default uncompressed chunk size, bytes."""
_LIBRARY = "quadsim.bag (rosbag2 jazzy mcap layout)"

# --------------------------------------------------------------------------------------------
# Errors
# --------------------------------------------------------------------------------------------


class BagError(Exception):
    """Base of this module's errors; each concrete one also derives from a builtin error."""


class BagExistsError(BagError, FileExistsError):
    """The bag directory already exists and ``overwrite`` is false (or it is not a bag)."""


class BagPathError(BagError, OSError):
    """The bag path cannot be created, written or read (``filename`` is the path)."""


class BagFormatError(BagError, ValueError):
    """A file is not a readable rosbag2/MCAP bag (the message names the file)."""


class BagClosedError(BagError, ValueError):
    """The writer is closed."""


class BagWriteError(BagError, OSError):
    """Writing the bag file failed (disk full, file too large, I/O error): the writer has closed
    its file and accepts nothing more; the bag is readable up to its last complete chunk."""


class TopicError(BagError, ValueError):
    """Unknown topic on write, invalid topic name, or a topic re-added with another type or QoS."""


class MessageTypeError(BagError, TypeError):
    """The message written is neither an instance of the topic's class nor bytes."""


# --------------------------------------------------------------------------------------------
# QoS
# --------------------------------------------------------------------------------------------

_INFINITE = {"sec": 9223372036, "nsec": 854775807}  # RMW_DURATION_INFINITE, as Jazzy records it
_RELIABILITY = ("reliable", "best_effort", "system_default", "best_available")
_DURABILITY = ("volatile", "transient_local", "system_default", "best_available")
_HISTORY = ("keep_last", "keep_all", "system_default")
# rmw enum values, for version <= 8 metadata that stores them as integers.
_HISTORY_INT = {0: "system_default", 1: "keep_last", 2: "keep_all"}
_RELIABILITY_INT = {0: "system_default", 1: "reliable", 2: "best_effort", 4: "best_available"}
_DURABILITY_INT = {0: "system_default", 1: "transient_local", 2: "volatile", 4: "best_available"}


@dataclass(frozen=True)
class QosProfile(Params):
    """The QoS a topic's publisher offered, as rosbag2 records it (``offered_qos_profiles``).

    Deadline, lifespan and liveliness lease are recorded as infinite, liveliness as
    ``automatic`` -- what an rclpy publisher with default settings reports in Jazzy.
    """

    reliability: Literal["reliable", "best_effort", "system_default", "best_available"] = "reliable"
    """Reliability policy name (rmw string form)."""
    durability: Literal["volatile", "transient_local", "system_default", "best_available"] = "volatile"
    """Durability policy name."""
    history: Literal["keep_last", "keep_all", "system_default"] = "keep_last"
    """History policy name."""
    depth: int = 10
    """History depth, messages (>= 1 for keep_last; recorded as given otherwise)."""

    def validate(self) -> None:
        for name, allowed in (
            ("reliability", _RELIABILITY),
            ("durability", _DURABILITY),
            ("history", _HISTORY),
        ):
            if getattr(self, name) not in allowed:
                raise ParameterError(name, f"must be one of {list(allowed)}, got {getattr(self, name)!r}")
        if isinstance(self.depth, bool) or not isinstance(self.depth, int) or self.depth < 0:
            raise ParameterError("depth", f"must be an integer >= 0, got {self.depth!r}")
        if self.history == "keep_last" and self.depth < 1:
            raise ParameterError("depth", "must be >= 1 for keep_last")

    def rosbag2_mapping(self) -> dict[str, Any]:
        """The profile as rosbag2 (metadata version 9) serialises it, keys in Jazzy's order."""
        return {
            "history": self.history,
            "depth": self.depth,
            "reliability": self.reliability,
            "durability": self.durability,
            "deadline": dict(_INFINITE),
            "lifespan": dict(_INFINITE),
            "liveliness": "automatic",
            "liveliness_lease_duration": dict(_INFINITE),
            "avoid_ros_namespace_conventions": False,
        }

    @classmethod
    def from_rosbag2(cls, data: Mapping[str, Any]) -> QosProfile:
        """Parse one profile of ``offered_qos_profiles`` (version 9 names or version <= 8 ints).

        Raises:
            ParameterError: a policy is missing or not one :class:`QosProfile` represents.
        """

        def policy(key: str, ints: Mapping[int, str]) -> str:
            value = data.get(key)
            if isinstance(value, int) and not isinstance(value, bool):
                if value not in ints:
                    raise ParameterError(key, f"unknown policy value {value}")
                return ints[value]
            if not isinstance(value, str):
                raise ParameterError(key, f"missing or not a string: {value!r}")
            return value

        depth = data.get("depth", 0)
        if isinstance(depth, bool) or not isinstance(depth, int):
            raise ParameterError("depth", f"must be an integer, got {depth!r}")
        return cls(
            reliability=policy("reliability", _RELIABILITY_INT),  # type: ignore[arg-type]
            durability=policy("durability", _DURABILITY_INT),  # type: ignore[arg-type]
            history=policy("history", _HISTORY_INT),  # type: ignore[arg-type]
            depth=depth,
        )


RELIABLE_KEEP_LAST_10_VOLATILE = QosProfile()
"""rclpy's default publisher QoS (``QoSProfile(depth=10)``)."""
RELIABLE_KEEP_LAST_1_TRANSIENT_LOCAL = QosProfile(durability="transient_local", depth=1)
"""Latched topics (static transforms, descriptions)."""
BEST_EFFORT_KEEP_LAST_5_VOLATILE = QosProfile(reliability="best_effort", depth=5)
"""rclpy's ``qos_profile_sensor_data``."""
BEST_EFFORT_KEEP_LAST_1_VOLATILE = QosProfile(reliability="best_effort", depth=1)
"""The ``/clock`` publisher QoS (``rclcpp::ClockQoS``)."""


# --------------------------------------------------------------------------------------------
# YAML in yaml-cpp's block layout (what rosbag2 writes)
# --------------------------------------------------------------------------------------------

_PLAIN_RE = re.compile(r"^[A-Za-z_/][A-Za-z0-9_./:+\-]*$")
_RESERVED = frozenset(("true", "false", "yes", "no", "on", "off", "null", "y", "n"))
_ESCAPES = {'"': '\\"', "\\": "\\\\", "\n": "\\n", "\t": "\\t", "\r": "\\r", "\0": "\\0"}


def _yaml_scalar(value: Any) -> str:
    if value is None:
        return "~"
    if value is True:
        return "true"
    if value is False:
        return "false"
    if isinstance(value, int):
        return str(value)
    if not isinstance(value, str):
        raise TypeError(f"cannot write {type(value).__name__} {value!r} to bag metadata")
    if value == "":
        return '""'
    if _PLAIN_RE.match(value) and value.lower() not in _RESERVED and not value.endswith(":"):
        return value
    out = []
    for ch in value:
        code = ord(ch)
        if ch in _ESCAPES:
            out.append(_ESCAPES[ch])
        elif (
            code < 0x20 or 0x7F <= code <= 0x9F or code in (0x2028, 0x2029, 0xFEFF) or 0xD800 <= code < 0xE000
        ):
            out.append(f"\\x{code:02x}" if code < 0x100 else f"\\u{code:04x}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _yaml_lines(node: Any, indent: int) -> list[str]:
    pad = " " * indent
    if isinstance(node, Mapping):
        lines = []
        for key, value in node.items():
            head = f"{pad}{_yaml_scalar(key)}:"
            if (isinstance(value, Mapping) and value) or (isinstance(value, (list, tuple)) and value):
                lines.append(head)
                lines.extend(_yaml_lines(value, indent + 2))
            elif isinstance(value, Mapping):
                lines.append(f"{head} {{}}")
            elif isinstance(value, (list, tuple)):
                lines.append(f"{head} []")
            else:
                lines.append(f"{head} {_yaml_scalar(value)}")
        return lines
    if isinstance(node, (list, tuple)):
        lines = []
        for item in node:
            if isinstance(item, (Mapping, list, tuple)) and item:
                sub = _yaml_lines(item, indent + 2)
                sub[0] = f"{pad}- {sub[0][indent + 2 :]}"
                lines.extend(sub)
            elif isinstance(item, Mapping):
                lines.append(f"{pad}- {{}}")
            elif isinstance(item, (list, tuple)):
                lines.append(f"{pad}- []")
            else:
                lines.append(f"{pad}- {_yaml_scalar(item)}")
        return lines
    return [pad + _yaml_scalar(node)]


def _yaml_dump(node: Any) -> str:
    """``YAML::Dump`` of ``node`` (no trailing newline), in yaml-cpp's block layout."""
    if isinstance(node, (Mapping, list, tuple)) and not node:
        return "{}" if isinstance(node, Mapping) else "[]"
    return "\n".join(_yaml_lines(node, 0))


def qos_profiles_yaml(profiles: Sequence[QosProfile]) -> str:
    """The ``offered_qos_profiles`` channel-metadata string (``YAML::Dump`` of the list)."""
    return _yaml_dump([p.rosbag2_mapping() for p in profiles])


# --------------------------------------------------------------------------------------------
# Writer
# --------------------------------------------------------------------------------------------

_U64_MAX = (1 << 64) - 1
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
        self._chunk_start = _U64_MAX
        self._chunk_end = 0
        self._start = _U64_MAX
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
        if stamp_ns < 0 or stamp_ns > _U64_MAX:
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
        self._chunk_start, self._chunk_end = _U64_MAX, 0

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
            self._end_records(_yaml_dump(info))
        finally:
            self._file.close()
        text = _yaml_dump({"rosbag2_bagfile_information": info}) + "\n"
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


# --------------------------------------------------------------------------------------------
# Reader
# --------------------------------------------------------------------------------------------


class TopicInfo(NamedTuple):
    """One topic of a bag."""

    name: str
    type: str
    """Message type, ``pkg/msg/Type``."""
    count: int
    """Messages on the topic."""
    qos: QosProfile | None
    """First offered QoS profile, ``None`` when none (or none this module represents) is recorded."""


class Damage(NamedTuple):
    """One damaged part of a bag: which file, where, what is wrong, and what it cost.

    ``str(damage)`` is the one line the tools print, e.g. ``run/run_0.mcap at byte 52817: chunk
    3 of 9 (log time 0.402-0.603 s): CRC mismatch (stored 1a2b3c4d, computed 5e6f7a8b); 1665
    messages lost``.
    """

    path: Path
    """The damaged file (an ``.mcap`` file or ``metadata.yaml``)."""
    offset: int | None
    """Byte offset in the file where the damaged part begins (None: not one place)."""
    part: str
    """Which part: ``"summary section"``, ``"chunk 3 of 9 (log time ...)"``, ``"record 17"``..."""
    reason: str
    """What is wrong with it."""
    lost: int | None
    """Messages lost to it (None: not known; 0: nothing lost, e.g. a damaged summary)."""
    log_time: int | None = None
    """Log time of its first message, ns, when known (a chunk's start, a rejected message's)."""
    topic: str | None = None
    """The one topic it concerns (messages rejected on it), or None (all the topics in that part)."""

    def __str__(self) -> str:
        where = f" at byte {self.offset}" if self.offset is not None else ""
        if self.lost is None:
            lost = "; an unknown number of messages lost"
        elif self.lost:
            lost = f"; {self.lost} message{'s' if self.lost != 1 else ''} lost"
        else:
            lost = ""
        reason = " ".join(self.reason.split())  # one line, whatever a parser said
        return f"{self.path}{where}: {self.part}: {reason}{lost}"


_YAML_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)  # libyaml: 20x the pure-Python loader


def _load_yaml(text: str) -> Any:
    """``yaml.safe_load`` through libyaml when PyYAML has it."""
    return yaml.load(text, Loader=_YAML_LOADER)


def _parse_qos(text: str) -> QosProfile | None:
    try:
        profiles = _load_yaml(text) if text else None
        if isinstance(profiles, list) and profiles and isinstance(profiles[0], Mapping):
            return QosProfile.from_rosbag2(profiles[0])
    except (yaml.YAMLError, ParameterError, RecursionError):
        return None
    return None


_MAGIC = b"\x89MCAP0\r\n"
_FOOTER_RECORD = 29  # opcode, length, summary start, summary offset start, summary CRC
_OPCODES = {
    0x01: "Header", 0x02: "Footer", 0x03: "Schema", 0x04: "Channel", 0x05: "Message", 0x06: "Chunk",
    0x07: "Message Index", 0x08: "Chunk Index", 0x09: "Attachment", 0x0A: "Attachment Index",
    0x0B: "Statistics", 0x0C: "Metadata", 0x0D: "Metadata Index", 0x0E: "Summary Offset",
    0x0F: "Data End",
}  # fmt: skip
_CHUNK_FLOOR = 16 << 20
"""A chunk may claim up to this many uncompressed bytes whatever its compressed size, bytes."""
_CHUNK_RATIO = 256
"""... or this many times its compressed size (zstd compresses a bag's chunks 10-30x)."""
_CHUNK_CEILING = 1 << 30
"""... but never more: a larger claim is damage, not a bag (rosbag2 and we write <= 1 MiB)."""
_TRAILING_OK = 7
"""Bytes past a message's CDR payload that are still alignment padding (at most 8-byte alignment)."""


class _Bad(Exception):
    """Internal: a part of the file that cannot be read (its message says why)."""


class _ChunkRef(NamedTuple):
    offset: int
    """Byte offset of the Chunk record."""
    length: int
    """Bytes of the Chunk record, opcode and length included."""
    start: int
    end: int
    number: int
    """1-based position among the file's chunks."""
    expected: int | None
    """Messages its Message Index records list (None: not known)."""


def _u64_at(data: bytes, offset: int) -> int:
    return int.from_bytes(data[offset : offset + 8], "little")


def _read_record(cls: Any, body: memoryview | bytes, length: int | None = None) -> Any:
    """Parse one record body with mcap's record class (reads never pass the body's end)."""
    stream = ReadDataStream(BytesIO(body))
    return cls.read(stream, length) if length is not None else cls.read(stream)


class _McapFile:
    """One MCAP file read defensively: every length is checked against the file before it is
    used, every CRC that is set is verified, and a damaged part is skipped and recorded in
    :attr:`damage` instead of ending the read. The records are parsed by mcap's record classes."""

    def __init__(self, path: Path, file_count: int = 1) -> None:
        self.path = path
        try:
            self._data = path.read_bytes()
        except OSError as exc:
            raise BagPathError(exc.errno, f"cannot open bag file: {exc.strerror}", str(path)) from None
        data = self._data
        self.recovered = False
        """The file has no footer: its writer did not close it (killed, or the file cut short)."""
        self.damage: dict[tuple[Any, ...], Damage] = {}
        self.custom_metadata: dict[str, dict[str, str]] = {}
        self.metadata_trusted = True
        """False when the data-section CRC says a record outside the chunks is damaged."""
        self.schemas: dict[int, tuple[str, str, bytes]] = {}
        self.channels: dict[int, tuple[str, int, str, dict[str, str]]] = {}
        self.counts: dict[int, int] = {}
        self.start = self.end = 0
        self.expected: int | None = None
        """Messages the summary says the file holds (None: no usable summary)."""
        self._chunks: list[_ChunkRef] = []
        self._loose: list[tuple[int, int, int, bytes]] = []  # messages outside chunks
        self.read_count: int | None = None
        """Messages the last full pass of :meth:`messages` yielded (None: not read through)."""
        if len(data) < 8 and _MAGIC.startswith(data):
            raise BagFormatError(f"{path}: {len(data)} bytes, not even the MCAP magic: nothing recorded")
        if len(data) < 8 or data[:8] != _MAGIC:
            begins = data[:8].hex(" ") or "nothing"
            raise BagFormatError(f"{path}: not an MCAP file (it begins with {begins}, not the MCAP magic)")
        self._data_start = 17
        self.truncated_at: int | None = None
        whole = self._footer_at() is not None
        header = None
        try:
            if len(data) < 17 or data[8] != 0x01:
                raise _Bad("the first record is not a Header")
            length = _u64_at(data, 9)
            if 17 + length > len(data):
                raise _Bad(f"the Header claims {length} bytes, the file has {len(data) - 17} after it")
            header = _read_record(Header, memoryview(data)[17 : 17 + length])
            self._data_start = 17 + length
        except Exception as exc:
            reason = str(exc) if isinstance(exc, _Bad) else f"unreadable Header record ({exc})"
            cut_short = len(data) < 17 or (data[8] == 0x01 and 17 + _u64_at(data, 9) > len(data))
            if not whole and cut_short:  # cut inside its first record: a writer killed at once
                self.recovered = True
                self.truncated_at = 8
                return
            if not whole:
                raise BagFormatError(f"{path} at byte 8: {reason}") from None
            self._damaged("header", 8, "Header", reason, 0)
        if header is not None and header.profile != "ros2":
            raise BagFormatError(f"{path}: MCAP profile is {header.profile!r}, not 'ros2'")
        if not self._read_summary():
            self._scan(header is not None)
        if not self.metadata_trusted:
            self.custom_metadata = {}

    # -- damage --------------------------------------------------------------------------------

    def _damaged(
        self,
        key: Any,
        offset: int | None,
        part: str,
        reason: str,
        lost: int | None,
        log_time: int | None = None,
    ) -> None:
        self.damage.setdefault((key,), Damage(self.path, offset, part, reason, lost, log_time))

    @property
    def closed_whole(self) -> bool:
        return self._footer_at() is not None

    def _footer_at(self) -> int | None:
        data = self._data
        at = len(data) - 8 - _FOOTER_RECORD
        if at < 8 or data[-8:] != _MAGIC or data[at] != 0x02 or _u64_at(data, at + 1) != 20:
            return None
        return at

    # -- the indexed path ----------------------------------------------------------------------

    def _read_summary(self) -> bool:
        """Schemas, channels, counts and chunks from the summary; False: scan instead."""
        data = self._data
        at = self._footer_at()
        if at is None:
            self.recovered = True
            return False
        summary_start, _offsets, crc = struct.unpack_from("<QQI", data, at + 9)
        if summary_start == 0:
            return False  # a closed file without summary: valid, read by scanning
        if not self._data_start <= summary_start <= at:
            self._damaged(
                "summary", at, "footer", f"the summary start {summary_start} lies outside the file", 0
            )
            return False
        if crc and zlib.crc32(data[at : at + 25], zlib.crc32(memoryview(data)[summary_start:at])) != crc:
            self._damaged(
                "summary", summary_start, "summary section", "CRC mismatch: read by scanning instead", 0
            )
            return False
        self._check_data_end(summary_start)
        try:
            summary = SeekingReader(BytesIO(data)).get_summary()
        except Exception as exc:
            self._damaged(
                "summary",
                summary_start,
                "summary section",
                f"unreadable ({exc}): read by scanning instead",
                0,
            )
            return False
        if summary is None or summary.statistics is None:
            return False
        if summary.statistics.message_count and not summary.chunk_indexes:
            return False  # messages outside chunks: only a scan finds them
        ok = self._chunks_from(summary.chunk_indexes, summary_start)
        if not ok:
            return False
        self.schemas = {sid: (s.name, s.encoding, bytes(s.data)) for sid, s in summary.schemas.items()}
        self.channels = {
            cid: (c.topic, c.schema_id, c.message_encoding, dict(c.metadata))
            for cid, c in summary.channels.items()
        }
        self.counts = dict(summary.statistics.channel_message_counts)
        self.expected = summary.statistics.message_count
        self.start = summary.statistics.message_start_time
        self.end = summary.statistics.message_end_time
        for index in summary.metadata_indexes:
            part = f"metadata record {index.name!r}"
            try:
                if not (self._data_start <= index.offset and index.offset + index.length <= summary_start):
                    raise _Bad("its index points outside the data section")
                if data[index.offset] != 0x0C or _u64_at(data, index.offset + 1) != index.length - 9:
                    raise _Bad("its index does not point at a Metadata record")
                record = _read_record(
                    Metadata, memoryview(data)[index.offset + 9 : index.offset + index.length]
                )
                self.custom_metadata[record.name] = dict(record.metadata)
            except Exception as exc:
                self._damaged(("metadata", index.offset), index.offset, part, str(exc), 0)
        return True

    def _chunks_from(self, indexes: Sequence[Any], limit: int) -> bool:
        data = self._data
        chunks = []
        for k, ci in enumerate(indexes, 1):
            off, length = ci.chunk_start_offset, ci.chunk_length
            if not (self._data_start <= off and off + length <= limit and length >= 9) or data[off] != 0x06:
                self._damaged("summary", None, "summary section", f"chunk index {k} points at no chunk", 0)
                return False
            expected = None
            pos, stop = off + length, off + length + ci.message_index_length
            if stop <= limit:
                expected = 0
                while pos + 15 <= stop and data[pos] == 0x07:
                    expected += int.from_bytes(data[pos + 11 : pos + 15], "little") // 16
                    pos += 9 + _u64_at(data, pos + 1)
                if pos != stop:
                    expected = None
            chunks.append(_ChunkRef(off, length, ci.message_start_time, ci.message_end_time, k, expected))
        self._chunks = chunks
        return True

    # -- the scan ------------------------------------------------------------------------------

    def _scan(self, header_ok: bool = True) -> None:
        """Read the data section record by record (no usable summary): schemas, channels,
        metadata and the chunks (opened once to count their messages)."""
        data, size = self._data, len(self._data)
        whole = self._footer_at() is not None
        end = size - 8 if whole else size
        pos = self._data_start if header_ok else self._resync(self._data_start, end)
        chunks: list[_ChunkRef] = []
        if pos is None:
            pos = end
        counts: dict[int, int] = {}
        start, stop = _U64_MAX, 0
        while pos < end:
            if pos + 9 > end:
                self._framing(pos, f"{end - pos} bytes left, too few for a record", whole)
                break
            opcode, length = data[pos], _u64_at(data, pos + 1)
            name = _OPCODES.get(opcode, f"opcode 0x{opcode:02x}")
            if pos + 9 + length > end:
                self._framing(pos, f"the {name} record claims {length} bytes, {end - pos - 9} remain", whole)
                nxt = self._resync(pos + 1, end) if whole else None
                if nxt is None:
                    break
                pos = nxt
                continue
            body = memoryview(data)[pos + 9 : pos + 9 + length]
            nxt = pos + 9 + length
            if opcode == 0x0F or opcode == 0x02:  # Data End, or a Footer: the summary follows
                if opcode == 0x0F:
                    self._check_data_crc(pos, body)
                break
            try:
                if opcode == 0x06:
                    chunk = _read_record(Chunk, body)
                    ref = _ChunkRef(pos, 9 + length, chunk.message_start_time, chunk.message_end_time,
                                    len(chunks) + 1, None)  # fmt: skip
                    chunks.append(ref)
                    for record in self._open(ref, chunk):
                        if isinstance(record, Message):
                            counts[record.channel_id] = counts.get(record.channel_id, 0) + 1
                            start, stop = min(start, record.log_time), max(stop, record.log_time)
                        else:
                            self._take(record)
                elif opcode == 0x05:
                    m = _read_record(Message, body, length)
                    self._loose.append((m.log_time, pos, m.channel_id, m.data))
                    counts[m.channel_id] = counts.get(m.channel_id, 0) + 1
                    start, stop = min(start, m.log_time), max(stop, m.log_time)
                elif opcode in (0x03, 0x04, 0x0C):
                    self._take(_read_record({0x03: Schema, 0x04: Channel, 0x0C: Metadata}[opcode], body))
            except _Bad as exc:
                ref = chunks[-1]
                self._damaged(("chunk", pos), pos, self._chunk_part(ref), str(exc), None, ref.start)
            except Exception as exc:
                self._damaged(("record", pos), pos, f"{name} record", f"unreadable ({exc})", None)
            pos = nxt
        self._chunks = chunks
        self.counts = counts
        self.start, self.end = (start, stop) if counts else (0, 0)

    def _framing(self, pos: int, reason: str, whole: bool) -> None:
        if whole:  # the file was closed: a length is damaged, what follows may be found again
            self._damaged(("framing", pos), pos, "record", reason, None)
        else:  # a writer that did not finish: its last record is cut short
            self.recovered = True
            self.truncated_at = pos

    def _resync(self, pos: int, end: int) -> int | None:
        """The next offset that holds a well-formed Chunk record, or None."""
        data = self._data
        while True:
            pos = data.find(b"\x06", pos, end)
            if pos < 0 or pos + 9 + 40 > end:
                return None
            length = _u64_at(data, pos + 1)
            if pos + 9 + length <= end:
                try:
                    chunk = _read_record(Chunk, memoryview(data)[pos + 9 : pos + 9 + length])
                    if (
                        chunk.compression in ("zstd", "lz4", "")
                        and len(chunk.data) + 40 + len(chunk.compression) == length
                    ):
                        return pos
                except Exception:  # not a chunk here
                    pass
            pos += 1

    def _check_data_end(self, summary_start: int) -> None:
        """The Data End record just before the summary: the data section's CRC."""
        pos = summary_start - 13
        if pos >= self._data_start and self._data[pos] == 0x0F and _u64_at(self._data, pos + 1) == 4:
            self._check_data_crc(pos, memoryview(self._data)[pos + 9 : pos + 13])

    def _check_data_crc(self, pos: int, body: memoryview) -> None:
        """A mismatch means a record outside the chunks (which have CRCs of their own) is damaged:
        the header or a metadata record. The metadata records are then not trusted."""
        try:
            stored = _read_record(DataEnd, body).data_section_crc
        except Exception:
            return
        if stored and zlib.crc32(memoryview(self._data)[:pos]) != stored:
            if self._a_chunk_is_damaged():
                return  # the chunk explains it (and is recorded when read)
            self.metadata_trusted = False
            reason = (
                "CRC mismatch: the header or a metadata record is damaged; the metadata records are not used"
            )
            self._damaged("data crc", 0, "data section", reason, 0)

    def _a_chunk_is_damaged(self) -> bool:
        """Whether a chunk of the data section fails to read (each is opened once more)."""
        data, pos, end = self._data, self._data_start, len(self._data)
        while pos + 9 <= end and data[pos] != 0x0F:
            length = _u64_at(data, pos + 1)
            if pos + 9 + length > end:
                return True
            if data[pos] == 0x06:
                try:
                    self._open(_ChunkRef(pos, 9 + length, 0, 0, 0, None))
                except _Bad:
                    return True
            pos += 9 + length
        return False

    def _take(self, record: Any) -> None:
        if isinstance(record, Schema):
            self.schemas.setdefault(record.id, (record.name, record.encoding, bytes(record.data)))
        elif isinstance(record, Channel):
            self.channels.setdefault(
                record.id, (record.topic, record.schema_id, record.message_encoding, dict(record.metadata))
            )
        elif isinstance(record, Metadata):
            self.custom_metadata.setdefault(record.name, dict(record.metadata))

    # -- chunks --------------------------------------------------------------------------------

    def _chunk_part(self, ref: _ChunkRef) -> str:
        of = f" of {len(self._chunks)}" if self._chunks and self._chunks[-1] is not ref else ""
        return f"chunk {ref.number}{of} (log time {ref.start * 1e-9:.3f}-{ref.end * 1e-9:.3f} s)"

    def _open(self, ref: _ChunkRef, chunk: Any = None) -> list[Any]:
        """The records of one chunk, decompressed within bounds and CRC-checked.

        Raises:
            _Bad: the chunk cannot be read (the message says why).
        """
        try:
            if chunk is None:
                chunk = _read_record(Chunk, memoryview(self._data)[ref.offset + 9 : ref.offset + ref.length])
        except Exception as exc:
            raise _Bad(f"unreadable Chunk record ({exc})") from None
        size, packed = chunk.uncompressed_size, len(chunk.data)
        limit = min(_CHUNK_CEILING, max(_CHUNK_FLOOR, _CHUNK_RATIO * packed))
        if size > limit:
            raise _Bad(f"claims {size} bytes uncompressed from {packed} (at most {limit} are believed)")
        if chunk.compression == "zstd":
            try:
                held = zstandard.frame_content_size(chunk.data)
                if held not in (-1, size):
                    raise _Bad(f"its zstd frame holds {held} bytes, the chunk claims {size}")
                raw = zstandard.ZstdDecompressor().decompress(chunk.data, max_output_size=size)
            except zstandard.ZstdError as exc:
                raise _Bad(f"zstd cannot decompress it ({exc})") from None
        elif chunk.compression == "":
            raw = chunk.data
        else:
            raise _Bad(f"compression {chunk.compression!r} is not supported here")
        if len(raw) != size:
            raise _Bad(f"decompresses to {len(raw)} bytes, it claims {size}")
        if chunk.uncompressed_crc and zlib.crc32(raw) != chunk.uncompressed_crc:
            raise _Bad(f"CRC mismatch (stored {chunk.uncompressed_crc:08x}, computed {zlib.crc32(raw):08x})")
        try:
            plain = Chunk(
                compression="",
                data=raw,
                message_end_time=chunk.message_end_time,
                message_start_time=chunk.message_start_time,
                uncompressed_crc=0,
                uncompressed_size=len(raw),
            )
            return breakup_chunk(plain, validate_crc=False)
        except Exception as exc:
            raise _Bad(f"its records are unreadable ({exc})") from None

    def messages(self, topics: set[str] | None) -> Iterator[tuple[int, int, int, int, bytes]]:
        """``(log_time, order, channel, chunk offset, data)`` in log-time order (ties: file order),
        the readable ones; a chunk that cannot be read is recorded in :attr:`damage`."""
        wanted = None
        if topics is not None:
            wanted = {cid for cid, ch in self.channels.items() if ch[0] in topics}
        heap: list[tuple[int, int, int, int, bytes]] = []
        order = 0
        for log_time, pos, cid, data in self._loose:
            if wanted is None or cid in wanted:
                heap.append((log_time, order, cid, pos, data))
                order += 1
        heapq.heapify(heap)
        chunks = sorted(self._chunks, key=lambda c: (c.start, c.offset))
        i, n, read = 0, len(chunks), 0
        while True:
            while i < n and (not heap or chunks[i].start <= heap[0][0]):
                ref = chunks[i]
                i += 1
                try:
                    records = self._open(ref)
                except _Bad as exc:
                    part = self._chunk_part(ref)
                    self._damaged(("chunk", ref.offset), ref.offset, part, str(exc), ref.expected, ref.start)
                    continue
                batch = [
                    r
                    for r in records
                    if isinstance(r, Message) and (wanted is None or r.channel_id in wanted)
                ]
                batch.sort(key=operator.attrgetter("log_time"))
                for m in batch:
                    heapq.heappush(heap, (m.log_time, order, m.channel_id, ref.offset, m.data))
                    order += 1
            if not heap:
                break
            item = heapq.heappop(heap)
            if item[2] not in self.channels:
                self._damaged(("channel", item[2]), item[3], f"messages on channel {item[2]}",
                              "the channel is not defined in the file: dropped", None)  # fmt: skip
                continue
            read += 1
            yield item
        if topics is None:
            self.read_count = read

    def type_of(self, cid: int) -> str:
        sid = self.channels[cid][1]
        return self.schemas[sid][0] if sid in self.schemas else ""

    def close(self) -> None:
        self._data = b""


def _fields(text: str) -> tuple[str, ...]:
    """The field and constant lines of a ``.msg`` text's first section, comments and spacing
    gone (what decides the layout; comments differ between ROS versions)."""
    first = text.split("\n" + "=" * 80 + "\n", 1)[0]
    out = []
    for line in first.splitlines():
        code = line.split("#", 1)[0].strip()
        if code:
            out.append(" ".join(code.split()))
    return tuple(out)


def _installed_fields(type_name: str) -> tuple[str, ...] | None:
    try:
        return _fields(schemas.message_definition(type_name).text)
    except UnknownMessageTypeError:
        return None


class BagReader:
    """Read a rosbag2 MCAP bag: a bag directory or a single ``.mcap`` file, damaged or not.

    A directory's files come from ``metadata.yaml`` (``relative_file_paths``) or, when it has
    none (a writer that crashed) or it cannot be used (noted in :attr:`damage`), from the
    ``.mcap`` files in it. A file without footer (its writer did not close it) is read by
    scanning up to its last complete record; :attr:`recovered` then says so. A damaged part (a
    chunk whose CRC or compression fails, a broken record length, a damaged summary, a metadata
    record or ``metadata.yaml`` that cannot be used) is skipped: what is readable is read, and
    :attr:`damage` says what was not, where, and how many messages it cost. Memory stays within
    the file's size plus one chunk (a chunk that claims more than it can hold is damage).

    Raises:
        BagPathError: the path does not exist or cannot be read.
        BagFormatError: not a bag (no MCAP files, bad magic, wrong profile, unsupported
            file-level compression, or nothing readable in it); the message names the file and,
            where there is one, the byte offset.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(os.fspath(path))
        self.metadata: dict[str, Any] | None = None
        """``rosbag2_bagfile_information`` (from ``metadata.yaml`` or the MCAP metadata record)."""
        self._damage: list[Damage] = []
        self._meta_text: str | None = None
        self._rejected: dict[tuple[str, str], list[Any]] = {}
        if self.path.is_dir():
            files = self._files_of_directory()
        elif self.path.is_file():
            files = [self.path]
        else:
            raise BagPathError(errno.ENOENT, "no such bag", str(self.path))
        self._files: list[_McapFile] = []
        try:
            for f in files:
                self._files.append(_McapFile(f))
        except BaseException:
            self.close()
            raise
        from_file = self._metadata_record()
        if self.metadata is None:
            self.metadata = from_file
        elif from_file is not None:
            self._compare_metadata(from_file)
        if not any(f.channels or f.counts for f in self._files) and self.damage:
            first = self.damage[0]
            self.close()
            raise BagFormatError(f"nothing readable: {first}")
        self._bad_schemas: dict[tuple[int, int], str] = {}
        for i, f in enumerate(self._files):
            for sid, (name, encoding, text) in f.schemas.items():
                mine = _installed_fields(name) if encoding == "ros2msg" else None
                if mine is None:
                    continue
                try:
                    theirs = _fields(bytes(text).decode("utf-8"))
                except UnicodeDecodeError:
                    theirs = ("<not UTF-8>",)
                if theirs != mine:
                    self._bad_schemas[(i, sid)] = (
                        f"the bag's definition of {name} has other fields than the installed one"
                    )

    def _files_of_directory(self) -> list[Path]:
        meta_path = self.path / "metadata.yaml"
        found = sorted(self.path.glob("*.mcap"))
        if not meta_path.is_file():
            if not found:
                raise BagFormatError(f"{self.path}: no MCAP files in the bag directory")
            return found
        try:
            self._meta_text = meta_path.read_text(encoding="utf-8")
            doc = _load_yaml(self._meta_text)
            if not isinstance(doc, dict) or not isinstance(doc.get("rosbag2_bagfile_information"), dict):
                raise TypeError("no rosbag2_bagfile_information mapping")
            info = doc["rosbag2_bagfile_information"]
            names = info["relative_file_paths"]
            if not isinstance(names, list) or not all(isinstance(n, str) for n in names) or not names:
                raise TypeError("relative_file_paths is not a list of file names")
        except (OSError, yaml.YAMLError, KeyError, TypeError, ValueError, RecursionError) as exc:
            reason = f"unreadable rosbag2 metadata ({type(exc).__name__}: {exc})"
            if not found:
                raise BagFormatError(f"{meta_path}: {reason}") from None
            self._damage.append(
                Damage(meta_path, None, "metadata.yaml", reason + "; the .mcap files are read", 0)
            )
            return found
        if info.get("compression_mode"):
            raise BagFormatError(f"{meta_path}: file compression is not supported")
        files = [self.path / n for n in names]
        missing = [str(f.name) for f in files if not f.is_file()]
        if missing:
            if not found:
                raise BagFormatError(f"{meta_path}: names {', '.join(missing)}, not in the directory")
            self._damage.append(
                Damage(meta_path, None, "metadata.yaml",
                       f"names {', '.join(missing)}, not in the directory; the .mcap files are read", 0)
            )  # fmt: skip
            return found
        self.metadata = info
        return files

    def _metadata_record(self) -> dict[str, Any] | None:
        for f in self._files:
            text = f.custom_metadata.get("rosbag2", {}).get("serialized_metadata")
            if text:
                wrapped = "rosbag2_bagfile_information:\n" + "".join(
                    f"  {line}\n" for line in text.split("\n")
                )
                if self.metadata is not None and self._meta_text == wrapped:
                    return self.metadata  # metadata.yaml is this record, as our writer writes both
                try:
                    parsed = _load_yaml(text)
                except (yaml.YAMLError, RecursionError, ValueError):
                    parsed = None
                if isinstance(parsed, dict):
                    return parsed
        return None

    def _compare_metadata(self, from_file: dict[str, Any]) -> None:
        """metadata.yaml against the MCAP file's own rosbag2 record: the file wins a disagreement."""
        keys = ("message_count", "topics_with_message_count", "custom_data", "starting_time", "duration")
        differ = [k for k in keys if self.metadata.get(k) != from_file.get(k)]  # type: ignore[union-attr]
        if differ:
            reason = (
                f"disagrees with the MCAP file's rosbag2 record on {', '.join(differ)}; the record is used"
            )
            self._damage.append(Damage(self.path / "metadata.yaml", None, "metadata.yaml", reason, 0))
            self.metadata = from_file

    @property
    def recovered(self) -> bool:
        """Whether any file has no footer (its writer did not close it: killed, or cut short)."""
        return any(f.recovered for f in self._files)

    @property
    def damage(self) -> list[Damage]:
        """What is damaged, in file order: found when the bag was opened and, for chunks and
        messages, while :meth:`messages` read it (complete after one full pass)."""
        out = list(self._damage)
        for f in self._files:
            out.extend(sorted(f.damage.values(), key=lambda d: (d.offset is not None, d.offset or 0)))
        for (topic, reason), (count, first, path) in self._rejected.items():
            out.append(Damage(path, first[1], f"{count} message{'s' if count != 1 else ''} on {topic}",
                              f"{reason} (the first at log time {first[0] * 1e-9:.3f} s, in the chunk at "
                              f"byte {first[1]}): not used", count, first[0], topic))  # fmt: skip
        return out

    @property
    def lost(self) -> int | None:
        """Messages the summaries count that the last full :meth:`messages` pass did not yield
        (None: a file has no usable summary, or it was not read through)."""
        if any(f.expected is None or f.read_count is None for f in self._files):
            return None
        return sum(f.expected - f.read_count for f in self._files)  # type: ignore[operator]

    @property
    def custom_data(self) -> dict[str, str]:
        """``custom_data`` of the bag metadata (empty when none); for a bag that was never closed,
        what the writer stored at open (the ``quadsim`` metadata record)."""
        data = (self.metadata or {}).get("custom_data") or {}
        if not isinstance(data, Mapping):
            data = {}
        if not data:
            for f in self._files:
                early = f.custom_metadata.get("quadsim")
                if early:
                    data = early
                    break
        return {str(k): str(v) for k, v in data.items()}

    @property
    def start_ns(self) -> int:
        """Earliest log time, ns (0 for an empty bag)."""
        starts = [f.start for f in self._files if sum(f.counts.values())]
        return min(starts) if starts else 0

    @property
    def end_ns(self) -> int:
        """Latest log time, ns (0 for an empty bag)."""
        ends = [f.end for f in self._files if sum(f.counts.values())]
        return max(ends) if ends else 0

    @property
    def message_count(self) -> int:
        """Messages in the bag (as its summaries count them, or as the scan found them)."""
        return sum(sum(f.counts.values()) for f in self._files)

    def topics(self) -> list[TopicInfo]:
        """``(name, type, count, qos)`` per topic, in channel order."""
        out: dict[str, list[Any]] = {}
        for f in self._files:
            for cid, (topic, _sid, _enc, meta) in sorted(f.channels.items()):
                entry = out.setdefault(
                    topic, [f.type_of(cid), 0, _parse_qos(meta.get("offered_qos_profiles", ""))]
                )
                entry[1] += f.counts.get(cid, 0)
        return [TopicInfo(name, t, c, q) for name, (t, c, q) in out.items()]

    def definitions(self) -> dict[str, tuple[str, str]]:
        """``type -> (schema encoding, schema text)`` as stored in the bag."""
        out = {}
        for f in self._files:
            for name, encoding, data in f.schemas.values():
                out.setdefault(name, (encoding, bytes(data).decode("utf-8", "replace")))
        return out

    def channel_metadata(self) -> dict[str, dict[str, str]]:
        """``topic -> MCAP channel metadata`` (``offered_qos_profiles``, ``topic_type_hash``)."""
        out: dict[str, dict[str, str]] = {}
        for f in self._files:
            for topic, _sid, _enc, meta in f.channels.values():
                out.setdefault(topic, dict(meta))
        return out

    def messages(
        self, topics: Iterable[str] | None = None, *, check: bool = False
    ) -> Iterator[tuple[str, str, int, bytes]]:
        """``(topic, type_name, stamp_ns, cdr_bytes)`` in log-time order (ties in file order).

        ``topics`` restricts to those topics (a single string is one topic). ``check``: yield
        only messages that are what their schema says -- CDR of the type, neither short nor more
        than alignment padding long, of a type whose definition in the bag has the installed
        fields; the others are counted in :attr:`damage` (types not installed pass unchecked).
        """
        wanted = None if topics is None else ({topics} if isinstance(topics, str) else set(topics))
        streams = [self._file_messages(i, f, wanted, check) for i, f in enumerate(self._files)]
        source = streams[0] if len(streams) == 1 else heapq.merge(*streams, key=lambda m: m[:3])
        for _t, _i, _n, topic, typ, log_time, data in source:
            yield topic, typ, log_time, data

    def _file_messages(self, i: int, f: _McapFile, wanted: set[str] | None, check: bool) -> Iterator[tuple]:
        types = {cid: f.type_of(cid) for cid in f.channels}
        checkers: dict[int, Any] = {}
        for cid, typ in types.items():
            bad = self._bad_schemas.get((i, f.channels[cid][1]))
            checkers[cid] = None if not check else (lambda data, bad=bad: bad) if bad else self._checker(typ)
        for log_time, order, cid, where, data in f.messages(wanted):
            topic, typ = f.channels[cid][0], types[cid]
            checker = checkers.get(cid)
            if checker is not None:
                why = checker(data)
                if why is not None:
                    entry = self._rejected.setdefault((topic, why), [0, (log_time, where), f.path])
                    entry[0] += 1
                    continue
            yield log_time, i, order, topic, typ, log_time, data

    def _checker(self, type_name: str) -> Callable[[bytes], str | None] | None:
        """``data -> None`` (fine) or why the bytes are not a message of ``type_name``."""
        try:
            fix = schemas.cdr_fixer(type_name, zero_padding=False)
        except UnknownMessageTypeError:
            return None
        if fix is None:
            return None

        def check(data: bytes) -> str | None:
            try:
                cut = fix(data)
            except CdrError as exc:
                return str(exc).split(": ", 1)[-1]
            extra = len(data) - len(cut)
            if extra > _TRAILING_OK:
                return f"{extra} bytes past the end of its {type_name} CDR payload"
            return None

        return check

    @staticmethod
    def deserialize(type_name: str, data: bytes | bytearray | memoryview) -> Any:
        """The rclpy message of ``type_name`` decoded from CDR ``data``.

        Raises:
            UnknownMessageTypeError: the type's class is not installed.
        """
        return deserialize_message(bytes(data), schemas.message_class(type_name))

    def close(self) -> None:
        """Close the files (idempotent)."""
        for f in self._files:
            f.close()

    def __enter__(self) -> BagReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
