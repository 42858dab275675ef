"""Barometer: ISA pressure, its inverse, hydrostatic slope and noise statistics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quad_common.params import ParameterError
from quad_common.wire import Odom
from quad_sensors.baro import (
    EXPONENT,
    LAPSE_RATE,
    P0,
    T0,
    Barometer,
    BaroParams,
    altitude_from_pressure,
    pressure_from_altitude,
)

DT = 1e-3


def at(z: float) -> Odom:
    return Odom(0, (3.0, -2.0, z), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


def test_isa_values():
    assert pressure_from_altitude(0.0) == 101325.0
    assert pressure_from_altitude(1000.0) == pytest.approx(89874.6, abs=0.05)
    # the exponent from the physical constants g0 M / (R* L)
    assert pytest.approx(9.80665 * 0.0289644 / (8.31432 * 0.0065), rel=1e-6) == EXPONENT
    # temperature form p = p0 (T/T0)^E with T = T0 - L h
    for h in (-300.0, 500.0, 2500.0, 8000.0):
        t = T0 - LAPSE_RATE * h
        assert pressure_from_altitude(h) == pytest.approx(P0 * (t / T0) ** EXPONENT, rel=1e-13)


def test_hydrostatic_slope_at_sea_level():
    """dp/dh = -rho0 g0 with the ISA sea-level density 1.225 kg/m^3 (finite difference)."""
    h = 0.01
    slope = (pressure_from_altitude(h) - pressure_from_altitude(-h)) / (2 * h)
    assert slope == pytest.approx(-1.225 * 9.80665, rel=1e-3)


def test_inverse_round_trip():
    for h in np.linspace(-400.0, 11000.0, 301):
        assert abs(altitude_from_pressure(pressure_from_altitude(h)) - h) < 1e-6
    for p0 in (98000.0, 103000.0):
        assert abs(altitude_from_pressure(pressure_from_altitude(750.0, p0), p0) - 750.0) < 1e-6
    assert altitude_from_pressure(P0) == 0.0
    with pytest.raises(ValueError):
        pressure_from_altitude(50000.0)


def test_sensor_zero_noise_and_ground_altitude():
    b = Barometer(BaroParams(noise_std=0.0, ground_altitude_msl=0.0), np.random.default_rng(0), DT)
    s = b.sample(20_000_000, at(0.0))
    assert (s.stamp_ns, s.pressure, s.variance) == (20_000_000, 101325.0, 0.0)
    assert b.sample(0, at(1000.0)).pressure == pytest.approx(89874.6, abs=0.05)
    b = Barometer(BaroParams(noise_std=0.0, ground_altitude_msl=488.0), np.random.default_rng(0), DT)
    assert b.sample(0, at(12.0)).pressure == pressure_from_altitude(500.0)


def test_noise_std_and_variance_field():
    sigma = 2.5
    b = Barometer(BaroParams(noise_std=sigma, ground_altitude_msl=0.0), np.random.default_rng(9), DT)
    ss = [b.sample(0, at(100.0)) for _ in range(20000)]
    err = np.array([s.pressure for s in ss]) - pressure_from_altitude(100.0)
    assert err.std() == pytest.approx(sigma, rel=0.05)
    assert abs(err.mean()) < 4 * sigma / math.sqrt(20000)
    assert all(s.variance == sigma**2 for s in ss)


def test_rate_and_params():
    assert Barometer(BaroParams(rate_hz=50.0), np.random.default_rng(0), DT).n == 20
    with pytest.raises(ParameterError) as e:
        Barometer(BaroParams(rate_hz=30.0), np.random.default_rng(0), DT)
    assert e.value.key == "baro.rate_hz"
    with pytest.raises(ParameterError) as e:
        BaroParams(noise_std=-1.0)
    assert e.value.key == "noise_std"
