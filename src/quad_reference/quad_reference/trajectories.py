"""Reference trajectories: position, yaw and their exact analytic derivatives (pure core).

Each kind of reference is described by a frozen parameter dataclass (``kind`` tags it) and
sampled by a :class:`Reference`. A sample gives position, velocity, acceleration, jerk and snap
(world ENU, m, m/s, m/s^2, m/s^3, m/s^4) and yaw, yaw rate and yaw acceleration (rad, rad/s,
rad/s^2). Every derivative is computed in closed form (no finite differences): the position
loop uses the acceleration as feed-forward, the attitude loop needs jerk and snap for the
rates and accelerations of the desired angles.

Kinds (the formulas are exact; t is the time since the start of the reference, s):

``paper``
    The simulation reference of the paper, with E(t) = 1 - exp(-c t^3):
    x = A E sin(w t), y = A E cos(w t), z = H E, and psi = Y P(t / tau) with
    P(x) = 1 - e^-x sum_{k=0..5} x^k / k!, the unit-step response of 1 / (tau s + 1)^6.
    Paper values: A = 1 m, w = 10 rad/s, c = 5 s^-3, H = 1 m, Y = 1 rad, tau = 1 s.
``takeoff_land``
    Ground at (x0, y0, 0) for ``t_wait``, climb to ``height`` in ``t_climb``, hover for
    ``t_hover``, descend in ``t_descend`` to z = -``land_below`` and stay there. Each move is
    the 9th-order "smootherstep" s(tau) = tau^5 (126 - 420 tau + 540 tau^2 - 315 tau^3 + 70 tau^4),
    whose 1st to 4th derivatives vanish at both ends, so velocity, acceleration, jerk and snap are
    continuous everywhere. Constant yaw.
``hover``
    The constant point ``position`` with constant ``yaw``; with ``t_ramp`` > 0 a smootherstep move
    from ``start`` (default: the ground point under ``position``) to ``position`` over ``t_ramp``.
``circle``
    Phase phi(t) = phase0 + integral of the angular rate, which rises from 0 to ``omega`` as
    ``omega`` s(t / t_ramp) for t < t_ramp (``t_ramp`` = 0: constant rate from t = 0). The offset
    from the ground point under the centre is d = (R cos phi, R sin phi, height); the position is
    (cx, cy, 0) + d, or (cx, cy, 0) + E(t) d with the paper's envelope E(t) = 1 - exp(-c t^3) when
    ``envelope_rate`` c > 0 (then the vehicle starts on the ground under the centre). Without the
    envelope the reference starts at (cx + R cos phase0, cy + R sin phase0, height): start the
    vehicle there. The paper reference is the circle with R = A, omega = -w, phase0 = pi/2,
    height = H, c = 5 (and the paper's yaw). Yaw is ``yaw``, or with ``yaw_follows_velocity`` the
    heading of travel along the circle, phi + sign(omega) pi/2 (the heading of the velocity when
    the envelope is off).
``figure8``
    Lissajous figure: the same phase phi(t) (spin-up ``t_ramp``, phase starts at 0) and offset
    d = (A sin phi, (A / 2) sin 2 phi, height) from (cx, cy, 0), with the same optional envelope.
    Constant yaw.

Yaw values in a sample are wrapped to [-pi, pi) (a circle with heading-following yaw turns
forever); yaw rate and acceleration are those of the unwrapped angle.

:func:`to_wire` turns a sample into the :class:`quad_common.wire.ReferencePoint` that crosses to
the controllers. :func:`demands` reports what a reference asks of the vehicle (speed, lateral
acceleration, tilt, thrust-to-weight).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal, NamedTuple

from quad_common.frames import Vec3, wrap_angle
from quad_common.params import (
    ParameterError,
    Params,
    check_nonneg,
    check_positive,
    from_mapping,
)
from quad_common.wire import ReferencePoint

__all__ = [
    "REFERENCE_KINDS",
    "CircleParams",
    "CircleReference",
    "Figure8Params",
    "Figure8Reference",
    "HoverParams",
    "HoverReference",
    "PaperParams",
    "PaperReference",
    "RefSample",
    "Reference",
    "ReferenceParams",
    "TakeoffLandParams",
    "TakeoffLandReference",
    "demands",
    "make_reference",
    "reference_from_mapping",
    "smootherstep",
    "to_wire",
]

_ZERO3: Vec3 = (0.0, 0.0, 0.0)
_EXP_CUTOFF = 745.0  # exp(-u) is exactly 0.0 in double precision beyond this


# --------------------------------------------------------------------------------------------
# Samples and their wire form
# --------------------------------------------------------------------------------------------


class RefSample(NamedTuple):
    """One sample of a reference trajectory (world ENU)."""

    position: Vec3
    """Desired position, m."""
    velocity: Vec3
    """Its first derivative, m/s."""
    acceleration: Vec3
    """Second derivative, m/s^2."""
    jerk: Vec3
    """Third derivative, m/s^3."""
    snap: Vec3
    """Fourth derivative, m/s^4."""
    yaw: float
    """Desired yaw psi_d, rad, wrapped to [-pi, pi)."""
    yaw_rate: float
    """d psi_d / dt, rad/s."""
    yaw_acceleration: float
    """d^2 psi_d / dt^2, rad/s^2."""


def to_wire(sample: RefSample, stamp_ns: int) -> ReferencePoint:
    """The wire form of ``sample`` stamped ``stamp_ns`` (integer ns of simulation time).

    The orientation is the yaw-only unit quaternion (cos(psi/2), 0, 0, sin(psi/2)) (w, x, y, z);
    jerk and snap do not cross the wire.
    """
    half = 0.5 * sample.yaw
    return ReferencePoint(
        stamp_ns=int(stamp_ns),
        position=sample.position,
        orientation=(math.cos(half), 0.0, 0.0, math.sin(half)),
        velocity=sample.velocity,
        acceleration=sample.acceleration,
        yaw_rate=sample.yaw_rate,
        yaw_acceleration=sample.yaw_acceleration,
    )


# --------------------------------------------------------------------------------------------
# Parameters
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PaperParams(Params):
    """The paper's simulation reference (section V): circle of growing radius, yaw step of order 6."""

    kind: Literal["paper"] = "paper"
    """Tag of this kind of reference."""
    amplitude: float = 1.0
    """A: final radius of the horizontal circle, m (>= 0)."""
    omega: float = 10.0
    """w: angular frequency of sin(w t), cos(w t), rad/s (signed)."""
    rate: float = 5.0
    """c: rate of the envelope 1 - exp(-c t^3), s^-3 (> 0)."""
    height: float = 1.0
    """H: final height, m (>= 0)."""
    yaw_final: float = 1.0
    """Y: final value of the yaw step, rad."""
    yaw_tau: float = 1.0
    """tau: time constant of the yaw filter 1 / (tau s + 1)^6, s (> 0; the paper has 1)."""
    lateral_delay: float = 0.0
    """t_l: the horizontal circle (envelope and phase) starts t_l s late, s (>= 0; the paper: 0)."""
    lateral_rate: float = 0.0
    """c of the horizontal envelope, s^-3 (> 0), or 0: the same as ``rate`` (the paper)."""

    def validate(self) -> None:
        check_nonneg(self, "amplitude", "height", "lateral_delay", "lateral_rate")
        check_positive(self, "rate", "yaw_tau")


