"""Inner loop of the geometric tracking controller on SE(3) (Lee, Leok, McClamroch, CDC 2010).

A baseline outside the paper, selected with ``controller.type: se3``. The setpoint angles
(phi_d, theta_d, psi_d) of ``attitude_setpoint`` go through the same command filter as the
paper loop (:class:`quad_attitude_ctrl.controller.CommandFilter`), giving Theta_d, dTheta_d
and ddTheta_d; then, with R the measured attitude and Omega the measured body rates:

    R_d       = R(Theta_d)                                     (ZYX, body to world)
    Omega_d   = B(Theta_d) dTheta_d                            desired body rates, rad/s
    dOmega_d  = B(Theta_d) ddTheta_d + D(Theta_d, dTheta_d)    exact derivative (frames.coriolis_term)
    e_R       = 1/2 vee(R_d^T R - R^T R_d)
    e_Om      = Omega - R^T R_d Omega_d
    M         = J (-kR e_R - kOm e_Om) + Omega x J Omega - J (hat(Omega) R^T R_d Omega_d - R^T R_d dOmega_d)

(Lee eq. 16, with kR, kOm per body axis in 1/s^2 and 1/s multiplied by the nominal inertia J,
so that with J exact the error dynamics are e_Om' = -kR e_R - kOm e_Om per axis.) The
collective thrust U1 of ``thrust_setpoint`` and the moment M then go through the same
:class:`quad_common.mixer.Mixer` as the paper loop (``mixer_limits`` honoured). The rotors'
gyroscopic moment is not compensated.

The output has the shape of :class:`quad_attitude_ctrl.controller.AttitudeOutput`: the published
adaptation estimate is zero and ``attitude_error`` is Theta_d - Theta (yaw wrapped), as in the
paper loop; e_R itself is :attr:`Se3AttitudeController.last_error`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from quad_attitude_ctrl.controller import AttitudeCtrlParams, AttitudeOutput, CommandFilter
from quad_common.frames import Quat, Vec3, matrix_from_quat
from quad_common.kernels import kernel
from quad_common.mixer import Mixer, MixerCoefficients, MixResult, mix
from quad_common.params import ParameterError, Params, check_len, check_range
from quad_common.vehicle import VehicleParams
from quad_common.wire import Adaptation, AttitudeSetpoint, Odom, RotorSpeeds, ThrustSetpoint, WrenchCmd

__all__ = [
    "Se3AttitudeCoefficients",
    "Se3AttitudeController",
    "Se3AttitudeParams",
    "se3_attitude_coefficients",
    "se3_attitude_law",
]

_ZERO3 = (0.0, 0.0, 0.0)
_new_tuple = tuple.__new__


@dataclass(frozen=True)
class Se3AttitudeParams(Params):
    """Gains of the SE(3) attitude law, per body axis, in angular-acceleration units (times J).

    Defaults: the paper's attitude gains kp2 = kd2 = 50, so that the linearised error dynamics
    e'' + kOm e' + kR e = 0 have the same poles as the paper's law (14).
    """

    kR: Vec3 = (50.0, 50.0, 50.0)
    """Attitude gain k_R J^-1, 1/s^2."""
    kOm: Vec3 = (50.0, 50.0, 50.0)
    """Angular-rate gain k_Omega J^-1, 1/s."""

    def validate(self) -> None:
        check_len(self, "kR", 3)
        check_len(self, "kOm", 3)
        check_range(self, "kR", 0.0, lo_open=True)
        check_range(self, "kOm", 0.0, lo_open=True)


class Se3AttitudeCoefficients(NamedTuple):
    """What :func:`se3_attitude_law` needs besides the mixer (public, frozen;
    :func:`se3_attitude_coefficients`); ``filter_on`` says whether the setpoint goes through the
    command filter (:func:`quad_attitude_ctrl.controller.command_filter`) first."""

    kR: Vec3
    """1/s^2."""
    kOm: Vec3
    """1/s."""
    inertia: Vec3
    """Nominal J, kg m^2."""
    filter_on: bool
    idle_at_zero_thrust: bool


def se3_attitude_coefficients(
    params: Se3AttitudeParams, loop: AttitudeCtrlParams, nominal: VehicleParams
) -> Se3AttitudeCoefficients:
    """The coefficients of the SE(3) inner loop with ``params`` in ``loop`` around ``nominal``."""
    return Se3AttitudeCoefficients(
        params.kR, params.kOm, nominal.inertia, loop.filter_frequency > 0.0, loop.idle_at_zero_thrust
    )


@kernel
def se3_attitude_law(
    c: Se3AttitudeCoefficients,
    mc: MixerCoefficients,
    xd: Vec3,
    dxd: Vec3,
    ddxd: Vec3,
    q: Quat,
    rates: Vec3,
    u1: float,
) -> tuple[tuple[tuple[float, float, float, float], bool, bool, bool], Vec3, Vec3, Vec3, Vec3]:
    """One update of the SE(3) inner loop (the module docstring) from the measured attitude ``q``
    and body rates, the filtered setpoint (Theta_d, dTheta_d, ddTheta_d) rad, rad/s, rad/s^2 and
    the thrust ``u1`` (N): (the mixer's result, the moment (U2, U3, U4) N m, e3 = Theta_d - Theta
    rad, e_R, e_Om rad/s)."""
    qw, qx, qy, qz = q
    # Measured R (body to world).
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = matrix_from_quat((qw, qx, qy, qz))
    p, qr, r = rates
    phd, thd, psd = xd
    dph, dth, dps = dxd
    cf, sf = math.cos(phd), math.sin(phd)
    ct, st = math.cos(thd), math.sin(thd)
    cp, sp = math.cos(psd), math.sin(psd)
    # R_d = Rz Ry Rx (frames.rotation_matrix).
    d00, d01, d02 = ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp
    d10, d11, d12 = ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp
    d20, d21, d22 = -st, sf * ct, cf * ct
    # Omega_d = B dTheta_d; dOmega_d = B ddTheta_d + D (frames.body_rates_from_euler, coriolis_term).
    wd0 = dph - st * dps
    wd1 = cf * dth + ct * sf * dps
    wd2 = -sf * dth + cf * ct * dps
    a0, a1, a2 = ddxd
    ad0 = a0 - st * a2 - ct * dth * dps
    ad1 = cf * a1 + ct * sf * a2 - sf * dph * dth + cf * ct * dph * dps - sf * st * dth * dps
    ad2 = -sf * a1 + cf * ct * a2 - cf * dph * dth - sf * ct * dph * dps - cf * st * dth * dps
    # E = R_d^T R; R^T R_d = E^T.
    e00 = d00 * r00 + d10 * r10 + d20 * r20
    e01 = d00 * r01 + d10 * r11 + d20 * r21
    e02 = d00 * r02 + d10 * r12 + d20 * r22
    e10 = d01 * r00 + d11 * r10 + d21 * r20
    e11 = d01 * r01 + d11 * r11 + d21 * r21
    e12 = d01 * r02 + d11 * r12 + d21 * r22
    e20 = d02 * r00 + d12 * r10 + d22 * r20
    e21 = d02 * r01 + d12 * r11 + d22 * r21
    e22 = d02 * r02 + d12 * r12 + d22 * r22
    er0 = 0.5 * (e21 - e12)
    er1 = 0.5 * (e02 - e20)
    er2 = 0.5 * (e10 - e01)
    # w = R^T R_d Omega_d, dw = R^T R_d dOmega_d (E^T times the vectors).
    w0 = e00 * wd0 + e10 * wd1 + e20 * wd2
    w1 = e01 * wd0 + e11 * wd1 + e21 * wd2
    w2 = e02 * wd0 + e12 * wd1 + e22 * wd2
    dw0 = e00 * ad0 + e10 * ad1 + e20 * ad2
    dw1 = e01 * ad0 + e11 * ad1 + e21 * ad2
    dw2 = e02 * ad0 + e12 * ad1 + e22 * ad2
    eo0, eo1, eo2 = p - w0, qr - w1, r - w2
    ix, iy, iz = c.inertia
    kr, ko = c.kR, c.kOm
    # M = J(-kR e_R - kOm e_Om) + Omega x J Omega - J(Omega x w - dw).
    u2 = ix * (-kr[0] * er0 - ko[0] * eo0 - (qr * w2 - r * w1) + dw0) + (iz - iy) * qr * r
    u3 = iy * (-kr[1] * er1 - ko[1] * eo1 - (r * w0 - p * w2) + dw1) + (ix - iz) * r * p
    u4 = iz * (-kr[2] * er2 - ko[2] * eo2 - (p * w1 - qr * w0) + dw2) + (iy - ix) * p * qr
    # Diagnostic in the paper loop's terms: Theta_d - Theta.
    phi = math.atan2(r21, r22)
    theta = math.asin(1.0 if -r20 > 1.0 else (-1.0 if -r20 < -1.0 else -r20))
    psi = math.atan2(r10, r00)
    e3 = (phd - phi, thd - theta, math.remainder(psd - psi, 2.0 * math.pi))
    if u1 <= 0.0 and c.idle_at_zero_thrust:  # landed: rotors idle, no torque
        u2 = u3 = u4 = 0.0
    return mix(mc, u1, u2, u3, u4), (u2, u3, u4), e3, (er0, er1, er2), (eo0, eo1, eo2)


class Se3AttitudeController:
    """The SE(3) inner loop of one vehicle; ``update`` is called at ``loop.rate``.

    ``loop`` gives the rate, the command filter and the mixer limits; its paper gains and
    adaptation are ignored. Same ``update`` signature and output as
    :class:`quad_attitude_ctrl.controller.AttitudeController`.
    """

    def __init__(self, params: Se3AttitudeParams, loop: AttitudeCtrlParams, nominal: VehicleParams) -> None:
        self.params = params
        self.loop = loop
        self.nominal = nominal
        self.dt = 1.0 / loop.rate
        self.mixer = Mixer(nominal, loop.mixer_limits, loop.mixer_priority)
        self.coefficients = se3_attitude_coefficients(params, loop, nominal)
        """The frozen numbers :func:`se3_attitude_law` flies with (besides the mixer's and filter's)."""
        self.filter = (
            CommandFilter(loop.filter_frequency, loop.filter_damping, self.dt)
            if loop.filter_frequency > 0.0
            else None
        )
        self.last_error: Vec3 = _ZERO3
        """e_R of the latest update (body axes, dimensionless: sin of the angle times the axis)."""
        self.last_rate_error: Vec3 = _ZERO3
        """e_Om of the latest update, rad/s (body)."""

    def reconfigure(
        self, params: Se3AttitudeParams, loop: AttitudeCtrlParams, nominal: VehicleParams | None = None
    ) -> None:
        """Take new gains, filter, mixer limits or nominal model in flight.

        The command filter keeps its state unless its frequency or damping changed (then it
        restarts from the next setpoint). The rate is fixed: a different one raises ParameterError.
        """
        if loop.rate != self.loop.rate:
            raise ParameterError("rate", f"is fixed while running ({self.loop.rate} Hz)")
        old, filt = self.loop, self.filter
        Se3AttitudeController.__init__(self, params, loop, self.nominal if nominal is None else nominal)
        if (old.filter_frequency, old.filter_damping) == (loop.filter_frequency, loop.filter_damping):
            self.filter = filt

    def update(
        self, stamp_ns: int, odom: Odom, attitude: AttitudeSetpoint, thrust: ThrustSetpoint
    ) -> AttitudeOutput:
        """One inner-loop step at ``stamp_ns`` from the latest measured state and setpoints
        (:func:`se3_attitude_law`)."""
        if self.filter is not None:
            xd, dxd, ddxd = self.filter.step(attitude.angles)
        else:
            xd, dxd, ddxd = attitude.angles, _ZERO3, _ZERO3
        u1 = thrust.thrust
        m, torque, e3, self.last_error, self.last_rate_error = se3_attitude_law(
            self.coefficients, self.mixer.coefficients, xd, dxd, ddxd,
            odom.orientation, odom.angular_velocity, u1,
        )  # fmt: skip
        mixed = _new_tuple(MixResult, m)
        return AttitudeOutput(
            RotorSpeeds(stamp_ns, mixed.speeds),
            WrenchCmd(stamp_ns, u1, torque),
            Adaptation(stamp_ns, _ZERO3),
            mixed,
            e3,
        )
