"""Is an input message usable? The validity rules of every contract message a node reads.

Pure (no rclpy): a node calls :func:`check` (or the compiled :func:`checker`) on each decoded wire
value with the header's ``frame_id`` (``quad_common.cdr.decode_with_frame``); a message that fails
is dropped before the lockstep gate or the handler, counted and reported (``quad_ros.rosnode``).

The rules, in the order they are tried (the first failure is reported, with the field named as in
the :mod:`quad_common.wire` tuple, ``position[2]``, ``orientation``, ``stamp_ns``, ``frame_id``):

1. ``stamp_ns``: >= 0 (else :attr:`Reason.OUT_OF_RANGE`); when the caller gives them (a
   free-running node), not older than ``max_age`` behind the newest stamp accepted on that topic
   (:attr:`Reason.STAMP_PAST`: with the default 0 s a topic's stamps may repeat but never go back --
   one publisher, reliable QoS, delivers in order) and not more than ``max_ahead`` ahead of the
   node's current time (:attr:`Reason.STAMP_FUTURE`). In lockstep the node judges the stamp by its
   producer's sequence instead (``quad_common.lockstep.StampSequence``: :attr:`Reason.STAMP_PAST`,
   :attr:`Reason.STAMP_AHEAD`, :attr:`Reason.STAMP_CONFLICT`, in ``quad_ros.rosnode``);
2. ``frame_id``: the contract's (:data:`quad_common.topics.CONTRACT`) (:attr:`Reason.WRONG_FRAME`);
3. every numeric field, in message order: each component finite (:attr:`Reason.NOT_FINITE`,
   naming the component), then the field's physical range (:class:`Limits`; positions per
   component, velocities, rates and accelerations by their Euclidean norm; quaternions
   within ``quaternion_tolerance`` of unit norm, :attr:`Reason.QUATERNION_NORM`; rotor speeds
   :attr:`Reason.ROTOR_LIMIT`; everything else :attr:`Reason.OUT_OF_RANGE`).

``docs/topics.md`` tabulates the rules per topic and field. A valid message costs one tuple unpack
and a chain of float comparisons (NaN fails every comparison, so non-finite values fall out of the
same test); only a failing one is walked field by field to name the fault.
"""

from __future__ import annotations

import enum
import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any, NamedTuple

from quad_common.frames import Quat, Vec3
from quad_common.kernels import kernel
from quad_common.params import Params, check_positive, check_range
from quad_common.topics import by_key
from quad_common.vehicle import VehicleParams

__all__ = [
    "FIELDS",
    "READERS",
    "ROTOR_MARGIN",
    "Checker",
    "Limits",
    "Reason",
    "Rejection",
    "check",
    "checker",
    "predicate",
    "view",
]


class Reason(enum.Enum):
    """Why an input message was dropped (the value is what logs and /diagnostics show)."""

    DOES_NOT_DECODE = "does not decode"
    """The bytes are not a CDR message of the topic's type (quad_common.cdr.CdrDecodeError)."""
    MALFORMED = "malformed"
    """A field of the wrong type or length (only a value built by hand; decoding never makes one)."""
    NOT_FINITE = "not finite"
    OUT_OF_RANGE = "out of range"
    QUATERNION_NORM = "quaternion norm"
    ROTOR_LIMIT = "rotor limit"
    STAMP_PAST = "stamp in the past"
    STAMP_FUTURE = "stamp in the future"
    STAMP_AHEAD = "stamp ahead of its sequence"
    """Lockstep: ahead of the producer's next stamp (quad_common.lockstep.StampSequence)."""
    BEFORE_START = "before time started"
    """Lockstep, the plant: a motor command before the plant started time (nothing of the run can
    exist before its first step, so it is another publisher's); free-running, a node on simulated
    time: any message before its first /clock (its time is unknown: no stamp can be judged)."""
    STAMP_CONFLICT = "conflicting message"
    """Lockstep: the stamp of the message taken last with other bytes: a second publisher sent
    that step (one of the two messages was not the producer's)."""
    WRONG_FRAME = "wrong frame"


