"""Tests of the outer loop: the corrected arcsin mapping, hover, the tilt clamp, stamps, the frame
of the measured velocity, the PD-only altitude sag and the sign of the robust term in closed loop."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from quad_common.adaptive import AdaptiveParams
from quad_common.frames import quat_from_euler, rotation_matrix
from quad_common.vehicle import VehicleParams
from quad_common.wire import Odom, ReferencePoint
from quad_position_ctrl.controller import PositionController, PositionCtrlParams, arcsin_mapping

SEED = 4242
NOMINAL = VehicleParams()
ZERO3 = (0.0, 0.0, 0.0)


def odom(position=ZERO3, yaw: float = 0.0, velocity_body=ZERO3, stamp: int = 0, roll=0.0, pitch=0.0) -> Odom:
    return Odom(stamp, position, quat_from_euler(roll, pitch, yaw), velocity_body, ZERO3)


def ref(
    position=ZERO3, yaw: float = 0.0, velocity=ZERO3, acceleration=ZERO3, stamp: int = 0
) -> ReferencePoint:
    return ReferencePoint(stamp, position, quat_from_euler(0.0, 0.0, yaw), velocity, acceleration, 0.0, 0.0)


def body_z(phi: float, theta: float, psi: float) -> np.ndarray:
    return np.array(rotation_matrix(phi, theta, psi))[:, 2]


# --------------------------------------------------------------------------------------------
# The arcsin mapping
# --------------------------------------------------------------------------------------------

HALF_PI = 0.5 * math.pi


@settings(derandomize=True, max_examples=500, deadline=None)
@given(
    st.floats(-100.0, 100.0),
    st.floats(-100.0, 100.0),
    st.floats(0.5, 100.0),
    st.floats(-math.pi, math.pi),
)
@example(3.0, -4.0, 10.0, HALF_PI)
@example(3.0, -4.0, 10.0, -HALF_PI)
@example(-7.0, 2.0, 5.0, HALF_PI - 1e-9)
@example(-7.0, 2.0, 5.0, -HALF_PI + 1e-9)
@example(0.0, 0.0, 49.05, 0.0)
def test_arcsin_mapping_points_body_z_along_force(fx: float, fy: float, fz: float, psi: float) -> None:
    phi, theta = arcsin_mapping(fx, fy, fz, psi)
    u = np.array([fx, fy, fz]) / math.sqrt(fx * fx + fy * fy + fz * fz)
    np.testing.assert_allclose(body_z(phi, theta, psi), u, atol=1e-12)


def test_printed_cos_psi_denominator_is_wrong() -> None:
    # The paper's theta_d = arcsin((u_x cos psi + u_y sin psi) / cos psi) misses the target at a
    # generic yaw (and its argument leaves [-1, 1] soon after: at 1.2 rad here, and it is
    # undefined at 90 deg); the implemented form is right at both.
    fx, fy, fz = 3.0, -4.0, 10.0
    n = math.sqrt(fx * fx + fy * fy + fz * fz)
    u = np.array([fx, fy, fz]) / n
    psi = 1.0
    phi = math.asin(u[0] * math.sin(psi) - u[1] * math.cos(psi))
    theta_printed = math.asin((u[0] * math.cos(psi) + u[1] * math.sin(psi)) / math.cos(psi))
    assert np.max(np.abs(body_z(phi, theta_printed, psi) - u)) > 1e-2
    phi_c, _ = arcsin_mapping(fx, fy, fz, psi)
    assert phi_c == pytest.approx(phi, abs=1e-15)
    np.testing.assert_allclose(body_z(*arcsin_mapping(fx, fy, fz, HALF_PI), HALF_PI), u, atol=1e-12)


# --------------------------------------------------------------------------------------------
# Hover, clamp, stamps, frames
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("yaw", [0.0, 0.4, -2.5, HALF_PI])
def test_hover_gives_weight_and_level_angles(yaw: float) -> None:
    ctrl = PositionController(PositionCtrlParams(), NOMINAL)
    p = (1.0, -2.0, 3.0)
    out = ctrl.update(10_000_000, odom(p, yaw), ref(p, yaw))
    assert out.thrust.thrust == pytest.approx(NOMINAL.mass * NOMINAL.gravity, rel=1e-14)
    assert out.attitude.angles[0] == pytest.approx(0.0, abs=1e-15)
    assert out.attitude.angles[1] == pytest.approx(0.0, abs=1e-15)
    assert out.attitude.angles[2] == pytest.approx(yaw, abs=1e-14)
    assert not out.tilt_clamped
    assert out.position_error == (0.0, 0.0, 0.0)
    assert out.adaptation.estimate == (0.0, 0.0, 0.0)


def test_tilt_clamp_limits_tilt_to_max() -> None:
    prm = PositionCtrlParams(max_tilt=0.6)
    for yaw, target in ((0.3, (1000.0, 0.0, 0.0)), (-1.2, (-300.0, 700.0, 0.0)), (2.0, (0.0, -5000.0, 0.0))):
        ctrl = PositionController(prm, NOMINAL)
        out = ctrl.update(0, odom(ZERO3, yaw), ref(target, yaw))
        assert out.tilt_clamped
        phi, theta, psi = out.attitude.angles
        assert psi == pytest.approx(yaw, abs=1e-14)
        z = body_z(phi, theta, psi)
        assert math.acos(z[2]) == pytest.approx(0.6, abs=1e-12)
        # The horizontal direction of the demand is kept.
        d = np.array(target[:2]) / np.linalg.norm(target[:2])
        np.testing.assert_allclose(z[:2] / np.linalg.norm(z[:2]), d, atol=1e-12)
        # Level vehicle: U1 is the vertical force, still m g.
        assert out.thrust.thrust == pytest.approx(NOMINAL.weight, rel=1e-12)
    # A small demand is not clamped.
    out = PositionController(prm, NOMINAL).update(0, odom(), ref((0.01, 0.0, 0.0)))
    assert not out.tilt_clamped


def test_vertical_force_kept_positive() -> None:
    ctrl = PositionController(PositionCtrlParams(), NOMINAL)
    out = ctrl.update(0, odom((0.0, 0.0, 10.0)), ref(ZERO3))  # 10 m too high: a_z = g - 250 < 0
    assert out.tilt_clamped
    assert out.thrust.thrust == pytest.approx(0.05 * NOMINAL.weight, rel=1e-12)
    assert out.attitude.angles[:2] == pytest.approx((0.0, 0.0), abs=1e-15)


def test_measured_yaw_mapping_points_thrust_for_the_actual_heading() -> None:
    prm = PositionCtrlParams(mapping_yaw="measured", adaptive=AdaptiveParams(enabled=False))
    m, g = NOMINAL.mass, NOMINAL.gravity
    e1 = np.array([0.3, -0.1, 0.05])
    out = PositionController(prm, NOMINAL).update(0, odom(ZERO3, 1.1), ref(tuple(e1), 0.2))
    phi, theta, psi = out.attitude.angles
    assert psi == pytest.approx(0.2, abs=1e-14)  # the published yaw setpoint is still psi_d
    f = m * (np.array(prm.kp) * e1 + [0.0, 0.0, g])
    np.testing.assert_allclose(body_z(phi, theta, 1.1), f / np.linalg.norm(f), atol=1e-12)


def test_desired_yaw_is_wrapped_for_any_reference_quaternion() -> None:
    # q and -q are the same yaw; a reference with an unwrapped yaw (7 rad) has w < 0. The
    # published psi_d must be that yaw in [-pi, pi), and the mapping must still hit the force.
    for yaw in (0.5, 3.0, -3.0, 7.0, -7.0, 2.0 * math.pi + 0.2):
        q = quat_from_euler(0.0, 0.0, yaw)
        for qq in (q, tuple(-c for c in q)):
            r = ReferencePoint(0, (0.1, -0.2, 0.0), qq, ZERO3, ZERO3, 0.0, 0.0)
            out = PositionController(PositionCtrlParams(), NOMINAL).update(0, odom(), r)
            psi = out.attitude.angles[2]
            assert -math.pi <= psi < math.pi, (yaw, qq, psi)
            assert math.remainder(psi - yaw, 2.0 * math.pi) == pytest.approx(0.0, abs=1e-12)


def test_stamps_are_the_ones_given() -> None:
    ctrl = PositionController(PositionCtrlParams(), NOMINAL)
    out = ctrl.update(1_234_567_890, odom(stamp=5), ref((0.3, 0.2, 0.1), stamp=7))
    assert out.attitude.stamp_ns == 1_234_567_890
    assert out.thrust.stamp_ns == 1_234_567_890
    assert out.adaptation.stamp_ns == 1_234_567_890


def test_measured_velocity_is_rotated_to_world() -> None:
    # k1 = 0: the velocity enters only through kd e2 = -kd v_world. Body x velocity at yaw 90 deg
    # is world +y, so the desired force is (0, -m kd, m g) and the setpoint rolls right (phi > 0).
    kd = 25.0
    ctrl = PositionController(PositionCtrlParams(k1=ZERO3, adaptive=AdaptiveParams(enabled=False)), NOMINAL)
    out = ctrl.update(0, odom(ZERO3, HALF_PI, velocity_body=(1.0, 0.0, 0.0)), ref(ZERO3, 0.0))
    phi, theta, psi = out.attitude.angles
    assert psi == 0.0
    assert phi == pytest.approx(math.asin(kd / math.hypot(kd, NOMINAL.gravity)), rel=1e-12)
    assert theta == pytest.approx(0.0, abs=1e-12)
    assert out.thrust.thrust == pytest.approx(NOMINAL.weight, rel=1e-12)


def test_thrust_is_force_projected_on_body_z() -> None:
    rng = np.random.default_rng(SEED)
    prm = PositionCtrlParams(adaptive=AdaptiveParams(enabled=False), max_tilt=1.5)
    m, g = NOMINAL.mass, NOMINAL.gravity
    for _ in range(50):
        roll, pitch, yaw = rng.uniform(-0.4, 0.4, 3)
        e1 = rng.uniform(-0.2, 0.2, 3)
        ctrl = PositionController(prm, NOMINAL)
        out = ctrl.update(0, odom(ZERO3, yaw, roll=roll, pitch=pitch), ref(tuple(e1)))
        f = m * (np.array(prm.kp) * e1 + [0.0, 0.0, g])
        assert not out.tilt_clamped
        assert out.thrust.thrust == pytest.approx(float(f @ body_z(roll, pitch, yaw)), rel=1e-12)
        np.testing.assert_allclose(body_z(*out.attitude.angles), f / np.linalg.norm(f), atol=1e-12)


# --------------------------------------------------------------------------------------------
# Model error: PD-only sag, and the robust term removing it
# --------------------------------------------------------------------------------------------

PLANT_MASS = 5.0
NOM_MASS = 1.25  # a quarter of the plant's


def test_pd_only_altitude_sag() -> None:
    nominal = VehicleParams(mass=NOM_MASS)
    prm = PositionCtrlParams(adaptive=AdaptiveParams(enabled=False))
    kp, g = prm.kp[2], nominal.gravity
    sag = g * (PLANT_MASS - NOM_MASS) / (NOM_MASS * kp)
    assert sag == pytest.approx(1.1772, abs=1e-12)  # paper-notes
    zd = 1.0
    ctrl = PositionController(prm, nominal)
    out = ctrl.update(0, odom((0.0, 0.0, zd - sag)), ref((0.0, 0.0, zd)))
    # At rest there the commanded thrust carries the plant's weight: that is the equilibrium.
    assert out.thrust.thrust == pytest.approx(PLANT_MASS * g, rel=1e-12)
    # Any other height is not an equilibrium.
    for dz in (-0.01, 0.01):
        other = ctrl.update(0, odom((0.0, 0.0, zd - sag + dz)), ref((0.0, 0.0, zd)))
        assert abs(other.thrust.thrust - PLANT_MASS * g) > 0.1


def _vertical_closed_loop(adaptive: AdaptiveParams, t_end: float = 30.0) -> tuple[float, tuple, float]:
    """The real controller at 100 Hz on an ideal vertical double integrator of the plant's mass
    (no drag, level, k1 = 0), exact between updates. Returns (final error, estimate, mean robust
    acceleration over the last 5 s)."""
    nominal = VehicleParams(mass=NOM_MASS)
    prm = PositionCtrlParams(k1=ZERO3, adaptive=adaptive)
    ctrl = PositionController(prm, nominal)
    g = nominal.gravity
    dt = 1.0 / prm.rate
    z, v = 0.0, 0.0
    zd = 1.0
    n = round(t_end / dt)
    extra = []
    for k in range(n):
        out = ctrl.update(
            k, Odom(k, (0.0, 0.0, z), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, v), ZERO3), ref((0.0, 0.0, zd))
        )
        a = out.thrust.thrust / PLANT_MASS - g
        z += v * dt + 0.5 * a * dt * dt
        v += a * dt
        if k >= n - round(5.0 / dt):
            # What the controller adds on top of PD + gravity, as an acceleration of its model.
            extra.append(out.thrust.thrust / NOM_MASS - g - prm.kp[2] * (zd - z) + prm.kd[2] * v)
    return zd - z, ctrl.bound.estimate, float(np.mean(extra))


def test_closed_loop_pd_sag_and_robust_removal() -> None:
    err, _, _ = _vertical_closed_loop(AdaptiveParams(enabled=False))
    assert err == pytest.approx(1.1772, abs=1e-6)
    err, est, extra = _vertical_closed_loop(AdaptiveParams(gamma=1000.0, maximum=(35.0, 35.0, 35.0)))
    # With the stabilising sign the sag goes, and the estimate settles at the model error
    # g (m - m_nom) / m_nom = 29.43 m/s^2 (paper-notes). The printed sign would wind it up to 35
    # and make the sag worse.
    assert abs(err) < 1e-6
    assert est[2] == pytest.approx(9.81 * (PLANT_MASS - NOM_MASS) / NOM_MASS, abs=1e-5)
    assert est[:2] == (0.0, 0.0)
    assert extra == pytest.approx(29.43, abs=1e-4)
    # The printed sign winds the estimate up to its bound and makes the sag worse.
    err_p, est_p, _ = _vertical_closed_loop(
        AdaptiveParams(gamma=1000.0, maximum=(35.0, 35.0, 35.0), robust_sign="printed")
    )
    assert est_p[2] == 35.0
    assert err_p > 1.5 * 1.1772


# ------------------------------------------------------------------ landed state (ground_idle)


def _ground_odom(z: float) -> Odom:
    return Odom(0, (0.1, -0.2, z), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


def _ground_ref(z: float, vz: float, yaw: float = 0.7) -> ReferencePoint:
    q = quat_from_euler(0.0, 0.0, yaw)
    return ReferencePoint(0, (0.0, 0.0, z), q, (0.0, 0.0, vz), (0.0, 0.0, 0.0), 0.0, 0.0)


def test_landed_vehicle_gets_zero_thrust_level_attitude_and_a_held_estimate() -> None:
    prm = PositionCtrlParams(ground_idle=True, adaptive=AdaptiveParams(gamma=10.0, shape="per_axis"))
    ctrl = PositionController(prm, VehicleParams())
    ctrl.bound.keep((0.3, 0.2, 1.5), True)
    before = ctrl.bound.estimate
    out = ctrl.update(0, _ground_odom(0.005), _ground_ref(0.0, 0.0))
    assert out.thrust.thrust == 0.0
    assert out.attitude.angles == pytest.approx((0.0, 0.0, 0.7))
    assert ctrl.bound.estimate == before == out.adaptation.estimate
    assert out.position_error == pytest.approx((-0.1, 0.2, -0.005))


@pytest.mark.parametrize(
    ("z", "ref_z", "ref_vz"),
    [(0.05, 0.0, 0.0), (0.005, 0.1, 0.0), (0.005, 0.0, 0.01)],
    ids=["vehicle above 2 cm", "reference above ground", "reference rising"],
)
def test_not_landed_flies_the_law(z: float, ref_z: float, ref_vz: float) -> None:
    prm = PositionCtrlParams(ground_idle=True)
    plain = PositionController(PositionCtrlParams(), VehicleParams())
    idle = PositionController(prm, VehicleParams())
    a = idle.update(0, _ground_odom(z), _ground_ref(ref_z, ref_vz))
    b = plain.update(0, _ground_odom(z), _ground_ref(ref_z, ref_vz))
    assert a.thrust.thrust == b.thrust.thrust > 0.0 and a.attitude == b.attitude


def test_without_ground_idle_the_law_asks_for_weight_on_the_ground() -> None:
    out = PositionController(PositionCtrlParams(), VehicleParams()).update(
        0, _ground_odom(0.0), _ground_ref(0.0, 0.0)
    )
    v = VehicleParams()
    assert out.thrust.thrust > 0.5 * v.mass * v.gravity


# --------------------------------------------------------------------------------------------
# Anti-windup: the clamps hold the adaptation of the axes they clamp
# --------------------------------------------------------------------------------------------

HOLDING = AdaptiveParams(gamma=10.0, hold_when_saturated=True, maximum=(50.0, 50.0, 50.0))
LIMITED_NOMINAL = VehicleParams(mass=1.25, min_rotor_speed=100.0, max_rotor_speed=950.0)
"""Floor 0.05 m g = 0.61 N below the rotors' 4 alpha w_min^2 = 1.4 N; at most 4 alpha w_max^2 = 126 N."""


