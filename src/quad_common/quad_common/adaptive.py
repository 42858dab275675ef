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
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from quad_common.frames import Vec3
from quad_common.params import ParameterError, Params, check_len, check_nonneg, check_positive

__all__ = ["AdaptiveBound", "AdaptiveParams", "lyapunov_matrix", "sliding_weights"]


def lyapunov_matrix(kp: float, kd: float, weight: float = 1.0) -> np.ndarray:
    """P (2x2, symmetric positive definite) solving A^T P + P A = -weight I for one axis."""
    from scipy.linalg import solve_continuous_lyapunov  # here, not at import: start-up (issue 15)

    a = np.array([[0.0, 1.0], [-kp, -kd]])
    p = solve_continuous_lyapunov(a.T, -weight * np.eye(2))
    return 0.5 * (p + p.T)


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

    def validate(self) -> None:
        for name in ("initial", "minimum", "maximum"):
            check_len(self, name, 3)
        check_positive(self, "lyapunov_weight")
        check_nonneg(self, "gamma", "boundary_layer", "minimum")
        for i in range(3):
            if not self.minimum[i] <= self.initial[i] <= self.maximum[i]:
                raise ParameterError(
                    f"initial[{i}]",
                    f"must lie in [minimum, maximum] = [{self.minimum[i]}, {self.maximum[i]}], "
                    f"got {self.initial[i]}",
                )


class AdaptiveBound:
    """State and law of one loop's robust adaptive term (plain floats)."""

    __slots__ = ("_eps", "_gamma", "_hi", "_lo", "_scalar", "_sgn", "estimate", "on", "p12", "p22", "params")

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
        if eps > 0.0:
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
        return (sgn * th0 * w0, sgn * th1 * w1, sgn * th2 * w2)

    def update(self, s: Vec3, dt: float) -> None:
        """theta_hat += Gamma |S| dt, projected onto [minimum, maximum]."""
        if not self.on:
            return
        g = self._gamma * dt
        s0, s1, s2 = s
        # |S| without calls to abs (x + 0.0 turns -0.0 into 0.0, as abs does)
        a0 = -s0 if s0 < 0.0 else s0 + 0.0
        a1 = -s1 if s1 < 0.0 else s1 + 0.0
        a2 = -s2 if s2 < 0.0 else s2 + 0.0
        if self._scalar:
            i0 = i1 = i2 = g * (a0 + a1 + a2)
        else:
            i0, i1, i2 = g * a0, g * a1, g * a2
        lo0, lo1, lo2 = self._lo
        hi0, hi1, hi2 = self._hi
        th0, th1, th2 = self.estimate
        v0, v1, v2 = th0 + i0, th1 + i1, th2 + i2
        self.estimate = (
            lo0 if v0 < lo0 else (hi0 if v0 > hi0 else v0),
            lo1 if v1 < lo1 else (hi1 if v1 > hi1 else v1),
            lo2 if v2 < lo2 else (hi2 if v2 > hi2 else v2),
        )

    def set_gains(self, kp: Vec3, kd: Vec3) -> None:
        """Recompute the sliding weights after a gain change (estimate kept)."""
        self.p12, self.p22 = sliding_weights(kp, kd, self.params.lyapunov_weight)

    def keep(self, estimate: Vec3, was_on: bool) -> None:
        """After a reconfiguration: carry ``estimate`` over (projected onto [minimum, maximum])
        when adaptation was and is on."""
        if not (self.on and was_on):
            return
        lo, hi = self._lo, self._hi
        self.estimate = tuple(min(max(e, lo[i]), hi[i]) for i, e in enumerate(estimate))  # type: ignore[assignment]
