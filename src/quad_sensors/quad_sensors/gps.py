"""GPS receiver: WGS-84 latitude, longitude and ellipsoidal height of the vehicle, plus noise.

The paper measures the outdoor position with GPS. World ENU coordinates (x east, y north,
z up, m) are taken about a geodetic origin (lat0, lon0 in degrees, alt0 in m above the
WGS-84 ellipsoid) whose tangent plane is the world x-y plane.

Conversion: the exact ECEF route, no flat-earth approximation. ENU -> ECEF is the rotation of
the origin's east/north/up axes plus the origin's ECEF position; ECEF -> geodetic is Bowring's
method iterated to convergence (|d lat| < 1e-15 rad, 2 to 3 iterations on and near the
Earth), with the height from ``h = p cos(lat) + Z sin(lat) - a sqrt(1 - e^2 sin^2(lat))``
(no cancellation near the poles). The round trip ENU -> geodetic -> ENU is exact to round-off
(about 1e-9 m; tested below 1e-6 m). For comparison, a flat local-tangent-plane
approximation (lat = lat0 + y/M, lon = lon0 + x/(N cos lat0), alt = alt0 + z) is wrong at
1 km from the origin by about d^2/(2R) = 7.8 cm in altitude and by up to 14 cm horizontally
at 47 deg latitude (it ignores the Earth's curvature and the convergence of the meridians).

Noise: independent white Gaussian errors of std ``horizontal_noise_std`` on east and north and
``vertical_noise_std`` on up (m), added in ENU before the conversion; the message's
``variance`` is their squares (east, north, up, m^2).

The default origin is the PX4 SITL home (47.397742 N, 8.545594 E, 488 m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from quad_common.frames import Vec3
from quad_common.kernels import hypot, kernel
from quad_common.params import Params, check_nonneg, check_positive, check_range
from quad_common.schedule import decimation
from quad_common.wire import GpsSample, Odom
from quad_sensors.noise import NormalStream, spawn

__all__ = [
    "WGS84_A",
    "WGS84_E2",
    "WGS84_F",
    "Gps",
    "GpsCoefficients",
    "GpsParams",
    "LocalTangentFrame",
    "TangentFrame",
    "ecef_to_enu",
    "ecef_to_geodetic",
    "enu_to_ecef",
    "enu_to_geodetic",
    "geodetic_to_ecef",
    "geodetic_to_enu",
    "gps_fix",
    "meridian_radius",
]

WGS84_A = 6378137.0
"""WGS-84 semi-major axis, m."""
WGS84_F = 1.0 / 298.257223563
"""WGS-84 flattening."""
WGS84_B = WGS84_A * (1.0 - WGS84_F)
"""WGS-84 semi-minor axis, m."""
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)
"""First eccentricity squared."""
_EP2 = WGS84_E2 / (1.0 - WGS84_E2)  # second eccentricity squared


@kernel
def geodetic_to_ecef(lat_deg: float, lon_deg: float, alt: float) -> Vec3:
    """ECEF position (m) of WGS-84 latitude, longitude (deg) and ellipsoidal height ``alt`` (m)."""
    lat = math.radians(lat_deg)
    lon = math.radians(lon_deg)
    s, c = math.sin(lat), math.cos(lat)
    n = WGS84_A / math.sqrt(1.0 - WGS84_E2 * s * s)
    return ((n + alt) * c * math.cos(lon), (n + alt) * c * math.sin(lon), (n * (1.0 - WGS84_E2) + alt) * s)


@kernel
def ecef_to_geodetic(x: float, y: float, z: float) -> Vec3:
    """WGS-84 (latitude deg, longitude deg, ellipsoidal height m) of an ECEF position (m)."""
    p = hypot(x, y)
    lon = math.atan2(y, x)
    if p < 1e-9:  # on the polar axis
        return (math.copysign(90.0, z), math.degrees(lon), abs(z) - WGS84_B)
    beta = math.atan2(z, (1.0 - WGS84_F) * p)  # parametric latitude, first guess
    lat = 0.0
    for _ in range(8):
        sb, cb = math.sin(beta), math.cos(beta)
        new = math.atan2(z + _EP2 * WGS84_B * sb * sb * sb, p - WGS84_E2 * WGS84_A * cb * cb * cb)
        done = abs(new - lat) < 1e-15
        lat = new
        if done:
            break
        beta = math.atan2((1.0 - WGS84_F) * math.sin(lat), math.cos(lat))
    s, c = math.sin(lat), math.cos(lat)
    h = p * c + z * s - WGS84_A * math.sqrt(1.0 - WGS84_E2 * s * s)
    return (math.degrees(lat), math.degrees(lon), h)


def meridian_radius(lat_deg: float) -> float:
    """WGS-84 meridian radius of curvature M (m) at ``lat_deg``: one degree of latitude is M pi/180 m."""
    s = math.sin(math.radians(lat_deg))
    return WGS84_A * (1.0 - WGS84_E2) / (1.0 - WGS84_E2 * s * s) ** 1.5


class TangentFrame(NamedTuple):
    """A local tangent frame as kernels take it (``LocalTangentFrame.coefficients``): the origin's
    ECEF position (m) and its east, north and up unit vectors in ECEF."""

    o: Vec3
    e: Vec3
    n: Vec3
    u: Vec3


@kernel
def enu_to_ecef(f: TangentFrame, x: float, y: float, z: float) -> Vec3:
    """ECEF (m) of the ENU point (m) of the frame ``f``."""
    o, e, n, u = f.o, f.e, f.n, f.u
    return (
        o[0] + e[0] * x + n[0] * y + u[0] * z,
        o[1] + e[1] * x + n[1] * y + u[1] * z,
        o[2] + e[2] * x + n[2] * y + u[2] * z,
    )


@kernel
def ecef_to_enu(f: TangentFrame, x: float, y: float, z: float) -> Vec3:
    """ENU (m) in the frame ``f`` of the ECEF point (m)."""
    o, e, n, u = f.o, f.e, f.n, f.u
    dx, dy, dz = x - o[0], y - o[1], z - o[2]
    return (
        e[0] * dx + e[1] * dy + e[2] * dz,
        n[0] * dx + n[1] * dy + n[2] * dz,
        u[0] * dx + u[1] * dy + u[2] * dz,
    )


@kernel
def enu_to_geodetic(f: TangentFrame, x: float, y: float, z: float) -> Vec3:
    """(latitude deg, longitude deg, ellipsoidal height m) of the ENU point (m) of the frame ``f``."""
    ex, ey, ez = enu_to_ecef(f, x, y, z)
    return ecef_to_geodetic(ex, ey, ez)


@kernel
def geodetic_to_enu(f: TangentFrame, lat_deg: float, lon_deg: float, alt: float) -> Vec3:
    """ENU (m) in the frame ``f`` of the geodetic point (deg, deg, m); inverse of :func:`enu_to_geodetic`."""
    ex, ey, ez = geodetic_to_ecef(lat_deg, lon_deg, alt)
    return ecef_to_enu(f, ex, ey, ez)


class LocalTangentFrame:
    """World ENU (m) about a geodetic origin (deg, deg, m) and back, exact (ECEF route)."""

    def __init__(self, lat0: float, lon0: float, alt0: float) -> None:
        self.origin = (float(lat0), float(lon0), float(alt0))
        lat = math.radians(lat0)
        lon = math.radians(lon0)
        sf, cf = math.sin(lat), math.cos(lat)
        sl, cl = math.sin(lon), math.cos(lon)
        self.coefficients = TangentFrame(
            geodetic_to_ecef(lat0, lon0, alt0),
            (-sl, cl, 0.0),
            (-sf * cl, -sf * sl, cf),
            (cf * cl, cf * sl, sf),
        )
        """The frame as the kernels take it."""

    def enu_to_ecef(self, x: float, y: float, z: float) -> Vec3:
        """ECEF (m) of the ENU point (m)."""
        return enu_to_ecef(self.coefficients, x, y, z)

    def ecef_to_enu(self, x: float, y: float, z: float) -> Vec3:
        """ENU (m) of the ECEF point (m)."""
        return ecef_to_enu(self.coefficients, x, y, z)

    def enu_to_geodetic(self, x: float, y: float, z: float) -> Vec3:
        """(latitude deg, longitude deg, ellipsoidal height m) of the ENU point (m)."""
        return enu_to_geodetic(self.coefficients, x, y, z)

    def geodetic_to_enu(self, lat_deg: float, lon_deg: float, alt: float) -> Vec3:
        """ENU (m) of the geodetic point (deg, deg, m); inverse of :meth:`enu_to_geodetic`."""
        return geodetic_to_enu(self.coefficients, lat_deg, lon_deg, alt)


@dataclass(frozen=True)
class GpsParams(Params):
    """GPS model parameters."""

    enabled: bool = True
    """Produce GPS fixes."""
    rate_hz: float = 10.0
    """Fix rate, Hz (an integer decimation of the base step)."""
    lat0: float = 47.397742
    """Latitude of the world origin, deg (WGS-84)."""
    lon0: float = 8.545594
    """Longitude of the world origin, deg (WGS-84)."""
    alt0: float = 488.0
    """Ellipsoidal height of the world origin, m."""
    horizontal_noise_std: float = 0.5
    """Std of the east and north position errors, m."""
    vertical_noise_std: float = 1.0
    """Std of the up position error, m."""

    def validate(self) -> None:
        check_positive(self, "rate_hz")
        check_range(self, "lat0", -89.0, 89.0)
        check_range(self, "lon0", -180.0, 180.0)
        check_range(self, "alt0", -500.0, 9000.0)
        check_nonneg(self, "horizontal_noise_std", "vertical_noise_std")


class GpsCoefficients(NamedTuple):
    """What :func:`gps_fix` needs of one receiver (``Gps.coefficients``)."""

    frame: TangentFrame
    """The world's geodetic origin."""
    h_noisy: bool
    """horizontal_noise_std > 0: two values (east, north) are drawn per fix."""
    v_noisy: bool
    """vertical_noise_std > 0: one value (up) is drawn per fix."""


