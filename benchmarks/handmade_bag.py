"""The hand-made MCAP record writer that ``quadsim.bags.writer.BagWriter`` had before it used mcap's.

Kept for one purpose: ``bag_writer.py`` times it beside the library on the same messages in the
same run (issue 17: the hand-made writer stays out of the product unless such a measurement says
the library cannot hold the graph's message rate). :class:`HandmadeBagWriter` is
``quadsim.bags.writer.BagWriter`` with its record layer (``_open_records`` ... ``_end_records``) swapped
for the code of commit 0e5f049 (``src/quadsim/quadsim/bag.py``, ``_write_summary`` and
``_finish_chunk``): the same checks, chunk boundaries, metadata and ``metadata.yaml``; records
packed with ``struct`` into a ``bytearray``, Schema and Channel records outside the chunks.
Not used by the product; its bags read back equal (``test/test_bench_bag.py``).
"""

from __future__ import annotations

import array
import struct
import sys
import zlib
from collections.abc import Iterable, Mapping

import zstandard

from quadsim.bags.writer import BagWriter

__all__ = ["HandmadeBagWriter"]

_MAGIC = b"\x89MCAP0\r\n"
_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE = 0x01, 0x02, 0x03, 0x04, 0x05
_OP_CHUNK, _OP_MESSAGE_INDEX, _OP_CHUNK_INDEX = 0x06, 0x07, 0x08
_OP_STATISTICS, _OP_METADATA, _OP_METADATA_INDEX, _OP_SUMMARY_OFFSET, _OP_DATA_END = (
    0x0B,
    0x0C,
    0x0D,
    0x0E,
    0x0F,
)
_MESSAGE_HEAD = struct.Struct("<BQHIQQ")  # opcode, length, channel id, sequence, log time, publish time
_U64_MAX = (1 << 64) - 1
_LITTLE = sys.byteorder == "little"


def _u16(v: int) -> bytes:
    return struct.pack("<H", v)


def _u32(v: int) -> bytes:
    return struct.pack("<I", v)


def _u64(v: int) -> bytes:
    return struct.pack("<Q", v)


def _string(s: str) -> bytes:
    raw = s.encode("utf-8")
    return _u32(len(raw)) + raw


def _string_map(m: Mapping[str, str]) -> bytes:
    body = b"".join(_string(k) + _string(v) for k, v in m.items())
    return _u32(len(body)) + body


def _record(opcode: int, body: bytes) -> bytes:
    return struct.pack("<BQ", opcode, len(body)) + body


def _index_bytes(entries: array.array) -> bytes:
    if not _LITTLE:
        entries = array.array("Q", entries)
        entries.byteswap()
    return entries.tobytes()


