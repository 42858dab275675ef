"""Barometer: static pressure of the ISA troposphere at the vehicle's altitude, plus white noise.

The paper measures altitude with an on-board barometric pressure sensor. The model is the
International Standard Atmosphere below 11 km:

    p(h) = p0 (1 - L h / T0) ^ (g0 M / (R* L)),        h(p) = (T0 / L) (1 - (p / p0) ^ (R* L / (g0 M)))

with p0 = 101325 Pa (sea-level pressure), T0 = 288.15 K (sea-level temperature),
L = 0.0065 K/m (temperature lapse rate) and the exponent g0 M / (R* L) = 5.25588
(g0 = 9.80665 m/s^2, M = 0.0289644 kg/mol, R* = 8.31432 J/(mol K)). The ISA uses its own
standard gravity g0, independent of the simulation's g. ``h = ground_altitude_msl + z`` is the
altitude above mean sea level, z the world ENU height (taken as geopotential altitude: the
difference is h^2/r_earth, under 0.02 % of h below 1 km). Near sea
level dp/dh is about -12 Pa/m, so 1 Pa of noise is about 8 cm of altitude.

Pressure noise is white Gaussian with std ``noise_std`` (Pa) per sample; the message's
``variance`` field is ``noise_std**2`` (Pa^2). Above the top of the model (h >= T0/L = 44.3 km,
far outside its 11 km validity) the sensor reads 0 Pa (plus noise) instead of failing.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from quad_common.kernels import kernel
from quad_common.params import Params, check_nonneg, check_positive, check_range
from quad_common.schedule import decimation
from quad_common.wire import BaroSample, Odom
from quad_sensors.noise import NormalStream

__all__ = [
    "EXPONENT",
    "LAPSE_RATE",
    "P0",
    "T0",
    "BaroCoefficients",
    "BaroParams",
    "Barometer",
    "altitude_from_pressure",
    "baro_pressure",
    "pressure_from_altitude",
]

P0 = 101325.0
"""ISA sea-level pressure, Pa."""
T0 = 288.15
"""ISA sea-level temperature, K."""
LAPSE_RATE = 0.0065
"""ISA tropospheric temperature lapse rate L, K/m."""
EXPONENT = 5.25588
"""g0 M / (R* L), dimensionless."""

_H_SCALE = T0 / LAPSE_RATE  # m, the altitude where the model's pressure reaches zero
_INV_EXPONENT = 1.0 / EXPONENT


def pressure_from_altitude(h: float, p0: float = P0) -> float:
    """ISA static pressure (Pa) at altitude ``h`` (m above mean sea level), sea-level pressure ``p0`` (Pa)."""
    base = 1.0 - h / _H_SCALE
    if not base > 0.0:
        raise ValueError(f"altitude {h!r} m is above the top of the ISA troposphere model ({_H_SCALE:.1f} m)")
    return p0 * base**EXPONENT


@kernel
def altitude_from_pressure(p: float, p0: float = P0) -> float:
    """Altitude (m above mean sea level) of the ISA static pressure ``p`` (Pa); inverse of
    :func:`pressure_from_altitude`. Pressures <= 0 give the model's top, T0/L = 44330.8 m."""
    if not p > 0.0:
        return _H_SCALE
    return _H_SCALE * (1.0 - (p / p0) ** _INV_EXPONENT)


@dataclass(frozen=True)
class BaroParams(Params):
    """Barometer model parameters."""

    enabled: bool = True
    """Produce barometer samples."""
    rate_hz: float = 50.0
    """Sample rate, Hz (an integer decimation of the base step)."""
    noise_std: float = 1.0
    """Pressure noise std, Pa (about 8 cm of altitude near sea level)."""
    ground_altitude_msl: float = 488.0
    """Altitude above mean sea level of the world origin (z = 0), m. Keep it equal to gps.alt0
    for one consistent site (the default is the PX4 SITL home field's 488 m; the difference
    between ellipsoidal and MSL heights is ignored)."""
    p0: float = P0
    """Sea-level reference pressure (QNH), Pa; the measured state inverts with the same value."""

    def validate(self) -> None:
        check_positive(self, "rate_hz", "p0")
        check_nonneg(self, "noise_std")
        check_range(self, "ground_altitude_msl", -500.0, 9000.0)


class BaroCoefficients(NamedTuple):
    """What :func:`baro_pressure` needs of one barometer (``Barometer.coefficients``)."""

    h0: float
    """Altitude above mean sea level of the world origin, m."""
    p0: float
    """Sea-level reference pressure, Pa."""
    noisy: bool
    """noise_std > 0: one noise value is drawn per sample."""


@kernel
def baro_pressure(c: BaroCoefficients, z: float, noise: float) -> float:
    """The pressure sample (Pa) at world height ``z`` (m); ``noise`` (Pa) is added when ``c.noisy``."""
    base = 1.0 - (c.h0 + z) / _H_SCALE
    p = c.p0 * base**EXPONENT if base > 0.0 else 0.0
    if c.noisy:
        p += noise
    return p


class Barometer:
    """The barometer. ``sample`` is called at the steps it is due (every ``n`` steps)."""

    def __init__(self, params: BaroParams, rng: np.random.Generator, dt: float) -> None:
        self.params = params
        self.n = decimation(params.rate_hz, dt, "baro.rate_hz")
        """Decimation of the base step."""
        self.noise = NormalStream(rng, params.noise_std)
        """The pressure noise, Pa (one value per sample when ``coefficients.noisy``)."""
        self.variance = params.noise_std * params.noise_std
        """The samples' variance field, Pa^2."""
        self.coefficients = BaroCoefficients(
            float(params.ground_altitude_msl), float(params.p0), params.noise_std > 0.0
        )
        """What :func:`baro_pressure` needs."""

    def sample(self, stamp_ns: int, truth: Odom) -> BaroSample:
        """The pressure sample (Pa) at the altitude of ``truth``."""
        c = self.coefficients
        p = baro_pressure(c, truth.position[2], self.noise.draw() if c.noisy else 0.0)
        return BaroSample(stamp_ns, p, self.variance)
