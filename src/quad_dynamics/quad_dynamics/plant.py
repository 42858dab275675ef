"""The quadrotor plant: Newton-Euler 6-DoF rigid body with rotors, drag and ground contact.

State ``x`` (17 floats, a list):
    0-2   position p, world ENU, m
    3-5   velocity v, world, m/s
    6-9   orientation quaternion q = (w, x, y, z), body FLU to world
    10-12 body angular velocity Omega = (p, q, r), rad/s
    13-16 rotor speeds w1..w4, rad/s (signed; see :mod:`quad_common.mixer`)

Equations (paper eqs. 10 and 11, corrected as in docs/paper-departures.md):
    dp/dt     = v
    m dv/dt   = R(q) [0, 0, U1] - L (v - v_wind) + F_a - m g e3
    dq/dt     = 1/2 q (x) [0, Omega]
    I dOmega  = U - Omega x (I Omega) - Omega x h_r - M (Omega - Omega_air) + F_b
    dw_i/dt   = (clip(w_cmd_i) - w_i) / tau            (motor lag on)
with U1..U4 from the mixer, h_r = [0, 0, I_r (-w1 + w2 - w3 + w4)] the rotors' angular momentum,
L = diag(linear_drag) in the world frame (the paper's C = L/m), M = diag(angular_drag) in the
body frame, F_a a world force and F_b a body torque. With the motor lag off the rotor speeds
follow the (clipped) command instantly. The exogenous inputs (wind, F_a, F_b, mass, inertia)
are held constant over one step; the step is classical RK4, the quaternion renormalised after
it. Everything is deterministic.

Ground contact (z = 0 plane, optional): after each step, a vehicle below the ground is put
on it with its downward velocity removed (no bounce); while the thrust and vertical force
cannot lift its weight it rests: velocity and body rates zero, roll and pitch level, yaw kept,
and once resting static friction holds its position and yaw.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

from quad_common.frames import Vec3, quat_from_euler
from quad_common.kernels import kernel
from quad_common.params import (
    OMIT_AT_DEFAULT,
    ParameterError,
    Params,
    check_len,
    check_nonneg,
    check_positive,
)
from quad_common.vehicle import VehicleParams

__all__ = [
    "STATE_SIZE",
    "Exogenous",
    "InertiaDrift",
    "InitialState",
    "MotorParams",
    "PayloadStep",
    "Plant",
    "PlantParams",
    "RotorEfficiency",
]

STATE_SIZE = 17


@dataclass(frozen=True)
class MotorParams(Params):
    """Motor dynamics. Both effects are off in the paper's "as printed" preset."""

    lag_enabled: bool = False
    """First-order lag from commanded to actual rotor speed."""
    time_constant: float = 0.02
    """Motor time constant tau, s."""
    limits_enabled: bool = False
    """Clip commanded speeds to [vehicle.min_rotor_speed, vehicle.max_rotor_speed]."""

    def validate(self) -> None:
        check_positive(self, "time_constant")


@dataclass(frozen=True)
class InertiaDrift(Params):
    """Inertia changing linearly in time (the paper's "fluctuated from 2 to 3, 3 to 4, 3 to 4")."""

    enabled: bool = False
    t_start: float = 0.0
    """Start of the ramp, s."""
    t_end: float = 20.0
    """End of the ramp, s; the inertia then stays at ``inertia_end``."""
    inertia_end: Vec3 = (3.0, 4.0, 4.0)
    """Inertia at ``t_end``, kg m^2."""

    def validate(self) -> None:
        check_len(self, "inertia_end", 3)
        check_positive(self, "inertia_end")
        check_nonneg(self, "t_start")
        if not self.t_end > self.t_start:
            raise ParameterError("t_end", f"must be after t_start ({self.t_start}), got {self.t_end}")


@dataclass(frozen=True)
class PayloadStep(Params):
    """A payload attached in flight: mass and inertia added at ``time``."""

    enabled: bool = False
    time: float = 5.0
    """When the payload is attached, s."""
    mass: float = 0.5
    """Added mass, kg (negative: a payload dropped)."""
    inertia: Vec3 = (0.0, 0.0, 0.0)
    """Added inertia, kg m^2."""

    def validate(self) -> None:
        check_len(self, "inertia", 3)
        check_nonneg(self, "time")