@dataclass(frozen=True)
class TakeoffLandParams(Params):
    """Take off from the ground, climb, hover, descend and stay on the ground (fig. 14)."""

    kind: Literal["takeoff_land"] = "takeoff_land"
    """Tag of this kind of reference."""
    x0: float = 0.0
    """East position of the take-off and landing point, m."""
    y0: float = 0.0
    """North position of the take-off and landing point, m."""
    t_wait: float = 1.0
    """Time on the ground before the climb starts, s (>= 0)."""
    height: float = 1.5
    """Hover height, m (> 0; the paper climbs 1.5 m)."""
    t_climb: float = 3.0
    """Duration of the climb, s (> 0)."""
    t_hover: float = 5.0
    """Duration of the hover at ``height``, s (>= 0)."""
    t_descend: float = 3.0
    """Duration of the descent, s (> 0)."""
    land_below: float = 0.0
    """The descent ends at z = -land_below, so that the vehicle presses onto the ground, m (>= 0)."""
    yaw: float = 0.0
    """Constant yaw, rad."""

    def validate(self) -> None:
        check_nonneg(self, "t_wait", "t_hover", "land_below")
        check_positive(self, "height", "t_climb", "t_descend")


@dataclass(frozen=True)
class HoverParams(Params):
    """Hold a point, optionally reached by a smooth move from a start point."""

    kind: Literal["hover"] = "hover"
    """Tag of this kind of reference."""
    position: tuple[float, float, float] = (0.0, 0.0, 1.0)
    """Point to hold (x, y, z), m."""
    yaw: float = 0.0
    """Constant yaw, rad."""
    start: tuple[float, float, float] | None = None
    """Start of the move (x, y, z), m; None: the ground point (x, y, 0) under ``position``."""
    t_ramp: float = 0.0
    """Duration of the smootherstep move from ``start`` to ``position``, s (>= 0; 0: hold from t = 0)."""

    def validate(self) -> None:
        check_nonneg(self, "t_ramp")


