"""The outer loop's failsafe (quad_common.failsafe): any position law wrapped with lost-input modes.

:class:`PositionFailsafe` has the law's ``update(stamp_ns, odom, ref)``; ``odom`` and ``ref`` are
the newest *valid* ones (their stamps say how old they are). Its output is the law's, with
``mode`` (:class:`quad_common.failsafe.Mode`) set:

- reference lost, state valid: the law flies a synthetic reference, the position where the
  reference was lost at rest with its yaw (``hold``); after ``land_after`` s the hold point sinks
  at ``descent_rate`` to z = 0 (``land``; with ``ground_idle`` the rotors then idle);
- state lost: a level attitude at the last yaw and the hover thrust (the vertical thrust of
  nominal flight through a first-order filter, ``hover_tau``), open loop (``hold``); after
  ``land_after`` s that thrust less the larger of ``m_nom k1_z descent_rate`` (the drag force of
  the descent rate in the law's drag model) and ``open_loop_drop`` of it (``land``): open loop,
  the vehicle sinks at the speed where drag balances the missing thrust plus the estimate's
  error, as PX4 descends without a vertical estimate.
"""

from __future__ import annotations

import math
from typing import Any

from quad_common.failsafe import FailsafeParams, Mode, hover_thrust_step
from quad_common.vehicle import VehicleParams
from quad_common.wire import Adaptation, AttitudeSetpoint, Odom, ReferencePoint, ThrustSetpoint
from quad_position_ctrl.controller import PositionCtrlParams, PositionOutput

__all__ = ["PositionFailsafe"]

_ZERO3 = (0.0, 0.0, 0.0)


def _yaw(q: tuple[float, float, float, float]) -> float:
    w, x, y, z = q
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


class PositionFailsafe:
    """``law`` (a PositionController or Se3PositionController) with the failsafe modes."""

    def __init__(self, law: Any, params: FailsafeParams, loop: PositionCtrlParams, nominal: VehicleParams):
        self.law = law
        self.dt = 1.0 / loop.rate
        self.hover_thrust = nominal.mass * nominal.gravity
        """The estimate of the thrust that holds the vehicle, N."""
        self.set_params(params, loop, nominal)
        self._since: int | None = None
        self._hold: tuple[tuple[float, float, float], float] | None = None
        self.mode = Mode.NOMINAL

    def set_params(self, params: FailsafeParams, loop: PositionCtrlParams, nominal: VehicleParams) -> None:
        """Take new failsafe settings, loop limits and nominal model (in flight: the mode, the hold
        point and the hover-thrust estimate are kept)."""
        self.params = params
        self._k1z = loop.k1[2]
        self._m = nominal.mass
        self._state_ns = params.ns(params.state_timeout)
        self._ref_ns = params.ns(params.setpoint_timeout)
        self._land_ns = params.ns(params.land_after)

    def update(self, stamp_ns: int, odom: Odom, ref: ReferencePoint) -> PositionOutput:
        p = self.params
        state_ok = stamp_ns - odom.stamp_ns <= self._state_ns
        ref_ok = stamp_ns - ref.stamp_ns <= self._ref_ns
        if state_ok and ref_ok:
            self._since = None
            self._hold = None
            self.mode = Mode.NOMINAL
            out = self.law.update(stamp_ns, odom, ref)
            _w, x, y, _z = odom.orientation
            r22 = 1.0 - 2.0 * (x * x + y * y)
            self.hover_thrust = hover_thrust_step(
                self.hover_thrust, out.thrust.thrust * r22, self.dt, p.hover_tau
            )
            return out
        if self._since is None:
            self._since = stamp_ns
            self._hold = (odom.position, _yaw(ref.orientation))
        assert self._hold is not None
        lost_for = stamp_ns - self._since
        landing = lost_for > self._land_ns
        self.mode = Mode.LAND if landing else Mode.HOLD
        (hx, hy, hz), psi = self._hold
        if state_ok:  # the reference is lost: fly to the hold point, then let it sink
            z, vz = hz, 0.0
            if landing:
                z = hz - p.descent_rate * (lost_for - self._land_ns) * 1e-9
                vz = -p.descent_rate
                if z <= 0.0:
                    z, vz = 0.0, 0.0
            half = 0.5 * psi
            held = ReferencePoint(
                stamp_ns,
                (hx, hy, z),
                (math.cos(half), 0.0, 0.0, math.sin(half)),
                (0.0, 0.0, vz),
                _ZERO3,
                0.0,
                0.0,
            )
            return self.law.update(stamp_ns, odom, held)._replace(mode=self.mode.value)
        thrust = self.hover_thrust
        if landing:
            drop = max(self._m * self._k1z * p.descent_rate, p.open_loop_drop * thrust)
            thrust = max(thrust - drop, 0.0)
        estimate = getattr(getattr(self.law, "bound", None), "estimate", _ZERO3)
        return PositionOutput(
            AttitudeSetpoint(stamp_ns, (0.0, 0.0, psi)),
            ThrustSetpoint(stamp_ns, thrust),
            Adaptation(stamp_ns, estimate),
            False,
            _ZERO3,
            self.mode.value,
        )
