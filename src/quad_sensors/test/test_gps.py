"""GPS: exact WGS-84 ENU <-> geodetic conversion and fix noise."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quad_common.params import ParameterError
from quad_common.wire import Odom
from quad_sensors.gps import (
    WGS84_A,
    WGS84_E2,
    WGS84_F,
    Gps,
    GpsParams,
    LocalTangentFrame,
    ecef_to_geodetic,
    geodetic_to_ecef,
    meridian_radius,
)

DT = 1e-3
ORIGINS = [(47.397742, 8.545594, 488.0), (0.0, 0.0, 0.0), (45.0, -120.0, 100.0), (-33.9, 179.99, 20.0)]


def at(x: float, y: float, z: float) -> Odom:
    return Odom(0, (x, y, z), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


def prime_vertical_radius(lat_deg: float) -> float:
    s = math.sin(math.radians(lat_deg))
    return WGS84_A / math.sqrt(1.0 - WGS84_E2 * s * s)


def test_ecef_known_points():
    assert geodetic_to_ecef(0.0, 0.0, 0.0) == (WGS84_A, 0.0, 0.0)
    np.testing.assert_allclose(
        geodetic_to_ecef(90.0, 0.0, 0.0), (0.0, 0.0, WGS84_A * (1 - WGS84_F)), atol=1e-6
    )
    np.testing.assert_allclose(geodetic_to_ecef(0.0, 90.0, 10.0), (0.0, WGS84_A + 10.0, 0.0), atol=1e-6)
    lat, _, h = ecef_to_geodetic(0.0, 0.0, 6400000.0)  # on the polar axis
    assert (lat, h) == (90.0, pytest.approx(6400000.0 - WGS84_A * (1 - WGS84_F), abs=1e-6))


def test_ecef_geodetic_round_trip():
    rng = np.random.default_rng(1)
    for _ in range(500):
        lat, lon, h = rng.uniform(-89.9, 89.9), rng.uniform(-180, 180), rng.uniform(-500, 20000)
        lat2, lon2, h2 = ecef_to_geodetic(*geodetic_to_ecef(lat, lon, h))
        assert abs(lat2 - lat) < 1e-12 and abs(lon2 - lon) < 1e-12 and abs(h2 - h) < 1e-7


@pytest.mark.parametrize("origin", ORIGINS)
def test_origin_and_unit_moves(origin):
    lat0, lon0, alt0 = origin
    f = LocalTangentFrame(*origin)
    lat, lon, alt = f.enu_to_geodetic(0.0, 0.0, 0.0)
    assert abs(lat - lat0) < 1e-12 and abs(lon - lon0) < 1e-12 and abs(alt - alt0) < 1e-8
    # 100 m north: latitude moves by 100 m over one meridian degree at height alt0, (M + h) pi / 180
    lat, lon, _ = f.enu_to_geodetic(0.0, 100.0, 0.0)
    assert lat - lat0 == pytest.approx(100.0 / ((meridian_radius(lat0) + alt0) * math.pi / 180), rel=1e-6)
    assert abs(lon - lon0) < 1e-12
    # 100 m east: longitude moves by 100 m over (N + h) cos(lat) pi / 180
    _, lon, _ = f.enu_to_geodetic(100.0, 0.0, 0.0)
    d_lon = (lon - lon0 + 180.0) % 360.0 - 180.0
    east_deg = (prime_vertical_radius(lat0) + alt0) * math.cos(math.radians(lat0)) * math.pi / 180
    assert d_lon == pytest.approx(100.0 / east_deg, rel=1e-6)
    # 100 m up is 100 m of height
    assert f.enu_to_geodetic(0.0, 0.0, 100.0)[2] == pytest.approx(alt0 + 100.0, abs=1e-8)


def test_meridian_degree_at_45_deg():
    """The mean meridian degree, 111132.954 m, is its length near 45 deg latitude."""
    f = LocalTangentFrame(45.0, 10.0, 0.0)
    lat, _, _ = f.enu_to_geodetic(0.0, 100.0, 0.0)
    assert lat - 45.0 == pytest.approx(100.0 / 111132.954, rel=2e-5)


def test_tangent_plane_curvature():
    """1 km east on the tangent plane lies d^2 / (2 N) above the ellipsoid (east-west normal section)."""
    for lat0 in (0.0, 47.397742, 70.0):
        f = LocalTangentFrame(lat0, 8.0, 0.0)
        alt = f.enu_to_geodetic(1000.0, 0.0, 0.0)[2]
        assert alt == pytest.approx(1000.0**2 / (2 * prime_vertical_radius(lat0)), abs=1e-6)


@pytest.mark.parametrize("origin", ORIGINS)
def test_enu_round_trip(origin):
    f = LocalTangentFrame(*origin)
    rng = np.random.default_rng(2)
    for _ in range(300):
        p = rng.uniform(-5000, 5000, 3)
        p[2] = rng.uniform(-100, 2000)
        back = f.geodetic_to_enu(*f.enu_to_geodetic(*p))
        assert max(abs(a - b) for a, b in zip(back, p, strict=True)) < 1e-6


def test_sensor_zero_noise_and_noise_std():
    quiet = Gps(GpsParams(horizontal_noise_std=0.0, vertical_noise_std=0.0), np.random.default_rng(0), DT)
    s = quiet.sample(100_000_000, at(12.0, -30.0, 5.0))
    assert s.stamp_ns == 100_000_000 and s.variance == (0.0, 0.0, 0.0)
    np.testing.assert_allclose(
        quiet.frame.geodetic_to_enu(s.latitude, s.longitude, s.altitude), (12.0, -30.0, 5.0), atol=1e-6
    )

    sh, sv = 0.7, 1.3
    gps = Gps(GpsParams(horizontal_noise_std=sh, vertical_noise_std=sv), np.random.default_rng(4), DT)
    errs = []
    for _ in range(20000):
        s = gps.sample(0, at(12.0, -30.0, 5.0))
        errs.append(gps.frame.geodetic_to_enu(s.latitude, s.longitude, s.altitude))
    errs = np.array(errs) - [12.0, -30.0, 5.0]
    np.testing.assert_allclose(errs.std(axis=0), (sh, sh, sv), rtol=0.05)
    assert s.variance == (sh**2, sh**2, sv**2)


def test_rate_and_params():
    assert Gps(GpsParams(), np.random.default_rng(0), DT).n == 100
    with pytest.raises(ParameterError) as e:
        Gps(GpsParams(rate_hz=3.0), np.random.default_rng(0), DT)
    assert e.value.key == "gps.rate_hz"
    with pytest.raises(ParameterError) as e:
        GpsParams(lat0=95.0)
    assert e.value.key == "lat0"