@dataclass(frozen=True)
class CircleParams(Params):
    """Horizontal circle, with optional spin-up of the angular rate and the paper's envelope."""

    kind: Literal["circle"] = "circle"
    """Tag of this kind of reference."""
    center: tuple[float, float] = (0.0, 0.0)
    """Centre (x, y) of the circle, m."""
    radius: float = 1.0
    """Radius, m (> 0)."""
    omega: float = 1.0
    """Angular rate after the spin-up, rad/s (signed: > 0 counter-clockwise seen from above)."""
    phase0: float = 0.0
    """Phase at t = 0, rad (0: the point (cx + R, cy))."""
    height: float = 1.0
    """Height z, m (>= 0)."""
    t_ramp: float = 0.0
    """Duration of the smootherstep spin-up of the angular rate from 0 to ``omega``, s (>= 0)."""
    envelope_rate: float = 0.0
    """c of the envelope 1 - exp(-c t^3) scaling the offset from (cx, cy, 0), s^-3 (>= 0; 0: off)."""
    yaw: float = 0.0
    """Constant yaw, rad (unused with ``yaw_follows_velocity``)."""
    yaw_follows_velocity: bool = False
    """Yaw is the heading of travel along the circle, phase + sign(omega) pi/2."""

    def validate(self) -> None:
        check_positive(self, "radius")
        check_nonneg(self, "height", "t_ramp", "envelope_rate")


@dataclass(frozen=True)
class Figure8Params(Params):
    """Lissajous figure eight x = A sin(phi), y = (A/2) sin(2 phi) about a centre at constant height."""

    kind: Literal["figure8"] = "figure8"
    """Tag of this kind of reference."""
    center: tuple[float, float] = (0.0, 0.0)
    """Centre (x, y), m."""
    amplitude: float = 1.0
    """A: half width along x, m (> 0); the half width along y is A/2."""
    omega: float = 1.0
    """Angular rate of the phase after the spin-up, rad/s (signed)."""
    height: float = 1.0
    """Height z, m (>= 0)."""
    t_ramp: float = 0.0
    """Duration of the smootherstep spin-up of the phase rate from 0 to ``omega``, s (>= 0)."""
    envelope_rate: float = 0.0
    """c of the envelope 1 - exp(-c t^3) scaling the offset from (cx, cy, 0), s^-3 (>= 0; 0: off)."""
    yaw: float = 0.0
    """Constant yaw, rad."""

    def validate(self) -> None:
        check_positive(self, "amplitude")
        check_nonneg(self, "height", "t_ramp", "envelope_rate")


ReferenceParams = PaperParams | TakeoffLandParams | HoverParams | CircleParams | Figure8Params
"""Any kind of reference parameters; the field ``kind`` tells which."""

REFERENCE_KINDS: dict[str, type] = {
    "paper": PaperParams,
    "takeoff_land": TakeoffLandParams,
    "hover": HoverParams,
    "circle": CircleParams,
    "figure8": Figure8Params,
}
"""The parameter class of each ``kind``."""