class Rejection(NamedTuple):
    """A message that failed :func:`check`: the reason and the field (wire name)."""

    reason: Reason
    field: str
    """``position[2]``, ``orientation``, ``speeds[0]``, ``stamp_ns``, ``frame_id``..."""

    @property
    def stamp_usable(self) -> bool:
        """True when the message's stamp passed its checks (the fault is in its frame or content):
        in lockstep the message then says that its producer reached that step (see
        ``quad_common.lockstep.Gate.offer_unusable``)."""
        return self.field != "stamp_ns"


ROTOR_MARGIN = 20.0
"""Rotor-speed margin of :meth:`Limits.for_vehicle` over the vehicle's ``max_rotor_speed``. With the
mixer limits off (the paper's model) the attitude loop's commands have no bound of their own: in
paper-sim they reach 10.5 x w_max (15 820 rad/s on a 1500 rad/s vehicle) before the plant leaves
its envelope, and the node graph must keep reproducing the direct loop there."""


@dataclass(frozen=True)
class Limits(Params):
    """Physical ranges of the input messages (a value outside is a fault, not a manoeuvre).

    The defaults are wide: they catch corrupted, non-physical or unit-confused values, never a
    flight the cores can produce (the envelope of ``quad_dynamics`` stops a run long before).
    """

    max_position: float = 1.0e4
    """Largest |x|, |y|, |z| of a position (odometry, reference), m."""
    max_speed: float = 100.0
    """Largest linear speed (norm; odometry twist, reference velocity), m/s."""
    max_body_rate: float = 100.0
    """Largest angular speed (norm of the odometry's body rates; |yaw rate| of the reference), rad/s."""
    max_acceleration: float = 1.0e3
    """Largest linear acceleration (norm; reference, ground-truth acceleration), m/s^2."""
    max_angular_acceleration: float = 1.0e4
    """Largest |yaw acceleration| of the reference, rad/s^2."""
    quaternion_tolerance: float = 1.0e-3
    """Largest | |q| - 1 | of an orientation (the plant and the sensors publish unit quaternions,
    to rounding: 2.2e-16 measured over every scenario)."""
    max_rotor_speed: float = ROTOR_MARGIN * 1500.0
    """Largest |rotor speed| of a motor command, rad/s (default: :data:`ROTOR_MARGIN` times the
    default vehicle's max_rotor_speed; see :meth:`for_vehicle`)."""
    max_thrust: float = ROTOR_MARGIN * 4.0 * 3.5e-5 * 1500.0 * 1500.0
    """Largest collective thrust setpoint U1, N (U1 must also be >= 0; default: :data:`ROTOR_MARGIN`
    times the default vehicle's 4 alpha w_max^2)."""
    max_tilt: float = 0.5 * math.pi
    """|phi_d| and |theta_d| of an attitude setpoint must be below this, rad (pi/2: the ZYX angles
    are singular there)."""
    yaw_tolerance: float = 1.0e-6
    """|psi_d| may exceed pi by this much (rounding of a wrapped angle), rad."""
    max_age: float = 0.0
    """How far a stamp may lie behind the newest stamp accepted on its topic, s (0: never behind)."""
    max_ahead: float = 1.0
    """How far a stamp may lie ahead of the node's current time (its next lockstep step; its ROS
    clock when free-running), s."""

    def validate(self) -> None:
        check_positive(
            self,
            "max_position",
            "max_speed",
            "max_body_rate",
            "max_acceleration",
            "max_angular_acceleration",
            "max_rotor_speed",
            "max_thrust",
        )
        check_range(self, "quaternion_tolerance", 0.0, 1.0, lo_open=True, hi_open=True)
        check_range(self, "max_tilt", 0.0, 0.5 * math.pi, lo_open=True)
        check_range(self, "yaw_tolerance", 0.0, 1.0)
        check_range(self, "max_age", 0.0, 1.0e6)
        check_range(self, "max_ahead", 0.0, 1.0e6)

    @classmethod
    def for_vehicle(cls, vehicle: VehicleParams, margin: float = ROTOR_MARGIN, **changes: Any) -> Limits:
        """Limits whose rotor-speed bound is ``margin * vehicle.max_rotor_speed`` (rad/s) and whose
        thrust bound is ``margin * 4 alpha w_max^2`` (N); ``changes`` set other fields."""
        base = cls(**changes)
        w = vehicle.max_rotor_speed
        return replace(
            base,
            max_rotor_speed=margin * w,
            max_thrust=margin * 4.0 * vehicle.lift_coefficient * w * w,
        )


