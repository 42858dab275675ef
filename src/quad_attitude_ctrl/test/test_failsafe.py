"""The inner loop's failsafe: nominal pass-through, level on lost setpoints, no torque on a lost
state, the thrust drop of landing, recovery."""

from __future__ import annotations

import pytest

from quad_attitude_ctrl.controller import AttitudeController, AttitudeCtrlParams
from quad_attitude_ctrl.failsafe import AttitudeFailsafe
from quad_common.failsafe import FailsafeParams
from quad_common.frames import quat_from_euler
from quad_common.vehicle import VehicleParams
from quad_common.wire import AttitudeSetpoint, Odom, ThrustSetpoint

MS = 1_000_000
V = VehicleParams(min_rotor_speed=100.0, max_rotor_speed=950.0)
P = AttitudeCtrlParams(mixer_limits=True)
FS = FailsafeParams(enabled=True, state_timeout=0.2, setpoint_timeout=0.5, land_after=2.0)


def _odom(s: int) -> Odom:
    return Odom(s, (0.0, 0.0, 1.0), quat_from_euler(0.05, -0.02, 0.4), (0.0,) * 3, (0.1, 0.0, 0.0))


def _sp(s: int) -> tuple[AttitudeSetpoint, ThrustSetpoint]:
    return AttitudeSetpoint(s, (0.1, 0.05, 0.4)), ThrustSetpoint(s, 50.0)


def _pair() -> tuple[AttitudeFailsafe, AttitudeController]:
    return AttitudeFailsafe(AttitudeController(P, V), FS), AttitudeController(P, V)


def test_with_fresh_inputs_it_is_the_law() -> None:
    fs, law = _pair()
    for k in range(20):
        s = k * MS
        assert fs.update(s, _odom(s), *_sp(s)) == law.update(s, _odom(s), *_sp(s))


def test_lost_setpoints_level_the_vehicle_at_the_last_yaw_and_thrust() -> None:
    fs, law = _pair()
    fs.update(0, _odom(0), *_sp(0))
    law.update(0, _odom(0), *_sp(0))
    t = 600 * MS
    out = fs.update(t, _odom(t), *_sp(0))
    level = law.update(t, _odom(t), AttitudeSetpoint(t, (0.0, 0.0, 0.4)), ThrustSetpoint(t, 50.0))
    assert out.mode == "hold" and out._replace(mode="nominal") == level
    t2 = t + 2100 * MS
    out = fs.update(t2, _odom(t2), *_sp(0))
    assert out.mode == "land" and out.wrench.thrust == pytest.approx(50.0 * (1.0 - FS.open_loop_drop))


def test_a_lost_state_commands_no_torque_at_the_last_thrust_then_recovers() -> None:
    fs, law = _pair()
    fs.update(0, _odom(0), *_sp(0))
    t = 300 * MS
    out = fs.update(t, _odom(0), *_sp(t))
    assert out.mode == "hold" and out.wrench.torque == (0.0, 0.0, 0.0) and out.wrench.thrust == 50.0
    assert out.motor.speeds == law.mixer.mix(50.0, 0.0, 0.0, 0.0).speeds
    assert len(set(out.motor.speeds)) == 1  # equal rotors: no torque from the "+" mixer
    assert fs.update(t + MS, _odom(t + MS), *_sp(t + MS)).mode == "nominal"
