"""The robust adaptive term shared by the position law (13) and the attitude law (14).

Per axis i the tracking error e = (e1, e2) (desired minus actual, and its rate) obeys
``de1 = e2, de2 = -kp e1 - kd e2 + (uncertainty) - (robust term)`` once the PD-like law is
applied. With A = [[0, 1], [-kp, -kd]] and P solving ``A^T P + P A = -l I`` (the paper's
L_1 = L_2 = l I), the sliding variable is ``S = e^T P B = p12 e1 + p22 e2`` (B = [0, 1]^T).

Sign: the paper prints ``- theta_hat sign(S)`` in the control. Substituted into the error
model (12) that term enters de2 as ``+ theta_hat sign(S)`` and dV/dt gains
``+ theta_hat |S|``: it pushes the error away. The stabilising term enters the control as
``+ theta_hat sign(S)``, giving ``dV/dt <= |S| (|delta| - theta_hat) <= 0`` once theta_hat
bounds the uncertainty delta. ``test_adaptive`` keeps a test that fails with the printed sign.

Adaptation: ``d theta_hat / dt = Gamma |S|`` (per axis), or ``Gamma sum_i |S_i|`` applied to all
axes (the paper's scalar form ``Gamma sign(S) S^T``), integrated with forward Euler at the
loop rate and projected onto [theta_min, theta_max] (the paper's Proj). ``boundary_layer``
eps > 0 replaces sign(S) by sat(S / eps); eps = 0 is the paper's sign.

Not in the paper (off by default; the law ``adaptive_integral`` of quadsim.sim.scenario turns them on,
docs/paper-departures.md gives the stability argument):

- ``integral_gain`` gamma_I > 0 adds the integral term d_hat, ``d d_hat / dt = gamma_I S`` (per axis,
  projected onto [-integral_limit, integral_limit]), to the robust term: ``theta_hat sat(S/eps) + d_hat``.
  d_hat is the estimate of the constant part of the uncertainty; with V = e^T P e + d~^2 / gamma_I it
  cancels the cross term 2 S d~, so a constant uncertainty leaves no steady error whatever eps is.
  Inside the layer the term is (theta_hat / eps) sigma with the integral sliding variable
  sigma = S + (eps gamma_I / theta_hat) int S dt (Slotine & Li 1991, ch. 7).
- ``dead_zone``: theta_hat adapts only while |S| > eps (outside the layer), so that the part of |S|
  the layer leaves on purpose does not drive it to its bound.
- ``robust_term: super_twisting`` (a second-order sliding term, Levant 1993, measured and not used):
  ``theta_hat sign(S) min(1, |S|/eps)^(1/2) + d_hat`` with ``d d_hat / dt = gamma_I sign(S)``.

Around the law (not in the paper, off by default; ``adaptive_integral`` turns the ground hold on;
docs/paper-departures.md):

- anti-windup, ``hold_when_saturated``: on an axis whose output a clamp holds, theta_hat and d_hat
  stop while S drives that output further into the clamp (conditional integration). The loop that
  owns the clamp says which way each axis is held (:meth:`AdaptiveBound.update`'s ``sat``).
- ``ground_hold_height``: theta_hat and d_hat are held while the measured altitude is below it
  (on the ground the error is the ground's reaction, not an uncertainty to learn).
- ``leakage`` sigma: ``d theta_hat / dt = Gamma |S| - sigma (theta_hat - initial)`` (sigma-modification,
  Ioannou & Kokotovic 1984): without it theta_hat only grows, and after a transient it stays at
  whatever it reached.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Literal, NamedTuple

import numpy as np

from quad_common.frames import Vec3
from quad_common.kernels import kernel
from quad_common.params import ParameterError, Params, check_len, check_nonneg, check_positive

__all__ = [
    "AdaptiveBound",
    "AdaptiveCoefficients",
    "AdaptiveParams",
    "IntegralTerms",
    "adapt",
    "adaptive_coefficients",
    "held_on_ground",
    "lyapunov_matrix",
    "robust",
    "root_sat",
    "sign",
    "sliding",
    "sliding_weights",
]


@kernel
def sign(x: float) -> float:
    """+1, -1 or 0: the direction of a clamp for :meth:`AdaptiveBound.update`'s ``sat``."""
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