# --------------------------------------------------------------------------------------------
# The fields of each message, and their rules
# --------------------------------------------------------------------------------------------

_ODOM_FIELDS = (
    ("position", "position"),
    ("orientation", "quaternion"),
    ("linear_velocity", "speed"),
    ("angular_velocity", "body_rate"),
)
FIELDS: dict[str, tuple[tuple[str, str], ...]] = {
    "clock": (),
    "gt_odom": _ODOM_FIELDS,
    "odom": _ODOM_FIELDS,
    "motor_cmd": (("speeds", "rotors"),),
    "gt_accel": (("linear", "acceleration"),),
    "reference": (
        ("position", "position"),
        ("orientation", "quaternion"),
        ("velocity", "speed"),
        ("acceleration", "acceleration"),
        ("yaw_rate", "yaw_rate"),
        ("yaw_acceleration", "yaw_acceleration"),
    ),
    "attitude_sp": (("angles", "euler"),),
    "thrust_sp": (("thrust", "thrust"),),
}
"""Contract key -> its wire fields after ``stamp_ns`` with the rule of each (the keys nodes read:
those of ``quad_common.cdr.DECODE``; see also :data:`READERS`). Rules: ``position`` (each
|component| <= max_position), ``quaternion`` (4 components, | |q| - 1 | <=
quaternion_tolerance), ``speed``, ``body_rate``, ``acceleration`` (3 components, norm <= the
limit), ``rotors`` (4
components, each |w| <= max_rotor_speed), ``yaw_rate``, ``yaw_acceleration`` (a scalar, |v| <= the
limit), ``euler`` (|phi|, |theta| < max_tilt, |psi| <= pi + yaw_tolerance), ``thrust``
(0 <= U1 <= max_thrust)."""

_LENGTH = {
    "position": 3,
    "quaternion": 4,
    "speed": 3,
    "body_rate": 3,
    "acceleration": 3,
    "rotors": 4,
    "euler": 3,
    "yaw_rate": 0,
    "yaw_acceleration": 0,
    "thrust": 0,
}
"""Components of each rule's field (0: a scalar)."""

_NORM_LIMIT = {
    "speed": "max_speed",
    "body_rate": "max_body_rate",
    "acceleration": "max_acceleration",
}


def _is_finite(x: Any) -> bool | None:
    """True finite, False NaN/inf, None not a real number."""
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return None
    try:
        return math.isfinite(x)
    except OverflowError:  # an int too large for a float: finite, and out of every range
        return True


def _first_outside(
    comps: Sequence[float], labels: Sequence[str], m: float, reason: Reason
) -> Rejection | None:
    """The first component outside [-m, m], as a rejection for ``reason``; None if all are inside."""
    for c, label in zip(comps, labels, strict=True):
        if not -m <= c <= m:
            return Rejection(reason, label)
    return None


