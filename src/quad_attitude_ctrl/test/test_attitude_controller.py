"""Tests of the inner loop: hover, the signs and closed form of U = I_nom B(Theta) v, the rate
damping, the command filter (closed form of its step response, derivative consistency, yaw
unwrapping) and the yaw wrap of the error."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from quad_attitude_ctrl.controller import (
    AttitudeController,
    AttitudeCtrlParams,
    CommandFilter,
    zoh_second_order,
)
from quad_common.adaptive import AdaptiveParams
from quad_common.frames import body_rates_matrix, euler_rates_from_body, quat_from_euler
from quad_common.mixer import wrench_from_speeds
from quad_common.vehicle import VehicleParams
from quad_common.wire import AttitudeSetpoint, Odom, ThrustSetpoint

SEED = 808
NOMINAL = VehicleParams()
ZERO3 = (0.0, 0.0, 0.0)
PD_ONLY = AdaptiveParams(enabled=False)


def odom(angles=ZERO3, rates=ZERO3) -> Odom:
    return Odom(0, ZERO3, quat_from_euler(*angles), ZERO3, rates)


def update(ctrl: AttitudeController, angles=ZERO3, rates=ZERO3, setpoint=ZERO3, thrust=None, stamp: int = 0):
    thrust = NOMINAL.weight if thrust is None else thrust
    return ctrl.update(
        stamp, odom(angles, rates), AttitudeSetpoint(stamp, setpoint), ThrustSetpoint(stamp, thrust)
    )


# --------------------------------------------------------------------------------------------
# Hover and signs
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("yaw", [0.0, 1.3, -2.9])
def test_level_hover_commands_equal_hover_speeds(yaw: float) -> None:
    ctrl = AttitudeController(AttitudeCtrlParams(), NOMINAL)
    for k in range(5):
        out = update(ctrl, (0.0, 0.0, yaw), setpoint=(0.0, 0.0, yaw), stamp=k * 1_000_000)
        hover = math.sqrt(NOMINAL.mass * NOMINAL.gravity / (4.0 * NOMINAL.lift_coefficient))
        np.testing.assert_allclose(out.motor.speeds, (hover,) * 4, rtol=1e-14)
        np.testing.assert_allclose(out.wrench.torque, ZERO3, atol=1e-12)
        assert out.wrench.thrust == NOMINAL.weight
        assert not out.mix.saturated
        assert out.motor.stamp_ns == out.wrench.stamp_ns == out.adaptation.stamp_ns == k * 1_000_000


@pytest.mark.parametrize("axis", [0, 1, 2])
@pytest.mark.parametrize("err", [0.1, -0.05])
def test_angle_error_gives_torque_of_its_sign(axis: int, err: float) -> None:
    ctrl = AttitudeController(AttitudeCtrlParams(), NOMINAL)
    sp = [0.0, 0.0, 0.0]
    sp[axis] = err
    out = update(ctrl, ZERO3, setpoint=tuple(sp))
    u = out.wrench.torque
    # Level: B = identity, the filter starts at the setpoint at rest, the estimate starts at 0.
    assert u[axis] == pytest.approx(NOMINAL.inertia[axis] * 50.0 * err, rel=1e-12)
    assert math.copysign(1.0, u[axis]) == math.copysign(1.0, err)
    for j in range(3):
        if j != axis:
            assert abs(u[j]) < 1e-12
    assert out.attitude_error[axis] == pytest.approx(err, abs=1e-15)
    # The rotor speeds realise exactly that wrench.
    v = NOMINAL
    w = wrench_from_speeds(*out.motor.speeds, v.arm_length, v.lift_coefficient, v.drag_torque_coefficient)
    np.testing.assert_allclose(w, (v.weight, *u), rtol=1e-9, atol=1e-9)


def test_law_is_inertia_times_b_times_v() -> None:
    rng = np.random.default_rng(SEED)
    kp, kd = (40.0, 50.0, 60.0), (20.0, 30.0, 35.0)
    prm = AttitudeCtrlParams(kp=kp, kd=kd, filter_frequency=0.0, adaptive=PD_ONLY)
    for _ in range(100):
        ang = (rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-3, 3))
        rates = tuple(rng.normal(size=3))
        sp = (rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-3, 3))
        out = update(AttitudeController(prm, NOMINAL), ang, rates, sp)
        e3 = np.array(sp) - ang
        e3[2] = math.remainder(e3[2], 2.0 * math.pi)
        e4 = -np.array(euler_rates_from_body(ang[0], ang[1], *rates))
        v = np.array(kp) * e3 + np.array(kd) * e4
        u = np.array(NOMINAL.inertia) * (np.array(body_rates_matrix(ang[0], ang[1])) @ v)
        np.testing.assert_allclose(out.wrench.torque, u, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(out.attitude_error, e3, atol=1e-9)


def test_rate_damping_is_minus_kd_inertia_omega() -> None:
    # Setpoint = attitude, no filter: v = -kd B^-1 Omega, so U = I B v = -kd I Omega.
    rng = np.random.default_rng(SEED + 1)
    prm = AttitudeCtrlParams(filter_frequency=0.0, adaptive=PD_ONLY)
    for _ in range(50):
        ang = (rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-3, 3))
        rates = rng.normal(size=3)
        out = update(AttitudeController(prm, NOMINAL), ang, tuple(rates), ang)
        np.testing.assert_allclose(
            out.wrench.torque, -50.0 * np.array(NOMINAL.inertia) * rates, rtol=1e-9, atol=1e-9
        )


def test_yaw_error_wraps() -> None:
    ctrl = AttitudeController(AttitudeCtrlParams(), NOMINAL)
    out = update(ctrl, (0.0, 0.0, -3.1), setpoint=(0.0, 0.0, 3.1))
    e = out.attitude_error[2]
    assert abs(e) == pytest.approx(2.0 * math.pi - 6.2, abs=1e-12)  # 0.0832, not 6.2
    assert abs(e) < 0.1
    assert out.wrench.torque[2] == pytest.approx(NOMINAL.inertia[2] * 50.0 * e, rel=1e-12)


def test_filter_outputs_feed_the_law() -> None:
    wn, dt = 40.0, 1e-3
    ctrl = AttitudeController(AttitudeCtrlParams(adaptive=PD_ONLY), NOMINAL)
    ref = CommandFilter(wn, 1.0, dt)
    update(ctrl, setpoint=ZERO3)
    ref.step(ZERO3)
    for _ in range(20):
        out = update(ctrl, setpoint=(0.2, 0.0, 0.0))
        x, xd, xdd = ref.step((0.2, 0.0, 0.0))
        expected = NOMINAL.inertia[0] * (xdd[0] + 50.0 * x[0] + 50.0 * xd[0])
        assert out.wrench.torque[0] == pytest.approx(expected, rel=1e-12)
        assert out.attitude_error[0] == pytest.approx(x[0], rel=1e-12)


def test_mixer_limits_flag_passes_through() -> None:
    prm = AttitudeCtrlParams(mixer_limits=True, adaptive=PD_ONLY)
    out = update(AttitudeController(prm, NOMINAL), setpoint=(1.0, 0.0, 0.0))
    assert out.mix.roll_pitch_saturated
    assert all(0.0 <= w <= NOMINAL.max_rotor_speed * (1 + 1e-12) for w in out.motor.speeds)


# --------------------------------------------------------------------------------------------
# The command filter
# --------------------------------------------------------------------------------------------


def test_command_filter_step_matches_closed_form() -> None:
    # Critically damped: x(t) = r1 - D (1 + wn t) e^{-wn t}, x' = D wn^2 t e^{-wn t},
    # x'' = D wn^2 (1 - wn t) e^{-wn t}; the ZOH discretisation is exact for a held input.
    wn, dt = 40.0, 1e-3
    f = CommandFilter(wn, 1.0, dt)
    r0 = (0.1, -0.2, 0.5)
    r1 = (0.4, 0.3, -0.5)
    x, xd, xdd = f.step(r0)
    np.testing.assert_allclose(x, r0, atol=1e-14)  # starts at the first setpoint, at rest
    np.testing.assert_allclose(xd, ZERO3, atol=1e-13)
    np.testing.assert_allclose(xdd, ZERO3, atol=1e-11)
    for k in range(1, 501):
        x, xd, xdd = f.step(r1)
        t = k * dt
        e = math.exp(-wn * t)
        for i in range(3):
            d = r1[i] - r0[i]
            assert x[i] == pytest.approx(r1[i] - d * (1.0 + wn * t) * e, abs=1e-12)
            assert xd[i] == pytest.approx(d * wn * wn * t * e, abs=1e-10)
            assert xdd[i] == pytest.approx(d * wn * wn * (1.0 - wn * t) * e, abs=1e-8)
    # Converged to the constant setpoint.
    np.testing.assert_allclose(x, r1, atol=1e-6)
    np.testing.assert_allclose(xd, ZERO3, atol=1e-4)
    for _ in range(2000):
        x, xd, xdd = f.step(r1)
    np.testing.assert_allclose(x, r1, atol=1e-14)
    np.testing.assert_allclose(xd, ZERO3, atol=1e-12)
    np.testing.assert_allclose(xdd, ZERO3, atol=1e-10)


@pytest.mark.parametrize("zeta", [0.05, 0.5, 0.7, 1.0 - 1e-9, 1.0, 1.0 + 1e-9, 1.3, 2.0, 10.0])
@pytest.mark.parametrize(("wn", "dt"), [(40.0, 1e-3), (30.0, 1e-3), (5.0, 0.01), (200.0, 1e-3), (40.0, 1e-4)])
def test_command_filter_discretisation_equals_scipys_expm(wn: float, zeta: float, dt: float) -> None:
    from scipy.linalg import expm  # what the closed form replaced: e^{M dt} of [[A, B], [0, 0]]

    m = np.zeros((3, 3))
    m[:2, :2] = np.array([[0.0, 1.0], [-wn * wn, -2.0 * zeta * wn]]) * dt
    m[:2, 2] = np.array([0.0, wn * wn]) * dt
    e = expm(m)
    phi, gam = zoh_second_order(wn, zeta, dt)
    np.testing.assert_allclose(np.array(phi), e[:2, :2], rtol=1e-12, atol=1e-15 * np.abs(e[:2, :2]).max())
    # Gamma0 = 1 - Phi00 carries the rounding of Phi00 (~1): within 2 ulp of 1 of expm's.
    assert gam[0] == pytest.approx(e[0, 2], rel=1e-12, abs=2.0 * np.finfo(float).eps)
    assert gam[1] == pytest.approx(e[1, 2], rel=1e-12)
    # A held input is the fixed point, exactly: x = r, x' = 0.
    assert phi[0][0] + gam[0] == 1.0 and phi[1][0] + gam[1] == 0.0


@pytest.mark.parametrize("zeta", [0.5, 0.7, 1.0, 2.0])
def test_command_filter_derivatives_are_consistent(zeta: float) -> None:
    wn, dt = 30.0, 1e-3
    f = CommandFilter(wn, zeta, dt)
    f.step(ZERO3)
    xs, xds, xdds = [], [], []
    for k in range(600):
        r = (0.3, -0.2, 0.1) if k < 300 else (-0.1, 0.25, 0.0)  # two steps
        x, xd, xdd = f.step(r)
        xs.append(x)
        xds.append(xd)
        xdds.append(xdd)
    xs, xds, xdds = np.array(xs), np.array(xds), np.array(xdds)
    # Central differences away from the input steps (at samples 0 and 300).
    idx = [k for k in range(2, 598) if abs(k - 300) > 2]
    fd_x = (xs[2:] - xs[:-2]) / (2 * dt)
    fd_xd = (xds[2:] - xds[:-2]) / (2 * dt)
    scale_d = np.abs(xds).max()
    scale_dd = np.abs(xdds).max()
    for k in idx:
        assert np.max(np.abs(fd_x[k - 1] - xds[k])) < 2e-3 * scale_d
        assert np.max(np.abs(fd_xd[k - 1] - xdds[k])) < 2e-3 * scale_dd


def test_command_filter_yaw_takes_the_short_way() -> None:
    f = CommandFilter(40.0, 1.0, 1e-3)
    f.step((0.0, 0.0, 3.1))
    last = 3.1
    for _ in range(1000):
        x, _, _ = f.step((0.0, 0.0, -3.1))
        assert last - 1e-12 <= x[2] <= 3.1 + (2.0 * math.pi - 6.2) + 1e-12  # monotone, through pi
        last = x[2]
    assert math.remainder(x[2] - (-3.1), 2.0 * math.pi) == pytest.approx(0.0, abs=1e-9)
    # Through the controller: a setpoint crossing +-pi never asks for a 6.2 rad error.
    ctrl = AttitudeController(AttitudeCtrlParams(adaptive=PD_ONLY), NOMINAL)
    update(ctrl, (0.0, 0.0, 3.1), setpoint=(0.0, 0.0, 3.1))
    for _ in range(50):
        out = update(ctrl, (0.0, 0.0, 3.1), setpoint=(0.0, 0.0, -3.1))
        assert 0.0 <= out.attitude_error[2] < 0.0832


# ------------------------------------------------------------------ landed state (idle_at_zero_thrust)


def test_zero_thrust_idles_every_rotor_and_holds_the_estimate() -> None:
    v = VehicleParams(min_rotor_speed=100.0, max_rotor_speed=950.0)
    prm = AttitudeCtrlParams(mixer_limits=True, idle_at_zero_thrust=True, adaptive=AdaptiveParams(gamma=10.0))
    ctrl = AttitudeController(prm, v)
    tilted = Odom(0, (0.0, 0.0, 0.0), quat_from_euler(0.1, -0.05, 0.2), (0.0, 0.0, 0.0), (0.3, 0.0, 0.0))
    sp = AttitudeSetpoint(0, (0.0, 0.0, 0.0))
    before = ctrl.bound.estimate
    out = ctrl.update(0, tilted, sp, ThrustSetpoint(0, 0.0))
    assert out.motor.speeds == (100.0, 100.0, 100.0, 100.0)
    assert out.wrench.torque == (0.0, 0.0, 0.0) and ctrl.bound.estimate == before
    # the same errors with the idle off: torques, so with airmode the rotors leave their minimum
    # (the thrust-first mixer keeps them there: no collective to take the torque from)
    for priority, leaves in (("roll_pitch", True), ("thrust", False)):
        prm = AttitudeCtrlParams(
            mixer_limits=True, mixer_priority=priority, adaptive=AdaptiveParams(gamma=10.0)
        )
        out = AttitudeController(prm, v).update(0, tilted, sp, ThrustSetpoint(0, 0.0))
        assert any(abs(t) > 0 for t in out.wrench.torque)
        assert (max(out.motor.speeds) > 100.0) is leaves


# --------------------------------------------------------------------------------------------
# Mixer priority and anti-windup
# --------------------------------------------------------------------------------------------

LIMITED = VehicleParams(min_rotor_speed=100.0, max_rotor_speed=950.0)
HOLDING = AdaptiveParams(gamma=10.0, hold_when_saturated=True, maximum=(50.0, 50.0, 50.0))


def test_mixer_priority_passes_through() -> None:
    # A low collective with a roll error: thrust first keeps the collective, airmode raises it.
    thrust = 3.0
    got = {}
    for priority in ("thrust", "roll_pitch"):
        prm = AttitudeCtrlParams(
            mixer_limits=True, mixer_priority=priority, adaptive=PD_ONLY, filter_frequency=0.0
        )
        out = update(AttitudeController(prm, LIMITED), setpoint=(0.5, 0.0, 0.0), thrust=thrust)
        assert out.mix.saturated
        got[priority] = wrench_from_speeds(
            *out.motor.speeds, LIMITED.arm_length, LIMITED.lift_coefficient, LIMITED.drag_torque_coefficient
        )[0]
    assert got["thrust"] == pytest.approx(thrust, rel=1e-12)
    assert got["roll_pitch"] > 1.5 * thrust


def test_mixer_saturation_holds_the_axes_it_clamps() -> None:
    # A 1 rad roll error at hover saturates roll/pitch: roll is held (S_phi > 0 pushes the
    # clamped torque further); without the key it adapts through the saturation.
    prm = AttitudeCtrlParams(mixer_limits=True, adaptive=HOLDING, filter_frequency=0.0)
    ctrl = AttitudeController(prm, LIMITED)
    out = update(ctrl, setpoint=(1.0, 0.0, 0.0), thrust=LIMITED.weight)
    assert out.mix.roll_pitch_saturated
    assert ctrl.bound.estimate[0] == 0.0
    free = dataclasses.replace(prm, adaptive=dataclasses.replace(HOLDING, hold_when_saturated=False))
    ctrl = AttitudeController(free, LIMITED)
    update(ctrl, setpoint=(1.0, 0.0, 0.0), thrust=LIMITED.weight)
    assert ctrl.bound.estimate[0] > 0.0
    # A small error the mixer gives in full: not held.
    ctrl = AttitudeController(prm, LIMITED)
    out = update(ctrl, setpoint=(0.01, 0.0, 0.0), thrust=LIMITED.weight)
    assert not out.mix.saturated and ctrl.bound.estimate[0] > 0.0


def test_ground_hold_in_the_attitude_loop() -> None:
    prm = AttitudeCtrlParams(adaptive=AdaptiveParams(gamma=10.0, ground_hold_height=0.02))
    ctrl = AttitudeController(prm, NOMINAL)
    update(ctrl, setpoint=(0.1, 0.1, 0.1))  # odom() sits at z = 0: on the ground
    assert ctrl.bound.estimate == (0.0, 0.0, 0.0)
