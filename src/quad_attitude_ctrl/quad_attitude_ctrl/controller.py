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

from quad_common.adaptive import (
    AdaptiveBound,
    AdaptiveCoefficients,
    AdaptiveParams,
    adapt,
    held_on_ground,
    robust,
    sign,
    sliding,
)
from quad_common.failsafe import FailsafeParams
from quad_common.frames import Quat, Vec3
from quad_common.kernels import kernel
from quad_common.mixer import Mixer, MixerCoefficients, MixResult, Priority, mix
from quad_common.params import ParameterError, Params, check_len, check_nonneg, check_range
from quad_common.vehicle import VehicleParams
from quad_common.wire import Adaptation, AttitudeSetpoint, Odom, RotorSpeeds, ThrustSetpoint, WrenchCmd

__all__ = [
    "AttitudeCoefficients",
    "AttitudeController",
    "AttitudeCtrlParams",
    "AttitudeOutput",
    "CommandFilter",
    "FilterCoefficients",
    "attitude_coefficients",
    "attitude_law",
    "command_filter",
    "filter_coefficients",
]

_ZERO3 = (0.0, 0.0, 0.0)
_new_tuple = tuple.__new__
"""Builds a NamedTuple from a tuple of its fields without the Python-level ``__new__``."""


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


class FilterCoefficients(NamedTuple):
    """The command filter's discretisation (public, frozen; :func:`filter_coefficients`)."""

    phi: tuple[float, float, float, float]
    """Phi row-major (p00, p01, p10, p11)."""
    gam: tuple[float, float]
    """Gamma."""
    wn2: float
    """wn^2, rad^2/s^2."""
    c: float
    """2 zeta wn, rad/s."""


def filter_coefficients(wn: float, zeta: float, dt: float) -> FilterCoefficients:
    """The coefficients of the filter with natural frequency ``wn`` and damping ``zeta`` at step ``dt``."""
    (p00, p01), (p10, p11) = zoh_second_order(wn, zeta, dt)[0]
    return FilterCoefficients(
        (p00, p01, p10, p11), zoh_second_order(wn, zeta, dt)[1], wn * wn, 2.0 * zeta * wn
    )


@kernel
def command_filter(
    fc: FilterCoefficients, x: Vec3, xd: Vec3, started: bool, r: Vec3
) -> tuple[Vec3, Vec3, Vec3]:
    """One step of the filter from state (x, x') with input r (yaw unwrapped onto the filter
    state; a filter not ``started`` starts at r, at rest): the new (x, x', x'')."""
    if not started:
        x = r
    p00, p01, p10, p11 = fc.phi
    g0, g1 = fc.gam
    wn2, c = fc.wn2, fc.c
    r0, r1 = r[0], r[1]
    r2 = x[2] + math.remainder(r[2] - x[2], 2.0 * math.pi)  # yaw: follow the shortest way round
    x0 = p00 * x[0] + p01 * xd[0] + g0 * r0
    v0 = p10 * x[0] + p11 * xd[0] + g1 * r0
    x1 = p00 * x[1] + p01 * xd[1] + g0 * r1
    v1 = p10 * x[1] + p11 * xd[1] + g1 * r1
    x2 = p00 * x[2] + p01 * xd[2] + g0 * r2
    v2 = p10 * x[2] + p11 * xd[2] + g1 * r2
    return (
        (x0, x1, x2),
        (v0, v1, v2),
        (wn2 * (r0 - x0) - c * v0, wn2 * (r1 - x1) - c * v1, wn2 * (r2 - x2) - c * v2),
    )


