"""Closed-form and conservation tests of the plant (quad_dynamics.plant.Plant).

Equilibria, free fall (RK4 is exact for a quadratic), conservation of angular momentum with and
without rotor gyroscopics, drag on the air-relative velocity, the aerodynamic moment, the motor
lag, clipping, ground contact, time-varying mass/inertia, parameter validation, and the mixer's
signs as seen by the plant."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quad_common.frames import matrix_from_quat, quat_from_euler
from quad_common.mixer import Mixer
from quad_common.params import ParameterError, from_mapping
from quad_common.vehicle import VehicleParams
from quad_dynamics.plant import (
    STATE_SIZE,
    Exogenous,
    InertiaDrift,
    InitialState,
    MotorParams,
    PayloadStep,
    Plant,
    PlantParams,
)

SEED = 911
ZERO3 = (0.0, 0.0, 0.0)
DT = 1e-3


def exo(prm: PlantParams, t: float = 0.0, wind=ZERO3, force=ZERO3, torque=ZERO3, inertia=None) -> Exogenous:
    return Exogenous(wind, force, torque, prm.mass_at(t), inertia or prm.inertia_at(t))


def run(plant: Plant, cmd, e: Exogenous, n: int):
    """Step n times; yield (time after the step, state)."""
    for k in range(1, n + 1):
        plant.step(cmd, e)
        yield k * plant.dt, plant.x


def hover_cmd(v: VehicleParams) -> tuple[float, float, float, float]:
    w = math.sqrt(v.mass * v.gravity / (4.0 * v.lift_coefficient))
    return (w, w, w, w)


# --------------------------------------------------------------------------------------------
# Equilibria and closed forms
# --------------------------------------------------------------------------------------------


def test_hover_equilibrium() -> None:
    prm = PlantParams(ground=False, initial=InitialState(position=(1.0, -2.0, 3.0), yaw=0.7))
    plant = Plant(prm, DT)
    assert len(plant.x) == STATE_SIZE
    q0 = quat_from_euler(0.0, 0.0, 0.7)
    e = exo(prm)
    for _, x in run(plant, hover_cmd(prm.vehicle), e, 1000):
        np.testing.assert_allclose(x[0:3], (1.0, -2.0, 3.0), atol=1e-9)
        np.testing.assert_allclose(x[3:6], ZERO3, atol=1e-9)
        np.testing.assert_allclose(x[6:10], q0, atol=1e-12)
        np.testing.assert_allclose(x[10:13], ZERO3, atol=1e-12)
    assert plant.thrust == pytest.approx(prm.vehicle.weight, rel=1e-14)
    np.testing.assert_allclose(plant.torque, ZERO3, atol=1e-12)


def test_free_fall_is_exact() -> None:
    prm = PlantParams(ground=False, linear_drag=ZERO3, initial=InitialState(position=(0.5, 0.25, 100.0)))
    plant = Plant(prm, DT)
    g = prm.vehicle.gravity
    e = exo(prm)
    for t, x in run(plant, (0.0, 0.0, 0.0, 0.0), e, 1000):
        assert x[2] == pytest.approx(100.0 - 0.5 * g * t * t, abs=1e-9)
        assert x[5] == pytest.approx(-g * t, abs=1e-9)
        assert x[0] == 0.5 and x[1] == 0.25 and x[3] == 0.0 and x[4] == 0.0
    assert plant.acceleration((0.0,) * 4, e) == pytest.approx((0.0, 0.0, -g), abs=1e-15)


def test_terminal_velocity_under_drag() -> None:
    drag = (2.0, 5.0, 6.0)
    prm = PlantParams(ground=False, linear_drag=drag, initial=InitialState(position=(0.0, 0.0, 1e4)))
    plant = Plant(prm, 0.01)
    m, g = prm.vehicle.mass, prm.vehicle.gravity
    v_term = -m * g / drag[2]
    for t, x in run(plant, (0.0,) * 4, exo(prm), 3000):
        # v_z(t) = v_term (1 - exp(-L t / m)); RK4 at h L/m = 0.012 is accurate to ~1e-10 here.
        assert x[5] == pytest.approx(v_term * (1.0 - math.exp(-drag[2] * t / m)), abs=1e-8)
    assert plant.x[5] == pytest.approx(v_term, abs=1e-6)
    assert v_term == pytest.approx(-8.175, abs=1e-12)


def test_drag_acts_on_air_relative_velocity() -> None:
    drag = (10.0, 12.5, 15.0)
    wind = (2.0, -1.5, 0.7)
    prm = PlantParams(ground=False, linear_drag=drag)
    plant = Plant(prm, 0.01)
    m = prm.vehicle.mass
    for t, x in run(plant, hover_cmd(prm.vehicle), exo(prm, wind=wind), 1500):
        for i in range(3):
            assert x[3 + i] == pytest.approx(wind[i] * (1.0 - math.exp(-drag[i] * t / m)), abs=1e-8)
    np.testing.assert_allclose(plant.x[3:6], wind, atol=1e-9)
    np.testing.assert_allclose(plant.x[10:13], ZERO3, atol=1e-12)  # the wind exerts no moment


def test_aerodynamic_moment_drives_rates_to_air_rates() -> None:
    # Spherical inertia: Omega x I Omega = 0, so each axis relaxes exponentially to Omega_air.
    wair = (0.3, -0.5, 0.8)
    md = (3.0, 5.0, 3.0)
    i0 = 2.0
    prm = PlantParams(
        ground=False,
        vehicle=VehicleParams(inertia=(i0, i0, i0)),
        angular_drag=md,
        rotor_inertia=0.0,
        air_angular_velocity=wair,
    )
    plant = Plant(prm, 2e-3)
    w0 = (1.0, 0.2, -0.4)
    plant.x[10:13] = w0
    for t, x in run(plant, (0.0,) * 4, exo(prm), 6000):
        for i in range(3):
            assert x[10 + i] == pytest.approx(
                wair[i] + (w0[i] - wair[i]) * math.exp(-md[i] * t / i0), abs=1e-10
            )
    np.testing.assert_allclose(plant.x[10:13], wair, atol=1e-7)
    # An asymmetric body with Omega_air along a principal axis ends spinning at Omega_air.
    wair = (0.0, 0.0, 0.8)
    prm = PlantParams(ground=False, rotor_inertia=0.0, air_angular_velocity=wair)
    plant = Plant(prm, 0.005)
    plant.x[10:13] = (0.4, -0.3, -1.0)
    for _ in run(plant, (0.0,) * 4, exo(prm), 6000):
        pass
    np.testing.assert_allclose(plant.x[10:13], wair, atol=1e-9)


# --------------------------------------------------------------------------------------------
# Conservation of angular momentum
# --------------------------------------------------------------------------------------------


def _world_momentum(x: list[float], inertia, h_r: float) -> np.ndarray:
    r = np.array(matrix_from_quat((x[6], x[7], x[8], x[9])))
    om = np.array(x[10:13])
    return r @ (np.array(inertia) * om + np.array([0.0, 0.0, h_r]))


def test_torque_free_rotation_conserves_momentum() -> None:
    inertia = (1.0, 2.0, 2.5)
    prm = PlantParams(
        ground=False,
        vehicle=VehicleParams(inertia=inertia),
        linear_drag=ZERO3,
        angular_drag=ZERO3,
        rotor_inertia=0.0,
    )
    plant = Plant(prm, DT)
    plant.x[6:10] = quat_from_euler(0.3, -0.2, 1.0)
    plant.x[10:13] = (0.7, -0.4, 0.9)  # not along a principal axis: the body tumbles
    l0 = _world_momentum(plant.x, inertia, 0.0)
    e0 = 0.5 * float(np.dot(np.array(inertia) * plant.x[10:13], plant.x[10:13]))
    spread = 0.0
    for _, x in run(plant, (0.0,) * 4, exo(prm), 5000):
        l1 = _world_momentum(x, inertia, 0.0)
        assert np.linalg.norm(l1 - l0) <= 1e-6 * np.linalg.norm(l0)
        spread = max(spread, float(np.max(np.abs(np.array(x[10:13]) - (0.7, -0.4, 0.9)))))
    e1 = 0.5 * float(np.dot(np.array(inertia) * plant.x[10:13], plant.x[10:13]))
    assert e1 == pytest.approx(e0, rel=1e-6)
    assert spread > 0.1  # the body rates did change: the test is not trivially satisfied


def test_gyroscopic_sign_conserves_total_momentum() -> None:
    # alpha_d = 0 and rotors 1, 3 (and 2, 4) at equal speeds: no rotor torque at all, but a net
    # rotor angular momentum h_r = I_r (-w1 + w2 - w3 + w4) along body z (rotors 1, 3 spin CW).
    inertia = (1.0, 2.0, 2.5)
    ir = 5e-4
    prm = PlantParams(
        ground=False,
        vehicle=VehicleParams(inertia=inertia, drag_torque_coefficient=0.0),
        linear_drag=ZERO3,
        angular_drag=ZERO3,
        rotor_inertia=ir,
    )
    cmd = (200.0, 900.0, 200.0, 900.0)
    h_r = ir * (-cmd[0] + cmd[1] - cmd[2] + cmd[3])
    plant = Plant(prm, DT)
    plant.x[6:10] = quat_from_euler(-0.4, 0.25, 2.0)
    plant.x[10:13] = (0.7, -0.4, 0.9)
    l0 = _world_momentum(plant.x, inertia, h_r)
    wrong0 = _world_momentum(plant.x, inertia, -h_r)
    wrong_drift = 0.0
    for _, x in run(plant, cmd, exo(prm), 5000):
        assert np.linalg.norm(_world_momentum(x, inertia, h_r) - l0) <= 1e-6 * np.linalg.norm(l0)
        wrong_drift = max(wrong_drift, float(np.linalg.norm(_world_momentum(x, inertia, -h_r) - wrong0)))
    np.testing.assert_allclose(plant.torque, ZERO3, atol=1e-12)
    # With the opposite sign of h_r the "momentum" is not conserved: the check is sharp.
    assert wrong_drift > 1e-2 * np.linalg.norm(l0)


# --------------------------------------------------------------------------------------------
# The mixer's signs as seen by the plant, and the derivative itself
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("axis", "torque"), [(0, 2.0), (1, 3.0), (2, 5.0)])
def test_positive_torques_give_positive_accelerations(axis: int, torque: float) -> None:
    prm = PlantParams(ground=False)
    veh = prm.vehicle
    u = [0.0, 0.0, 0.0]
    u[axis] = torque
    w = Mixer(veh, limits=False).mix(veh.weight, *u).speeds
    if axis == 0:
        assert w[3] > w[1]
    elif axis == 1:
        assert w[2] > w[0]
    else:
        assert w[0] > w[1] and w[2] > w[3]
    plant = Plant(prm, DT)
    d = plant.derivative(plant.x, w, exo(prm))
    rates = d[10:13]
    assert rates[axis] == pytest.approx(torque / veh.inertia[axis], rel=1e-9)
    assert rates[axis] > 0.0
    for j in range(3):
        if j != axis:
            assert abs(rates[j]) < 1e-12
    np.testing.assert_allclose(d[3:6], ZERO3, atol=1e-12)  # thrust m g holds it up


def test_derivative_matches_newton_euler() -> None:
    rng = np.random.default_rng(SEED)
    prm = PlantParams(ground=False, air_angular_velocity=(0.1, -0.2, 0.3), rotor_inertia=2e-4)
    veh = prm.vehicle
    plant = Plant(prm, DT)
    a, d, ad = veh.lift_coefficient, veh.arm_length, veh.drag_torque_coefficient
    for _ in range(100):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        x = [*rng.normal(size=3), *rng.normal(size=3), *q, *rng.normal(size=3), 0.0, 0.0, 0.0, 0.0]
        w = tuple(float(v) for v in rng.uniform(0.0, 1000.0, 4))
        e = Exogenous(
            tuple(rng.normal(size=3)),
            tuple(rng.normal(size=3)),
            tuple(rng.normal(size=3)),
            4.0,
            (2.0, 3.0, 4.0),
        )
        dx = plant.derivative(x, w, e)
        s = np.array(w) ** 2
        u1 = a * s.sum()
        tau = np.array([d * a * (s[3] - s[1]), d * a * (s[2] - s[0]), ad * (s[0] - s[1] + s[2] - s[3])])
        r = np.array(matrix_from_quat(tuple(q)))
        v = np.array(x[3:6])
        acc = (r @ [0, 0, u1] - np.array(prm.linear_drag) * (v - e.wind) + np.array(e.force)) / e.mass
        acc[2] -= veh.gravity
        om = np.array(x[10:13])
        inertia = np.array(e.inertia)
        h = np.array([0.0, 0.0, prm.rotor_inertia * (-w[0] + w[1] - w[2] + w[3])])
        dom = (
            tau
            - np.cross(om, inertia * om + h)
            - np.array(prm.angular_drag) * (om - prm.air_angular_velocity)
            + np.array(e.torque)
        ) / inertia
        qw, qv = q[0], q[1:]
        dq = 0.5 * np.array([-qv @ om, *(qw * om + np.cross(qv, om))])
        np.testing.assert_allclose(dx[0:3], v, rtol=1e-14)
        np.testing.assert_allclose(dx[3:6], acc, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(dx[6:10], dq, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(dx[10:13], dom, rtol=1e-10, atol=1e-10)
        assert dx[13:] == [0.0, 0.0, 0.0, 0.0]


# --------------------------------------------------------------------------------------------
# Motors: lag and limits
# --------------------------------------------------------------------------------------------


def test_motor_lag_step_response() -> None:
    tau = 0.02
    prm = PlantParams(ground=False, motor=MotorParams(lag_enabled=True, time_constant=tau))
    plant = Plant(prm, DT)
    cmd = (800.0, 1000.0, 1200.0, 900.0)
    for t, x in run(plant, cmd, exo(prm), 200):
        for i in range(4):
            assert x[13 + i] == pytest.approx(cmd[i] * (1.0 - math.exp(-t / tau)), abs=1e-6 * cmd[i])


def test_motor_limits_clip_commands() -> None:
    veh = VehicleParams(min_rotor_speed=100.0, max_rotor_speed=1500.0)
    cmd = (-50.0, 800.0, 2000.0, 1200.0)
    clipped = (100.0, 800.0, 1500.0, 1200.0)
    # Without lag the rotors take the clipped command at once.
    prm = PlantParams(ground=False, vehicle=veh, motor=MotorParams(limits_enabled=True))
    plant = Plant(prm, DT)
    plant.step(cmd, exo(prm))
    assert tuple(plant.x[13:17]) == clipped
    s = np.array(clipped) ** 2
    assert plant.thrust == pytest.approx(veh.lift_coefficient * s.sum(), rel=1e-14)
    assert plant.clip(-50.0) == 100.0 and plant.clip(2000.0) == 1500.0 and plant.clip(700.0) == 700.0
    # With lag they tend to it.
    tau = 0.02
    prm = PlantParams(ground=False, vehicle=veh, motor=MotorParams(limits_enabled=True, lag_enabled=True))
    plant = Plant(prm, DT)
    for t, x in run(plant, cmd, exo(prm), 100):
        for i in range(4):
            assert x[13 + i] == pytest.approx(clipped[i] * (1.0 - math.exp(-t / tau)), abs=1e-6 * clipped[i])
    # Limits off: the command passes unchanged (signed speeds allowed).
    prm = PlantParams(ground=False, vehicle=veh)
    plant = Plant(prm, DT)
    plant.step(cmd, exo(prm))
    assert tuple(plant.x[13:17]) == cmd


# --------------------------------------------------------------------------------------------
# Ground contact
# --------------------------------------------------------------------------------------------


def test_rests_on_the_ground_below_weight() -> None:
    prm = PlantParams(ground=True, initial=InitialState(position=(1.0, 2.0, 0.0), yaw=0.3))
    veh = prm.vehicle
    plant = Plant(prm, DT)
    assert plant.on_ground
    # 90 % of the weight and roll/pitch torques: it must stay put, level, yaw kept.
    cmd = Mixer(veh, limits=False).mix(0.9 * veh.weight, 3.0, -2.0, 0.0).speeds
    e = exo(prm, force=(0.0, 0.0, 0.05 * veh.weight))
    for _, x in run(plant, cmd, e, 500):
        np.testing.assert_allclose(x[0:2], (1.0, 2.0), atol=1e-12)
        assert tuple(x[2:6]) == (0.0, 0.0, 0.0, 0.0)
        assert tuple(x[10:13]) == ZERO3
        np.testing.assert_allclose(x[6:10], quat_from_euler(0.0, 0.0, 0.3), atol=1e-15)
        assert plant.on_ground
    assert plant.acceleration(cmd, e) == (0.0, 0.0, 0.0)


def test_resting_vehicle_does_not_slide() -> None:
    # Resting means resting: wind, a horizontal disturbance force and a yaw torque must not make a
    # vehicle that sits on the ground (velocity and rates zeroed every step) creep across it or
    # turn on the spot by one step's motion per step.
    prm = PlantParams(ground=True, initial=InitialState(position=(1.0, 2.0, 0.0), yaw=0.3))
    plant = Plant(prm, DT)
    e = exo(prm, wind=(3.0, 0.0, 0.0), force=(4.0, -3.0, 0.0), torque=(0.0, 0.0, 1.0))
    for _, x in run(plant, (0.0,) * 4, e, 1000):
        assert plant.on_ground
        assert tuple(x[3:6]) == (0.0, 0.0, 0.0)
        np.testing.assert_allclose(x[0:2], (1.0, 2.0), atol=1e-9)
        np.testing.assert_allclose(x[6:10], quat_from_euler(0.0, 0.0, 0.3), atol=1e-12)


def test_lifts_off_above_weight() -> None:
    prm = PlantParams(ground=True, linear_drag=ZERO3)
    veh = prm.vehicle
    plant = Plant(prm, DT)
    cmd = tuple(1.2 * w for w in hover_cmd(veh))  # thrust 1.44 m g
    a = 1.44 * veh.gravity - veh.gravity
    for t, x in run(plant, cmd, exo(prm), 300):
        assert x[2] == pytest.approx(0.5 * a * t * t, rel=1e-9)
        assert not plant.on_ground


def test_drop_lands_at_zero_and_stops() -> None:
    prm = PlantParams(ground=True, linear_drag=ZERO3, initial=InitialState(position=(0.0, 0.0, 1.0)))
    plant = Plant(prm, DT)
    assert not plant.on_ground
    landed = None
    for t, x in run(plant, (0.0,) * 4, exo(prm), 1500):
        assert x[2] >= 0.0
        if landed is None and x[2] == 0.0:
            landed = t
    assert plant.on_ground
    assert tuple(plant.x[0:6]) == (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    # First step at or after the free-fall time sqrt(2 h / g) = 0.4515 s.
    assert landed == pytest.approx(math.ceil(math.sqrt(2.0 / prm.vehicle.gravity) / DT) * DT, abs=1e-12)


# --------------------------------------------------------------------------------------------
# Time-varying mass and inertia
# --------------------------------------------------------------------------------------------


def test_inertia_drift_and_payload() -> None:
    prm = PlantParams(
        vehicle=VehicleParams(inertia=(2.0, 3.0, 3.0)),
        inertia_drift=InertiaDrift(enabled=True, t_start=2.0, t_end=12.0, inertia_end=(3.0, 4.0, 4.0)),
        payload=PayloadStep(enabled=True, time=5.0, mass=0.5, inertia=(0.1, 0.2, 0.3)),
    )
    assert prm.inertia_at(0.0) == (2.0, 3.0, 3.0)
    assert prm.inertia_at(2.0) == (2.0, 3.0, 3.0)
    np.testing.assert_allclose(prm.inertia_at(4.0), (2.2, 3.2, 3.2), rtol=1e-14)
    np.testing.assert_allclose(prm.inertia_at(7.0), (2.5 + 0.1, 3.5 + 0.2, 3.5 + 0.3), rtol=1e-14)
    np.testing.assert_allclose(prm.inertia_at(12.0), (3.1, 4.2, 4.3), rtol=1e-14)
    np.testing.assert_allclose(prm.inertia_at(100.0), (3.1, 4.2, 4.3), rtol=1e-14)
    assert prm.mass_at(4.999) == 5.0
    assert prm.mass_at(5.0) == 5.5
    assert prm.mass_at(50.0) == 5.5
    off = PlantParams()
    assert off.mass_at(10.0) == 5.0 and off.inertia_at(10.0) == (2.0, 3.0, 5.0)


def test_payload_step_changes_the_hover_balance() -> None:
    # The plant uses the exogenous mass: after the payload the hover thrust no longer holds it.
    prm = PlantParams(ground=False, payload=PayloadStep(enabled=True, time=0.0, mass=0.5))
    plant = Plant(prm, DT)
    a = plant.derivative(plant.x, hover_cmd(prm.vehicle), exo(prm, 1.0))[5]
    assert a == pytest.approx(prm.vehicle.weight / 5.5 - prm.vehicle.gravity, rel=1e-12)


# --------------------------------------------------------------------------------------------
# Parameter validation
# --------------------------------------------------------------------------------------------


def test_parameter_validation() -> None:
    cases = [
        ({"vehicle": {"mass": math.nan}}, "vehicle.mass"),
        ({"vehicle": {"mass": -5.0}}, "vehicle.mass"),
        ({"vehicle": {"mass": 0.0}}, "vehicle.mass"),
        ({"vehicle": {"inertia": [1.0, 1.0, 2.5]}}, "vehicle.inertia"),
        ({"vehicle": {"inertia": [4.0, 1.0, 2.0]}}, "vehicle.inertia"),
        ({"vehicle": {"max_rotor_speed": 10.0, "min_rotor_speed": 20.0}}, "vehicle.max_rotor_speed"),
        ({"linear_drag": [1.0, -1.0, 1.0]}, "linear_drag[1]"),
        ({"rotor_inertia": math.nan}, "rotor_inertia"),
        ({"motor": {"time_constant": -0.1}}, "motor.time_constant"),
        ({"inertia_drift": {"t_start": 5.0, "t_end": 1.0}}, "inertia_drift.t_end"),
        ({"payload": {"enabled": True, "mass": -5.0}}, "payload.mass"),
        ({"payload": {"enabled": True, "inertia": [-2.0, 0.0, 0.0]}}, "payload.inertia"),
    ]
    for data, key in cases:
        with pytest.raises(ParameterError) as exc:
            from_mapping(PlantParams, data)
        assert exc.value.key == key, data
    with pytest.raises(ParameterError) as exc:
        VehicleParams(inertia=(1.0, 1.0, 3.0))
    assert exc.value.key == "inertia"
    VehicleParams(inertia=(1.0, 1.0, 2.0))  # the flat-plate limit is a rigid body
    with pytest.raises(ParameterError):
        Plant(PlantParams(), 0.0)


# --------------------------------------------------------------------------------------------
# The written-out RK4 of Plant.step against the textbook form built on Plant.derivative
# --------------------------------------------------------------------------------------------


def textbook_step(plant: Plant, cmd, e: Exogenous) -> list[float]:
    """One RK4 step from plant.x on plant.derivative with lists (the form Plant.step unrolls),
    quaternion renormalised with w >= 0; ground contact not applied."""
    wc = tuple(plant.clip(c) for c in cmd)
    x = list(plant.x)
    if not plant.params.motor.lag_enabled:
        x[13:17] = wc
    h = plant.dt
    f = plant.derivative
    k1 = f(x, wc, e)
    k2 = f([a + 0.5 * h * b for a, b in zip(x, k1, strict=True)], wc, e)
    k3 = f([a + 0.5 * h * b for a, b in zip(x, k2, strict=True)], wc, e)
    k4 = f([a + h * b for a, b in zip(x, k3, strict=True)], wc, e)
    h6 = h / 6.0
    xn = [a + h6 * (b + 2.0 * (c + d) + g) for a, b, c, d, g in zip(x, k1, k2, k3, k4, strict=True)]
    qw, qx, qy, qz = xn[6:10]
    n = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    if qw < 0.0:
        n = -n
    xn[6:10] = [qw / n, qx / n, qy / n, qz / n]
    return xn


def random_case(rng: np.random.Generator, signed: bool):
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    lo = -900.0 if signed else 0.0
    x = [
        *rng.normal(size=3),
        *rng.normal(size=3) * 3.0,
        *q,
        *rng.normal(size=3) * 2.0,
        *rng.uniform(lo, 900.0, 4),
    ]
    cmd = tuple(float(v) for v in rng.uniform(lo - 200.0, 1200.0, 4))
    e = Exogenous(
        tuple(float(v) for v in rng.normal(size=3)),
        tuple(float(v) for v in rng.normal(size=3)),
        tuple(float(v) for v in rng.normal(size=3)),
        float(rng.uniform(1.0, 6.0)),
        tuple(float(v) for v in rng.uniform(0.1, 0.2, 3) * (1.0, 1.5, 2.5)),
    )
    return [float(v) for v in x], cmd, e


@pytest.mark.parametrize("lag", [False, True])
@pytest.mark.parametrize("limits", [False, True])
def test_step_is_the_textbook_rk4_bit_for_bit(lag: bool, limits: bool) -> None:
    rng = np.random.default_rng(SEED + 2 * lag + limits)
    veh = VehicleParams(
        inertia=(0.2, 0.3, 0.5), drag_torque_coefficient=5.6e-7, min_rotor_speed=100.0, max_rotor_speed=950.0
    )
    prm = PlantParams(
        vehicle=veh,
        ground=False,
        air_angular_velocity=(0.3, -0.2, 0.1),
        rotor_inertia=3e-4,
        motor=MotorParams(lag_enabled=lag, time_constant=0.02, limits_enabled=limits),
    )
    for dt in (1e-3, 4e-3):
        plant = Plant(prm, dt)
        for i in range(200):
            x, cmd, e = random_case(rng, signed=not limits and i % 2 == 0)
            if i % 7 == 0:  # rotors at rest and a zero command: w |w| of signed zeros
                x[13:17] = [0.0, -0.0, 0.0, -0.0]
                cmd = (0.0, -0.0, -0.0, 0.0)
            plant.x = list(x)
            want = textbook_step(plant, cmd, e)
            plant.step(cmd, e)
            assert plant.x == want  # exact float equality, every component
            assert [math.copysign(1.0, v) for v in plant.x] == [math.copysign(1.0, v) for v in want]
            # the wrench reported is the one of the rotor speeds at the start of the step
            w = (plant.clip(c) for c in cmd) if not lag else x[13:17]
            s = [v * abs(v) for v in w]
            a, d, ad = veh.lift_coefficient, veh.arm_length, veh.drag_torque_coefficient
            assert plant.thrust == a * (s[0] + s[1] + s[2] + s[3])
            assert plant.torque == (
                d * a * (s[3] - s[1]),
                d * a * (s[2] - s[0]),
                ad * (s[0] - s[1] + s[2] - s[3]),
            )
            # and the acceleration is the linear part of the derivative at the new state
            wc = tuple(plant.clip(c) for c in cmd)
            assert plant.acceleration(cmd, e) == tuple(plant.derivative(plant.x, wc, e)[3:6])


def test_step_keeps_rk4_order_four() -> None:
    # Halving dt over a fixed 20 ms divides the error against a fine reference by ~2^4.
    prm = PlantParams(ground=False, motor=MotorParams(lag_enabled=True, time_constant=0.05))
    rng = np.random.default_rng(SEED)
    x, _, e = random_case(rng, signed=False)
    cmd = (900.0, 700.0, 800.0, 750.0)

    def advance(dt: float, n: int) -> np.ndarray:
        plant = Plant(prm, dt)
        plant.x = list(x)
        for _ in range(n):
            plant.step(cmd, e)
        return np.array(plant.x)

    ref = advance(0.02 / 64, 64)
    e1 = np.abs(advance(0.02, 1) - ref).max()
    e2 = np.abs(advance(0.01, 2) - ref).max()
    assert 12.0 < e1 / e2 < 24.0  # 16 for order 4 (8 for order 3, 32 for order 5)
