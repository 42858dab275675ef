"""Frames, rotations and Euler-angle kinematics (plain floats, hot-path friendly; every function
is a kernel, :mod:`quad_common.kernels`).

Conventions (REP 103):
- World frame ``world``: ENU, z up. Body frame ``base_link``: FLU (x forward, y left, z up).
- Euler angles ZYX: yaw ``psi`` about world z, then pitch ``theta`` about the new y, then roll
  ``phi`` about the new x. ``R = Rz(psi) Ry(theta) Rx(phi)`` maps body vectors to world.
- Quaternions are ``(w, x, y, z)``, Hamilton, body to world, unit norm.
- Matrices are row-major 3x3 tuples of tuples; vectors are 3-tuples of floats. Angles in rad.

Paper eq. (2) prints R_t with two wrong entries: (1,1) is cos(theta) cos(psi), not
cos(phi) cos(psi), and (3,1) is -sin(theta), not -sin(phi). :func:`rotation_matrix` is the
standard (corrected) matrix; ``test_frames`` checks it against composed elementary rotations.
"""

from __future__ import annotations

import math

from quad_common.kernels import kernel

Vec3 = tuple[float, float, float]
Mat3 = tuple[Vec3, Vec3, Vec3]
Quat = tuple[float, float, float, float]

__all__ = [
    "Mat3",
    "Quat",
    "Vec3",
    "body_rates_from_euler",
    "body_rates_matrix",
    "coriolis_term",
    "cross",
    "euler_from_matrix",
    "euler_from_quat",
    "euler_rates_from_body",
    "mat_t_vec",
    "mat_vec",
    "matrix_from_quat",
    "quat_from_euler",
    "quat_multiply",
    "quat_normalize",
    "quat_rotate",
    "quat_rotate_inverse",
    "rotation_matrix",
    "wrap_angle",
]


@kernel
def rotation_matrix(phi: float, theta: float, psi: float) -> Mat3:
    """R_t(phi, theta, psi), body to world, ZYX (paper eq. 2, corrected)."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    return (
        (ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp),
        (ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp),
        (-st, sf * ct, cf * ct),
    )


@kernel
def euler_from_matrix(r: Mat3) -> Vec3:
    """ZYX Euler angles (phi, theta, psi) of a rotation matrix; theta in [-pi/2, pi/2]."""
    s = -r[2][0]
    s = 1.0 if s > 1.0 else (-1.0 if s < -1.0 else s)
    return (math.atan2(r[2][1], r[2][2]), math.asin(s), math.atan2(r[1][0], r[0][0]))


@kernel
def quat_from_euler(phi: float, theta: float, psi: float) -> Quat:
    """Unit quaternion (w, x, y, z) of the ZYX angles."""
    cf, sf = math.cos(0.5 * phi), math.sin(0.5 * phi)
    ct, st = math.cos(0.5 * theta), math.sin(0.5 * theta)
    cp, sp = math.cos(0.5 * psi), math.sin(0.5 * psi)
    return (
        cp * ct * cf + sp * st * sf,
        cp * ct * sf - sp * st * cf,
        cp * st * cf + sp * ct * sf,
        sp * ct * cf - cp * st * sf,
    )


@kernel
def euler_from_quat(q: Quat) -> Vec3:
    """ZYX Euler angles (phi, theta, psi) of a unit quaternion (w, x, y, z)."""
    w, x, y, z = q
    s = 2.0 * (w * y - z * x)
    s = 1.0 if s > 1.0 else (-1.0 if s < -1.0 else s)
    return (
        math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y)),
        math.asin(s),
        math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)),
    )


@kernel
def matrix_from_quat(q: Quat) -> Mat3:
    """Rotation matrix (body to world) of a unit quaternion (w, x, y, z)."""
    w, x, y, z = q
    return (
        (1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)),
        (2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)),
        (2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)),
    )


@kernel
def quat_multiply(a: Quat, b: Quat) -> Quat:
    """Hamilton product a * b."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


@kernel
def quat_normalize(q: Quat) -> Quat:
    """q / |q|, with the sign chosen so that w >= 0."""
    w, x, y, z = q
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if w < 0.0:
        n = -n
    return (w / n, x / n, y / n, z / n)


@kernel
def quat_rotate(q: Quat, v: Vec3) -> Vec3:
    """R(q) v: a body vector expressed in the world frame."""
    return mat_vec(matrix_from_quat(q), v)


@kernel
def quat_rotate_inverse(q: Quat, v: Vec3) -> Vec3:
    """R(q)^T v: a world vector expressed in the body frame."""
    return mat_t_vec(matrix_from_quat(q), v)


@kernel
def body_rates_matrix(phi: float, theta: float) -> Mat3:
    """B(Theta) of paper eq. (3): body rates Omega = B dTheta."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    return ((1.0, 0.0, -st), (0.0, cf, ct * sf), (0.0, -sf, cf * ct))


@kernel
def body_rates_from_euler(phi: float, theta: float, dphi: float, dtheta: float, dpsi: float) -> Vec3:
    """Omega = B(Theta) dTheta, rad/s (body FLU)."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    return (dphi - st * dpsi, cf * dtheta + ct * sf * dpsi, -sf * dtheta + cf * ct * dpsi)


@kernel
def euler_rates_from_body(phi: float, theta: float, p: float, q: float, r: float) -> Vec3:
    """dTheta = B(Theta)^-1 Omega, rad/s. Singular at theta = +-pi/2 (gimbal lock)."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, tt = math.cos(theta), math.tan(theta)
    return (p + sf * tt * q + cf * tt * r, cf * q - sf * r, (sf * q + cf * r) / ct)


@kernel
def coriolis_term(phi: float, theta: float, dphi: float, dtheta: float, dpsi: float) -> Vec3:
    """D(Theta, dTheta) of paper eq. (9): dOmega = B ddTheta + D (eq. 8, corrected)."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    return (
        -ct * dtheta * dpsi,
        -sf * dphi * dtheta + cf * ct * dphi * dpsi - sf * st * dtheta * dpsi,
        -cf * dphi * dtheta - sf * ct * dphi * dpsi - cf * st * dtheta * dpsi,
    )


@kernel
def mat_vec(m: Mat3, v: Vec3) -> Vec3:
    """m v."""
    return (
        m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2],
        m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2],
        m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2],
    )


@kernel
def mat_t_vec(m: Mat3, v: Vec3) -> Vec3:
    """m^T v."""
    return (
        m[0][0] * v[0] + m[1][0] * v[1] + m[2][0] * v[2],
        m[0][1] * v[0] + m[1][1] * v[1] + m[2][1] * v[2],
        m[0][2] * v[0] + m[1][2] * v[1] + m[2][2] * v[2],
    )


@kernel
def cross(a: Vec3, b: Vec3) -> Vec3:
    """a x b."""
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@kernel
def wrap_angle(a: float) -> float:
    """a wrapped to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi
