"""The measured state: the odometry the controllers use, built from the sensor samples.

The paper's stability analysis assumes that "the position, orientation and their first
derivatives are available for measurement". This module says where each comes from.

Position and attitude, by ``source``:

- ``mocap`` (indoor, the paper's visual tracker): position and orientation of the latest motion
  capture sample, held between samples (so they are ``mocap.latency`` plus up to one mocap
  period old);
- ``gps_baro`` (outdoor): east and north from the latest GPS fix converted back to ENU
  (:class:`quad_sensors.gps.LocalTangentFrame`), up from the latest barometer pressure through
  :func:`quad_sensors.baro.altitude_from_pressure` minus ``baro.ground_altitude_msl``,
  orientation from the latest IMU sample (its AHRS estimate), each held between samples;
- ``truth``: the plant state of the current step, every field exact (no sensor involved;
  ``velocity_source`` is then ignored). For controller studies without measurement effects.

Linear velocity (the first derivative of position), by ``velocity_source``:

- ``truth_noise`` (default): the true world velocity at the capture time of the latest position
  sample (so delayed and held exactly like the position: for ``mocap`` the state the mocap sample
  was made from; for ``gps_baro`` east/north from the step of the latest GPS fix and up from that
  of the latest barometer sample), plus white Gaussian noise of std ``velocity_noise_std`` (m/s)
  per world axis, drawn once per position sample;
- ``differentiated``: the finite difference of successive position measurements,
  ``r_j = (p_j - p_{j-1}) / T`` (T the position source's sample interval), through a first-order
  low-pass of time constant ``velocity_tau`` (s) discretised exactly for a held input:
  ``v_j = v_{j-1} + a (r_j - v_{j-1})``, ``a = 1 - exp(-T / tau)`` (tau = 0: no filter). The
  filter starts at rest (v = 0) at the first sample, so a constant velocity is approached as
  ``(1 - a)^j``. Lag: for a constant acceleration the steady-state estimate equals the true
  velocity of ``T/2 + T (1 - a) / a`` seconds before the newest position sample (the quotient
  is the mean velocity over the last interval, the filter adds ``T (1-a)/a`` = about
  ``tau - T/2`` for tau >> T), i.e. about ``tau`` plus the source's latency, plus the hold
  between samples. Mocap at 100 Hz with tau = 0.02 s: 0.0204 s + 5 ms latency. Position noise
  of std s enters the quotient as about ``sqrt(2) s / T`` before filtering. For ``gps_baro``
  east/north are differentiated at the GPS rate and up at the barometer rate, separately.

The linear velocity is output in the body frame (REP 105 odometry twist in ``base_link``): the
world estimate rotated by the measured orientation, ``v_b = R_m^T v_w``. (When the measured
orientation is exactly the captured true one, the true body velocity is passed through
unrotated, so zero noise gives the truth bit for bit.)

Angular velocity (the first derivative of attitude, as body rates): the latest gyro sample,
bias and noise included, for ``mocap`` and ``gps_baro``.

The output is ``None`` until every sample it needs has arrived (with the loop started at k = 0,
all sensors are due at step 0, so the first output is at step 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal, NamedTuple

import numpy as np

from quad_common.frames import Quat, Vec3, quat_rotate, quat_rotate_inverse
from quad_common.kernels import kernel
from quad_common.params import (
    OMIT_AT_DEFAULT,
    ParameterError,
    Params,
    check_nonneg,
    check_positive,
    check_range,
)
from quad_common.schedule import decimation
from quad_common.wire import BaroSample, GpsSample, ImuSample, MocapSample, Odom
from quad_sensors.baro import BaroParams, altitude_from_pressure
from quad_sensors.gps import GpsParams, LocalTangentFrame, TangentFrame, geodetic_to_enu
from quad_sensors.noise import NormalStream, spawn

__all__ = [
    "SOURCES",
    "VELOCITY_SOURCES",
    "Differentiator",
    "MeasuredCoefficients",
    "MeasuredParams",
    "MeasuredState",
    "baro_height",
    "baro_velocity",
    "differentiator_gain",
    "differentiator_lag",
    "gps_baro_output",
    "gps_velocity",
    "low_passed_difference",
    "mocap_output",
    "mocap_velocity",
]

_NAN3 = (math.nan, math.nan, math.nan)
_NAN4 = (math.nan, math.nan, math.nan, math.nan)
_ZERO3 = (0.0, 0.0, 0.0)
_new_tuple = tuple.__new__
"""Builds a NamedTuple from a tuple of its fields without the Python-level ``__new__``."""

Source = Literal["mocap", "gps_baro", "truth"]
VelocitySource = Literal["truth_noise", "differentiated"]
SOURCES: tuple[str, ...] = ("mocap", "gps_baro", "truth")
VELOCITY_SOURCES: tuple[str, ...] = ("truth_noise", "differentiated")


@dataclass(frozen=True)
class MeasuredParams(Params):
    """Measured-state parameters."""

    enabled: bool = True
    """Produce the measured odometry."""
    rate_hz: float | None = None
    """Output rate, Hz (an integer decimation of the base step); None: the IMU rate."""
    source: Source = "mocap"
    """Position and attitude source: ``mocap``, ``gps_baro`` or ``truth``."""
    velocity_source: VelocitySource = "truth_noise"
    """Linear velocity: ``truth_noise`` or ``differentiated``."""
    velocity_noise_std: float = 0.01
    """``truth_noise``: std of the velocity error per world axis, m/s."""
    velocity_tau: float = 0.02
    """``differentiated``: time constant of the low-pass on the position differences, s."""
    timeout: float | None = None
    """A source whose newest valid sample is older than this (s) is lost: its fields of the
    output become NaN ("not measured": position and linear velocity for the position source,
    angular velocity for the gyro; for ``mocap`` the orientation falls back to the IMU's AHRS
    estimate while it is fresh). None: three sample periods of the slowest source used (plus
    the mocap latency). Never acts while every sensor delivers at its rate."""
    delay: float = field(default=0.0, metadata=OMIT_AT_DEFAULT)
    """Input delay D, s (a whole number of output periods): the odometry of step k is the
    measured state of step k - D, stamped k (before D has passed, the first one), so the
    controllers see the vehicle D late. 0: none."""

    def validate(self) -> None:
        if self.rate_hz is not None:
            check_positive(self, "rate_hz")
        if self.source not in SOURCES:
            raise ParameterError("source", f"must be one of {list(SOURCES)}, got {self.source!r}")
        if self.velocity_source not in VELOCITY_SOURCES:
            raise ParameterError(
                "velocity_source", f"must be one of {list(VELOCITY_SOURCES)}, got {self.velocity_source!r}"
            )
        check_nonneg(self, "velocity_noise_std")
        check_range(self, "velocity_tau", 0.0, 10.0)
        if self.timeout is not None:
            check_positive(self, "timeout")
        check_range(self, "delay", 0.0, 1.0)


def differentiator_lag(period: float, tau: float) -> float:
    """Steady-state lag (s) of :class:`Differentiator` behind the true velocity for a constant
    acceleration, measured from the newest position sample: ``T/2 + T (1 - a)/a``."""
    if tau <= 0.0:
        return 0.5 * period
    a = -math.expm1(-period / tau)
    return 0.5 * period + period * (1.0 - a) / a


@kernel
def differentiator_gain(tau: float, h: float) -> float:
    """The low-pass's gain ``a = 1 - exp(-h / tau)`` for a sample interval ``h`` (s); 1 for tau = 0."""
    return -math.expm1(-h / tau) if tau > 0.0 else 1.0


