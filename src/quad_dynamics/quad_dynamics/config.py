"""Everything the dynamics node is configured with, as one parameter set (its ROS parameters).

The launcher and the direct loop build it from a scenario with
:func:`quadsim.sim.config.node_configs`, so both run the plant from the same numbers.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from quad_common.params import Params, check_range
from quad_dynamics.core import EnvelopeParams, EnvironmentParams
from quad_dynamics.plant import PlantParams

__all__ = ["DynamicsConfig"]


@dataclass(frozen=True)
class DynamicsConfig(Params):
    """The plant, its environment and envelope, the seed, and the decimations it follows."""

    plant: PlantParams = field(default_factory=PlantParams)
    """The vehicle as simulated."""
    environment: EnvironmentParams = field(default_factory=EnvironmentParams)
    """Wind and the disturbance schedules F_a(t), F_b(t)."""
    envelope: EnvelopeParams = field(default_factory=EnvelopeParams)
    """Limits beyond which the run stops."""
    seed: int = 0
    """Seed of the run (the dynamics stream: wind, random disturbances)."""
    motor_cmd_decimation: int = 1
    """Decimation of the motor command's producer (the attitude loop), steps."""
    accel_decimation: int = 3
    """Steps between ground-truth accelerations (the IMU decimation); 0: not published."""
    clock_decimation: int = 1
    """Steps between /clock messages (the launcher and the direct loop use the position-loop
    decimation: in lockstep nothing needs the clock faster, see docs/topics.md)."""
    telemetry_decimation: int = 1
    """Steps between ``ground_truth/rotor_speeds`` and ``ground_truth/disturbance`` messages."""

    def validate(self) -> None:
        check_range(self, "seed", 0, 2**63 - 1)
        check_range(self, "motor_cmd_decimation", 1, 1_000_000)
        check_range(self, "accel_decimation", 0, 1_000_000)
        check_range(self, "clock_decimation", 1, 1_000_000)
        check_range(self, "telemetry_decimation", 1, 1_000_000)
