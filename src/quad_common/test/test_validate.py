"""quad_common.validate: each rule on its field at its boundary, every reason named with its field,
what the cores publish passes (hover and the paper's diverging study), and arbitrary floats in
every field give None or a Rejection that is true of the named field (hypothesis, derandomized)."""

from __future__ import annotations

import math
import re
import subprocess
import sys
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quad_common.params import ParameterError
from quad_common.topics import by_key
from quad_common.validate import FIELDS, ROTOR_MARGIN, Limits, Reason, Rejection, check, checker, predicate
from quad_common.vehicle import VehicleParams
from quad_common.wire import (
    Accel,
    AttitudeSetpoint,
    Odom,
    ReferencePoint,
    RotorSpeeds,
    ThrustSetpoint,
)

NS = 1_000_000_000
LIM = Limits()
FUZZ = settings(derandomize=True, max_examples=300, deadline=None)

GOOD: dict[str, Any] = {
    "clock": 5 * NS,
    "gt_odom": Odom(5 * NS, (1.0, -2.0, 3.0), (1.0, 0.0, 0.0, 0.0), (0.5, 0.0, -0.5), (0.1, 0.2, 0.3)),
    "odom": Odom(5 * NS, (1.0, -2.0, 3.0), (0.0, 0.6, 0.0, 0.8), (0.5, 0.0, -0.5), (0.1, 0.2, 0.3)),
    "motor_cmd": RotorSpeeds(5 * NS, (500.0, -500.0, 0.0, 1500.0)),
    "gt_accel": Accel(5 * NS, (0.0, 0.0, 9.81)),
    "reference": ReferencePoint(
        5 * NS,
        (0.0, 0.0, 1.0),
        (math.cos(0.5), 0.0, 0.0, math.sin(0.5)),
        (1.0, 0.0, 0.0),
        (0.0, 1.0, 0.0),
        0.2,
        -0.1,
    ),
    "attitude_sp": AttitudeSetpoint(5 * NS, (0.3, -0.2, 3.0)),
    "thrust_sp": ThrustSetpoint(5 * NS, 49.05),
}


def frame(key: str) -> str:
    return by_key(key).frame_id


def put(value: Any, field: str, x: Any) -> Any:
    """``value`` with wire field ``field`` (``name`` or ``name[i]``) set to ``x``."""
    m = re.fullmatch(r"(\w+)(?:\[(\d)\])?", field)
    assert m is not None
    name, index = m[1], m[2]
    if index is None:
        return value._replace(**{name: x})
    comps = list(getattr(value, name))
    comps[int(index)] = x
    return value._replace(**{name: tuple(comps)})


def get(value: Any, field: str) -> Any:
    m = re.fullmatch(r"(\w+)(?:\[(\d)\])?", field)
    assert m is not None
    x = getattr(value, m[1])
    return x if m[2] is None else x[int(m[2])]


