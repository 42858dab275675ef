"""Everything the reference node is configured with, as one parameter set (its ROS parameters)."""

from __future__ import annotations

from dataclasses import dataclass, field

from quad_common.params import ParameterError, Params, check_range
from quad_reference.trajectories import HoverParams, ReferenceParams, reference_from_mapping

__all__ = ["ReferenceConfig"]


@dataclass(frozen=True)
class ReferenceConfig(Params):
    """The trajectory and the rate it is published at (the position loop's)."""

    reference: ReferenceParams = field(
        default_factory=HoverParams, metadata={"loader": reference_from_mapping}
    )
    """The trajectory (``kind`` selects paper, takeoff_land, hover, circle, figure8)."""
    decimation: int = 10
    """Steps between published reference points (the position loop's decimation)."""
    clock_decimation: int = 1
    """Steps between the /clock messages it steps on (the dynamics node's clock_decimation)."""

    def validate(self) -> None:
        check_range(self, "decimation", 1, 1_000_000)
        check_range(self, "clock_decimation", 1, 1_000_000)
        if self.decimation % self.clock_decimation:
            raise ParameterError(
                "clock_decimation",
                f"{self.clock_decimation} does not divide decimation {self.decimation}: the reference "
                "would wait for a /clock that never comes",
            )
