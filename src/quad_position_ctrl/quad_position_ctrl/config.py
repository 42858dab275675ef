"""Everything the position controller node is configured with (its ROS parameters)."""

from __future__ import annotations

from dataclasses import dataclass, field

from quad_common.params import Params, check_range
from quad_common.vehicle import VehicleParams
from quad_position_ctrl.controller import PositionCtrlParams

__all__ = ["PositionCtrlConfig"]


@dataclass(frozen=True)
class PositionCtrlConfig(Params):
    """The outer loop's gains, its nominal model and the decimation of its measured state."""

    controller: PositionCtrlParams = field(default_factory=PositionCtrlParams)
    """Law (13): gains, adaptation, tilt clamp, mapping."""
    nominal: VehicleParams = field(default_factory=VehicleParams)
    """The controller's model of the vehicle (separate from the plant: model error is explicit)."""
    odom_decimation: int = 3
    """Decimation of the measured state's producer, steps."""

    def validate(self) -> None:
        check_range(self, "odom_decimation", 1, 1_000_000)