def reference_from_mapping(data: Mapping[str, Any]) -> ReferenceParams:
    """Build the reference parameters of the kind named by ``data["kind"]`` (a YAML mapping).

    Missing or unknown kinds, unknown keys, wrong types and invalid values raise
    :class:`ParameterError` naming the key.
    """
    if not isinstance(data, Mapping):
        raise ParameterError("", f"must be a mapping, got {type(data).__name__}")
    known = ", ".join(REFERENCE_KINDS)
    if "kind" not in data:
        raise ParameterError("kind", f"missing (known kinds: {known})")
    kind = data["kind"]
    cls = REFERENCE_KINDS.get(kind) if isinstance(kind, str) else None
    if cls is None:
        raise ParameterError("kind", f"unknown kind {kind!r} (known kinds: {known})")
    return from_mapping(cls, data)


# --------------------------------------------------------------------------------------------
# Building blocks: each returns the value and its first four time derivatives
# --------------------------------------------------------------------------------------------

_Derivs = tuple[float, float, float, float, float]
_ONE: _Derivs = (1.0, 0.0, 0.0, 0.0, 0.0)


def smootherstep(tau: float) -> _Derivs:
    """s(tau) = tau^5 (126 - 420 tau + 540 tau^2 - 315 tau^3 + 70 tau^4) and ds/dtau .. d^4s/dtau^4.

    With q = tau (1 - tau): s' = 630 q^4, s'' = 2520 q^3 (1 - 2 tau), s''' = 2520 q^2 (3 - 14 q),
    s'''' = 15120 q (1 - 2 tau) (1 - 7 q). s(0) = 0, s(1) = 1, derivatives 1..4 zero at both ends.
    ``tau`` is clamped to [0, 1].
    """
    if tau <= 0.0:
        return (0.0, 0.0, 0.0, 0.0, 0.0)
    if tau >= 1.0:
        return (1.0, 0.0, 0.0, 0.0, 0.0)
    q = tau * (1.0 - tau)
    dq = 1.0 - 2.0 * tau
    q2 = q * q
    s0 = tau**5 * (126.0 + tau * (-420.0 + tau * (540.0 + tau * (-315.0 + 70.0 * tau))))
    return (
        s0,
        630.0 * q2 * q2,
        2520.0 * q2 * q * dq,
        2520.0 * q2 * (3.0 - 14.0 * q),
        15120.0 * q * dq * (1.0 - 7.0 * q),
    )


def _smooth_move(t: float, t0: float, duration: float, a: float, b: float) -> _Derivs:
    """Scalar move from a (t <= t0) to b (t >= t0 + duration) along the smootherstep, derivatives in t."""
    s = smootherstep((t - t0) / duration)
    d = b - a
    k1 = d / duration
    k2 = k1 / duration
    k3 = k2 / duration
    k4 = k3 / duration
    return (a + d * s[0], k1 * s[1], k2 * s[2], k3 * s[3], k4 * s[4])


_ZERO5: _Derivs = (0.0, 0.0, 0.0, 0.0, 0.0)


def _envelope(c: float, t: float) -> _Derivs:
    """E(t) = 1 - exp(-u), u = c t^3, and its first four derivatives.

    d^n/dt^n exp(-u) = P_n exp(-u) with P_1 = -u', P_2 = u'^2 - u'', P_3 = -u''' + 3 u' u'' - u'^3,
    P_4 = 3 u''^2 + 4 u' u''' - 6 u'^2 u'' + u'^4 (u'''' = 0), so E^(n) = -P_n exp(-u).
    """
    u = c * t * t * t
    if u > _EXP_CUTOFF:
        return _ONE
    e = math.exp(-u)
    u1 = 3.0 * c * t * t
    u2 = 6.0 * c * t
    u3 = 6.0 * c
    u1s = u1 * u1
    e1 = u1 * e
    e2 = (u2 - u1s) * e
    e3 = (u3 - 3.0 * u1 * u2 + u1s * u1) * e
    e4 = -(3.0 * u2 * u2 + 4.0 * u1 * u3 - 6.0 * u1s * u2 + u1s * u1s) * e
    return (-math.expm1(-u), e1, e2, e3, e4)