def _field_fault(name: str, rule: str, x: Any, lim: Limits) -> Rejection | None:
    """The first fault of one field (components finite first, then the rule), or None."""
    n = _LENGTH[rule]
    if n:
        if not isinstance(x, tuple) or len(x) != n:
            return Rejection(Reason.MALFORMED, name)
        comps = x
        labels = [f"{name}[{i}]" for i in range(n)]
    else:
        comps = (x,)
        labels = [name]
    for c, label in zip(comps, labels, strict=True):
        finite = _is_finite(c)
        if finite is None:
            return Rejection(Reason.MALFORMED, label)
        if not finite:
            return Rejection(Reason.NOT_FINITE, label)
    if rule == "position":
        return _first_outside(comps, labels, lim.max_position, Reason.OUT_OF_RANGE)
    if rule == "quaternion":
        n2 = sum(c * c for c in comps)
        tol = lim.quaternion_tolerance
        if not (1.0 - tol) ** 2 <= n2 <= (1.0 + tol) ** 2:
            return Rejection(Reason.QUATERNION_NORM, name)
        return None
    if rule in _NORM_LIMIT:
        m = getattr(lim, _NORM_LIMIT[rule])
        if not sum(c * c for c in comps) <= m * m:
            return Rejection(Reason.OUT_OF_RANGE, name)
        return None
    if rule == "rotors":
        return _first_outside(comps, labels, lim.max_rotor_speed, Reason.ROTOR_LIMIT)
    if rule == "euler":
        t, yaw = lim.max_tilt, math.pi + lim.yaw_tolerance
        for c, label, m in zip(comps[:2], labels[:2], (t, t), strict=True):
            if not -m < c < m:
                return Rejection(Reason.OUT_OF_RANGE, label)
        if not -yaw <= comps[2] <= yaw:
            return Rejection(Reason.OUT_OF_RANGE, labels[2])
        return None
    bounds = {
        "yaw_rate": (-lim.max_body_rate, lim.max_body_rate),
        "yaw_acceleration": (-lim.max_angular_acceleration, lim.max_angular_acceleration),
        "thrust": (0.0, lim.max_thrust),
    }[rule]
    if not bounds[0] <= x <= bounds[1]:
        return Rejection(Reason.OUT_OF_RANGE, name)
    return None


# --------------------------------------------------------------------------------------------
# Fast paths: one unpack and a chain of comparisons per message type (True: every field valid)
# --------------------------------------------------------------------------------------------


class OdomBounds(NamedTuple):
    """The ranges of :func:`odom_in_bounds` from one :class:`Limits` (public, frozen)."""

    p: float
    """Largest |coordinate|, m."""
    q_lo: float
    """Smallest |q|^2."""
    q_hi: float
    """Largest |q|^2."""
    s2: float
    """Largest speed^2, m^2/s^2."""
    r2: float
    """Largest body rate^2, rad^2/s^2."""


def odom_bounds(lim: Limits) -> OdomBounds:
    """The ranges of :func:`odom_in_bounds` and :func:`attitude_in_bounds` from ``lim``."""
    q_lo, q_hi = (1.0 - lim.quaternion_tolerance) ** 2, (1.0 + lim.quaternion_tolerance) ** 2
    s2, r2 = lim.max_speed * lim.max_speed, lim.max_body_rate * lim.max_body_rate
    return OdomBounds(lim.max_position, q_lo, q_hi, s2, r2)


@kernel
def odom_in_bounds(b: OdomBounds, v: tuple[int, Vec3, Quat, Vec3, Vec3]) -> bool:
    """The fast check of a measured state ``v`` (an :class:`~quad_common.wire.Odom`: stamp, position,
    quaternion, body velocity, body rates): True means valid; False is decided by the
    field-by-field rules (:func:`predicate`)."""
    _, (px, py, pz), (qw, qx, qy, qz), (a, bb, c), (d, e, f) = v
    p = b.p
    return (
        -p <= px <= p
        and -p <= py <= p
        and -p <= pz <= p
        and b.q_lo <= qw * qw + qx * qx + qy * qy + qz * qz <= b.q_hi
        and a * a + bb * bb + c * c <= b.s2
        and d * d + e * e + f * f <= b.r2
    )


@kernel
def attitude_in_bounds(b: OdomBounds, v: tuple[int, Quat, Vec3]) -> bool:
    """The fast check of the attitude loop's part of a measured state (stamp, quaternion, body rates)."""
    _, (qw, qx, qy, qz), (d, e, f) = v
    return b.q_lo <= qw * qw + qx * qx + qy * qy + qz * qz <= b.q_hi and d * d + e * e + f * f <= b.r2