@kernel
def gps_fix(c: GpsCoefficients, x: float, y: float, z: float, ne: float, nn: float, nu: float) -> Vec3:
    """(latitude deg, longitude deg, height m) of the fix of the ENU position (m); the errors ``ne``,
    ``nn`` (when ``c.h_noisy``) and ``nu`` (when ``c.v_noisy``), m, are added before the conversion."""
    if c.h_noisy:
        x += ne
        y += nn
    if c.v_noisy:
        z += nu
    return enu_to_geodetic(c.frame, x, y, z)


class Gps:
    """The GPS receiver. ``sample`` is called at the steps it is due (every ``n`` steps)."""

    def __init__(self, params: GpsParams, rng: np.random.Generator, dt: float) -> None:
        self.params = params
        self.n = decimation(params.rate_hz, dt, "gps.rate_hz")
        """Decimation of the base step."""
        self.frame = LocalTangentFrame(params.lat0, params.lon0, params.alt0)
        ch = spawn(rng, 2)
        self.h_noise = NormalStream(ch[0], params.horizontal_noise_std)
        """East then north error per fix, m (when ``coefficients.h_noisy``)."""
        self.v_noise = NormalStream(ch[1], params.vertical_noise_std)
        """Up error per fix, m (when ``coefficients.v_noisy``)."""
        sh2 = params.horizontal_noise_std**2
        self.variance = (sh2, sh2, params.vertical_noise_std**2)
        """The fixes' variance field (east, north, up), m^2."""
        self.coefficients = GpsCoefficients(
            self.frame.coefficients, params.horizontal_noise_std > 0.0, params.vertical_noise_std > 0.0
        )
        """What :func:`gps_fix` needs."""

    def sample(self, stamp_ns: int, truth: Odom) -> GpsSample:
        """The fix of the position of ``truth``."""
        x, y, z = truth.position
        c = self.coefficients
        if c.h_noisy:
            h = self.h_noise
            ne = h.draw()
            nn = h.draw()
        else:
            ne = nn = 0.0
        nu = self.v_noise.draw() if c.v_noisy else 0.0
        lat, lon, alt = gps_fix(c, x, y, z, ne, nn, nu)
        return GpsSample(stamp_ns, lat, lon, alt, self.variance)
