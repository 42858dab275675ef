"""CDR bytes straight from and to the :mod:`quad_common.wire` tuples, without message objects.

rclpy publishers accept serialized bytes (``publisher.publish(b)``) and raw subscriptions hand
over the received bytes (``create_subscription(..., raw=True)``); this module replaces the message
object path of :mod:`quad_ros.msgs` (fill + ``serialize_message``, ``deserialize_message`` +
``*_from_msg``) on the contract topics with precompiled :class:`struct.Struct` calls. Pure
``struct`` code: no rclpy, no message package. Every codec is generated Python derived from the
topic's layout in :mod:`quad_common.layouts`: the encoder (one ``Struct.pack``), the fast decoder's
tuple builder (after one ``unpack_from``) and the general reader (one line or two per field).

Wire format (what ``rmw_fastrtps`` writes in Jazzy): the 4-byte encapsulation header
``00 01 00 00`` (little-endian plain CDR), then the payload in XCDR1 rules -- every primitive
aligned to its size counted from the first payload byte, strings as a uint32 length that counts
the terminating NUL followed by the bytes and the NUL, sequences as a uint32 count followed by the
elements (a sequence of float64 aligns its elements only when it has some), fixed arrays inline.

- :data:`ENCODE` -- contract key -> function ``wire -> bytes``: exactly the bytes of the message
  ``msgs.FILL[key](msgs.new_message(key), w)`` (``"clock"``: an ``int`` of ns -> rosgraph_msgs/Clock)
  with the constant fields as ``new_message`` sets them (frame ids, joint names, NavSatFix status
  and covariance type, the trajectory's single point) and zero padding. These are also the bytes
  ``quadsim.bags.schemas.cdr_fixer`` makes of ``serialize_message`` (which can return stray padding
  bytes and bytes past the payload's end). An encode is one ``Struct.pack``: the constant byte runs
  are passed as ``s`` items, the zero runs (covariances, padding) are ``x`` pad bytes.
- :data:`DECODE` -- contract key -> function ``bytes -> wire`` for the topics nodes read: the tuple
  ``msgs.FROM_MSG[key](deserialize_message(b, cls))`` gives, bit for bit. Fast path: when the buffer
  holds at least our encoder's length and the header, string lengths and contents and sequence
  counts our encoder writes (padding and ignored fields not compared), one ``unpack_from``.
  Otherwise a general reader walks the actual lengths (another frame id, other joint names, more
  trajectory points, big-endian CDR), checks each against the buffer and raises
  :class:`CdrDecodeError` naming the type and what is wrong. :data:`DECODE_ALL` is the same for
  every contract key (what a bag's reader needs).
- :func:`decode_with_frame` -- the wire tuple and the header's ``frame_id`` (``""`` for clock).
- :data:`DECODE_PADDED` -- :data:`DECODE_ALL`, except that a float64 sequence shorter than its
  wire field (a JointState with three velocities) gives NaN for the missing components.

Why hand-made (issue 17; ``benchmarks/cdr_codec.py``, section ``codec`` of ``benchmarks/run``,
over the graph's message mix): the libraries' codecs are the message path of rclpy
(``msgs.FILL`` + ``serialize_message``: about 20x the time of :data:`ENCODE`;
``deserialize_message`` + ``msgs.FROM_MSG``: about 40x the time of :data:`DECODE`) and rosbags'
typestore (``serialize_cdr`` of an object built beforehand: about 10x; ``deserialize_cdr`` +
``FROM_MSG``: about 10x). Every node encodes every message it publishes and decodes every message
it takes, per simulation step, so the margin is kept while it stays above 2x. The general reader
(another publisher's layout, off the per-step path of our own graph) is within 2x of rosbags +
``FROM_MSG``; it stays because it names the field and the byte where a message is short or wrong
(the nodes log that line for bad input) and because the nodes would otherwise need rosbags, which
is not a ROS package, at run time.

Stamps: integer ns <-> builtin_interfaces/Time ``(sec int32, nanosec uint32)`` by
``divmod(ns, 10**9)`` and ``sec * 10**9 + nanosec``, as ``msgs.set_stamp``/``msgs.stamp_ns``.

What the general reader accepts is what rmw_fastrtps' ``deserialize_message`` accepts, except
that it is stricter in two ways: encapsulations other than plain CDR (``00 00`` big-endian,
``00 01`` little-endian; the two option bytes are ignored) are refused, although Fast CDR reads
``00 06``/``00 07`` (XCDR2); and a buffer that ends right after a sequence count is refused
(rmw_fastrtps logs "sequence size exceeds remaining buffer" and reads an empty sequence and
default fields after it, which ``FROM_MSG`` then fails on for our types). Trailing bytes after
the payload are ignored (``serialize_message`` produces some). A string of length 0 is refused
(Fast CDR refuses it); a string's value ends at its first NUL and is decoded as UTF-8 with
replacement characters (as rclpy converts it).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable
from operator import itemgetter
from typing import Any

from quad_common.layouts import (
    DECODED,
    F64,
    LAYOUTS,
    ROTOR_NAMES,
    Const,
    F64Seq,
    Layout,
    Stamp,
    StructSeq,
    Text,
    Texts,
    text_value,
)

__all__ = [
    "DECODE",
    "DECODE_ALL",
    "DECODE_PADDED",
    "ENCODE",
    "HEADER",
    "ROTOR_NAMES",
    "CdrDecodeError",
    "CdrEncodeError",
    "decode_with_frame",
    "leading_stamp_ns",
]

HEADER = b"\x00\x01\x00\x00"
"""The encapsulation header the encoders write: plain CDR, little-endian, no options."""

_NS = 1_000_000_000
_new = tuple.__new__  # builds a NamedTuple from a tuple without its Python-level __new__
_SEC = "sec"  # the slot of a bound stamp's seconds (its nanoseconds follow)


class CdrDecodeError(ValueError):
    """Bytes are not a CDR message of the expected type, or lack what the wire tuple needs.

    ``type_name`` is the ROS type (``"sensor_msgs/msg/JointState"``), ``reason`` what is wrong.
    """

    def __init__(self, type_name: str, reason: str) -> None:
        self.type_name = type_name
        self.reason = reason
        super().__init__(f"{type_name}: {reason}")


_LEADING_STAMP = struct.Struct("<iI")


def leading_stamp_ns(data: bytes | bytearray | memoryview) -> int:
    """The stamp every contract message begins with, ns, read straight from its CDR bytes.

    Each contract type starts with a ``builtin_interfaces/Time`` (``std_msgs/Header.stamp``, or
    ``/clock``'s ``clock``): int32 sec and uint32 nanosec right after the 4-byte encapsulation
    header (offset 0 of the payload is 8-aligned, so there is no padding before it).

    Raises:
        CdrDecodeError: not little-endian plain CDR, too short, or not a valid time (negative
            seconds, nanoseconds >= 1e9).
    """
    if len(data) < 12 or data[0] != 0 or data[1] not in (1, 3):
        raise CdrDecodeError("contract message", "not little-endian CDR with a leading stamp")
    sec, nsec = _LEADING_STAMP.unpack_from(data, 4)
    if sec < 0 or nsec >= _NS:
        raise CdrDecodeError("contract message", f"leading stamp {sec} s {nsec} ns is not a valid time")
    return sec * _NS + nsec


class CdrEncodeError(ValueError):
    """A wire value does not fit its message (stamp seconds outside int32, wrong tuple length,
    a non-number)."""

    def __init__(self, type_name: str, value: Any, reason: str) -> None:
        self.type_name = type_name
        self.reason = reason
        super().__init__(f"{type_name}: cannot encode {value!r}: {reason}")



# --------------------------------------------------------------------------------------------
# The fixed byte layout of one message as our encoder writes it: one Struct to encode, one to decode
# --------------------------------------------------------------------------------------------

_Slot = tuple[str, Any]  # (wire field, component index | None) or ("stamp_ns", "sec" | "nanosec")


class _Fixed:
    """The byte layout of a message whose strings and sequence counts are the constants we write.

    Tokens, in payload order: ``check`` (string lengths and contents, sequence counts and the
    encapsulation header: constants that fix the layout and that a fast decode compares),
    ``data`` (other constant field values: zero covariances, unused components), ``pad``
    (alignment) and ``var`` (one struct code per wire value, with its slot). Offsets count from
    the payload start.
    """

    def __init__(self, layout: Layout) -> None:
        self.tokens: list[tuple[str, Any, _Slot | None]] = [("check", HEADER, None)]
        self.offset = 0
        self._items(layout, layout.items)

    def _items(self, layout: Layout, items: tuple[Any, ...]) -> None:
        for it in items:
            if isinstance(it, Stamp):
                if it.bound:
                    self.var("i", ("stamp_ns", _SEC))
                    self.var("I", ("stamp_ns", "nanosec"))
                else:
                    self.data("i", 0)
                    self.data("I", 0)
            elif isinstance(it, Text):
                self.string(text_value(layout, it))
            elif isinstance(it, Texts):
                self.count(len(it.values))
                for value in it.values:
                    self.string(value)
            elif isinstance(it, Const):
                self.data(it.code, it.value)
            elif isinstance(it, F64):
                if it.field is None:
                    self.data("d", 0.0)
                else:
                    self.var("d", (it.field, it.index))
            elif isinstance(it, F64Seq):
                self.count(it.count)
                for i in range(it.count):
                    self.var("d", (it.field, i))  # type: ignore[arg-type]
            elif isinstance(it, StructSeq):
                self.count(1)
                self._items(layout, it.items)
            else:  # pragma: no cover - a new item kind needs a case here
                raise TypeError(f"{layout.key}: unknown layout item {it!r}")

    def _align(self, size: int) -> None:
        pad = -self.offset % size
        if pad:
            self.tokens.append(("pad", bytes(pad), None))
            self.offset += pad

    def var(self, code: str, slot: _Slot) -> None:
        size = struct.calcsize(code)
        self._align(size)
        self.tokens.append(("var", code, slot))
        self.offset += size

    def data(self, code: str, value: float) -> None:
        """A constant primitive (the same every message, not read by the decoders)."""
        size = struct.calcsize(code)
        self._align(size)
        self.tokens.append(("data", struct.pack(f"<{code}", value), None))
        self.offset += size

    def count(self, n: int) -> None:
        """A sequence count (uint32)."""
        self._align(4)
        self.tokens.append(("check", struct.pack("<I", n), None))
        self.offset += 4

    def string(self, text: str) -> None:
        """A string: uint32 length including the NUL, the UTF-8 bytes, the NUL."""
        self._align(4)
        raw = text.encode("utf-8") + b"\x00"
        self.tokens.append(("check", struct.pack("<I", len(raw)) + raw, None))
        self.offset += 4 + len(raw)

    def encoder(self) -> tuple[struct.Struct, list[bytes | _Slot]]:
        """The Struct of the whole message and its ``pack`` arguments in order: a constant run
        (``bytes``, one ``Ns`` item; a run of zeros is an ``Nx`` pad instead) or a slot."""
        fmt = ["<"]
        args: list[bytes | _Slot] = []
        run = bytearray()

        def flush() -> None:
            if run:
                if any(run):
                    fmt.append(f"{len(run)}s")
                    args.append(bytes(run))
                else:
                    fmt.append(f"{len(run)}x")
                run.clear()

        for kind, value, slot in self.tokens:
            if kind == "var":
                flush()
                fmt.append(value)
                args.append(slot)  # type: ignore[arg-type]
            else:
                run.extend(value)
        flush()
        return struct.Struct("".join(fmt)), args

    def decoder(self) -> tuple[struct.Struct, Callable[[tuple], Any], Any, dict[_Slot, int]]:
        """``(Struct, pick, expected, index)`` of the fast decode.

        The Struct unpacks each run of adjacent ``check`` tokens as one ``Ns`` item, skips
        padding and constant data (``x``: their bytes are not compared) and unpacks the
        variables; ``pick(t) == expected`` tells that the checked items are ours; ``index[slot]``
        is the position of a variable in the unpacked tuple.
        """
        fmt: list[str] = []
        checks: list[int] = []  # tuple positions of the checked runs
        expected: list[bytes] = []
        index: dict[_Slot, int] = {}
        items = 0  # values the Struct yields so far
        skip = 0
        last = None
        for kind, value, slot in self.tokens:
            if kind in ("pad", "data"):
                skip += len(value)
                continue
            if skip:
                fmt.append(f"{skip}x")
                skip = 0
                last = None
            if kind == "check" and last == "check":  # extends the run just before
                expected[-1] += value
                fmt[-1] = f"{len(expected[-1])}s"
                continue
            if kind == "check":
                checks.append(items)
                expected.append(value)
                fmt.append(f"{len(value)}s")
            else:
                index[slot] = items  # type: ignore[index]
                fmt.append(value)
            items += 1
            last = kind
        if skip:
            fmt.append(f"{skip}x")
        pick = itemgetter(*checks)
        return (
            struct.Struct("<" + "".join(fmt)),
            pick,
            tuple(expected) if len(checks) > 1 else expected[0],
            index,
        )


def _encode_error(type_name: str, value: Any, exc: Exception) -> CdrEncodeError:
    return CdrEncodeError(type_name, value, f"{type(exc).__name__}: {exc}")


def _fields(layout: Layout) -> tuple[str, ...]:
    return ("stamp_ns",) if layout.wire is None else layout.wire._fields


def _compile(name: str, src: str, namespace: dict[str, Any]) -> Callable:
    exec(compile(src, f"<cdr {name}>", "exec"), namespace)
    fn = namespace[name]
    fn.source = src  # type: ignore[attr-defined]
    return fn


def _make_encoder(layout: Layout) -> Callable[[Any], bytes]:
    """``wire -> bytes`` of one key, generated: unpack the tuple, one ``pack`` call.

    A tuple field whose components are packed in their own order, one after the other, is passed
    as ``*f``; one packed in another order (a quaternion) is unpacked first.
    """
    s, args = _Fixed(layout).encoder()
    fields = _fields(layout)
    pos = {f: i for i, f in enumerate(fields)}
    slots = [a for a in args if isinstance(a, tuple) and a[0] != "stamp_ns"]
    width = {f: sum(1 for g, _ in slots if g == f) for f in fields}
    starred = set()
    for f in fields[1:]:
        run = [j for j, a in enumerate(args) if isinstance(a, tuple) and a[0] == f]
        in_order = [args[j][1] for j in run] == list(range(len(run)))  # type: ignore[index]
        if in_order and run == list(range(run[0], run[0] + len(run))):
            starred.add(f)
    body = ["def encode(w):", "    try:"]
    if layout.wire is None:
        body.append("        sec, nanosec = divmod(w, NS)")
    else:
        body.append(f"        {', '.join(f'f{i}' for i in range(len(fields)))}, = w")
        body.append("        sec, nanosec = divmod(f0, NS)")
        for f in fields[1:]:
            if f not in starred and (f, None) not in slots:
                names = ", ".join(f"f{pos[f]}_{k}" for k in range(width[f]))
                body.append(f"        {names}, = f{pos[f]}")
    call: list[str] = []
    namespace: dict[str, Any] = {"NS": _NS, "pack": s.pack, "error": _encode_error, "struct": struct}
    done: set[str] = set()
    consts: list[bytes] = []
    for a in args:
        if isinstance(a, bytes):
            name = f"c{len(consts)}"
            consts.append(a)
            namespace[name] = a
            call.append(name)
        elif a[0] == "stamp_ns":
            call.append("sec" if a[1] == _SEC else "nanosec")
        elif a[0] in starred:
            if a[0] not in done:
                call.append(f"*f{pos[a[0]]}")
                done.add(a[0])
        elif a[1] is None:
            call.append(f"f{pos[a[0]]}")
        else:
            call.append(f"f{pos[a[0]]}_{a[1]}")
    body.append(f"        return pack({', '.join(call)})")
    body.append("    except (struct.error, TypeError, ValueError, IndexError) as exc:")
    body.append(f"        raise error({layout.type_name!r}, w, exc) from None")
    return _compile("encode", "\n".join(body), namespace)


def _make_builder(layout: Layout, index: dict[_Slot, int]) -> Callable[[tuple], Any]:
    """``t -> wire`` from the values at ``index[slot]`` of a tuple, generated (slices where the
    components are in order)."""
    sec = index[("stamp_ns", _SEC)]
    stamp = f"t[{sec}] * NS + t[{index[('stamp_ns', 'nanosec')]}]"
    if layout.wire is None:
        return _compile("build", f"def build(t):\n    return {stamp}", {"NS": _NS})
    parts = [stamp]
    for f in layout.wire._fields[1:]:
        if (f, None) in index:
            parts.append(f"t[{index[(f, None)]}]")
            continue
        ps = [index[(f, i)] for i in range(sum(1 for s in index if s[0] == f))]
        if ps == list(range(ps[0], ps[0] + len(ps))):
            parts.append(f"t[{ps[0]}:{ps[0] + len(ps)}]")
        else:
            parts.append("(" + ", ".join(f"t[{p}]" for p in ps) + ")")
    src = f"def build(t):\n    return new(W, ({', '.join(parts)}))"
    return _compile("build", src, {"NS": _NS, "new": _new, "W": layout.wire})


# --------------------------------------------------------------------------------------------
# General reader (actual lengths, every length checked against the buffer)
# --------------------------------------------------------------------------------------------

_I32U32 = {"<": struct.Struct("<iI").unpack_from, ">": struct.Struct(">iI").unpack_from}
_U32 = {"<": struct.Struct("<I").unpack_from, ">": struct.Struct(">I").unpack_from}


class _F64Unpackers(dict):
    """``n -> unpack_from`` of ``n`` float64 in one byte order, made on first use."""

    def __init__(self, order: str) -> None:
        super().__init__()
        self.order = order

    def __missing__(self, n: int) -> Callable[..., tuple[float, ...]]:
        fn = self[n] = struct.Struct(f"{self.order}{n}d").unpack_from
        return fn


_F64 = {e: _F64Unpackers(e) for e in "<>"}


class _Reader:
    """A cursor over one CDR buffer that checks every read against the buffer's end."""

    __slots__ = ("data", "end", "f64", "frame", "i32u32", "o", "type_name", "u32")

    def __init__(self, data: bytes | bytearray | memoryview, type_name: str) -> None:
        self.type_name = type_name
        self.data = data
        self.frame = ""
        """``header.frame_id`` once read."""
        self.end = len(data)
        if self.end < 4:
            raise CdrDecodeError(
                type_name, f"{self.end} bytes are too short for the CDR encapsulation header"
            )
        if data[0] != 0 or data[1] > 1:
            raise CdrDecodeError(
                type_name,
                f"encapsulation header {bytes(data[:4]).hex(' ')} is not plain CDR "
                "(00 00 big-endian or 00 01 little-endian)",
            )
        e = "<" if data[1] else ">"
        self.u32, self.i32u32, self.f64 = _U32[e], _I32U32[e], _F64[e]
        self.o = 4

    def fail(self, reason: str) -> CdrDecodeError:
        return CdrDecodeError(self.type_name, reason)

    def need(self, n: int, what: str) -> int:
        """Offset of the next ``n`` bytes (of ``what``), advancing past them."""
        o = self.o
        if o + n > self.end:
            raise self.fail(
                f"too short: {self.end} bytes end inside {what} (bytes {o}..{o + n} of the buffer needed)"
            )
        self.o = o + n
        return o

    def align(self, size: int) -> None:
        self.o += -(self.o - 4) % size

    def count(self, what: str, min_size: int = 0) -> int:
        """A uint32 length or count; ``min_size``: the least bytes one element takes (checked)."""
        self.align(4)
        n = self.u32(self.data, self.need(4, f"the length of {what}"))[0]
        if n * min_size > self.end - self.o:
            raise self.fail(
                f"too short: {what} counts {n} elements, at least {n * min_size} bytes, "
                f"but {self.end - self.o} bytes remain"
            )
        return n

    def stamp(self, what: str = "header.stamp") -> int:
        """builtin_interfaces/Time as integer ns."""
        self.align(4)
        sec, nanosec = self.i32u32(self.data, self.need(8, what))
        return sec * _NS + nanosec

    def string(self, what: str) -> str:
        n = self.count(what)
        if n == 0:
            raise self.fail(f"{what} has length 0 (a CDR string carries at least its NUL)")
        o = self.need(n, f"{what} ({n} bytes)")
        return bytes(self.data[o : o + n]).split(b"\x00", 1)[0].decode("utf-8", "replace")

    def skip_strings(self, what: str) -> int:
        """A sequence of strings, skipped (lengths checked); returns the count."""
        n = self.count(what, 5)  # a length and at least the NUL
        data, end, u32, o = self.data, self.end, self.u32, self.o
        for i in range(n):  # (messages are formatted only on failure: this loop is hot)
            o += -(o - 4) % 4
            if o + 4 > end:
                self.o = o
                self.need(4, f"the length of {what}[{i}]")
            m = u32(data, o)[0]
            o += 4
            if m == 0:
                raise self.fail(f"{what}[{i}] has length 0 (a CDR string carries at least its NUL)")
            if o + m > end:
                self.o = o
                self.need(m, f"{what}[{i}] ({m} bytes)")
            o += m
        self.o = o
        return n

    def f64s(self, n: int, what: str) -> tuple[float, ...]:
        """``n`` inline float64 (a struct of doubles or a fixed array)."""
        self.align(8)
        return self.f64[n](self.data, self.need(8 * n, what))

    def skip_f64s(self, n: int, what: str) -> None:
        self.align(8)
        self.need(8 * n, what)

    def f64_sequence(self, width: int, what: str) -> tuple[int, int]:
        """A sequence of elements made of ``width`` float64 each: ``(count, offset of element 0)``.

        The elements are aligned only when there are some (as Fast CDR writes and reads them).
        """
        n = self.count(what)
        if not n:
            return 0, self.o
        self.align(8)
        return n, self.need(8 * width * n, f"{what} ({n} elements)")



# --------------------------------------------------------------------------------------------
# The general reader of one layout: its items walked over the actual lengths
# --------------------------------------------------------------------------------------------

_SIZE = {"b": 1, "B": 1, "h": 2, "H": 2, "i": 4, "I": 4, "q": 8, "Q": 8, "d": 8}


def _least_bytes(items: tuple[Any, ...]) -> int:
    """The fewest payload bytes ``items`` can take (padding not counted)."""
    n = 0
    for it in items:
        if isinstance(it, Stamp | F64):
            n += 8
        elif isinstance(it, Text):
            n += 5
        elif isinstance(it, Const):
            n += _SIZE[it.code]
        else:  # Texts, F64Seq, StructSeq: a count
            n += 4
    return n


def _path_of(paths: list[str]) -> str:
    """A run's name: the common parent of its items' paths (``pose.covariance``, ``pose.pose``)."""
    parts = [p.split("[", 1)[0].split(".") if p.endswith("]") else p.split(".") for p in paths]
    common: list[str] = []
    for level in zip(*parts, strict=False):
        if any(x != level[0] for x in level):
            break
        common.append(level[0])
    return ".".join(common) or f"{paths[0]}..{paths[-1]}"


class _GeneralSource:
    """Straight-line Python of one layout's general reader: one or two lines per field, in payload
    order; a sequence of messages is its first element (bound) then a loop over the rest (read,
    not kept). The values land in locals ``v<position>`` (positions of ``slots``)."""

    def __init__(self, layout: Layout, slots: dict[_Slot, int], pad: bool) -> None:
        self.slots, self.pad = slots, pad
        self.wire = "wire tuple" if layout.wire is None else layout.wire.__name__
        self.lines: list[str] = []
        self.loops = 0
        self.items(layout.items, "", 1, True)

    def emit(self, depth: int, line: str) -> None:
        self.lines.append("    " * depth + line)

    def names(self, items: Any) -> tuple[list[str], list[int]]:
        """(``v<pos>`` of each bound float64, its position among ``items``)."""
        bound = [(k, f) for k, f in enumerate(items) if f.field is not None]
        return [f"v{self.slots[(f.field, f.index)]}" for _, f in bound], [k for k, _ in bound]

    def items(self, items: tuple[Any, ...], prefix: str, depth: int, bind: bool) -> None:
        """``prefix``: the path so far, an f-string body (``points[{i0}].``)."""
        run: list[F64] = []
        for k, it in enumerate(items):
            if isinstance(it, F64):
                run.append(it)
                nxt = items[k + 1] if k + 1 < len(items) else None
                if isinstance(nxt, F64) and (nxt.field is None) == (it.field is None):
                    continue
                self.f64s(run, prefix, depth, bind)
                run = []
            else:
                self.item(it, prefix, depth, bind)

    def f64s(self, run: list[F64], prefix: str, depth: int, bind: bool) -> None:
        what = f'f"{prefix}{_path_of([f.path for f in run])}"'
        if not bind or run[0].field is None:
            self.emit(depth, f"r.skip_f64s({len(run)}, {what})")
        else:
            self.emit(depth, f"{', '.join(self.names(run)[0])}, = r.f64s({len(run)}, {what})")

    def item(self, it: Any, prefix: str, depth: int, bind: bool) -> None:
        what = f'f"{prefix}{it.path}"'
        if isinstance(it, Stamp):
            if bind and it.bound:
                sec = self.slots[("stamp_ns", _SEC)]
                self.emit(depth, "r.align(4)")
                self.emit(depth, f"v{sec}, v{sec + 1} = r.i32u32(data, r.need(8, {what}))")
            else:
                self.emit(depth, f"r.stamp({what})")
        elif isinstance(it, Text):
            frame = prefix == "" and it.path == "header.frame_id"
            self.emit(depth, f"{'frame = ' if frame else ''}r.string({what})")
        elif isinstance(it, Texts):
            self.emit(depth, f"r.skip_strings({what})")
        elif isinstance(it, Const):
            if _SIZE[it.code] > 1:
                self.emit(depth, f"r.align({_SIZE[it.code]})")
            self.emit(depth, f"r.need({_SIZE[it.code]}, {what})")
        elif isinstance(it, F64Seq):
            self.emit(depth, f"n, o = r.f64_sequence(1, {what})")
            if bind and it.count:
                names = ", ".join(f"v{self.slots[(it.field, i)]}" for i in range(it.count))
                c = it.count
                if self.pad:
                    got = f"*(r.f64[min(n, {c})](data, o) if n else ())"  # NaN for the missing ones
                    self.emit(depth, f"{names}, = ({got}, *[NAN] * ({c} - n))[:{c}]")
                else:
                    self.emit(depth, f"if n < {c}:")
                    reason = f'f" has {{n}} elements, the wire field {it.field!r} needs {c}"'
                    self.emit(depth + 1, f"raise r.fail({what} + {reason})")
                    self.emit(depth, f"{names}, = r.f64[{c}](data, o)")
        elif isinstance(it, StructSeq):
            self.structs(it, prefix, depth, bind)
        else:  # pragma: no cover - a new item kind needs a case here
            raise TypeError(f"unknown layout item {it!r}")

    def structs(self, it: StructSeq, prefix: str, depth: int, bind: bool) -> None:
        what = f'f"{prefix}{it.path}"'
        needed = bind and any(True for _ in _bound(it.items))
        if all(isinstance(x, F64) for x in it.items):
            self.emit(depth, f"n, o = r.f64_sequence({len(it.items)}, {what})")
            if needed:
                self.emit(depth, "if n == 0:")
                self.emit(depth + 1, f'raise r.fail({what} + " is empty: the {self.wire} needs one")')
                names, at = self.names(it.items)
                self.emit(depth, f"t = r.f64[{len(it.items)}](data, o)")
                self.emit(depth, f"{', '.join(names)}, = {', '.join(f't[{k}]' for k in at)},")
            return
        i, count = f"i{self.loops}", f"count{self.loops}"  # the sequence's own count: n is reused inside
        self.loops += 1
        self.emit(depth, f"{count} = r.count({what}, {_least_bytes(it.items)})")
        first = 0
        if needed:
            self.emit(depth, f"if {count} == 0:")
            self.emit(depth + 1, f'raise r.fail({what} + " is empty: the {self.wire} needs one")')
            self.items(it.items, f"{prefix}{it.path}[0].", depth, True)
            first = 1
        self.emit(depth, f"for {i} in range({first}, {count}):" if first else f"for {i} in range({count}):")
        self.items(it.items, f"{prefix}{it.path}[{{{i}}}].", depth + 1, False)


def _bound(items: tuple[Any, ...]) -> Any:
    """The bound float64 items and sequences among ``items``, at any depth."""
    for it in items:
        if isinstance(it, StructSeq):
            yield from _bound(it.items)
        elif isinstance(it, F64 | F64Seq) and it.field is not None:
            yield it


_FrameDecoder = Callable[[Any], tuple[Any, str]]


def _make_general(layout: Layout, pad: bool) -> _FrameDecoder:
    """``bytes -> (wire, frame_id)`` of one key over the actual lengths (see :data:`DECODE`),
    generated from the layout (:class:`_GeneralSource`)."""
    slots: dict[_Slot, int] = {("stamp_ns", _SEC): 0, ("stamp_ns", "nanosec"): 1}
    for slot in _Fixed(layout).decoder()[3]:
        slots.setdefault(slot, len(slots))
    body = _GeneralSource(layout, slots, pad).lines
    values = ", ".join(f"v{i}" for i in range(len(slots)))
    head = ["def general(data):", "    r = Reader(data, NAME)", '    frame = ""']
    src = "\n".join([*head, *body, f"    return build(({values},)), frame"])
    build = _make_builder(layout, slots)
    namespace = {"Reader": _Reader, "NAME": layout.type_name, "NAN": math.nan, "build": build}
    return _compile("general", src, namespace)


class _Codec:
    """The encoder and decoders of one contract key, derived from its layout."""

    def __init__(self, layout: Layout) -> None:
        fixed = _Fixed(layout)
        self.encode = _make_encoder(layout)
        s, pick, expected, index = fixed.decoder()
        build = _make_builder(layout, index)
        self.general = _make_general(layout, pad=False)
        self.padded = _make_general(layout, pad=True)
        unpack, size, frame = s.unpack_from, s.size, layout.frame_id
        general, padded = self.general, self.padded

        def decode(data: Any) -> Any:
            if len(data) >= size:
                t = unpack(data)
                if pick(t) == expected:
                    return build(t)
            return general(data)[0]

        def decode_frame(data: Any) -> tuple[Any, str]:
            if len(data) >= size:
                t = unpack(data)
                if pick(t) == expected:
                    return build(t), frame
            return general(data)

        def decode_pad(data: Any) -> Any:
            if len(data) >= size:
                t = unpack(data)
                if pick(t) == expected:
                    return build(t)
            return padded(data)[0]

        self.decode, self.decode_frame, self.decode_pad = decode, decode_frame, decode_pad


_CODECS = {key: _Codec(layout) for key, layout in LAYOUTS.items()}

ENCODE: dict[str, Callable[[Any], bytes]] = {k: c.encode for k, c in _CODECS.items()}
"""Contract key -> ``wire -> bytes``: the CDR message (encapsulation header included) that
``serialize_message(msgs.FILL[key](msgs.new_message(key), w))`` carries, padding zeroed, cut at
the payload's end. ``"clock"`` takes the simulation time in ns. Raises :class:`CdrEncodeError`."""

DECODE_ALL: dict[str, Callable[[Any], Any]] = {k: c.decode for k, c in _CODECS.items()}
"""Contract key -> ``bytes | memoryview -> wire``, every key (see :data:`DECODE`)."""

DECODE: dict[str, Callable[[Any], Any]] = {k: DECODE_ALL[k] for k in DECODED}
"""Contract key -> ``bytes | memoryview -> wire`` for the keys nodes read: what ``msgs.FROM_MSG[key]``
gives of the deserialized message (``"clock"``: ns). Raises :class:`CdrDecodeError`."""

_WITH_FRAME: dict[str, _FrameDecoder] = {k: _CODECS[k].decode_frame for k in DECODED}
_GENERAL: dict[str, _FrameDecoder] = {k: _CODECS[k].general for k in DECODED}
"""The general readers alone (no fast path): ``(wire, frame_id)``; for tests."""


def decode_with_frame(key: str, data: bytes | bytearray | memoryview) -> tuple[Any, str]:
    """``(wire, header.frame_id)`` of the CDR bytes of contract topic ``key`` (frame ``""`` for clock).

    Raises:
        KeyError: ``key`` is not a key of :data:`DECODE`.
        CdrDecodeError: the bytes are not such a message (see :data:`DECODE`).
    """
    return _WITH_FRAME[key](data)


DECODE_PADDED: dict[str, Callable[[Any], Any]] = {k: c.decode_pad for k, c in _CODECS.items()}
"""Contract key -> :data:`DECODE_ALL` ``[key]``, except that a float64 sequence with fewer elements
than its wire field gives NaN for the missing components (an analysis keeps such a message).
Raises :class:`CdrDecodeError`."""
