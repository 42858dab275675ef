"""The one conversion between :mod:`quad_common.wire` tuples and ROS 2 messages.

This module (and only this one in quad_common) imports message packages; the cores never do.
Every field is copied as a float64, so a value survives the trip message -> wire -> message
unchanged and the node graph computes what the direct loop computes. The conversions are
generated from each topic's layout (:mod:`quad_common.layouts`): field path <-> wire slot.

``FILL[key]`` writes into a message object the caller reuses (no allocation per message);
``FROM_MSG[key]`` builds the wire tuple from a received message (the topics nodes read);
``WIRE_FROM_MSG`` does so for every contract topic.
"""

from __future__ import annotations

import importlib
from collections import Counter
from collections.abc import Callable
from typing import Any

from builtin_interfaces.msg import Time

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
    wire_slots,
)

__all__ = [
    "FILL",
    "FROM_MSG",
    "ROTOR_NAMES",
    "WIRE_FROM_MSG",
    "message_class",
    "new_message",
    "set_stamp",
    "stamp_ns",
]

_NS = 1_000_000_000


def set_stamp(stamp: Time, ns: int) -> None:
    """builtin_interfaces/Time from integer nanoseconds."""
    stamp.sec, stamp.nanosec = divmod(ns, _NS)


def stamp_ns(stamp: Time) -> int:
    """Integer nanoseconds of a builtin_interfaces/Time."""
    return stamp.sec * _NS + stamp.nanosec


def _class(type_name: str) -> type:
    """The rclpy class of ``pkg/msg/Type`` (or ``pkg/Type``, as field types are written)."""
    package, _, name = type_name.replace("/msg/", "/").partition("/")
    return getattr(importlib.import_module(f"{package}.msg"), name)


def message_class(key: str) -> type:
    """The rclpy message class of contract topic ``key``."""
    return _class(LAYOUTS[key].type_name)


def _walk(items: tuple[Any, ...], prefix: str = "") -> list[tuple[str, Any]]:
    """``(full path, item)`` in payload order, a StructSeq's items under ``path[0].``."""
    out: list[tuple[str, Any]] = []
    for it in items:
        if isinstance(it, StructSeq):
            out.append((prefix + it.path, it))
            out.extend(_walk(it.items, f"{prefix}{it.path}[0]."))
        else:
            out.append((prefix + it.path, it))
    return out


def _resolve(msg: Any, path: str) -> tuple[Any, str]:
    """(the object holding the last field of ``path``, that field's name)."""
    parent, _, name = path.rpartition(".")
    obj = msg
    for part in parent.split(".") if parent else ():
        field, _, index = part.partition("[")
        obj = getattr(obj, field)
        if index:
            obj = obj[int(index[:-1])]
    return obj, name


def new_message(key: str) -> Any:
    """A message object for the contract topic ``key``, with its constant fields set (frame ids,
    joint names, NavSatFix status, the trajectory's single point)."""
    layout = LAYOUTS[key]
    msg = message_class(key)()
    for path, it in _walk(layout.items):
        if isinstance(it, StructSeq):
            holder, name = _resolve(msg, path)
            kind = holder.get_fields_and_field_types()[name]  # sequence<pkg/Type>
            setattr(holder, name, [_class(kind[len("sequence<") : -1])()])
        elif isinstance(it, Text | Texts | Const):
            holder, name = _resolve(msg, path)
            value = text_value(layout, it) if isinstance(it, Text) else getattr(it, "value", None)
            setattr(holder, name, list(it.values) if isinstance(it, Texts) else value)
    return msg


def _parent(path: str) -> tuple[str, str]:
    """``"pose.pose.position.x"`` -> ``("msg.pose.pose.position", ".x")``; an array element
    ``"position_covariance[4]"`` -> ``("msg.position_covariance", "[4]")``."""
    if path.endswith("]"):
        base, _, index = path.rpartition("[")
        return f"msg.{base}", f"[{index}"
    parent, _, name = path.rpartition(".")
    return (f"msg.{parent}" if parent else "msg"), f".{name}"


def _generate(name: str, lines: list[str], layout: Layout) -> Callable:
    namespace: dict[str, Any] = {"NS": _NS, "W": layout.wire}
    src = "\n".join(lines)
    exec(compile(src, f"<msgs {name} {layout.key}>", "exec"), namespace)
    fn = namespace[name]
    fn.source = src  # type: ignore[attr-defined]
    return fn


