"""The sensor suite: every sensor of the vehicle and the measured state, stepped with the loop.

At each base step k (t = k dt) the plant hands over the ground truth (``Odom``: position world
ENU, orientation body to world, linear velocity body, angular velocity body) and the world
kinematic acceleration (m/s^2, gravity not included). :meth:`SensorSuite.step` returns a
:class:`SensorOutputs` with the sample of each sensor that is due at k (``k % n == 0`` for its
decimation n, :mod:`quad_common.schedule`) and ``None`` for the others. Order within a step:
IMU, barometer, GPS, mocap, then the measured state (which therefore sees the samples of the
same step). Default rates: IMU 333.3 Hz ("about 300 Hz", decimation 3 of 1 kHz), barometer
50 Hz, GPS 10 Hz, mocap 100 Hz, measured state at the IMU rate. Sensor models:
:mod:`quad_sensors.imu`, :mod:`quad_sensors.baro`, :mod:`quad_sensors.gps`,
:mod:`quad_sensors.mocap`, :mod:`quad_sensors.measured`.

Randomness: the generator passed in is split with ``Generator.spawn`` into five children
(IMU, barometer, GPS, mocap, measured state, in this order, always all five), and each sensor
splits its child again per noise channel. Enabling, disabling or re-tuning one sensor
therefore leaves the noise of every other sensor unchanged, and a seed reproduces a run.
The parent generator's own stream is not consumed.

Steps must be consecutive (k, k+1, ...): the mocap delay line records the truth of every step.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from quad_common.frames import Vec3
from quad_common.params import ParameterError, Params
from quad_common.schedule import dt_ns
from quad_common.wire import BaroSample, GpsSample, ImuSample, MocapSample, Odom
from quad_sensors.baro import Barometer, BaroParams
from quad_sensors.faults import FaultInjector, SensorFault
from quad_sensors.gps import Gps, GpsParams
from quad_sensors.imu import Imu, ImuParams
from quad_sensors.measured import MeasuredParams, MeasuredState
from quad_sensors.mocap import Mocap, MocapParams, latency_steps
from quad_sensors.noise import spawn

__all__ = [
    "BaroParams",
    "GpsParams",
    "ImuParams",
    "MeasuredParams",
    "MocapParams",
    "SensorOutputs",
    "SensorSuite",
    "SensorSuiteParams",
]


@dataclass(frozen=True)
class SensorSuiteParams(Params):
    """All sensor parameters. The measured state's source must have its sensors enabled."""

    imu: ImuParams = field(default_factory=ImuParams)
    """Gyro, accelerometer, AHRS attitude."""
    baro: BaroParams = field(default_factory=BaroParams)
    """Barometric altitude."""
    gps: GpsParams = field(default_factory=GpsParams)
    """GPS position."""
    mocap: MocapParams = field(default_factory=MocapParams)
    """Motion capture pose."""
    measured: MeasuredParams = field(default_factory=MeasuredParams)
    """The odometry the controllers use."""
    faults: tuple[SensorFault, ...] = ()
    """Injected sensor faults (dropout, freeze, bias), see :mod:`quad_sensors.faults`."""

    def validate(self) -> None:
        for i, f in enumerate(self.faults):
            if not getattr(self, f.sensor).enabled:
                raise ParameterError(f"faults[{i}].sensor", f"{f.sensor} is not enabled")
        m = self.measured
        if not m.enabled or m.source == "truth":
            return
        needed = ("imu", "mocap") if m.source == "mocap" else ("imu", "gps", "baro")
        for name in needed:
            if not getattr(self, name).enabled:
                raise ParameterError(
                    "measured.source",
                    f"source {m.source!r} needs the {name} (angular velocity from the gyro"
                    f"{'' if name == 'imu' else ', position from ' + name}), but {name}.enabled is false",
                )


def _measured_timeout(p: SensorSuiteParams) -> float:
    """Age (s) beyond which the measured state declares a source lost (MeasuredParams.timeout)."""
    m = p.measured
    if m.timeout is not None:
        return m.timeout
    if m.source == "truth":
        return math.inf
    rates = (
        [p.imu.rate_hz, p.mocap.rate_hz]
        if m.source == "mocap"
        else [p.imu.rate_hz, p.gps.rate_hz, p.baro.rate_hz]
    )
    latency = p.mocap.latency if m.source == "mocap" else 0.0
    return 3.0 / min(rates) + latency


_new_tuple = tuple.__new__
"""Builds a NamedTuple from a tuple of its fields without the Python-level ``__new__``."""


class SensorOutputs(NamedTuple):
    """What the sensors produce at one step: a sample where a sensor is due, else None."""

    stamp_ns: int
    """k * dt, ns (exact integer)."""
    imu: ImuSample | None
    baro: BaroSample | None
    gps: GpsSample | None
    mocap: MocapSample | None
    measured: Odom | None
    """The measured state (odometry for the controllers)."""