@kernel
def low_passed_difference(v: float, a: float, inv_h: float, p: float, p_prev: float) -> float:
    """One axis of :class:`Differentiator`: the estimate ``v`` moved by the gain ``a`` towards the
    difference quotient of the positions ``p_prev`` then ``p`` (m), ``inv_h`` = 1 / interval (1/s)."""
    return v + a * ((p - p_prev) * inv_h - v)


class Differentiator:
    """Low-passed finite difference of position samples (any number of axes), starting at rest."""

    __slots__ = ("_a", "_h", "_p", "_t", "_tau", "value")

    def __init__(self, tau: float, dims: int) -> None:
        self._tau = float(tau)
        self._t: int | None = None
        self._p: tuple[float, ...] = ()
        self._h = -1.0
        self._a = 1.0
        self.value: tuple[float, ...] = (0.0,) * dims
        """Current velocity estimate, m/s per axis."""

    def update(self, stamp_ns: int, p: tuple[float, ...]) -> tuple[float, ...]:
        """Take the position sample ``p`` (m) of time ``stamp_ns``; return the new estimate (m/s)."""
        t_prev = self._t
        if t_prev is not None and stamp_ns > t_prev:
            h = (stamp_ns - t_prev) * 1e-9
            if h != self._h:
                self._h = h
                self._a = differentiator_gain(self._tau, h)
            a = self._a
            inv_h = 1.0 / h
            self.value = tuple(
                low_passed_difference(v, a, inv_h, pi, qi)
                for v, pi, qi in zip(self.value, p, self._p, strict=True)
            )
        self._t = stamp_ns
        self._p = p
        return self.value