def _fast_odom(lim: Limits) -> Callable[[Any], bool]:
    return functools.partial(odom_in_bounds, odom_bounds(lim))


def _fast_odom_attitude(lim: Limits) -> Callable[[Any], bool]:
    return functools.partial(attitude_in_bounds, odom_bounds(lim))


READERS: dict[str, tuple[str, tuple[tuple[str, str], ...]]] = {
    "odom_attitude": (
        "odom",
        (("orientation", "quaternion"), ("angular_velocity", "body_rate")),
    ),
}
"""Checks of a topic as one reader reads it: name -> (contract key, the fields it reads with their
rules). ``odom_attitude``: the attitude loop reads the orientation and body rates of ``odom`` only,
so a measured state without a position (a motion-capture dropout, quad_sensors.faults) still
steers the attitude."""
_PROJECT: dict[str, Callable[[Any], Any]] = {"odom_attitude": lambda v: (v[0], v[2], v[4])}
_FAST_READER = {"odom_attitude": _fast_odom_attitude}


def _fast_rotors(lim: Limits) -> Callable[[Any], bool]:
    m = lim.max_rotor_speed

    def ok(v: Any) -> bool:
        w1, w2, w3, w4 = v[1]
        return -m <= w1 <= m and -m <= w2 <= m and -m <= w3 <= m and -m <= w4 <= m

    return ok


def _fast_accel(lim: Limits) -> Callable[[Any], bool]:
    a2 = lim.max_acceleration * lim.max_acceleration

    def ok(v: Any) -> bool:
        a, b, c = v[1]
        return a * a + b * b + c * c <= a2

    return ok


def _fast_reference(lim: Limits) -> Callable[[Any], bool]:
    p = lim.max_position
    q_lo, q_hi = (1.0 - lim.quaternion_tolerance) ** 2, (1.0 + lim.quaternion_tolerance) ** 2
    s2, a2 = lim.max_speed * lim.max_speed, lim.max_acceleration * lim.max_acceleration
    r, ra = lim.max_body_rate, lim.max_angular_acceleration

    def ok(v: Any) -> bool:
        _, (px, py, pz), (qw, qx, qy, qz), (a, b, c), (d, e, f), yr, ya = v
        return (
            -p <= px <= p
            and -p <= py <= p
            and -p <= pz <= p
            and q_lo <= qw * qw + qx * qx + qy * qy + qz * qz <= q_hi
            and a * a + b * b + c * c <= s2
            and d * d + e * e + f * f <= a2
            and -r <= yr <= r
            and -ra <= ya <= ra
        )

    return ok


def _fast_attitude(lim: Limits) -> Callable[[Any], bool]:
    t, yaw = lim.max_tilt, math.pi + lim.yaw_tolerance

    def ok(v: Any) -> bool:
        phi, theta, psi = v[1]
        return -t < phi < t and -t < theta < t and -yaw <= psi <= yaw

    return ok


def _fast_thrust(lim: Limits) -> Callable[[Any], bool]:
    m = lim.max_thrust

    def ok(v: Any) -> bool:
        return 0.0 <= v[1] <= m

    return ok


def _fast_none(lim: Limits) -> Callable[[Any], bool]:
    return lambda v: True


_FAST: dict[str, Callable[[Limits], Callable[[Any], bool]]] = {
    "clock": _fast_none,
    "gt_odom": _fast_odom,
    "odom": _fast_odom,
    "motor_cmd": _fast_rotors,
    "gt_accel": _fast_accel,
    "reference": _fast_reference,
    "attitude_sp": _fast_attitude,
    "thrust_sp": _fast_thrust,
}

Checker = Callable[[Any, "str | None", "int | None", "int | None"], "Rejection | None"]
"""``(value, frame_id, now_ns, newest_ns) -> Rejection | None`` of one key (see :func:`check`)."""

_NS = 1_000_000_000