class SensorSuite:
    """All sensors of the vehicle, stepped once per base step ``dt`` (s); ``g`` gravity, m/s^2.

    ParameterError (naming the dotted key, e.g. ``imu.rate_hz``, ``mocap.latency``) when a rate
    is not an integer decimation of dt or the latency not a whole number of steps.
    """

    def __init__(
        self, params: SensorSuiteParams, rng: np.random.Generator, dt: float, g: float = 9.81
    ) -> None:
        if not g > 0.0:
            raise ParameterError("g", f"must be > 0 m/s^2, got {g!r}")
        self.params = params
        self.dt = dt
        self._step_ns = dt_ns(dt)
        ch = spawn(rng, 5)
        p = params
        self.imu = Imu(p.imu, ch[0], dt, g) if p.imu.enabled else None
        self.baro = Barometer(p.baro, ch[1], dt) if p.baro.enabled else None
        self.gps = Gps(p.gps, ch[2], dt) if p.gps.enabled else None
        self.mocap = Mocap(p.mocap, ch[3], dt) if p.mocap.enabled else None
        timeout = _measured_timeout(p)
        self.measured = (
            MeasuredState(p.measured, ch[4], dt, p.imu.rate_hz, p.baro, p.gps, timeout)
            if p.measured.enabled
            else None
        )
        frame = self.gps.frame if self.gps is not None else None
        self._faults = {
            name: FaultInjector(tuple(f for f in p.faults if f.sensor == name), dt, frame)
            for name in ("imu", "baro", "gps", "mocap")
            if any(f.sensor == name for f in p.faults)
        }
        self.fault_injectors = self._faults
        """The :class:`FaultInjector` of each faulty sensor (``imu``, ``baro``, ``gps``, ``mocap``)."""
        # Decimations; 0 marks a disabled sensor (never due).
        self._n_imu = self.imu.n if self.imu else 0
        self._n_baro = self.baro.n if self.baro else 0
        self._n_gps = self.gps.n if self.gps else 0
        self._n_mocap = self.mocap.n if self.mocap else 0
        self._n_meas = self.measured.n if self.measured else 0
        self._push = self.mocap.push if self.mocap is not None and self.mocap.latency_steps else None
        self._truth_odom = self.measured is not None and p.measured.source == "truth"
        self._delay: deque[Odom] | None = None
        """The measured states of the last D / period outputs (MeasuredParams.delay), or None."""
        if self.measured is not None and p.measured.delay > 0.0:
            steps = latency_steps(p.measured.delay, dt, "measured.delay")
            if steps % self._n_meas:
                raise ParameterError(
                    "measured.delay",
                    f"{p.measured.delay!r} s is not a whole number of output periods "
                    f"({self._n_meas * dt!r} s, measured.rate_hz)",
                )
            self._delay = deque(maxlen=steps // self._n_meas + 1)
        self.delay_outputs = self._delay.maxlen - 1 if self._delay is not None else 0  # type: ignore[operator]
        """MeasuredParams.delay in output periods (0: none)."""

    @property
    def decimations(self) -> dict[str, int]:
        """Decimation n of every enabled sensor (it is due at the steps with k % n == 0)."""
        pairs = {
            "imu": self._n_imu,
            "baro": self._n_baro,
            "gps": self._n_gps,
            "mocap": self._n_mocap,
            "measured": self._n_meas,
        }
        return {name: n for name, n in pairs.items() if n}

    def step(self, k: int, truth: Odom, accel_world: Vec3) -> SensorOutputs:
        """The sensor outputs of step ``k`` for the true state ``truth`` and world acceleration (m/s^2)."""
        stamp = k * self._step_ns
        meas = self.measured
        imu = baro = gps = mocap = odom = None
        faults = self._faults
        n = self._n_imu
        if n and k % n == 0:
            imu = self.imu.sample(stamp, truth, accel_world)  # type: ignore[union-attr]
            usable = True
            if faults and "imu" in faults:
                imu, usable = faults["imu"].apply(k, imu)
            if meas is not None and usable:
                meas.on_imu(imu)
        n = self._n_baro
        if n and k % n == 0:
            baro = self.baro.sample(stamp, truth)  # type: ignore[union-attr]
            usable = True
            if faults and "baro" in faults:
                baro, usable = faults["baro"].apply(k, baro)
            if meas is not None and usable:
                meas.on_baro(baro, truth)
        n = self._n_gps
        if n and k % n == 0:
            gps = self.gps.sample(stamp, truth)  # type: ignore[union-attr]
            usable = True
            if faults and "gps" in faults:
                gps, usable = faults["gps"].apply(k, gps)
            if meas is not None and usable:
                meas.on_gps(gps, truth)
        if self._push is not None:
            self._push(truth)
        n = self._n_mocap
        if n and k % n == 0:
            mc = self.mocap
            mocap = mc.sample(stamp, truth)  # type: ignore[union-attr]
            usable = True
            if faults and "mocap" in faults:
                mocap, usable = faults["mocap"].apply(k, mocap)
            if meas is not None and usable:
                meas.on_mocap(mocap, mc.captured)  # type: ignore[union-attr, arg-type]
        n = self._n_meas
        if n and k % n == 0:
            # (for the truth source, what MeasuredState.output returns, without the call)
            truth_odom = self._truth_odom and truth.stamp_ns == stamp
            odom = truth if truth_odom else meas.output(stamp, truth)  # type: ignore[union-attr]
            line = self._delay
            if line is not None and odom is not None:
                line.append(odom)
                odom = _new_tuple(Odom, (stamp, *line[0][1:]))
        return _new_tuple(SensorOutputs, (stamp, imu, baro, gps, mocap, odom))