def lyapunov_matrix(kp: float, kd: float, weight: float = 1.0) -> np.ndarray:
    """P (2x2, symmetric positive definite) solving A^T P + P A = -weight I for one axis,
    A = [[0, 1], [-kp, -kd]] (kp, kd > 0: A is Hurwitz, and P is unique).

    In closed form (the three distinct entries of the equation, with l = weight):
    (1,1) -2 kp p12 = -l; (2,2) 2 (p12 - kd p22) = -l; (1,2) p11 - kp p22 - kd p12 = 0, so
    ``p12 = l / (2 kp)``, ``p22 = (l + 2 p12) / (2 kd) = l (1 + kp) / (2 kp kd)``,
    ``p11 = kp p22 + kd p12``. ``test_adaptive`` checks it against scipy's
    solve_continuous_lyapunov; the nodes then need no scipy at all (start-up, issue 15)."""
    if not (kp > 0.0 and kd > 0.0):
        raise ValueError(f"lyapunov_matrix: kp and kd must be > 0 (A Hurwitz), got kp={kp}, kd={kd}")
    p12 = weight / (2.0 * kp)
    p22 = (weight + 2.0 * p12) / (2.0 * kd)
    p11 = kp * p22 + kd * p12
    return np.array([[p11, p12], [p12, p22]])


def sliding_weights(kp: Vec3, kd: Vec3, weight: float = 1.0) -> tuple[Vec3, Vec3]:
    """(p12, p22) per axis: S_i = p12_i e1_i + p22_i e2_i."""
    ps = [lyapunov_matrix(a, b, weight) for a, b in zip(kp, kd, strict=False)]
    return (
        (float(ps[0][0, 1]), float(ps[1][0, 1]), float(ps[2][0, 1])),
        (float(ps[0][1, 1]), float(ps[1][1, 1]), float(ps[2][1, 1])),
    )