def _estimate_after(prm: PositionCtrlParams, o: Odom, r: ReferencePoint, nominal=NOMINAL) -> tuple:
    ctrl = PositionController(prm, nominal)
    ctrl.update(0, o, r)
    return ctrl.bound.estimate


def test_tilt_clamp_holds_x_and_y_only() -> None:
    prm = PositionCtrlParams(max_tilt=0.6, adaptive=HOLDING)
    # 20 m ahead in x and 1 cm low in z: the tilt clamp acts, S_x > 0 drives it further.
    est = _estimate_after(prm, odom(), ref((20.0, 0.0, 0.01)))
    assert est[0] == 0.0 and est[1] == 0.0 and est[2] > 0.0
    # The same without the hold: x adapts through the clamp.
    plain = dataclasses.replace(HOLDING, hold_when_saturated=False)
    free = _estimate_after(PositionCtrlParams(max_tilt=0.6, adaptive=plain), odom(), ref((20.0, 0.0, 0.01)))
    assert free[0] > 0.0


def test_vertical_force_floor_holds_z() -> None:
    prm = PositionCtrlParams(adaptive=HOLDING)
    est = _estimate_after(prm, odom((0.0, 0.0, 10.0)), ref((0.01, 0.0, 0.0)))  # floor acts, S_z < 0
    assert est[2] == 0.0 and est[0] > 0.0