@dataclass(frozen=True)
class RotorEfficiency(Params):
    """Rotors losing efficiency in flight (a damaged propeller, a weak motor): from ``time`` on,
    rotor i's thrust and drag torque are ``factors[i]`` times those of its speed (the speed and
    the rotor's angular momentum are unchanged)."""

    enabled: bool = False
    time: float = 0.0
    """When the loss starts, s."""
    factors: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    """Efficiency of rotors 1..4 from ``time`` on, in [0, 1] (1: intact, 0: no thrust)."""

    def validate(self) -> None:
        check_len(self, "factors", 4)
        check_nonneg(self, "time")
        for i, f in enumerate(self.factors):
            if not 0.0 <= f <= 1.0:
                raise ParameterError(f"factors[{i}]", f"must lie in [0, 1], got {f!r}")

    def first_step(self, dt: float) -> int | None:
        """The first step k with k dt >= ``time`` (the loss acts from it on), None when disabled."""
        return math.ceil(self.time / dt - 1e-9) if self.enabled else None


@dataclass(frozen=True)
class InitialState(Params):
    """Where the run starts (at rest)."""

    position: Vec3 = (0.0, 0.0, 0.0)
    """m, world."""
    yaw: float = 0.0
    """rad."""

    def validate(self) -> None:
        check_len(self, "position", 3)


@dataclass(frozen=True)
class PlantParams(Params):
    """Everything the plant is; defaults are the paper's simulation study."""

    vehicle: VehicleParams = field(default_factory=VehicleParams)
    linear_drag: Vec3 = (2.0, 5.0, 6.0)
    """L = diag(L_d1, L_d2, L_d3), world frame, N s/m."""
    angular_drag: Vec3 = (3.0, 5.0, 3.0)
    """M = diag(M_1, M_2, M_3), body frame, N m s/rad."""
    rotor_inertia: float = 1.0e-4
    """I_r of one rotor about its axis, kg m^2 (the paper gives none)."""
    air_angular_velocity: Vec3 = (0.0, 0.0, 0.0)
    """Omega_air: the aerodynamic moment is -M (Omega - Omega_air), rad/s (the paper's
    "rotational air velocities")."""
    motor: MotorParams = field(default_factory=MotorParams)
    ground: bool = True
    """Ground contact with the plane z = 0."""
    inertia_drift: InertiaDrift = field(default_factory=InertiaDrift)
    payload: PayloadStep = field(default_factory=PayloadStep)
    initial: InitialState = field(default_factory=InitialState)
    rotor_efficiency: RotorEfficiency = field(default_factory=RotorEfficiency, metadata=OMIT_AT_DEFAULT)

    def validate(self) -> None:
        for name in ("linear_drag", "angular_drag", "air_angular_velocity"):
            check_len(self, name, 3)
        check_nonneg(self, "linear_drag", "angular_drag", "rotor_inertia")
        if self.payload.enabled:
            m = self.vehicle.mass + self.payload.mass
            if not m > 0.0:
                raise ParameterError("payload.mass", f"leaves a mass of {m} kg, must stay > 0")
            inertia = [a + b for a, b in zip(self.vehicle.inertia, self.payload.inertia, strict=False)]
            if min(inertia) <= 0.0:
                raise ParameterError("payload.inertia", f"leaves an inertia of {inertia}, must stay > 0")

    def mass_at(self, t: float) -> float:
        """Mass at time t, kg."""
        m = self.vehicle.mass
        if self.payload.enabled and t >= self.payload.time:
            m += self.payload.mass
        return m

    def inertia_at(self, t: float) -> Vec3:
        """Principal inertia at time t, kg m^2 (drift, then payload)."""
        ix, iy, iz = self.vehicle.inertia
        d = self.inertia_drift
        if d.enabled and t > d.t_start:
            s = min((t - d.t_start) / (d.t_end - d.t_start), 1.0)
            ix += s * (d.inertia_end[0] - ix)
            iy += s * (d.inertia_end[1] - iy)
            iz += s * (d.inertia_end[2] - iz)
        p = self.payload
        if p.enabled and t >= p.time:
            ix += p.inertia[0]
            iy += p.inertia[1]
            iz += p.inertia[2]
        return (ix, iy, iz)


class Exogenous(NamedTuple):
    """Inputs from outside the vehicle, held over one step."""

    wind: Vec3
    """Air velocity, world, m/s."""
    force: Vec3
    """F_a, world, N."""
    torque: Vec3
    """F_b, body, N m."""
    mass: float
    """kg."""
    inertia: Vec3
    """kg m^2."""


class PlantCoefficients(NamedTuple):
    """What :func:`rk4_step` needs of one plant, derived once from its parameters (public, frozen)."""

    dt: float
    """Step h, s."""
    linear_drag: Vec3
    """L, N s/m (world)."""
    angular_drag: Vec3
    """M, N m s/rad (body)."""
    air_angular_velocity: Vec3
    """Omega_air, rad/s."""
    g: float
    """m/s^2."""
    alpha: float
    """Lift coefficient, N s^2/rad^2."""
    arm_alpha: float
    """Arm length times lift coefficient, N m s^2/rad^2."""
    alpha_d: float
    """Drag torque coefficient, N m s^2/rad^2."""
    ir: float
    """Rotor inertia, kg m^2."""
    inv_tau: float
    """1 / motor time constant, 1/s."""
    lag: bool
    """Motor lag on."""
    limits: bool
    """Commands clipped to [wmin, wmax]."""
    wmin: float
    """rad/s."""
    wmax: float
    """rad/s."""
    ground: bool
    """Ground contact at z = 0."""


