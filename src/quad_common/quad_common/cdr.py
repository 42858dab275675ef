"""CDR bytes straight from and to the :mod:`quad_common.wire` tuples, without message objects.

rclpy publishers accept serialized bytes (``publisher.publish(b)``) and raw subscriptions hand
over the received bytes (``create_subscription(..., raw=True)``); this module replaces the message
object path of :mod:`quad_common.msgs` (fill + ``serialize_message``, ``deserialize_message`` +
``*_from_msg``) on the contract topics with precompiled :class:`struct.Struct` calls. Pure
``struct`` code: no rclpy, no message package.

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
  :class:`CdrDecodeError` naming the type and what is wrong.
- :func:`decode_with_frame` -- the wire tuple and the header's ``frame_id`` (``""`` for clock).

Why hand-made (issue 17; ``benchmarks/cdr_codec.py``, section ``codec`` of ``benchmarks/run``,
measured 2026-12-20 in one run on a shared 2-core machine, over the graph's message mix): the
libraries' codecs are the message path of rclpy (``msgs.FILL`` + ``serialize_message``: 23x the
time of :data:`ENCODE`; ``deserialize_message`` + ``msgs.FROM_MSG``: 42x the time of
:data:`DECODE`) and rosbags' typestore (``serialize_cdr`` of an object built beforehand: 10x;
``deserialize_cdr`` + ``FROM_MSG``: 11x). Every node encodes every message it publishes and
decodes every message it takes, per simulation step, so the margin is kept while it stays above
2x. The general reader (another publisher's layout, off the per-step path of our own graph) is
within 2x of rosbags + ``FROM_MSG`` (1.9x); it stays because it names the field and the byte
where a message is short or wrong (the nodes log that line for bad input) and because the nodes
would otherwise need rosbags, which is not a ROS package, at run time.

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

import struct
from collections.abc import Callable
from operator import itemgetter
from typing import Any

from quad_common.topics import by_key
from quad_common.wire import (
    Accel,
    Adaptation,
    AttitudeSetpoint,
    BaroSample,
    Disturbance,
    GpsSample,
    ImuSample,
    MocapSample,
    Odom,
    ReferencePoint,
    RotorSpeeds,
    ThrustSetpoint,
    WrenchCmd,
)

__all__ = [
    "DECODE",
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

ROTOR_NAMES = ("rotor_1", "rotor_2", "rotor_3", "rotor_4")
"""JointState names of the rotor topics (as ``msgs.ROTOR_NAMES``)."""

_NS = 1_000_000_000
_new = tuple.__new__  # builds a NamedTuple from a tuple without its Python-level __new__

# sensor_msgs/NavSatStatus and NavSatFix constants that msgs.new_message sets.
_STATUS_FIX = 0
_SERVICE_GPS = 1
_COVARIANCE_TYPE_DIAGONAL_KNOWN = 2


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
# Layout of one fixed-shape message: one Struct to encode, one to decode
# --------------------------------------------------------------------------------------------


class _Layout:
    """The byte layout of a message whose strings and sequence counts are the constants we write.

    Tokens, in payload order: ``check`` (string lengths and contents, sequence counts and the
    encapsulation header: constants that fix the layout and that a fast decode compares),
    ``data`` (other constant field values: zero covariances, unused components), ``pad``
    (alignment) and ``var`` (one struct code per wire value). Offsets count from the payload start.
    """

    def __init__(self, type_name: str) -> None:
        self.type_name = type_name
        self.tokens: list[tuple[str, Any, str | None]] = [("check", HEADER, None)]
        self.offset = 0

    def _align(self, size: int) -> None:
        pad = -self.offset % size
        if pad:
            self.tokens.append(("pad", bytes(pad), None))
            self.offset += pad

    def var(self, code: str, n: int = 1, name: str | None = None) -> None:
        """``n`` variable primitives of struct ``code``; ``name`` labels the first one."""
        size = struct.calcsize(code)
        self._align(size)
        for i in range(n):
            self.tokens.append(("var", code, name if i == 0 else None))
        self.offset += size * n

    def data(self, code: str, *values: float) -> None:
        """Constant primitives (the same every message, not read by the decoders)."""
        size = struct.calcsize(code)
        self._align(size)
        raw = struct.pack(f"<{len(values)}{code}", *values)
        self.tokens.append(("data", raw, None))
        self.offset += len(raw)

    def zeros(self, n: int) -> None:
        """``n`` constant float64 zeros (covariances, unused components)."""
        self.data("d", *([0.0] * n))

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

    def header(self, frame_id: str) -> None:
        """std_msgs/Header: stamp (variables ``sec``, ``nanosec``) and the constant frame_id."""
        self.var("i", name="sec")
        self.var("I")
        self.string(frame_id)

    def encoder(self) -> tuple[struct.Struct, tuple[bytes, ...]]:
        """The Struct of the whole message and its constant runs, in the order ``pack`` takes them.

        Each run of constant bytes between two variables is one ``Ns`` item (a ``pack`` argument),
        or ``Nx`` when it is all zeros.
        """
        fmt = ["<"]
        consts: list[bytes] = []
        run = bytearray()

        def flush() -> None:
            if run:
                if any(run):
                    fmt.append(f"{len(run)}s")
                    consts.append(bytes(run))
                else:
                    fmt.append(f"{len(run)}x")
                run.clear()

        for kind, value, _ in self.tokens:
            if kind == "var":
                flush()
                fmt.append(value)
            else:
                run.extend(value)
        flush()
        return struct.Struct("".join(fmt)), tuple(consts)

    def decoder(self) -> tuple[struct.Struct, Callable[[tuple], Any], Any, dict[str, int]]:
        """``(Struct, pick, expected, index)`` of the fast decode.

        The Struct unpacks each run of adjacent ``check`` tokens as one ``Ns`` item, skips
        padding and constant data (``x``: their bytes are not compared) and unpacks the
        variables; ``pick(t) == expected`` tells that the checked items are ours; ``index[name]``
        is the position in the unpacked tuple of a named variable.
        """
        fmt: list[str] = []
        checks: list[int] = []  # tuple positions of the checked runs
        expected: list[bytes] = []
        index: dict[str, int] = {}
        items = 0  # values the Struct yields so far
        skip = 0
        last = None
        for kind, value, name in self.tokens:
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
                if name is not None:
                    index[name] = items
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


def _type_name(key: str) -> str:
    return by_key(key).type_name


def _encode_error(type_name: str, value: Any, exc: Exception) -> CdrEncodeError:
    return CdrEncodeError(type_name, value, f"{type(exc).__name__}: {exc}")


# --------------------------------------------------------------------------------------------
# General reader (actual lengths, every length checked against the buffer)
# --------------------------------------------------------------------------------------------

_I32U32 = {"<": struct.Struct("<iI").unpack_from, ">": struct.Struct(">iI").unpack_from}
_U32 = {"<": struct.Struct("<I").unpack_from, ">": struct.Struct(">I").unpack_from}
_F64 = {e: {n: struct.Struct(f"{e}{n}d").unpack_from for n in (1, 3, 4, 6, 7)} for e in "<>"}


class _Reader:
    """A cursor over one CDR buffer that checks every read against the buffer's end."""

    __slots__ = ("data", "end", "f64", "i32u32", "o", "type_name", "u32")

    def __init__(self, data: bytes | bytearray | memoryview, type_name: str) -> None:
        self.type_name = type_name
        self.data = data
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
# Codec factories, one per message type
# --------------------------------------------------------------------------------------------

