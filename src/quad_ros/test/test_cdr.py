"""quad_common.cdr against rclpy's own CDR: the encoders write exactly the bytes of the filled
message (serialize_message, cut and padding zeroed by quadsim.bags.schemas.cdr_fixer as the bag writer
does), the decoders give exactly what deserialize_message + msgs.FROM_MSG give, on our messages
(fast path) and on other publishers' (other frame ids, joint names, several points: general path),
and malformed bytes raise CdrDecodeError naming the type and the fault."""

from __future__ import annotations

import math
import struct
import subprocess
import sys
import typing

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message, serialize_message

from quad_common import cdr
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
from quad_ros import msgs
from quadsim.bags import schemas

NS = 1_000_000_000
FAST = settings(derandomize=True, max_examples=150, deadline=None)

WIRE = {
    "gt_odom": Odom,
    "odom": Odom,
    "gt_rotors": RotorSpeeds,
    "motor_cmd": RotorSpeeds,
    "gt_disturbance": Disturbance,
    "gt_accel": Accel,
    "imu": ImuSample,
    "baro": BaroSample,
    "gps": GpsSample,
    "mocap": MocapSample,
    "reference": ReferencePoint,
    "attitude_sp": AttitudeSetpoint,
    "thrust_sp": ThrustSetpoint,
    "wrench_cmd": WrenchCmd,
    "pos_adapt": Adaptation,
    "att_adapt": Adaptation,
}
DECODE_KEYS = sorted(msgs.FROM_MSG)