def _leibniz(f: _Derivs, g: _Derivs) -> _Derivs:
    """Derivatives 0..4 of the product f g (Leibniz rule)."""
    f0, f1, f2, f3, f4 = f
    g0, g1, g2, g3, g4 = g
    return (
        f0 * g0,
        f0 * g1 + f1 * g0,
        f0 * g2 + 2.0 * f1 * g1 + f2 * g0,
        f0 * g3 + 3.0 * (f1 * g2 + f2 * g1) + f3 * g0,
        f0 * g4 + 4.0 * (f1 * g3 + f3 * g1) + 6.0 * f2 * g2 + f4 * g0,
    )


def _compose(g: _Derivs, p: _Derivs) -> _Derivs:
    """Derivatives 0..4 of g(p(t)) given g^(k) at p(t) and p^(k)(t) (Faa di Bruno)."""
    g0, g1, g2, g3, g4 = g
    _, p1, p2, p3, p4 = p
    p1s = p1 * p1
    return (
        g0,
        g1 * p1,
        g2 * p1s + g1 * p2,
        g3 * p1s * p1 + 3.0 * g2 * p1 * p2 + g1 * p3,
        g4 * p1s * p1s + 6.0 * g3 * p1s * p2 + g2 * (3.0 * p2 * p2 + 4.0 * p1 * p3) + g1 * p4,
    )


def _sin_chain(amp: float, k: float, p: _Derivs) -> _Derivs:
    """Derivatives of amp sin(k p(t))."""
    s = math.sin(k * p[0])
    c = math.cos(k * p[0])
    k2 = k * k
    return _compose((amp * s, amp * k * c, -amp * k2 * s, -amp * k2 * k * c, amp * k2 * k2 * s), p)


def _cos_chain(amp: float, k: float, p: _Derivs) -> _Derivs:
    """Derivatives of amp cos(k p(t))."""
    s = math.sin(k * p[0])
    c = math.cos(k * p[0])
    k2 = k * k
    return _compose((amp * c, -amp * k * s, -amp * k2 * c, amp * k2 * k * s, amp * k2 * k2 * c), p)


def _spin_phase(t: float, omega: float, t_ramp: float, phase0: float) -> _Derivs:
    """Phase whose rate rises as omega s(t / t_ramp) (smootherstep) and then stays omega.

    Integral of s over [0, tau]: S(tau) = tau^6 (21 - 60 tau + 67.5 tau^2 - 35 tau^3 + 7 tau^4),
    S(1) = 1/2, so after the ramp the phase is phase0 + omega (t - t_ramp / 2).
    """
    if t >= t_ramp:
        return (phase0 + omega * (t - 0.5 * t_ramp), omega, 0.0, 0.0, 0.0)
    tau = t / t_ramp
    s = smootherstep(tau)
    big_s = tau**6 * (21.0 + tau * (-60.0 + tau * (67.5 + tau * (-35.0 + 7.0 * tau))))
    k = omega / t_ramp
    return (
        phase0 + omega * t_ramp * big_s,
        omega * s[0],
        k * s[1],
        k / t_ramp * s[2],
        k / (t_ramp * t_ramp) * s[3],
    )


def _yaw_step(t: float, final: float, tau: float) -> tuple[float, float, float]:
    """final * P(t / tau) with P the unit-step response of 1/(s+1)^6, and its two derivatives.

    P(x) = 1 - e^-x sum_{k=0..5} x^k/k!, P'(x) = x^5 e^-x / 120, P''(x) = x^4 (5 - x) e^-x / 120.
    For x < 1 P is summed as the series e^-x sum_{k>=6} x^k / k! (no cancellation near 0).
    """
    x = t / tau
    if x > _EXP_CUTOFF:
        return (final, 0.0, 0.0)
    e = math.exp(-x)
    x4 = x * x * x * x
    if x < 1.0:
        term = x4 * x * x / 720.0
        total = term
        k = 7.0
        while term > 1e-17 * total:
            term *= x / k
            total += term
            k += 1.0
        p = e * total
    else:
        p = 1.0 - e * (1.0 + x * (1.0 + x / 2.0 * (1.0 + x / 3.0 * (1.0 + x / 4.0 * (1.0 + x / 5.0)))))
    d1 = x4 * x * e / 120.0
    d2 = x4 * (5.0 - x) * e / 120.0
    return (final * p, final * d1 / tau, final * d2 / (tau * tau))