_Decoder = Callable[[Any], Any]
_FrameDecoder = Callable[[Any], tuple[Any, str]]


def _decoders(
    lay: _Layout, frame: str, build: Callable[[tuple], Any], general: _FrameDecoder
) -> tuple[_Decoder, _FrameDecoder, _FrameDecoder]:
    """The fast-path-first ``decode`` and ``decode_with_frame`` of one key, and ``general``."""
    s, pick, expected, _ = lay.decoder()
    unpack, size = s.unpack_from, s.size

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

    return decode, decode_frame, general


def _clock() -> tuple[Callable, _Decoder, _FrameDecoder, _FrameDecoder]:
    name = "rosgraph_msgs/msg/Clock"
    lay = _Layout(name)
    lay.var("i", name="sec")
    lay.var("I")
    s, (h,) = lay.encoder()
    pack = s.pack

    def encode(ns: int) -> bytes:
        try:
            sec, nanosec = divmod(ns, _NS)
            return pack(h, sec, nanosec)
        except (struct.error, TypeError) as exc:
            raise _encode_error(name, ns, exc) from None

    def build(t: tuple) -> int:
        return t[1] * _NS + t[2]

    def general(data: Any) -> tuple[int, str]:
        return _Reader(data, name).stamp("clock"), ""

    return (encode, *_decoders(lay, "", build, general))


