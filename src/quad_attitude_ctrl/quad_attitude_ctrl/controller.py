"""Inner loop: the attitude law (14), the setpoint command filter and the inverse mixer.

Per axis of Theta = (phi, theta, psi), with e3 = Theta_d - Theta (yaw wrapped to [-pi, pi)),
e4 = dTheta_d - dTheta and dTheta = B(Theta)^-1 Omega from the measured body rates:

    v = ddTheta_d + kp2 e3 + kd2 e4 + theta_hat_A sign(S_A)
    U = I_nom B(Theta) v               (U2, U3, U4) in N m: the paper's M^-1 = I B     (14)

then the inverse mixer of the nominal vehicle turns (U1, U2, U3, U4) into rotor speeds, with
``mixer_priority`` saying who gives way at the low end of the collective
(:class:`quad_common.mixer.Mixer`). With ``adaptive.hold_when_saturated`` the mixer's roll/pitch
saturation holds the roll and pitch adaptation, its yaw saturation the yaw adaptation, each in
the direction of the axis's commanded torque.

The paper needs dTheta_d and ddTheta_d but does not say where they come from. Here a
second-order command filter per axis (natural frequency ``filter_frequency``, damping
``filter_damping``), discretised exactly (zero-order hold on its input) at the loop rate,
turns the held setpoint into (Theta_d, dTheta_d, ddTheta_d); the law uses the filter's
outputs for all three, so they are consistent. The filter starts at the first setpoint at
rest. ``filter_frequency = 0`` disables it: the raw setpoint with zero derivatives.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import NamedTuple

from quad_common.adaptive import AdaptiveBound, AdaptiveParams, sign
from quad_common.failsafe import FailsafeParams
from quad_common.frames import Vec3
from quad_common.mixer import Mixer, MixResult, Priority
from quad_common.params import ParameterError, Params, check_len, check_nonneg, check_range
from quad_common.vehicle import VehicleParams
from quad_common.wire import Adaptation, AttitudeSetpoint, Odom, RotorSpeeds, ThrustSetpoint, WrenchCmd

__all__ = ["AttitudeController", "AttitudeCtrlParams", "AttitudeOutput", "CommandFilter"]


@dataclass(frozen=True)
class AttitudeCtrlParams(Params):
    """Gains, filter and mixer settings of the inner loop (defaults: the paper's gains)."""

    rate: float = 1000.0
    """Loop rate, Hz (an integer decimation of the simulation step)."""
    kp: Vec3 = (50.0, 50.0, 50.0)
    """k_p2, 1/s^2."""
    kd: Vec3 = (50.0, 50.0, 50.0)
    """k_d2, 1/s."""
    adaptive: AdaptiveParams = field(default_factory=AdaptiveParams)
    filter_frequency: float = 40.0
    """Natural frequency of the setpoint command filter, rad/s (0 = no filter)."""
    filter_damping: float = 1.0
    """Damping ratio of the command filter."""
    mixer_limits: bool = False
    """Saturate rotor speeds to the nominal vehicle's limits, with priorities."""
    mixer_priority: Priority = "thrust"
    """With ``mixer_limits``, who gives way when the collective is too low for the roll/pitch
    torque: ``thrust`` (the torque is scaled down, the collective never raised) or ``roll_pitch``
    (the collective is raised to make room, "airmode"; what the mixer did before this key)."""
    idle_at_zero_thrust: bool = False
    """A thrust setpoint of 0 (a landed vehicle, ``controller.position.ground_idle``) commands no
    torque and holds the adaptive estimate: every rotor at its minimum speed (0 without
    ``mixer_limits``). Off: the law keeps commanding torques."""
    failsafe: FailsafeParams = field(default_factory=FailsafeParams)
    """What the loop does when its measured state or setpoints stop being valid."""

    def validate(self) -> None:
        check_len(self, "kp", 3)
        check_len(self, "kd", 3)
        check_range(self, "kp", 0.0, lo_open=True)
        check_range(self, "kd", 0.0, lo_open=True)
        check_range(self, "rate", 0.0, 1e5, lo_open=True)
        check_nonneg(self, "filter_frequency")
        check_range(self, "filter_damping", 0.0, lo_open=True)


def zoh_second_order(
    wn: float, zeta: float, dt: float
) -> tuple[tuple[tuple[float, float], tuple[float, float]], tuple[float, float]]:
    """The exact zero-order-hold discretisation of x'' = wn^2 (r - x) - 2 zeta wn x' at step
    ``dt`` (s; wn > 0 rad/s, zeta > 0): (Phi, Gamma) with (x, x')_{k+1} = Phi (x, x')_k + Gamma r_k.

    A = [[0, 1], [-wn^2, -2 zeta wn]] has trace 2s, s = -zeta wn, and determinant wn^2, so
    (A - s I)^2 = q^2 I with q^2 = s^2 - wn^2 = wn^2 (zeta^2 - 1), and
    ``e^{A t} = e^{s t} (C I + S (A - s I))`` with C = cosh(q t), S = sinh(q t) / q (overdamped;
    cos and sin of |q| t underdamped; C = 1, S = t critically damped), no cancellation in any
    entry. Gamma = A^-1 (Phi - I) B with B = (0, wn^2): (1 - Phi00, wn^2 Phi01), so that a held
    input is a fixed point to the last bit (Phi00 + Gamma0 = 1 exactly in floating point).
    ``test_attitude_controller`` checks it against scipy's expm of the augmented matrix (what
    this replaced: the attitude node then needs no scipy at start-up, issue 15)."""
    s = -zeta * wn
    w2 = wn * wn
    d = zeta * zeta - 1.0
    if d > 0.0:
        q = wn * math.sqrt(d)
        c, sn = math.cosh(q * dt), math.sinh(q * dt) / q
    elif d < 0.0:
        w = wn * math.sqrt(-d)
        c, sn = math.cos(w * dt), math.sin(w * dt) / w
    else:
        c, sn = 1.0, dt
    e = math.exp(s * dt)
    p00, p01 = e * (c - s * sn), e * sn
    p10, p11 = -w2 * p01, e * (c + s * sn)
    return ((p00, p01), (p10, p11)), (1.0 - p00, w2 * p01)


class CommandFilter:
    """x'' = wn^2 (r - x) - 2 zeta wn x', exact ZOH discretisation at step ``dt`` (3 axes)."""

    __slots__ = ("_c", "_gam", "_phi", "_wn2", "started", "x", "xd")

    def __init__(self, wn: float, zeta: float, dt: float) -> None:
        self._phi, self._gam = zoh_second_order(wn, zeta, dt)
        self._wn2 = wn * wn
        self._c = 2.0 * zeta * wn
        self.x = [0.0, 0.0, 0.0]
        self.xd = [0.0, 0.0, 0.0]
        self.started = False

    def step(self, r: Vec3) -> tuple[Vec3, Vec3, Vec3]:
        """Advance one step with input r (yaw unwrapped onto the filter state); (x, x', x'')."""
        if not self.started:
            self.x = [r[0], r[1], r[2]]
            self.started = True
        (p00, p01), (p10, p11) = self._phi
        g0, g1 = self._gam
        xs, xds = self.x, self.xd
        acc = []
        for i in range(3):
            ri = r[i]
            if i == 2:  # yaw: follow the shortest way round
                ri = xs[2] + math.remainder(ri - xs[2], 2.0 * math.pi)
            x0, v0 = xs[i], xds[i]
            xs[i] = p00 * x0 + p01 * v0 + g0 * ri
            xds[i] = p10 * x0 + p11 * v0 + g1 * ri
            acc.append(self._wn2 * (ri - xs[i]) - self._c * xds[i])
        return (xs[0], xs[1], xs[2]), (xds[0], xds[1], xds[2]), (acc[0], acc[1], acc[2])


class AttitudeOutput(NamedTuple):
    """What one inner-loop update publishes, plus its diagnostics."""

    motor: RotorSpeeds
    wrench: WrenchCmd
    adaptation: Adaptation
    mix: MixResult
    attitude_error: Vec3
    """e3, rad."""
    mode: str = "nominal"
    """Failsafe mode (quad_common.failsafe.Mode value)."""


def _clamps(mix: MixResult, u2: float, u3: float, u4: float) -> Vec3:
    """Which way each axis's torque is clamped by the mixer (+1 above, -1 below, 0 free): roll and
    pitch when it scaled them, yaw when it cut it, each in the direction of its commanded torque."""
    rp = mix.roll_pitch_saturated
    return (sign(u2) if rp else 0.0, sign(u3) if rp else 0.0, sign(u4) if mix.yaw_saturated else 0.0)


class AttitudeController:
    """The inner loop of one vehicle. ``update`` is called at ``params.rate``."""

    def __init__(self, params: AttitudeCtrlParams, nominal: VehicleParams) -> None:
        self.params = params
        self.nominal = nominal
        self.dt = 1.0 / params.rate
        self.bound = AdaptiveBound(params.adaptive, params.kp, params.kd)
        self.mixer = Mixer(nominal, params.mixer_limits, params.mixer_priority)
        self.filter = (
            CommandFilter(params.filter_frequency, params.filter_damping, self.dt)
            if params.filter_frequency > 0.0
            else None
        )

    def set_gains(self, kp: Vec3, kd: Vec3) -> None:
        """Change gains in flight (the adaptive estimate and integral term are kept)."""
        self.params = dataclasses.replace(self.params, kp=kp, kd=kd)
        self.bound.set_gains(kp, kd)

    def reconfigure(self, params: AttitudeCtrlParams, nominal: VehicleParams | None = None) -> None:
        """Take a new parameter set in flight (gains, limits, adaptation, filter, nominal model).

        The adaptive estimate and integral term are kept, projected onto the new intervals (they restart from
        ``adaptive.initial`` when adaptation is switched on); the command filter keeps its state
        unless its frequency or damping changed (then it restarts from the current setpoint).
        The rate is fixed: a different one raises ParameterError.
        """
        if params.rate != self.params.rate:
            raise ParameterError("rate", f"is fixed while running ({self.params.rate} Hz)")
        old = self.params
        estimate, was_on, filt = self.bound.estimate, self.bound.on, self.filter
        integral = self.bound.integral
        AttitudeController.__init__(self, params, self.nominal if nominal is None else nominal)
        self.bound.keep(estimate, was_on, integral)
        if (old.filter_frequency, old.filter_damping) == (params.filter_frequency, params.filter_damping):
            self.filter = filt

    def update(
        self, stamp_ns: int, odom: Odom, attitude: AttitudeSetpoint, thrust: ThrustSetpoint
    ) -> AttitudeOutput:
        """One inner-loop step at ``stamp_ns`` from the latest measured state and setpoints."""
        prm = self.params
        qw, qx, qy, qz = odom.orientation
        phi = math.atan2(2.0 * (qw * qx + qy * qz), 1.0 - 2.0 * (qx * qx + qy * qy))
        sth = 2.0 * (qw * qy - qz * qx)
        theta = math.asin(1.0 if sth > 1.0 else (-1.0 if sth < -1.0 else sth))
        psi = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
        p, q, r = odom.angular_velocity
        cf, sf = math.cos(phi), math.sin(phi)
        ct, st = math.cos(theta), math.sin(theta)
        # dTheta = B^-1 Omega.
        dpsi = (sf * q + cf * r) / ct
        dth = cf * q - sf * r
        dphi = p + st * dpsi
        if self.filter is not None:
            xd, dxd, ddxd = self.filter.step(attitude.angles)
        else:
            xd, dxd, ddxd = attitude.angles, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
        e3 = (xd[0] - phi, xd[1] - theta, math.remainder(xd[2] - psi, 2.0 * math.pi))
        e4 = (dxd[0] - dphi, dxd[1] - dth, dxd[2] - dpsi)
        bound = self.bound
        u1 = thrust.thrust
        if u1 <= 0.0 and prm.idle_at_zero_thrust:  # landed: rotors idle, estimate held
            mix = self.mixer.mix(0.0, 0.0, 0.0, 0.0)
            return AttitudeOutput(
                RotorSpeeds(stamp_ns, mix.speeds),
                WrenchCmd(stamp_ns, 0.0, (0.0, 0.0, 0.0)),
                Adaptation(stamp_ns, bound.estimate),
                mix,
                e3,
            )
        s = bound.sliding(e3, e4)
        rob = bound.robust(s)
        kp, kd = prm.kp, prm.kd
        v0 = ddxd[0] + kp[0] * e3[0] + kd[0] * e4[0] + rob[0]
        v1 = ddxd[1] + kp[1] * e3[1] + kd[1] * e4[1] + rob[1]
        v2 = ddxd[2] + kp[2] * e3[2] + kd[2] * e4[2] + rob[2]
        ix, iy, iz = self.nominal.inertia
        u2 = ix * (v0 - st * v2)
        u3 = iy * (cf * v1 + ct * sf * v2)
        u4 = iz * (-sf * v1 + cf * ct * v2)
        mix = self.mixer.mix(u1, u2, u3, u4)
        if not bound.held_on_ground(odom.position[2]):
            bound.update(s, self.dt, _clamps(mix, u2, u3, u4) if bound.holds else None)
        return AttitudeOutput(
            RotorSpeeds(stamp_ns, mix.speeds),
            WrenchCmd(stamp_ns, u1, (u2, u3, u4)),
            Adaptation(stamp_ns, bound.estimate),
            mix,
            e3,
        )
