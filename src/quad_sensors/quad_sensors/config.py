"""Everything the sensors node is configured with, as one parameter set (its ROS parameters)."""

from __future__ import annotations

from dataclasses import dataclass, field

from quad_common.params import Params, check_range
from quad_sensors.sensors import SensorSuiteParams

__all__ = ["SensorsConfig"]


@dataclass(frozen=True)
class SensorsConfig(Params):
    """The sensor suite, the seed and the plant's gravity (the accelerometer's reference)."""

    sensors: SensorSuiteParams = field(default_factory=SensorSuiteParams)
    """IMU, barometer, GPS, motion capture and the measured state."""
    seed: int = 0
    """Seed of the run (the sensors stream)."""
    gravity: float = 9.81
    """Gravitational acceleration of the simulated world, m/s^2 (the plant's value)."""
    accel_decimation: int = 3
    """Steps between the plant's ground-truth accelerations (the IMU decimation); 0: none."""

    def validate(self) -> None:
        check_range(self, "seed", 0, 2**63 - 1)
        check_range(self, "gravity", 0.0, 100.0, lo_open=True)
        check_range(self, "accel_decimation", 0, 1_000_000)