class CommandFilter:
    """x'' = wn^2 (r - x) - 2 zeta wn x', exact ZOH discretisation at step ``dt``, 3 axes
    (:func:`command_filter`)."""

    __slots__ = ("coefficients", "started", "x", "xd")

    def __init__(self, wn: float, zeta: float, dt: float) -> None:
        self.coefficients = filter_coefficients(wn, zeta, dt)
        self.x: Vec3 = (0.0, 0.0, 0.0)
        self.xd: Vec3 = (0.0, 0.0, 0.0)
        self.started = False

    def step(self, r: Vec3) -> tuple[Vec3, Vec3, Vec3]:
        """Advance one step with input r (yaw unwrapped onto the filter state); (x, x', x'')."""
        x, xd, acc = command_filter(self.coefficients, self.x, self.xd, self.started, r)
        self.x, self.xd, self.started = x, xd, True
        return x, xd, acc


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


@kernel
def _clamps(rp: bool, yaw: bool, u2: float, u3: float, u4: float) -> Vec3:
    """Which way each axis's torque is clamped by the mixer (+1 above, -1 below, 0 free): roll and
    pitch when it scaled them (``rp``), yaw when it cut it (``yaw``), each in the direction of its
    commanded torque."""
    return (sign(u2) if rp else 0.0, sign(u3) if rp else 0.0, sign(u4) if yaw else 0.0)


class AttitudeCoefficients(NamedTuple):
    """What :func:`attitude_law` needs of one inner loop besides its adaptive term, mixer and
    filter (public, frozen; :func:`attitude_coefficients`)."""

    dt: float
    """Loop period, s."""
    kp: Vec3
    kd: Vec3
    inertia: Vec3
    """Nominal inertia, kg m^2."""
    filter_on: bool
    """The command filter acts (``filter_frequency`` > 0)."""
    idle_at_zero_thrust: bool


def attitude_coefficients(params: AttitudeCtrlParams, nominal: VehicleParams) -> AttitudeCoefficients:
    """The coefficients of the inner loop with ``params`` around the ``nominal`` vehicle."""
    return AttitudeCoefficients(
        1.0 / params.rate, params.kp, params.kd, nominal.inertia, params.filter_frequency > 0.0,
        params.idle_at_zero_thrust,
    )  # fmt: skip


NO_FILTER = FilterCoefficients((1.0, 0.0, 0.0, 1.0), (0.0, 0.0), 0.0, 0.0)
"""Stands in for the filter's coefficients when it is off (never read then)."""


@kernel
def attitude_law(
    c: AttitudeCoefficients,
    ac: AdaptiveCoefficients,
    mc: MixerCoefficients,
    fc: FilterCoefficients,
    estimate: Vec3,
    integral: Vec3,
    fx: Vec3,
    fxd: Vec3,
    started: bool,
    q: Quat,
    rates: Vec3,
    altitude: float,
    angles: Vec3,
    u1: float,
) -> tuple[tuple[tuple[float, float, float, float], bool, bool, bool], Vec3, Vec3, Vec3, Vec3, Vec3, Vec3]:
    """One update of the inner loop (the module docstring) from the measured attitude ``q``, body
    rates and ``altitude`` (m) and the setpoint ``angles`` (rad) and thrust ``u1`` (N), with the
    filter at (``fx``, ``fxd``, ``started``): (the mixer's result (:func:`quad_common.mixer.mix`),
    the torques (U2, U3, U4) N m, e3 rad, the new estimate, the new integral term, the filter's new
    x and x'). With ``idle_at_zero_thrust`` and no thrust: the rotors idle, no torque, the
    estimates held."""
    qw, qx, qy, qz = q
    phi = math.atan2(2.0 * (qw * qx + qy * qz), 1.0 - 2.0 * (qx * qx + qy * qy))
    sth = 2.0 * (qw * qy - qz * qx)
    theta = math.asin(1.0 if sth > 1.0 else (-1.0 if sth < -1.0 else sth))
    psi = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    p, qr, r = rates
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    # dTheta = B^-1 Omega.
    dpsi = (sf * qr + cf * r) / ct
    dth = cf * qr - sf * r
    dphi = p + st * dpsi
    if c.filter_on:
        xd, dxd, ddxd = command_filter(fc, fx, fxd, started, angles)
        fx, fxd = xd, dxd
    else:
        xd, dxd, ddxd = angles, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    e3 = (xd[0] - phi, xd[1] - theta, math.remainder(xd[2] - psi, 2.0 * math.pi))
    e4 = (dxd[0] - dphi, dxd[1] - dth, dxd[2] - dpsi)
    if u1 <= 0.0 and c.idle_at_zero_thrust:  # landed: rotors idle, estimate held
        return mix(mc, 0.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), e3, estimate, integral, fx, fxd
    s = sliding(ac, e3, e4)
    rob = robust(ac, estimate, integral, s)
    kp, kd = c.kp, c.kd
    v0 = ddxd[0] + kp[0] * e3[0] + kd[0] * e4[0] + rob[0]
    v1 = ddxd[1] + kp[1] * e3[1] + kd[1] * e4[1] + rob[1]
    v2 = ddxd[2] + kp[2] * e3[2] + kd[2] * e4[2] + rob[2]
    ix, iy, iz = c.inertia
    u2 = ix * (v0 - st * v2)
    u3 = iy * (cf * v1 + ct * sf * v2)
    u4 = iz * (-sf * v1 + cf * ct * v2)
    m = mix(mc, u1, u2, u3, u4)
    if not held_on_ground(ac, altitude):
        sat = _clamps(m[2], m[3], u2, u3, u4) if ac.holds else (0.0, 0.0, 0.0)
        estimate, integral = adapt(ac, estimate, integral, s, c.dt, sat, ac.holds)
    return m, (u2, u3, u4), e3, estimate, integral, fx, fxd


