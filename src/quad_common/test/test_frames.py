"""Closed-form tests of quad_common.frames: the ZYX rotation (eq. 2 corrected), quaternions,
B(Theta) of eq. (3), and eq. (8) corrected (dOmega = B ddTheta + D, D of eq. 9)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quad_common.frames import (
    body_rates_from_euler,
    body_rates_matrix,
    coriolis_term,
    cross,
    euler_from_matrix,
    euler_from_quat,
    euler_rates_from_body,
    mat_t_vec,
    mat_vec,
    matrix_from_quat,
    quat_from_euler,
    quat_multiply,
    quat_normalize,
    quat_rotate,
    quat_rotate_inverse,
    rotation_matrix,
    wrap_angle,
)

SEED = 20240611
N = 300

# Strategies: roll and yaw over the full circle, pitch away from gimbal lock.
ANG = st.floats(-math.pi + 1e-6, math.pi - 1e-6, allow_nan=False)
PITCH = st.floats(-1.5, 1.5, allow_nan=False)
RATE = st.floats(-5.0, 5.0, allow_nan=False)
COMP = st.floats(-10.0, 10.0, allow_nan=False)
FAST = settings(derandomize=True, max_examples=200, deadline=None)


def rx(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def ry(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def elementary(phi: float, theta: float, psi: float) -> np.ndarray:
    """Rz(psi) Ry(theta) Rx(phi): body to world, ZYX."""
    return rz(psi) @ ry(theta) @ rx(phi)


def printed_eq2(phi: float, theta: float, psi: float) -> np.ndarray:
    """Eq. (2) exactly as printed: (1,1) = C_phi C_psi and (3,1) = -S_phi."""
    r = elementary(phi, theta, psi)
    r[0, 0] = math.cos(phi) * math.cos(psi)
    r[2, 0] = -math.sin(phi)
    return r


def b_eq3(phi: float, theta: float) -> np.ndarray:
    """B(Theta) of eq. (3), built independently."""
    return np.array(
        [
            [1.0, 0.0, -math.sin(theta)],
            [0.0, math.cos(phi), math.cos(theta) * math.sin(phi)],
            [0.0, -math.sin(phi), math.cos(phi) * math.cos(theta)],
        ]
    )


def angles(rng: np.random.Generator) -> tuple[float, float, float]:
    return (
        float(rng.uniform(-math.pi, math.pi)),
        float(rng.uniform(-1.5, 1.5)),
        float(rng.uniform(-math.pi, math.pi)),
    )


def rand_quat(rng: np.random.Generator) -> tuple[float, float, float, float]:
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    return tuple(float(v) for v in q)  # type: ignore[return-value]


# --------------------------------------------------------------------------------------------
# Rotation matrix
# --------------------------------------------------------------------------------------------


def test_rotation_orthonormal_det_one() -> None:
    rng = np.random.default_rng(SEED)
    for _ in range(N):
        r = np.array(rotation_matrix(*angles(rng)))
        np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-14)
        assert abs(np.linalg.det(r) - 1.0) < 1e-14


@FAST
@given(ANG, PITCH, ANG)
def test_rotation_equals_elementary_composition(phi: float, theta: float, psi: float) -> None:
    np.testing.assert_allclose(
        np.array(rotation_matrix(phi, theta, psi)), elementary(phi, theta, psi), atol=1e-14
    )


def test_rotation_is_not_the_printed_eq2() -> None:
    rng = np.random.default_rng(SEED + 1)
    for _ in range(N):
        a = angles(rng)
        r = np.array(rotation_matrix(*a))
        p = printed_eq2(*a)
        # The two printed entries differ from the code's by exactly these amounts ...
        assert r[0, 0] - p[0, 0] == pytest.approx(
            (math.cos(a[1]) - math.cos(a[0])) * math.cos(a[2]), abs=1e-15
        )
        assert r[2, 0] - p[2, 0] == pytest.approx(math.sin(a[0]) - math.sin(a[1]), abs=1e-15)
        # ... which is a real difference for generic angles.
        if abs(math.sin(a[0]) - math.sin(a[1])) > 1e-2:
            assert np.max(np.abs(r - p)) > 1e-2
    # A generic example, and the printed matrix is not even a rotation there.
    a = (0.7, -0.3, 1.1)
    p = printed_eq2(*a)
    assert np.max(np.abs(np.array(rotation_matrix(*a)) - p)) > 0.1
    assert np.max(np.abs(p @ p.T - np.eye(3))) > 0.1


def test_rotation_columns_are_body_axes() -> None:
    # Pure yaw of +90 deg: body x (forward) points to world +y (north) in ENU.
    r = rotation_matrix(0.0, 0.0, 0.5 * math.pi)
    np.testing.assert_allclose(mat_vec(r, (1.0, 0.0, 0.0)), (0.0, 1.0, 0.0), atol=1e-15)
    # Positive pitch tips the nose down (FLU: +y left, right-handed): body x gets a -z component.
    r = rotation_matrix(0.0, 0.3, 0.0)
    np.testing.assert_allclose(mat_vec(r, (1.0, 0.0, 0.0)), (math.cos(0.3), 0.0, -math.sin(0.3)), atol=1e-15)


# --------------------------------------------------------------------------------------------
# Quaternions and round trips
# --------------------------------------------------------------------------------------------


@FAST
@given(ANG, PITCH, ANG)
def test_euler_quat_euler_round_trip(phi: float, theta: float, psi: float) -> None:
    q = quat_from_euler(phi, theta, psi)
    assert abs(sum(v * v for v in q) - 1.0) < 1e-14
    np.testing.assert_allclose(euler_from_quat(q), (phi, theta, psi), atol=1e-9)


@FAST
@given(ANG, PITCH, ANG)
def test_euler_matrix_euler_round_trip(phi: float, theta: float, psi: float) -> None:
    np.testing.assert_allclose(
        euler_from_matrix(rotation_matrix(phi, theta, psi)), (phi, theta, psi), atol=1e-9
    )


@FAST
@given(ANG, PITCH, ANG)
def test_quat_matrix_equals_euler_matrix(phi: float, theta: float, psi: float) -> None:
    np.testing.assert_allclose(
        np.array(matrix_from_quat(quat_from_euler(phi, theta, psi))), elementary(phi, theta, psi), atol=1e-14
    )


def test_random_quat_round_trips() -> None:
    rng = np.random.default_rng(SEED + 2)
    for _ in range(N):
        q = rand_quat(rng)
        r = np.array(matrix_from_quat(q))
        np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-14)
        assert abs(np.linalg.det(r) - 1.0) < 1e-14
        e = euler_from_quat(q)
        np.testing.assert_allclose(euler_from_matrix(matrix_from_quat(q)), e, atol=1e-9)
        q2 = quat_from_euler(*e)
        sign = 1.0 if np.dot(q, q2) > 0 else -1.0  # q and -q are the same rotation
        np.testing.assert_allclose(np.array(q2) * sign, q, atol=1e-9)


def test_quat_rotate_equals_matrix_product() -> None:
    rng = np.random.default_rng(SEED + 3)
    for _ in range(N):
        q = rand_quat(rng)
        v = tuple(float(x) for x in rng.normal(size=3))
        r = np.array(matrix_from_quat(q))
        np.testing.assert_allclose(quat_rotate(q, v), r @ np.array(v), atol=1e-13)
        np.testing.assert_allclose(quat_rotate_inverse(q, v), r.T @ np.array(v), atol=1e-13)
        np.testing.assert_allclose(mat_t_vec(tuple(map(tuple, r)), v), r.T @ np.array(v), atol=1e-13)
        # Hamilton product: rotating by q directly equals q (0, v) q*.
        qv = quat_multiply(quat_multiply(q, (0.0, *v)), (q[0], -q[1], -q[2], -q[3]))
        assert abs(qv[0]) < 1e-13
        np.testing.assert_allclose(qv[1:], quat_rotate(q, v), atol=1e-13)


def test_quat_multiply_composes_rotations() -> None:
    rng = np.random.default_rng(SEED + 4)
    for _ in range(100):
        a, b = rand_quat(rng), rand_quat(rng)
        np.testing.assert_allclose(
            np.array(matrix_from_quat(quat_multiply(a, b))),
            np.array(matrix_from_quat(a)) @ np.array(matrix_from_quat(b)),
            atol=1e-13,
        )
    # ZYX: q(phi, theta, psi) = qz(psi) qy(theta) qx(phi).
    phi, theta, psi = 0.4, -0.7, 2.2
    qz = (math.cos(psi / 2), 0.0, 0.0, math.sin(psi / 2))
    qy = (math.cos(theta / 2), 0.0, math.sin(theta / 2), 0.0)
    qx = (math.cos(phi / 2), math.sin(phi / 2), 0.0, 0.0)
    np.testing.assert_allclose(
        quat_multiply(qz, quat_multiply(qy, qx)), quat_from_euler(phi, theta, psi), atol=1e-15
    )


def test_quat_normalize() -> None:
    q = quat_normalize((-2.0, 1.0, 0.5, -0.25))
    n = math.sqrt(4.0 + 1.0 + 0.25 + 0.0625)
    np.testing.assert_allclose(q, (2.0 / n, -1.0 / n, -0.5 / n, 0.25 / n), atol=1e-15)
    assert q[0] >= 0.0


def test_cross_and_wrap() -> None:
    rng = np.random.default_rng(SEED + 5)
    for _ in range(50):
        a, b = rng.normal(size=3), rng.normal(size=3)
        np.testing.assert_allclose(cross(tuple(a), tuple(b)), np.cross(a, b), atol=1e-14)
    for a in np.linspace(-20.0, 20.0, 401):
        w = wrap_angle(float(a))
        assert -math.pi <= w < math.pi
        assert abs(math.remainder(w - a, 2.0 * math.pi)) < 1e-12
    assert wrap_angle(math.pi) == pytest.approx(-math.pi)


# --------------------------------------------------------------------------------------------
# Euler kinematics: B(Theta) of eq. (3), its inverse, and eq. (8) corrected
# --------------------------------------------------------------------------------------------


@FAST
@given(ANG, PITCH, RATE, RATE, RATE)
def test_body_rates_is_b_of_eq3(phi: float, theta: float, dphi: float, dtheta: float, dpsi: float) -> None:
    b = b_eq3(phi, theta)
    np.testing.assert_allclose(np.array(body_rates_matrix(phi, theta)), b, atol=1e-15)
    om = body_rates_from_euler(phi, theta, dphi, dtheta, dpsi)
    np.testing.assert_allclose(om, b @ np.array([dphi, dtheta, dpsi]), atol=1e-13)
    np.testing.assert_allclose(euler_rates_from_body(phi, theta, *om), (dphi, dtheta, dpsi), atol=1e-10)


def test_euler_rates_is_inverse_of_b() -> None:
    rng = np.random.default_rng(SEED + 6)
    for _ in range(N):
        phi, theta, _ = angles(rng)
        om = rng.normal(size=3)
        d = euler_rates_from_body(phi, theta, *om)
        np.testing.assert_allclose(np.linalg.solve(b_eq3(phi, theta), om), d, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(body_rates_from_euler(phi, theta, *d), om, atol=1e-10)


def _trajectory(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A smooth Euler trajectory Theta(t) (sines) with its analytic first and second derivative."""
    amp = np.array([0.8, 0.6, 2.0])
    w = np.array([1.3, 2.1, 0.7])
    c = np.array([0.2, -0.4, 1.0])
    th = amp * np.sin(w * t + c)
    dth = amp * w * np.cos(w * t + c)
    ddth = -amp * w * w * np.sin(w * t + c)
    return th, dth, ddth