def plant_coefficients(params: PlantParams, dt: float) -> PlantCoefficients:
    """The coefficients of a plant with ``params`` stepped every ``dt`` s."""
    v, m = params.vehicle, params.motor
    return PlantCoefficients(
        dt,
        params.linear_drag,
        params.angular_drag,
        params.air_angular_velocity,
        v.gravity,
        v.lift_coefficient,
        v.arm_length * v.lift_coefficient,
        v.drag_torque_coefficient,
        params.rotor_inertia,
        1.0 / m.time_constant,
        m.lag_enabled,
        m.limits_enabled,
        v.min_rotor_speed,
        v.max_rotor_speed,
        params.ground,
    )


_INTACT = (1.0, 1.0, 1.0, 1.0)


@kernel
def rk4_step(
    pc: PlantCoefficients,
    x: Sequence[float],
    cmd: tuple[float, float, float, float],
    exo: Exogenous,
    eff_on: bool,
    eff: tuple[float, float, float, float],
) -> tuple[tuple[float, ...], float, Vec3]:
    """One step of ``pc.dt`` from state ``x`` (17 floats) with rotor command ``cmd`` (rad/s) held
    and inputs ``exo``; rotor efficiency factors ``eff`` act when ``eff_on``. Returns the new
    state (before ground contact, :func:`contact`) and the thrust (N) and torque (N m) the rotors
    produced at the start of the step.

    Classical RK4 on :meth:`Plant.derivative`, written out with plain local floats (no per-stage
    lists, tuples or calls). It gives the floats of ``k1 = f(x), k2 = f(x + h/2 k1),
    k3 = f(x + h/2 k2), k4 = f(x + h k3), x + h/6 (k1 + 2 (k2 + k3) + k4)`` bit for bit
    (``test_plant`` checks it): the same operations in the same order, except that the
    factors 2 and 1/2 of the thrust direction and of dq/dt are moved onto a neighbouring
    factor (scaling by a power of two is exact, so the rounding is the same), ``-w1 + w2``
    is written ``w2 - w1`` and ``w |w|`` is a comparison instead of a call to ``abs``.
    The position does not enter f, so its stage values are not formed; with the motor lag
    off the rotor speeds are the held command and their terms are computed once.
    """
    (h, (ld0, ld1, ld2), (md0, md1, md2), (wa0, wa1, wa2), g, alpha, arm_alpha, alpha_d, ir, inv_tau,
     lag, limits, lo, hi, _) = pc  # fmt: skip
    c1, c2, c3, c4 = cmd
    if limits:
        c1 = lo if c1 < lo else (hi if c1 > hi else c1)
        c2 = lo if c2 < lo else (hi if c2 > hi else c2)
        c3 = lo if c3 < lo else (hi if c3 > hi else c3)
        c4 = lo if c4 < lo else (hi if c4 > hi else c4)
    if lag:
        w1 = x[13]
        w2 = x[14]
        w3 = x[15]
        w4 = x[16]
    else:  # the rotors take the (clipped) command at once
        w1 = c1
        w2 = c2
        w3 = c3
        w4 = c4
    _, _, _, vx, vy, vz, qw, qx, qy, qz, p, q, r, _, _, _, _ = x
    (wx, wy, wz), (fx, fy, fz), (tx, ty, tz), m, (ix, iy, iz) = exo
    hh = 0.5 * h  # stages 2 and 3
    hq = 0.5 * hh  # the same for 2 dq/dt
    hq4 = 0.5 * h  # stage 4, for 2 dq/dt
    h6 = h / 6.0
    h12 = 0.5 * h6  # h/6 for 2 dq/dt

    # ---- stage 1 at x (with the lag off the rotor terms stay those of the command)
    s1 = w1 * w1 if w1 > 0.0 else (w1 * -w1 if w1 < 0.0 else w1)
    s2 = w2 * w2 if w2 > 0.0 else (w2 * -w2 if w2 < 0.0 else w2)
    s3 = w3 * w3 if w3 > 0.0 else (w3 * -w3 if w3 < 0.0 else w3)
    s4 = w4 * w4 if w4 > 0.0 else (w4 * -w4 if w4 < 0.0 else w4)
    e1, e2, e3, e4 = eff
    if eff_on:
        s1, s2, s3, s4 = s1 * e1, s2 * e2, s3 * e3, s4 * e4
    u1 = alpha * (s1 + s2 + s3 + s4)
    u1x2 = 2.0 * u1
    u2 = arm_alpha * (s4 - s2)
    u3 = arm_alpha * (s3 - s1)
    u4 = alpha_d * (s1 - s2 + s3 - s4)
    hz = ir * (w2 - w1 - w3 + w4)
    thrust, tx0, ty0, tz0 = u1, u2, u3, u4
    # a = (u1 R e3 - L (v - v_wind) + F_a) / m - g e3 with R e3 = (2 (qx qz + qw qy),
    # 2 (qy qz - qw qx), 1 - 2 (qx^2 + qy^2)) (the 2 on u1); g* = 2 dq/dt (the 1/2 in hq, hq4, h12).
    ax1 = (u1x2 * (qx * qz + qw * qy) - ld0 * (vx - wx) + fx) / m
    ay1 = (u1x2 * (qy * qz - qw * qx) - ld1 * (vy - wy) + fy) / m
    az1 = (u1 * (1.0 - 2.0 * (qx * qx + qy * qy)) - ld2 * (vz - wz) + fz) / m - g
    gw1 = -qx * p - qy * q - qz * r
    gx1 = qw * p + qy * r - qz * q
    gy1 = qw * q - qx * r + qz * p
    gz1 = qw * r + qx * q - qy * p
    izr = iz * r + hz
    dp1 = (u2 - (q * izr - r * iy * q) - md0 * (p - wa0) + tx) / ix
    dq1 = (u3 - (r * ix * p - p * izr) - md1 * (q - wa1) + ty) / iy
    dr1 = (u4 - (p * iy * q - q * ix * p) - md2 * (r - wa2) + tz) / iz

    # ---- stage 2 at x + h/2 k1
    vx2 = vx + hh * ax1
    vy2 = vy + hh * ay1
    vz2 = vz + hh * az1
    qw2 = qw + hq * gw1
    qx2 = qx + hq * gx1
    qy2 = qy + hq * gy1
    qz2 = qz + hq * gz1
    p2 = p + hh * dp1
    q2 = q + hh * dq1
    r2 = r + hh * dr1
    if lag:
        dw1_1 = (c1 - w1) * inv_tau
        dw2_1 = (c2 - w2) * inv_tau
        dw3_1 = (c3 - w3) * inv_tau
        dw4_1 = (c4 - w4) * inv_tau
        w1_2 = w1 + hh * dw1_1
        w2_2 = w2 + hh * dw2_1
        w3_2 = w3 + hh * dw3_1
        w4_2 = w4 + hh * dw4_1
        s1 = w1_2 * w1_2 if w1_2 > 0.0 else (w1_2 * -w1_2 if w1_2 < 0.0 else w1_2)
        s2 = w2_2 * w2_2 if w2_2 > 0.0 else (w2_2 * -w2_2 if w2_2 < 0.0 else w2_2)
        s3 = w3_2 * w3_2 if w3_2 > 0.0 else (w3_2 * -w3_2 if w3_2 < 0.0 else w3_2)
        s4 = w4_2 * w4_2 if w4_2 > 0.0 else (w4_2 * -w4_2 if w4_2 < 0.0 else w4_2)
        if eff_on:
            s1, s2, s3, s4 = s1 * e1, s2 * e2, s3 * e3, s4 * e4
        u1 = alpha * (s1 + s2 + s3 + s4)
        u1x2 = 2.0 * u1
        u2 = arm_alpha * (s4 - s2)
        u3 = arm_alpha * (s3 - s1)
        u4 = alpha_d * (s1 - s2 + s3 - s4)
        hz = ir * (w2_2 - w1_2 - w3_2 + w4_2)
    ax2 = (u1x2 * (qx2 * qz2 + qw2 * qy2) - ld0 * (vx2 - wx) + fx) / m
    ay2 = (u1x2 * (qy2 * qz2 - qw2 * qx2) - ld1 * (vy2 - wy) + fy) / m
    az2 = (u1 * (1.0 - 2.0 * (qx2 * qx2 + qy2 * qy2)) - ld2 * (vz2 - wz) + fz) / m - g
    gw2 = -qx2 * p2 - qy2 * q2 - qz2 * r2
    gx2 = qw2 * p2 + qy2 * r2 - qz2 * q2
    gy2 = qw2 * q2 - qx2 * r2 + qz2 * p2
    gz2 = qw2 * r2 + qx2 * q2 - qy2 * p2
    izr = iz * r2 + hz
    dp2 = (u2 - (q2 * izr - r2 * iy * q2) - md0 * (p2 - wa0) + tx) / ix
    dq2 = (u3 - (r2 * ix * p2 - p2 * izr) - md1 * (q2 - wa1) + ty) / iy
    dr2 = (u4 - (p2 * iy * q2 - q2 * ix * p2) - md2 * (r2 - wa2) + tz) / iz

    # ---- stage 3 at x + h/2 k2
    vx3 = vx + hh * ax2
    vy3 = vy + hh * ay2
    vz3 = vz + hh * az2
    qw3 = qw + hq * gw2
    qx3 = qx + hq * gx2
    qy3 = qy + hq * gy2
    qz3 = qz + hq * gz2
    p3 = p + hh * dp2
    q3 = q + hh * dq2
    r3 = r + hh * dr2
    if lag:
        dw1_2 = (c1 - w1_2) * inv_tau
        dw2_2 = (c2 - w2_2) * inv_tau
        dw3_2 = (c3 - w3_2) * inv_tau
        dw4_2 = (c4 - w4_2) * inv_tau
        w1_3 = w1 + hh * dw1_2
        w2_3 = w2 + hh * dw2_2
        w3_3 = w3 + hh * dw3_2
        w4_3 = w4 + hh * dw4_2
        s1 = w1_3 * w1_3 if w1_3 > 0.0 else (w1_3 * -w1_3 if w1_3 < 0.0 else w1_3)
        s2 = w2_3 * w2_3 if w2_3 > 0.0 else (w2_3 * -w2_3 if w2_3 < 0.0 else w2_3)
        s3 = w3_3 * w3_3 if w3_3 > 0.0 else (w3_3 * -w3_3 if w3_3 < 0.0 else w3_3)
        s4 = w4_3 * w4_3 if w4_3 > 0.0 else (w4_3 * -w4_3 if w4_3 < 0.0 else w4_3)
        if eff_on:
            s1, s2, s3, s4 = s1 * e1, s2 * e2, s3 * e3, s4 * e4
        u1 = alpha * (s1 + s2 + s3 + s4)
        u1x2 = 2.0 * u1
        u2 = arm_alpha * (s4 - s2)
        u3 = arm_alpha * (s3 - s1)
        u4 = alpha_d * (s1 - s2 + s3 - s4)
        hz = ir * (w2_3 - w1_3 - w3_3 + w4_3)
    ax3 = (u1x2 * (qx3 * qz3 + qw3 * qy3) - ld0 * (vx3 - wx) + fx) / m
    ay3 = (u1x2 * (qy3 * qz3 - qw3 * qx3) - ld1 * (vy3 - wy) + fy) / m
    az3 = (u1 * (1.0 - 2.0 * (qx3 * qx3 + qy3 * qy3)) - ld2 * (vz3 - wz) + fz) / m - g
    gw3 = -qx3 * p3 - qy3 * q3 - qz3 * r3
    gx3 = qw3 * p3 + qy3 * r3 - qz3 * q3
    gy3 = qw3 * q3 - qx3 * r3 + qz3 * p3
    gz3 = qw3 * r3 + qx3 * q3 - qy3 * p3
    izr = iz * r3 + hz
    dp3 = (u2 - (q3 * izr - r3 * iy * q3) - md0 * (p3 - wa0) + tx) / ix
    dq3 = (u3 - (r3 * ix * p3 - p3 * izr) - md1 * (q3 - wa1) + ty) / iy
    dr3 = (u4 - (p3 * iy * q3 - q3 * ix * p3) - md2 * (r3 - wa2) + tz) / iz

    # ---- stage 4 at x + h k3
    vx4 = vx + h * ax3
    vy4 = vy + h * ay3
    vz4 = vz + h * az3
    qw4 = qw + hq4 * gw3
    qx4 = qx + hq4 * gx3
    qy4 = qy + hq4 * gy3
    qz4 = qz + hq4 * gz3
    p4 = p + h * dp3
    q4 = q + h * dq3
    r4 = r + h * dr3
    if lag:
        dw1_3 = (c1 - w1_3) * inv_tau
        dw2_3 = (c2 - w2_3) * inv_tau
        dw3_3 = (c3 - w3_3) * inv_tau
        dw4_3 = (c4 - w4_3) * inv_tau
        w1_4 = w1 + h * dw1_3
        w2_4 = w2 + h * dw2_3
        w3_4 = w3 + h * dw3_3
        w4_4 = w4 + h * dw4_3
        s1 = w1_4 * w1_4 if w1_4 > 0.0 else (w1_4 * -w1_4 if w1_4 < 0.0 else w1_4)
        s2 = w2_4 * w2_4 if w2_4 > 0.0 else (w2_4 * -w2_4 if w2_4 < 0.0 else w2_4)
        s3 = w3_4 * w3_4 if w3_4 > 0.0 else (w3_4 * -w3_4 if w3_4 < 0.0 else w3_4)
        s4 = w4_4 * w4_4 if w4_4 > 0.0 else (w4_4 * -w4_4 if w4_4 < 0.0 else w4_4)
        if eff_on:
            s1, s2, s3, s4 = s1 * e1, s2 * e2, s3 * e3, s4 * e4
        u1 = alpha * (s1 + s2 + s3 + s4)
        u1x2 = 2.0 * u1
        u2 = arm_alpha * (s4 - s2)
        u3 = arm_alpha * (s3 - s1)
        u4 = alpha_d * (s1 - s2 + s3 - s4)
        hz = ir * (w2_4 - w1_4 - w3_4 + w4_4)
    ax4 = (u1x2 * (qx4 * qz4 + qw4 * qy4) - ld0 * (vx4 - wx) + fx) / m
    ay4 = (u1x2 * (qy4 * qz4 - qw4 * qx4) - ld1 * (vy4 - wy) + fy) / m
    az4 = (u1 * (1.0 - 2.0 * (qx4 * qx4 + qy4 * qy4)) - ld2 * (vz4 - wz) + fz) / m - g
    gw4 = -qx4 * p4 - qy4 * q4 - qz4 * r4
    gx4 = qw4 * p4 + qy4 * r4 - qz4 * q4
    gy4 = qw4 * q4 - qx4 * r4 + qz4 * p4
    gz4 = qw4 * r4 + qx4 * q4 - qy4 * p4
    izr = iz * r4 + hz
    dp4 = (u2 - (q4 * izr - r4 * iy * q4) - md0 * (p4 - wa0) + tx) / ix
    dq4 = (u3 - (r4 * ix * p4 - p4 * izr) - md1 * (q4 - wa1) + ty) / iy
    dr4 = (u4 - (p4 * iy * q4 - q4 * ix * p4) - md2 * (r4 - wa2) + tz) / iz

    # ---- x + h/6 (k1 + 2 (k2 + k3) + k4), quaternion renormalised (w >= 0)
    nw = qw + h12 * (gw1 + 2.0 * (gw2 + gw3) + gw4)
    nx = qx + h12 * (gx1 + 2.0 * (gx2 + gx3) + gx4)
    ny = qy + h12 * (gy1 + 2.0 * (gy2 + gy3) + gy4)
    nz = qz + h12 * (gz1 + 2.0 * (gz2 + gz3) + gz4)
    n = math.sqrt(nw * nw + nx * nx + ny * ny + nz * nz)
    if nw < 0.0:
        n = -n
    if lag:
        dw1_4 = (c1 - w1_4) * inv_tau
        dw2_4 = (c2 - w2_4) * inv_tau
        dw3_4 = (c3 - w3_4) * inv_tau
        dw4_4 = (c4 - w4_4) * inv_tau
        w1 = w1 + h6 * (dw1_1 + 2.0 * (dw1_2 + dw1_3) + dw1_4)
        w2 = w2 + h6 * (dw2_1 + 2.0 * (dw2_2 + dw2_3) + dw2_4)
        w3 = w3 + h6 * (dw3_1 + 2.0 * (dw3_2 + dw3_3) + dw3_4)
        w4 = w4 + h6 * (dw4_1 + 2.0 * (dw4_2 + dw4_3) + dw4_4)
    else:  # zero derivatives: w + h/6 * 0
        w1 = w1 + 0.0
        w2 = w2 + 0.0
        w3 = w3 + 0.0
        w4 = w4 + 0.0
    xn = (
        x[0] + h6 * (vx + 2.0 * (vx2 + vx3) + vx4),
        x[1] + h6 * (vy + 2.0 * (vy2 + vy3) + vy4),
        x[2] + h6 * (vz + 2.0 * (vz2 + vz3) + vz4),
        vx + h6 * (ax1 + 2.0 * (ax2 + ax3) + ax4),
        vy + h6 * (ay1 + 2.0 * (ay2 + ay3) + ay4),
        vz + h6 * (az1 + 2.0 * (az2 + az3) + az4),
        nw / n,
        nx / n,
        ny / n,
        nz / n,
        p + h6 * (dp1 + 2.0 * (dp2 + dp3) + dp4),
        q + h6 * (dq1 + 2.0 * (dq2 + dq3) + dq4),
        r + h6 * (dr1 + 2.0 * (dr2 + dr3) + dr4),
        w1,
        w2,
        w3,
        w4,
    )
    return xn, thrust, (tx0, ty0, tz0)