class AttitudeController:
    """The inner loop of one vehicle. ``update`` is called at ``params.rate``."""

    def __init__(self, params: AttitudeCtrlParams, nominal: VehicleParams) -> None:
        self.params = params
        self.nominal = nominal
        self.dt = 1.0 / params.rate
        self.bound = AdaptiveBound(params.adaptive, params.kp, params.kd)
        self.mixer = Mixer(nominal, params.mixer_limits, params.mixer_priority)
        self.coefficients = attitude_coefficients(params, nominal)
        """The frozen numbers :func:`attitude_law` flies with (besides the bound's, mixer's, filter's)."""
        self.filter = (
            CommandFilter(params.filter_frequency, params.filter_damping, self.dt)
            if params.filter_frequency > 0.0
            else None
        )

    def set_gains(self, kp: Vec3, kd: Vec3) -> None:
        """Change gains in flight (the adaptive estimate and integral term are kept)."""
        self.params = dataclasses.replace(self.params, kp=kp, kd=kd)
        self.coefficients = self.coefficients._replace(kp=kp, kd=kd)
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
        """One inner-loop step at ``stamp_ns`` from the latest measured state and setpoints
        (:func:`attitude_law`)."""
        bound, filt = self.bound, self.filter
        u1 = thrust.thrust
        if filt is None:
            m, torque, e3, bound.estimate, bound.integral, _, _ = attitude_law(
                self.coefficients, bound.coefficients, self.mixer.coefficients, NO_FILTER,
                bound.estimate, bound.integral, _ZERO3, _ZERO3, True,
                odom.orientation, odom.angular_velocity, odom.position[2], attitude.angles, u1,
            )  # fmt: skip
        else:
            m, torque, e3, bound.estimate, bound.integral, filt.x, filt.xd = attitude_law(
                self.coefficients, bound.coefficients, self.mixer.coefficients, filt.coefficients,
                bound.estimate, bound.integral, filt.x, filt.xd, filt.started,
                odom.orientation, odom.angular_velocity, odom.position[2], attitude.angles, u1,
            )  # fmt: skip
            filt.started = True
        mixed = _new_tuple(MixResult, m)
        idle = u1 <= 0.0 and self.params.idle_at_zero_thrust
        return AttitudeOutput(
            RotorSpeeds(stamp_ns, mixed.speeds),
            WrenchCmd(stamp_ns, 0.0 if idle else u1, torque),
            Adaptation(stamp_ns, bound.estimate),
            mixed,
            e3,
        )
