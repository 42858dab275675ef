"""Each contract message's layout, declared once: its fields in CDR payload order, each float64
bound to a slot of its :mod:`quad_common.wire` tuple (or a constant), with its unit.

The message fill and read (:mod:`quad_ros.msgs`), the CDR codec (:mod:`quad_common.cdr`) and
the analysis columns (:mod:`quadsim.study.loader`) are derived from :data:`LAYOUTS`; a new field
or topic is one entry here (and its wire tuple). Pure: no rclpy, no message package.

A layout is a tuple of items, in payload order (the order of the ``.msg`` file's fields):

- :class:`Stamp` -- a ``builtin_interfaces/Time`` (int32 sec, uint32 nanosec) holding the wire
  tuple's ``stamp_ns`` (integer ns; ``/clock``'s value is that integer itself); with ``bound``
  false a constant zero time (``time_from_start``).
- :class:`Text` -- a constant string (:data:`FRAME`: the topic's ``frame_id`` from the contract);
  :class:`Texts` -- a constant sequence of strings.
- :class:`Const` -- another constant primitive (struct code and value).
- :class:`F64` -- one float64, bound to a wire slot (``field``, ``index``: the component of a
  tuple field, ``None`` for a scalar field) or, with ``field=None``, a constant zero.
- :class:`F64Seq` -- a ``float64[]`` written with ``count`` elements, bound to components
  ``0..count-1`` of one wire field.
- :class:`StructSeq` -- a sequence of messages written with one element (``items``, paths
  relative to the element).

Paths are the message's field paths (``pose.pose.orientation.w``); quaternions are ``x, y, z, w``
on the wire of ROS and ``(w, x, y, z)`` in the wire tuples, which the slots say.
"""

from __future__ import annotations

from typing import Any, NamedTuple

from quad_common.topics import CONTRACT, LOCKSTEP_READERS, by_key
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
    "DECODED",
    "F64",
    "FRAME",
    "LAYOUTS",
    "ROTOR_NAMES",
    "Const",
    "F64Seq",
    "Layout",
    "Stamp",
    "StructSeq",
    "Text",
    "Texts",
    "text_value",
    "wire_slots",
]

ROTOR_NAMES = ("rotor_1", "rotor_2", "rotor_3", "rotor_4")
"""JointState ``name`` of the rotor topics."""

FRAME = "<frame>"
"""A :class:`Text` value standing for the topic's ``frame_id`` (``quad_common.topics``)."""

# sensor_msgs/NavSatStatus and NavSatFix constants.
STATUS_FIX = 0
SERVICE_GPS = 1
COVARIANCE_TYPE_DIAGONAL_KNOWN = 2


class Stamp(NamedTuple):
    """builtin_interfaces/Time: the wire stamp (ns) when ``bound``, else a constant zero."""

    path: str
    bound: bool = True


class Text(NamedTuple):
    """A constant string (``FRAME``: the topic's frame id)."""

    path: str
    value: str


class Texts(NamedTuple):
    """A constant sequence of strings."""

    path: str
    values: tuple[str, ...]


class Const(NamedTuple):
    """A constant primitive: ``code`` a :mod:`struct` code (``"b"`` int8, ``"H"`` uint16...)."""

    path: str
    code: str
    value: int


class F64(NamedTuple):
    """One float64: wire slot ``field[index]`` (``index`` None: a scalar field), or a constant
    zero when ``field`` is None. ``unit``: SI unit of the value."""

    path: str
    field: str | None
    index: int | None = None
    unit: str = ""


class F64Seq(NamedTuple):
    """A float64 sequence written with ``count`` elements: components ``0..count-1`` of wire
    field ``field`` (``None`` with count 0: always empty)."""

    path: str
    field: str | None
    count: int
    unit: str = ""


class StructSeq(NamedTuple):
    """A sequence of messages written with one element; ``items`` relative to the element."""

    path: str
    items: tuple[Any, ...]


class Layout(NamedTuple):
    """One contract topic's message: ROS type, wire tuple class (None: an ``int`` of ns), items."""

    key: str
    type_name: str
    wire: type | None
    items: tuple[Any, ...]
    frame_id: str


def _vec3(path: str, field: str, unit: str) -> tuple[F64, ...]:
    return tuple(F64(f"{path}.{a}", field, i, unit) for i, a in enumerate("xyz"))


def _quat(path: str, field: str) -> tuple[F64, ...]:
    """A geometry_msgs/Quaternion (x, y, z, w) of a wire (w, x, y, z) field."""
    return tuple(F64(f"{path}.{a}", field, "wxyz".index(a), "1") for a in "xyzw")


def _zeros(path: str, n: int) -> tuple[F64, ...]:
    return tuple(F64(f"{path}[{i}]", None) for i in range(n))


def _consts(path: str, members: str) -> tuple[F64, ...]:
    return tuple(F64(f"{path}.{a}", None) for a in members)


_HEADER = (Stamp("header.stamp"), Text("header.frame_id", FRAME))

_ODOMETRY = (
    *_HEADER,
    Text("child_frame_id", "base_link"),
    *_vec3("pose.pose.position", "position", "m"),
    *_quat("pose.pose.orientation", "orientation"),
    *_zeros("pose.covariance", 36),
    *_vec3("twist.twist.linear", "linear_velocity", "m/s"),
    *_vec3("twist.twist.angular", "angular_velocity", "rad/s"),
    *_zeros("twist.covariance", 36),
)
_JOINT_STATE = (
    *_HEADER,
    Texts("name", ROTOR_NAMES),
    F64Seq("position", None, 0),
    F64Seq("velocity", "speeds", 4, "rad/s"),
    F64Seq("effort", None, 0),
)
_THRUST = F64("wrench.force.z", "thrust", None, "N")