def _odometry(key: str) -> tuple[Callable, _Decoder, _FrameDecoder, _FrameDecoder]:
    name = _type_name(key)
    frame = by_key(key).frame_id
    lay = _Layout(name)
    lay.header(frame)
    lay.string("base_link")  # child_frame_id
    lay.var("d", 3, name="position")
    lay.var("d", 4, name="orientation")  # x, y, z, w
    lay.zeros(36)
    lay.var("d", 3, name="linear")
    lay.var("d", 3, name="angular")
    lay.zeros(36)
    s, (h, c0) = lay.encoder()
    pack = s.pack

    def encode(w: Odom) -> bytes:
        try:
            sec, nanosec = divmod(w.stamp_ns, _NS)
            qw, qx, qy, qz = w.orientation
            return pack(
                h, sec, nanosec, c0, *w.position, qx, qy, qz, qw, *w.linear_velocity, *w.angular_velocity
            )
        except (struct.error, TypeError, ValueError) as exc:
            raise _encode_error(name, w, exc) from None

    ix = lay.decoder()[3]
    s0, p, v = ix["sec"], ix["position"], ix["linear"]
    quat = itemgetter(p + 6, p + 3, p + 4, p + 5)  # (w, x, y, z) of the message's x, y, z, w

    def build(t: tuple) -> Odom:
        return _new(
            Odom,
            (
                t[s0] * _NS + t[s0 + 1],
                t[p : p + 3],
                quat(t),
                t[v : v + 3],
                t[v + 3 : v + 6],
            ),
        )

    def general(data: Any) -> tuple[Odom, str]:
        r = _Reader(data, name)
        ns = r.stamp()
        frame_id = r.string("header.frame_id")
        r.string("child_frame_id")
        pose = r.f64s(7, "pose.pose")
        r.skip_f64s(36, "pose.covariance")
        twist = r.f64s(6, "twist.twist")
        r.skip_f64s(36, "twist.covariance")
        return Odom(ns, pose[0:3], (pose[6], pose[3], pose[4], pose[5]), twist[0:3], twist[3:6]), frame_id

    return (encode, *_decoders(lay, frame, build, general))