def _check_time(t: float) -> None:
    if not t >= 0.0:
        raise ValueError(f"reference time must be >= 0 s, got {t!r}")


# --------------------------------------------------------------------------------------------
# References
# --------------------------------------------------------------------------------------------


class Reference:
    """A reference trajectory: :meth:`sample` gives the desired state at time t (s, t >= 0)."""

    params: Any
    t_end: float
    """Time after which the reference no longer moves, s (math.inf when it never settles exactly)."""

    def sample(self, t: float) -> RefSample:
        """The reference at ``t`` s after its start; ``t`` < 0 or NaN raises ValueError."""
        raise NotImplementedError


class PaperReference(Reference):
    """The ``paper`` kind (see the module docstring)."""

    def __init__(self, params: PaperParams) -> None:
        self.params = params
        self.t_end = math.inf
        self._a = params.amplitude
        self._w = params.omega
        self._c = params.rate
        self._h = params.height
        self._yf = params.yaw_final
        self._tau = params.yaw_tau
        self._tl = params.lateral_delay
        self._cl = params.lateral_rate if params.lateral_rate > 0.0 else params.rate
        self._same = self._tl == 0.0 and self._cl == self._c

    def sample(self, t: float) -> RefSample:
        _check_time(t)
        env = _envelope(self._c, t)
        tl = t - self._tl
        lat = env if self._same else (_envelope(self._cl, tl) if tl > 0.0 else _ZERO5)
        w = self._w
        a = self._a
        if tl < 0.0:
            tl = 0.0
        sn = math.sin(w * tl)
        cs = math.cos(w * tl)
        w2 = w * w
        aw = a * w
        aw2 = a * w2
        aw3 = aw2 * w
        aw4 = aw2 * w2
        x = _leibniz(lat, (a * sn, aw * cs, -aw2 * sn, -aw3 * cs, aw4 * sn))
        y = _leibniz(lat, (a * cs, -aw * sn, -aw2 * cs, aw3 * sn, aw4 * cs))
        h = self._h
        psi, dpsi, ddpsi = _yaw_step(t, self._yf, self._tau)
        return RefSample(
            (x[0], y[0], h * env[0]),
            (x[1], y[1], h * env[1]),
            (x[2], y[2], h * env[2]),
            (x[3], y[3], h * env[3]),
            (x[4], y[4], h * env[4]),
            wrap_angle(psi),
            dpsi,
            ddpsi,
        )


def _constant_z_sample(x: float, y: float, z: _Derivs, yaw: float) -> RefSample:
    return RefSample(
        (x, y, z[0]), (0.0, 0.0, z[1]), (0.0, 0.0, z[2]), (0.0, 0.0, z[3]), (0.0, 0.0, z[4]), yaw, 0.0, 0.0
    )


class TakeoffLandReference(Reference):
    """The ``takeoff_land`` kind (see the module docstring)."""

    def __init__(self, params: TakeoffLandParams) -> None:
        self.params = params
        p = params
        self._t1 = p.t_wait
        self._t2 = self._t1 + p.t_climb
        self._t3 = self._t2 + p.t_hover
        self._t4 = self._t3 + p.t_descend
        self.t_end = self._t4
        self._yaw = wrap_angle(p.yaw)

    @property
    def boundaries(self) -> tuple[float, float, float, float]:
        """Start of the climb, end of the climb, start of the descent, end of the descent, s."""
        return (self._t1, self._t2, self._t3, self._t4)

    def sample(self, t: float) -> RefSample:
        _check_time(t)
        p = self.params
        if t < self._t1:
            z = (0.0, 0.0, 0.0, 0.0, 0.0)
        elif t < self._t2:
            z = _smooth_move(t, self._t1, p.t_climb, 0.0, p.height)
        elif t < self._t3:
            z = (p.height, 0.0, 0.0, 0.0, 0.0)
        elif t < self._t4:
            z = _smooth_move(t, self._t3, p.t_descend, p.height, -p.land_below)
        else:
            z = (-p.land_below, 0.0, 0.0, 0.0, 0.0)
        return _constant_z_sample(p.x0, p.y0, z, self._yaw)