@dataclass(frozen=True)
class AdaptiveParams(Params):
    """The robust adaptive term of one loop. Units of the estimate: those of the loop's
    acceleration (m/s^2 for position, rad/s^2 for attitude)."""

    enabled: bool = True
    """False: PD-like terms only (theta_hat held at 0, no robust term)."""
    gamma: float = 1.0
    """Adaptation gain Gamma (the paper: 1)."""
    lyapunov_weight: float = 1.0
    """l in L = l I of the Lyapunov equation."""
    shape: Literal["per_axis", "scalar"] = "per_axis"
    """``per_axis``: one estimate per axis, driven by |S_i|. ``scalar``: the printed form, one
    estimate driven by sum |S_i| and applied to every axis."""
    boundary_layer: float = 0.0
    """eps of sat(S/eps); 0 = sign(S) as printed."""
    robust_sign: Literal["stabilising", "printed"] = "stabilising"
    """``stabilising``: + theta_hat sign(S) in the control (derived); ``printed``: the paper's
    printed - theta_hat sign(S), kept to show that it destabilises."""
    initial: Vec3 = (0.0, 0.0, 0.0)
    """theta_hat at t = 0."""
    minimum: Vec3 = (0.0, 0.0, 0.0)
    """Lower projection bound."""
    maximum: Vec3 = (35.0, 35.0, 35.0)
    """Upper projection bound."""
    integral_gain: Vec3 = (0.0, 0.0, 0.0)
    """gamma_I per axis of the integral term ``d d_hat / dt = gamma_I S`` added to the robust term
    (units of the estimate per unit of S per s); 0: none, as printed."""
    integral_limit: Vec3 = (0.0, 0.0, 0.0)
    """d_hat is projected onto [-integral_limit, integral_limit] per axis (units of the estimate;
    0 switches the term off on that axis)."""
    dead_zone: bool = False
    """True: theta_hat adapts only while |S| > ``boundary_layer``; False: always, as printed."""
    robust_term: Literal["sat", "super_twisting"] = "sat"
    """``sat``: theta_hat sat(S/eps) (sign(S) at eps = 0), as printed with the optional layer;
    ``super_twisting``: theta_hat sign(S) min(1, |S|/eps)^(1/2), d_hat driven by gamma_I sign(S)."""
    hold_when_saturated: bool = False
    """Anti-windup: on an axis whose output is clamped (position: the tilt clamp, the vertical-force
    floor, a collective outside the rotors' range; attitude: the mixer's roll/pitch or yaw
    saturation), theta_hat and d_hat are held while S drives that output further into the clamp.
    False: they integrate through it, as printed."""
    ground_hold_height: float = 0.0
    """theta_hat and d_hat are held while the measured altitude is below this, m (the vehicle on
    the ground); 0: never, as printed."""
    leakage: float = 0.0
    """sigma of ``d theta_hat / dt = Gamma |S| - sigma (theta_hat - initial)``, 1/s; 0: none, as
    printed (theta_hat only grows)."""

    def validate(self) -> None:
        for name in ("initial", "minimum", "maximum", "integral_gain", "integral_limit"):
            check_len(self, name, 3)
        check_positive(self, "lyapunov_weight")
        check_nonneg(
            self, "gamma", "boundary_layer", "minimum", "integral_gain", "integral_limit",
            "ground_hold_height", "leakage",
        )  # fmt: skip
        for i in range(3):
            if not self.minimum[i] <= self.initial[i] <= self.maximum[i]:
                raise ParameterError(
                    f"initial[{i}]",
                    f"must lie in [minimum, maximum] = [{self.minimum[i]}, {self.maximum[i]}], "
                    f"got {self.initial[i]}",
                )


@dataclass(frozen=True)
class IntegralTerms(Params):
    """What the law ``adaptive_integral`` sets in one loop's :class:`AdaptiveParams` (the integral
    sliding variant, not in the paper; every other setting stays the loop's own)."""

    boundary_layer: float = 0.01
    """eps of sat(S/eps), units of S."""
    integral_gain: Vec3 = (1000.0, 1000.0, 1000.0)
    """gamma_I per axis of ``d d_hat / dt = gamma_I S``."""
    integral_limit: Vec3 = (15.0, 15.0, 40.0)
    """Projection bound of d_hat per axis, units of the estimate."""
    dead_zone: bool = True
    """theta_hat adapts only outside the layer."""
    hold_when_saturated: bool = False
    """Anti-windup of theta_hat and d_hat while a clamp acts (:attr:`AdaptiveParams.hold_when_saturated`)."""
    ground_hold_height: float = 0.02
    """theta_hat and d_hat held below this measured altitude, m
    (:attr:`AdaptiveParams.ground_hold_height`)."""

    def validate(self) -> None:
        check_len(self, "integral_gain", 3)
        check_len(self, "integral_limit", 3)
        check_nonneg(self, "boundary_layer", "integral_gain", "integral_limit", "ground_hold_height")

    def apply(self, adaptive: AdaptiveParams) -> AdaptiveParams:
        """``adaptive`` with these settings."""
        return dataclasses.replace(
            adaptive,
            boundary_layer=self.boundary_layer,
            integral_gain=self.integral_gain,
            integral_limit=self.integral_limit,
            dead_zone=self.dead_zone,
            hold_when_saturated=self.hold_when_saturated,
            ground_hold_height=self.ground_hold_height,
        )