def _joint_state(key: str) -> tuple[Callable, _Decoder, _FrameDecoder, _FrameDecoder]:
    name = _type_name(key)
    frame = by_key(key).frame_id
    lay = _Layout(name)
    lay.header(frame)
    lay.count(len(ROTOR_NAMES))
    for rotor in ROTOR_NAMES:
        lay.string(rotor)
    lay.count(0)  # position
    lay.count(4)  # velocity
    lay.var("d", 4, name="velocity")
    lay.count(0)  # effort (all zero bytes: an x pad of the Struct)
    s, (h, c0) = lay.encoder()
    pack = s.pack

    def encode(w: RotorSpeeds) -> bytes:
        try:
            sec, nanosec = divmod(w.stamp_ns, _NS)
            return pack(h, sec, nanosec, c0, *w.speeds)
        except (struct.error, TypeError) as exc:
            raise _encode_error(name, w, exc) from None

    ix = lay.decoder()[3]
    s0, v = ix["sec"], ix["velocity"]

    def build(t: tuple) -> RotorSpeeds:
        return _new(RotorSpeeds, (t[s0] * _NS + t[s0 + 1], t[v : v + 4]))

    def general(data: Any) -> tuple[RotorSpeeds, str]:
        r = _Reader(data, name)
        ns = r.stamp()
        frame_id = r.string("header.frame_id")
        r.skip_strings("name")
        r.f64_sequence(1, "position")
        n, o = r.f64_sequence(1, "velocity")
        r.f64_sequence(1, "effort")
        if n < 4:
            raise r.fail(f"velocity has {n} elements, the 4 rotor speeds need 4")
        return RotorSpeeds(ns, r.f64[4](data, o)), frame_id

    return (encode, *_decoders(lay, frame, build, general))


def _wrench_stamped(
    key: str, kind: str
) -> tuple[Callable, _Decoder | None, _FrameDecoder | None, _FrameDecoder | None]:
    """``kind``: ``"disturbance"`` (force, torque), ``"thrust"`` (force.z), ``"wrench"`` (force.z,
    torque)."""
    name = _type_name(key)
    frame = by_key(key).frame_id
    lay = _Layout(name)
    lay.header(frame)
    if kind == "disturbance":
        lay.var("d", 3, name="force")
    else:
        lay.zeros(2)
        lay.var("d", name="thrust")
    if kind == "thrust":
        lay.zeros(3)
    else:
        lay.var("d", 3, name="torque")
    s, (h, c0) = lay.encoder()
    pack = s.pack

    if kind == "disturbance":

        def encode(w: Disturbance) -> bytes:
            try:
                sec, nanosec = divmod(w.stamp_ns, _NS)
                return pack(h, sec, nanosec, c0, *w.force, *w.torque)
            except (struct.error, TypeError) as exc:
                raise _encode_error(name, w, exc) from None

    elif kind == "thrust":

        def encode(w: ThrustSetpoint) -> bytes:
            try:
                sec, nanosec = divmod(w.stamp_ns, _NS)
                return pack(h, sec, nanosec, c0, w.thrust)
            except (struct.error, TypeError) as exc:
                raise _encode_error(name, w, exc) from None

    else:

        def encode(w: WrenchCmd) -> bytes:
            try:
                sec, nanosec = divmod(w.stamp_ns, _NS)
                return pack(h, sec, nanosec, c0, w.thrust, *w.torque)
            except (struct.error, TypeError) as exc:
                raise _encode_error(name, w, exc) from None

    if kind != "thrust":
        return encode, None, None, None
    ix = lay.decoder()[3]
    s0, f = ix["sec"], ix["thrust"]

    def build(t: tuple) -> ThrustSetpoint:
        return _new(ThrustSetpoint, (t[s0] * _NS + t[s0 + 1], t[f]))

    def general(data: Any) -> tuple[ThrustSetpoint, str]:
        r = _Reader(data, name)
        ns = r.stamp()
        frame_id = r.string("header.frame_id")
        wrench = r.f64s(6, "wrench")
        return ThrustSetpoint(ns, wrench[2]), frame_id

    return (encode, *_decoders(lay, frame, build, general))


def _accel_stamped(key: str) -> tuple[Callable, _Decoder, _FrameDecoder, _FrameDecoder]:
    name = _type_name(key)
    frame = by_key(key).frame_id
    lay = _Layout(name)
    lay.header(frame)
    lay.var("d", 3, name="linear")
    lay.zeros(3)  # angular
    s, (h, c0) = lay.encoder()
    pack = s.pack

    def encode(w: Accel) -> bytes:
        try:
            sec, nanosec = divmod(w.stamp_ns, _NS)
            return pack(h, sec, nanosec, c0, *w.linear)
        except (struct.error, TypeError) as exc:
            raise _encode_error(name, w, exc) from None

    ix = lay.decoder()[3]
    s0, a = ix["sec"], ix["linear"]

    def build(t: tuple) -> Accel:
        return _new(Accel, (t[s0] * _NS + t[s0 + 1], t[a : a + 3]))

    def general(data: Any) -> tuple[Accel, str]:
        r = _Reader(data, name)
        ns = r.stamp()
        frame_id = r.string("header.frame_id")
        accel = r.f64s(6, "accel")
        return Accel(ns, accel[0:3]), frame_id

    return (encode, *_decoders(lay, frame, build, general))


