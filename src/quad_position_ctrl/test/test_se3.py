"""Tests of the SE(3) outer loop (Lee et al. 2010): the force for known errors, Lee's desired
frame (orthonormal, b3d along F, b1d in span(b1c, b3d), the closed form of its yaw), the ZYX
conversion reproducing R_d, the clamp shared with the paper loop, parameters, and closed-loop
flights of ``hover`` and ``paper-sim-feasible`` with ``--controller se3`` on the direct loop."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from quad_common.adaptive import AdaptiveParams
from quad_common.frames import quat_from_euler, rotation_matrix
from quad_common.params import ParameterError
from quad_common.vehicle import VehicleParams
from quad_common.wire import Odom, ReferencePoint
from quad_position_ctrl.controller import PositionController, PositionCtrlParams
from quad_position_ctrl.se3 import Se3PositionController, Se3PositionParams, desired_rotation

NOMINAL = VehicleParams(mass=1.7)
ZERO3 = (0.0, 0.0, 0.0)
LOOP = PositionCtrlParams()
GAINS = Se3PositionParams(kx=(4.0, 9.0, 16.0), kv=(3.0, 5.0, 7.0))


def odom(position=ZERO3, angles=ZERO3, velocity_body=ZERO3) -> Odom:
    return Odom(0, position, quat_from_euler(*angles), velocity_body, ZERO3)


def ref(position=ZERO3, yaw=0.0, velocity=ZERO3, acceleration=ZERO3) -> ReferencePoint:
    return ReferencePoint(0, position, quat_from_euler(0.0, 0.0, yaw), velocity, acceleration, 0.0, 0.0)


def b3(angles) -> np.ndarray:
    return np.array(rotation_matrix(*angles))[:, 2]


# --------------------------------------------------------------------------------------------
# The force and thrust
# --------------------------------------------------------------------------------------------


def test_hover_at_the_setpoint_is_weight_along_z_with_the_reference_yaw() -> None:
    ctrl = Se3PositionController(GAINS, LOOP, NOMINAL)
    out = ctrl.update(0, odom((1.0, 2.0, 3.0), (0.0, 0.0, 0.7)), ref((1.0, 2.0, 3.0), yaw=0.7))
    assert out.thrust.thrust == pytest.approx(NOMINAL.mass * NOMINAL.gravity, rel=1e-15)
    np.testing.assert_allclose(out.attitude.angles, (0.0, 0.0, 0.7), atol=1e-15)
    assert out.position_error == ZERO3 and out.adaptation.estimate == ZERO3
    assert not out.tilt_clamped


def test_force_for_known_errors() -> None:
    """Level body at yaw 0.4 (the body velocity must be rotated to world): F from the closed
    form, read back as |F| b3d = thrust / b3d_z * b3d (level body: thrust = F_z)."""
    yaw = 0.4
    p, pd = (0.3, -0.2, 1.1), (0.0, 0.1, 1.0)
    v_world = (0.5, -0.25, 0.1)
    c, s = math.cos(yaw), math.sin(yaw)
    v_body = (c * v_world[0] + s * v_world[1], -s * v_world[0] + c * v_world[1], v_world[2])
    vd, ad = (0.2, 0.0, -0.1), (0.3, -0.4, 0.5)
    ctrl = Se3PositionController(GAINS, LOOP, NOMINAL)
    out = ctrl.update(0, odom(p, (0.0, 0.0, yaw), v_body), ref(pd, 0.0, vd, ad))
    m, g = NOMINAL.mass, NOMINAL.gravity
    kx, kv = GAINS.kx, GAINS.kv
    expected = np.array(
        [m * (-kx[i] * (p[i] - pd[i]) - kv[i] * (v_world[i] - vd[i]) + ad[i]) for i in range(3)]
    ) + np.array([0.0, 0.0, m * g])
    # Level body: thrust = F . e3 = F_z; b3d = F / |F|.
    assert out.thrust.thrust == pytest.approx(expected[2], rel=1e-13)
    np.testing.assert_allclose(b3(out.attitude.angles), expected / np.linalg.norm(expected), atol=1e-13)
    np.testing.assert_allclose(out.position_error, np.subtract(pd, p), atol=1e-15)
    assert not out.tilt_clamped


def test_thrust_is_force_projected_on_the_measured_body_z() -> None:
    angles = (0.2, -0.3, 1.0)
    ctrl = Se3PositionController(GAINS, LOOP, NOMINAL)
    out = ctrl.update(0, odom((0.1, 0.0, 0.9), angles), ref((0.0, 0.0, 1.0)))
    m, g = NOMINAL.mass, NOMINAL.gravity
    f = np.array([m * -GAINS.kx[0] * 0.1, 0.0, m * (GAINS.kx[2] * 0.1 + g)])
    assert out.thrust.thrust == pytest.approx(float(f @ b3(angles)), rel=1e-13)


@settings(derandomize=True, max_examples=300, deadline=None)
@given(
    st.tuples(*[st.floats(-3.0, 3.0)] * 3),
    st.tuples(*[st.floats(-2.0, 2.0)] * 3),
    st.tuples(st.floats(-0.5, 0.5), st.floats(-0.5, 0.5), st.floats(-math.pi, math.pi)),
    st.floats(-math.pi, math.pi),
)
@example((5.0, 0.0, 0.0), ZERO3, ZERO3, 0.0)  # tilt clamp
@example((0.0, 0.0, 5.0), ZERO3, ZERO3, 0.0)  # F_z floor
def test_same_force_thrust_and_clamp_as_the_paper_loop_without_drag_term(e, v, angles, yaw) -> None:
    """Law (13) with k1 = 0 and no adaptation computes the same F as Lee's law with kx = kp,
    kv = kd: same thrust, same b3d, same clamp; only the yaw of the desired frame differs."""
    paper = PositionController(
        PositionCtrlParams(kp=GAINS.kx, kd=GAINS.kv, k1=ZERO3, adaptive=AdaptiveParams(enabled=False)),
        NOMINAL,
    )
    se3 = Se3PositionController(GAINS, LOOP, NOMINAL)
    o, r = odom(e, angles, v), ref(ZERO3, yaw)
    a, b = paper.update(0, o, r), se3.update(0, o, r)
    assert b.thrust.thrust == pytest.approx(a.thrust.thrust, rel=1e-12, abs=1e-12)
    np.testing.assert_allclose(b3(b.attitude.angles), b3(a.attitude.angles), atol=1e-12)
    assert b.tilt_clamped == a.tilt_clamped
    np.testing.assert_allclose(b.position_error, a.position_error, atol=0.0)


def test_tilt_clamp_keeps_the_cone_and_the_horizontal_direction() -> None:
    loop = PositionCtrlParams(max_tilt=0.5)
    ctrl = Se3PositionController(GAINS, loop, NOMINAL)
    out = ctrl.update(0, odom((-10.0, -5.0, 1.0)), ref((0.0, 0.0, 1.0)))
    assert out.tilt_clamped
    u = b3(out.attitude.angles)
    assert math.acos(u[2]) == pytest.approx(0.5, abs=1e-12)
    # Horizontal direction of kx e: (4 * 10, 9 * 5).
    assert math.atan2(u[1], u[0]) == pytest.approx(math.atan2(45.0, 40.0), abs=1e-12)


# --------------------------------------------------------------------------------------------
# Lee's desired frame and its Euler angles
# --------------------------------------------------------------------------------------------


@settings(derandomize=True, max_examples=500, deadline=None)
@given(st.floats(-50.0, 50.0), st.floats(-50.0, 50.0), st.floats(0.5, 100.0), st.floats(-4.0, 4.0))
@example(0.0, 0.0, 10.0, 0.0)
@example(3.0, -4.0, 1.0, 0.5 * math.pi)
def test_desired_frame_is_lee_construction(fx: float, fy: float, fz: float, psi: float) -> None:
    rd = np.array(desired_rotation(fx, fy, fz, psi))
    b1d, b2d, b3d = rd[:, 0], rd[:, 1], rd[:, 2]
    b1c = np.array([math.cos(psi), math.sin(psi), 0.0])
    np.testing.assert_allclose(rd.T @ rd, np.eye(3), atol=1e-12)
    assert np.linalg.det(rd) == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(b3d, np.array([fx, fy, fz]) / math.hypot(fx, fy, fz), atol=1e-13)
    # b1d in span(b1c, b3d), on b1c's side: the normalised projection of b1c onto b3d's plane.
    proj = b1c - (b1c @ b3d) * b3d
    np.testing.assert_allclose(b1d, proj / np.linalg.norm(proj), atol=1e-12)
    assert abs(np.linalg.det(np.column_stack([b1c, b3d, b1d]))) < 1e-12
    np.testing.assert_allclose(b2d, np.cross(b3d, b1c) / np.linalg.norm(np.cross(b3d, b1c)), atol=1e-12)


@settings(derandomize=True, max_examples=300, deadline=None)
@given(
    st.tuples(*[st.floats(-3.0, 3.0)] * 3),
    st.tuples(*[st.floats(-2.0, 2.0)] * 3),
    st.floats(-math.pi, math.pi),
)
def test_published_euler_angles_reproduce_lee_frame(e, v, yaw) -> None:
    ctrl = Se3PositionController(GAINS, LOOP, NOMINAL)
    m, g = NOMINAL.mass, NOMINAL.gravity
    out = ctrl.update(0, odom(e, velocity_body=v), ref(ZERO3, yaw))
    f = [m * (-GAINS.kx[i] * e[i] - GAINS.kv[i] * v[i]) for i in range(3)]
    f[2] += m * g
    if out.tilt_clamped:  # the clamped F is checked against the paper loop above; use its direction
        f = list(b3(out.attitude.angles))
    np.testing.assert_allclose(
        np.array(rotation_matrix(*out.attitude.angles)), np.array(desired_rotation(*f, yaw)), atol=1e-12
    )


@pytest.mark.parametrize(("tx", "ty"), [(0.3, 0.0), (0.0, -0.4), (0.3, 0.2), (-0.25, 0.35)])
def test_yaw_of_lee_frame_differs_from_psi_d_by_the_closed_form(tx: float, ty: float) -> None:
    """psi_d = 0, b3d = (x, y, z): b1d ~ e1 - x b3d, so the ZYX yaw is atan2(-x y, 1 - x^2);
    zero when the tilt is along or across b1c, where the arcsin mapping's psi_d is also exact."""
    n = math.sqrt(tx * tx + ty * ty + 1.0)
    x, y = tx / n, ty / n
    ctrl = Se3PositionController(GAINS, LOOP, NOMINAL)
    m, g = NOMINAL.mass, NOMINAL.gravity
    # A position error whose force is m g (tx, ty, 1): kx e = -g t.
    p = (-g * tx / GAINS.kx[0], -g * ty / GAINS.kx[1], 0.0)
    out = ctrl.update(0, odom(p), ref(ZERO3, 0.0))
    np.testing.assert_allclose(b3(out.attitude.angles), (x, y, 1.0 / n), atol=1e-13)
    assert out.attitude.angles[2] == pytest.approx(math.atan2(-x * y, 1.0 - x * x), abs=1e-13)
    assert out.thrust.thrust == pytest.approx(m * g, rel=1e-13)  # level body: F_z