class AdaptiveCoefficients(NamedTuple):
    """What the kernels of one loop's robust adaptive term need, derived once from its
    :class:`AdaptiveParams` and gains (public, frozen; :func:`adaptive_coefficients`)."""

    on: bool
    """Adaptation enabled."""
    p12: Vec3
    """Sliding weight on e1 per axis (:func:`sliding_weights`)."""
    p22: Vec3
    """Sliding weight on e2 per axis."""
    eps: float
    """Boundary layer, units of S (0: sign)."""
    gamma: float
    """Gamma."""
    scalar: bool
    """The scalar shape."""
    lo: Vec3
    """Projection minimum."""
    hi: Vec3
    """Projection maximum."""
    sgn: float
    """+1 stabilising, -1 printed."""
    integral_on: bool
    """The integral term d_hat acts."""
    gi: Vec3
    """gamma_I per axis (0 when the term is off)."""
    il: Vec3
    """d_hat's projection bound per axis."""
    dead_zone: bool
    super_twisting: bool
    leak: float
    """sigma, 1/s."""
    initial: Vec3
    """theta_hat's initial value (the leakage's target)."""
    holds: bool
    """The loop passes its clamps to :func:`adapt` (``hold_when_saturated`` with adaptation on)."""
    ground_height: float
    """Measured altitude below which the estimates are held, m (0: never)."""


def adaptive_coefficients(params: AdaptiveParams, kp: Vec3, kd: Vec3) -> AdaptiveCoefficients:
    """The coefficients of the term with ``params`` in a loop with gains ``kp``, ``kd``."""
    p12, p22 = sliding_weights(kp, kd, params.lyapunov_weight)
    on = params.enabled
    integral_on = on and any(
        g > 0.0 and lim > 0.0 for g, lim in zip(params.integral_gain, params.integral_limit, strict=True)
    )
    return AdaptiveCoefficients(
        on,
        p12,
        p22,
        params.boundary_layer,
        params.gamma,
        params.shape == "scalar",
        params.minimum,
        params.maximum,
        1.0 if params.robust_sign == "stabilising" else -1.0,
        integral_on,
        params.integral_gain if integral_on else (0.0, 0.0, 0.0),
        params.integral_limit,
        params.dead_zone,
        params.robust_term == "super_twisting",
        params.leakage,
        params.initial,
        on and params.hold_when_saturated,
        params.ground_hold_height if on else 0.0,
    )


@kernel
def sliding(ac: AdaptiveCoefficients, e1: Vec3, e2: Vec3) -> Vec3:
    """S per axis from the error e1 and its rate e2."""
    a0, a1, a2 = ac.p12
    b0, b1, b2 = ac.p22
    return (a0 * e1[0] + b0 * e2[0], a1 * e1[1] + b1 * e2[1], a2 * e1[2] + b2 * e2[2])


@kernel
def root_sat(s: float, eps: float) -> float:
    """sign(s) min(1, |s|/eps)^(1/2) (sign(s) at eps = 0)."""
    a = -s if s < 0.0 else s
    w = 1.0 if eps <= 0.0 or a >= eps else math.sqrt(a / eps)
    return -w if s < 0.0 else (w if s > 0.0 else 0.0)


@kernel
def robust(ac: AdaptiveCoefficients, estimate: Vec3, integral: Vec3, s: Vec3) -> Vec3:
    """The robust term ``+ theta_hat sign(S)`` (or sat(S/eps), or the super-twisting root), plus
    d_hat when the integral term acts, to add to the control."""
    if not ac.on:
        return (0.0, 0.0, 0.0)
    th0, th1, th2 = estimate
    s0, s1, s2 = s
    eps = ac.eps
    sgn = ac.sgn
    if ac.super_twisting:
        w0, w1, w2 = root_sat(s0, eps), root_sat(s1, eps), root_sat(s2, eps)
    elif eps > 0.0:
        z = s0 / eps
        w0 = 1.0 if z > 1.0 else (-1.0 if z < -1.0 else z)
        z = s1 / eps
        w1 = 1.0 if z > 1.0 else (-1.0 if z < -1.0 else z)
        z = s2 / eps
        w2 = 1.0 if z > 1.0 else (-1.0 if z < -1.0 else z)
    else:
        w0 = 1.0 if s0 > 0.0 else (-1.0 if s0 < 0.0 else 0.0)
        w1 = 1.0 if s1 > 0.0 else (-1.0 if s1 < 0.0 else 0.0)
        w2 = 1.0 if s2 > 0.0 else (-1.0 if s2 < 0.0 else 0.0)
    if ac.integral_on:
        d0, d1, d2 = integral
        return (sgn * th0 * w0 + d0, sgn * th1 * w1 + d1, sgn * th2 * w2 + d2)
    return (sgn * th0 * w0, sgn * th1 * w1, sgn * th2 * w2)