def _vector3_stamped(key: str, wire_type: type) -> tuple[Callable, _Decoder, _FrameDecoder, _FrameDecoder]:
    """AttitudeSetpoint (``angles``) or Adaptation (``estimate``): header + vector."""
    name = _type_name(key)
    frame = by_key(key).frame_id
    lay = _Layout(name)
    lay.header(frame)
    lay.var("d", 3, name="vector")
    s, (h, c0) = lay.encoder()
    pack = s.pack

    def encode(w: AttitudeSetpoint | Adaptation) -> bytes:
        try:
            sec, nanosec = divmod(w[0], _NS)
            return pack(h, sec, nanosec, c0, *w[1])
        except (struct.error, TypeError) as exc:
            raise _encode_error(name, w, exc) from None

    ix = lay.decoder()[3]
    s0, v = ix["sec"], ix["vector"]

    def build(t: tuple) -> Any:
        return _new(wire_type, (t[s0] * _NS + t[s0 + 1], t[v : v + 3]))

    def general(data: Any) -> tuple[Any, str]:
        r = _Reader(data, name)
        ns = r.stamp()
        frame_id = r.string("header.frame_id")
        return wire_type(ns, r.f64s(3, "vector")), frame_id

    return (encode, *_decoders(lay, frame, build, general))


def _reference(key: str) -> tuple[Callable, _Decoder, _FrameDecoder, _FrameDecoder]:
    name = _type_name(key)
    frame = by_key(key).frame_id
    lay = _Layout(name)
    lay.header(frame)
    lay.count(1)
    lay.string("base_link")  # joint_names
    lay.count(1)  # points
    lay.count(1)  # transforms
    lay.var("d", 3, name="translation")
    lay.var("d", 4, name="rotation")  # x, y, z, w
    lay.count(1)  # velocities
    lay.var("d", 3, name="velocity")
    lay.zeros(2)
    lay.var("d", name="yaw_rate")
    lay.count(1)  # accelerations
    lay.var("d", 3, name="acceleration")
    lay.zeros(2)
    lay.var("d", name="yaw_acceleration")
    lay.data("i", 0)  # time_from_start.sec
    lay.data("I", 0)  # time_from_start.nanosec
    s, (h, c0, c1, c2) = lay.encoder()
    pack = s.pack

    def encode(w: ReferencePoint) -> bytes:
        try:
            sec, nanosec = divmod(w.stamp_ns, _NS)
            qw, qx, qy, qz = w.orientation
            return pack(
                h, sec, nanosec, c0, *w.position, qx, qy, qz, qw, c1, *w.velocity, w.yaw_rate,
                c2, *w.acceleration, w.yaw_acceleration,
            )  # fmt: skip
        except (struct.error, TypeError, ValueError) as exc:
            raise _encode_error(name, w, exc) from None

    ix = lay.decoder()[3]
    s0, p, v, a = ix["sec"], ix["translation"], ix["velocity"], ix["acceleration"]
    quat = itemgetter(p + 6, p + 3, p + 4, p + 5)  # (w, x, y, z) of the message's x, y, z, w

    def build(t: tuple) -> ReferencePoint:
        return _new(
            ReferencePoint,
            (
                t[s0] * _NS + t[s0 + 1],
                t[p : p + 3],
                quat(t),
                t[v : v + 3],
                t[a : a + 3],
                t[v + 3],
                t[a + 3],
            ),
        )

    def general(data: Any) -> tuple[ReferencePoint, str]:
        r = _Reader(data, name)
        ns = r.stamp()
        frame_id = r.string("header.frame_id")
        r.skip_strings("joint_names")
        points = r.count("points", 20)  # three counts and time_from_start
        if points == 0:
            raise r.fail("points is empty: the reference needs one trajectory point")
        first: list[int] = []
        for i in range(points):
            for field, width in (("transforms", 7), ("velocities", 6), ("accelerations", 6)):
                n, o = r.f64_sequence(width, f"points[{i}].{field}")
                if i == 0:
                    if n == 0:
                        raise r.fail(f"points[0].{field} is empty: the reference needs one")
                    first.append(o)
            r.stamp(f"points[{i}].time_from_start")
        f64 = r.f64
        tf, vel, acc = f64[7](data, first[0]), f64[6](data, first[1]), f64[6](data, first[2])
        wire = ReferencePoint(ns, tf[0:3], (tf[6], tf[3], tf[4], tf[5]), vel[0:3], acc[0:3], vel[5], acc[5])
        return wire, frame_id

    return (encode, *_decoders(lay, frame, build, general))