class MeasuredCoefficients(NamedTuple):
    """What the measured-state kernels need of one estimator (``MeasuredState.coefficients``)."""

    timeout_ns: float
    """Age (ns) beyond which a source is lost (inf: never)."""
    noisy: bool
    """velocity_noise_std > 0 (``truth_noise``): noise is drawn per position sample."""
    differentiated: bool
    """velocity_source is ``differentiated``."""
    tau: float
    """velocity_tau, s."""
    p0: float
    """The barometer's sea-level pressure, Pa."""
    h0: float
    """The barometer's ground altitude above mean sea level, m."""
    frame: TangentFrame
    """The GPS's geodetic origin."""


@kernel
def mocap_velocity(noisy: bool, q: Quat, q_cap: Quat, v_cap: Vec3, d: Vec3) -> Vec3:
    """``truth_noise`` body velocity of a mocap sample of orientation ``q``, made from the true
    orientation ``q_cap`` and body velocity ``v_cap``; ``d`` the world velocity error (when ``noisy``)."""
    vb = v_cap
    if q[0] == q_cap[0] and q[1] == q_cap[1] and q[2] == q_cap[2] and q[3] == q_cap[3]:
        if noisy:
            e = quat_rotate_inverse(q, d)
            vb = (vb[0] + e[0], vb[1] + e[1], vb[2] + e[2])
        return vb
    vw = quat_rotate(q_cap, vb)
    if noisy:
        vw = (vw[0] + d[0], vw[1] + d[1], vw[2] + d[2])
    return quat_rotate_inverse(q, vw)


@kernel
def gps_velocity(noisy: bool, q_cap: Quat, v_cap: Vec3, n_e: float, n_n: float) -> tuple[float, float]:
    """``truth_noise`` east and north velocity (m/s) at a GPS fix made from the true orientation
    ``q_cap`` and body velocity ``v_cap``; ``n_e``, ``n_n`` the errors (when ``noisy``)."""
    vw = quat_rotate(q_cap, v_cap)
    if noisy:
        return (vw[0] + n_e, vw[1] + n_n)
    return (vw[0], vw[1])


@kernel
def baro_velocity(noisy: bool, q_cap: Quat, v_cap: Vec3, n_u: float) -> float:
    """``truth_noise`` up velocity (m/s) at a barometer sample made from the true orientation
    ``q_cap`` and body velocity ``v_cap``; ``n_u`` the error (when ``noisy``)."""
    vz = quat_rotate(q_cap, v_cap)[2]
    if noisy:
        vz += n_u
    return vz


@kernel
def baro_height(c: MeasuredCoefficients, pressure: float) -> float:
    """World height (m) of a barometer pressure (Pa)."""
    return altitude_from_pressure(pressure, c.p0) - c.h0


