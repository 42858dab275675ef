"""Sensor faults injected by a scenario: a sensor drops out, freezes, or its output jumps by a bias.

Each :class:`SensorFault` acts on one sensor (``mocap``, ``gps``, ``baro`` or ``imu``) over the
steps k with ``start <= k dt < end`` (``end`` None: to the end of the run):

- ``dropout``: the sensor still publishes at its rate (so the lockstep grid and the recorder's
  count are kept), but every value of the sample is NaN, the driver's "no measurement" (as
  sensor_msgs/NavSatFix uses NaN for an unknown fix). Consumers reject it as not finite and keep
  their last valid input; the measured state does not see it (its position ages, see
  :class:`quad_sensors.measured.MeasuredParams.position_timeout`).
- ``freeze``: the sensor repeats the values of its last sample before the fault, with new
  stamps (a stuck driver): nothing downstream can tell.
- ``bias``: ``bias`` is added to the sample: mocap position (m, world ENU), GPS position (m, ENU,
  converted to latitude/longitude/altitude), barometer pressure (``bias[0]``, Pa), gyro (rad/s,
  body).

The faults are pure functions of the step and the clean sample: no random numbers, so a faulted
run keeps every noise stream of the clean one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

from quad_common.frames import Vec3
from quad_common.params import ParameterError, Params, check_len, check_nonneg
from quad_common.wire import BaroSample, GpsSample, ImuSample, MocapSample
from quad_sensors.gps import LocalTangentFrame

__all__ = ["FaultInjector", "SensorFault"]

Sensor = Literal["mocap", "gps", "baro", "imu"]
Kind = Literal["dropout", "freeze", "bias"]
_NAN = math.nan
_NAN3 = (_NAN, _NAN, _NAN)
_NAN4 = (_NAN, _NAN, _NAN, _NAN)


@dataclass(frozen=True)
class SensorFault(Params):
    """One fault of one sensor over a time window."""

    sensor: Sensor = "mocap"
    """The faulty sensor: ``mocap``, ``gps``, ``baro`` or ``imu``."""
    kind: Kind = "dropout"
    """``dropout`` (NaN samples), ``freeze`` (the last sample repeated) or ``bias`` (an offset)."""
    start: float = 0.0
    """Start of the fault, s."""
    end: float | None = None
    """End (exclusive), s; None: to the end of the run."""
    bias: Vec3 = (0.0, 0.0, 0.0)
    """``bias`` kind: m (mocap, gps: ENU), Pa (baro: the first entry), rad/s (imu gyro)."""

    def validate(self) -> None:
        check_nonneg(self, "start")
        check_len(self, "bias", 3)
        if self.end is not None and not self.end > self.start:
            raise ParameterError("end", f"must be after start ({self.start} s), got {self.end}")
        if self.kind != "bias" and any(self.bias):
            raise ParameterError("bias", f"is for kind 'bias' only, got {self.bias} with kind {self.kind!r}")


class FaultInjector:
    """Applies the faults of one sensor to its samples (``apply`` per sample, in step order)."""

    def __init__(self, faults: tuple[SensorFault, ...], dt: float, frame: LocalTangentFrame | None = None):
        self._windows = [
            (round(f.start / dt), None if f.end is None else round(f.end / dt), f) for f in faults
        ]
        self._frame = frame
        self._last_clean: Any = None
        self._frozen: Any = None

    def active(self, k: int) -> SensorFault | None:
        """The fault acting at step k (the first listed when windows overlap), else None."""
        for k0, k1, f in self._windows:
            if k >= k0 and (k1 is None or k < k1):
                return f
        return None

    def apply(self, k: int, sample: Any) -> tuple[Any, bool]:
        """(the sample as published, whether consumers may use it as a measurement)."""
        fault = self.active(k)
        if fault is None:
            self._last_clean = sample
            self._frozen = None
            return sample, True
        if fault.kind == "dropout":
            return _nan_like(sample), False
        if fault.kind == "freeze":
            if self._frozen is None:
                self._frozen = self._last_clean if self._last_clean is not None else sample
            return self._frozen._replace(stamp_ns=sample.stamp_ns), True
        return self._biased(sample, fault.bias), True

    def _biased(self, s: Any, b: Vec3) -> Any:
        if isinstance(s, MocapSample):
            p = s.position
            return s._replace(position=(p[0] + b[0], p[1] + b[1], p[2] + b[2]))
        if isinstance(s, ImuSample):
            w = s.angular_velocity
            return s._replace(angular_velocity=(w[0] + b[0], w[1] + b[1], w[2] + b[2]))
        if isinstance(s, BaroSample):
            return s._replace(pressure=s.pressure + b[0])
        if isinstance(s, GpsSample):
            assert self._frame is not None
            x, y, z = self._frame.geodetic_to_enu(s.latitude, s.longitude, s.altitude)
            lat, lon, alt = self._frame.enu_to_geodetic(x + b[0], y + b[1], z + b[2])
            return s._replace(latitude=lat, longitude=lon, altitude=alt)
        raise TypeError(f"no bias model for {type(s).__name__}")  # pragma: no cover


def _nan_like(s: Any) -> Any:
    if isinstance(s, MocapSample):
        return MocapSample(s.stamp_ns, _NAN3, _NAN4)
    if isinstance(s, ImuSample):
        return ImuSample(s.stamp_ns, _NAN4, _NAN3, _NAN3)
    if isinstance(s, BaroSample):
        return BaroSample(s.stamp_ns, _NAN, _NAN)
    if isinstance(s, GpsSample):
        return GpsSample(s.stamp_ns, _NAN, _NAN, _NAN, _NAN3)
    raise TypeError(f"no dropout model for {type(s).__name__}")  # pragma: no cover
