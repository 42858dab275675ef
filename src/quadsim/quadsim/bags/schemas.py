"""What a ROS 2 message type is, as a bag needs it: definition text, type hash, class, CDR length.

Everything here is looked up from the ROS installation named by ``$AMENT_PREFIX_PATH`` (each
prefix's ``share/<pkg>/msg/<Type>.msg``, ``.idl`` and ``.json`` files) and cached per type:

- :func:`message_definition` -- the MCAP schema text exactly as rosbag2's MCAP storage plugin
  (its message definition source) builds it: the type's ``.msg`` text,
  then for each dependency not yet seen (depth first, each file's dependencies in sorted order)
  ``"\\n" + "=" * 80 + "\\nMSG: <pkg>/<Type>\\n"`` and that dependency's text, recursively.
  Dependencies are found with rosbag2's regular expression, named as the ``.msg`` file writes
  them (``std_msgs/Header``; a bare ``Pose`` inside ``geometry_msgs`` is ``geometry_msgs/Pose``).
  A type without a ``.msg`` file falls back to its ``.idl`` (encoding ``ros2idl``), as rosbag2.
- :func:`type_hash` -- the RIHS01 type description hash from the ``<Type>.json`` file that
  rosidl installs next to the ``.msg`` file (the ``topic_type_hash`` rosbag2 records).
- :func:`message_class` -- the rclpy message class (``import pkg.msg``, attribute ``Type``).
- :func:`cdr_fixer` -- a compiled function that finds the true end of a CDR payload and zeroes
  its alignment padding (see below).

Why hand-made (``benchmarks/cdr_codec.py``). The definition text: rosbags' ``generate_msgdef``
builds a definition from its typestore, not the installed files: comments and blank lines gone,
dependencies in another order, nested names written in full, so not the text ``ros2 bag record``
stores (which a bag of ours must equal); nothing else installed builds rosbag2's text. The hashes
are the message packages' own (their ``.json`` files; rosbags' ``hash_rihs01`` gives the same
values, ``test_bag`` checks). The fixer: the library way to the same bytes, rosbags'
``serialize_cdr(deserialize_cdr(b))``, takes about 10x its time over the graph's mix (the bag
writer runs it on every message the recorder hands over) and refuses what it exists for: the
bytes of ``serialize_message`` with the length bug below. It is generated from the installed type
support (``SLOT_TYPES``), for any message type, not from :mod:`quad_common.layouts` (which declares
only the contract's topics, with the values our encoder writes).

Why the CDR fixer exists. ``rclpy.serialization.serialize_message`` (``rmw_serialize`` of
rmw_fastrtps in Jazzy) returns as many bytes as the *estimate* of the generated
``get_serialized_size`` function, not the number of bytes the serializer wrote. The estimate
aligns the element block of every sequence of 8-byte primitives (``float64[]``, ``int64[]``,
``uint64[]``) to 8 even when the sequence is empty, while the serializer (correctly, per the CDR
rules) aligns nothing for an empty sequence. The estimate thus exceeds the payload by that
padding (plus the later alignments it shifts), and the excess is appended at the end of the
buffer: ``sensor_msgs/JointState`` with four names, four velocities and empty ``position``/
``effort`` comes out as 132 bytes where header + payload are 4 + 124; strict readers
(``rosbags``: "CDR message size mismatch") reject more than 3 trailing bytes. The payload itself
is right (other readers just ignore the tail). In addition the buffer is not cleared before
serializing, so the padding bytes the serializer skips hold whatever the allocator left there:
the same message serializes to different bytes from run to run. The fixer walks the payload's
lengths (string lengths and sequence counts, read from the bytes; everything else is known from
the type), cuts the buffer at the true end and, optionally, zeroes every padding byte, which makes
the bytes a pure function of the message (they then equal what an independent CDR serializer,
e.g. ``rosbags``, writes).
"""

from __future__ import annotations

import functools
import importlib
import json
import os
import re
import struct
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

__all__ = [
    "CdrError",
    "MessageDefinition",
    "UnknownMessageTypeError",
    "cdr_fixer",
    "has_length_bug",
    "interface_file",
    "message_class",
    "message_definition",
    "prefixes",
    "split_type_name",
    "type_hash",
]

_SEPARATOR = "=" * 80 + "\n"