def test_body_rates_from_rotation_derivative() -> None:
    # Independent of eq. (3): [Omega]x = R^T dR/dt for R(Theta(t)), by central differences.
    h = 1e-6
    for t in np.linspace(0.0, 6.0, 61):
        th, dth, _ = _trajectory(float(t))
        rp = np.array(rotation_matrix(*_trajectory(float(t) + h)[0]))
        rm = np.array(rotation_matrix(*_trajectory(float(t) - h)[0]))
        r = np.array(rotation_matrix(*th))
        w = r.T @ (rp - rm) / (2.0 * h)
        om = (w[2, 1], w[0, 2], w[1, 0])
        np.testing.assert_allclose(body_rates_from_euler(th[0], th[1], *dth), om, atol=1e-8)


def test_eq8_corrected_with_coriolis_term() -> None:
    # d/dt (B(Theta) dTheta) = B ddTheta + D(Theta, dTheta): eq. (8) corrected, D of eq. (9).
    h = 1e-5
    worst = 0.0
    for t in np.linspace(0.0, 6.0, 121):
        t = float(t)
        thp, dthp, _ = _trajectory(t + h)
        thm, dthm, _ = _trajectory(t - h)
        fd = (
            np.array(body_rates_from_euler(thp[0], thp[1], *dthp))
            - np.array(body_rates_from_euler(thm[0], thm[1], *dthm))
        ) / (2.0 * h)
        th, dth, ddth = _trajectory(t)
        rhs = b_eq3(th[0], th[1]) @ ddth + np.array(coriolis_term(th[0], th[1], *dth))
        worst = max(worst, float(np.max(np.abs(fd - rhs))))
        # Without D the identity fails: the term matters on this trajectory.
        assert np.max(np.abs(fd - b_eq3(th[0], th[1]) @ ddth)) > 1e-3 or np.max(np.abs(rhs)) < 1e-3
    assert worst < 1e-7