# --------------------------------------------------------------------------------------------
# Parameters, reconfigure
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "key"),
    [({"kx": (1.0, 0.0, 1.0)}, "kx[1]"), ({"kv": (-1.0, 1.0, 1.0)}, "kv[0]"), ({"kx": (1.0, 1.0)}, "kx")],
)
def test_bad_gains_are_refused_naming_the_key(kwargs, key) -> None:
    with pytest.raises(ParameterError) as info:
        Se3PositionParams(**kwargs)
    assert info.value.key == key


def test_reconfigure_takes_new_gains_and_refuses_a_new_rate() -> None:
    ctrl = Se3PositionController(GAINS, LOOP, NOMINAL)
    new = Se3PositionParams(kx=(1.0, 1.0, 2.0))
    ctrl.reconfigure(new, LOOP)
    out = ctrl.update(0, odom((0.0, 0.0, 0.5)), ref((0.0, 0.0, 1.0)))
    assert out.thrust.thrust == pytest.approx(NOMINAL.mass * (NOMINAL.gravity + 2.0 * 0.5), rel=1e-14)
    with pytest.raises(ParameterError):
        ctrl.reconfigure(new, PositionCtrlParams(rate=50.0))


# --------------------------------------------------------------------------------------------
# Closed loop on the direct loop (the whole stack: plant, sensors, both SE(3) cores)
# --------------------------------------------------------------------------------------------