# rosbag2_storage_mcap's expressions (message_definition_cache.cpp), same semantics in Python's re.
_PACKAGE_TYPENAME_RE = re.compile(r"^([a-zA-Z][a-zA-Z0-9_]*)/((?:msg|srv)/)?([a-zA-Z][a-zA-Z0-9_]*)$")
_MSG_FIELD_TYPE_RE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_IDL_FIELD_TYPE_RE = re.compile(r"(?:^|\n)#include\s+(?:\"|<)([a-zA-Z0-9_/]+)\.idl(?:\"|>)")
_PRIMITIVE_TYPES = frozenset(
    (
        "bool", "byte", "char", "float32", "float64", "int8", "uint8",
        "int16", "uint16", "int32", "uint32", "int64", "uint64", "string",
    )
)  # fmt: skip
_FULL_TYPE_RE = re.compile(r"^([a-zA-Z][a-zA-Z0-9_]*)/msg/([a-zA-Z][a-zA-Z0-9_]*)$")


class UnknownMessageTypeError(ValueError):
    """A message type name is malformed, or its definition, hash or class cannot be found.

    ``type_name`` is the name asked for; the message says what was looked for and where
    (the paths searched).
    """

    def __init__(self, type_name: str, reason: str) -> None:
        self.type_name = type_name
        self.reason = reason
        super().__init__(f"message type {type_name!r}: {reason}")


class CdrError(ValueError):
    """Bytes are not a CDR payload of the type they are said to be (too short, bad header)."""


class MessageDefinition(NamedTuple):
    """An MCAP schema's encoding and data."""

    encoding: str
    """``"ros2msg"`` or ``"ros2idl"``."""
    text: str
    """The full definition text (the MCAP schema data, UTF-8)."""


def split_type_name(type_name: str) -> tuple[str, str]:
    """``"sensor_msgs/msg/Imu"`` -> ``("sensor_msgs", "Imu")``; other forms are refused.

    Raises:
        UnknownMessageTypeError: not of the form ``<package>/msg/<Type>``.
    """
    if not isinstance(type_name, str):
        raise UnknownMessageTypeError(repr(type_name), "a type name must be a string")
    match = _FULL_TYPE_RE.match(type_name)
    if match is None:
        raise UnknownMessageTypeError(type_name, "expected the form <package>/msg/<Type>")
    return match.group(1), match.group(2)


def prefixes() -> tuple[Path, ...]:
    """The install prefixes searched, in order: ``$AMENT_PREFIX_PATH``, else ``sys.prefix``."""
    raw = os.environ.get("AMENT_PREFIX_PATH", "")
    found = tuple(Path(p) for p in raw.split(os.pathsep) if p)
    return found or (Path(sys.prefix),)


def interface_file(package: str, subfolder: str, name: str, ext: str) -> Path | None:
    """``<prefix>/share/<package>/<subfolder>/<name>.<ext>`` of the first prefix that has it."""
    for prefix in prefixes():
        path = prefix / "share" / package / subfolder / f"{name}.{ext}"
        if path.is_file():
            return path
    return None


def _searched(package: str, subfolder: str, name: str, ext: str) -> str:
    paths = [str(p / "share" / package / subfolder / f"{name}.{ext}") for p in prefixes()]
    return ", ".join(paths)


# --------------------------------------------------------------------------------------------
# Definition text (rosbag2_storage_mcap's algorithm)
# --------------------------------------------------------------------------------------------


def _msg_dependencies(text: str, package: str) -> list[str]:
    deps = set()
    for match in _MSG_FIELD_TYPE_RE.finditer(text):
        typ = match.group(1)
        if typ in _PRIMITIVE_TYPES:
            continue
        deps.add(typ if "/" in typ else f"{package}/{typ}")
    return sorted(deps)


def _idl_dependencies(text: str) -> list[str]:
    return sorted({m.group(1) for m in _IDL_FIELD_TYPE_RE.finditer(text)})


class _DefinitionNotFound(Exception):
    """Internal control flow (falls back from .msg to .idl); never escapes this module."""

    def __init__(self, name: str, where: str) -> None:
        self.name = name
        self.where = where
        super().__init__(name)


@functools.cache
def _load_spec(ext: str, resource: str) -> tuple[str, tuple[str, ...]]:
    match = _PACKAGE_TYPENAME_RE.match(resource)
    if match is None:
        raise UnknownMessageTypeError(resource, "dependency name not understood")
    package, namespace, name = match.group(1), (match.group(2) or "msg/").rstrip("/"), match.group(3)
    path = interface_file(package, namespace, name, ext)
    if path is None:
        raise _DefinitionNotFound(resource, _searched(package, namespace, name, ext))
    text = path.read_bytes().decode("utf-8")
    deps = _msg_dependencies(text, package) if ext == "msg" else _idl_dependencies(text)
    return text, tuple(deps)


