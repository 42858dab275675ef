"""Everything the attitude controller node is configured with (its ROS parameters)."""

from __future__ import annotations

from dataclasses import dataclass, field

from quad_attitude_ctrl.controller import AttitudeCtrlParams
from quad_common.params import Params, check_range
from quad_common.vehicle import VehicleParams

__all__ = ["AttitudeCtrlConfig"]


@dataclass(frozen=True)
class AttitudeCtrlConfig(Params):
    """The inner loop's gains, its nominal model and the decimations of its inputs."""

    controller: AttitudeCtrlParams = field(default_factory=AttitudeCtrlParams)
    """Law (14): gains, adaptation, command filter, mixer limits."""
    nominal: VehicleParams = field(default_factory=VehicleParams)
    """The controller's model of the vehicle (inertia, arm, rotor coefficients)."""
    odom_decimation: int = 3
    """Decimation of the measured state's producer, steps."""
    setpoint_decimation: int = 10
    """Decimation of the setpoints' producer (the position loop), steps."""

    def validate(self) -> None:
        check_range(self, "odom_decimation", 1, 1_000_000)
        check_range(self, "setpoint_decimation", 1, 1_000_000)
