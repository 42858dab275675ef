"""sensors_node: the vehicle's sensors and its measured state, from the plant's ground truth.

Subscribes ``ground_truth/odom`` (every step) and ``ground_truth/accel`` (at the IMU decimation);
publishes ``imu``, ``baro``, ``gps``, ``mocap/pose`` and ``odom`` (the measured state), each at
its own decimation, through :class:`quad_sensors.sensors.SensorSuite`. It always follows the
lockstep rule, also when the graph is free-running: it is the simulator's sensor model, it must
see every step of the plant (the motion-capture delay line), and both its inputs come from the
dynamics node in the same step.
"""

from __future__ import annotations

import sys

from quad_common.lockstep import InputSpec, Step
from quad_common.seeds import STREAM_SENSORS, stream
from quad_ros.rosnode import GraphNode, all_fields, main_for
from quad_ros.rosparams import ParamBinding
from quad_sensors.config import SensorsConfig
from quad_sensors.sensors import SensorSuite

__all__ = ["SensorsNode", "main"]

_ZERO3 = (0.0, 0.0, 0.0)
_OUTPUTS = ("imu", "baro", "gps", "mocap", "odom")


class SensorsNode(GraphNode):
    """The sensor suite of one vehicle as a node (see the module docstring)."""

    def __init__(self, **kwargs: object) -> None:
        super().__init__("sensors_node", **kwargs)
        self.binding = ParamBinding(self, SensorsConfig(), read_only=all_fields(SensorsConfig))
        cfg = self.binding.value
        self.suite = SensorSuite(cfg.sensors, stream(cfg.seed, STREAM_SENSORS), self.dt, g=cfg.gravity)
        self.accel_n = cfg.accel_decimation
        for key in _OUTPUTS:
            self.publisher(key)
        inputs = [InputSpec("gt_odom", 1)]
        if self.accel_n:
            inputs.append(InputSpec("gt_accel", self.accel_n))
        self.setup_inputs(1, inputs, always_lockstep=True)

    def compute(self, step: Step) -> None:
        truth = step.values["gt_odom"]
        if truth is None:
            return
        k = step.k
        acc = _ZERO3
        if self.accel_n and k % self.accel_n == 0:
            a = step.values["gt_accel"]
            acc = a.linear if a is not None else _ZERO3
        out = self.suite.step(k, truth, acc)
        publish = self.publish
        for key, value in zip(_OUTPUTS, out[1:], strict=True):
            if value is not None:
                publish(key, value)


def main(args: list[str] | None = None) -> int:
    """``ros2 run quad_sensors sensors_node``."""
    return main_for(SensorsNode, args)


if __name__ == "__main__":
    sys.exit(main())