class HandmadeBagWriter(BagWriter):
    """``quadsim.bags.writer.BagWriter`` writing its MCAP records by hand (zstd level 3 only)."""

    def _open_records(self, compression: object) -> None:
        self._compress = zstandard.ZstdCompressor(level=3).compress
        self._crc = 0
        self._chunk = bytearray()
        self._index: dict[int, array.array] = {}
        self._hm_start, self._hm_end = _U64_MAX, 0
        self._monotonic = True
        self._schema_records: list[bytes] = []
        self._channel_records: list[bytes] = []
        self._chunk_indexes: list[bytes] = []
        self._early_metadata: tuple[int, int] | None = None
        self._add = self._add_message

    def _write(self, data: bytes | bytearray) -> None:
        self._output.write(data)
        self._crc = zlib.crc32(data, self._crc)

    def _start_records(self, early: dict[str, str]) -> None:
        self._write(_MAGIC + _record(_OP_HEADER, _string("ros2") + _string("quadsim.bag (hand-made)")))
        if early:
            record = _record(_OP_METADATA, _string("quadsim") + _string_map(early))
            self._early_metadata = (self._output.position, len(record))
            self._write(record)

    def _schema_record(self, type_name: str, encoding: str, text: bytes) -> int:
        sid = len(self._schema_records) + 1
        record = _record(
            _OP_SCHEMA, _u16(sid) + _string(type_name) + _string(encoding) + _u32(len(text)) + text
        )
        self._write(record)
        self._schema_records.append(record)
        return sid

    def _channel_record(self, topic: str, schema_id: int, metadata: dict[str, str]) -> int:
        cid = len(self._channel_records) + 1
        body = _u16(cid) + _u16(schema_id) + _string(topic) + _string("cdr") + _string_map(metadata)
        record = _record(_OP_CHANNEL, body)
        self._write(record)
        self._channel_records.append(record)
        self._index[cid] = array.array("Q")
        return cid

    def _add_message(self, cid: int, log_time: int, data: bytes, publish_time: int, seq: int) -> None:
        chunk = self._chunk
        offset = len(chunk)
        chunk += _MESSAGE_HEAD.pack(_OP_MESSAGE, 22 + len(data), cid, seq, log_time, publish_time)
        chunk += data
        index = self._index[cid]
        if index and log_time < index[-2]:
            self._monotonic = False
        index.append(log_time)
        index.append(offset)

    def _chunk_records(self) -> None:
        records = self._chunk
        compressed = self._compress(records)
        start, end = self._chunk_start, self._chunk_end
        body = b"".join(
            (_u64(start), _u64(end), _u64(len(records)), _u32(zlib.crc32(records)), _string("zstd"),
             _u64(len(compressed)))
        )  # fmt: skip
        out = bytearray(_record(_OP_CHUNK, body + compressed))
        chunk_start_offset = self._output.position
        chunk_length = len(out)
        index_offsets = []
        for cid, entries in self._index.items():
            if not entries:
                continue
            if not self._monotonic:
                pairs = sorted(zip(entries[0::2], entries[1::2], strict=True))
                entries = array.array("Q", [v for pair in pairs for v in pair])
            raw = _index_bytes(entries)
            index_offsets.append((cid, self._output.position + len(out)))
            out += _record(_OP_MESSAGE_INDEX, _u16(cid) + _u32(len(raw)) + raw)
            self._index[cid] = array.array("Q")
        self._write(out)
        offsets = b"".join(_u16(cid) + _u64(off) for cid, off in index_offsets)
        self._chunk_indexes.append(
            _record(
                _OP_CHUNK_INDEX,
                b"".join(
                    (_u64(start), _u64(end), _u64(chunk_start_offset), _u64(chunk_length),
                     _u32(len(offsets)), offsets, _u64(len(out) - chunk_length), _string("zstd"),
                     _u64(len(compressed)), _u64(len(records)))
                ),
            )
        )  # fmt: skip
        self._hm_start, self._hm_end = min(self._hm_start, start), max(self._hm_end, end)
        self._chunk = bytearray()
        self._monotonic = True

    def _end_records(self, serialized_metadata: str) -> None:
        metadata_offset = self._output.position
        record = _record(
            _OP_METADATA, _string("rosbag2") + _string_map({"serialized_metadata": serialized_metadata})
        )
        self._write(record)
        self._write(_record(_OP_DATA_END, _u32(self._crc)))
        self._write_summary(metadata_offset, len(record))

    def _write_summary(self, metadata_offset: int, metadata_length: int) -> None:
        summary_start = self._output.position
        summary = bytearray()
        groups: list[tuple[int, int, int]] = []

        def group(opcode: int, records: Iterable[bytes]) -> None:
            begin = len(summary)
            for rec in records:
                summary.extend(rec)
            if len(summary) > begin:
                groups.append((opcode, summary_start + begin, len(summary) - begin))

        counts = [(t.id, t.count) for t in self._topics.values() if t.count]
        total = sum(c for _, c in counts)
        stats = b"".join(
            (_u64(total), _u16(len(self._schema_records)), _u32(len(self._channel_records)), _u32(0),
             _u32(1 if self._early_metadata is None else 2), _u32(len(self._chunk_indexes)),
             _u64(self._hm_start if total else 0), _u64(self._hm_end if total else 0),
             _u32(10 * len(counts)), b"".join(_u16(cid) + _u64(c) for cid, c in counts))
        )  # fmt: skip
        group(_OP_SCHEMA, self._schema_records)
        group(_OP_CHANNEL, self._channel_records)
        group(_OP_STATISTICS, [_record(_OP_STATISTICS, stats)])
        group(_OP_CHUNK_INDEX, self._chunk_indexes)
        indexes = []
        if self._early_metadata is not None:
            offset, length = self._early_metadata
            indexes.append(_record(_OP_METADATA_INDEX, _u64(offset) + _u64(length) + _string("quadsim")))
        indexes.append(
            _record(_OP_METADATA_INDEX, _u64(metadata_offset) + _u64(metadata_length) + _string("rosbag2"))
        )
        group(_OP_METADATA_INDEX, indexes)
        summary_offset_start = summary_start + len(summary)
        for opcode, begin, length in groups:
            summary.extend(_record(_OP_SUMMARY_OFFSET, bytes((opcode,)) + _u64(begin) + _u64(length)))
        footer_head = struct.pack("<BQQQ", _OP_FOOTER, 20, summary_start, summary_offset_start)
        crc = zlib.crc32(footer_head, zlib.crc32(summary))
        self._output.write(bytes(summary) + footer_head + _u32(crc) + _MAGIC)