@kernel
def contact(
    pc: PlantCoefficients,
    x: tuple[float, ...],
    before: Sequence[float],
    thrust: float,
    exo: Exogenous,
    on_ground: bool,
) -> tuple[tuple[float, ...], bool]:
    """Ground contact after a step (the module docstring): the state ``x`` put on or kept at the
    ground, and whether the vehicle now rests. ``before`` is the state at the start of the step,
    ``thrust`` the rotors' thrust then (N), ``on_ground`` whether it rested before the step."""
    if not pc.ground or x[2] > 0.0:
        return x, False
    px, py, _, vx, vy, vz, qw, qx, qy, qz, p, q, r, w1, w2, w3, w4 = x
    if vz < 0.0:
        vz = 0.0
    bz = 1.0 - 2.0 * (qx * qx + qy * qy)
    lift = thrust * bz + exo.force[2]
    if lift <= exo.mass * pc.g:
        if on_ground:  # it was resting: static friction holds it where and as it was
            px, py = before[0], before[1]
            qw, qx, qy, qz = before[6], before[7], before[8], before[9]
        yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
        qw, qx, qy, qz = quat_from_euler(0.0, 0.0, yaw)
        return (px, py, 0.0, 0.0, 0.0, 0.0, qw, qx, qy, qz, 0.0, 0.0, 0.0, w1, w2, w3, w4), True
    return (px, py, 0.0, vx, vy, vz, qw, qx, qy, qz, p, q, r, w1, w2, w3, w4), False


