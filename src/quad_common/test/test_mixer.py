"""Tests of the "+" mixer: exact inverse, hover, signs, rotor geometry, and the prioritised
saturation (thrust and roll/pitch before yaw, never more yaw than asked).

That these signs give positive roll, pitch and yaw accelerations of the plant is checked in
quad_dynamics/test/test_plant.py (quad_common cannot depend on quad_dynamics)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quad_common.mixer import SPIN, Mixer, wrench_from_speeds
from quad_common.vehicle import VehicleParams

SEED = 7321
VEH = VehicleParams()  # the paper's: m 5, d 0.2, alpha 3.5e-5, alpha_d 3.2e-3
LIMITED = VehicleParams(min_rotor_speed=100.0, max_rotor_speed=1500.0)


def wrench(speeds: tuple[float, ...], v: VehicleParams = VEH) -> np.ndarray:
    return np.array(wrench_from_speeds(*speeds, v.arm_length, v.lift_coefficient, v.drag_torque_coefficient))


def squares(u: np.ndarray, v: VehicleParams = VEH) -> np.ndarray:
    """The exact (signed) squared speeds of a wrench, by solving the 4x4 linear system."""
    a, d, ad = v.lift_coefficient, v.arm_length, v.drag_torque_coefficient
    m = np.array([[a, a, a, a], [0, -d * a, 0, d * a], [-d * a, 0, d * a, 0], [ad, -ad, ad, -ad]])
    return np.linalg.solve(m, u)


def scale_of(u: np.ndarray, v: VehicleParams = VEH) -> np.ndarray:
    """Per-component size of the rotor contributions: the natural scale of round-off."""
    s = np.abs(squares(u, v)).sum()
    return (
        np.array(
            [
                v.lift_coefficient,
                v.arm_length * v.lift_coefficient,
                v.arm_length * v.lift_coefficient,
                v.drag_torque_coefficient,
            ]
        )
        * s
    )


def random_wrenches(rng: np.random.Generator, n: int) -> np.ndarray:
    """Thrust 0..150 N, roll/pitch torques +-20 N m, yaw +-400 N m: many need negative squares."""
    return np.column_stack(
        [
            rng.uniform(0.0, 150.0, n),
            rng.uniform(-20.0, 20.0, n),
            rng.uniform(-20.0, 20.0, n),
            rng.uniform(-400.0, 400.0, n),
        ]
    )


# --------------------------------------------------------------------------------------------
# Without limits: the exact inverse
# --------------------------------------------------------------------------------------------


def test_round_trip_without_limits() -> None:
    mixer = Mixer(VEH, limits=False)
    rng = np.random.default_rng(SEED)
    negatives = 0
    for u in random_wrenches(rng, 2000):
        res = mixer.mix(*u)
        assert not res.saturated
        negatives += any(w < 0.0 for w in res.speeds)
        out = wrench(res.speeds)
        assert np.all(np.abs(out - u) <= 1e-9 * scale_of(u)), (u, out)
        # Signed squares equal the exact solution of the linear mixer.
        sq = np.array([w * abs(w) for w in res.speeds])
        np.testing.assert_allclose(sq, squares(u), rtol=1e-12, atol=1e-9 * np.abs(squares(u)).max())
    assert negatives > 200  # the sample did exercise negative squared speeds


def test_hover_speeds() -> None:
    for v in (VEH, VehicleParams(mass=1.3, lift_coefficient=8e-6, arm_length=0.17)):
        res = Mixer(v, limits=False).mix(v.mass * v.gravity, 0.0, 0.0, 0.0)
        expected = math.sqrt(v.mass * v.gravity / (4.0 * v.lift_coefficient))
        np.testing.assert_allclose(res.speeds, [expected] * 4, rtol=1e-14)
        assert v.hover_speed == pytest.approx(expected, rel=1e-14)
    # The paper's vehicle hovers at sqrt(5 * 9.81 / 1.4e-4) = 591.91 rad/s.
    assert VEH.hover_speed == pytest.approx(591.90974, abs=1e-5)


# --------------------------------------------------------------------------------------------
# Signs: each positive torque speeds up the expected rotors
# --------------------------------------------------------------------------------------------


def test_positive_roll_torque() -> None:
    mixer = Mixer(VEH, limits=False)
    w = mixer.mix(VEH.weight, 2.0, 0.0, 0.0).speeds
    assert w[3] > w[1]
    assert w[0] == pytest.approx(w[2], rel=1e-14)
    np.testing.assert_allclose(wrench(w), (VEH.weight, 2.0, 0.0, 0.0), rtol=1e-12, atol=1e-10)


def test_positive_pitch_torque() -> None:
    mixer = Mixer(VEH, limits=False)
    w = mixer.mix(VEH.weight, 0.0, 3.0, 0.0).speeds
    assert w[2] > w[0]
    assert w[1] == pytest.approx(w[3], rel=1e-14)
    np.testing.assert_allclose(wrench(w), (VEH.weight, 0.0, 3.0, 0.0), rtol=1e-12, atol=1e-10)


def test_positive_yaw_torque() -> None:
    mixer = Mixer(VEH, limits=False)
    w = mixer.mix(VEH.weight, 0.0, 0.0, 5.0).speeds
    assert w[0] > w[1] and w[2] > w[3]
    assert w[0] == pytest.approx(w[2], rel=1e-14) and w[1] == pytest.approx(w[3], rel=1e-14)
    np.testing.assert_allclose(wrench(w), (VEH.weight, 0.0, 0.0, 5.0), rtol=1e-12, atol=1e-10)


def test_rotor_geometry_and_spin() -> None:
    # Rotors at +x, -y, -x, +y (FLU), thrust along body +z: sum r x F gives U2 and U3; each rotor's
    # drag reaction on the body is opposite its spin (SPIN = +1 counter-clockwise about +z).
    d, a, ad = VEH.arm_length, VEH.lift_coefficient, VEH.drag_torque_coefficient
    pos = np.array([[d, 0, 0], [0, -d, 0], [-d, 0, 0], [0, d, 0]], dtype=float)
    rng = np.random.default_rng(SEED + 1)
    for _ in range(200):
        w = rng.uniform(0.0, 1500.0, 4)
        tau = sum(np.cross(pos[i], [0.0, 0.0, a * w[i] ** 2]) for i in range(4))
        yaw = sum(-SPIN[i] * ad * w[i] ** 2 for i in range(4))
        u = wrench(tuple(w))
        assert u[0] == pytest.approx(a * np.sum(w**2), rel=1e-12)
        np.testing.assert_allclose(u[1:3], tau[:2], rtol=1e-12, atol=1e-12)
        assert abs(tau[2]) < 1e-12
        assert u[3] == pytest.approx(yaw, rel=1e-12, abs=1e-9)


# --------------------------------------------------------------------------------------------
# With limits: ranges and priorities
# --------------------------------------------------------------------------------------------


def test_limits_keep_speeds_in_range_and_never_add_yaw() -> None:
    mixer = Mixer(LIMITED, limits=True)
    lo, hi = LIMITED.min_rotor_speed, LIMITED.max_rotor_speed
    rng = np.random.default_rng(SEED + 2)
    u_all = random_wrenches(rng, 3000)
    u_all[:, 0] *= 2.5  # thrust up to 375 N > the 315 N max, and down to 0 < the 1.4 N min
    u_all[:, 3] *= 20.0  # yaw up to 8000 N m: the paper's alpha_d allows about 4000 at hover
    yaw_cut = 0
    for u in u_all:
        res = mixer.mix(*u)
        w = np.array(res.speeds)
        assert np.all(w >= lo * (1 - 1e-12)) and np.all(w <= hi * (1 + 1e-12)), (u, w)
        out = wrench(res.speeds, LIMITED)
        # Never a yaw torque larger than asked, nor of the other sign (up to round-off of the
        # squares, alpha_d * 4 w_max^2 * 1e-12).
        tol = 1e-12 * 4.0 * LIMITED.drag_torque_coefficient * hi**2
        assert abs(out[3]) <= abs(u[3]) + tol
        assert math.copysign(1.0, u[3]) * out[3] >= -tol
        yaw_cut += res.yaw_saturated
        if not res.saturated:
            assert np.all(np.abs(out - u) <= 1e-9 * scale_of(u, LIMITED))
        if not res.thrust_saturated and not res.roll_pitch_saturated:
            np.testing.assert_allclose(out[:3], u[:3], rtol=1e-9, atol=1e-9)
    assert yaw_cut > 300  # the sample did exercise the yaw cut


def test_yaw_gives_way_first() -> None:
    mixer = Mixer(LIMITED, limits=True)
    for sign in (1.0, -1.0):
        u = np.array([LIMITED.weight, 1.5, -2.0, sign * 6000.0])  # cannot fit: about 4300 N m can
        res = mixer.mix(*u)
        assert res.yaw_saturated and not res.thrust_saturated and not res.roll_pitch_saturated
        out = wrench(res.speeds, LIMITED)
        np.testing.assert_allclose(out[:3], u[:3], rtol=1e-12, atol=1e-10)
        assert 1000.0 < sign * out[3] < 6000.0
        # The yaw that is left is the most the range allows: a rotor sits at a limit.
        w = np.array(res.speeds)
        at_limit = np.minimum(np.abs(w - LIMITED.min_rotor_speed), np.abs(w - LIMITED.max_rotor_speed))
        assert at_limit.min() < 1e-9


def test_yaw_that_fits_is_kept() -> None:
    mixer = Mixer(LIMITED, limits=True)
    u = np.array([LIMITED.weight, 1.5, -2.0, 30.0])
    res = mixer.mix(*u)
    assert not res.saturated
    np.testing.assert_allclose(wrench(res.speeds, LIMITED), u, rtol=1e-12, atol=1e-10)


def test_roll_pitch_scaled_keeping_direction() -> None:
    mixer = Mixer(LIMITED, limits=True, priority="roll_pitch")
    d, a = LIMITED.arm_length, LIMITED.lift_coefficient
    smin, smax = LIMITED.min_rotor_speed**2, LIMITED.max_rotor_speed**2
    u = np.array([LIMITED.weight, 40.0, -25.0, 0.0])  # 40 N m > d alpha (smax - smin) = 15.7 N m
    res = mixer.mix(*u)
    assert res.roll_pitch_saturated
    out = wrench(res.speeds, LIMITED)
    assert out[1] / out[2] == pytest.approx(u[1] / u[2], rel=1e-12)
    # The larger torque is scaled to the full range, d alpha (w_max^2 - w_min^2).
    assert out[1] == pytest.approx(d * a * (smax - smin), rel=1e-12)
    assert abs(out[3]) < 1e-9
    w = np.array(res.speeds)
    assert np.all(w >= LIMITED.min_rotor_speed * (1 - 1e-12)) and np.all(
        w <= LIMITED.max_rotor_speed * (1 + 1e-12)
    )


def test_thrust_first_never_raises_the_collective() -> None:
    # Hover thrust with a roll/pitch demand that needs more room below the collective than the
    # w_min floor leaves: the collective stays what was asked, the torque is scaled down (its
    # direction kept) to 2 d alpha (t - w_min^2), t = U1 / (4 alpha), and a rotor sits at w_min.
    mixer = Mixer(LIMITED, limits=True)
    d, a = LIMITED.arm_length, LIMITED.lift_coefficient
    smin = LIMITED.min_rotor_speed**2
    for u in ([LIMITED.weight, 40.0, -25.0, 0.0], [2.0, -0.3, 0.1, 0.0]):
        res = mixer.mix(*u)
        assert res.roll_pitch_saturated and not res.thrust_saturated
        out = wrench(res.speeds, LIMITED)
        assert out[0] == pytest.approx(u[0], rel=1e-12)
        assert out[1] / out[2] == pytest.approx(u[1] / u[2], rel=1e-12)
        assert abs(out[1]) == pytest.approx(2.0 * d * a * (u[0] / (4.0 * a) - smin), rel=1e-9)
        assert min(res.speeds) == pytest.approx(LIMITED.min_rotor_speed, rel=1e-12)
        # airmode instead raises the collective above what was asked
        raised = wrench(Mixer(LIMITED, limits=True, priority="roll_pitch").mix(*u).speeds, LIMITED)
        assert raised[0] > u[0] * (1.0 + 1e-6)


def test_thrust_first_below_idle_gives_no_torque() -> None:
    # Less collective than 4 alpha w_min^2: every rotor at w_min, the collective clamped up to that
    # floor (counted as thrust saturation), no roll/pitch room at all.
    mixer = Mixer(LIMITED, limits=True)
    res = mixer.mix(0.5, 1.0, -1.0, 0.0)
    assert res.thrust_saturated and res.roll_pitch_saturated
    assert res.speeds == pytest.approx((LIMITED.min_rotor_speed,) * 4, rel=1e-12)


def test_unknown_priority_is_refused() -> None:
    with pytest.raises(ValueError, match="mixer priority must be one of thrust, roll_pitch, got 'air'"):
        Mixer(LIMITED, limits=True, priority="air")  # type: ignore[arg-type]


def test_thrust_clamped_inside_the_room_roll_pitch_leave() -> None:
    mixer = Mixer(LIMITED, limits=True)
    u = np.array([400.0, 5.0, 0.0, 0.0])  # more than 4 alpha w_max^2 = 315 N
    res = mixer.mix(*u)
    assert res.thrust_saturated and not res.roll_pitch_saturated and not res.yaw_saturated
    out = wrench(res.speeds, LIMITED)
    assert out[1] == pytest.approx(5.0, rel=1e-12)
    assert max(res.speeds) == pytest.approx(LIMITED.max_rotor_speed, rel=1e-12)
    assert out[0] < 400.0


def test_alpha_d_blow_up_of_naive_clipping_is_avoided() -> None:
    # Roll demand that needs a negative square on rotor 2 at hover thrust: naive clipping to 0
    # would leave a yaw torque of alpha_d (s1 + s3 - s4) of hundreds of N m.
    veh = VehicleParams(min_rotor_speed=0.0, max_rotor_speed=1500.0)
    u = (veh.weight, 15.0, 0.0, 0.0)
    exact = Mixer(veh, limits=False).mix(*u).speeds
    assert exact[1] < 0.0
    naive = tuple(max(w, 0.0) for w in exact)
    assert abs(wrench(naive, veh)[3]) > 100.0
    res = Mixer(veh, limits=True).mix(*u)
    assert abs(wrench(res.speeds, veh)[3]) < 1e-9
    assert not res.yaw_saturated


# --------------------------------------------------------------------------------------------
# The written-out mix against the textbook form (builtin abs/min/max), float for float
# --------------------------------------------------------------------------------------------


def textbook_mix(
    v: VehicleParams, limits: bool, u1: float, u2: float, u3: float, u4: float, priority: str = "thrust"
):
    """The mixer as the docstring states it, with abs, min and max (the form Mixer.mix unrolls)."""

    def ssqrt(s: float) -> float:
        return math.sqrt(s) if s >= 0.0 else -math.sqrt(-s)

    t = u1 * (1.0 / (4.0 * v.lift_coefficient))
    kr = 1.0 / (2.0 * v.arm_length * v.lift_coefficient)
    a, b = u2 * kr, u3 * kr
    c = u4 * (1.0 / (4.0 * v.drag_torque_coefficient))
    if not limits:
        return (ssqrt(t - b + c), ssqrt(t - a - c), ssqrt(t + b + c), ssqrt(t + a - c)), False, False, False
    smin, smax = v.min_rotor_speed**2, v.max_rotor_speed**2
    m = max(abs(a), abs(b))
    rp = ts = ys = False
    if 2.0 * m > smax - smin:
        scale = (smax - smin) / (2.0 * m)
        a, b, m, rp = a * scale, b * scale, 0.5 * (smax - smin), True
    lo, hi = smin + m, smax - m
    if t < lo and priority == "thrust":
        if t < smin:
            t, ts = smin, True
        if m > t - smin:
            scale = (t - smin) / m
            a, b, rp = a * scale, b * scale, True
    elif t < lo:
        t, ts = lo, True
    elif t > hi:
        t, ts = hi, True
    s1, s2, s3, s4 = t - b, t - a, t + b, t + a
    c_hi = min(smax - s1, smax - s3, s2 - smin, s4 - smin)
    c_lo = max(smin - s1, smin - s3, s2 - smax, s4 - smax)
    if c > c_hi:
        c, ys = c_hi, True
    elif c < c_lo:
        c, ys = c_lo, True
    w = tuple(math.sqrt(max(s, 0.0)) for s in (s1 + c, s2 - c, s3 + c, s4 - c))
    return w, ts, rp, ys


@pytest.mark.parametrize(("limits", "priority"), [(False, "thrust"), (True, "thrust"), (True, "roll_pitch")])
def test_mix_is_the_textbook_form_float_for_float(limits: bool, priority: str) -> None:
    rng = np.random.default_rng(SEED + limits)
    v = VehicleParams(
        inertia=(0.2, 0.3, 0.5), drag_torque_coefficient=5.6e-7, min_rotor_speed=100.0, max_rotor_speed=950.0
    )
    mixer = Mixer(v, limits, priority)  # type: ignore[arg-type]
    hover = v.weight
    flags = set()
    for i in range(3000):
        # from inside the envelope to far outside it, some exactly zero or signed-zero inputs
        k = 10.0 ** rng.uniform(-3, 1.5)
        u = [hover * rng.uniform(-0.5, 3.0), *(rng.normal(size=3) * k * (1.0, 1.0, 0.05))]
        if i % 50 == 0:
            u = [0.0, -0.0, 0.0, -0.0] if i % 100 == 0 else [hover, 0.0, -0.0, 0.0]
        elif i % 50 == 25:  # roll torque beyond the rotors' reach, no yaw asked
            u = [hover, 100.0 * rng.uniform(0.5, 1.0), 0.0, 0.0]
        got = mixer.mix(*u)
        want = textbook_mix(v, limits, *u, priority=priority)
        assert got.speeds == want[0]
        assert [math.copysign(1.0, w) for w in got.speeds] == [math.copysign(1.0, w) for w in want[0]]
        assert (got.thrust_saturated, got.roll_pitch_saturated, got.yaw_saturated) == want[1:]
        flags.add(want[1:])
    if limits and priority == "roll_pitch":  # every level exercised (roll/pitch saturated clamps thrust)
        levels = {(False, False, False), (True, False, False), (False, False, True), (True, True, False)}
        assert levels | {(True, True, True)} <= flags
    elif limits:  # thrust first: roll/pitch give way alone at the low end
        levels = {(False, False, False), (True, False, False), (False, False, True), (False, True, False)}
        assert levels <= flags