def test_module_imports_no_ros() -> None:
    code = (
        "import sys, quad_common.validate\n"
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('rclpy', 'rosidl_parser') "
        "or m.endswith('.msg') or m.endswith('_msgs') or m == 'quad_ros.msgs')\n"
        "assert not bad, bad\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_the_keys_are_those_nodes_decode_and_good_values_pass() -> None:
    from quad_common import cdr

    assert set(FIELDS) == set(cdr.DECODE) == set(GOOD)
    for key, value in GOOD.items():
        assert check(key, value, frame(key), LIM, value if key == "clock" else value[0]) is None, key
        # the fields of FIELDS are the wire tuple's, in order, after the stamp
        if key != "clock":
            assert tuple(name for name, _ in FIELDS[key]) == type(value)._fields[1:], key


# --- each reason on a field, with the field named ---------------------------------------------

CASES = [
    # key, field set, bad value, reason, field named
    ("odom", "position[0]", math.nan, Reason.NOT_FINITE, "position[0]"),
    ("odom", "position[2]", -math.inf, Reason.NOT_FINITE, "position[2]"),
    ("odom", "position[1]", 1.0e4 * (1 + 1e-15), Reason.OUT_OF_RANGE, "position[1]"),
    ("odom", "orientation[3]", math.inf, Reason.NOT_FINITE, "orientation[3]"),
    ("odom", "orientation[0]", 0.5, Reason.QUATERNION_NORM, "orientation"),
    ("odom", "linear_velocity[1]", math.nan, Reason.NOT_FINITE, "linear_velocity[1]"),
    ("odom", "linear_velocity[2]", 100.5, Reason.OUT_OF_RANGE, "linear_velocity"),
    ("odom", "angular_velocity[0]", -101.0, Reason.OUT_OF_RANGE, "angular_velocity"),
    ("gt_odom", "angular_velocity[2]", math.nan, Reason.NOT_FINITE, "angular_velocity[2]"),
    ("motor_cmd", "speeds[3]", 30_000.5, Reason.ROTOR_LIMIT, "speeds[3]"),
    ("motor_cmd", "speeds[1]", -math.inf, Reason.NOT_FINITE, "speeds[1]"),
    ("gt_accel", "linear[1]", 1.0e3 + 1.0, Reason.OUT_OF_RANGE, "linear"),
    ("reference", "position[2]", -2.0e4, Reason.OUT_OF_RANGE, "position[2]"),
    ("reference", "orientation[3]", 0.0, Reason.QUATERNION_NORM, "orientation"),
    ("reference", "velocity[0]", 1.0e3, Reason.OUT_OF_RANGE, "velocity"),
    ("reference", "acceleration[2]", math.inf, Reason.NOT_FINITE, "acceleration[2]"),
    ("reference", "yaw_rate", 100.5, Reason.OUT_OF_RANGE, "yaw_rate"),
    ("reference", "yaw_acceleration", -2.0e4, Reason.OUT_OF_RANGE, "yaw_acceleration"),
    ("attitude_sp", "angles[0]", 0.5 * math.pi, Reason.OUT_OF_RANGE, "angles[0]"),
    ("attitude_sp", "angles[1]", -0.5 * math.pi, Reason.OUT_OF_RANGE, "angles[1]"),
    ("attitude_sp", "angles[2]", math.pi + 2e-6, Reason.OUT_OF_RANGE, "angles[2]"),
    ("attitude_sp", "angles[2]", math.nan, Reason.NOT_FINITE, "angles[2]"),
    ("thrust_sp", "thrust", -1e-9, Reason.OUT_OF_RANGE, "thrust"),
    ("thrust_sp", "thrust", 6300.5, Reason.OUT_OF_RANGE, "thrust"),
    ("thrust_sp", "thrust", math.nan, Reason.NOT_FINITE, "thrust"),
]


@pytest.mark.parametrize(("key", "field", "bad", "reason", "named"), CASES)
def test_each_rule_rejects_its_field(key: str, field: str, bad: float, reason: Reason, named: str) -> None:
    value = put(GOOD[key], field, bad)
    got = check(key, value, frame(key), LIM, value.stamp_ns)
    assert got == Rejection(reason, named)
    assert got.stamp_usable
    assert check(key, GOOD[key], frame(key), LIM, value.stamp_ns) is None  # the field alone did it


def test_every_reason_a_decoded_message_can_have_is_covered() -> None:
    covered = {case[3] for case in CASES} | {Reason.STAMP_PAST, Reason.STAMP_FUTURE, Reason.WRONG_FRAME}
    # DOES_NOT_DECODE comes from the codec; STAMP_AHEAD, STAMP_CONFLICT and BEFORE_START from the node:
    # the lockstep stamp sequence and the time not yet started (quad_ros.rosnode; test/test_faults).
    sequence = {Reason.STAMP_AHEAD, Reason.STAMP_CONFLICT, Reason.BEFORE_START}
    assert covered == set(Reason) - {Reason.DOES_NOT_DECODE, Reason.MALFORMED} - sequence


def test_range_boundaries_are_inclusive_where_stated() -> None:
    odom = GOOD["odom"]
    assert check("odom", put(odom, "position[0]", -1.0e4), "world", LIM, None) is None
    assert check("odom", odom._replace(linear_velocity=(60.0, 80.0, 0.0)), "world", LIM, None) is None
    assert check("odom", odom._replace(linear_velocity=(60.0, 80.0, 1e-6)), "world", LIM, None) == Rejection(
        Reason.OUT_OF_RANGE, "linear_velocity"
    )
    # |q| = 1 +- 1e-3 inclusive (squared-norm bounds (1 -+ tol)^2)
    for s in (1.0 - 0.999e-3, 1.0 + 0.999e-3):
        assert check("odom", odom._replace(orientation=(s, 0.0, 0.0, 0.0)), "world", LIM, None) is None
    for s in (1.0 - 1.001e-3, 1.0 + 1.001e-3):
        bad = check("odom", odom._replace(orientation=(s, 0.0, 0.0, 0.0)), "world", LIM, None)
        assert bad == Rejection(Reason.QUATERNION_NORM, "orientation")
    sp = GOOD["attitude_sp"]
    below = math.nextafter(0.5 * math.pi, 0.0)
    assert (
        check("attitude_sp", sp._replace(angles=(below, -below, -math.pi - 1e-6)), "world", LIM, None) is None
    )
    th = GOOD["thrust_sp"]
    assert check("thrust_sp", th._replace(thrust=0.0), "base_link", LIM, None) is None
    assert check("thrust_sp", th._replace(thrust=LIM.max_thrust), "base_link", LIM, None) is None
    rotors = GOOD["motor_cmd"]._replace(speeds=(-30_000.0, 30_000.0, 0.0, 0.0))
    assert check("motor_cmd", rotors, "base_link", LIM, None) is None


def test_the_first_failing_field_in_message_order_is_named() -> None:
    odom = GOOD["odom"]._replace(position=(0.0, 2e4, 0.0), orientation=(math.nan, 0.0, 0.0, 0.0))
    assert check("odom", odom, "world", LIM, None) == Rejection(Reason.OUT_OF_RANGE, "position[1]")
    # within a field, a non-finite component before the range rule of the field
    odom = GOOD["odom"]._replace(linear_velocity=(1e3, math.nan, 0.0))
    assert check("odom", odom, "world", LIM, None) == Rejection(Reason.NOT_FINITE, "linear_velocity[1]")


def test_stamps_against_the_newest_accepted_and_the_node_time() -> None:
    key, value = "thrust_sp", GOOD["thrust_sp"]
    s = value.stamp_ns
    assert check(key, value, "base_link", LIM, s, newest_ns=s) is None  # a repeated stamp is not "past"
    past = check(key, value, "base_link", LIM, s, newest_ns=s + 1)
    assert past == Rejection(Reason.STAMP_PAST, "stamp_ns") and not past.stamp_usable
    assert check(key, value, "base_link", LIM, s - NS) is None  # exactly max_ahead = 1 s ahead
    future = check(key, value, "base_link", LIM, s - NS - 1)
    assert future == Rejection(Reason.STAMP_FUTURE, "stamp_ns") and not future.stamp_usable
    assert check(key, value._replace(stamp_ns=-1), "base_link", LIM, None) == Rejection(
        Reason.OUT_OF_RANGE, "stamp_ns"
    )
    lax = Limits(max_age=0.01)
    assert check(key, value, "base_link", lax, None, newest_ns=s + 10_000_000) is None
    assert check(key, value, "base_link", lax, None, newest_ns=s + 10_000_001).reason is Reason.STAMP_PAST
    # the clock is only a stamp
    assert check("clock", 7, "", LIM, 0, newest_ns=8) == Rejection(Reason.STAMP_PAST, "stamp_ns")
    assert check("clock", 3 * NS, "", LIM, 0) == Rejection(Reason.STAMP_FUTURE, "stamp_ns")


def test_frames_come_from_the_contract() -> None:
    for key, value in GOOD.items():
        expected = frame(key)
        assert check(key, value, expected, LIM, None) is None
        assert check(key, value, None, LIM, None) is None  # frame not known: not checked
        wrong = "base_link" if expected == "world" else "world"
        got = check(key, value, wrong, LIM, None)
        assert got == Rejection(Reason.WRONG_FRAME, "frame_id") and got.stamp_usable, key
    assert frame("motor_cmd") == "base_link" and frame("odom") == "world" and frame("clock") == ""


def test_malformed_values_are_named_not_raised() -> None:
    odom = GOOD["odom"]
    assert check("odom", odom._replace(position=(0.0, 1.0)), "world", LIM, None) == Rejection(
        Reason.MALFORMED, "position"
    )
    assert check("odom", odom._replace(position=(0.0, "1", 0.0)), "world", LIM, None) == Rejection(
        Reason.MALFORMED, "position[1]"
    )
    assert check("odom", odom._replace(stamp_ns=1.0), "world", LIM, None) == Rejection(
        Reason.MALFORMED, "stamp_ns"
    )
    assert check("odom", (1, 2), "world", LIM, None) == Rejection(Reason.MALFORMED, "value")
    with pytest.raises(KeyError):
        check("imu", odom, "world", LIM, None)


# --- limits -----------------------------------------------------------------------------------


def test_limits_for_a_vehicle_scale_its_rotors() -> None:
    v = VehicleParams(lift_coefficient=1.2e-5, max_rotor_speed=950.0, min_rotor_speed=100.0)
    lim = Limits.for_vehicle(v)
    assert lim.max_rotor_speed == pytest.approx(ROTOR_MARGIN * 950.0, rel=1e-15)
    assert lim.max_thrust == pytest.approx(ROTOR_MARGIN * 4 * 1.2e-5 * 950.0**2, rel=1e-15)  # 866.4 N
    assert lim.max_thrust == pytest.approx(866.4, rel=1e-12)
    assert Limits.for_vehicle(v, 1.5, max_speed=10.0).max_rotor_speed == 1425.0
    assert Limits.for_vehicle(v, 1.5, max_speed=10.0).max_speed == 10.0
    assert Limits.for_vehicle(VehicleParams()) == Limits()  # the defaults are the default vehicle's
    # a command the mixer of that vehicle never exceeds with limits on passes; 20x does not
    cmd = RotorSpeeds(0, (950.0, 100.0, 950.0, 100.0))
    assert check("motor_cmd", cmd, "base_link", lim, None) is None
    assert check("motor_cmd", cmd._replace(speeds=(0.0, 0.0, 19_000.5, 0.0)), "base_link", lim, None) == (
        Rejection(Reason.ROTOR_LIMIT, "speeds[2]")
    )


@pytest.mark.parametrize(
    ("changes", "key"),
    [
        ({"max_speed": 0.0}, "max_speed"),
        ({"quaternion_tolerance": 0.0}, "quaternion_tolerance"),
        ({"quaternion_tolerance": 1.0}, "quaternion_tolerance"),
        ({"max_tilt": 1.6}, "max_tilt"),
        ({"max_age": -1.0}, "max_age"),
        ({"max_ahead": math.inf}, "max_ahead"),
    ],
)
def test_bad_limits_are_refused_naming_the_key(changes: dict, key: str) -> None:
    with pytest.raises(ParameterError) as err:
        Limits(**changes)
    assert err.value.key == key


def test_checkers_are_compiled_once_per_key_and_limits() -> None:
    assert checker("odom", Limits()) is checker("odom", Limits())
    assert checker("odom", Limits()) is not checker("odom", Limits(max_speed=5.0))


# --- what the cores publish passes -------------------------------------------------------------


class _Checking:
    """A flight sink checking every message a node reads, as the receiving node checks it."""

    def __init__(self, limits: dict[str, Limits]) -> None:
        self.limits = limits
        self.newest: dict[str, int] = {}
        self.faults: list[tuple[str, int, Rejection]] = []
        self.counts: dict[str, int] = {}

    def write(self, key: str, stamp_ns: int, value: object) -> None:
        if key not in FIELDS:
            return
        lim = self.limits.get(key, LIM)
        got = check(key, value, frame(key), lim, stamp_ns, newest_ns=self.newest.get(key))
        self.counts[key] = self.counts.get(key, 0) + 1
        if got is not None:
            self.faults.append((key, stamp_ns, got))
        self.newest[key] = stamp_ns


@pytest.mark.slow
@pytest.mark.parametrize(("name", "duration"), [("hover", 2.0), ("paper-sim", None)])
def test_every_message_the_cores_publish_passes(name: str, duration: float | None) -> None:
    """hover, and paper-sim: the paper's study with the mixer limits off flies until it leaves the
    envelope (over-speed at 8.3 s) with rotor commands up to 9.6 x w_max, thrust setpoints of 3 x
    4 alpha w_max^2 and tilt setpoints of 1.55 rad -- inside the limits the nodes use."""
    from quadsim.sim.config import graph_config
    from quadsim.sim.flight import fly
    from quadsim.sim.scenario import load_scenario

    scenario = load_scenario(name, duration=duration)
    g = graph_config(scenario)
    sink = _Checking(
        {
            "motor_cmd": Limits.for_vehicle(g.dynamics.plant.vehicle),
            "thrust_sp": Limits.for_vehicle(g.attitude.nominal),
            "reference": Limits.for_vehicle(g.position.nominal),
        }
    )
    result = fly(scenario, sink)
    assert sink.faults == []
    assert set(sink.counts) == set(FIELDS)  # every kind of message a node reads was checked
    assert sink.counts["gt_odom"] == result.steps
    if name == "paper-sim":
        assert result.status.value == "over-speed" and result.end_time > 8.0


# --- fuzz -------------------------------------------------------------------------------------

ANY_FLOAT = st.floats(allow_nan=True, allow_infinity=True) | st.sampled_from(
    [math.nan, math.inf, -math.inf, 1e308, -1e308, 0.0, -0.0, 1.0]
)
STAMP = st.integers(min_value=-(2**63), max_value=2**63) | st.integers(min_value=0, max_value=10 * NS)
MAYBE_NS = st.none() | st.integers(min_value=-(2**63), max_value=2**63)
FRAME = st.none() | st.sampled_from(["world", "base_link", "", "map"])


def _value_strategy(key: str) -> st.SearchStrategy:
    if key == "clock":
        return STAMP
    parts: list[st.SearchStrategy] = [STAMP]
    for name, _rule in FIELDS[key]:
        n = len(getattr(GOOD[key], name)) if isinstance(getattr(GOOD[key], name), tuple) else 0
        parts.append(st.tuples(*[ANY_FLOAT] * n) if n else ANY_FLOAT)
    cls = type(GOOD[key])
    return st.tuples(*parts).map(lambda t: cls(*t))


def _true_of(
    key: str, value: Any, got: Rejection, frame_id: str | None, now: int | None, newest: int | None
) -> bool:
    """Is the rejection a true statement about the named field (checked independently)?"""
    if got.field == "stamp_ns":
        stamp = value if key == "clock" else value.stamp_ns
        return {
            Reason.OUT_OF_RANGE: stamp < 0,
            Reason.STAMP_PAST: newest is not None and stamp < newest,
            Reason.STAMP_FUTURE: now is not None and stamp > now + NS,
        }[got.reason]
    if got.field == "frame_id":
        return got.reason is Reason.WRONG_FRAME and frame_id != frame(key)
    x = get(value, got.field)
    if got.reason is Reason.NOT_FINITE:
        return not math.isfinite(x)
    comps = x if isinstance(x, tuple) else (x,)
    if not all(math.isfinite(c) for c in comps):
        return False
    norm = math.sqrt(sum(c * c for c in comps))
    if got.reason is Reason.QUATERNION_NORM:
        return abs(norm - 1.0) > 0.99e-3
    if got.reason is Reason.ROTOR_LIMIT:
        return abs(x) > LIM.max_rotor_speed
    return got.reason is Reason.OUT_OF_RANGE  # the exact bounds are pinned by the tests above


def _all_sound(key: str, value: Any) -> bool:
    """Every component finite and inside the loosest reading of its rule."""
    if key == "clock":
        return True
    for (_name, rule), x in zip(FIELDS[key], value[1:], strict=True):
        comps = x if isinstance(x, tuple) else (x,)
        if not all(math.isfinite(c) for c in comps):
            return False
        norm = math.sqrt(sum(c * c for c in comps))
        if rule == "quaternion" and abs(norm - 1.0) > 1.001e-3:
            return False
        if rule == "position" and max(abs(c) for c in comps) > LIM.max_position:
            return False
        if rule == "thrust" and not 0.0 <= x <= LIM.max_thrust:
            return False
        if rule == "euler" and not (abs(x[0]) < 0.5 * math.pi and abs(x[1]) < 0.5 * math.pi):
            return False
    return True


@pytest.mark.slow
@pytest.mark.parametrize("key", sorted(FIELDS))
def test_fuzz_arbitrary_floats_never_raise_and_each_verdict_is_true(key: str) -> None:
    @FUZZ
    @given(value=_value_strategy(key), frame_id=FRAME, now=MAYBE_NS, newest=MAYBE_NS)
    def run(value: Any, frame_id: str | None, now: int | None, newest: int | None) -> None:
        got = check(key, value, frame_id, LIM, now, newest_ns=newest)
        if got is None:
            stamp = value if key == "clock" else value.stamp_ns
            assert stamp >= 0 and (frame_id is None or frame_id == frame(key))
            assert _all_sound(key, value)
        else:
            assert isinstance(got, Rejection) and isinstance(got.reason, Reason)
            assert _true_of(key, value, got, frame_id, now, newest), got

    run()


@FUZZ
@given(
    field=st.sampled_from([(k, f) for k in sorted(GOOD) if k != "clock" for f, _ in FIELDS[k]]), x=ANY_FLOAT
)
def test_fuzz_one_field_of_a_good_message(field: tuple[str, str], x: float) -> None:
    """One field replaced by an arbitrary float (each component of a vector): a rejection names that
    field or one of its components, never another."""
    key, name = field
    good = GOOD[key]
    old = getattr(good, name)
    n = len(old) if isinstance(old, tuple) else 0
    for i in range(max(n, 1)):
        label = f"{name}[{i}]" if n else name
        value = put(good, label, x)
        got = check(key, value, frame(key), LIM, good.stamp_ns)
        if got is not None:
            assert got.field in (name, label), (got, label)
            assert _true_of(key, value, got, frame(key), good.stamp_ns, None)
        elif math.isfinite(x):
            assert abs(x) <= max(LIM.max_position, LIM.max_thrust, LIM.max_rotor_speed, 1e4)
        else:
            raise AssertionError(f"{label} = {x!r} passed")


def test_the_attitude_loop_reads_odom_without_its_position() -> None:
    """``odom_attitude``: a measured state whose position is lost (NaN, a motion-capture dropout)
    is valid for the attitude loop, not for the position loop; a bad orientation is for neither."""
    good = GOOD["odom"]
    lost = good._replace(position=(math.nan,) * 3, linear_velocity=(math.nan,) * 3)
    assert check("odom_attitude", lost, "world", LIM, None) is None
    assert check("odom", lost, "world", LIM, None).field == "position[0]"
    bad = good._replace(orientation=(0.5, 0.0, 0.0, 0.0))
    r = check("odom_attitude", bad, "world", LIM, None)
    assert r is not None and r.reason is Reason.QUATERNION_NORM and r.field == "orientation"
    r = check("odom_attitude", good._replace(angular_velocity=(1e3, 0.0, 0.0)), "world", LIM, None)
    assert r is not None and r.field == "angular_velocity"
    assert check("odom_attitude", good, "base_link", LIM, None).reason is Reason.WRONG_FRAME


@pytest.mark.parametrize("key", ["odom", "odom_attitude", "reference", "attitude_sp", "thrust_sp"])
def test_the_direct_loops_predicate_agrees_with_the_nodes_check(key: str) -> None:
    """``predicate`` (no stamp or frame) says valid exactly when ``check`` finds no field at fault."""
    ok = predicate(key, LIM)
    base = "odom" if key == "odom_attitude" else key

    @FUZZ
    @given(value=_value_strategy(base))
    def run(value: Any) -> None:
        got = check(key, value._replace(stamp_ns=0), None, LIM, None)  # the fields alone
        assert ok(value) == (got is None), got

    run()
