"""position_ctrl_node: the outer loop, law (13) with the arcsin mapping, the SE(3) law, or a
position-level controller of one's own (parameters ``plugin.*``, docs/controllers.md).

Subscribes ``odom`` (the measured state) and ``reference``; at each of its steps publishes
``attitude_setpoint`` (x = phi_d, y = theta_d, z = psi_d, rad), ``thrust_setpoint``
(force.z = U1, N) and ``position_ctrl/adaptation`` (the bound estimates, m/s^2), all stamped with
the step's time, through :class:`quad_position_ctrl.controller.PositionController` or, with
parameter ``law: se3``, :class:`quad_position_ctrl.se3.Se3PositionController` (Lee et al.'s
geometric law; its adaptation estimates are published as zeros).

Gains, limits, adaptation and the nominal model are ROS parameters that may change in flight
(validated as a whole; a rejected value keeps the old one and says why); the new values act
from the next step, with the adaptive estimate kept. The law, the rate and input decimations
are read-only.
"""

from __future__ import annotations

import sys

from quad_common.lockstep import InputSpec, Step
from quad_common.schedule import decimation
from quad_common.validate import Limits
from quad_position_ctrl.config import PositionCtrlConfig
from quad_ros.rosnode import GraphNode, main_for
from quad_ros.rosparams import ParamBinding

__all__ = ["PositionCtrlNode", "main"]

_READ_ONLY = (
    "law",
    "controller.rate",
    "odom_decimation",
    "controller.failsafe.enabled",
    "plugin",
)


class PositionCtrlNode(GraphNode):
    """The outer loop of one vehicle as a node (see the module docstring)."""

    def __init__(self, **kwargs: object) -> None:
        super().__init__("position_ctrl_node", **kwargs)
        self.binding = ParamBinding(
            self, PositionCtrlConfig(), read_only=_READ_ONLY, on_change=self._reconfigure
        )
        cfg = self.binding.value
        self.controller = cfg.make_harness(self.step_ns)
        """The loop's controller behind its harness (quad_position_ctrl.plugin)."""
        n = decimation(cfg.controller.rate, self.dt, "controller.rate")
        for key in ("attitude_sp", "thrust_sp", "pos_adapt"):
            self.publisher(key)
        self.tilt_clamps = 0
        self.mode = "nominal"
        """The failsafe mode of the latest update (quad_common.failsafe)."""
        self.limits = Limits.for_vehicle(cfg.nominal)
        self.setup_inputs(n, [InputSpec("odom", cfg.odom_decimation), InputSpec("reference", n)])

    def diagnostic_values(self) -> list[tuple[str, str]]:
        return [("tilt clamps", str(self.tilt_clamps)), ("failsafe mode", self.mode)]

    def _reconfigure(self, cfg: PositionCtrlConfig) -> None:
        if cfg.plugin.type:
            self.get_logger().warning(f"parameters changed: {cfg.plugin.type} is no shipped law: no effect")
            return
        cfg.reconfigure(self.controller.law)
        self.get_logger().info("parameters changed: acting from the next step")

    def compute(self, step: Step) -> None:
        odom, ref = step.values.get("odom"), step.values.get("reference")
        if odom is None or ref is None:
            return
        out = self.controller.update(step.stamp_ns, odom, ref)
        if out.tilt_clamped:
            self.tilt_clamps += 1
        if out.mode != self.mode:
            self.mode = out.mode
            self.log_mode(out.mode, step.stamp_ns)
        self.publish("attitude_sp", out.attitude)
        self.publish("thrust_sp", out.thrust)
        self.publish("pos_adapt", out.adaptation)


def main(args: list[str] | None = None) -> int:
    """``ros2 run quad_position_ctrl position_ctrl_node``."""
    return main_for(PositionCtrlNode, args)


if __name__ == "__main__":
    sys.exit(main())
