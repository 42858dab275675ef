"""attitude_ctrl_node: the inner loop, law (14) or the SE(3) law, the inverse mixer and rotor speeds;
or an attitude- or full-level controller of one's own (parameters ``plugin.*``, ``full``;
docs/controllers.md: a full-level one takes ``odom`` and ``reference`` instead of the setpoints).

Subscribes ``odom`` (the measured state: orientation and body rates; the paper assumes attitude
and its first derivative are measured, and ``odom`` is where the sensors node puts them -- the
gyro rates, the AHRS or motion-capture attitude), ``attitude_setpoint`` and ``thrust_setpoint``;
at each of its steps publishes ``motor_cmd`` (sensor_msgs/JointState, velocity = commanded rotor
speeds, rad/s), ``wrench_cmd`` (U1..U4 before saturation) and ``attitude_ctrl/adaptation``,
through :class:`quad_attitude_ctrl.controller.AttitudeController` or, with parameter
``law: se3``, :class:`quad_attitude_ctrl.se3.Se3AttitudeController` (Lee et al.'s geometric law;
its adaptation estimates are published as zeros).

Without a measured state or setpoints (only when an input was lost), it commands the rotors at
rest. Gains, limits, adaptation, filter and nominal model may change in flight; the law, the rate
and input decimations are read-only.
"""

from __future__ import annotations

import sys

from quad_attitude_ctrl.config import AttitudeCtrlConfig
from quad_common.lockstep import InputSpec, Step
from quad_common.schedule import decimation
from quad_common.validate import Limits
from quad_common.wire import RotorSpeeds
from quad_ros.rosnode import GraphNode, main_for
from quad_ros.rosparams import ParamBinding

__all__ = ["AttitudeCtrlNode", "main"]

_READ_ONLY = (
    "law",
    "controller.rate",
    "odom_decimation",
    "setpoint_decimation",
    "telemetry_decimation",
    "controller.failsafe.enabled",
    "plugin",
    "full",
)
_REST = (0.0, 0.0, 0.0, 0.0)


class AttitudeCtrlNode(GraphNode):
    """The inner loop of one vehicle as a node (see the module docstring)."""

    def __init__(self, **kwargs: object) -> None:
        super().__init__("attitude_ctrl_node", **kwargs)
        self.binding = ParamBinding(
            self, AttitudeCtrlConfig(), read_only=_READ_ONLY, on_change=self._reconfigure
        )
        cfg = self.binding.value
        self.controller = cfg.make_harness(self.step_ns)
        """The loop's controller behind its harness (quad_attitude_ctrl.plugin)."""
        self.full = cfg.full
        n = decimation(cfg.controller.rate, self.dt, "controller.rate")
        for key in ("motor_cmd", "wrench_cmd", "att_adapt"):
            self.publisher(key)
        self.telemetry_n = cfg.telemetry_decimation
        self.saturations = 0
        self.mode = "nominal"
        """The failsafe mode of the latest update (quad_common.failsafe)."""
        self.limits = Limits.for_vehicle(cfg.nominal)
        if self.full:  # a full-level controller: state and reference, no setpoints
            inputs = [InputSpec("odom", cfg.odom_decimation), InputSpec("reference", cfg.setpoint_decimation)]
        else:
            self.check_as = {"odom": "odom_attitude"}  # the law reads the attitude and body rates only
            inputs = [
                InputSpec("odom", cfg.odom_decimation),
                InputSpec("attitude_sp", cfg.setpoint_decimation),
                InputSpec("thrust_sp", cfg.setpoint_decimation),
            ]
        self.setup_inputs(n, inputs)

    def diagnostic_values(self) -> list[tuple[str, str]]:
        return [("mixer saturations", str(self.saturations)), ("failsafe mode", self.mode)]

    def _reconfigure(self, cfg: AttitudeCtrlConfig) -> None:
        if cfg.plugin.type:
            self.get_logger().warning(f"parameters changed: {cfg.plugin.type} is no shipped law: no effect")
            return
        cfg.reconfigure(self.controller.law)
        self.get_logger().info("parameters changed: acting from the next step")

    def compute(self, step: Step) -> None:
        v = step.values
        odom = v.get("odom")
        if self.full:
            ref = v.get("reference")
            if odom is None or ref is None:
                self.publish("motor_cmd", RotorSpeeds(step.stamp_ns, _REST))
                return
            out = self.controller.update(step.stamp_ns, odom, ref)
        else:
            att, thrust = v.get("attitude_sp"), v.get("thrust_sp")
            if odom is None or att is None or thrust is None:
                self.publish("motor_cmd", RotorSpeeds(step.stamp_ns, _REST))
                return
            out = self.controller.update(step.stamp_ns, odom, att, thrust)
        if out.mix.saturated:
            self.saturations += 1
        if out.mode != self.mode:
            self.mode = out.mode
            self.log_mode(out.mode, step.stamp_ns)
        self.publish("motor_cmd", out.motor)
        if step.k % self.telemetry_n == 0:
            self.publish("wrench_cmd", out.wrench)
            self.publish("att_adapt", out.adaptation)


def main(args: list[str] | None = None) -> int:
    """``ros2 run quad_attitude_ctrl attitude_ctrl_node``."""
    return main_for(AttitudeCtrlNode, args)


if __name__ == "__main__":
    sys.exit(main())
