"""Failsafe of a control loop whose inputs stop being valid (PX4's "failsafe" in spirit).

A loop is given, at each of its updates, the latest *valid* input of each kind (an invalid or
missing message is never handed on: the node or the direct loop keeps the last valid one), with
that input's own stamp. An input older than its timeout counts as lost:

=============  ===========================================================================
mode           what the loop commands
=============  ===========================================================================
``nominal``    its control law (every input fresh)
``hold``       the setpoint lost: hold (position loop: the position where it was lost, at
               rest; attitude loop: level at the last yaw, the last hover thrust). The
               measured state lost: level with the hover thrust the loop had learnt
               (position loop) or no torque at the last thrust (attitude loop): open loop
``land``       after ``land_after`` s of ``hold``: descend at ``descent_rate`` (closed loop
               while the state is valid: the hold point sinks to the ground; open loop: the
               hover thrust less the larger of the drag force of that rate,
               ``m_nom k1_z descent_rate``, and ``open_loop_drop`` of the hover thrust)
=============  ===========================================================================

Recovery: the update at which every input is fresh again is a ``nominal`` one (the law resumes
from its own state; the hold point and the timers are forgotten). The mode is part of every
update's output, published by the nodes and recorded.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from quad_common.params import Params, check_positive, check_range

__all__ = ["FailsafeParams", "Mode", "hover_thrust_step"]


class Mode(enum.Enum):
    """Failsafe mode of a loop."""

    NOMINAL = "nominal"
    HOLD = "hold"
    LAND = "land"


@dataclass(frozen=True)
class FailsafeParams(Params):
    """When a loop declares an input lost and what it does then (off by default)."""

    enabled: bool = False
    """Wrap the loop's law in the failsafe (off: the law flies on the last valid inputs)."""
    state_timeout: float = 0.2
    """Age of the newest valid measured state beyond which it is lost, s."""
    setpoint_timeout: float = 0.5
    """Age of the newest valid setpoint (reference, attitude/thrust setpoint) beyond which it is lost, s."""
    land_after: float = 2.0
    """Time in ``hold`` before ``land``, s."""
    descent_rate: float = 0.5
    """Descent speed of ``land``, m/s."""
    open_loop_drop: float = 0.05
    """Open-loop ``land`` without a drag gain: this fraction of the hover thrust is taken off."""
    hover_tau: float = 0.5
    """Time constant of the hover-thrust estimate (the vertical thrust of nominal flight), s:
    short enough to forget a climb within seconds, long enough to average the thrust noise."""

    def validate(self) -> None:
        check_positive(self, "state_timeout", "setpoint_timeout", "descent_rate", "hover_tau")
        check_range(self, "land_after", 0.0, 1e6)
        check_range(self, "open_loop_drop", 0.0, 1.0, hi_open=True)

    def ns(self, seconds: float) -> int:
        """Seconds as integer nanoseconds."""
        return round(seconds * 1e9)


def hover_thrust_step(estimate: float, vertical_thrust: float, dt: float, tau: float) -> float:
    """One step of the first-order estimate of the hover thrust (N): exact for a held input."""
    a = 1.0 - math.exp(-dt / tau)
    return estimate + a * (vertical_thrust - estimate)
