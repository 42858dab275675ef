"""The "+" mixer: rotor speeds <-> collective thrust and body torques (one copy, used by both sides).

Layout in the body FLU frame (seen from above, x forward, y left)::

              1 (+x, front, CW)
                    |
    4 (+y, left, CCW) --+-- 2 (-y, right, CCW)
                    |
              3 (-x, rear, CW)

Rotors 1 and 3 spin clockwise seen from above (angular velocity along -z body), 2 and 4
counter-clockwise (+z). A rotor's drag reaction acts on the body opposite to its spin, so the
mixer of Bouabdallah (paper-notes) holds with these signs, each positive torque giving a
positive body acceleration about its axis:

    U1 = alpha (w1^2 + w2^2 + w3^2 + w4^2)          thrust along body +z, N
    U2 = d alpha (w4^2 - w2^2)                       roll torque about +x, N m
    U3 = d alpha (w3^2 - w1^2)                       pitch torque about +y, N m
    U4 = alpha_d (w1^2 - w2^2 + w3^2 - w4^2)         yaw torque about +z, N m

Rotor speeds are signed: ``w|w|`` replaces ``w^2`` so that, with limits off, any wrench is
reproduced exactly (the paper's model applies U directly; a negative "speed" is a rotor
producing negative thrust). With limits on, speeds stay in [w_min, w_max] >= 0.
The rotors' angular momentum about body z is ``I_r (-w1 + w2 - w3 + w4)``.
"""

from __future__ import annotations

import math
from typing import Literal, NamedTuple

from quad_common.kernels import kernel
from quad_common.vehicle import VehicleParams

__all__ = [
    "PRIORITIES",
    "SPIN",
    "MixResult",
    "Mixer",
    "MixerCoefficients",
    "Priority",
    "collective_range",
    "mix",
    "mixer_coefficients",
    "wrench_from_speeds",
]

Priority = Literal["thrust", "roll_pitch"]
"""Who gives way at the low end of the collective: ``thrust`` (the collective is never raised:
roll/pitch torque is scaled down to what it leaves, PX4's ``MC_AIRMODE`` 0) or ``roll_pitch``
(the collective is raised to make room for the torque, PX4's airmode)."""
PRIORITIES: tuple[str, ...] = ("thrust", "roll_pitch")

SPIN: tuple[float, float, float, float] = (-1.0, 1.0, -1.0, 1.0)
"""Spin direction of each rotor about body +z (+1 = counter-clockwise seen from above)."""


def wrench_from_speeds(
    w1: float, w2: float, w3: float, w4: float, arm: float, alpha: float, alpha_d: float
) -> tuple[float, float, float, float]:
    """(U1 N, U2 N m, U3 N m, U4 N m) produced by signed rotor speeds (rad/s)."""
    s1, s2, s3, s4 = w1 * abs(w1), w2 * abs(w2), w3 * abs(w3), w4 * abs(w4)
    return (
        alpha * (s1 + s2 + s3 + s4),
        arm * alpha * (s4 - s2),
        arm * alpha * (s3 - s1),
        alpha_d * (s1 - s2 + s3 - s4),
    )


def collective_range(vehicle: VehicleParams) -> tuple[float, float]:
    """(lowest, highest) collective thrust, N, the rotor limits of ``vehicle`` allow with no torque:
    4 alpha w_min^2 and 4 alpha w_max^2 (what a limited mixer clamps U1 to, whatever its priority)."""
    k = 4.0 * vehicle.lift_coefficient
    return k * vehicle.min_rotor_speed**2, k * vehicle.max_rotor_speed**2


class MixResult(NamedTuple):
    """Rotor speed commands (rad/s) and which priority level had to give way."""

    speeds: tuple[float, float, float, float]
    thrust_saturated: bool
    roll_pitch_saturated: bool
    yaw_saturated: bool

    @property
    def saturated(self) -> bool:
        """Any level saturated."""
        return self.thrust_saturated or self.roll_pitch_saturated or self.yaw_saturated


_new_tuple = tuple.__new__
"""Builds a NamedTuple from a tuple of its fields without the Python-level ``__new__``."""


class MixerCoefficients(NamedTuple):
    """What :func:`mix` needs of a nominal vehicle (public, frozen; :func:`mixer_coefficients`)."""

    kt: float
    """1 / (4 alpha), rad^2/s^2 per N."""
    kr: float
    """1 / (2 d alpha), rad^2/s^2 per N m."""
    ky: float
    """1 / (4 alpha_d) (0 without drag torque), rad^2/s^2 per N m."""
    limits: bool
    """Squared speeds kept in [smin, smax] by priorities."""
    smin: float
    """w_min^2, rad^2/s^2."""
    smax: float
    """w_max^2, rad^2/s^2."""
    thrust_first: bool
    """Priority ``thrust`` (else ``roll_pitch``)."""


def mixer_coefficients(
    vehicle: VehicleParams, limits: bool, priority: Priority = "thrust"
) -> MixerCoefficients:
    """The coefficients of the mixer of ``vehicle`` (ValueError naming an unknown ``priority``)."""
    if priority not in PRIORITIES:
        raise ValueError(f"mixer priority must be one of {', '.join(PRIORITIES)}, got {priority!r}")
    return MixerCoefficients(
        1.0 / (4.0 * vehicle.lift_coefficient),
        1.0 / (2.0 * vehicle.arm_length * vehicle.lift_coefficient),
        1.0 / (4.0 * vehicle.drag_torque_coefficient) if vehicle.drag_torque_coefficient > 0 else 0.0,
        limits,
        vehicle.min_rotor_speed**2,
        vehicle.max_rotor_speed**2,
        priority == "thrust",
    )


