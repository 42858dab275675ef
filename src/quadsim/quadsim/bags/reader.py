"""Reading rosbag2 MCAP bags, damaged or not: :class:`BagReader` (a bag directory's files and
metadata put together over :class:`quadsim.bags.mcap_scan.McapFile`, the damage-tolerant scanner of
one MCAP file), :class:`TopicInfo` and :class:`Damage`.

Bags written by :class:`quadsim.bags.writer.BagWriter`, by ``ros2 bag record`` (Jazzy, MCAP) and by
other rosbag2-layout writers are read alike; see :class:`BagReader` for what a damaged bag gives.
The bytes are handed over as they are (no rclpy here: :mod:`quad_common.cdr` decodes the
contract's types, :func:`quadsim.bags.rosmsg.deserialize` any type into an rclpy message).
"""

from __future__ import annotations

import errno
import heapq
import os
from collections.abc import Callable, Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any, NamedTuple

import yaml

from quad_common.params import ParameterError
from quadsim.bags import schemas
from quadsim.bags.format import BagFormatError, BagPathError, QosProfile
from quadsim.bags.mcap_scan import Damage, McapFile
from quadsim.bags.schemas import CdrError, UnknownMessageTypeError

__all__ = ["BagReader", "Damage", "TopicInfo"]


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


_TRAILING_OK = 7
"""Bytes past a message's CDR payload that are still alignment padding (at most 8-byte alignment)."""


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
        self._files: list[McapFile] = []
        try:
            for f in files:
                self._files.append(McapFile(f))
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

    def _file_messages(self, i: int, f: McapFile, wanted: set[str] | None, check: bool) -> Iterator[tuple]:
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

    def close(self) -> None:
        """Close the files (idempotent)."""
        for f in self._files:
            f.close()

    def __enter__(self) -> BagReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