@functools.lru_cache(maxsize=256)
def checker(key: str, limits: Limits) -> Checker:
    """The compiled :func:`check` of contract key ``key`` under ``limits`` (cached).

    Raises:
        KeyError: ``key`` is not a key of :data:`FIELDS` (a topic no node reads).
    """
    if key in READERS:
        topic, fields = READERS[key]
        fast = _FAST_READER[key](limits)
    else:
        topic, fields = key, FIELDS[key]
        fast = _FAST[key](limits)
    project = _PROJECT.get(key)
    expected = by_key(topic).frame_id
    age = round(limits.max_age * _NS)
    ahead = round(limits.max_ahead * _NS)
    is_clock = key == "clock"
    n_fields = len(fields) + 1

    def slow(value: Any) -> Rejection | None:
        for (name, rule), x in zip(fields, value[1:], strict=True):
            fault = _field_fault(name, rule, x, limits)
            if fault is not None:
                return fault
        return None

    def run(value: Any, frame_id: str | None, now_ns: int | None, newest_ns: int | None) -> Rejection | None:
        if is_clock:
            stamp = value
        else:
            if project is not None and isinstance(value, tuple) and len(value) == 5:
                value = project(value)
            if not isinstance(value, tuple) or len(value) != n_fields:
                return Rejection(Reason.MALFORMED, "value")
            stamp = value[0]
        if type(stamp) is not int:
            return Rejection(Reason.MALFORMED, "stamp_ns")
        if stamp < 0:
            return Rejection(Reason.OUT_OF_RANGE, "stamp_ns")
        if newest_ns is not None and stamp < newest_ns - age:
            return Rejection(Reason.STAMP_PAST, "stamp_ns")
        if now_ns is not None and stamp > now_ns + ahead:
            return Rejection(Reason.STAMP_FUTURE, "stamp_ns")
        if frame_id is not None and frame_id != expected:
            return Rejection(Reason.WRONG_FRAME, "frame_id")
        try:
            if fast(value):
                return None
        except (TypeError, ValueError):  # a field of the wrong shape: the slow path names it
            pass
        return slow(value)

    return run


def view(key: str) -> Callable[[Any], Any]:
    """What a reader of check ``key`` (a :data:`FIELDS` or :data:`READERS` key) reads of a wire
    value: the value itself, or its projection (``odom_attitude``: stamp, orientation, body rates)."""
    return _PROJECT.get(key, _identity)


def _identity(value: Any) -> Any:
    return value


def predicate(key: str, limits: Limits) -> Callable[[Any], bool]:
    """Whether a value's fields are valid for ``key`` (a :data:`FIELDS` or :data:`READERS` key),
    stamp and frame not checked: the fast path of :func:`checker` with its exact fallback. For
    the direct loop, whose values are stamped by the loop itself (about 0.3 us per odometry)."""
    if key in READERS:
        fields = READERS[key][1]
        fast = _FAST_READER[key](limits)
    else:
        fields = FIELDS[key]
        fast = _FAST[key](limits)
    project = _PROJECT.get(key)

    def ok(value: Any) -> bool:
        v = project(value) if project is not None else value
        try:
            if fast(v):
                return True
        except (TypeError, ValueError):
            pass
        return all(
            _field_fault(name, rule, x, limits) is None for (name, rule), x in zip(fields, v[1:], strict=True)
        )

    return ok


def check(
    key: str,
    value: Any,
    frame_id: str | None,
    limits: Limits,
    now_ns: int | None,
    *,
    newest_ns: int | None = None,
) -> Rejection | None:
    """Why the message ``value`` (a :mod:`quad_common.wire` tuple; an int of ns for ``clock``) of
    contract topic ``key`` is not usable, or None when it is.

    Args:
        key: contract key (one of :data:`FIELDS`).
        value: the decoded wire value.
        frame_id: its header's frame id (None: not known, not checked; ``""`` for ``clock``).
        limits: the ranges.
        now_ns: the node's current time, ns (None: no future check).
        newest_ns: the newest stamp accepted on this topic, ns (None: none yet, no past check).

    Raises:
        KeyError: ``key`` is not a key of :data:`FIELDS`.
    """
    return checker(key, limits)(value, frame_id, now_ns, newest_ns)