# Finite floats of every magnitude (subnormals, +-max) and both zeros.
FLOAT = st.one_of(st.sampled_from([-0.0, 0.0, 5e-324, -1.7976931348623157e308]), st.floats(allow_nan=False))
# Stamps over the whole int32-seconds range, both ends included.
STAMP = st.one_of(
    st.sampled_from([0, 1, -1, (2**31 - 1) * NS + NS - 1, (2**31 - 1) * NS, -(2**31) * NS]),
    st.integers(-(2**31) * NS, 2**31 * NS - 1),
)
TEXT = st.text(st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00"), max_size=13)


def wire_strategy(cls: type) -> st.SearchStrategy:
    """Random values of a wire NamedTuple from its type hints (int = stamp, tuples of floats)."""
    hints = typing.get_type_hints(cls)
    fields = []
    for name in cls._fields:
        hint = hints[name]
        if hint is int:
            fields.append(STAMP)
        elif hint is float:
            fields.append(FLOAT)
        else:
            fields.append(st.tuples(*[FLOAT] * len(typing.get_args(hint))))
    return st.tuples(*fields).map(lambda values: cls(*values))


def same(a: object, b: object) -> bool:
    """Equal types and bit-equal values (repr tells -0.0 from 0.0 and round-trips floats)."""
    return type(a) is type(b) and repr(a) == repr(b)


def fixed(key: str, data: bytes) -> bytes:
    """What the bag writer stores of serialize_message's bytes: cut at the payload's end, padding 0."""
    return bytes(schemas.cdr_fixer(by_key(key).type_name, zero_padding=True)(data))


def filled(key: str, value: object) -> object:
    if key == "clock":
        return msgs.fill_clock(msgs.new_message("clock"), value)
    return msgs.FILL[key](msgs.new_message(key), value)


# --- tables ----------------------------------------------------------------------------------


def test_tables_cover_the_contract() -> None:
    assert set(cdr.ENCODE) == set(msgs.FILL) | {"clock"}
    assert set(cdr.DECODE) == set(msgs.FROM_MSG)
    assert set(WIRE) == set(msgs.FILL)
    assert tuple(msgs.ROTOR_NAMES) == cdr.ROTOR_NAMES


def test_module_imports_no_ros() -> None:
    code = (
        "import sys, quad_common.cdr\n"
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('rclpy', 'rosidl_parser') "
        "or m.endswith('.msg') or m.endswith('_msgs') or m == 'quad_ros.msgs')\n"
        "assert not bad, bad\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


# --- encode ----------------------------------------------------------------------------------


def test_encode_closed_form_bytes() -> None:
    """Hand-laid bytes, independent of rclpy: Clock and a Vector3Stamped in frame "world"."""
    assert cdr.ENCODE["clock"](1_500_000_007) == b"\x00\x01\x00\x00" + struct.pack("<iI", 1, 500_000_007)
    assert cdr.ENCODE["clock"](-1) == b"\x00\x01\x00\x00" + struct.pack("<iI", -1, 999_999_999)
    got = cdr.ENCODE["attitude_sp"](AttitudeSetpoint(2 * NS + 3, (0.5, -0.0, -2.25)))
    # sec, nanosec at 0..8; "world" = length 6 at 8, bytes 12..18; 6 pad bytes; doubles from 24.
    want = b"\x00\x01\x00\x00" + struct.pack("<iII6s6x3d", 2, 3, 6, b"world\x00", 0.5, -0.0, -2.25)
    assert got == want and len(got) == 4 + 48
    # JointState: 4 names, empty position, 4 velocities aligned to 8 (at payload 88), empty effort.
    js = cdr.ENCODE["motor_cmd"](RotorSpeeds(0, (1.0, 2.0, 3.0, 4.0)))
    assert len(js) == 4 + 124
    assert struct.unpack_from("<4d", js, 4 + 88) == (1.0, 2.0, 3.0, 4.0)
    assert js[4 + 76 : 4 + 88] == struct.pack("<II4x", 0, 4)
    assert js[-4:] == bytes(4)


@pytest.mark.parametrize("key", sorted(WIRE))
@FAST
@given(data=st.data())
def test_encode_equals_filled_message_bytes(key: str, data: st.DataObject) -> None:
    w = data.draw(wire_strategy(WIRE[key]))
    msg = filled(key, w)
    got = cdr.ENCODE[key](w)
    assert type(got) is bytes
    assert got == fixed(key, serialize_message(msg))
    back = deserialize_message(got, type(msg))
    assert back == msg
    if key in msgs.FROM_MSG:
        assert same(msgs.FROM_MSG[key](back), w)


@FAST
@given(ns=STAMP)
def test_encode_clock_equals_filled_message_bytes(ns: int) -> None:
    msg = filled("clock", ns)
    got = cdr.ENCODE["clock"](ns)
    assert got == fixed("clock", serialize_message(msg))
    assert deserialize_message(got, type(msg)) == msg


def test_encode_rejects_values_that_do_not_fit() -> None:
    with pytest.raises(cdr.CdrEncodeError, match="rosgraph_msgs/msg/Clock"):
        cdr.ENCODE["clock"](2**31 * NS)  # sec 2**31 is outside int32
    with pytest.raises(cdr.CdrEncodeError, match="nav_msgs/msg/Odometry") as info:
        cdr.ENCODE["odom"](Odom(-(2**31) * NS - 1, (0.0,) * 3, (1.0, 0.0, 0.0, 0.0), (0.0,) * 3, (0.0,) * 3))
    assert isinstance(info.value, ValueError)
    with pytest.raises(cdr.CdrEncodeError, match="sensor_msgs/msg/JointState"):
        cdr.ENCODE["motor_cmd"](RotorSpeeds(0, (1.0, 2.0, 3.0)))
    with pytest.raises(cdr.CdrEncodeError, match="sensor_msgs/msg/Imu"):
        cdr.ENCODE["imu"](ImuSample(0, (1.0, 0.0, 0.0), (0.0,) * 3, (0.0,) * 3))
    with pytest.raises(cdr.CdrEncodeError, match="geometry_msgs/msg/WrenchStamped"):
        cdr.ENCODE["thrust_sp"](ThrustSetpoint(0.5, 1.0))  # a float stamp


# --- decode: our messages ----------------------------------------------------------------------


@pytest.mark.parametrize("key", [k for k in DECODE_KEYS if k != "clock"])
@FAST
@given(data=st.data())
def test_decode_equals_from_msg_of_filled_message(key: str, data: st.DataObject) -> None:
    w = data.draw(wire_strategy(WIRE[key]))
    msg = filled(key, w)
    want = msgs.FROM_MSG[key](msg)
    raw = serialize_message(msg)  # stray padding bytes, maybe bytes past the end
    frame = by_key(key).frame_id
    for b in (raw, cdr.ENCODE[key](w), memoryview(raw), bytearray(raw), cdr.ENCODE[key](w) + b"\x7f" * 9):
        assert same(cdr.DECODE[key](b), want)
        got, got_frame = cdr.decode_with_frame(key, b)
        assert same(got, want) and got_frame == frame
        general, general_frame = cdr._GENERAL[key](b)
        assert same(general, want) and general_frame == frame


@FAST
@given(ns=STAMP)
def test_decode_clock(ns: int) -> None:
    raw = serialize_message(filled("clock", ns))
    for b in (raw, cdr.ENCODE["clock"](ns)):
        assert (
            cdr.DECODE["clock"](b)
            == ns
            == msgs.FROM_MSG["clock"](deserialize_message(b, type(filled("clock", 0))))
        )
        assert cdr.decode_with_frame("clock", b) == (ns, "")
        assert cdr._GENERAL["clock"](b) == (ns, "")


# --- decode: other publishers' messages (general path) -------------------------------------------


def _header(msg: object, draw: typing.Callable, ours: str) -> None:
    msg.header.stamp.sec = draw(st.integers(-(2**31), 2**31 - 1))
    msg.header.stamp.nanosec = draw(st.integers(0, 2**32 - 1))  # even >= 1e9, as the type allows
    msg.header.frame_id = draw(st.one_of(st.just(ours), TEXT))


def _floats(draw: typing.Callable, n: int) -> list[float]:
    return [draw(FLOAT) for _ in range(n)]


def foreign_message(key: str, draw: typing.Callable) -> object:
    """A message of key's type as another publisher may send it: every field random.

    Strings and sequence shapes are often ours (fast path, with random values in the fields the
    wire tuple ignores: covariances, unused components, time_from_start), else random (general).
    """
    msg = msgs.new_message(key)
    cls = type(msg).__name__
    if cls != "Clock":
        _header(msg, draw, by_key(key).frame_id)
    if cls == "Clock":
        msg.clock.sec = draw(st.integers(-(2**31), 2**31 - 1))
        msg.clock.nanosec = draw(st.integers(0, 2**32 - 1))
    elif cls == "Odometry":
        msg.child_frame_id = draw(st.one_of(st.just("base_link"), TEXT))
        p, o = msg.pose.pose.position, msg.pose.pose.orientation
        p.x, p.y, p.z, o.x, o.y, o.z, o.w = _floats(draw, 7)
        msg.pose.covariance = _floats(draw, 36)
        t = msg.twist.twist
        t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y, t.angular.z = _floats(draw, 6)
        msg.twist.covariance = _floats(draw, 36)
    elif cls == "JointState":
        msg.name = draw(st.lists(TEXT, max_size=6))
        msg.position = _floats(draw, draw(st.integers(0, 5)))
        msg.velocity = _floats(draw, draw(st.integers(4, 7)))
        msg.effort = _floats(draw, draw(st.integers(0, 5)))
    elif cls == "AccelStamped":
        a = msg.accel
        a.linear.x, a.linear.y, a.linear.z, a.angular.x, a.angular.y, a.angular.z = _floats(draw, 6)
    elif cls == "WrenchStamped":
        f, t = msg.wrench.force, msg.wrench.torque
        f.x, f.y, f.z, t.x, t.y, t.z = _floats(draw, 6)
    elif cls == "Vector3Stamped":
        msg.vector.x, msg.vector.y, msg.vector.z = _floats(draw, 3)
    elif cls == "MultiDOFJointTrajectory":
        from geometry_msgs.msg import Transform, Twist
        from trajectory_msgs.msg import MultiDOFJointTrajectoryPoint

        def twist() -> Twist:
            tw = Twist()
            tw.linear.x, tw.linear.y, tw.linear.z, tw.angular.x, tw.angular.y, tw.angular.z = _floats(draw, 6)
            return tw

        def transform() -> Transform:
            tf = Transform()
            r, q = tf.translation, tf.rotation
            r.x, r.y, r.z, q.x, q.y, q.z, q.w = _floats(draw, 7)
            return tf

        single = draw(st.booleans())  # our shape: one joint name, one point of one of each
        msg.joint_names = ["base_link"] if single else draw(st.lists(TEXT, max_size=4))
        points = []
        for i in range(1 if single else draw(st.integers(1, 3))):
            lo, hi = (1, 1) if single else (1 if i == 0 else 0, 3)
            point = MultiDOFJointTrajectoryPoint()
            point.transforms = [transform() for _ in range(draw(st.integers(lo, hi)))]
            point.velocities = [twist() for _ in range(draw(st.integers(lo, hi)))]
            point.accelerations = [twist() for _ in range(draw(st.integers(lo, hi)))]
            point.time_from_start.sec = draw(st.integers(-(2**31), 2**31 - 1))
            point.time_from_start.nanosec = draw(st.integers(0, 2**32 - 1))
            points.append(point)
        msg.points = points
    else:  # pragma: no cover - a new decode key needs a generator here
        raise AssertionError(cls)
    return msg


@pytest.mark.slow
@pytest.mark.parametrize("key", DECODE_KEYS)
@FAST
@given(data=st.data())
def test_decode_other_publishers_messages(key: str, data: st.DataObject) -> None:
    msg = foreign_message(key, data.draw)
    want = msgs.FROM_MSG[key](msg)
    raw = serialize_message(msg)
    frame = getattr(getattr(msg, "header", None), "frame_id", "")
    assert same(cdr.DECODE[key](raw), want)
    assert cdr.decode_with_frame(key, raw)[1] == frame
    assert same(cdr.decode_with_frame(key, raw)[0], want)
    assert same(cdr.DECODE[key](fixed(key, raw)), want)


def test_decode_other_frame_takes_the_frame_from_the_bytes() -> None:
    msg = filled("attitude_sp", AttitudeSetpoint(5, (1.0, 2.0, 3.0)))
    msg.header.frame_id = "map"  # shorter: every later field moves
    assert cdr.decode_with_frame("attitude_sp", serialize_message(msg)) == (
        AttitudeSetpoint(5, (1.0, 2.0, 3.0)),
        "map",
    )
    msg.header.frame_id = "wOrld"  # same length as ours, other bytes: the fast path must not match
    assert cdr.decode_with_frame("attitude_sp", serialize_message(msg))[1] == "wOrld"


# Hand-built bytes of cases rclpy never writes; deserialize_message is the oracle for each.


def _v3_bytes(frame: bytes, header: bytes = b"\x00\x01\x00\x00", e: str = "<") -> bytes:
    pad = bytes(-(8 + 4 + len(frame)) % 8)
    return (
        header
        + struct.pack(f"{e}iII", 7, 8, len(frame))
        + frame
        + pad
        + struct.pack(f"{e}3d", 1.5, -0.0, 3.0)
    )


@pytest.mark.parametrize(
    ("frame", "text"),
    [
        (b"abcd", "abcd"),  # no NUL: Fast CDR keeps every byte
        (b"ab\x00cd\x00", "ab"),  # an inner NUL ends the value
        (b"\xff\xfe\x00", "\ufffd\ufffd"),  # invalid UTF-8: replacement characters
        ("é°".encode() + b"\x00", "é°"),
    ],
)
def test_decode_strings_as_rclpy_does(frame: bytes, text: str) -> None:
    b = _v3_bytes(frame)
    msg = deserialize_message(b, msgs.message_class("attitude_sp"))
    assert msg.header.frame_id == text
    got, got_frame = cdr.decode_with_frame("attitude_sp", b)
    assert got_frame == text
    assert same(got, msgs.FROM_MSG["attitude_sp"](msg))
    assert same(got, AttitudeSetpoint(7 * NS + 8, (1.5, -0.0, 3.0)))


def test_decode_big_endian_and_options() -> None:
    for b in (
        _v3_bytes(b"world\x00", b"\x00\x00\x00\x00", ">"),  # big-endian CDR
        _v3_bytes(b"world\x00", b"\x00\x01\x00\x03"),  # option bytes set: not our header
    ):
        msg = deserialize_message(b, msgs.message_class("attitude_sp"))
        want = msgs.FROM_MSG["attitude_sp"](msg)
        assert same(cdr.DECODE["attitude_sp"](b), want)
        assert cdr.decode_with_frame("attitude_sp", b) == (want, "world")
    clock = b"\x00\x00\x00\x00" + struct.pack(">iI", -3, 4)
    assert (
        cdr.DECODE["clock"](clock)
        == -3 * NS + 4
        == msgs.FROM_MSG["clock"](deserialize_message(clock, msgs.message_class("clock")))
    )


# --- decode errors -------------------------------------------------------------------------------


def _rclpy_fails(key: str, b: bytes) -> bool:
    """Whether deserialize_message + msgs.FROM_MSG yield no wire value for these bytes.

    (rmw_fastrtps accepts some truncated buffers: a sequence count that ends the buffer reads as
    an empty sequence, logging "sequence size exceeds remaining buffer"; FROM_MSG then fails.)
    """
    try:
        msgs.FROM_MSG[key](deserialize_message(b, msgs.message_class(key)))
    except Exception:  # rclpy raises its RMWError (not a public class) for Fast CDR exceptions
        return True
    return False


SAMPLE = {
    "clock": 1,
    "gt_odom": Odom(1, (1.0, 2.0, 3.0), (1.0, 0.0, 0.0, 0.0), (4.0, 5.0, 6.0), (7.0, 8.0, 9.0)),
    "gt_accel": Accel(1, (1.0, 2.0, 3.0)),
    "motor_cmd": RotorSpeeds(1, (1.0, 2.0, 3.0, 4.0)),
    "reference": ReferencePoint(1, (1.0, 2.0, 3.0), (1.0, 0.0, 0.0, 0.0), (4.0,) * 3, (5.0,) * 3, 6.0, 7.0),
    "attitude_sp": AttitudeSetpoint(1, (1.0, 2.0, 3.0)),
    "thrust_sp": ThrustSetpoint(1, 9.81),
}
SAMPLE["odom"] = SAMPLE["gt_odom"]


@pytest.mark.parametrize("key", DECODE_KEYS)
def test_decode_every_truncation_raises_naming_the_type(key: str) -> None:
    full = cdr.ENCODE[key](SAMPLE[key])
    name = by_key(key).type_name
    for n in range(len(full)):
        cut = full[:n]
        with pytest.raises(cdr.CdrDecodeError, match=name) as info:
            cdr.DECODE[key](cut)
        assert info.value.type_name == name
        assert "too short" in info.value.reason
        with pytest.raises(cdr.CdrDecodeError, match="too short"):
            cdr.decode_with_frame(key, cut)
        assert _rclpy_fails(key, cut)  # the rclpy path gets no value either


@pytest.mark.parametrize("key", DECODE_KEYS)
@pytest.mark.parametrize(
    "header", [b"\x01\x01\x00\x00", b"\x00\x02\x00\x00", b"\x00\x07\x00\x00", b"\xff" * 4]
)
def test_decode_rejects_foreign_encapsulation(key: str, header: bytes) -> None:
    b = header + cdr.ENCODE[key](SAMPLE[key])[4:]
    with pytest.raises(cdr.CdrDecodeError, match=f"{by_key(key).type_name}.*not plain CDR"):
        cdr.DECODE[key](b)


def test_decode_joint_state_needs_four_velocities() -> None:
    msg = filled("motor_cmd", SAMPLE["motor_cmd"])
    msg.velocity = [1.0, 2.0, 3.0]
    b = serialize_message(msg)
    with pytest.raises(IndexError):
        msgs.FROM_MSG["motor_cmd"](deserialize_message(b, type(msg)))
    with pytest.raises(cdr.CdrDecodeError, match=r"sensor_msgs/msg/JointState: velocity has 3 elements"):
        cdr.DECODE["motor_cmd"](b)
    msg.velocity = []
    with pytest.raises(cdr.CdrDecodeError, match="velocity has 0 elements"):
        cdr.DECODE["motor_cmd"](serialize_message(msg))


@pytest.mark.parametrize("field", ["points", "transforms", "velocities", "accelerations"])
def test_decode_trajectory_needs_one_point_of_each(field: str) -> None:
    msg = filled("reference", SAMPLE["reference"])
    if field == "points":
        msg.points = []
    else:
        setattr(msg.points[0], field, [])
    b = serialize_message(msg)
    with pytest.raises(IndexError):
        msgs.FROM_MSG["reference"](deserialize_message(b, type(msg)))
    with pytest.raises(
        cdr.CdrDecodeError, match=rf"trajectory_msgs/msg/MultiDOFJointTrajectory: .*{field} is empty"
    ):
        cdr.DECODE["reference"](b)


def test_decode_rejects_bad_lengths() -> None:
    good = cdr.ENCODE["motor_cmd"](SAMPLE["motor_cmd"])
    # frame_id length 0 (Fast CDR refuses it too)
    b = good[:12] + struct.pack("<I", 0) + good[16:]
    assert _rclpy_fails("motor_cmd", b)
    with pytest.raises(cdr.CdrDecodeError, match="frame_id has length 0"):
        cdr.DECODE["motor_cmd"](b)
    # a name count far beyond the buffer: refused at once, no allocation
    names_at = 4 + 24
    assert struct.unpack_from("<I", good, names_at) == (4,)
    b = good[:names_at] + struct.pack("<I", 0xFFFFFFFF) + good[names_at + 4 :]
    assert _rclpy_fails("motor_cmd", b)
    with pytest.raises(cdr.CdrDecodeError, match="too short: name counts 4294967295 elements"):
        cdr.DECODE["motor_cmd"](b)
    ref = cdr.ENCODE["reference"](SAMPLE["reference"])
    points_at = 4 + 40
    assert struct.unpack_from("<I", ref, points_at) == (1,)
    b = ref[:points_at] + struct.pack("<I", 0xFFFFFFFF) + ref[points_at + 4 :]
    assert _rclpy_fails("reference", b)
    with pytest.raises(cdr.CdrDecodeError, match="too short: points counts 4294967295 elements"):
        cdr.DECODE["reference"](b)
    # a velocity count beyond the buffer
    vel_at = 4 + 80
    assert struct.unpack_from("<I", good, vel_at) == (4,)
    b = good[:vel_at] + struct.pack("<I", 2**29) + good[vel_at + 4 :]
    with pytest.raises(cdr.CdrDecodeError, match=r"too short: .*velocity \(536870912 elements\)"):
        cdr.DECODE["motor_cmd"](b)
    # a string length beyond the buffer
    b = good[:12] + struct.pack("<I", 1000) + good[16:]
    with pytest.raises(cdr.CdrDecodeError, match=r"too short: .*frame_id"):
        cdr.DECODE["motor_cmd"](b)
    with pytest.raises(cdr.CdrDecodeError, match="too short for the CDR encapsulation header"):
        cdr.DECODE["odom"](b"\x00\x01")


def test_decoded_values_keep_every_bit() -> None:
    """NaN payloads, infinities and -0.0 pass unchanged (as deserialize_message keeps them)."""
    nan = struct.unpack("<d", struct.pack("<Q", 0x7FF8_0000_DEAD_BEEF))[0]
    w = Odom(3, (nan, math.inf, -0.0), (-0.0, 1.0, -math.inf, 2.0), (5e-324,) * 3, (-1.0,) * 3)
    b = cdr.ENCODE["odom"](w)
    got = cdr.DECODE["odom"](b)
    ref = msgs.FROM_MSG["odom"](deserialize_message(b, msgs.message_class("odom")))

    def bits(v: Odom) -> bytes:
        return struct.pack(
            "<q13d", v.stamp_ns, *v.position, *v.orientation, *v.linear_velocity, *v.angular_velocity
        )

    assert bits(got) == bits(ref) == bits(w)


# --- every contract key: DECODE_ALL, DECODE_PADDED, msgs.WIRE_FROM_MSG (from the one layout) -----


@pytest.mark.parametrize("key", sorted(WIRE))
@FAST
@given(data=st.data())
def test_every_key_decodes_what_it_encodes_as_rclpy_reads_it(key: str, data: st.DataObject) -> None:
    w = data.draw(wire_strategy(WIRE[key]))
    b = cdr.ENCODE[key](w)
    back = msgs.WIRE_FROM_MSG[key](deserialize_message(b, msgs.message_class(key)))
    assert same(back, w)
    raw = serialize_message(filled(key, w))  # stray padding, maybe bytes past the end
    for got in (cdr.DECODE_ALL[key](b), cdr.DECODE_ALL[key](raw), cdr.DECODE_PADDED[key](raw)):
        assert same(got, w)


def test_decode_all_is_decode_on_the_keys_nodes_read() -> None:
    assert set(cdr.DECODE_ALL) == set(cdr.ENCODE)
    assert all(cdr.DECODE[k] is cdr.DECODE_ALL[k] for k in cdr.DECODE)


def test_decode_padded_fills_a_short_joint_state_with_nan() -> None:
    for key in ("motor_cmd", "gt_rotors"):
        msg = filled(key, RotorSpeeds(5, (1.0, 2.0, 3.0, 4.0)))
        msg.name = ["a", "b", "c"]
        msg.velocity = [1.5, -2.5, 3.5]
        b = serialize_message(msg)
        with pytest.raises(cdr.CdrDecodeError, match="velocity has 3 elements"):
            cdr.DECODE_ALL[key](b)
        got = cdr.DECODE_PADDED[key](b)
        assert got.stamp_ns == 5 and got.speeds[:3] == (1.5, -2.5, 3.5) and math.isnan(got.speeds[3])
        msg.velocity = []
        assert all(math.isnan(v) for v in cdr.DECODE_PADDED[key](serialize_message(msg)).speeds)


def test_other_frames_on_the_keys_nodes_do_not_read() -> None:
    """The general reader of a type no node reads (WrenchStamped with torques, Imu, NavSatFix)."""
    w = WrenchCmd(3, 9.5, (0.25, -0.5, 1.0))
    msg = filled("wrench_cmd", w)
    msg.header.frame_id = "fcu"
    msg.wrench.force.x = 7.0  # a field the wire tuple does not carry
    assert same(cdr.DECODE_ALL["wrench_cmd"](serialize_message(msg)), w)
    g = GpsSample(4, 47.0, 8.5, 400.0, (0.5, 0.25, 2.0))
    msg = filled("gps", g)
    msg.header.frame_id = "gps_link"
    assert same(cdr.DECODE_ALL["gps"](serialize_message(msg)), g)
    i = ImuSample(6, (1.0, 0.0, 0.0, 0.0), (0.1, 0.2, 0.3), (0.0, 0.0, 9.81))
    msg = filled("imu", i)
    msg.header.frame_id = "imu_link"
    assert same(cdr.DECODE_ALL["imu"](serialize_message(msg)), i)
    with pytest.raises(cdr.CdrDecodeError, match="sensor_msgs/msg/Imu: too short"):
        cdr.DECODE_ALL["imu"](serialize_message(msg)[:60])


def test_new_message_sets_the_layout_constants() -> None:
    gps = msgs.new_message("gps")
    assert (gps.status.status, gps.status.service, gps.position_covariance_type) == (0, 1, 2)
    assert gps.header.frame_id == "base_link"
    assert list(msgs.new_message("motor_cmd").name) == list(cdr.ROTOR_NAMES)
    ref = msgs.new_message("reference")
    assert ref.joint_names == ["base_link"] and len(ref.points) == 1
    point = ref.points[0]
    assert [len(point.transforms), len(point.velocities), len(point.accelerations)] == [1, 1, 1]
    assert msgs.new_message("odom").child_frame_id == "base_link"


def test_every_bound_field_of_the_layouts_has_a_unit_and_a_message_path() -> None:
    from quad_common.layouts import F64, LAYOUTS, F64Seq, StructSeq

    def walk(items: tuple, prefix: str = "") -> typing.Iterator[tuple[str, object]]:
        for it in items:
            if isinstance(it, StructSeq):
                yield from walk(it.items, f"{prefix}{it.path}[0].")
            else:
                yield prefix + it.path, it

    for key, layout in LAYOUTS.items():
        msg = msgs.new_message(key)
        for path, it in walk(layout.items):
            if isinstance(it, F64 | F64Seq) and it.field is not None:
                assert it.unit, (key, path)
            obj = msg
            for part in path.split("."):
                name, _, index = part.partition("[")
                obj = getattr(obj, name)  # AttributeError: a path the message does not have
                if index:
                    obj = obj[int(index[:-1])]
