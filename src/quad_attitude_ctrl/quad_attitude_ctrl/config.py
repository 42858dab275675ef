"""Everything the attitude controller node is configured with (its ROS parameters)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from quad_attitude_ctrl.controller import AttitudeController, AttitudeCtrlParams
from quad_attitude_ctrl.failsafe import AttitudeFailsafe
from quad_attitude_ctrl.plugin import AttitudeHarness
from quad_attitude_ctrl.se3 import Se3AttitudeController, Se3AttitudeParams
from quad_common import controllers
from quad_common.params import ParameterError, Params, check_range
from quad_common.vehicle import VehicleParams

__all__ = ["AttitudeCtrlConfig"]


@dataclass(frozen=True)
class AttitudeCtrlConfig(Params):
    """The inner loop's law and gains, its nominal model and the decimations of its inputs."""

    controller: AttitudeCtrlParams = field(default_factory=AttitudeCtrlParams)
    """Law (14): gains, adaptation, command filter, mixer limits (rate, filter, limits also for ``se3``)."""
    law: Literal["paper", "se3"] = "paper"
    """``paper``: law (14); ``se3``: Lee's geometric law on SO(3) (gains in ``se3``)."""
    se3: Se3AttitudeParams = field(default_factory=Se3AttitudeParams)
    """Gains of the SE(3) law (used when ``law`` is ``se3``)."""
    nominal: VehicleParams = field(default_factory=VehicleParams)
    """The controller's model of the vehicle (inertia, arm, rotor coefficients)."""
    odom_decimation: int = 3
    """Decimation of the measured state's producer, steps."""
    setpoint_decimation: int = 10
    """Decimation of the setpoints' producer (the position loop), steps."""
    telemetry_decimation: int = 1
    """Steps between ``wrench_cmd`` and ``attitude_ctrl/adaptation`` messages (a multiple of the
    loop's own decimation; 1: at every step of the loop)."""

    plugin: controllers.PluginParams = field(default_factory=controllers.PluginParams)
    """An attitude- or full-level controller of one's own flying in place of the shipped law
    (quad_common.controllers; ``plugin.type`` empty: the shipped law of ``law``)."""
    full: bool = False
    """The plugin is a full-level controller: it takes ``odom`` and ``reference`` (at
    ``setpoint_decimation``) instead of the setpoints, and no position loop flies."""

    def validate(self) -> None:
        check_range(self, "odom_decimation", 1, 1_000_000)
        check_range(self, "setpoint_decimation", 1, 1_000_000)
        check_range(self, "telemetry_decimation", 1, 1_000_000)
        if self.full and not self.plugin.type:
            raise ParameterError("full", "needs a plugin (a full-level controller)")

    @property
    def label(self) -> str:
        """The controller string that flies this loop (the shipped law's name when no plugin)."""
        return self.plugin.type or ("se3" if self.law == "se3" else "paper law (14)")

    def make_harness(self, step_ns: int) -> AttitudeHarness:
        """The loop as the node and the direct loop call it: the shipped law or the plugin behind
        :class:`~quad_attitude_ctrl.plugin.AttitudeHarness`. ``step_ns``: the simulation step, ns.
        ControllerError when the plugin cannot be loaded or built."""
        mix = self.controller.mixer_limits, self.controller.mixer_priority
        if not self.plugin.type:
            return AttitudeHarness(self.make_controller(), self.label, step_ns, self.nominal, *mix)
        level = controllers.Level.FULL if self.full else controllers.Level.ATTITUDE
        law = self.plugin.build(self.nominal, level)
        return AttitudeHarness(law, self.plugin.type, step_ns, self.nominal, *mix)

    def make_controller(self) -> AttitudeController | Se3AttitudeController | AttitudeFailsafe:
        """The core of the configured law (what the node and the direct loop run), wrapped in
        its failsafe when ``controller.failsafe.enabled``."""
        law: AttitudeController | Se3AttitudeController
        if self.law == "se3":
            law = Se3AttitudeController(self.se3, self.controller, self.nominal)
        else:
            law = AttitudeController(self.controller, self.nominal)
        if self.controller.failsafe.enabled:
            return AttitudeFailsafe(law, self.controller.failsafe)
        return law

    def reconfigure(self, core: AttitudeController | Se3AttitudeController | AttitudeFailsafe) -> None:
        """Hand this configuration to a running ``core`` of the same law (see its ``reconfigure``)."""
        if isinstance(core, AttitudeFailsafe):
            core.set_params(self.controller.failsafe)
            core = core.law
        if isinstance(core, Se3AttitudeController):
            core.reconfigure(self.se3, self.controller, self.nominal)
        else:
            core.reconfigure(self.controller, self.nominal)