@kernel
def _integrate1(ac: AdaptiveCoefficients, d: float, v: float, gi: float, lim: float, dt: float) -> float:
    if ac.super_twisting:
        v = 1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0)
    d = d + gi * dt * v
    return -lim if d < -lim else (lim if d > lim else d)


@kernel
def _adapt_free(
    ac: AdaptiveCoefficients, estimate: Vec3, integral: Vec3, s: Vec3, dt: float
) -> tuple[Vec3, Vec3]:
    g = ac.gamma * dt
    s0, s1, s2 = s
    # |S| without calls to abs (x + 0.0 turns -0.0 into 0.0, as abs does)
    a0 = -s0 if s0 < 0.0 else s0 + 0.0
    a1 = -s1 if s1 < 0.0 else s1 + 0.0
    a2 = -s2 if s2 < 0.0 else s2 + 0.0
    if ac.integral_on:
        gi, il = ac.gi, ac.il
        integral = (
            _integrate1(ac, integral[0], s0, gi[0], il[0], dt),
            _integrate1(ac, integral[1], s1, gi[1], il[1], dt),
            _integrate1(ac, integral[2], s2, gi[2], il[2], dt),
        )
    if ac.dead_zone:  # the part of |S| inside the layer does not drive the estimate
        eps = ac.eps
        a0 = a0 if a0 > eps else 0.0
        a1 = a1 if a1 > eps else 0.0
        a2 = a2 if a2 > eps else 0.0
    if ac.scalar:
        i0 = i1 = i2 = g * (a0 + a1 + a2)
    else:
        i0, i1, i2 = g * a0, g * a1, g * a2
    lo0, lo1, lo2 = ac.lo
    hi0, hi1, hi2 = ac.hi
    th0, th1, th2 = estimate
    if ac.leak > 0.0:
        r = ac.leak * dt
        c0, c1, c2 = ac.initial
        i0 -= r * (th0 - c0)
        i1 -= r * (th1 - c1)
        i2 -= r * (th2 - c2)
    v0, v1, v2 = th0 + i0, th1 + i1, th2 + i2
    estimate = (
        lo0 if v0 < lo0 else (hi0 if v0 > hi0 else v0),
        lo1 if v1 < lo1 else (hi1 if v1 > hi1 else v1),
        lo2 if v2 < lo2 else (hi2 if v2 > hi2 else v2),
    )
    return estimate, integral


@kernel
def adapt(
    ac: AdaptiveCoefficients, estimate: Vec3, integral: Vec3, s: Vec3, dt: float, sat: Vec3, use_sat: bool
) -> tuple[Vec3, Vec3]:
    """(theta_hat, d_hat) after one step of ``dt`` s: theta_hat += Gamma |S| dt (not inside the
    layer with ``dead_zone``), less the leakage, projected onto [minimum, maximum]; d_hat +=
    gamma_I S dt (sign(S) for super-twisting), projected.

    ``sat`` (read when ``use_sat`` and ``ac.holds``): per axis, +1 when the output this axis feeds
    is clamped from above, -1 from below, 0 free; an axis with sat_i S_i > 0 is held (S_i would
    push the output further into the clamp: both terms move the control along S); the scalar
    shape's estimate is held when any axis is."""
    if not ac.on:
        return estimate, integral
    e1, d1 = _adapt_free(ac, estimate, integral, s, dt)
    if use_sat and ac.holds:
        h0, h1, h2 = sat[0] * s[0] > 0.0, sat[1] * s[1] > 0.0, sat[2] * s[2] > 0.0
        if h0 or h1 or h2:
            if ac.scalar:
                e1 = estimate
            else:
                e1 = (
                    estimate[0] if h0 else e1[0],
                    estimate[1] if h1 else e1[1],
                    estimate[2] if h2 else e1[2],
                )
            d1 = (integral[0] if h0 else d1[0], integral[1] if h1 else d1[1], integral[2] if h2 else d1[2])
    return e1, d1