def test_hover_with_se3_reaches_and_holds_one_metre() -> None:
    from quadsim.sim.flight import fly
    from quadsim.sim.scenario import load_scenario

    res = fly(load_scenario("hover", controller="se3"))
    assert res.status.name == "COMPLETED"
    t = np.array(res.log.t)
    pos = np.array(res.log.position)
    hold = t >= 4.0  # the climb ramp ends at 2 s
    err = np.linalg.norm(pos[hold] - (0.0, 0.0, 1.0), axis=1)
    assert err.max() < 0.02
    assert np.linalg.norm(pos[-1] - (0.0, 0.0, 1.0)) < 1e-3
    assert res.log.pos_estimate == ZERO3 and res.log.att_estimate == ZERO3


def test_paper_sim_feasible_with_se3_flies_and_sags_by_the_static_closed_form() -> None:
    """20 s with the four-fold mass error and no integral action: the altitude settles where
    m_nom (g - kx e) + L_z w_z + F_z,mean = m g, e = (m_nom g + L_z w_z + F_z,mean - m g) / (m_nom kx)."""
    from quadsim.sim.flight import fly
    from quadsim.sim.scenario import load_scenario

    sc = load_scenario("paper-sim-feasible", controller="se3")
    res = fly(sc)
    assert res.status.name == "COMPLETED" and res.end_time == pytest.approx(20.0)
    t = np.array(res.log.t)
    ez = np.array(res.log.reference)[:, 2] - np.array(res.log.position)[:, 2]
    m, mn = sc.plant.vehicle.mass, sc.controller.nominal.mass
    g = sc.plant.vehicle.gravity
    lz, wz = sc.plant.linear_drag[2], sc.environment.wind.mean[2]
    fz_mean = 0.5  # offset of the z force sine
    kx = sc.controller.se3.position.kx[2]
    sag = (m * g - mn * g - lz * wz - fz_mean) / (mn * kx)
    assert float(ez[t >= 10.0].mean()) == pytest.approx(sag, abs=0.01)
    rmse_xy = np.sqrt(np.mean((np.array(res.log.reference) - np.array(res.log.position))[:, :2] ** 2, axis=0))
    assert (rmse_xy < 0.45).all()


def test_node_config_builds_and_reconfigures_the_core_of_its_law() -> None:
    from quad_common.flatparams import apply, flatten
    from quad_position_ctrl.config import PositionCtrlConfig

    assert type(PositionCtrlConfig().make_controller()) is PositionController
    cfg = PositionCtrlConfig(law="se3", se3=GAINS, nominal=NOMINAL)
    core = cfg.make_controller()
    assert type(core) is Se3PositionController and core.params == GAINS
    flat = {p.name: p for p in flatten(cfg, read_only=("law",))}
    assert flat["law"].value == "se3" and flat["law"].read_only and flat["se3.kx"].value == list(GAINS.kx)
    new = apply(cfg, {"se3.kx": [1.0, 1.0, 2.0]})
    new.reconfigure(core)
    out = core.update(0, odom((0.0, 0.0, 0.5)), ref((0.0, 0.0, 1.0)))
    assert out.thrust.thrust == pytest.approx(NOMINAL.mass * (NOMINAL.gravity + 2.0 * 0.5), rel=1e-14)
