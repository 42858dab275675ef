"""The outer loop's failsafe: nominal pass-through, hold and land on a lost reference (closed loop)
or a lost state (open loop), recovery."""

from __future__ import annotations

import math

import pytest

from quad_common.failsafe import FailsafeParams, Mode
from quad_common.frames import quat_from_euler
from quad_common.vehicle import VehicleParams
from quad_common.wire import Odom, ReferencePoint
from quad_position_ctrl.controller import PositionController, PositionCtrlParams
from quad_position_ctrl.failsafe import PositionFailsafe

MS = 1_000_000
LOOP = PositionCtrlParams(k1=(0.4, 1.0, 1.2))
NOMINAL = VehicleParams()
FS = FailsafeParams(enabled=True, state_timeout=0.2, setpoint_timeout=0.5, land_after=2.0, descent_rate=0.5)


def _odom(stamp: int, p=(0.3, -0.2, 1.1)) -> Odom:
    return Odom(stamp, p, quat_from_euler(0.02, -0.01, 0.3), (0.1, 0.0, -0.05), (0.0, 0.0, 0.0))


def _ref(stamp: int, yaw: float = 0.3) -> ReferencePoint:
    return ReferencePoint(
        stamp, (0.0, 0.0, 1.0), quat_from_euler(0.0, 0.0, yaw), (0.0,) * 3, (0.0,) * 3, 0.0, 0.0
    )


def _pair() -> tuple[PositionFailsafe, PositionController]:
    return PositionFailsafe(PositionController(LOOP, NOMINAL), FS, LOOP, NOMINAL), PositionController(
        LOOP, NOMINAL
    )


def test_with_fresh_inputs_it_is_the_law() -> None:
    fs, law = _pair()
    for k in range(50):
        s = k * 10 * MS
        a, b = fs.update(s, _odom(s), _ref(s)), law.update(s, _odom(s), _ref(s))
        assert a == b and a.mode == "nominal"


def test_a_lost_state_holds_level_at_the_hover_thrust_then_sinks_open_loop() -> None:
    fs, _ = _pair()
    for k in range(300):  # 3 s of nominal flight: the hover-thrust estimate converges
        s = k * 10 * MS
        fs.update(s, _odom(s), _ref(s))
    th = fs.hover_thrust
    last = 299 * 10 * MS
    t = last + 210 * MS  # the state is 210 ms old: lost
    out = fs.update(t, _odom(last), _ref(t))
    assert out.mode == Mode.HOLD.value
    assert out.attitude.angles == pytest.approx((0.0, 0.0, 0.3))
    assert out.thrust.thrust == th
    out = fs.update(t + 2010 * MS, _odom(last), _ref(t + 2010 * MS))
    drop = max(NOMINAL.mass * LOOP.k1[2] * FS.descent_rate, FS.open_loop_drop * th)
    assert out.mode == Mode.LAND.value and out.thrust.thrust == pytest.approx(th - drop)


def test_a_lost_reference_holds_where_it_was_lost_then_the_hold_point_sinks() -> None:
    fs, law = _pair()
    fs.update(0, _odom(0), _ref(0))
    law.update(0, _odom(0), _ref(0))
    t = 600 * MS  # reference 0.6 s old, state fresh
    out = fs.update(t, _odom(t), _ref(0))
    held = ReferencePoint(
        t, (0.3, -0.2, 1.1), quat_from_euler(0.0, 0.0, 0.3), (0.0,) * 3, (0.0,) * 3, 0.0, 0.0
    )
    assert out.mode == "hold"
    assert out._replace(mode="nominal") == law.update(t, _odom(t), held)
    t2 = t + 3000 * MS  # 1 s into land: 0.5 m below the hold point, sinking at 0.5 m/s
    out = fs.update(t2, _odom(t2), _ref(0))
    sink = ReferencePoint(t2, (0.3, -0.2, 0.6), held.orientation, (0.0, 0.0, -0.5), (0.0,) * 3, 0.0, 0.0)
    expect = law.update(t2, _odom(t2), sink)
    assert out.mode == "land" and out.thrust.thrust == pytest.approx(expect.thrust.thrust, abs=1e-9)
    assert out.attitude.angles == pytest.approx(expect.attitude.angles, abs=1e-9)


def test_fresh_inputs_again_are_nominal_at_once() -> None:
    fs, _ = _pair()
    fs.update(0, _odom(0), _ref(0))
    assert fs.update(500 * MS, _odom(0), _ref(500 * MS)).mode == "hold"
    assert fs.update(510 * MS, _odom(510 * MS), _ref(510 * MS)).mode == "nominal"
    # the next loss starts a new hold (timers forgotten), not a landing
    assert fs.update(3000 * MS, _odom(510 * MS), _ref(3000 * MS)).mode == "hold"


def test_the_hover_thrust_estimate_is_a_first_order_filter_of_the_vertical_thrust() -> None:
    fs, law = _pair()
    est = NOMINAL.mass * NOMINAL.gravity
    a = 1.0 - math.exp(-0.01 / FS.hover_tau)
    for k in range(5):
        s = k * 10 * MS
        out = law.update(s, _odom(s), _ref(s))
        _w, x, y, _z = _odom(s).orientation
        est += a * (out.thrust.thrust * (1.0 - 2.0 * (x * x + y * y)) - est)
        fs.update(s, _odom(s), _ref(s))
    assert fs.hover_thrust == pytest.approx(est, rel=1e-12)


def test_new_failsafe_settings_act_in_flight_through_the_config() -> None:
    """PositionCtrlConfig.reconfigure hands new timeouts to the running failsafe (it used to keep the
    ones it was built with)."""
    import dataclasses

    from quad_position_ctrl.config import PositionCtrlConfig

    cfg = PositionCtrlConfig(controller=dataclasses.replace(LOOP, failsafe=FS), nominal=NOMINAL)
    core = cfg.make_controller()
    assert isinstance(core, PositionFailsafe)
    core.update(0, _odom(0), _ref(0))
    assert core.update(300 * MS, _odom(0), _ref(300 * MS)).mode == "hold"  # 0.3 s > 0.2 s
    core.update(310 * MS, _odom(310 * MS), _ref(310 * MS))
    longer = dataclasses.replace(FS, state_timeout=0.5)
    dataclasses.replace(cfg, controller=dataclasses.replace(LOOP, failsafe=longer)).reconfigure(core)
    assert core.update(610 * MS, _odom(310 * MS), _ref(610 * MS)).mode == "nominal"  # 0.3 s < 0.5 s
