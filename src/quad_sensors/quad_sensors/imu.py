"""Inertial measurement unit: gyro, accelerometer and an AHRS attitude estimate.

The paper processes the on-board gyros and accelerometers "at about 300 Hz". The default rate
is 1000/3 Hz = 333.3 Hz, decimation 3 of the 1 kHz base step (300 Hz itself is not an integer
decimation of 1 kHz).

Model, per sample j at t_j = j T (T = n dt the sample interval, rate f = 1/T):

- gyro  ``w_m = w + b_g + n_g``, ``n_g ~ N(0, (N_g sqrt(f))^2)`` per axis, with ``N_g`` the noise
  density (rad/s/sqrt(Hz)) and ``w`` the true body rate;
- accel ``f_m = R^T (a + g e3) + b_a + n_a``: the specific force in the body frame, ``a`` the
  world kinematic acceleration (gravity not included), ``R`` body to world. At rest it reads
  ``+g`` on body z; in free fall it reads zero;
- biases ``b_{j+1} = b_j + K sqrt(T) w_j``, ``w_j ~ N(0, 1)``, ``K`` the bias random-walk
  (instability) density (rad/s^2/sqrt(Hz) for the gyro, m/s^3/sqrt(Hz) for the accel), starting
  from the constant initial bias. Sample j carries ``b_j``, so ``Var b(t) = K^2 t`` exactly;
- orientation: the truth turned by a small random body-frame rotation vector with independent
  N(0, attitude_noise^2) components (an AHRS estimate): ``q_m = q * exp(d/2)``.

Every noise channel has its own generator, so setting one density to zero changes nothing in
the others. Zero noise, zero walk and zero initial bias give the truth exactly. The noise of
1024 samples is drawn at a time (numpy, per channel), the per-sample work is plain floats.

Default densities are those of the ADIS16448 used by the RotorS/PX4 Gazebo IMU plugin
(gyro 3.39e-4 rad/s/sqrt(Hz), 3.88e-5 rad/s^2/sqrt(Hz); accel 4e-3 m/s^2/sqrt(Hz),
6e-3 m/s^3/sqrt(Hz)).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from quad_common.frames import Quat, Vec3, matrix_from_quat
from quad_common.kernels import kernel
from quad_common.params import Params, check_len, check_nonneg, check_positive, check_range
from quad_common.schedule import decimation
from quad_common.wire import ImuSample, Odom
from quad_sensors.noise import RowSource, normal_block, random_walk_block, rotation_block, spawn

__all__ = ["NOISE_WIDTH", "Imu", "ImuCoefficients", "ImuParams", "imu_sample"]

_new_tuple = tuple.__new__
"""Builds a NamedTuple from a tuple of its fields without the Python-level ``__new__``."""


@dataclass(frozen=True)
class ImuParams(Params):
    """IMU model parameters."""

    enabled: bool = True
    """Produce IMU samples."""
    rate_hz: float = 1000.0 / 3.0
    """Sample rate, Hz ("about 300 Hz"; must be an integer decimation of the base step)."""
    gyro_noise_density: float = 3.39198e-4
    """Gyro white-noise density, rad/s/sqrt(Hz); discrete std = density * sqrt(rate)."""
    gyro_bias_walk_density: float = 3.8765e-5
    """Gyro bias random-walk (instability) density, rad/s^2/sqrt(Hz)."""
    gyro_bias_initial: Vec3 = (0.0, 0.0, 0.0)
    """Gyro bias at t = 0, rad/s (body)."""
    accel_noise_density: float = 4.0e-3
    """Accelerometer white-noise density, m/s^2/sqrt(Hz)."""
    accel_bias_walk_density: float = 6.0e-3
    """Accelerometer bias random-walk density, m/s^3/sqrt(Hz)."""
    accel_bias_initial: Vec3 = (0.0, 0.0, 0.0)
    """Accelerometer bias at t = 0, m/s^2 (body)."""
    attitude_noise: float = 0.002
    """Std of the orientation estimate error per body axis, rad (0: exactly the truth)."""

    def validate(self) -> None:
        check_positive(self, "rate_hz")
        check_nonneg(
            self,
            "gyro_noise_density",
            "gyro_bias_walk_density",
            "accel_noise_density",
            "accel_bias_walk_density",
        )
        check_len(self, "gyro_bias_initial", 3)
        check_len(self, "accel_bias_initial", 3)
        check_range(self, "attitude_noise", 0.0, 0.5)


NOISE_WIDTH = 10
"""Values per noise row: gyro error (3), accel error (3), attitude error quaternion (4)."""


class ImuCoefficients(NamedTuple):
    """What :func:`imu_sample` needs of one IMU (``Imu.coefficients``)."""

    g: float
    """Gravity, m/s^2."""
    gyro_err: bool
    """The gyro has noise, a bias walk or an initial bias (the row's gyro error is added)."""
    accel_err: bool
    """The accelerometer has noise, a bias walk or an initial bias."""
    att_err: bool
    """The attitude estimate has noise."""
    noisy: bool
    """Any of the three: a noise row is drawn per sample (else none is, and ``e`` is ignored)."""


@kernel
def imu_sample(
    c: ImuCoefficients, q: Quat, om: Vec3, accel_world: Vec3, e: Sequence[float]
) -> tuple[Quat, Vec3, Vec3]:
    """(orientation, gyro, specific force) of the IMU sample of the true orientation ``q``, body
    rates ``om`` and world kinematic acceleration ``accel_world`` (m/s^2); ``e`` the sample's noise
    row (:data:`NOISE_WIDTH` values, read only when ``c.noisy``)."""
    w, x, y, z = q
    # R^T (a + g e3) with R = matrix_from_quat(q).
    ax, ay, az = accel_world
    az = az + c.g
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = matrix_from_quat(q)
    fx = r00 * ax + r10 * ay + r20 * az
    fy = r01 * ax + r11 * ay + r21 * az
    fz = r02 * ax + r12 * ay + r22 * az
    if c.gyro_err:
        om = (om[0] + e[0], om[1] + e[1], om[2] + e[2])
    if c.accel_err:
        fx += e[3]
        fy += e[4]
        fz += e[5]
    if c.att_err:
        bw, bx, by, bz = e[6], e[7], e[8], e[9]
        # q * dq (Hamilton), renormalised; keeps the sign of q.
        qw = w * bw - x * bx - y * by - z * bz
        qx = w * bx + x * bw + y * bz - z * by
        qy = w * by - x * bz + y * bw + z * bx
        qz = w * bz + x * by - y * bx + z * bw
        s = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        q = (qw * s, qx * s, qy * s, qz * s)
    return q, om, (fx, fy, fz)


_NO_ROW = (0.0,) * NOISE_WIDTH


class Imu:
    """The IMU of one vehicle. ``sample`` is called at the steps it is due (every ``n`` steps).

    ``rng`` feeds five independent channels (gyro noise, gyro walk, accel noise, accel walk,
    attitude), ``dt`` is the base step (s), ``g`` gravity (m/s^2). The noise of ``BLOCK_ROWS``
    samples is drawn at once (biases included, as a cumulative sum of the increments).
    """

    BLOCK_ROWS = 1024

    def __init__(self, params: ImuParams, rng: np.random.Generator, dt: float, g: float = 9.81) -> None:
        self.params = params
        self.n = decimation(params.rate_hz, dt, "imu.rate_hz")
        """Decimation of the base step."""
        period = self.n * dt
        root_rate = math.sqrt(1.0 / period)
        root_period = math.sqrt(period)
        self._ch = spawn(rng, 5)
        self._std = (
            params.gyro_noise_density * root_rate,
            params.gyro_bias_walk_density * root_period,
            params.accel_noise_density * root_rate,
            params.accel_bias_walk_density * root_period,
            params.attitude_noise,
        )
        self._bg = tuple(float(b) for b in params.gyro_bias_initial)
        self._ba = tuple(float(b) for b in params.accel_bias_initial)
        sgn, sgw, san, saw, satt = self._std
        gyro_err = sgn > 0.0 or sgw > 0.0 or any(b != 0.0 for b in self._bg)
        accel_err = san > 0.0 or saw > 0.0 or any(b != 0.0 for b in self._ba)
        att_err = satt > 0.0
        noisy = gyro_err or accel_err or att_err
        self.coefficients = ImuCoefficients(float(g), gyro_err, accel_err, att_err, noisy)
        """What :func:`imu_sample` needs."""
        self.noise: RowSource | None = RowSource(self._fill, self.BLOCK_ROWS) if noisy else None
        """The noise rows (one per sample) when ``coefficients.noisy``, else None."""

    def _fill(self, rows: int) -> np.ndarray:
        """Rows [gyro error (3), accel error (3), attitude error quaternion (4)] of ``rows`` samples."""
        c = self._ch
        sgn, sgw, san, saw, satt = self._std
        gb, self._bg = random_walk_block(c[1], sgw, rows, self._bg)
        ab, self._ba = random_walk_block(c[3], saw, rows, self._ba)
        return np.hstack(
            (
                normal_block(c[0], sgn, rows, 3) + gb,
                normal_block(c[2], san, rows, 3) + ab,
                rotation_block(c[4], satt, rows),
            )
        )

    def sample(self, stamp_ns: int, truth: Odom, accel_world: Vec3) -> ImuSample:
        """The IMU sample of the state ``truth`` with world kinematic acceleration ``accel_world`` (m/s^2)."""
        noise = self.noise
        e = noise.next() if noise is not None else _NO_ROW
        q, om, f = imu_sample(self.coefficients, truth.orientation, truth.angular_velocity, accel_world, e)
        return _new_tuple(ImuSample, (stamp_ns, q, om, f))