def test_collective_outside_the_rotors_range_holds_z() -> None:
    # 0.36 m too high: F_z = m (g - 9) = 1.01 N stays above the floor but below what the rotors
    # give at w_min: the mixer will not give it, so z is held; 12 m too low asks more than
    # 4 alpha w_max^2; 0.2 m too low is inside the range.
    prm = PositionCtrlParams(adaptive=HOLDING)
    out = PositionController(prm, LIMITED_NOMINAL).update(0, odom((0.0, 0.0, 0.36)), ref(ZERO3))
    assert not out.tilt_clamped and 0.61 < out.thrust.thrust < 1.4
    est = _estimate_after(prm, odom((0.0, 0.0, 0.36)), ref(ZERO3), LIMITED_NOMINAL)
    assert est[2] == 0.0
    est = _estimate_after(prm, odom((0.0, 0.0, -12.0)), ref(ZERO3), LIMITED_NOMINAL)
    assert est[2] == 0.0
    est = _estimate_after(prm, odom((0.0, 0.0, -0.2)), ref(ZERO3), LIMITED_NOMINAL)
    assert est[2] > 0.0  # inside the range: adapts


def test_ground_hold_in_the_position_loop() -> None:
    prm = PositionCtrlParams(adaptive=AdaptiveParams(gamma=10.0, ground_hold_height=0.02))
    assert _estimate_after(prm, odom((0.0, 0.0, 0.01)), ref((0.0, 0.0, 1.0))) == (0.0, 0.0, 0.0)
    assert _estimate_after(prm, odom((0.0, 0.0, 0.03)), ref((0.0, 0.0, 1.0)))[2] > 0.0
