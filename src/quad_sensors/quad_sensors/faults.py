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

Kernels (:mod:`quad_common.kernels`), shared by :class:`FaultInjector` and the batched sensor
stage (:mod:`quadsim.sim.batched_sensors`): the faults of one sensor are its *windows*, rows
``(k0, k1, kind, bias_x, bias_y, bias_z)`` of floats (``k1`` inf: open; ``kind`` a code:
:data:`DROPOUT` 1, :data:`FREEZE` 2, :data:`BIAS` 3; :data:`NONE` 0 for no fault), as a tuple of
tuples or a float64 array; :func:`active_fault` picks the row acting at step k,
:func:`fault_memory` keeps the last clean and the frozen sample, :func:`biased_vector`,
:func:`biased_pressure` and :func:`biased_fix` add a bias.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

from quad_common.frames import Vec3
from quad_common.kernels import kernel
from quad_common.params import ParameterError, Params, check_len, check_nonneg
from quad_common.wire import BaroSample, GpsSample, ImuSample, MocapSample
from quad_sensors.gps import LocalTangentFrame, TangentFrame, enu_to_geodetic, geodetic_to_enu

__all__ = [
    "BIAS",
    "DROPOUT",
    "FREEZE",
    "KINDS",
    "NONE",
    "FaultInjector",
    "SensorFault",
    "active_fault",
    "biased_fix",
    "biased_pressure",
    "biased_vector",
    "fault_memory",
    "fault_windows",
]

NONE, DROPOUT, FREEZE, BIAS = 0, 1, 2, 3
"""Fault kind codes (NONE: no fault acts)."""
KINDS = {"dropout": DROPOUT, "freeze": FREEZE, "bias": BIAS}
"""The code of each :attr:`SensorFault.kind`."""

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


Window = tuple[float, float, float, float, float, float]
"""(k0, k1, kind code, bias x, y, z): a fault over the steps k0 <= k < k1 (k1 inf: open)."""


def fault_windows(faults: tuple[SensorFault, ...], dt: float) -> tuple[Window, ...]:
    """The windows of ``faults`` (one sensor's, in their order) at the base step ``dt`` (s)."""
    return tuple(
        (
            float(round(f.start / dt)),
            math.inf if f.end is None else float(round(f.end / dt)),
            float(KINDS[f.kind]),
            float(f.bias[0]),
            float(f.bias[1]),
            float(f.bias[2]),
        )
        for f in faults
    )


@kernel
def active_fault(k: int, windows: Any) -> int:
    """The row of ``windows`` (tuple of :data:`Window` or float64 array (F, 6)) acting at step k:
    the first listed when windows overlap; -1 when none acts."""
    for i in range(len(windows)):
        w = windows[i]
        if k >= w[0] and k < w[1]:
            return i
    return -1


@kernel
def fault_memory(kind: int, clean: Any, last: Any, has_last: bool, frozen: Any, has_frozen: bool) -> Any:
    """What a sensor's fault keeps, per sample: from the fault acting (``kind``), the clean sample,
    the last clean one (``has_last``: there is one) and the frozen one (``has_frozen``), (the
    sample's values before any bias: the frozen ones under ``FREEZE``, else the clean ones; the
    new last, has_last, frozen, has_frozen). A freeze repeats the last clean sample before it (the
    clean one when there is none) until no fault acts. The samples are any values of one type
    (the wire tuples, or tuples of floats in compiled code)."""
    if kind == NONE:
        return clean, clean, True, frozen, False
    if kind == FREEZE:
        if not has_frozen:
            frozen = last if has_last else clean
            has_frozen = True
        return frozen, last, has_last, frozen, has_frozen
    return clean, last, has_last, frozen, has_frozen


@kernel
def biased_vector(v: Vec3, w: Any) -> Vec3:
    """``v`` plus the bias of the window row ``w`` (its entries 3, 4, 5)."""
    return (v[0] + w[3], v[1] + w[4], v[2] + w[5])


@kernel
def biased_pressure(p: float, w: Any) -> float:
    """The pressure ``p`` (Pa) plus the bias of the window row ``w`` (its entry 3)."""
    return p + w[3]


@kernel
def biased_fix(f: TangentFrame, lat: float, lon: float, alt: float, w: Any) -> Vec3:
    """The GPS fix (deg, deg, m) moved by the ENU bias (m) of the window row ``w`` in the frame ``f``."""
    x, y, z = geodetic_to_enu(f, lat, lon, alt)
    return enu_to_geodetic(f, x + w[3], y + w[4], z + w[5])


class FaultInjector:
    """Applies the faults of one sensor to its samples (``apply`` per sample, in step order)."""

    def __init__(self, faults: tuple[SensorFault, ...], dt: float, frame: LocalTangentFrame | None = None):
        self.faults = faults
        self.windows = fault_windows(faults, dt)
        """The faults' windows (the kernels' form), in the order of :attr:`faults`."""
        self._frame = frame.coefficients if frame is not None else None
        self._last: Any = None
        self._has_last = False
        self._frozen: Any = None
        self._has_frozen = False

    def active(self, k: int) -> SensorFault | None:
        """The fault acting at step k (the first listed when windows overlap), else None."""
        i = active_fault(k, self.windows)
        return self.faults[i] if i >= 0 else None

    def apply(self, k: int, sample: Any) -> tuple[Any, bool]:
        """(the sample as published, whether consumers may use it as a measurement)."""
        i = active_fault(k, self.windows)
        kind = NONE if i < 0 else int(self.windows[i][2])
        values, self._last, self._has_last, self._frozen, self._has_frozen = fault_memory(
            kind, sample, self._last, self._has_last, self._frozen, self._has_frozen
        )
        if kind == NONE:
            return sample, True
        if kind == DROPOUT:
            return _nan_like(sample), False
        if kind == FREEZE:
            return values._replace(stamp_ns=sample.stamp_ns), True
        return self._biased(sample, self.windows[i]), True

    def _biased(self, s: Any, w: Window) -> Any:
        if isinstance(s, MocapSample):
            return s._replace(position=biased_vector(s.position, w))
        if isinstance(s, ImuSample):
            return s._replace(angular_velocity=biased_vector(s.angular_velocity, w))
        if isinstance(s, BaroSample):
            return s._replace(pressure=biased_pressure(s.pressure, w))
        if isinstance(s, GpsSample):
            assert self._frame is not None
            lat, lon, alt = biased_fix(self._frame, s.latitude, s.longitude, s.altitude, w)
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