def _imu(key: str) -> Callable[[ImuSample], bytes]:
    name = _type_name(key)
    lay = _Layout(name)
    lay.header(by_key(key).frame_id)
    lay.var("d", 4)  # orientation x, y, z, w
    lay.zeros(9)
    lay.var("d", 3)  # angular_velocity
    lay.zeros(9)
    lay.var("d", 3)  # linear_acceleration
    lay.zeros(9)
    s, (h, c0) = lay.encoder()
    pack = s.pack

    def encode(w: ImuSample) -> bytes:
        try:
            sec, nanosec = divmod(w.stamp_ns, _NS)
            qw, qx, qy, qz = w.orientation
            return pack(h, sec, nanosec, c0, qx, qy, qz, qw, *w.angular_velocity, *w.linear_acceleration)
        except (struct.error, TypeError, ValueError) as exc:
            raise _encode_error(name, w, exc) from None

    return encode


def _fluid_pressure(key: str) -> Callable[[BaroSample], bytes]:
    name = _type_name(key)
    lay = _Layout(name)
    lay.header(by_key(key).frame_id)
    lay.var("d", 2)  # fluid_pressure, variance
    s, (h, c0) = lay.encoder()
    pack = s.pack

    def encode(w: BaroSample) -> bytes:
        try:
            sec, nanosec = divmod(w.stamp_ns, _NS)
            return pack(h, sec, nanosec, c0, w.pressure, w.variance)
        except (struct.error, TypeError) as exc:
            raise _encode_error(name, w, exc) from None

    return encode


def _nav_sat_fix(key: str) -> Callable[[GpsSample], bytes]:
    name = _type_name(key)
    lay = _Layout(name)
    lay.header(by_key(key).frame_id)
    lay.data("b", _STATUS_FIX)  # status.status (int8)
    lay.data("H", _SERVICE_GPS)  # status.service (uint16)
    lay.var("d", 3)  # latitude, longitude, altitude
    lay.var("d")  # position_covariance: diagonal x
    lay.zeros(3)
    lay.var("d")  # diagonal y
    lay.zeros(3)
    lay.var("d")  # diagonal z
    lay.data("B", _COVARIANCE_TYPE_DIAGONAL_KNOWN)
    s, (h, c0, c1) = lay.encoder()
    pack = s.pack

    def encode(w: GpsSample) -> bytes:
        try:
            sec, nanosec = divmod(w.stamp_ns, _NS)
            vx, vy, vz = w.variance
            return pack(h, sec, nanosec, c0, w.latitude, w.longitude, w.altitude, vx, vy, vz, c1)
        except (struct.error, TypeError, ValueError) as exc:
            raise _encode_error(name, w, exc) from None

    return encode