@kernel
def mix(
    mc: MixerCoefficients, u1: float, u2: float, u3: float, u4: float
) -> tuple[tuple[float, float, float, float], bool, bool, bool]:
    """(rotor speed commands rad/s, thrust saturated, roll/pitch saturated, yaw saturated) for
    thrust u1 (N) and torques u2, u3, u4 (N m); the fields of :class:`MixResult` (the class
    docstring of :class:`Mixer` says what gives way)."""
    t = u1 * mc.kt
    a = u2 * mc.kr
    b = u3 * mc.kr
    c = u4 * mc.ky
    if not mc.limits:
        s1, s2, s3, s4 = t - b + c, t - a - c, t + b + c, t + a - c
        return (
            (
                math.sqrt(s1) if s1 >= 0.0 else -math.sqrt(-s1),
                math.sqrt(s2) if s2 >= 0.0 else -math.sqrt(-s2),
                math.sqrt(s3) if s3 >= 0.0 else -math.sqrt(-s3),
                math.sqrt(s4) if s4 >= 0.0 else -math.sqrt(-s4),
            ),
            False,
            False,
            False,
        )
    smin, smax = mc.smin, mc.smax
    room = smax - smin
    # 1. roll/pitch: rotors 2, 4 get t -+ a, rotors 1, 3 get t -+ b.
    m = -a if a < 0.0 else a + 0.0  # |a| (x + 0.0 turns -0.0 into 0.0, as abs does)
    mb = -b if b < 0.0 else b + 0.0
    if mb > m:  # max(|a|, |b|)
        m = mb
    rp_sat = False
    thrust_sat = False
    if 2.0 * m > room:
        scale = room / (2.0 * m)
        a *= scale
        b *= scale
        m = 0.5 * room
        rp_sat = True
    # 2. collective thrust inside the room roll/pitch leave; with thrust first, roll/pitch
    # inside the room above w_min^2 the collective leaves.
    lo, hi = smin + m, smax - m
    if t < lo:
        if mc.thrust_first:
            if t < smin:
                t = smin
                thrust_sat = True
            room_lo = t - smin
            if m > room_lo:
                scale = room_lo / m
                a *= scale
                b *= scale
                rp_sat = True
        else:
            t = lo
            thrust_sat = True
    elif t > hi:
        t = hi
        thrust_sat = True
    s1 = t - b
    s2 = t - a
    s3 = t + b
    s4 = t + a
    # 3. yaw: +c on rotors 1, 3 and -c on 2, 4, cut to the common feasible interval
    # [max(smin - s1, smin - s3, s2 - smax, s4 - smax), min(smax - s1, smax - s3, s2 - smin, s4 - smin)],
    # taken through the larger and smaller of each pair (the subtractions are monotonic: same floats).
    if s1 >= s3:
        hi13, lo13 = s1, s3
    else:
        hi13, lo13 = s3, s1
    if s2 >= s4:
        hi24, lo24 = s2, s4
    else:
        hi24, lo24 = s4, s2
    c_hi = smax - hi13
    v = lo24 - smin
    if v < c_hi:
        c_hi = v
    c_lo = smin - lo13
    v = hi24 - smax
    if v > c_lo:
        c_lo = v
    yaw_sat = False
    if c > c_hi:
        c = c_hi
        yaw_sat = True
    elif c < c_lo:
        c = c_lo
        yaw_sat = True
    s1 += c
    s2 -= c
    s3 += c
    s4 -= c
    return (
        (
            math.sqrt(0.0 if s1 < 0.0 else s1),
            math.sqrt(0.0 if s2 < 0.0 else s2),
            math.sqrt(0.0 if s3 < 0.0 else s3),
            math.sqrt(0.0 if s4 < 0.0 else s4),
        ),
        thrust_sat,
        rp_sat,
        yaw_sat,
    )


class Mixer:
    """Inverse mixer of a nominal vehicle: wrench -> rotor speed commands.

    With ``limits=False`` the exact inverse (signed speeds). With ``limits=True`` the squared
    speeds are kept in [w_min^2, w_max^2] by priorities, then yaw is cut to what is left (this is
    what keeps the paper's huge alpha_d from turning a clipped rotor into a yaw torque of thousands
    of N m). Roll/pitch torque that does not fit the full range is scaled down, keeping its
    direction. Then the collective and roll/pitch share the range as ``priority`` says:

    - ``thrust`` (the default): the collective is clamped to [w_min^2, w_max^2] and never raised;
      at the low end the roll/pitch torque is scaled down to the room above w_min^2 the collective
      leaves; at the high end the collective is lowered to make room for it. A collective the
      position loop did not ask for never lifts the vehicle.
    - ``roll_pitch`` ("airmode"): the collective is shifted up or down to make room for the torque.
      At low commanded thrust (a light vehicle, an updraft) it adds thrust nobody asked for.
    """

    __slots__ = ("coefficients",)

    def __init__(self, vehicle: VehicleParams, limits: bool, priority: Priority = "thrust") -> None:
        self.coefficients = mixer_coefficients(vehicle, limits, priority)

    def mix(self, u1: float, u2: float, u3: float, u4: float) -> MixResult:
        """Rotor speed commands for thrust u1 (N) and torques u2, u3, u4 (N m) (:func:`mix`)."""
        return _new_tuple(MixResult, mix(self.coefficients, u1, u2, u3, u4))
