"""Outer loop: the position law (13) and the arcsin mapping to desired roll and pitch.

Per axis, with e1 = x_d - x, e2 = dx_d - dx (world frame, measured state):

    a_cmd = ddx_d + k1 dx + kp e1 + kd e2 + theta_hat_L sign(S_L) + g e3          (13, corrected)
    F     = m_nom a_cmd                  desired world force, N
    U1    = max(F . R(Theta) e3, 0)      collective thrust: F projected on the body z axis
                                         (the third row of the paper's U_t = m R^T a_cmd)

The robust term carries the stabilising sign (see :mod:`quad_common.adaptive`). ``k1`` is the
paper's drag-compensation gain: it cancels the drag exactly only when k1 = L/m; the paper's
k1 = 25 reduces the damping of e to kd - (k1 - L/m).

Arcsin mapping (paper section III, corrected): with u = F / |F| and psi_d the desired yaw,

    phi_d   = arcsin(u_x sin psi_d - u_y cos psi_d)
    theta_d = arcsin((u_x cos psi_d + u_y sin psi_d) / cos phi_d)

so that R(phi_d, theta_d, psi_d) e3 = u. The paper divides by cos psi_d (a typo) and feeds
raw force components (not a unit vector). Before the mapping the tilt of F is clamped to
``max_tilt`` (keeping its horizontal direction) and F_z is kept positive; ``tilt_clamped``
reports when that acts. With ``adaptive.hold_when_saturated`` these clamps and a collective
outside what the nominal rotors can give (:func:`quad_common.mixer.collective_range`) hold the
adaptation of the axes they clamp (x, y: the tilt clamp; z: the floor and the collective).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Literal, NamedTuple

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
from quad_common.frames import Quat, Vec3, matrix_from_quat
from quad_common.kernels import kernel
from quad_common.mixer import collective_range
from quad_common.params import ParameterError, Params, check_len, check_nonneg, check_range
from quad_common.vehicle import VehicleParams
from quad_common.wire import Adaptation, AttitudeSetpoint, Odom, ReferencePoint, ThrustSetpoint

__all__ = [
    "PositionCoefficients",
    "PositionController",
    "PositionCtrlParams",
    "PositionOutput",
    "arcsin_mapping",
    "landed",
    "position_coefficients",
    "position_law",
]


@dataclass(frozen=True)
class PositionCtrlParams(Params):
    """Gains and limits of the outer loop (defaults: the paper's)."""

    rate: float = 100.0
    """Loop rate, Hz (an integer decimation of the simulation step)."""
    kp: Vec3 = (25.0, 25.0, 25.0)
    """k_p1, 1/s^2."""
    kd: Vec3 = (25.0, 25.0, 25.0)
    """k_d1, 1/s."""
    k1: Vec3 = (25.0, 25.0, 25.0)
    """Velocity (drag compensation) gain k1, 1/s; exact drag cancellation at k1 = L/m."""
    adaptive: AdaptiveParams = field(default_factory=AdaptiveParams)
    max_tilt: float = 1.2
    """Largest tilt of the desired thrust from vertical, rad."""
    min_vertical_force: float = 0.05
    """F_z is kept at or above this fraction of m_nom g, so the mapping stays defined."""
    mapping_yaw: Literal["desired", "measured"] = "desired"
    """Yaw used in the arcsin mapping: ``desired`` psi_d (the paper) or the ``measured`` yaw, which
    keeps the thrust pointing the right way while the yaw loop lags or saturates."""
    ground_idle: bool = False
    """Landed state (not in the paper): while the reference is on the ground and not rising
    (z_d <= ``ground_idle_height``, dz_d <= 0) and the measured altitude is below
    ``ground_idle_height``, command zero thrust and a level attitude (psi_d kept) and hold the
    adaptive estimate; the attitude loop's mixer then clamps every rotor to its minimum (idle)
    speed. Off: the law keeps asking for about m g on the ground."""
    ground_idle_height: float = 0.02
    """Altitude below which the vehicle counts as on the ground for ``ground_idle``, m."""
    failsafe: FailsafeParams = field(default_factory=FailsafeParams)
    """What the loop does when its measured state or reference stops being valid."""

    def validate(self) -> None:
        for name in ("kp", "kd", "k1"):
            check_len(self, name, 3)
        check_range(self, "kp", 0.0, lo_open=True)
        check_range(self, "kd", 0.0, lo_open=True)
        check_nonneg(self, "k1")
        check_range(self, "rate", 0.0, 1e5, lo_open=True)
        check_range(self, "max_tilt", 0.0, 0.5 * math.pi, lo_open=True, hi_open=True)
        check_range(self, "min_vertical_force", 0.0, 1.0, lo_open=True)
        check_range(self, "ground_idle_height", 0.0, 10.0)


class PositionOutput(NamedTuple):
    """What one outer-loop update publishes, plus its diagnostics."""

    attitude: AttitudeSetpoint
    thrust: ThrustSetpoint
    adaptation: Adaptation
    tilt_clamped: bool
    position_error: Vec3
    """e1, m (world)."""
    mode: str = "nominal"
    """Failsafe mode (quad_common.failsafe.Mode value)."""


@kernel
def tilt_clamp(
    fx: float, fy: float, fz: float, fz_min: float, tan_tilt: float
) -> tuple[float, float, float, bool]:
    """The desired force (N) with F_z kept at or above ``fz_min`` and its tilt from vertical
    inside the cone of ``atan(tan_tilt)`` (the horizontal part scaled, its direction kept);
    ``True`` when either acted."""
    clamped = False
    if fz < fz_min:
        fz = fz_min
        clamped = True
    fh = math.sqrt(fx * fx + fy * fy)
    fh_max = fz * tan_tilt
    if fh > fh_max:
        scale = fh_max / fh
        fx *= scale
        fy *= scale
        clamped = True
    return fx, fy, fz, clamped


@kernel
def yaw_of(rw: float, rz: float) -> float:
    """psi of the yaw-only quaternion (rw, 0, 0, rz), rad, wrapped to [-pi, pi)."""
    return (2.0 * math.atan2(rz, rw) + math.pi) % (2.0 * math.pi) - math.pi


@kernel
def landed(ground_idle: bool, height: float, zd: float, vzd: float, z: float) -> bool:
    """The ``ground_idle`` condition: on (or just above) the ground, below ``height`` m, with a
    grounded, non-rising reference (``zd`` m, ``vzd`` m/s; ``z`` the measured altitude, m)."""
    return ground_idle and zd <= height and vzd <= 0.0 and z < height


@kernel
def _clamp1(x: float) -> float:
    return 1.0 if x > 1.0 else (-1.0 if x < -1.0 else x)


@kernel
def arcsin_mapping(fx: float, fy: float, fz: float, psi: float) -> tuple[float, float]:
    """(phi_d, theta_d), rad, with R(phi_d, theta_d, psi) e3 = F/|F|; needs fz > 0."""
    n = math.sqrt(fx * fx + fy * fy + fz * fz)
    ux, uy = fx / n, fy / n
    sp, cp = math.sin(psi), math.cos(psi)
    phi = math.asin(_clamp1(ux * sp - uy * cp))
    theta = math.asin(_clamp1((ux * cp + uy * sp) / math.cos(phi)))
    return phi, theta


class PositionCoefficients(NamedTuple):
    """What :func:`position_law` needs of one outer loop (public, frozen; :func:`position_coefficients`)."""

    dt: float
    """Loop period, s."""
    mass: float
    """Nominal mass, kg."""
    g: float
    """Nominal gravity, m/s^2."""
    kp: Vec3
    kd: Vec3
    k1: Vec3
    fz_min: float
    """Floor of F_z, N (``min_vertical_force`` m g)."""
    tan_tilt: float
    """tan(max_tilt)."""
    measured_yaw: bool
    """``mapping_yaw: measured``."""
    u1_lo: float
    """Lowest collective of the nominal rotors, N (:func:`quad_common.mixer.collective_range`)."""
    u1_hi: float
    """Highest, N."""
    ground_idle: bool
    ground_idle_height: float
    """m."""


def position_coefficients(params: PositionCtrlParams, nominal: VehicleParams) -> PositionCoefficients:
    """The coefficients of the outer loop with ``params`` around the ``nominal`` vehicle."""
    m, g = nominal.mass, nominal.gravity
    lo, hi = collective_range(nominal)
    return PositionCoefficients(
        1.0 / params.rate,
        m,
        g,
        params.kp,
        params.kd,
        params.k1,
        params.min_vertical_force * m * g,
        math.tan(params.max_tilt),
        params.mapping_yaw == "measured",
        lo,
        hi,
        params.ground_idle,
        params.ground_idle_height,
    )


@kernel
def _clamps(pc: PositionCoefficients, fx0: float, fy0: float, fz0: float, fz: float, u1: float) -> Vec3:
    """Which way each axis's output is clamped (+1 above, -1 below, 0 free), from the force
    before (``fx0``, ``fy0``, ``fz0``) and after (``fz``) :func:`tilt_clamp`: x, y by the tilt
    clamp (the horizontal force scaled: each held in the direction of its own component), z by
    the vertical-force floor or a collective ``u1`` outside the nominal rotors' range."""
    sx = sy = 0.0
    if math.sqrt(fx0 * fx0 + fy0 * fy0) > fz * pc.tan_tilt:
        sx, sy = sign(fx0), sign(fy0)
    sz = -1.0 if (fz != fz0 or u1 < pc.u1_lo) else (1.0 if u1 > pc.u1_hi else 0.0)
    return (sx, sy, sz)


@kernel
def position_law(
    pc: PositionCoefficients,
    ac: AdaptiveCoefficients,
    estimate: Vec3,
    integral: Vec3,
    p: Vec3,
    q: Quat,
    vb: Vec3,
    pd: Vec3,
    ref_q: Quat,
    vd: Vec3,
    ad: Vec3,
) -> tuple[Vec3, float, bool, Vec3, Vec3, Vec3, bool]:
    """One update of the outer loop (the module docstring): from the measured position ``p``,
    attitude ``q`` and body velocity ``vb`` and the reference (position, yaw-only quaternion,
    velocity, acceleration), ((phi_d, theta_d, psi_d) rad, U1 N, tilt clamped, e1 m, the new
    estimate, the new integral term, landed). Landed (``ground_idle``): level at psi_d, no thrust,
    the estimates held."""
    psi_d = yaw_of(ref_q[0], ref_q[3])
    e1 = (pd[0] - p[0], pd[1] - p[1], pd[2] - p[2])
    if landed(pc.ground_idle, pc.ground_idle_height, pd[2], vd[2], p[2]):
        return (0.0, 0.0, psi_d), 0.0, False, e1, estimate, integral, True
    m = pc.mass
    g = pc.g
    # Rotation matrix rows of q (body to world): world velocity = R v_body.
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = matrix_from_quat(q)
    bx, by, bz = vb
    v = (r00 * bx + r01 * by + r02 * bz, r10 * bx + r11 * by + r12 * bz, r20 * bx + r21 * by + r22 * bz)
    e2 = (vd[0] - v[0], vd[1] - v[1], vd[2] - v[2])
    s = sliding(ac, e1, e2)
    rob = robust(ac, estimate, integral, s)
    kp, kd, k1 = pc.kp, pc.kd, pc.k1
    fx = m * (ad[0] + k1[0] * v[0] + kp[0] * e1[0] + kd[0] * e2[0] + rob[0])
    fy = m * (ad[1] + k1[1] * v[1] + kp[1] * e1[1] + kd[1] * e2[1] + rob[1])
    fz = m * (ad[2] + k1[2] * v[2] + kp[2] * e1[2] + kd[2] * e2[2] + rob[2] + g)
    fx0, fy0, fz0 = fx, fy, fz
    fx, fy, fz, clamped = tilt_clamp(fx, fy, fz, pc.fz_min, pc.tan_tilt)
    psi_map = math.atan2(r10, r00) if pc.measured_yaw else psi_d
    phi_d, theta_d = arcsin_mapping(fx, fy, fz, psi_map)
    u1 = fx * r02 + fy * r12 + fz * r22
    if u1 < 0.0:
        u1 = 0.0
    if not held_on_ground(ac, p[2]):
        sat = _clamps(pc, fx0, fy0, fz0, fz, u1) if ac.holds else (0.0, 0.0, 0.0)
        estimate, integral = adapt(ac, estimate, integral, s, pc.dt, sat, ac.holds)
    return (phi_d, theta_d, psi_d), u1, clamped, e1, estimate, integral, False


class PositionController:
    """The outer loop of one vehicle. ``update`` is called at ``params.rate``."""

    def __init__(self, params: PositionCtrlParams, nominal: VehicleParams) -> None:
        self.nominal = nominal
        self.params = params
        self.dt = 1.0 / params.rate
        self.bound = AdaptiveBound(params.adaptive, params.kp, params.kd)
        self.coefficients = position_coefficients(params, nominal)
        """The frozen numbers :func:`position_law` flies with."""

    def set_gains(self, kp: Vec3, kd: Vec3, k1: Vec3) -> None:
        """Change gains in flight (the adaptive estimate and integral term are kept)."""
        self.params = dataclasses.replace(self.params, kp=kp, kd=kd, k1=k1)
        self.coefficients = self.coefficients._replace(kp=kp, kd=kd, k1=k1)
        self.bound.set_gains(kp, kd)

    def reconfigure(self, params: PositionCtrlParams, nominal: VehicleParams | None = None) -> None:
        """Take a new parameter set in flight (gains, limits, adaptation, nominal model).

        The adaptive estimate and integral term are kept, projected onto the new intervals (they restart from
        ``adaptive.initial`` when adaptation is switched on). The rate is fixed: a different
        one raises ParameterError.
        """
        if params.rate != self.params.rate:
            raise ParameterError("rate", f"is fixed while running ({self.params.rate} Hz)")
        estimate, was_on, integral = self.bound.estimate, self.bound.on, self.bound.integral
        PositionController.__init__(self, params, self.nominal if nominal is None else nominal)
        self.bound.keep(estimate, was_on, integral)

    def update(self, stamp_ns: int, odom: Odom, ref: ReferencePoint) -> PositionOutput:
        """One outer-loop step at ``stamp_ns`` from the latest measured state and reference
        (:func:`position_law`)."""
        bound = self.bound
        angles, u1, clamped, e1, bound.estimate, bound.integral, _ = position_law(
            self.coefficients,
            bound.coefficients,
            bound.estimate,
            bound.integral,
            odom.position,
            odom.orientation,
            odom.linear_velocity,
            ref.position,
            ref.orientation,
            ref.velocity,
            ref.acceleration,
        )
        return PositionOutput(
            AttitudeSetpoint(stamp_ns, angles),
            ThrustSetpoint(stamp_ns, u1),
            Adaptation(stamp_ns, bound.estimate),
            clamped,
            e1,
        )
