"""Tests of the reference trajectories: derivatives against finite differences, closed forms,
the paper's yaw filter against scipy, boundary behaviour, the wire form and the loader."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy import signal

from quad_common.frames import euler_from_quat, quat_from_euler, wrap_angle
from quad_common.params import ParameterError, to_mapping
from quad_common.wire import ReferencePoint
from quad_reference.trajectories import (
    REFERENCE_KINDS,
    CircleParams,
    Figure8Params,
    HoverParams,
    PaperParams,
    Reference,
    RefSample,
    TakeoffLandParams,
    demands,
    make_reference,
    reference_from_mapping,
    smootherstep,
    to_wire,
)

H = 1e-5  # finite-difference step, s
RTOL = 1e-6  # tolerance relative to the peak magnitude of the derivative being checked

# --------------------------------------------------------------------------------------------
# Finite-difference checker
# --------------------------------------------------------------------------------------------

_POS_CHAIN = ("position", "velocity", "acceleration", "jerk", "snap")
_YAW_CHAIN = ("yaw", "yaw_rate", "yaw_acceleration")


def _scales(ref: Reference, t_max: float) -> dict[str, float]:
    """Peak magnitude of each derivative over a dense grid (normalises the FD errors)."""
    out = dict.fromkeys(_POS_CHAIN[1:] + _YAW_CHAIN[1:], 0.0)
    for t in np.linspace(0.0, t_max, 4001):
        s = ref.sample(float(t))
        for name in out:
            v = getattr(s, name)
            out[name] = max(out[name], float(np.max(np.abs(v))))
    return {k: max(v, 1e-9) for k, v in out.items()}


def _fd_errors(ref: Reference, t: float, scales: dict[str, float], h: float = H) -> dict[str, float]:
    """For each derivative d_k+1: |centred FD of d_k - d_k+1|_inf / scale(d_k+1) at time t."""
    lo = ref.sample(t - h)
    mid = ref.sample(t)
    hi = ref.sample(t + h)
    errs = {}
    for lower, upper in itertools.pairwise(_POS_CHAIN):
        fd = (np.array(getattr(hi, lower)) - np.array(getattr(lo, lower))) / (2.0 * h)
        errs[upper] = float(np.max(np.abs(fd - np.array(getattr(mid, upper))))) / scales[upper]
    fd = wrap_angle(hi.yaw - lo.yaw) / (2.0 * h)
    errs["yaw_rate"] = abs(fd - mid.yaw_rate) / scales["yaw_rate"]
    fd = (hi.yaw_rate - lo.yaw_rate) / (2.0 * h)
    errs["yaw_acceleration"] = abs(fd - mid.yaw_acceleration) / scales["yaw_acceleration"]
    return errs


def _times(
    t_max: float, boundaries: tuple[float, ...] = (), n_random: int = 150, seed: int = 7
) -> list[float]:
    """Times near 0, on both sides of each boundary (stencil inside one piece) and random ones."""
    rng = np.random.default_rng(seed)
    ts = [2 * H, 1e-4, 1e-3, 1e-2, 0.05, 0.1, 0.3]
    for b in boundaries:
        ts += [b - 2 * H, b + 2 * H, b - 1e-3, b + 1e-3]
    ts += [float(x) for x in rng.uniform(2 * H, t_max, n_random)]
    return [t for t in ts if t >= 2 * H]


CASES = {
    "paper": (PaperParams(), 20.0, ()),
    "paper_feasible": (PaperParams(omega=1.0, yaw_final=-2.0, yaw_tau=0.5), 20.0, ()),
    "paper_late_circle": (PaperParams(omega=1.0, lateral_delay=2.0, lateral_rate=1.0), 20.0, (2.0,)),
    "takeoff_land": (
        TakeoffLandParams(
            x0=0.3,
            y0=-0.2,
            t_wait=1.0,
            height=1.5,
            t_climb=3.0,
            t_hover=2.0,
            t_descend=2.5,
            land_below=0.05,
            yaw=0.4,
        ),
        10.0,
        (1.0, 4.0, 6.0, 8.5),
    ),
    "takeoff_land_fast": (
        TakeoffLandParams(t_wait=0.0, t_climb=0.5, t_hover=0.0, t_descend=0.7),
        2.0,
        (0.5, 1.2),
    ),
    "hover_ramp": (
        HoverParams(position=(1.0, -2.0, 1.2), yaw=-0.7, start=(0.5, 0.0, 0.1), t_ramp=1.5),
        3.0,
        (1.5,),
    ),
    "hover_step": (HoverParams(position=(1.0, 2.0, 1.0), t_ramp=0.0), 2.0, ()),
    "circle_plain": (
        CircleParams(
            center=(1.0, 2.0), radius=1.5, omega=2.0, phase0=0.3, height=1.2, yaw_follows_velocity=True
        ),
        10.0,
        (),
    ),
    "circle_spinup": (
        CircleParams(radius=0.8, omega=-3.0, t_ramp=2.0, yaw_follows_velocity=True),
        8.0,
        (2.0,),
    ),
    "circle_envelope": (
        CircleParams(radius=1.0, omega=4.0, t_ramp=1.0, envelope_rate=2.0, yaw=1.0),
        6.0,
        (1.0,),
    ),
    "figure8_plain": (
        Figure8Params(center=(-1.0, 0.5), amplitude=2.0, omega=1.5, height=2.0, yaw=3.0),
        10.0,
        (),
    ),
    "figure8_spin_env": (Figure8Params(amplitude=1.0, omega=2.0, t_ramp=1.5, envelope_rate=3.0), 8.0, (1.5,)),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_every_derivative_is_the_finite_difference_of_the_one_below(name: str) -> None:
    params, t_max, boundaries = CASES[name]
    ref = make_reference(params)
    scales = _scales(ref, t_max)
    worst = dict.fromkeys(scales, 0.0)
    for t in _times(t_max, boundaries):
        for k, e in _fd_errors(ref, t, scales).items():
            worst[k] = max(worst[k], e)
    assert max(worst.values()) < RTOL, worst


class _Scaled(Reference):
    """A reference with one derivative multiplied by a factor (to prove the checker catches it)."""

    def __init__(self, inner: Reference, field: str, factor: float) -> None:
        self.inner, self.field, self.factor = inner, field, factor

    def sample(self, t: float) -> RefSample:
        s = self.inner.sample(t)
        v = getattr(s, self.field)
        v = tuple(self.factor * x for x in v) if isinstance(v, tuple) else self.factor * v
        return s._replace(**{self.field: v})


_DETECT_CASES = ("paper", "takeoff_land", "circle_spinup", "figure8_spin_env")
_CONSTANT_YAW = ("takeoff_land", "figure8_spin_env")
"""Cases whose yaw never moves: a scaled yaw derivative is still zero, nothing to detect."""


def test_the_cases_left_out_of_the_yaw_detection_have_a_constant_yaw() -> None:
    for name in _CONSTANT_YAW:
        params, t_max, _ = CASES[name]
        scales = _scales(make_reference(params), t_max)
        assert scales["yaw_rate"] <= 1e-9 and scales["yaw_acceleration"] <= 1e-9, name


@pytest.mark.parametrize(
    ("name", "field"),
    [
        (name, field)
        for name in _DETECT_CASES
        for field in _POS_CHAIN[1:] + _YAW_CHAIN[1:]
        if not (field.startswith("yaw") and name in _CONSTANT_YAW)
    ],
)
def test_checker_detects_a_derivative_off_by_one_part_in_ten_thousand(name: str, field: str) -> None:
    params, t_max, boundaries = CASES[name]
    inner = make_reference(params)
    scales = _scales(inner, t_max)
    bad = _Scaled(inner, field, 1.0 + 1e-4)
    worst = max(_fd_errors(bad, t, scales)[field] for t in _times(t_max, boundaries))
    assert worst > 10 * RTOL


@pytest.mark.parametrize(
    "name",
    [
        "takeoff_land",
        "takeoff_land_fast",
        "hover_ramp",
        "circle_spinup",
        "circle_envelope",
        "figure8_spin_env",
    ],
)
def test_all_derivatives_are_continuous_across_segment_boundaries(name: str) -> None:
    params, t_max, boundaries = CASES[name]
    ref = make_reference(params)
    scales = _scales(ref, t_max)
    scales["position"] = 1.0
    d = 1e-9
    for b in boundaries:
        lo, hi = ref.sample(b - d), ref.sample(b + d)
        for name_ in _POS_CHAIN:
            jump = np.max(np.abs(np.array(getattr(hi, name_)) - np.array(getattr(lo, name_))))
            assert jump < 1e-6 * scales[name_], (b, name_, jump)


def test_smootherstep_closed_form_and_end_conditions() -> None:
    for tau in np.linspace(0.0, 1.0, 41):
        tau = float(tau)
        s = smootherstep(tau)
        exact = 126 * tau**5 - 420 * tau**6 + 540 * tau**7 - 315 * tau**8 + 70 * tau**9
        assert s[0] == pytest.approx(exact, abs=1e-13)
        assert s[1] == pytest.approx(630 * tau**4 * (1 - tau) ** 4, abs=1e-12)
    assert smootherstep(0.0) == (0.0, 0.0, 0.0, 0.0, 0.0)
    assert smootherstep(1.0) == (1.0, 0.0, 0.0, 0.0, 0.0)
    assert smootherstep(0.5)[0] == pytest.approx(0.5, abs=1e-15)
    # inside, derivative k vanishes at both ends like eps^(5-k) (a fifth-order zero of s - s(end))
    for eps in (1e-3, 1e-4):
        for tau in (eps, 1 - eps):
            for k, v in enumerate(smootherstep(tau)[1:], start=1):
                assert abs(v) <= 2e4 * eps ** (5 - k), (tau, k, v)


# --------------------------------------------------------------------------------------------
# The paper reference
# --------------------------------------------------------------------------------------------


def test_paper_position_matches_the_printed_formula() -> None:
    ref = make_reference(PaperParams())
    for t in np.linspace(0.0, 20.0, 301):
        t = float(t)
        env = 1.0 - math.exp(-5.0 * t**3)
        s = ref.sample(t)
        assert s.position == pytest.approx((env * math.sin(10 * t), env * math.cos(10 * t), env), abs=1e-14)


def test_paper_circle_starts_late_and_opens_at_its_own_rate() -> None:
    """lateral_delay t_l, lateral_rate c_l: x = A E_l(t - t_l) sin(w (t - t_l)), y likewise with cos,
    zero before t_l; z and yaw as printed."""
    ref = make_reference(PaperParams(omega=1.0, lateral_delay=2.0, lateral_rate=1.0))
    printed = make_reference(PaperParams(omega=1.0))
    for t in np.linspace(0.0, 20.0, 401):
        t = float(t)
        s, p = ref.sample(t), printed.sample(t)
        tl = max(t - 2.0, 0.0)
        env = 1.0 - math.exp(-1.0 * tl**3)
        assert s.position[:2] == pytest.approx((env * math.sin(tl), env * math.cos(tl)), abs=1e-14)
        assert (s.position[2], s.velocity[2], s.yaw, s.yaw_rate) == (
            p.position[2], p.velocity[2], p.yaw, p.yaw_rate
        )  # fmt: skip
        if t <= 2.0:
            assert s.velocity[:2] == (0.0, 0.0) and s.acceleration[:2] == (0.0, 0.0)
    assert make_reference(PaperParams(lateral_rate=5.0)).sample(0.7) == make_reference(PaperParams()).sample(
        0.7
    )


def test_paper_initial_state_closed_form() -> None:
    p = PaperParams()
    s = make_reference(p).sample(0.0)
    assert s.position == (0.0, 0.0, 0.0)
    assert s.velocity == (0.0, 0.0, 0.0)
    assert s.acceleration == (0.0, 0.0, 0.0)
    # E = c t^3 + O(t^6): E'''(0) = 6c, E''''(0) = 0, so x'''' = 4 E''' w A, y''' = z''' = 6 c
    assert s.jerk == pytest.approx((0.0, 6 * p.rate * p.amplitude, 6 * p.rate * p.height), abs=1e-12)
    assert s.snap == pytest.approx((24 * p.rate * p.omega * p.amplitude, 0.0, 0.0), abs=1e-12)
    assert (s.yaw, s.yaw_rate, s.yaw_acceleration) == (0.0, 0.0, 0.0)


def _step_1_over_s_plus_1_pow6(tau: float, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    den = np.poly1d([tau, 1.0]) ** 6
    sys = signal.lti([1.0], den.coeffs)
    _, y = signal.step(sys, T=times)
    _, g = signal.impulse(sys, T=times)
    return y, g


@pytest.mark.parametrize(("yaw_final", "tau"), [(1.0, 1.0), (2.5, 1.0), (-0.8, 0.4)])
def test_paper_yaw_is_the_step_response_of_the_sixth_order_filter(yaw_final: float, tau: float) -> None:
    times = np.linspace(0.0, 20.0 * tau, 801)
    step, impulse = _step_1_over_s_plus_1_pow6(tau, times)
    ref = make_reference(PaperParams(yaw_final=yaw_final, yaw_tau=tau))
    yaw = np.array([ref.sample(float(t)).yaw for t in times])
    rate = np.array([ref.sample(float(t)).yaw_rate for t in times])
    np.testing.assert_allclose(yaw, yaw_final * step, atol=1e-6)
    np.testing.assert_allclose(rate, yaw_final * impulse, atol=1e-6)


def test_paper_yaw_small_times_and_limit() -> None:
    ref = make_reference(PaperParams(yaw_final=1.3))
    for t in (1e-6, 1e-3, 0.1, 0.5, 0.999):  # series branch: relative accuracy, not just absolute
        exact = 1.3 * math.fsum(math.exp(-t) * t**k / math.factorial(k) for k in range(6, 40))
        assert ref.sample(t).yaw == pytest.approx(exact, rel=1e-12)
    end = ref.sample(60.0)
    assert end.yaw == pytest.approx(1.3, abs=1e-12)
    assert abs(end.yaw_rate) < 1e-12 and abs(end.yaw_acceleration) < 1e-12
    # peak yaw rate of t^5 e^-t / 5! is at t = 5
    s5 = ref.sample(5.0)
    assert s5.yaw_rate == pytest.approx(1.3 * 5**5 * math.exp(-5) / 120, rel=1e-12)
    assert s5.yaw_acceleration == pytest.approx(0.0, abs=1e-14)


def test_paper_equals_circle_with_phase_quarter_turn_clockwise_and_envelope() -> None:
    paper = make_reference(PaperParams(amplitude=1.3, omega=7.0, rate=2.0, height=0.9))
    circ = make_reference(
        CircleParams(radius=1.3, omega=-7.0, phase0=math.pi / 2, height=0.9, envelope_rate=2.0)
    )
    for t in np.linspace(0.0, 6.0, 121):
        a, b = paper.sample(float(t)), circ.sample(float(t))
        for name in _POS_CHAIN:
            scale = 1.3 * 7.0 ** _POS_CHAIN.index(name) * 10
            assert np.allclose(getattr(a, name), getattr(b, name), rtol=0, atol=1e-12 * scale), (t, name)


def test_paper_demands_report_what_the_printed_trajectory_asks_for() -> None:
    d = demands(make_reference(PaperParams()), t_end=20.0, dt=1e-3, mass=5.0)
    assert 90.0 <= d["peak_horizontal_acceleration_mps2"] <= 110.0
    assert d["peak_speed_mps"] == pytest.approx(10.0, rel=1e-6)  # A w once the envelope is 1
    assert 84.0 <= d["peak_tilt_deg"] < 90.0  # 84.4 deg in steady state, more in the transient
    assert 10.0 <= d["peak_thrust_to_weight"] <= 10.5  # sqrt(100^2 + 9.81^2) / 9.81 = 10.24
    assert d["peak_thrust_n"] == pytest.approx(5.0 * 9.81 * d["peak_thrust_to_weight"])
    late = demands(make_reference(PaperParams()), t_end=20.0, dt=1e-3)
    assert late == d


def test_demands_of_a_constant_speed_circle_are_closed_form() -> None:
    r, w, g = 1.5, 2.0, 9.81
    d = demands(make_reference(CircleParams(radius=r, omega=w)), t_end=5.0, dt=0.01, g=g)
    assert d["peak_speed_mps"] == pytest.approx(w * r, rel=1e-12)
    assert d["peak_horizontal_acceleration_mps2"] == pytest.approx(w * w * r, rel=1e-12)
    assert d["peak_tilt_rad"] == pytest.approx(math.atan2(w * w * r, g), rel=1e-12)
    assert d["peak_thrust_to_weight"] == pytest.approx(math.hypot(w * w * r, g) / g, rel=1e-12)
    assert d["peak_jerk_mps3"] == pytest.approx(w**3 * r, rel=1e-12)
    assert d["peak_snap_mps4"] == pytest.approx(w**4 * r, rel=1e-12)
    h = demands(make_reference(HoverParams()), t_end=1.0, dt=0.1)
    assert h["peak_tilt_rad"] == 0.0 and h["peak_thrust_to_weight"] == 1.0 and h["peak_speed_mps"] == 0.0
    with pytest.raises(ValueError):
        demands(make_reference(HoverParams()), t_end=1.0, dt=0.0)


# --------------------------------------------------------------------------------------------
# Take-off and landing, hover, circle, figure eight
# --------------------------------------------------------------------------------------------


def test_takeoff_land_profile() -> None:
    p = TakeoffLandParams(
        x0=0.5, y0=-1.0, t_wait=1.0, height=1.5, t_climb=3.0, t_hover=4.0, t_descend=2.0, yaw=0.25
    )
    ref = make_reference(p)
    assert ref.t_end == pytest.approx(10.0)
    zero = (0.0, 0.0, 0.0)
    for t in (0.0, 0.5, 1.0, 10.0, 12.0, 100.0):  # on the ground, at rest
        s = ref.sample(t)
        assert s.position == (0.5, -1.0, 0.0)
        assert s.velocity == zero and s.acceleration == zero and s.jerk == zero and s.snap == zero
        assert s.yaw == 0.25 and s.yaw_rate == 0.0
    for t in np.linspace(4.0, 8.0, 9):  # hover at the height
        assert ref.sample(float(t)).position == (0.5, -1.0, 1.5)
    mid = ref.sample(2.5)  # half way up, peak climb rate 630/256 h / T
    assert mid.position[2] == pytest.approx(0.75, abs=1e-14)
    assert mid.velocity[2] == pytest.approx(630 / 256 * 1.5 / 3.0, rel=1e-12)
    z = [ref.sample(float(t)).position[2] for t in np.linspace(0.0, 12.0, 1201)]
    assert max(z) == pytest.approx(1.5, abs=1e-15) and min(z) == 0.0
    climb = z[100:401]
    assert all(b >= a for a, b in itertools.pairwise(climb))
    descent = z[800:1001]
    assert all(b <= a for a, b in itertools.pairwise(descent))


def test_takeoff_land_presses_below_the_ground() -> None:
    ref = make_reference(TakeoffLandParams(land_below=0.1))
    end = ref.sample(ref.t_end + 1.0)
    assert end.position[2] == -0.1 and end.velocity == (0.0, 0.0, 0.0)
    assert ref.sample(0.0).position[2] == 0.0


def test_hover_step_and_ramp() -> None:
    step = make_reference(HoverParams(position=(1.0, 2.0, 3.0), yaw=0.5))
    for t in (0.0, 1.0, 50.0):
        s = step.sample(t)
        assert s.position == (1.0, 2.0, 3.0) and s.velocity == (0.0, 0.0, 0.0) and s.yaw == 0.5
    ramp = make_reference(HoverParams(position=(1.0, 2.0, 3.0), t_ramp=2.0))
    assert ramp.sample(0.0).position == (1.0, 2.0, 0.0)  # default start: the ground under the target
    assert ramp.sample(1.0).position == pytest.approx((1.0, 2.0, 1.5), abs=1e-14)
    assert ramp.sample(1.0).velocity == pytest.approx((0.0, 0.0, 3.0 * 630 / 256 / 2.0), rel=1e-12)
    assert ramp.sample(2.0).position == (1.0, 2.0, 3.0)
    custom = make_reference(HoverParams(position=(1.0, 2.0, 3.0), start=(-1.0, 0.0, 1.0), t_ramp=2.0))
    assert custom.sample(0.0).position == (-1.0, 0.0, 1.0)
    assert custom.sample(1.0).position == pytest.approx((0.0, 1.0, 2.0), abs=1e-14)


def test_circle_geometry_and_heading() -> None:
    r, w, cx, cy = 1.5, -2.0, 1.0, 2.0
    ref = make_reference(
        CircleParams(center=(cx, cy), radius=r, omega=w, phase0=0.3, height=1.2, yaw_follows_velocity=True)
    )
    for t in np.linspace(0.0, 10.0, 101):
        s = ref.sample(float(t))
        x, y, z = s.position
        assert (x, y) == pytest.approx(
            (cx + r * math.cos(0.3 + w * t), cy + r * math.sin(0.3 + w * t)), abs=1e-12
        )
        assert z == 1.2
        assert math.hypot(*s.velocity) == pytest.approx(abs(w) * r, rel=1e-12)
        assert math.hypot(*s.acceleration) == pytest.approx(w * w * r, rel=1e-12)
        heading = math.atan2(s.velocity[1], s.velocity[0])
        assert wrap_angle(s.yaw - heading) == pytest.approx(0.0, abs=1e-12)
        assert -math.pi <= s.yaw < math.pi  # wrapped although the heading turns 20 rad in 10 s
        assert s.yaw_rate == w and s.yaw_acceleration == 0.0


def test_circle_spin_up() -> None:
    r, w, tr = 0.8, 3.0, 2.0
    ref = make_reference(CircleParams(radius=r, omega=w, t_ramp=tr))
    s0 = ref.sample(0.0)
    assert s0.position == (r, 0.0, 1.0)
    assert s0.velocity == (0.0, 0.0, 0.0) and s0.acceleration == (0.0, 0.0, 0.0)
    for t in (2.0, 3.3, 7.0):  # after the ramp the phase lags a constant-rate one by w tr / 2
        ph = w * (t - tr / 2)
        assert ref.sample(t).position == pytest.approx((r * math.cos(ph), r * math.sin(ph), 1.0), abs=1e-12)
    half = ref.sample(tr / 2)  # rate w s(1/2) = w/2 at mid ramp
    assert math.hypot(*half.velocity) == pytest.approx(0.5 * w * r, rel=1e-12)


def test_envelope_starts_on_the_ground_under_the_centre() -> None:
    for params in (
        CircleParams(center=(2.0, -1.0), envelope_rate=1.0),
        Figure8Params(center=(2.0, -1.0), envelope_rate=1.0),
    ):
        s = make_reference(params).sample(0.0)
        assert s.position == pytest.approx((2.0, -1.0, 0.0), abs=1e-15)
        assert s.velocity == (0.0, 0.0, 0.0)


def test_figure8_closed_form() -> None:
    a, w = 2.0, 1.5
    ref = make_reference(Figure8Params(center=(-1.0, 0.5), amplitude=a, omega=w, height=2.0, yaw=3.0))
    for t in np.linspace(0.0, 10.0, 101):
        t = float(t)
        s = ref.sample(t)
        assert s.position == pytest.approx(
            (-1.0 + a * math.sin(w * t), 0.5 + a / 2 * math.sin(2 * w * t), 2.0), abs=1e-12
        )
        assert s.velocity == pytest.approx(
            (a * w * math.cos(w * t), a * w * math.cos(2 * w * t), 0.0), abs=1e-12
        )
        assert s.yaw == 3.0 and s.yaw_rate == 0.0


def test_negative_or_nan_time_is_rejected() -> None:
    for kind_cls in REFERENCE_KINDS.values():
        ref = make_reference(kind_cls())
        for t in (-1e-9, float("nan")):
            with pytest.raises(ValueError):
                ref.sample(t)
    with pytest.raises(TypeError):
        make_reference(object())  # type: ignore[arg-type]


# --------------------------------------------------------------------------------------------
# Wire form
# --------------------------------------------------------------------------------------------


def test_to_wire_quaternion_encodes_yaw() -> None:
    ref = make_reference(CircleParams(omega=1.7, yaw_follows_velocity=True))
    for t in np.linspace(0.0, 8.0, 37):
        s = ref.sample(float(t))
        w = to_wire(s, 123_456_789)
        assert isinstance(w, ReferencePoint) and w.stamp_ns == 123_456_789
        assert sum(q * q for q in w.orientation) == pytest.approx(1.0, abs=1e-15)
        assert w.orientation == pytest.approx(quat_from_euler(0.0, 0.0, s.yaw), abs=1e-15)
        roll, pitch, yaw = euler_from_quat(w.orientation)
        assert (roll, pitch) == (0.0, 0.0)
        assert wrap_angle(yaw - s.yaw) == pytest.approx(0.0, abs=1e-12)
        assert w.position == s.position and w.velocity == s.velocity and w.acceleration == s.acceleration
        assert (w.yaw_rate, w.yaw_acceleration) == (s.yaw_rate, s.yaw_acceleration)


# --------------------------------------------------------------------------------------------
# Loader
# --------------------------------------------------------------------------------------------


def test_loader_dispatches_on_kind_and_round_trips() -> None:
    p = reference_from_mapping(
        {"kind": "circle", "radius": 2, "center": [1, 2], "yaw_follows_velocity": True}
    )
    assert p == CircleParams(radius=2.0, center=(1.0, 2.0), yaw_follows_velocity=True)
    h = reference_from_mapping({"kind": "hover", "position": [1, 2, 3], "start": None})
    assert h == HoverParams(position=(1.0, 2.0, 3.0))
    for cls in REFERENCE_KINDS.values():
        default = cls()
        assert reference_from_mapping(to_mapping(default)) == default
        assert reference_from_mapping({"kind": default.kind}) == default


@pytest.mark.parametrize(
    ("data", "key"),
    [
        ({"kind": "spiral"}, "kind"),
        ({"kind": 3}, "kind"),
        ({"radius": 1.0}, "kind"),
        ({"kind": "paper", "amplitud": 1.0}, "amplitud"),
        ({"kind": "takeoff_land", "t_climb": -1.0}, "t_climb"),
        ({"kind": "takeoff_land", "t_climb": 0.0}, "t_climb"),
        ({"kind": "takeoff_land", "t_wait": -0.1}, "t_wait"),
        ({"kind": "takeoff_land", "land_below": -0.1}, "land_below"),
        ({"kind": "hover", "t_ramp": -2.0}, "t_ramp"),
        ({"kind": "circle", "t_ramp": -2.0}, "t_ramp"),
        ({"kind": "figure8", "t_ramp": -2.0}, "t_ramp"),
        ({"kind": "paper", "omega": float("nan")}, "omega"),
        ({"kind": "circle", "radius": float("inf")}, "radius"),
        ({"kind": "circle", "radius": 0.0}, "radius"),
        ({"kind": "paper", "rate": "fast"}, "rate"),
        ({"kind": "hover", "position": [0.0, float("nan"), 1.0]}, "position[1]"),
        ({"kind": "circle", "envelope_rate": -1.0}, "envelope_rate"),
        ({"kind": "paper", "yaw_tau": 0.0}, "yaw_tau"),
    ],
)
def test_loader_rejects_bad_input_naming_the_key(data: dict, key: str) -> None:
    with pytest.raises(ParameterError) as err:
        reference_from_mapping(data)
    assert err.value.key == key
    if key == "kind":
        for kind in REFERENCE_KINDS:
            assert kind in str(err.value)


def test_direct_construction_validates() -> None:
    with pytest.raises(ParameterError):
        TakeoffLandParams(t_descend=-1.0)
    with pytest.raises(ParameterError):
        HoverParams(t_ramp=float("nan"))
    with pytest.raises(ParameterError):
        Figure8Params(amplitude=0.0)