class HoverReference(Reference):
    """The ``hover`` kind (see the module docstring)."""

    def __init__(self, params: HoverParams) -> None:
        self.params = params
        self.t_end = params.t_ramp
        target = params.position
        self._target = target
        self._start = params.start if params.start is not None else (target[0], target[1], 0.0)
        self._yaw = wrap_angle(params.yaw)
        self._hold = RefSample(target, _ZERO3, _ZERO3, _ZERO3, _ZERO3, self._yaw, 0.0, 0.0)

    @property
    def start(self) -> Vec3:
        """Start point of the move, m."""
        return self._start

    def sample(self, t: float) -> RefSample:
        _check_time(t)
        t_ramp = self.params.t_ramp
        if t >= t_ramp:
            return self._hold
        s = smootherstep(t / t_ramp)
        a = self._start
        b = self._target
        d = (b[0] - a[0], b[1] - a[1], b[2] - a[2])
        k1 = 1.0 / t_ramp
        k = (1.0, k1, k1 * k1, k1 * k1 * k1, k1 * k1 * k1 * k1)

        def vec(n: int) -> Vec3:
            f = k[n] * s[n]
            return (d[0] * f, d[1] * f, d[2] * f)

        pos = (a[0] + d[0] * s[0], a[1] + d[1] * s[0], a[2] + d[2] * s[0])
        return RefSample(pos, vec(1), vec(2), vec(3), vec(4), self._yaw, 0.0, 0.0)


def _planar_sample(
    cx: float,
    cy: float,
    dx: _Derivs,
    dy: _Derivs,
    height: float,
    c: float,
    t: float,
    yaw: float,
    yaw_rate: float,
    yaw_acc: float,
) -> RefSample:
    """(cx, cy, 0) + E(t) (dx, dy, height), with E = 1 when c = 0."""
    if c > 0.0:
        env = _envelope(c, t)
        dx = _leibniz(env, dx)
        dy = _leibniz(env, dy)
        dz = (height * env[0], height * env[1], height * env[2], height * env[3], height * env[4])
    else:
        dz = (height, 0.0, 0.0, 0.0, 0.0)
    return RefSample(
        (cx + dx[0], cy + dy[0], dz[0]),
        (dx[1], dy[1], dz[1]),
        (dx[2], dy[2], dz[2]),
        (dx[3], dy[3], dz[3]),
        (dx[4], dy[4], dz[4]),
        yaw,
        yaw_rate,
        yaw_acc,
    )


class CircleReference(Reference):
    """The ``circle`` kind (see the module docstring)."""

    def __init__(self, params: CircleParams) -> None:
        self.params = params
        self.t_end = math.inf
        self._yaw = wrap_angle(params.yaw)
        self._heading_offset = math.copysign(0.5 * math.pi, params.omega)

    def sample(self, t: float) -> RefSample:
        _check_time(t)
        p = self.params
        ph = _spin_phase(t, p.omega, p.t_ramp, p.phase0)
        dx = _cos_chain(p.radius, 1.0, ph)
        dy = _sin_chain(p.radius, 1.0, ph)
        if p.yaw_follows_velocity:
            yaw, yaw_rate, yaw_acc = wrap_angle(ph[0] + self._heading_offset), ph[1], ph[2]
        else:
            yaw, yaw_rate, yaw_acc = self._yaw, 0.0, 0.0
        return _planar_sample(
            p.center[0], p.center[1], dx, dy, p.height, p.envelope_rate, t, yaw, yaw_rate, yaw_acc
        )


class Figure8Reference(Reference):
    """The ``figure8`` kind (see the module docstring)."""

    def __init__(self, params: Figure8Params) -> None:
        self.params = params
        self.t_end = math.inf
        self._yaw = wrap_angle(params.yaw)

    def sample(self, t: float) -> RefSample:
        _check_time(t)
        p = self.params
        ph = _spin_phase(t, p.omega, p.t_ramp, 0.0)
        dx = _sin_chain(p.amplitude, 1.0, ph)
        dy = _sin_chain(0.5 * p.amplitude, 2.0, ph)
        return _planar_sample(
            p.center[0], p.center[1], dx, dy, p.height, p.envelope_rate, t, self._yaw, 0.0, 0.0
        )