def _make_fill(layout: Layout) -> Callable[[Any, Any], Any]:
    """``(msg, wire) -> msg``: every bound field written, and the struct members the wire tuple
    leaves constant zeroed (covariance arrays keep ``new_message``'s zeros)."""
    fields = ("stamp_ns",) if layout.wire is None else layout.wire._fields
    pos = {f: i for i, f in enumerate(fields)}
    lines = ["def fill(msg, w):"]
    names = ", ".join(f"f{i}" for i in range(len(fields)))
    lines.append("    f0 = w" if layout.wire is None else f"    {names}, = w")
    groups: list[tuple[str, list[str], list[str]]] = []  # (parent, members, values)

    def add(parent: str, member: str, value: str) -> None:
        if not groups or groups[-1][0] != parent:
            groups.append((parent, [], []))
        groups[-1][1].append(member)
        groups[-1][2].append(value)

    for path, it in _walk(layout.items):
        if isinstance(it, Stamp) and it.bound:
            lines.append(f"    t = msg.{path}")
            lines.append("    t.sec, t.nanosec = divmod(f0, NS)")
        elif isinstance(it, F64) and it.field is not None:
            p = pos[it.field]
            add(*_parent(path), f"f{p}" if it.index is None else f"f{p}[{it.index}]")
        elif isinstance(it, F64) and not path.endswith("]"):
            add(*_parent(path), "0.0")
        elif isinstance(it, F64Seq) and it.field is not None:
            lines.append(f"    msg.{path} = list(f{pos[it.field]})")
    width = Counter(f for f, _ in wire_slots(layout.items))
    for k, (parent, members, values) in enumerate(groups):
        lines.append(f"    p{k} = {parent}")
        whole = values[0].partition("[")[0]  # the field when the group is all of it, in order
        field = fields[int(whole[1:])] if whole[1:].isdigit() else None
        if field is not None and values == [f"{whole}[{i}]" for i in range(width[field])]:
            values = [whole]  # unpacked: a tuple of another length raises ValueError
        lines.append(f"    {', '.join(f'p{k}{m}' for m in members)} = {', '.join(values)}")
    lines.append("    return msg")
    return _generate("fill", lines, layout)


def _make_from_msg(layout: Layout) -> Callable[[Any], Any]:
    """``msg -> wire``: the wire tuple of a received message (an ``int`` of ns for ``/clock``)."""
    lines = ["def from_msg(msg):"]
    parents: dict[str, str] = {}
    values: dict[tuple[str, int | None], str] = {}

    def ref(parent: str) -> str:
        if parent not in parents:
            parents[parent] = f"p{len(parents)}"
            lines.append(f"    {parents[parent]} = {parent}")
        return parents[parent]

    stamp = ""
    for path, it in _walk(layout.items):
        if isinstance(it, Stamp) and it.bound:
            t = ref(f"msg.{path}")
            stamp = f"{t}.sec * NS + {t}.nanosec"
        elif isinstance(it, F64) and it.field is not None:
            parent, member = _parent(path)
            value = ref(parent) + member
            # An element of a fixed array (numpy in rclpy) as a Python float, as every other field.
            values[(it.field, it.index)] = f"float({value})" if member.startswith("[") else value
        elif isinstance(it, F64Seq) and it.field is not None:
            v = ref(f"msg.{path}")
            values.update({(it.field, i): f"{v}[{i}]" for i in range(it.count)})
    if layout.wire is None:
        lines.append(f"    return {stamp}")
    else:
        parts = [stamp]
        for f in layout.wire._fields[1:]:
            if (f, None) in values:
                parts.append(values[(f, None)])
            else:
                n = sum(1 for s in values if s[0] == f)
                parts.append("(" + ", ".join(values[(f, i)] for i in range(n)) + ")")
        lines.append(f"    return W({', '.join(parts)})")
    return _generate("from_msg", lines, layout)


FILL: dict[str, Callable[[Any, Any], Any]] = {
    key: _make_fill(layout) for key, layout in LAYOUTS.items() if key != "clock"
}
"""Contract key -> filler of that topic's message from its wire tuple (``/clock``: :func:`fill_clock`)."""

fill_clock = _make_fill(LAYOUTS["clock"])
"""``(Clock, ns) -> Clock``."""

WIRE_FROM_MSG: dict[str, Callable[[Any], Any]] = {key: _make_from_msg(lay) for key, lay in LAYOUTS.items()}
"""Contract key -> builder of its wire value from a message of its type, every key."""

FROM_MSG: dict[str, Callable[[Any], Any]] = {key: WIRE_FROM_MSG[key] for key in DECODED}
"""Contract key -> builder of its wire value from a received message (the topics nodes read)."""

# The converters by name, as callers and tests use them.
fill_odom, fill_accel, fill_rotors = FILL["odom"], FILL["gt_accel"], FILL["motor_cmd"]
fill_disturbance, fill_thrust, fill_wrench_cmd = FILL["gt_disturbance"], FILL["thrust_sp"], FILL["wrench_cmd"]
fill_imu, fill_baro, fill_gps, fill_mocap = FILL["imu"], FILL["baro"], FILL["gps"], FILL["mocap"]
fill_reference, fill_attitude_sp, fill_adaptation = FILL["reference"], FILL["attitude_sp"], FILL["pos_adapt"]
clock_from_msg, odom_from_msg, accel_from_msg = FROM_MSG["clock"], FROM_MSG["odom"], FROM_MSG["gt_accel"]
rotors_from_msg, reference_from_msg = FROM_MSG["motor_cmd"], FROM_MSG["reference"]
attitude_sp_from_msg, thrust_from_msg = FROM_MSG["attitude_sp"], FROM_MSG["thrust_sp"]