def _full_text(ext: str, root: str) -> str:
    seen: set[str] = set()

    def append(resource: str, depth: int) -> str:
        if depth <= 0:
            raise UnknownMessageTypeError(root, "definition nests deeper than 50 levels")
        text, deps = _load_spec(ext, resource)
        parts = [text]
        for dep in deps:
            if dep not in seen:
                seen.add(dep)
                parts.append(f"\n{_SEPARATOR}{'MSG' if ext == 'msg' else 'IDL'}: {dep}\n")
                parts.append(append(dep, depth - 1))
        return "".join(parts)

    text = append(root, 50)
    if ext == "idl":
        text = f"{_SEPARATOR}IDL: {root}\n{text}"
    return text


@functools.cache
def message_definition(type_name: str) -> MessageDefinition:
    """The MCAP schema ``(encoding, text)`` of ``type_name``, exactly as rosbag2 Jazzy writes it.

    Raises:
        UnknownMessageTypeError: malformed name, or no ``.msg``/``.idl`` file for the type or
            one of its dependencies (the message names the files looked for).
    """
    split_type_name(type_name)
    try:
        return MessageDefinition("ros2msg", _full_text("msg", type_name))
    except _DefinitionNotFound as first:
        try:
            return MessageDefinition("ros2idl", _full_text("idl", type_name))
        except _DefinitionNotFound as second:
            raise UnknownMessageTypeError(
                type_name,
                f"no definition for {first.name} (looked for {first.where}) "
                f"nor for {second.name} (looked for {second.where})",
            ) from None


@functools.cache
def type_hash(type_name: str) -> str:
    """The RIHS01 type hash (``"RIHS01_<64 hex>"``) from the type's installed ``.json`` file.

    Raises:
        UnknownMessageTypeError: malformed name, no ``.json`` file, or no hash for the type in it.
    """
    package, name = split_type_name(type_name)
    path = interface_file(package, "msg", name, "json")
    if path is None:
        raise UnknownMessageTypeError(
            type_name, f"no type description file (looked for {_searched(package, 'msg', name, 'json')})"
        )
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        for entry in data["type_hashes"]:
            if entry["type_name"] == type_name:
                value = entry["hash_string"]
                if isinstance(value, str) and value.startswith("RIHS01_"):
                    return value
    except (ValueError, KeyError, TypeError) as exc:
        raise UnknownMessageTypeError(type_name, f"unreadable type description {path}: {exc}") from None
    raise UnknownMessageTypeError(type_name, f"no RIHS01 hash for the type in {path}")


@functools.cache
def message_class(type_name: str) -> type:
    """The rclpy message class of ``type_name`` (``from <package>.msg import <Type>``).

    Raises:
        UnknownMessageTypeError: malformed name, or the Python message package or class is missing.
    """
    package, name = split_type_name(type_name)
    try:
        module = importlib.import_module(f"{package}.msg")
    except ImportError as exc:
        raise UnknownMessageTypeError(type_name, f"cannot import {package}.msg ({exc})") from None
    cls = getattr(module, name, None)
    if not isinstance(cls, type) or not hasattr(cls, "SLOT_TYPES"):
        raise UnknownMessageTypeError(type_name, f"{package}.msg has no message class {name}")
    return cls


# --------------------------------------------------------------------------------------------
# CDR payload walker (true length, zeroed padding), compiled per type
# --------------------------------------------------------------------------------------------

_PRIMITIVE_SIZE = {
    "boolean": 1, "octet": 1, "char": 1, "int8": 1, "uint8": 1,
    "int16": 2, "uint16": 2, "short": 2, "unsigned short": 2,
    "int32": 4, "uint32": 4, "long": 4, "unsigned long": 4, "float": 4,
    "int64": 8, "uint64": 8, "long long": 8, "unsigned long long": 8, "double": 8,
}  # fmt: skip

_U32_LE = struct.Struct("<I").unpack_from
_U32_BE = struct.Struct(">I").unpack_from
_ZEROS = tuple(bytes(n) for n in range(8))


class _Unsupported(Exception):
    """Internal: a type the walker does not handle."""


def _nested_class(typ: Any) -> type:
    module = importlib.import_module(".".join(typ.namespaces))
    return getattr(module, typ.name)


def _join(a: tuple[int, int], b: tuple[int, int]) -> tuple[int, int]:
    """Weakest alignment knowledge true in both states ``(modulus, remainder)``."""
    mod = min(a[0], b[0])
    while mod > 1 and a[1] % mod != b[1] % mod:
        mod //= 2
    return mod, a[1] % mod