@kernel
def held_on_ground(ac: AdaptiveCoefficients, altitude: float) -> bool:
    """The estimates are held at measured ``altitude`` (m): the vehicle is on the ground."""
    return ac.ground_height > 0.0 and altitude < ac.ground_height


class AdaptiveBound:
    """State of one loop's robust adaptive term (plain floats); the law is the kernels above."""

    __slots__ = ("coefficients", "estimate", "integral", "params")

    def __init__(self, params: AdaptiveParams, kp: Vec3, kd: Vec3) -> None:
        self.params = params
        self.coefficients = adaptive_coefficients(params, kp, kd)
        self.estimate: Vec3 = params.initial if params.enabled else (0.0, 0.0, 0.0)
        self.integral: Vec3 = (0.0, 0.0, 0.0)
        """d_hat, the integral term (units of the estimate)."""

    @property
    def on(self) -> bool:
        return self.coefficients.on

    @property
    def holds(self) -> bool:
        """The loop should pass the directions of its clamps to :meth:`update`."""
        return self.coefficients.holds

    @property
    def ground_height(self) -> float:
        """Measured altitude below which :meth:`held_on_ground` is true, m (0: never)."""
        return self.coefficients.ground_height

    @property
    def p12(self) -> Vec3:
        return self.coefficients.p12

    @property
    def p22(self) -> Vec3:
        return self.coefficients.p22

    def held_on_ground(self, altitude: float) -> bool:
        """The estimates are held at measured ``altitude`` (m): the vehicle is on the ground."""
        return held_on_ground(self.coefficients, altitude)

    def sliding(self, e1: Vec3, e2: Vec3) -> Vec3:
        """S per axis."""
        return sliding(self.coefficients, e1, e2)

    def robust(self, s: Vec3) -> Vec3:
        """The robust term to add to the control (:func:`robust`)."""
        return robust(self.coefficients, self.estimate, self.integral, s)

    def update(self, s: Vec3, dt: float, sat: Vec3 | None = None) -> None:
        """One step of the adaptation (:func:`adapt`); ``sat`` the loop's clamp directions."""
        self.estimate, self.integral = adapt(
            self.coefficients,
            self.estimate,
            self.integral,
            s,
            dt,
            _FREE if sat is None else sat,
            sat is not None,
        )

    def set_gains(self, kp: Vec3, kd: Vec3) -> None:
        """Recompute the sliding weights after a gain change (estimate kept)."""
        p12, p22 = sliding_weights(kp, kd, self.params.lyapunov_weight)
        self.coefficients = self.coefficients._replace(p12=p12, p22=p22)

    def keep(self, estimate: Vec3, was_on: bool, integral: Vec3 = (0.0, 0.0, 0.0)) -> None:
        """After a reconfiguration: carry ``estimate`` over (projected onto [minimum, maximum]) and
        the integral term (projected onto its new interval) when adaptation was and is on."""
        c = self.coefficients
        if not (c.on and was_on):
            return
        lo, hi = c.lo, c.hi
        self.estimate = tuple(min(max(e, lo[i]), hi[i]) for i, e in enumerate(estimate))  # type: ignore[assignment]
        if c.integral_on:
            il = c.il
            self.integral = tuple(min(max(d, -il[i]), il[i]) for i, d in enumerate(integral))  # type: ignore[assignment]


_FREE = (0.0, 0.0, 0.0)
