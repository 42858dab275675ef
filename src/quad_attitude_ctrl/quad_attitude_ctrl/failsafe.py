"""The inner loop's failsafe (quad_common.failsafe): any attitude law wrapped with lost-input modes.

:class:`AttitudeFailsafe` has the law's ``update(stamp_ns, odom, attitude, thrust)``; the inputs
are the newest *valid* ones (their stamps say how old they are). Its output is the law's, with
``mode`` set:

- setpoints lost, state valid: the law levels the vehicle at the last yaw with the last thrust
  (``hold``), then that thrust less ``open_loop_drop`` of it (``land``);
- state (attitude, body rates) lost: no torque, every rotor at the speed of the last thrust
  (``hold``; without an attitude measurement nothing can level the vehicle), then that thrust
  less ``open_loop_drop`` (``land``).
"""

from __future__ import annotations

from typing import Any

from quad_attitude_ctrl.controller import AttitudeOutput
from quad_common.failsafe import FailsafeParams, Mode
from quad_common.wire import Adaptation, AttitudeSetpoint, Odom, RotorSpeeds, ThrustSetpoint, WrenchCmd

__all__ = ["AttitudeFailsafe"]

_ZERO3 = (0.0, 0.0, 0.0)


class AttitudeFailsafe:
    """``law`` (an AttitudeController or Se3AttitudeController) with the failsafe modes."""

    def __init__(self, law: Any, params: FailsafeParams) -> None:
        self.law = law
        self.set_params(params)
        self._since: int | None = None
        self._held: tuple[float, float] | None = None
        self.mode = Mode.NOMINAL

    def set_params(self, params: FailsafeParams) -> None:
        """Take new failsafe settings (in flight: the mode and what it holds are kept)."""
        self.params = params
        self._state_ns = params.ns(params.state_timeout)
        self._sp_ns = params.ns(params.setpoint_timeout)
        self._land_ns = params.ns(params.land_after)

    def update(
        self, stamp_ns: int, odom: Odom, attitude: AttitudeSetpoint, thrust: ThrustSetpoint
    ) -> AttitudeOutput:
        state_ok = stamp_ns - odom.stamp_ns <= self._state_ns
        sp_ok = stamp_ns - attitude.stamp_ns <= self._sp_ns and stamp_ns - thrust.stamp_ns <= self._sp_ns
        if state_ok and sp_ok:
            self._since = None
            self._held = None
            self.mode = Mode.NOMINAL
            return self.law.update(stamp_ns, odom, attitude, thrust)
        if self._since is None:
            self._since = stamp_ns
            self._held = (attitude.angles[2], thrust.thrust)
        assert self._held is not None
        psi, u1 = self._held
        landing = stamp_ns - self._since > self._land_ns
        self.mode = Mode.LAND if landing else Mode.HOLD
        if landing:
            u1 = u1 * (1.0 - self.params.open_loop_drop)
        if state_ok:
            out = self.law.update(
                stamp_ns, odom, AttitudeSetpoint(stamp_ns, (0.0, 0.0, psi)), ThrustSetpoint(stamp_ns, u1)
            )
            return out._replace(mode=self.mode.value)
        mix = self.law.mixer.mix(u1, 0.0, 0.0, 0.0)
        estimate = self.law.bound.estimate if hasattr(self.law, "bound") else _ZERO3
        return AttitudeOutput(
            RotorSpeeds(stamp_ns, mix.speeds),
            WrenchCmd(stamp_ns, u1, _ZERO3),
            Adaptation(stamp_ns, estimate),
            mix,
            _ZERO3,
            self.mode.value,
        )