class _Gen:
    """Emits straight-line Python for one type; tracks the payload offset's alignment statically.

    The generated code keeps ``o`` (absolute index into the buffer, payload starts at 4) plus a
    constant ``k`` not yet added; ``(mod, rem)`` says ``o + k - 4 = rem (mod mod)``, which lets
    provably no-op alignments vanish and constant padding be zeroed without arithmetic.
    """

    def __init__(self, zero: bool, state: tuple[int, int] = (8, 0), depth: int = 0) -> None:
        self.zero = zero
        self.lines: list[str] = []
        self.mod, self.rem = state
        self.k = 0
        self.depth = depth
        self.indent = 1

    @property
    def state(self) -> tuple[int, int]:
        return self.mod, self.rem

    def emit(self, line: str) -> None:
        self.lines.append("    " * self.indent + line)

    def flush(self) -> None:
        if self.k:
            self.emit(f"o += {self.k}")
            self.k = 0

    def fixed(self, n: int) -> None:
        self.k += n
        self.rem = (self.rem + n) % self.mod

    def align(self, a: int) -> None:
        if a == 1:
            return
        if self.mod >= a:
            pad = (-self.rem) % a
            if pad:
                if self.zero:
                    self.emit(f"buf[o + {self.k}:o + {self.k + pad}] = Z[{pad}]")
                self.fixed(pad)
            return
        self.flush()
        self.emit("p = ((o + 3) & -8) + 4" if a == 8 else f"p = (o + {a - 1}) & -{a}")
        if self.zero:
            self.emit("buf[o:p] = Z[p - o]")
        self.emit("o = p")
        self.mod, self.rem = a, 0

    def read_count(self) -> str:
        """Align to 4 and read a uint32 length; returns the variable holding it."""
        self.align(4)
        var = f"n{self.depth}"
        self.emit(f"{var} = U32(buf, o + {self.k})[0]" if self.k else f"{var} = U32(buf, o)[0]")
        self.fixed(4)
        return var

    def string(self) -> None:
        var = self.read_count()
        self.emit(f"o += {self.k} + {var}" if self.k else f"o += {var}")
        self.k = 0
        self.mod, self.rem = 1, 0

    def loop(self, count: str, body: Callable[[_Gen], None], bound: bool) -> None:
        self.flush()
        if bound:
            self.emit(f"if {count} > L:")
            self.emit("    raise E")
        entry = self.state
        for _ in range(8):  # fixed point of the loop-entry alignment state (small lattice)
            probe = _Gen(self.zero, entry, self.depth + 1)
            body(probe)
            new = _join(entry, probe.state)
            if new == entry:
                break
            entry = new
        inner = _Gen(self.zero, entry, self.depth + 1)
        inner.indent = self.indent + 1
        body(inner)
        inner.flush()
        self.emit(f"for _ in range({count}):")
        self.lines.extend(inner.lines or ["    " * (self.indent + 1) + "pass"])
        self.mod, self.rem = entry

    def element(self, typ: Any) -> None:
        """Code for one value of a non-array type (basic, string or nested message)."""
        kind = type(typ).__name__
        if kind == "BasicType":
            size = _PRIMITIVE_SIZE.get(typ.typename)
            if size is None:
                raise _Unsupported(typ.typename)
            self.align(size)
            self.fixed(size)
        elif kind in ("UnboundedString", "BoundedString"):
            self.string()
        elif kind == "NamespacedType":
            self.struct(_nested_class(typ))
        else:
            raise _Unsupported(kind)

    def struct(self, cls: type) -> None:
        slots = cls.SLOT_TYPES
        if not slots:  # an empty message carries one uint8 (structure_needs_at_least_one_member)
            self.fixed(1)
            return
        for typ in slots:
            self.field(typ)

    def field(self, typ: Any) -> None:
        kind = type(typ).__name__
        if kind in ("Array", "UnboundedSequence", "BoundedSequence"):
            value = typ.value_type
            vkind = type(value).__name__
            if kind == "Array":
                count: str | None = None
                size = int(typ.size)
            else:
                count = self.read_count()
                size = 0
            if vkind == "BasicType":
                esize = _PRIMITIVE_SIZE.get(value.typename)
                if esize is None:
                    raise _Unsupported(value.typename)
                if count is None:
                    self.align(esize)
                    self.fixed(esize * size)
                elif esize == 1:
                    self.flush()
                    self.emit(f"o += {count}")
                    self.mod, self.rem = 1, 0
                else:
                    self.flush()
                    before = self.state
                    branch = _Gen(self.zero, before, self.depth + 1)
                    branch.indent = self.indent + 1
                    branch.align(esize)
                    branch.emit(
                        f"o += {branch.k} + {count} * {esize}" if branch.k else f"o += {count} * {esize}"
                    )
                    after_mod = min(branch.mod, esize)
                    after = (after_mod, branch.rem % after_mod)
                    self.emit(f"if {count}:")
                    self.lines.extend(branch.lines)
                    self.mod, self.rem = _join(before, after)
            else:
                self.loop(
                    count if count is not None else str(size), lambda g: g.element(value), count is not None
                )
        else:
            self.element(typ)