@kernel
def acceleration(
    pc: PlantCoefficients,
    x: Sequence[float],
    cmd: tuple[float, float, float, float],
    exo: Exogenous,
    eff_on: bool,
    eff: tuple[float, float, float, float],
    on_ground: bool,
) -> Vec3:
    """World-frame kinematic acceleration dv/dt at state ``x`` under ``cmd``, m/s^2 (0 at rest):
    the linear part of :meth:`Plant.derivative` (the same operations)."""
    if on_ground:
        return (0.0, 0.0, 0.0)
    if pc.lag:
        w1, w2, w3, w4 = x[13], x[14], x[15], x[16]
    else:
        w1, w2, w3, w4 = cmd
        if pc.limits:
            lo, hi = pc.wmin, pc.wmax
            w1 = lo if w1 < lo else (hi if w1 > hi else w1)
            w2 = lo if w2 < lo else (hi if w2 > hi else w2)
            w3 = lo if w3 < lo else (hi if w3 > hi else w3)
            w4 = lo if w4 < lo else (hi if w4 > hi else w4)
    # w |w| as in rk4_step (no abs call; signed zeros kept)
    s1 = w1 * w1 if w1 > 0.0 else (w1 * -w1 if w1 < 0.0 else w1)
    s2 = w2 * w2 if w2 > 0.0 else (w2 * -w2 if w2 < 0.0 else w2)
    s3 = w3 * w3 if w3 > 0.0 else (w3 * -w3 if w3 < 0.0 else w3)
    s4 = w4 * w4 if w4 > 0.0 else (w4 * -w4 if w4 < 0.0 else w4)
    if eff_on:
        e1, e2, e3, e4 = eff
        s1, s2, s3, s4 = s1 * e1, s2 * e2, s3 * e3, s4 * e4
    u1 = pc.alpha * (s1 + s2 + s3 + s4)
    vx, vy, vz, qw, qx, qy, qz = x[3], x[4], x[5], x[6], x[7], x[8], x[9]
    wx, wy, wz = exo.wind
    fx, fy, fz = exo.force
    m = exo.mass
    ld0, ld1, ld2 = pc.linear_drag
    bx = 2.0 * (qx * qz + qw * qy)
    by = 2.0 * (qy * qz - qw * qx)
    bz = 1.0 - 2.0 * (qx * qx + qy * qy)
    return (
        (u1 * bx - ld0 * (vx - wx) + fx) / m,
        (u1 * by - ld1 * (vy - wy) + fy) / m,
        (u1 * bz - ld2 * (vz - wz) + fz) / m - pc.g,
    )