def _pose_stamped(key: str) -> Callable[[MocapSample], bytes]:
    name = _type_name(key)
    lay = _Layout(name)
    lay.header(by_key(key).frame_id)
    lay.var("d", 3)  # position
    lay.var("d", 4)  # orientation x, y, z, w
    s, (h, c0) = lay.encoder()
    pack = s.pack

    def encode(w: MocapSample) -> bytes:
        try:
            sec, nanosec = divmod(w.stamp_ns, _NS)
            qw, qx, qy, qz = w.orientation
            return pack(h, sec, nanosec, c0, *w.position, qx, qy, qz, qw)
        except (struct.error, TypeError, ValueError) as exc:
            raise _encode_error(name, w, exc) from None

    return encode


# --------------------------------------------------------------------------------------------
# The tables
# --------------------------------------------------------------------------------------------


def _build() -> tuple[dict, dict, dict, dict]:
    encode: dict[str, Callable[[Any], bytes]] = {}
    decode: dict[str, _Decoder] = {}
    with_frame: dict[str, _FrameDecoder] = {}
    general: dict[str, _FrameDecoder] = {}

    def add(key: str, codec: tuple) -> None:
        encode[key] = codec[0]
        if codec[1] is not None:
            decode[key], with_frame[key], general[key] = codec[1:]

    add("clock", _clock())
    add("gt_odom", _odometry("gt_odom"))
    add("odom", _odometry("odom"))
    add("gt_rotors", (_joint_state("gt_rotors")[0], None, None, None))
    add("motor_cmd", _joint_state("motor_cmd"))
    add("gt_disturbance", _wrench_stamped("gt_disturbance", "disturbance"))
    add("gt_accel", _accel_stamped("gt_accel"))
    add("imu", (_imu("imu"), None, None, None))
    add("baro", (_fluid_pressure("baro"), None, None, None))
    add("gps", (_nav_sat_fix("gps"), None, None, None))
    add("mocap", (_pose_stamped("mocap"), None, None, None))
    add("reference", _reference("reference"))
    add("attitude_sp", _vector3_stamped("attitude_sp", AttitudeSetpoint))
    add("thrust_sp", _wrench_stamped("thrust_sp", "thrust"))
    add("wrench_cmd", _wrench_stamped("wrench_cmd", "wrench"))
    add("pos_adapt", (_vector3_stamped("pos_adapt", Adaptation)[0], None, None, None))
    add("att_adapt", (_vector3_stamped("att_adapt", Adaptation)[0], None, None, None))
    return encode, decode, with_frame, general


_TABLES = _build()

ENCODE: dict[str, Callable[[Any], bytes]] = _TABLES[0]
"""Contract key -> ``wire -> bytes``: the CDR message (encapsulation header included) that
``serialize_message(msgs.FILL[key](msgs.new_message(key), w))`` carries, padding zeroed, cut at
the payload's end. ``"clock"`` takes the simulation time in ns. Raises :class:`CdrEncodeError`."""

DECODE: dict[str, Callable[[Any], Any]] = _TABLES[1]
"""Contract key -> ``bytes | memoryview -> wire``: what ``msgs.FROM_MSG[key]`` gives of the
deserialized message (``"clock"``: ns). Raises :class:`CdrDecodeError`."""

_WITH_FRAME: dict[str, Callable[[Any], tuple[Any, str]]] = _TABLES[2]
_GENERAL: dict[str, Callable[[Any], tuple[Any, str]]] = _TABLES[3]
"""The general readers alone (no fast path): ``(wire, frame_id)``; for tests."""


def decode_with_frame(key: str, data: bytes | bytearray | memoryview) -> tuple[Any, str]:
    """``(wire, header.frame_id)`` of the CDR bytes of contract topic ``key`` (frame ``""`` for clock).

    Raises:
        KeyError: ``key`` is not a key of :data:`DECODE`.
        CdrDecodeError: the bytes are not such a message (see :data:`DECODE`).
    """
    return _WITH_FRAME[key](data)
