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
from typing import Literal

import numpy as np

from quad_common.frames import Vec3
from quad_common.params import ParameterError, Params, check_len, check_nonneg, check_positive

__all__ = ["AdaptiveBound", "AdaptiveParams", "IntegralTerms", "lyapunov_matrix", "sign", "sliding_weights"]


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


class AdaptiveBound:
    """State and law of one loop's robust adaptive term (plain floats)."""

    __slots__ = (
        "_dz", "_eps", "_gamma", "_gi", "_hi", "_il", "_integral_on", "_leak", "_lo", "_scalar", "_sgn",
        "_st", "estimate", "ground_height", "holds", "integral", "on", "p12", "p22", "params",
    )  # fmt: skip

    def __init__(self, params: AdaptiveParams, kp: Vec3, kd: Vec3) -> None:
        self.params = params
        self.p12, self.p22 = sliding_weights(kp, kd, params.lyapunov_weight)
        self.on = params.enabled
        self.estimate: Vec3 = params.initial if params.enabled else (0.0, 0.0, 0.0)
        self._eps = params.boundary_layer
        self._gamma = params.gamma
        self._scalar = params.shape == "scalar"
        self._lo = params.minimum
        self._hi = params.maximum
        self._sgn = 1.0 if params.robust_sign == "stabilising" else -1.0
        self.integral: Vec3 = (0.0, 0.0, 0.0)
        """d_hat, the integral term (units of the estimate)."""
        on = params.enabled and any(
            g > 0.0 and lim > 0.0 for g, lim in zip(params.integral_gain, params.integral_limit, strict=True)
        )
        self._gi = params.integral_gain if on else (0.0, 0.0, 0.0)
        self._integral_on = on
        self._il = params.integral_limit
        self._dz = params.dead_zone
        self._st = params.robust_term == "super_twisting"
        self._leak = params.leakage
        self.holds = params.enabled and params.hold_when_saturated
        """The loop should pass the directions of its clamps to :meth:`update`."""
        self.ground_height = params.ground_hold_height if params.enabled else 0.0
        """Measured altitude below which :meth:`held_on_ground` is true, m (0: never)."""

    def held_on_ground(self, altitude: float) -> bool:
        """The estimates are held at measured ``altitude`` (m): the vehicle is on the ground."""
        return self.ground_height > 0.0 and altitude < self.ground_height

    def sliding(self, e1: Vec3, e2: Vec3) -> Vec3:
        """S per axis."""
        a0, a1, a2 = self.p12
        b0, b1, b2 = self.p22
        return (a0 * e1[0] + b0 * e2[0], a1 * e1[1] + b1 * e2[1], a2 * e1[2] + b2 * e2[2])

    def robust(self, s: Vec3) -> Vec3:
        """The robust term ``+ theta_hat sign(S)`` (or sat(S/eps)) to add to the control."""
        if not self.on:
            return (0.0, 0.0, 0.0)
        th0, th1, th2 = self.estimate
        s0, s1, s2 = s
        eps = self._eps
        sgn = self._sgn
        if self._st:
            w0, w1, w2 = (_root_sat(v, eps) for v in s)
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
        if self._integral_on:
            d0, d1, d2 = self.integral
            return (sgn * th0 * w0 + d0, sgn * th1 * w1 + d1, sgn * th2 * w2 + d2)
        return (sgn * th0 * w0, sgn * th1 * w1, sgn * th2 * w2)

    def update(self, s: Vec3, dt: float, sat: Vec3 | None = None) -> None:
        """theta_hat += Gamma |S| dt (not inside the layer with ``dead_zone``), less the leakage,
        projected onto [minimum, maximum]; d_hat += gamma_I S dt (sign(S) for super-twisting),
        projected.

        ``sat`` (with ``hold_when_saturated``): per axis, +1 when the output this axis feeds is
        clamped from above, -1 from below, 0 free; an axis with sat_i S_i > 0 is held (S_i would
        push the output further into the clamp: both terms move the control along S)."""
        if not self.on:
            return
        if sat is not None and self.holds:
            held = (sat[0] * s[0] > 0.0, sat[1] * s[1] > 0.0, sat[2] * s[2] > 0.0)
            if held[0] or held[1] or held[2]:
                self._update_held(s, dt, held)
                return
        g = self._gamma * dt
        s0, s1, s2 = s
        # |S| without calls to abs (x + 0.0 turns -0.0 into 0.0, as abs does)
        a0 = -s0 if s0 < 0.0 else s0 + 0.0
        a1 = -s1 if s1 < 0.0 else s1 + 0.0
        a2 = -s2 if s2 < 0.0 else s2 + 0.0
        if self._integral_on:
            self._integrate(s, dt)
        if self._dz:  # the part of |S| inside the layer does not drive the estimate
            eps = self._eps
            a0 = a0 if a0 > eps else 0.0
            a1 = a1 if a1 > eps else 0.0
            a2 = a2 if a2 > eps else 0.0
        if self._scalar:
            i0 = i1 = i2 = g * (a0 + a1 + a2)
        else:
            i0, i1, i2 = g * a0, g * a1, g * a2
        lo0, lo1, lo2 = self._lo
        hi0, hi1, hi2 = self._hi
        th0, th1, th2 = self.estimate
        if self._leak > 0.0:
            r = self._leak * dt
            c0, c1, c2 = self.params.initial
            i0 -= r * (th0 - c0)
            i1 -= r * (th1 - c1)
            i2 -= r * (th2 - c2)
        v0, v1, v2 = th0 + i0, th1 + i1, th2 + i2
        self.estimate = (
            lo0 if v0 < lo0 else (hi0 if v0 > hi0 else v0),
            lo1 if v1 < lo1 else (hi1 if v1 > hi1 else v1),
            lo2 if v2 < lo2 else (hi2 if v2 > hi2 else v2),
        )

    def _update_held(self, s: Vec3, dt: float, held: tuple[bool, bool, bool]) -> None:
        """:meth:`update` with the axes in ``held`` frozen (estimate and integral); the scalar
        shape's estimate is held when any axis is."""
        before, integral = self.estimate, self.integral
        self.update(s, dt)
        if self._scalar:
            self.estimate = before
        else:
            e = self.estimate
            self.estimate = tuple(b if h else v for b, v, h in zip(before, e, held, strict=True))  # type: ignore[assignment]
        d = self.integral
        self.integral = tuple(b if h else v for b, v, h in zip(integral, d, held, strict=True))  # type: ignore[assignment]

    def _integrate(self, s: Vec3, dt: float) -> None:
        out = []
        for d, v, gi, lim in zip(self.integral, s, self._gi, self._il, strict=True):
            if self._st:
                v = 1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0)
            d = d + gi * dt * v
            out.append(-lim if d < -lim else (lim if d > lim else d))
        self.integral = (out[0], out[1], out[2])

    def set_gains(self, kp: Vec3, kd: Vec3) -> None:
        """Recompute the sliding weights after a gain change (estimate kept)."""
        self.p12, self.p22 = sliding_weights(kp, kd, self.params.lyapunov_weight)

    def keep(self, estimate: Vec3, was_on: bool, integral: Vec3 = (0.0, 0.0, 0.0)) -> None:
        """After a reconfiguration: carry ``estimate`` over (projected onto [minimum, maximum]) and
        the integral term (projected onto its new interval) when adaptation was and is on."""
        if not (self.on and was_on):
            return
        lo, hi = self._lo, self._hi
        self.estimate = tuple(min(max(e, lo[i]), hi[i]) for i, e in enumerate(estimate))  # type: ignore[assignment]
        if self._integral_on:
            il = self._il
            self.integral = tuple(min(max(d, -il[i]), il[i]) for i, d in enumerate(integral))  # type: ignore[assignment]


def _root_sat(s: float, eps: float) -> float:
    """sign(s) min(1, |s|/eps)^(1/2) (sign(s) at eps = 0)."""
    a = -s if s < 0.0 else s
    w = 1.0 if eps <= 0.0 or a >= eps else math.sqrt(a / eps)
    return -w if s < 0.0 else (w if s > 0.0 else 0.0)