@kernel
def mocap_output(
    c: MeasuredCoefficients,
    stamp_ns: int,
    pos_ns: int,
    imu_ns: int,
    pos: Vec3,
    q: Quat,
    vb: Vec3,
    gyro: Vec3,
    q_imu: Quat,
) -> tuple[Vec3, Quat, Vec3, Vec3]:
    """(position, orientation, body velocity, body rates) of the ``mocap`` source at ``stamp_ns``
    from the held mocap pose and velocity (``pos_ns``) and IMU sample (``imu_ns``); NaN for a
    source older than the timeout (the orientation then from the AHRS while it is fresh)."""
    lim = c.timeout_ns
    imu_ok = stamp_ns - imu_ns <= lim
    w = gyro if imu_ok else _NAN3
    if stamp_ns - pos_ns > lim:  # motion capture lost: attitude from the AHRS
        return _NAN3, q_imu if imu_ok else _NAN4, _NAN3, w
    return pos, q, vb, w


@kernel
def gps_baro_output(
    c: MeasuredCoefficients,
    stamp_ns: int,
    imu_ns: int,
    xy_ns: int,
    z_ns: int,
    x: float,
    y: float,
    z: float,
    vx: float,
    vy: float,
    vz: float,
    gyro: Vec3,
    q_imu: Quat,
) -> tuple[Vec3, Quat, Vec3, Vec3]:
    """(position, orientation, body velocity, body rates) of the ``gps_baro`` source at ``stamp_ns``
    from the held GPS (``xy_ns``), barometer (``z_ns``) and IMU (``imu_ns``) values; NaN for a
    source older than the timeout."""
    lim = c.timeout_ns
    if stamp_ns - imu_ns > lim:
        return _NAN3, _NAN4, _NAN3, _NAN3
    if stamp_ns - xy_ns > lim or stamp_ns - z_ns > lim:
        return _NAN3, q_imu, _NAN3, gyro
    return (x, y, z), q_imu, quat_rotate_inverse(q_imu, (vx, vy, vz)), gyro