_REFERENCE_CLASSES: dict[type, type] = {
    PaperParams: PaperReference,
    TakeoffLandParams: TakeoffLandReference,
    HoverParams: HoverReference,
    CircleParams: CircleReference,
    Figure8Params: Figure8Reference,
}


def make_reference(params: ReferenceParams) -> Reference:
    """The :class:`Reference` sampler for ``params`` (any of the reference parameter classes)."""
    cls = _REFERENCE_CLASSES.get(type(params))
    if cls is None:
        raise TypeError(f"not reference parameters: {type(params).__name__}")
    return cls(params)


# --------------------------------------------------------------------------------------------
# What a reference demands of the vehicle
# --------------------------------------------------------------------------------------------


def demands(ref: Reference, t_end: float, dt: float, mass: float = 5.0, g: float = 9.81) -> dict[str, float]:
    """Peaks of what ``ref`` asks for, sampled at t = 0, dt, 2 dt, ... up to ``t_end`` (s).

    The tilt and thrust are those a point mass must produce to follow the acceleration exactly
    (no drag, no disturbance): thrust vector f = m (a + g e3), tilt = atan2(|a_xy|, a_z + g).
    ``mass`` in kg (for the thrust in newtons), ``g`` in m/s^2. Returns (units in the key names):

    - ``peak_speed_mps``, ``peak_horizontal_acceleration_mps2``, ``peak_acceleration_mps2`` (3-D),
      ``peak_jerk_mps3``, ``peak_snap_mps4``, ``peak_yaw_rate_radps``;
    - ``peak_tilt_rad``, ``peak_tilt_deg``; ``peak_thrust_to_weight`` = max |a + g e3| / g,
      ``min_thrust_to_weight``, ``peak_thrust_n`` = mass g peak_thrust_to_weight;
    - ``t_peak_horizontal_acceleration_s``: when the peak lateral acceleration occurs.
    """
    if not (dt > 0.0 and math.isfinite(dt)):
        raise ValueError(f"dt must be a positive finite number of seconds, got {dt!r}")
    if not (t_end >= 0.0 and math.isfinite(t_end)):
        raise ValueError(f"t_end must be a finite time >= 0 s, got {t_end!r}")
    if not (mass > 0.0 and g > 0.0):
        raise ValueError(f"mass and g must be > 0, got {mass!r}, {g!r}")
    n = math.floor(t_end / dt + 1e-9)
    peak_v = peak_axy = peak_a = peak_j = peak_s = peak_r = peak_tilt = peak_tw = 0.0
    min_tw = math.inf
    t_axy = 0.0
    for i in range(n + 1):
        t = i * dt
        s = ref.sample(t)
        vx, vy, vz = s.velocity
        ax, ay, az = s.acceleration
        axy = math.hypot(ax, ay)
        fz = az + g
        tw = math.hypot(axy, fz) / g
        peak_v = max(peak_v, math.sqrt(vx * vx + vy * vy + vz * vz))
        if axy > peak_axy:
            peak_axy, t_axy = axy, t
        peak_a = max(peak_a, math.hypot(axy, az))
        peak_j = max(peak_j, math.hypot(*s.jerk))
        peak_s = max(peak_s, math.hypot(*s.snap))
        peak_r = max(peak_r, abs(s.yaw_rate))
        peak_tilt = max(peak_tilt, math.atan2(axy, fz))
        peak_tw = max(peak_tw, tw)
        min_tw = min(min_tw, tw)
    return {
        "peak_speed_mps": peak_v,
        "peak_horizontal_acceleration_mps2": peak_axy,
        "t_peak_horizontal_acceleration_s": t_axy,
        "peak_acceleration_mps2": peak_a,
        "peak_jerk_mps3": peak_j,
        "peak_snap_mps4": peak_s,
        "peak_yaw_rate_radps": peak_r,
        "peak_tilt_rad": peak_tilt,
        "peak_tilt_deg": math.degrees(peak_tilt),
        "peak_thrust_to_weight": peak_tw,
        "min_thrust_to_weight": min_tw,
        "peak_thrust_n": mass * g * peak_tw,
    }