class Plant:
    """Integrates the state of :mod:`quad_dynamics.plant` with fixed-step RK4.

    ``step(cmd, exo)`` advances by ``dt`` with the rotor speed command ``cmd`` (rad/s) held.
    After each step ``thrust`` and ``torque`` hold the wrench the rotors produced at the
    start of the step.
    """

    def __init__(self, params: PlantParams, dt: float) -> None:
        if not dt > 0.0:
            raise ParameterError("dt", f"must be > 0, got {dt}")
        self.params = params
        self.dt = dt
        self.coefficients = plant_coefficients(params, dt)
        """The frozen numbers :func:`rk4_step` integrates with."""
        self._ground = params.ground
        init = params.initial
        q = quat_from_euler(0.0, 0.0, init.yaw)
        self.x: list[float] = [*init.position, 0.0, 0.0, 0.0, *q, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
        self.on_ground = params.ground and init.position[2] <= 0.0
        self.thrust = 0.0
        self.torque: Vec3 = (0.0, 0.0, 0.0)
        self.efficiency: tuple[float, float, float, float] | None = None
        """Rotor efficiency factors acting now (None: all intact); set by the owner at
        ``rotor_efficiency.time`` (quad_dynamics.core.DynamicsCore)."""

    def clip(self, w: float) -> float:
        """A commanded speed as the motor can take it (rad/s)."""
        c = self.coefficients
        if not c.limits:
            return w
        return c.wmin if w < c.wmin else (c.wmax if w > c.wmax else w)

    def derivative(
        self, x: list[float], wc: tuple[float, float, float, float], exo: Exogenous
    ) -> list[float]:
        """dx/dt at state x with clipped rotor command wc held (python-control style f(x, u))."""
        c = self.coefficients
        _, _, _, vx, vy, vz, qw, qx, qy, qz, p, q, r, w1, w2, w3, w4 = x
        if c.lag:
            inv_tau = c.inv_tau
            dw1 = (wc[0] - w1) * inv_tau
            dw2 = (wc[1] - w2) * inv_tau
            dw3 = (wc[2] - w3) * inv_tau
            dw4 = (wc[3] - w4) * inv_tau
        else:
            w1, w2, w3, w4 = wc
            dw1 = dw2 = dw3 = dw4 = 0.0
        s1, s2, s3, s4 = w1 * abs(w1), w2 * abs(w2), w3 * abs(w3), w4 * abs(w4)
        if self.efficiency is not None:
            e1, e2, e3, e4 = self.efficiency
            s1, s2, s3, s4 = s1 * e1, s2 * e2, s3 * e3, s4 * e4
        alpha = c.alpha
        u1 = alpha * (s1 + s2 + s3 + s4)
        u2 = c.arm_alpha * (s4 - s2)
        u3 = c.arm_alpha * (s3 - s1)
        u4 = c.alpha_d * (s1 - s2 + s3 - s4)
        m = exo.mass
        wx, wy, wz = exo.wind
        fx, fy, fz = exo.force
        ld = c.linear_drag
        # Third column of R(q): the body z axis in the world frame.
        bx = 2.0 * (qx * qz + qw * qy)
        by = 2.0 * (qy * qz - qw * qx)
        bz = 1.0 - 2.0 * (qx * qx + qy * qy)
        ax = (u1 * bx - ld[0] * (vx - wx) + fx) / m
        ay = (u1 * by - ld[1] * (vy - wy) + fy) / m
        az = (u1 * bz - ld[2] * (vz - wz) + fz) / m - c.g
        ix, iy, iz = exo.inertia
        md = c.angular_drag
        wa = c.air_angular_velocity
        hz = c.ir * (-w1 + w2 - w3 + w4)
        tx, ty, tz = exo.torque
        # I dOmega = U - Omega x (I Omega + h) - M (Omega - Omega_air) + F_b, h = (0, 0, hz).
        dp = (u2 - (q * (iz * r + hz) - r * iy * q) - md[0] * (p - wa[0]) + tx) / ix
        dq = (u3 - (r * ix * p - p * (iz * r + hz)) - md[1] * (q - wa[1]) + ty) / iy
        dr = (u4 - (p * iy * q - q * ix * p) - md[2] * (r - wa[2]) + tz) / iz
        return [
            vx,
            vy,
            vz,
            ax,
            ay,
            az,
            0.5 * (-qx * p - qy * q - qz * r),
            0.5 * (qw * p + qy * r - qz * q),
            0.5 * (qw * q - qx * r + qz * p),
            0.5 * (qw * r + qx * q - qy * p),
            dp,
            dq,
            dr,
            dw1,
            dw2,
            dw3,
            dw4,
        ]

    def step(self, cmd: tuple[float, float, float, float], exo: Exogenous) -> None:
        """Advance one step of ``dt`` s with rotor command ``cmd`` (rad/s) and inputs ``exo``
        (:func:`rk4_step`, then :func:`contact`)."""
        eff = self.efficiency
        x = self.x
        xn, self.thrust, self.torque = rk4_step(
            self.coefficients, x, cmd, exo, eff is not None, _INTACT if eff is None else eff
        )
        if self._ground:
            if xn[2] > 0.0:  # above the ground: contact() would return it as it is
                self.on_ground = False
            else:
                xn, self.on_ground = contact(self.coefficients, xn, x, self.thrust, exo, self.on_ground)
        self.x = list(xn)

    def acceleration(self, cmd: tuple[float, float, float, float], exo: Exogenous) -> Vec3:
        """World-frame kinematic acceleration dv/dt at the current state, m/s^2 (0 at rest)
        (:func:`acceleration`)."""
        eff = self.efficiency
        return acceleration(
            self.coefficients,
            self.x,
            cmd,
            exo,
            eff is not None,
            _INTACT if eff is None else eff,
            self.on_ground,
        )