class MeasuredState:
    """Builds the measured :class:`Odom` from the sensor samples (see the module docstring).

    The suite feeds every new sample with ``on_imu`` / ``on_mocap`` / ``on_gps`` / ``on_baro``
    (with the true state the sample was made from) and asks for ``output`` at the due steps.
    ``rng`` feeds two channels (horizontal or 3-axis velocity noise, vertical velocity noise).
    """

    def __init__(
        self,
        params: MeasuredParams,
        rng: np.random.Generator,
        dt: float,
        imu_rate_hz: float,
        baro: BaroParams | None = None,
        gps: GpsParams | None = None,
        timeout: float = math.inf,
    ) -> None:
        self.params = params
        timeout_ns = math.inf if math.isinf(timeout) else round(timeout * 1e9)
        rate = params.rate_hz if params.rate_hz is not None else imu_rate_hz
        self.n = decimation(rate, dt, "measured.rate_hz")
        """Decimation of the base step."""
        self.source = params.source
        baro = baro if baro is not None else BaroParams()
        gps = gps if gps is not None else GpsParams()
        frame = LocalTangentFrame(gps.lat0, gps.lon0, gps.alt0)
        ch = spawn(rng, 2)
        self.noise = NormalStream(ch[0], params.velocity_noise_std)
        """Velocity errors: world x, y, z per mocap sample, or east, north per GPS fix."""
        self.noise_up = NormalStream(ch[1], params.velocity_noise_std)
        """Up velocity error per barometer sample (``gps_baro``)."""
        diff = params.velocity_source == "differentiated"
        tau = params.velocity_tau
        self.coefficients = MeasuredCoefficients(
            float(timeout_ns),
            self.noise.std > 0.0,
            diff,
            float(tau),
            float(baro.p0),
            float(baro.ground_altitude_msl),
            frame.coefficients,
        )
        """What the measured-state kernels need (``timeout_ns``: the suite derives it, see ``timeout``)."""
        self._diff3 = Differentiator(tau, 3) if diff else None
        self._diff_xy = Differentiator(tau, 2) if diff else None
        self._diff_z = Differentiator(tau, 1) if diff else None
        self._gyro: Vec3 | None = None
        self._q_imu: Quat | None = None
        self._pos: Vec3 | None = None
        self._q: Quat | None = None
        self._vb: Vec3 = (0.0, 0.0, 0.0)
        self._xy: tuple[float, float] | None = None
        self._z: float | None = None
        self._vxy: tuple[float, ...] = (0.0, 0.0)
        self._vz = 0.0
        self._imu_ns = self._pos_ns = self._xy_ns = self._z_ns = 0

    # ---------------------------------------------------------------------------- inputs

    def on_imu(self, s: ImuSample) -> None:
        """A new IMU sample: gyro (and, for ``gps_baro``, orientation)."""
        self._gyro = s.angular_velocity
        self._q_imu = s.orientation
        self._imu_ns = s.stamp_ns

    def on_mocap(self, s: MocapSample, captured: Odom) -> None:
        """A new mocap sample, made from the true state ``captured``."""
        if self.source != "mocap":
            return
        q = s.orientation
        self._pos = s.position
        self._q = q
        self._pos_ns = s.stamp_ns
        if self._diff3 is not None:
            self._vb = quat_rotate_inverse(q, self._diff3.update(s.stamp_ns, s.position))  # type: ignore[arg-type]
            return
        noisy = self.coefficients.noisy
        d = self.noise.draw3() if noisy else _ZERO3
        self._vb = mocap_velocity(noisy, q, captured.orientation, captured.linear_velocity, d)

    def on_gps(self, s: GpsSample, captured: Odom) -> None:
        """A new GPS fix, made from the true state ``captured``."""
        if self.source != "gps_baro":
            return
        c = self.coefficients
        x, y, _ = geodetic_to_enu(c.frame, s.latitude, s.longitude, s.altitude)
        self._xy = (x, y)
        self._xy_ns = s.stamp_ns
        if self._diff_xy is not None:
            self._vxy = self._diff_xy.update(s.stamp_ns, (x, y))
            return
        if c.noisy:
            noise = self.noise
            n_e = noise.draw()
            n_n = noise.draw()
        else:
            n_e = n_n = 0.0
        self._vxy = gps_velocity(c.noisy, captured.orientation, captured.linear_velocity, n_e, n_n)

    def on_baro(self, s: BaroSample, captured: Odom) -> None:
        """A new barometer sample, made from the true state ``captured``."""
        if self.source != "gps_baro":
            return
        c = self.coefficients
        z = baro_height(c, s.pressure)
        self._z = z
        self._z_ns = s.stamp_ns
        if self._diff_z is not None:
            self._vz = self._diff_z.update(s.stamp_ns, (z,))[0]
            return
        n_u = self.noise_up.draw() if c.noisy else 0.0
        self._vz = baro_velocity(c.noisy, captured.orientation, captured.linear_velocity, n_u)

    # ---------------------------------------------------------------------------- output

    def output(self, stamp_ns: int, truth: Odom) -> Odom | None:
        """The measured odometry at ``stamp_ns`` (``truth``: the plant state of this step)."""
        src = self.source
        if src == "mocap":
            if self._pos is None or self._gyro is None:
                return None
            fields = mocap_output(
                self.coefficients,
                stamp_ns,
                self._pos_ns,
                self._imu_ns,
                self._pos,
                self._q,  # type: ignore[arg-type]
                self._vb,
                self._gyro,
                self._q_imu,  # type: ignore[arg-type]
            )
            return _new_tuple(Odom, (stamp_ns, *fields))
        if src == "gps_baro":
            if self._xy is None or self._z is None or self._gyro is None:
                return None
            xy, vxy = self._xy, self._vxy
            fields = gps_baro_output(
                self.coefficients,
                stamp_ns,
                self._imu_ns,
                self._xy_ns,
                self._z_ns,
                xy[0],
                xy[1],
                self._z,
                vxy[0],
                vxy[1],
                self._vz,
                self._gyro,
                self._q_imu,  # type: ignore[arg-type]
            )
            return _new_tuple(Odom, (stamp_ns, *fields))
        if truth.stamp_ns == stamp_ns:
            return truth
        return Odom(
            stamp_ns, truth.position, truth.orientation, truth.linear_velocity, truth.angular_velocity
        )
