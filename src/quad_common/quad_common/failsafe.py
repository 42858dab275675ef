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

Kernels (:mod:`quad_common.kernels`): the mode machine is :func:`failsafe_mode` over the frozen
:class:`FailsafeCoefficients`, the modes coded as ints (:data:`NOMINAL` 0, :data:`HOLD` 1,
:data:`LAND` 2; :data:`MODES` maps a code to its :class:`Mode`); each loop's wrapper
(``quad_position_ctrl.failsafe``, ``quad_attitude_ctrl.failsafe``) builds on it, with one
whole-update kernel per law for the batched loop.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import NamedTuple

from quad_common.kernels import kernel
from quad_common.params import Params, check_positive, check_range

__all__ = [
    "HOLD",
    "LAND",
    "MODES",
    "NOMINAL",
    "FailsafeCoefficients",
    "FailsafeParams",
    "Mode",
    "failsafe_coefficients",
    "failsafe_mode",
    "hover_thrust_step",
]

NOMINAL, HOLD, LAND = 0, 1, 2
"""The mode codes the kernels return."""


class Mode(enum.Enum):
    """Failsafe mode of a loop."""

    NOMINAL = "nominal"
    HOLD = "hold"
    LAND = "land"


MODES = (Mode.NOMINAL, Mode.HOLD, Mode.LAND)
"""The :class:`Mode` of each mode code (``MODES[code]``)."""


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


class FailsafeCoefficients(NamedTuple):
    """What the failsafe kernels need of one loop (public, frozen; :func:`failsafe_coefficients`)."""

    state_timeout_ns: int
    """``state_timeout`` in ns: a measured state older than this is lost."""
    setpoint_timeout_ns: int
    """``setpoint_timeout`` in ns."""
    land_after_ns: int
    """``land_after`` in ns: lost longer than this, ``land``."""
    descent_rate: float
    """m/s."""
    open_loop_drop: float
    """Fraction of the hover (attitude loop: the held) thrust taken off in open-loop ``land``."""
    hover_tau: float
    """Time constant of the hover-thrust estimate, s."""
    dt: float
    """The loop's period, s (the hover-thrust estimate's step; 0 where unused)."""
    drag_drop: float
    """Position loop: ``m_nom k1_z descent_rate``, N (the drag force of the descent rate); 0 elsewhere."""


def failsafe_coefficients(
    params: FailsafeParams, dt: float = 0.0, drag_drop: float = 0.0
) -> FailsafeCoefficients:
    """The coefficients of ``params`` for a loop of period ``dt`` (s) and ``drag_drop`` (N)."""
    return FailsafeCoefficients(
        params.ns(params.state_timeout),
        params.ns(params.setpoint_timeout),
        params.ns(params.land_after),
        float(params.descent_rate),
        float(params.open_loop_drop),
        float(params.hover_tau),
        float(dt),
        float(drag_drop),
    )


@kernel
def failsafe_mode(
    fc: FailsafeCoefficients, active: bool, since_ns: int, state_ok: bool, setpoint_ok: bool, now_ns: int
) -> tuple[int, bool, int, bool, int]:
    """The mode machine of one update at ``now_ns``: from whether an input was lost at the previous
    update (``active``, since ``since_ns``) and whether the measured state and the setpoint are
    fresh now, (mode code, active, since_ns, entered: the loss starts at this update (the hold is
    taken now), lost for ns). Every input fresh: ``NOMINAL`` (the loss forgotten)."""
    if state_ok and setpoint_ok:
        return NOMINAL, False, 0, False, 0
    entered = not active
    if entered:
        since_ns = now_ns
    lost_for = now_ns - since_ns
    mode = LAND if lost_for > fc.land_after_ns else HOLD
    return mode, True, since_ns, entered, lost_for


@kernel
def hover_thrust_step(estimate: float, vertical_thrust: float, dt: float, tau: float) -> float:
    """One step of the first-order estimate of the hover thrust (N): exact for a held input."""
    a = 1.0 - math.exp(-dt / tau)
    return estimate + a * (vertical_thrust - estimate)
