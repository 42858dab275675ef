"""Outer loop of the geometric tracking controller on SE(3) (Lee, Leok, McClamroch, CDC 2010).

A baseline outside the paper, selected with ``controller.type: se3``. With e_x = x - x_d and
e_v = v - v_d (world frame, measured state), per axis:

    F   = m_nom (-kx e_x - kv e_v + g e3 + a_d)      desired world force, N       (Lee eq. 13-15)
    f   = max(F . R e3, 0)                           collective thrust U1, N
    b3d = F / |F|,  b1c = (cos psi_d, sin psi_d, 0)
    b2d = b3d x b1c / |b3d x b1c|,  b1d = b2d x b3d,  R_d = [b1d b2d b3d]

Lee writes the law with absolute gains; here kx (1/s^2) and kv (1/s) are accelerations per
metre and per m/s, multiplied by the nominal mass, so one set of gains suits any vehicle
(and the error dynamics e'' = -kx e - kv e' do not depend on it). There is no drag
compensation: the plant's drag L/m adds to the damping kv.

Safety clamp (a departure from Lee, the same as the paper loop's, with the same parameters
``PositionCtrlParams.max_tilt`` and ``min_vertical_force``): F_z is kept at or above
``min_vertical_force m_nom g`` and the tilt of F inside ``max_tilt``, keeping its horizontal
direction; ``tilt_clamped`` says when it acted. It keeps b3d away from the horizontal, where
b3d x b1c could vanish.

R_d goes out on the existing ``attitude_setpoint`` topic as ZYX Euler angles
(phi_d, theta_d, psi_d) of R_d, and U1 on ``thrust_setpoint``. Lee's b1d is the projection of
b1c onto the plane normal to b3d, so the published yaw (the ZYX yaw of R_d, the heading of b1d)
differs slightly from the reference psi_d when the thrust is tilted off the b1c direction;
the paper loop's arcsin mapping instead keeps the ZYX yaw exactly at psi_d. Both give
R_d e3 = b3d. ``mapping_yaw``, the gains and the adaptation of ``PositionCtrlParams`` are not
used by this law (the published adaptation estimate is zero).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from quad_common.frames import Mat3, Quat, Vec3, euler_from_matrix, matrix_from_quat
from quad_common.kernels import kernel
from quad_common.params import ParameterError, Params, check_len, check_range
from quad_common.vehicle import VehicleParams
from quad_common.wire import Adaptation, AttitudeSetpoint, Odom, ReferencePoint, ThrustSetpoint
from quad_position_ctrl.controller import PositionCtrlParams, PositionOutput, landed, tilt_clamp, yaw_of

__all__ = [
    "Se3PositionCoefficients",
    "Se3PositionController",
    "Se3PositionParams",
    "desired_rotation",
    "se3_position_coefficients",
    "se3_position_law",
]

_ZERO3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Se3PositionParams(Params):
    """Gains of the SE(3) position law, per world axis, in acceleration units (times m_nom).

    Defaults: the paper's position gains kp = kd = 25, so that the linearised error dynamics
    e'' + kv e' + kx e = 0 have the same poles as the paper loop with exact drag compensation.
    """

    kx: Vec3 = (25.0, 25.0, 25.0)
    """Position gain k_x / m_nom, 1/s^2."""
    kv: Vec3 = (25.0, 25.0, 25.0)
    """Velocity gain k_v / m_nom, 1/s."""

    def validate(self) -> None:
        check_len(self, "kx", 3)
        check_len(self, "kv", 3)
        check_range(self, "kx", 0.0, lo_open=True)
        check_range(self, "kv", 0.0, lo_open=True)


@kernel
def desired_rotation(fx: float, fy: float, fz: float, psi: float) -> Mat3:
    """Lee's R_d = [b1d b2d b3d] (columns) from a force F (N, |F| > 0) and a yaw psi (rad).

    b3d = F/|F|, b2d = b3d x b1c / |b3d x b1c| with b1c = (cos psi, sin psi, 0), b1d = b2d x b3d.
    Needs b3d not parallel to b1c (a tilt below 90 deg is enough).
    """
    n = math.sqrt(fx * fx + fy * fy + fz * fz)
    z0, z1, z2 = fx / n, fy / n, fz / n
    c0, c1 = math.cos(psi), math.sin(psi)
    # b3d x (c0, c1, 0)
    y0, y1, y2 = -z2 * c1, z2 * c0, z0 * c1 - z1 * c0
    ny = math.sqrt(y0 * y0 + y1 * y1 + y2 * y2)
    y0, y1, y2 = y0 / ny, y1 / ny, y2 / ny
    x0, x1, x2 = y1 * z2 - y2 * z1, y2 * z0 - y0 * z2, y0 * z1 - y1 * z0
    return ((x0, y0, z0), (x1, y1, z1), (x2, y2, z2))


class Se3PositionCoefficients(NamedTuple):
    """What :func:`se3_position_law` needs (public, frozen; :func:`se3_position_coefficients`)."""

    mass: float
    """Nominal mass, kg."""
    g: float
    """Nominal gravity, m/s^2."""
    kx: Vec3
    kv: Vec3
    fz_min: float
    """Floor of F_z, N."""
    tan_tilt: float
    ground_idle: bool
    ground_idle_height: float
    """m."""


def se3_position_coefficients(
    params: Se3PositionParams, loop: PositionCtrlParams, nominal: VehicleParams
) -> Se3PositionCoefficients:
    """The coefficients of the SE(3) outer loop with ``params`` in ``loop`` around ``nominal``."""
    m, g = nominal.mass, nominal.gravity
    return Se3PositionCoefficients(
        m, g, params.kx, params.kv, loop.min_vertical_force * m * g, math.tan(loop.max_tilt),
        loop.ground_idle, loop.ground_idle_height,
    )  # fmt: skip


@kernel
def se3_position_law(
    c: Se3PositionCoefficients, p: Vec3, q: Quat, vb: Vec3, pd: Vec3, ref_q: Quat, vd: Vec3, ad: Vec3
) -> tuple[Vec3, float, bool, Vec3, bool]:
    """One update of the SE(3) outer loop (the module docstring) from the measured position,
    attitude and body velocity and the reference: (the ZYX angles of R_d rad, U1 N, tilt clamped,
    x_d - x m, landed). Landed (``ground_idle``): level at psi_d, no thrust."""
    psi_d = yaw_of(ref_q[0], ref_q[3])
    if landed(c.ground_idle, c.ground_idle_height, pd[2], vd[2], p[2]):
        return (0.0, 0.0, psi_d), 0.0, False, (pd[0] - p[0], pd[1] - p[1], pd[2] - p[2]), True
    m = c.mass
    g = c.g
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = matrix_from_quat(q)
    bx, by, bz = vb
    v0 = r00 * bx + r01 * by + r02 * bz
    v1 = r10 * bx + r11 * by + r12 * bz
    v2 = r20 * bx + r21 * by + r22 * bz
    ex0, ex1, ex2 = p[0] - pd[0], p[1] - pd[1], p[2] - pd[2]
    kx, kv = c.kx, c.kv
    fx = m * (-kx[0] * ex0 - kv[0] * (v0 - vd[0]) + ad[0])
    fy = m * (-kx[1] * ex1 - kv[1] * (v1 - vd[1]) + ad[1])
    fz = m * (-kx[2] * ex2 - kv[2] * (v2 - vd[2]) + ad[2] + g)
    fx, fy, fz, clamped = tilt_clamp(fx, fy, fz, c.fz_min, c.tan_tilt)
    angles = euler_from_matrix(desired_rotation(fx, fy, fz, psi_d))
    u1 = fx * r02 + fy * r12 + fz * r22
    if u1 < 0.0:
        u1 = 0.0
    return angles, u1, clamped, (-ex0, -ex1, -ex2), False


class Se3PositionController:
    """The SE(3) outer loop of one vehicle; ``update`` is called at ``loop.rate``.

    ``loop`` gives the rate and the tilt clamp; its paper gains, adaptation and ``mapping_yaw``
    are ignored. Same ``update`` signature and output as
    :class:`quad_position_ctrl.controller.PositionController`.
    """

    def __init__(self, params: Se3PositionParams, loop: PositionCtrlParams, nominal: VehicleParams) -> None:
        self.params = params
        self.loop = loop
        self.nominal = nominal
        self.dt = 1.0 / loop.rate
        self.coefficients = se3_position_coefficients(params, loop, nominal)
        """The frozen numbers :func:`se3_position_law` flies with."""

    def reconfigure(
        self, params: Se3PositionParams, loop: PositionCtrlParams, nominal: VehicleParams | None = None
    ) -> None:
        """Take new gains, clamp or nominal model in flight (the law has no state to keep).

        The rate is fixed: a different one raises ParameterError.
        """
        if loop.rate != self.loop.rate:
            raise ParameterError("rate", f"is fixed while running ({self.loop.rate} Hz)")
        Se3PositionController.__init__(self, params, loop, self.nominal if nominal is None else nominal)

    def update(self, stamp_ns: int, odom: Odom, ref: ReferencePoint) -> PositionOutput:
        """One outer-loop step at ``stamp_ns`` from the latest measured state and reference
        (:func:`se3_position_law`). ``position_error`` is x_d - x (the paper loop's e1 sign), m."""
        angles, u1, clamped, e1, _ = se3_position_law(
            self.coefficients, odom.position, odom.orientation, odom.linear_velocity,
            ref.position, ref.orientation, ref.velocity, ref.acceleration,
        )  # fmt: skip
        return PositionOutput(
            AttitudeSetpoint(stamp_ns, angles),
            ThrustSetpoint(stamp_ns, u1),
            Adaptation(stamp_ns, _ZERO3),
            clamped,
            e1,
        )