@functools.cache
def _compiled_walker(type_name: str, zero: bool) -> Callable[..., int] | None:
    cls = message_class(type_name)
    gen = _Gen(zero)
    try:
        gen.struct(cls)
    except _Unsupported:
        return None
    gen.flush()
    src = "\n".join(
        [
            "def walk(buf, U32):",
            "    L = len(buf)",
            "    o = 4",
            *gen.lines,
            "    if o > L:",
            "        raise E",
            "    return o",
        ]
    )
    namespace: dict[str, Any] = {"Z": _ZEROS, "E": CdrError}
    exec(compile(src, f"<cdr walker {type_name}>", "exec"), namespace)
    walk = namespace["walk"]
    walk.source = src  # type: ignore[attr-defined]
    return walk


def _contains_wide_sequence(cls: type, seen: set[type]) -> bool:
    if cls in seen:
        return False
    seen.add(cls)
    for typ in cls.SLOT_TYPES:
        kind = type(typ).__name__
        value = typ.value_type if kind in ("Array", "UnboundedSequence", "BoundedSequence") else typ
        vkind = type(value).__name__
        wide = vkind == "BasicType" and _PRIMITIVE_SIZE.get(value.typename, 8) >= 8
        if kind != "Array" and value is not typ and wide:
            return True
        if vkind == "NamespacedType" and _contains_wide_sequence(_nested_class(value), seen):
            return True
    return False


@functools.cache
def has_length_bug(type_name: str) -> bool:
    """Whether ``serialize_message`` can report too long a buffer for this type.

    True when the type (or a type nested in it) has a sequence of 8-byte primitives: see the
    module docstring.
    """
    return _contains_wide_sequence(message_class(type_name), set())


def cdr_fixer(
    type_name: str, *, zero_padding: bool = True
) -> Callable[[bytes | bytearray | memoryview], bytes | bytearray] | None:
    """A function mapping CDR bytes of ``type_name`` to the same payload cut at its true end.

    With ``zero_padding`` the result is a new ``bytearray`` whose alignment padding is zeroed
    (deterministic bytes); without, the input sliced (or returned as is when already exact).
    ``None`` when the type holds something the walker does not handle (``wstring``, ``wchar``,
    ``long double``): such bytes are written unchanged.

    The returned function raises :class:`CdrError` when the bytes are shorter than the type
    needs or the CDR encapsulation header is not plain CDR (``00 00`` or ``00 01``).
    """
    walk = _compiled_walker(type_name, bool(zero_padding))
    if walk is None:
        return None

    def header_error(data: bytes | bytearray | memoryview) -> CdrError:
        return CdrError(f"{type_name}: not a plain CDR payload (header {bytes(data[:4]).hex()})")

    def short_error(data: bytes | bytearray | memoryview) -> CdrError:
        return CdrError(f"{type_name}: {len(data)} bytes are too short for the payload")

    if zero_padding:

        def fix(data: bytes | bytearray | memoryview) -> bytearray:
            buf = bytearray(data)
            if len(buf) < 4 or buf[0] or buf[1] > 1:
                raise header_error(buf)
            try:
                end = walk(buf, _U32_LE if buf[1] else _U32_BE)
            except (struct.error, IndexError, CdrError):
                raise short_error(buf) from None
            if end < len(buf):
                del buf[end:]
            return buf

    else:

        def fix(data: bytes | bytearray | memoryview) -> bytes | bytearray | memoryview:
            if len(data) < 4 or data[0] or data[1] > 1:
                raise header_error(data)
            try:
                end = walk(data, _U32_LE if data[1] else _U32_BE)
            except (struct.error, IndexError, CdrError):
                raise short_error(data) from None
            return data[:end] if end < len(data) else data

    return fix
