"""Tests of the robust adaptive term: the Lyapunov matrix, the sliding weights, the stabilising
sign of theta_hat sign(S) (a closed-loop test that fails with the printed sign), projection,
the scalar shape and the PD-only mode."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from quad_common.adaptive import AdaptiveBound, AdaptiveParams, lyapunov_matrix, sliding_weights
from quad_common.params import ParameterError

SEED = 5501
KP = (25.0, 25.0, 25.0)
KD = (25.0, 25.0, 25.0)


# --------------------------------------------------------------------------------------------
# Lyapunov matrix and sliding weights
# --------------------------------------------------------------------------------------------


def test_lyapunov_matrix_solves_the_equation() -> None:
    rng = np.random.default_rng(SEED)
    cases = [(25.0, 25.0, 1.0), (50.0, 50.0, 1.0), (1.0, 0.3, 2.5)]
    cases += [
        (float(a), float(b), float(c)) for a, b, c in rng.uniform([0.1, 0.1, 0.1], [200, 100, 10], (30, 3))
    ]
    for kp, kd, l in cases:
        a = np.array([[0.0, 1.0], [-kp, -kd]])
        p = lyapunov_matrix(kp, kd, l)
        res = a.T @ p + p @ a + l * np.eye(2)
        assert np.max(np.abs(res)) < 1e-12 * max(1.0, l, kp)
        np.testing.assert_array_equal(p, p.T)
        assert np.all(np.linalg.eigvalsh(p) > 0.0)
        # Closed form of the per-axis solution.
        p12 = l / (2.0 * kp)
        p22 = (l + 2.0 * p12) / (2.0 * kd)
        assert p[0, 1] == pytest.approx(p12, rel=1e-12)
        assert p[1, 1] == pytest.approx(p22, rel=1e-12)


def test_lyapunov_matrix_equals_scipys_solver() -> None:
    from scipy.linalg import solve_continuous_lyapunov  # what the closed form replaced

    rng = np.random.default_rng(SEED + 1)
    cases = [(25.0, 25.0, 1.0), (50.0, 50.0, 1.0)]
    cases += [
        (float(a), float(b), float(c)) for a, b, c in rng.uniform([0.1, 0.1, 0.1], [200, 100, 10], (50, 3))
    ]
    for kp, kd, l in cases:
        a = np.array([[0.0, 1.0], [-kp, -kd]])
        ref = solve_continuous_lyapunov(a.T, -l * np.eye(2))
        np.testing.assert_allclose(lyapunov_matrix(kp, kd, l), 0.5 * (ref + ref.T), rtol=1e-10, atol=0.0)
    # Ill-conditioned A: the closed form is the more accurate one (scipy's Bartels-Stewart is off
    # by 3.5e-9 relative at kp = 1e-3, kd = 1e3; the closed form's residual is at rounding).
    for kp, kd, l in [(1e-3, 1e3, 1.0), (1e4, 1e-2, 0.1)]:
        a = np.array([[0.0, 1.0], [-kp, -kd]])
        p = lyapunov_matrix(kp, kd, l)
        ref = solve_continuous_lyapunov(a.T, -l * np.eye(2))
        res = np.abs(a.T @ p + p @ a + l * np.eye(2)).max()
        assert res <= np.abs(a.T @ ref + ref @ a + l * np.eye(2)).max()
        assert res < 1e-12 * np.abs(p).max() * max(kp, kd)


@pytest.mark.parametrize(("kp", "kd"), [(0.0, 1.0), (1.0, 0.0), (-1.0, 1.0), (1.0, float("nan"))])
def test_lyapunov_matrix_refuses_a_matrix_that_is_not_hurwitz(kp: float, kd: float) -> None:
    with pytest.raises(ValueError, match="kp and kd must be > 0"):
        lyapunov_matrix(kp, kd)


def test_paper_gains_weights() -> None:
    p12, p22 = sliding_weights(KP, KD)
    # paper-notes: p12 = 0.0200 and p22 = 0.0208 for kp = kd = 25.
    np.testing.assert_allclose(p12, (0.0200,) * 3, rtol=1e-12)
    np.testing.assert_allclose(p22, (0.0208,) * 3, rtol=1e-12)
    b = AdaptiveBound(AdaptiveParams(), (25.0, 50.0, 1.0), (25.0, 50.0, 2.0))
    s = b.sliding((1.0, -2.0, 0.5), (0.3, 0.7, -4.0))
    w12, w22 = sliding_weights((25.0, 50.0, 1.0), (25.0, 50.0, 2.0))
    expected = [
        w12[i] * e1 + w22[i] * e2 for i, (e1, e2) in enumerate(((1.0, 0.3), (-2.0, 0.7), (0.5, -4.0)))
    ]
    np.testing.assert_allclose(s, expected, rtol=1e-15)
    b.set_gains(KP, KD)
    np.testing.assert_allclose(b.p12, (0.02,) * 3, rtol=1e-12)


# --------------------------------------------------------------------------------------------
# The sign of the robust term, closed loop
# --------------------------------------------------------------------------------------------

DIST = (10.0, -7.0, 3.0)  # constant unknown disturbance per axis, m/s^2 (bound max 35)


def simulate(
    robust_sign: float, enabled: bool = True, dt: float = 1e-3, t_end: float = 20.0, printed: bool = False
):
    """de1 = e2, de2 = -kp e1 - kd e2 + d - robust_sign * r (forward Euler, small steps).

    r = AdaptiveBound.robust(S) is the term added to the control; robust_sign = +1 is the
    stabilising law, -1 the printed "- theta_hat sign(S)" applied by hand; ``printed`` selects
    the module's own ``robust_sign="printed"`` option instead. Returns the largest |e1| over the
    last second and the final estimate.
    """
    bound = AdaptiveBound(
        AdaptiveParams(
            enabled=enabled,
            gamma=1000.0,
            boundary_layer=0.0,
            maximum=(35.0,) * 3,
            robust_sign="printed" if printed else "stabilising",
        ),
        KP,
        KD,
    )
    e1, e2 = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
    n = round(t_end / dt)
    tail = 0.0
    for k in range(n):
        s = bound.sliding((e1[0], e1[1], e1[2]), (e2[0], e2[1], e2[2]))
        r = bound.robust(s)
        bound.update(s, dt)
        for i in range(3):
            de2 = -KP[i] * e1[i] - KD[i] * e2[i] + DIST[i] - robust_sign * r[i]
            e1[i] += dt * e2[i]
            e2[i] += dt * de2
        if k >= n - round(1.0 / dt):
            tail = max(tail, max(abs(v) for v in e1))
    return tail, bound.estimate


def test_robust_term_removes_the_steady_state_error() -> None:
    pd_tail, pd_est = simulate(+1.0, enabled=False)
    # PD only: e1 settles at d / kp.
    assert pd_tail == pytest.approx(max(abs(d) for d in DIST) / KP[0], rel=1e-6)
    assert pd_est == (0.0, 0.0, 0.0)
    tail, est = simulate(+1.0)
    assert tail < 1e-4  # vs 0.4 with PD only
    # The estimate stops growing once it bounds the disturbance: it ends at |d| per axis.
    np.testing.assert_allclose(est, [abs(d) for d in DIST], rtol=1e-4)


def test_printed_sign_makes_the_error_worse() -> None:
    pd_tail, _ = simulate(+1.0, enabled=False)
    tail, est = simulate(-1.0)
    assert tail > 1.5 * pd_tail
    # It winds the estimate up to its bound and settles at (|d| + theta_max) / kp.
    assert est == (35.0, 35.0, 35.0)
    assert tail == pytest.approx((10.0 + 35.0) / 25.0, rel=1e-6)
    # The module's "printed" option is exactly that negation.
    assert simulate(+1.0, printed=True) == (tail, est)


# --------------------------------------------------------------------------------------------
# Law details
# --------------------------------------------------------------------------------------------


def test_robust_is_theta_hat_sign_or_saturation() -> None:
    b = AdaptiveBound(AdaptiveParams(initial=(2.0, 3.0, 4.0)), KP, KD)
    assert b.robust((0.5, -1e-9, 0.0)) == (2.0, -3.0, 0.0)
    bl = AdaptiveBound(AdaptiveParams(initial=(2.0, 3.0, 4.0), boundary_layer=0.1), KP, KD)
    np.testing.assert_allclose(bl.robust((0.05, -0.5, -0.02)), (1.0, -3.0, -0.8), rtol=1e-15)


def test_printed_option_negates_the_robust_term_only() -> None:
    b = AdaptiveBound(AdaptiveParams(initial=(2.0, 3.0, 4.0), robust_sign="printed"), KP, KD)
    assert b.robust((0.5, -1e-9, 0.0)) == (-2.0, 3.0, 0.0)
    b.update((0.5, -0.5, 0.0), 0.1)
    np.testing.assert_allclose(b.estimate, (2.05, 3.05, 4.0), rtol=1e-15)  # adaptation unchanged


def test_update_integrates_gamma_abs_s() -> None:
    b = AdaptiveBound(AdaptiveParams(gamma=3.0, initial=(1.0, 1.0, 1.0)), KP, KD)
    b.update((0.2, -0.5, 0.0), 0.01)
    np.testing.assert_allclose(b.estimate, (1.0 + 3.0 * 0.2 * 0.01, 1.0 + 3.0 * 0.5 * 0.01, 1.0), rtol=1e-15)


def test_projection_keeps_the_estimate_in_bounds() -> None:
    prm = AdaptiveParams(
        gamma=50.0, initial=(1.0, 2.0, 3.0), minimum=(1.0, 2.0, 0.5), maximum=(4.0, 5.0, 6.0)
    )
    b = AdaptiveBound(prm, KP, KD)
    rng = np.random.default_rng(SEED + 1)
    for _ in range(2000):
        s = tuple(float(v) for v in rng.normal(scale=0.5, size=3))
        b.update(s, 0.01)
        for i in range(3):
            assert prm.minimum[i] <= b.estimate[i] <= prm.maximum[i]
    assert b.estimate == prm.maximum  # it only grows, so it ends at the upper bound
    b.update((1e9, -1e9, 1e9), 1.0)
    assert b.estimate == prm.maximum


def test_scalar_shape_drives_all_axes_by_sum_abs_s() -> None:
    b = AdaptiveBound(AdaptiveParams(shape="scalar", gamma=2.0), KP, KD)
    b.update((0.1, -0.2, 0.3), 0.5)
    np.testing.assert_allclose(b.estimate, (0.6,) * 3, rtol=1e-14)
    per_axis = AdaptiveBound(AdaptiveParams(shape="per_axis", gamma=2.0), KP, KD)
    per_axis.update((0.1, -0.2, 0.3), 0.5)
    np.testing.assert_allclose(per_axis.estimate, (0.1, 0.2, 0.3), rtol=1e-14)


def test_pd_mode_has_no_robust_term() -> None:
    b = AdaptiveBound(AdaptiveParams(enabled=False, initial=(5.0, 5.0, 5.0), gamma=10.0), KP, KD)
    assert b.estimate == (0.0, 0.0, 0.0)
    assert b.robust((1.0, -1.0, 2.0)) == (0.0, 0.0, 0.0)
    b.update((1.0, -1.0, 2.0), 1.0)
    assert b.estimate == (0.0, 0.0, 0.0)


def test_parameters_are_validated() -> None:
    with pytest.raises(ParameterError) as exc:
        AdaptiveParams(initial=(0.0, 40.0, 0.0))
    assert exc.value.key == "initial[1]"
    with pytest.raises(ParameterError) as exc:
        AdaptiveParams(gamma=-1.0)
    assert exc.value.key == "gamma"


# --------------------------------------------------------------------------------------------
# The written-out robust term and update against the per-axis loop form, float for float
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("shape", ["per_axis", "scalar"])
@pytest.mark.parametrize("eps", [0.0, 0.02])
@pytest.mark.parametrize("sign", ["stabilising", "printed"])
def test_robust_and_update_are_the_loop_form(shape: str, eps: float, sign: str) -> None:
    rng = np.random.default_rng(SEED)
    prm = AdaptiveParams(
        gamma=100.0,
        shape=shape,
        boundary_layer=eps,
        robust_sign=sign,
        minimum=(0.0, 0.1, 0.0),
        initial=(0.5, 0.2, 0.0),
        maximum=(2.0, 3.0, 0.75),
    )
    b = AdaptiveBound(prm, KP, KD)
    th = list(prm.initial)
    sgn = 1.0 if sign == "stabilising" else -1.0
    for i in range(2000):
        s = tuple(float(v) for v in rng.normal(size=3) * 10.0 ** rng.uniform(-4, 0))
        if i % 97 == 0:
            s = (0.0, -0.0, eps)
        want_rob = []
        for j in range(3):
            if eps > 0.0:
                z = s[j] / eps
                sw = 1.0 if z > 1.0 else (-1.0 if z < -1.0 else z)
            else:
                sw = 1.0 if s[j] > 0.0 else (-1.0 if s[j] < 0.0 else 0.0)
            want_rob.append(sgn * th[j] * sw)
        assert b.robust(s) == tuple(want_rob)
        g = prm.gamma * 1e-3
        incs = [g * (abs(s[0]) + abs(s[1]) + abs(s[2]))] * 3 if shape == "scalar" else [g * abs(x) for x in s]
        th = [min(max(th[j] + incs[j], prm.minimum[j]), prm.maximum[j]) for j in range(3)]
        b.update(s, 1e-3)
        assert b.estimate == tuple(th)
        assert [math.copysign(1.0, x) for x in b.estimate] == [math.copysign(1.0, x) for x in th]
    assert b.estimate[2] == prm.maximum[2]  # the projection was reached


# --------------------------------------------------------------------------------------------
# Not in the paper: the integral term, the dead zone, the super-twisting form
# --------------------------------------------------------------------------------------------


def simulate_layer(t_end: float = 30.0, dt: float = 1e-3, **opts):
    """The closed loop of ``simulate`` with a boundary layer eps = 0.02 and the stabilising sign;
    ``opts`` go to AdaptiveParams. Returns (mean e1 over the last second, bound)."""
    bound = AdaptiveBound(
        AdaptiveParams(gamma=1000.0, boundary_layer=0.02, maximum=(35.0,) * 3, **opts), KP, KD
    )
    e1, e2 = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
    n = round(t_end / dt)
    last = round(1.0 / dt)
    acc = [0.0, 0.0, 0.0]
    for k in range(n):
        s = bound.sliding((e1[0], e1[1], e1[2]), (e2[0], e2[1], e2[2]))
        r = bound.robust(s)
        bound.update(s, dt)
        for i in range(3):
            de2 = -KP[i] * e1[i] - KD[i] * e2[i] + DIST[i] - r[i]
            e1[i] += dt * e2[i]
            e2[i] += dt * de2
            if k >= n - last:
                acc[i] += e1[i] / last
    return acc, bound


def test_the_boundary_layer_leaves_its_closed_form_offset() -> None:
    """Inside the layer theta_hat sat(S/eps) is the gain theta_hat / eps on S; theta_hat grows until
    its bound (|S| > 0 for ever), so e1 settles at d / (kp + theta_max p12 / eps)."""
    e1, bound = simulate_layer()
    assert bound.estimate == (35.0, 35.0, 35.0)
    p12 = bound.p12[0]
    np.testing.assert_allclose(e1, [d / (KP[0] + 35.0 * p12 / 0.02) for d in DIST], rtol=1e-3)


def test_the_integral_term_removes_the_layers_offset_and_learns_the_disturbance() -> None:
    """With d_hat' = gamma_I S the constant disturbance is carried by d_hat (-> d per axis) and e1 -> 0
    whatever the layer; with the dead zone theta_hat stops once |S| stays inside the layer, far
    below its bound."""
    e1, bound = simulate_layer(integral_gain=(1000.0,) * 3, integral_limit=(40.0,) * 3, dead_zone=True)
    assert max(abs(v) for v in e1) < 1e-5  # against 0.16 m without it (the test above)
    np.testing.assert_allclose(bound.integral, DIST, rtol=1e-4)
    assert max(bound.estimate) < 5.0
    # Without the dead zone too: S -> 0 exponentially, so integral |S| dt converges and theta_hat stops
    # (in flight, with disturbances that vary, |S| does not vanish and theta_hat reaches its bound).
    e1, bound = simulate_layer(integral_gain=(1000.0,) * 3, integral_limit=(40.0,) * 3)
    assert max(abs(v) for v in e1) < 1e-5 and max(bound.estimate) < 35.0
    # The projection of d_hat: bounded at 5, the rest is left to the layer's gain.
    e1, bound = simulate_layer(integral_gain=(1000.0,) * 3, integral_limit=(5.0,) * 3)
    assert bound.integral[:2] == (5.0, -5.0) and bound.integral[2] == pytest.approx(3.0, rel=1e-6)
    assert e1[0] == pytest.approx((DIST[0] - 5.0) / (KP[0] + 35.0 * bound.p12[0] / 0.02), rel=1e-4)


def test_integral_dead_zone_and_super_twisting_are_the_written_forms() -> None:
    prm = AdaptiveParams(
        gamma=10.0,
        boundary_layer=0.1,
        initial=(2.0, 2.0, 2.0),
        integral_gain=(100.0, 0.0, 50.0),
        integral_limit=(1.0, 1.0, 0.02),
        dead_zone=True,
    )
    b = AdaptiveBound(prm, KP, KD)
    assert b.robust((0.05, 0.2, -0.05)) == (1.0, 2.0, -1.0)  # d_hat = 0 at first
    b.update((0.05, 0.2, -0.05), 0.01)
    # theta_hat: only the axis outside the layer adapts; d_hat += gamma_I S dt, projected.
    assert b.estimate == (2.0, 2.0 + 10.0 * 0.01 * 0.2, 2.0)
    assert b.integral == (100.0 * 0.01 * 0.05, 0.0, -0.02)
    assert b.robust((0.05, 0.2, -0.05)) == (1.0 + 0.05, 2.02, -1.0 - 0.02)
    st = AdaptiveBound(dataclasses.replace(prm, robust_term="super_twisting", dead_zone=False), KP, KD)
    np.testing.assert_allclose(st.robust((0.025, -0.4, 0.0)), (2.0 * 0.5, -2.0, 0.0), rtol=1e-15)
    st.update((0.025, -0.4, -1e-9), 0.01)  # super-twisting: d_hat driven by gamma_I sign(S)
    assert st.integral == (100.0 * 0.01, 0.0, -0.02)
    # Carried over a reconfiguration, projected onto the new interval.
    again = AdaptiveBound(dataclasses.replace(prm, integral_limit=(0.5, 1.0, 1.0)), KP, KD)
    again.keep(b.estimate, True, (0.7, 0.0, -0.02))
    assert again.integral == (0.5, 0.0, -0.02)
    with pytest.raises(ParameterError) as exc:
        AdaptiveParams(integral_limit=(1.0, -1.0, 0.0))
    assert exc.value.key == "integral_limit[1]"


# --------------------------------------------------------------------------------------------
# Around the law: anti-windup holds and leakage
# --------------------------------------------------------------------------------------------


def _bound(**kw: object) -> AdaptiveBound:
    prm = AdaptiveParams(gamma=10.0, maximum=(50.0, 50.0, 50.0), **kw)  # type: ignore[arg-type]
    return AdaptiveBound(prm, KP, KD)


def test_an_axis_is_held_only_while_s_drives_its_output_into_the_clamp() -> None:
    s = (0.5, -0.5, 0.5)
    b = _bound(hold_when_saturated=True, integral_gain=(4.0, 4.0, 4.0), integral_limit=(9.0, 9.0, 9.0))
    # x clamped from above with S_x > 0: held; y clamped from above with S_y < 0: S pulls it out,
    # not held; z free.
    b.update(s, 0.1, sat=(1.0, 1.0, 0.0))
    assert b.estimate == (0.0, pytest.approx(0.5), pytest.approx(0.5))
    assert b.integral == (0.0, pytest.approx(-0.2), pytest.approx(0.2))
    # Clamped from below: S < 0 holds, S > 0 does not.
    b.update(s, 0.1, sat=(-1.0, -1.0, -1.0))
    assert b.estimate == (pytest.approx(0.5), pytest.approx(0.5), pytest.approx(1.0))
    # Without the key the directions are ignored: as printed, it integrates through the clamp.
    plain = _bound()
    plain.update(s, 0.1, sat=(1.0, 1.0, 1.0))
    assert plain.estimate == pytest.approx((0.5, 0.5, 0.5))


def test_the_scalar_estimate_is_held_when_any_axis_is() -> None:
    b = _bound(hold_when_saturated=True, shape="scalar")
    b.update((0.5, -0.5, 0.5), 0.1, sat=(0.0, -1.0, 0.0))
    assert b.estimate == (0.0, 0.0, 0.0)
    b.update((0.5, -0.5, 0.5), 0.1, sat=(0.0, 1.0, 0.0))
    assert b.estimate == pytest.approx((1.5, 1.5, 1.5))


def test_ground_hold_height() -> None:
    b = _bound(ground_hold_height=0.02)
    assert b.held_on_ground(0.0) and b.held_on_ground(0.019)
    assert not b.held_on_ground(0.02)
    # 0 holds never, even below the ground plane (contact leaves z at -1e-12 and the like)
    assert not _bound().held_on_ground(-1e-9)
    # switched off with the adaptation
    assert not _bound(ground_hold_height=0.02, enabled=False).held_on_ground(0.0)


def test_leakage_decays_the_estimate_geometrically_and_balances_gamma_abs_s() -> None:
    sigma, dt = 2.0, 0.01
    b = _bound(leakage=sigma, initial=(1.0, 1.0, 1.0))
    b.estimate = (11.0, 6.0, 1.0)
    for _ in range(50):
        b.update((0.0, 0.0, 0.0), dt)
    # theta - initial shrinks by (1 - sigma dt) per step; at the initial value it stays
    r = (1.0 - sigma * dt) ** 50
    assert b.estimate == pytest.approx((1.0 + 10.0 * r, 1.0 + 5.0 * r, 1.0), rel=1e-12)
    # Under a constant |S| the estimate settles where Gamma |S| = sigma (theta - initial).
    for _ in range(5000):
        b.update((0.3, -0.3, 0.0), dt)
    assert b.estimate == pytest.approx((1.0 + 10.0 * 0.3 / sigma, 1.0 + 10.0 * 0.3 / sigma, 1.0), rel=1e-9)
    # Without leakage it only grows.
    plain = _bound()
    plain.estimate = (11.0, 6.0, 1.0)
    plain.update((0.0, 0.0, 0.0), dt)
    assert plain.estimate == (11.0, 6.0, 1.0)


def test_hold_and_leakage_parameters_are_validated() -> None:
    for key in ("ground_hold_height", "leakage"):
        with pytest.raises(ParameterError, match=key):
            AdaptiveParams(**{key: -1.0})  # type: ignore[arg-type]
