"""The damage-tolerant MCAP file scanner: :class:`McapFile` reads one MCAP file defensively (every
length checked against the file, every CRC that is set verified) and records each damaged part as
a :class:`Damage` instead of ending the read; a file without footer is scanned up to its last
complete record. The records are parsed by the ``mcap`` library's record classes.

:class:`quadsim.bags.reader.BagReader` puts the files of a rosbag2 bag together on top of it.
"""

from __future__ import annotations

import heapq
import operator
import struct
import zlib
from collections.abc import Iterator, Sequence
from io import BytesIO
from pathlib import Path
from typing import Any, NamedTuple

import zstandard
from mcap.data_stream import ReadDataStream
from mcap.reader import SeekingReader
from mcap.records import Channel, Chunk, DataEnd, Header, Message, Metadata, Schema
from mcap.stream_reader import breakup_chunk

from quadsim.bags.format import U64_MAX, BagFormatError, BagPathError

__all__ = ["Damage", "McapFile"]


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


class McapFile:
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
        start, stop = U64_MAX, 0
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
