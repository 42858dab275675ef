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
from dataclasses import dataclass, field
from typing import NamedTuple

from quad_common.frames import Vec3, quat_from_euler
from quad_common.params import ParameterError, Params, check_len, check_nonneg, check_positive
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
        v = params.vehicle
        self._alpha = v.lift_coefficient
        self._alpha_d = v.drag_torque_coefficient
        self._arm = v.arm_length
        self._g = v.gravity
        self._ld = params.linear_drag
        self._md = params.angular_drag
        self._ir = params.rotor_inertia
        self._wair = params.air_angular_velocity
        m = params.motor
        self._lag = m.lag_enabled
        self._inv_tau = 1.0 / m.time_constant
        self._limits = m.limits_enabled
        self._wmin = v.min_rotor_speed
        self._wmax = v.max_rotor_speed
        self._ground = params.ground
        init = params.initial
        q = quat_from_euler(0.0, 0.0, init.yaw)
        self.x: list[float] = [*init.position, 0.0, 0.0, 0.0, *q, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
        self.on_ground = params.ground and init.position[2] <= 0.0
        self.thrust = 0.0
        self.torque: Vec3 = (0.0, 0.0, 0.0)

    def clip(self, w: float) -> float:
        """A commanded speed as the motor can take it (rad/s)."""
        if not self._limits:
            return w
        return self._wmin if w < self._wmin else (self._wmax if w > self._wmax else w)

    def derivative(
        self, x: list[float], wc: tuple[float, float, float, float], exo: Exogenous
    ) -> list[float]:
        """dx/dt at state x with clipped rotor command wc held (python-control style f(x, u))."""
        _, _, _, vx, vy, vz, qw, qx, qy, qz, p, q, r, w1, w2, w3, w4 = x
        if self._lag:
            inv_tau = self._inv_tau
            dw1 = (wc[0] - w1) * inv_tau
            dw2 = (wc[1] - w2) * inv_tau
            dw3 = (wc[2] - w3) * inv_tau
            dw4 = (wc[3] - w4) * inv_tau
        else:
            w1, w2, w3, w4 = wc
            dw1 = dw2 = dw3 = dw4 = 0.0
        s1, s2, s3, s4 = w1 * abs(w1), w2 * abs(w2), w3 * abs(w3), w4 * abs(w4)
        alpha = self._alpha
        u1 = alpha * (s1 + s2 + s3 + s4)
        u2 = self._arm * alpha * (s4 - s2)
        u3 = self._arm * alpha * (s3 - s1)
        u4 = self._alpha_d * (s1 - s2 + s3 - s4)
        m = exo.mass
        wx, wy, wz = exo.wind
        fx, fy, fz = exo.force
        ld = self._ld
        # Third column of R(q): the body z axis in the world frame.
        bx = 2.0 * (qx * qz + qw * qy)
        by = 2.0 * (qy * qz - qw * qx)
        bz = 1.0 - 2.0 * (qx * qx + qy * qy)
        ax = (u1 * bx - ld[0] * (vx - wx) + fx) / m
        ay = (u1 * by - ld[1] * (vy - wy) + fy) / m
        az = (u1 * bz - ld[2] * (vz - wz) + fz) / m - self._g
        ix, iy, iz = exo.inertia
        md = self._md
        wa = self._wair
        hz = self._ir * (-w1 + w2 - w3 + w4)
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
        """Advance one step of ``dt`` s with rotor command ``cmd`` (rad/s) and inputs ``exo``."""
        clip = self.clip
        wc = (clip(cmd[0]), clip(cmd[1]), clip(cmd[2]), clip(cmd[3]))
        x = self.x
        if not self._lag:
            x[13], x[14], x[15], x[16] = wc
        h = self.dt
        f = self.derivative
        k1 = f(x, wc, exo)
        k2 = f([a + 0.5 * h * b for a, b in zip(x, k1, strict=False)], wc, exo)
        k3 = f([a + 0.5 * h * b for a, b in zip(x, k2, strict=False)], wc, exo)
        k4 = f([a + h * b for a, b in zip(x, k3, strict=False)], wc, exo)
        h6 = h / 6.0
        xn = [a + h6 * (b + 2.0 * (c + d) + e) for a, b, c, d, e in zip(x, k1, k2, k3, k4, strict=False)]
        qw, qx, qy, qz = xn[6], xn[7], xn[8], xn[9]
        n = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        if qw < 0.0:
            n = -n
        xn[6], xn[7], xn[8], xn[9] = qw / n, qx / n, qy / n, qz / n
        w1, w2, w3, w4 = (x[13], x[14], x[15], x[16])
        s1, s2, s3, s4 = w1 * abs(w1), w2 * abs(w2), w3 * abs(w3), w4 * abs(w4)
        a = self._alpha
        self.thrust = a * (s1 + s2 + s3 + s4)
        self.torque = (
            self._arm * a * (s4 - s2),
            self._arm * a * (s3 - s1),
            self._alpha_d * (s1 - s2 + s3 - s4),
        )
        if self._ground:
            self._contact(xn, x, exo)
        self.x = xn

    def _contact(self, x: list[float], before: list[float], exo: Exogenous) -> None:
        if x[2] > 0.0:
            self.on_ground = False
            return
        x[2] = 0.0
        if x[5] < 0.0:
            x[5] = 0.0
        qw, qx, qy, qz = x[6], x[7], x[8], x[9]
        bz = 1.0 - 2.0 * (qx * qx + qy * qy)
        lift = self.thrust * bz + exo.force[2]
        if lift <= exo.mass * self._g:
            if self.on_ground:  # it was resting: static friction holds it where and as it was
                x[0], x[1] = before[0], before[1]
                qw, qx, qy, qz = before[6], before[7], before[8], before[9]
            yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
            x[3] = x[4] = x[5] = 0.0
            x[10] = x[11] = x[12] = 0.0
            x[6], x[7], x[8], x[9] = quat_from_euler(0.0, 0.0, yaw)
            self.on_ground = True
        else:
            self.on_ground = False

    def acceleration(self, cmd: tuple[float, float, float, float], exo: Exogenous) -> Vec3:
        """World-frame kinematic acceleration dv/dt at the current state, m/s^2 (0 at rest)."""
        if self.on_ground:
            return (0.0, 0.0, 0.0)
        clip = self.clip
        d = self.derivative(self.x, (clip(cmd[0]), clip(cmd[1]), clip(cmd[2]), clip(cmd[3])), exo)
        return (d[3], d[4], d[5])