def _vector3(field: str, unit: str) -> tuple[Any, ...]:
    return (*_HEADER, *_vec3("vector", field, unit))


def _twist(linear: str, yaw: str, unit: str) -> tuple[F64, ...]:
    return (*_vec3("linear", linear, unit), *_consts("angular", "xy"), F64("angular.z", yaw, None, unit))


def _gps_covariance(i: int) -> F64:
    """Element ``i`` of NavSatFix.position_covariance (row-major 3x3): the diagonal holds the variance."""
    diagonal = i % 4 == 0
    return F64(
        f"position_covariance[{i}]", "variance" if diagonal else None, i // 4 if diagonal else None, "m^2"
    )


_ITEMS: dict[str, tuple[type | None, tuple[Any, ...]]] = {
    "clock": (None, (Stamp("clock"),)),
    "gt_odom": (Odom, _ODOMETRY),
    "odom": (Odom, _ODOMETRY),
    "gt_rotors": (RotorSpeeds, _JOINT_STATE),
    "motor_cmd": (RotorSpeeds, _JOINT_STATE),
    "gt_disturbance": (
        Disturbance,
        (*_HEADER, *_vec3("wrench.force", "force", "N"), *_vec3("wrench.torque", "torque", "N m")),
    ),
    "gt_accel": (
        Accel,
        (*_HEADER, *_vec3("accel.linear", "linear", "m/s^2"), *_consts("accel.angular", "xyz")),
    ),
    "imu": (
        ImuSample,
        (
            *_HEADER,
            *_quat("orientation", "orientation"),
            *_zeros("orientation_covariance", 9),
            *_vec3("angular_velocity", "angular_velocity", "rad/s"),
            *_zeros("angular_velocity_covariance", 9),
            *_vec3("linear_acceleration", "linear_acceleration", "m/s^2"),
            *_zeros("linear_acceleration_covariance", 9),
        ),
    ),
    "baro": (
        BaroSample,
        (*_HEADER, F64("fluid_pressure", "pressure", None, "Pa"), F64("variance", "variance", None, "Pa^2")),
    ),
    "gps": (
        GpsSample,
        (
            *_HEADER,
            Const("status.status", "b", STATUS_FIX),
            Const("status.service", "H", SERVICE_GPS),
            F64("latitude", "latitude", None, "deg"),
            F64("longitude", "longitude", None, "deg"),
            F64("altitude", "altitude", None, "m"),
            *(_gps_covariance(i) for i in range(9)),
            Const("position_covariance_type", "B", COVARIANCE_TYPE_DIAGONAL_KNOWN),
        ),
    ),
    "mocap": (
        MocapSample,
        (*_HEADER, *_vec3("pose.position", "position", "m"), *_quat("pose.orientation", "orientation")),
    ),
    "reference": (
        ReferencePoint,
        (
            *_HEADER,
            Texts("joint_names", ("base_link",)),
            StructSeq(
                "points",
                (
                    StructSeq(
                        "transforms",
                        (*_vec3("translation", "position", "m"), *_quat("rotation", "orientation")),
                    ),
                    StructSeq("velocities", _twist("velocity", "yaw_rate", "m/s, rad/s")),
                    StructSeq("accelerations", _twist("acceleration", "yaw_acceleration", "m/s^2, rad/s^2")),
                    Stamp("time_from_start", bound=False),
                ),
            ),
        ),
    ),
    "attitude_sp": (AttitudeSetpoint, _vector3("angles", "rad")),
    "thrust_sp": (
        ThrustSetpoint,
        (*_HEADER, *_consts("wrench.force", "xy"), _THRUST, *_consts("wrench.torque", "xyz")),
    ),
    "wrench_cmd": (
        WrenchCmd,
        (*_HEADER, *_consts("wrench.force", "xy"), _THRUST, *_vec3("wrench.torque", "torque", "N m")),
    ),
    "pos_adapt": (Adaptation, _vector3("estimate", "m/s^2")),
    "att_adapt": (Adaptation, _vector3("estimate", "rad/s^2")),
}

LAYOUTS: dict[str, Layout] = {
    t.key: Layout(t.key, t.type_name, _ITEMS[t.key][0], _ITEMS[t.key][1], t.frame_id) for t in CONTRACT
}
"""Contract key -> its message layout, in contract order."""

DECODED: tuple[str, ...] = tuple(LOCKSTEP_READERS)
"""The keys the nodes read (``msgs.FROM_MSG``, ``cdr.DECODE``)."""


def text_value(layout: Layout, item: Text) -> str:
    """The string a :class:`Text` item holds for this topic (its frame id for :data:`FRAME`)."""
    return layout.frame_id if item.value == FRAME else item.value


def wire_slots(items: tuple[Any, ...]) -> list[tuple[str, int | None]]:
    """The wire slots ``(field, index)`` the items bind, in payload order."""
    out: list[tuple[str, int | None]] = []
    for it in items:
        if isinstance(it, F64) and it.field is not None:
            out.append((it.field, it.index))
        elif isinstance(it, F64Seq) and it.field is not None:
            out.extend((it.field, i) for i in range(it.count))
        elif isinstance(it, StructSeq):
            out.extend(wire_slots(it.items))
    return out


def _check() -> None:
    """Every wire field is bound once per component, so encode and decode cover the tuple."""
    for key, lay in LAYOUTS.items():
        assert by_key(key).type_name == lay.type_name
        if lay.wire is not None:
            slots = wire_slots(lay.items)
            assert len(set(slots)) == len(slots), key
            assert {f for f, _ in slots} == set(lay.wire._fields[1:]), key


_check()
