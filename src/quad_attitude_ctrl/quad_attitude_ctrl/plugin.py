"""The attitude loop's harness: any attitude- or full-level controller, shipped or not, called the same way.

:class:`AttitudeHarness` calls ``law.update(stamp_ns, odom, attitude, thrust)`` (level
``attitude``) or ``law.update(stamp_ns, odom, reference)`` (level ``full``; see
:mod:`quad_common.controllers`) and hands back an
:class:`~quad_attitude_ctrl.controller.AttitudeOutput`, what the node publishes and the direct loop
logs. A shipped law returns one already. Any other controller returns
:class:`~quad_common.controllers.RotorCommand` (rotor speeds, rad/s, clipped to the nominal
vehicle's limits when ``mixer_limits`` is on, a clip counted as a mixer saturation) or
:class:`~quad_common.controllers.WrenchCommand` (thrust and torques through the nominal mixer,
as the shipped laws' are). The output is checked: an exception inside ``update``, a command of
another type or shape, or a value that is not finite raises
:class:`~quad_common.controllers.ControllerFault` naming the controller, step and time.
"""

from __future__ import annotations

from typing import Any

from quad_attitude_ctrl.controller import AttitudeOutput
from quad_common.controllers import ControllerFault, Harness, RotorCommand, WrenchCommand, check_finite
from quad_common.mixer import Mixer, MixResult, Priority, wrench_from_speeds
from quad_common.vehicle import VehicleParams
from quad_common.wire import Adaptation, RotorSpeeds, WrenchCmd

__all__ = ["AttitudeHarness"]

_ZERO = (0.0, 0.0, 0.0)


class AttitudeHarness(Harness):
    """One attitude- or full-level controller behind the checks of the module docstring."""

    __slots__ = ("_arm", "_drag", "_lift", "_limits", "_wmax", "_wmin", "mixer")

    def __init__(
        self, law: Any, spec: str, step_ns: int, nominal: VehicleParams, limits: bool,
        priority: Priority = "thrust",
    ) -> None:  # fmt: skip
        super().__init__(law, spec, step_ns)
        self.mixer = Mixer(nominal, limits, priority)
        """The nominal vehicle's inverse mixer (for :class:`WrenchCommand`)."""
        self._limits = limits
        self._wmin, self._wmax = nominal.min_rotor_speed, nominal.max_rotor_speed
        self._arm, self._lift, self._drag = (
            nominal.arm_length,
            nominal.lift_coefficient,
            nominal.drag_torque_coefficient,
        )

    def update(self, stamp_ns: int, *inputs: Any) -> AttitudeOutput:
        """One step of the controller at ``stamp_ns`` (inputs as its level takes them), checked."""
        try:
            out = self._update(stamp_ns, *inputs)
        except ControllerFault:
            raise
        except Exception as exc:
            raise self._fault(stamp_ns, f"update raised {type(exc).__name__}: {exc}") from exc
        if type(out) is AttitudeOutput:
            w1, w2, w3, w4 = out.motor.speeds
            total = w1 + w2 + w3 + w4
            if total - total == 0.0:  # NaN exactly when a speed is NaN or infinite (the hot path)
                return out
            raise self._fault(stamp_ns, f"not finite: rotor speeds {out.motor.speeds}")
        if isinstance(out, RotorCommand):
            return self._rotors(stamp_ns, out.speeds)
        if isinstance(out, WrenchCommand):
            return self._wrench(stamp_ns, out.thrust, out.torque)
        raise self._fault(
            stamp_ns, f"update returned {type(out).__name__}, not RotorCommand or WrenchCommand"
        )

    def _rotors(self, stamp_ns: int, speeds: Any) -> AttitudeOutput:
        try:
            w1, w2, w3, w4 = (float(w) for w in speeds)
        except (TypeError, ValueError):
            raise self._fault(stamp_ns, f"RotorCommand needs 4 rotor speeds, got {speeds!r}") from None
        if not check_finite((w1, w2, w3, w4)):
            raise self._fault(stamp_ns, f"not finite: rotor speeds {(w1, w2, w3, w4)}")
        clipped = False
        if self._limits:
            lo, hi = self._wmin, self._wmax
            ws = tuple(lo if w < lo else (hi if w > hi else w) for w in (w1, w2, w3, w4))
            clipped = ws != (w1, w2, w3, w4)
            w1, w2, w3, w4 = ws
        u = wrench_from_speeds(w1, w2, w3, w4, self._arm, self._lift, self._drag)
        speeds4 = (w1, w2, w3, w4)
        return AttitudeOutput(
            RotorSpeeds(stamp_ns, speeds4),
            WrenchCmd(stamp_ns, u[0], (u[1], u[2], u[3])),
            Adaptation(stamp_ns, _ZERO),
            MixResult(speeds4, clipped, clipped, clipped),
            _ZERO,
        )

    def _wrench(self, stamp_ns: int, thrust: Any, torque: Any) -> AttitudeOutput:
        try:
            t2, t3, t4 = torque
            u = (float(thrust), float(t2), float(t3), float(t4))
        except (TypeError, ValueError):
            raise self._fault(
                stamp_ns, f"WrenchCommand needs a thrust and 3 torques, got {thrust!r}, {torque!r}"
            ) from None
        if not check_finite(u):
            raise self._fault(stamp_ns, f"not finite: thrust {u[0]}, torques {u[1:]}")
        mix = self.mixer.mix(*u)
        return AttitudeOutput(
            RotorSpeeds(stamp_ns, mix.speeds),
            WrenchCmd(stamp_ns, u[0], u[1:]),
            Adaptation(stamp_ns, _ZERO),
            mix,
            _ZERO,
        )
