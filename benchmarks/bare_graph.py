"""The bare rclpy ceiling: a lockstep graph of the same shape as ours whose callbacks do no work.

Same five nodes, topics, types, decimations, QoS, gate and recorder as the real graph; each node
publishes constant wire values (freshly stamped) instead of calling its core. What the real graph
loses against this is the cost of the physics, sensors and control; what this loses against the
step rate of the direct loop is the cost of rclpy and DDS.

    python -m benchmarks.bare_graph --role dynamics_node --ros-args --params-file P   (one node)

Used by benchmarks/run_graph.py through quadsim.graph.launch.run_graph(..., modules=BARE_MODULES).
"""

from __future__ import annotations

import sys
from typing import Any

from quad_common.lockstep import InputSpec, Step
from quad_common.wire import (
    Accel,
    Adaptation,
    AttitudeSetpoint,
    BaroSample,
    Disturbance,
    GpsSample,
    ImuSample,
    MocapSample,
    Odom,
    ReferencePoint,
    RotorSpeeds,
    ThrustSetpoint,
    WrenchCmd,
)
from quad_ros.rosnode import GraphNode, main_for

Z3 = (0.0, 0.0, 0.0)
Q = (1.0, 0.0, 0.0, 0.0)


def _p(node: GraphNode, name: str, default: Any) -> Any:
    """A value from the params file (the bare nodes declare only the common parameters)."""
    if node.has_parameter(name):
        return node.get_parameter(name).value
    over = node._parameter_overrides.get(name)
    return over.value if over is not None else default


class _Bare(GraphNode):
    def reject_unknown_parameters(self) -> None:  # reads what it needs from the file, ignores the rest
        return


class BareDynamics(_Bare):
    def __init__(self, **kw: Any) -> None:
        super().__init__("dynamics_node", **kw)
        self.accel_n = _p(self, "accel_decimation", 3)
        self.clock_n = _p(self, "clock_decimation", 1)
        for key in ("clock", "gt_odom", "gt_rotors", "gt_disturbance", "gt_accel"):
            self.publisher(key)
        self.k = 0
        self.exit_code = 0
        self.last_published_ns = -1
        # The same flow control as the real plant: at most recorder_window steps ahead of the
        # recorder's acknowledgement (else the recorder, not in the loop, falls behind and loses).
        self.window = _p(self, "recorder_window", 0)
        self.acked = -1
        if self.window:
            from rosgraph_msgs.msg import Clock

            from quad_ros.rosnode import CONTRACT_QOS

            self.create_subscription(Clock, "recorder/progress", self._on_progress, CONTRACT_QOS)
        self.setup_inputs(1, [InputSpec("motor_cmd", _p(self, "motor_cmd_decimation", 1))])
        self._timer0 = self.create_timer(0.02, self._begin, clock=self._steady)
        self._running = False

    def _begin(self) -> None:
        names = {n for n, _ in self.get_node_names_and_namespaces()}
        wanted = {"sensors_node", "reference_node", "position_ctrl_node", "attitude_ctrl_node", "recorder"}
        if not wanted <= names or self.count_subscribers(f"{self.get_namespace()}/motor_cmd") < 1:
            return
        if self.count_publishers(f"{self.get_namespace()}/motor_cmd") < 1:
            return
        if not self.endpoints_matched():  # the start handshake of the real plant (issue 13): step 0
            return  # published before its readers matched is lost (their inputs are volatile)
        self._timer0.cancel()
        self._running = True
        self._publish_state()
        self.pump()

    def _on_progress(self, msg: Any) -> None:
        self.acked = (msg.clock.sec * 1_000_000_000 + msg.clock.nanosec) // self.step_ns
        self.pump()

    def may_step(self) -> bool:
        return self._running and (not self.window or self.k - self.acked <= self.window)

    def _publish_state(self) -> None:
        k, s = self.k, self.k * self.step_ns
        if k % self.clock_n == 0:
            self.publish("clock", s)
        self.publish("gt_odom", Odom(s, Z3, Q, Z3, Z3))
        if self.accel_n and k % self.accel_n == 0:
            self.publish("gt_accel", Accel(s, Z3))
        self.publish("gt_rotors", RotorSpeeds(s, (0.0, 0.0, 0.0, 0.0)))
        self.publish("gt_disturbance", Disturbance(s, Z3, Z3))
        self.last_published_ns = s

    def compute(self, step: Step) -> None:
        self.k += 1
        if self.end_k is not None and step.k >= self.end_k:
            self.done = True
            return
        self._publish_state()


class BareSensors(_Bare):
    def __init__(self, **kw: Any) -> None:
        super().__init__("sensors_node", **kw)
        self.accel_n = _p(self, "accel_decimation", 3)
        self.n = {
            "imu": self.accel_n,
            "baro": self._dec("baro", 50.0),
            "gps": self._dec("gps", 10.0),
            "mocap": self._dec("mocap", 100.0),
            "odom": self._dec("measured", None),
        }
        for key in self.n:
            self.publisher(key)
        inputs = [InputSpec("gt_odom", 1)] + ([InputSpec("gt_accel", self.accel_n)] if self.accel_n else [])
        self.setup_inputs(1, inputs, always_lockstep=True)

    def _dec(self, sensor: str, default: float | None) -> int:
        """The real sensor's decimation from the params file (0 when it is disabled)."""
        import yaml

        if not _p(self, f"sensors.{sensor}.enabled", True):
            return 0
        rate = _p(self, f"sensors.{sensor}.rate_hz", default)
        if isinstance(rate, str):
            rate = yaml.safe_load(rate)
        if rate is None:  # the measured state at the IMU rate
            return self.accel_n or 1
        return round(1.0 / (float(rate) * self.dt))

    def compute(self, step: Step) -> None:
        k, s = step.k, step.stamp_ns
        n = self.n
        if n["imu"] and k % n["imu"] == 0:
            self.publish("imu", ImuSample(s, Q, Z3, Z3))
        if n["baro"] and k % n["baro"] == 0:
            self.publish("baro", BaroSample(s, 101325.0, 1.0))
        if n["gps"] and k % n["gps"] == 0:
            self.publish("gps", GpsSample(s, 0.0, 0.0, 0.0, (1.0, 1.0, 1.0)))
        if n["mocap"] and k % n["mocap"] == 0:
            self.publish("mocap", MocapSample(s, Z3, Q))
        if n["odom"] and k % n["odom"] == 0:
            self.publish("odom", Odom(s, Z3, Q, Z3, Z3))


class BareReference(_Bare):
    def __init__(self, **kw: Any) -> None:
        super().__init__("reference_node", **kw)
        self.publisher("reference")
        self.setup_inputs(
            _p(self, "decimation", 10),
            [InputSpec("clock", _p(self, "clock_decimation", 1))],
            always_lockstep=True,
        )

    def compute(self, step: Step) -> None:
        self.publish("reference", ReferencePoint(step.stamp_ns, Z3, Q, Z3, Z3, 0.0, 0.0))


class BarePosition(_Bare):
    def __init__(self, **kw: Any) -> None:
        super().__init__("position_ctrl_node", **kw)
        for key in ("attitude_sp", "thrust_sp", "pos_adapt"):
            self.publisher(key)
        n = round(1.0 / (_p(self, "controller.rate", 100.0) * self.dt))
        self.setup_inputs(n, [InputSpec("odom", _p(self, "odom_decimation", 1)), InputSpec("reference", n)])

    def compute(self, step: Step) -> None:
        s = step.stamp_ns
        self.publish("attitude_sp", AttitudeSetpoint(s, Z3))
        self.publish("thrust_sp", ThrustSetpoint(s, 0.0))
        self.publish("pos_adapt", Adaptation(s, Z3))


class BareAttitude(_Bare):
    def __init__(self, **kw: Any) -> None:
        super().__init__("attitude_ctrl_node", **kw)
        for key in ("motor_cmd", "wrench_cmd", "att_adapt"):
            self.publisher(key)
        n = round(1.0 / (_p(self, "controller.rate", 1000.0) * self.dt))
        sp = _p(self, "setpoint_decimation", 10)
        self.setup_inputs(
            n,
            [
                InputSpec("odom", _p(self, "odom_decimation", 1)),
                InputSpec("attitude_sp", sp),
                InputSpec("thrust_sp", sp),
            ],
        )

    def compute(self, step: Step) -> None:
        s = step.stamp_ns
        self.publish("motor_cmd", RotorSpeeds(s, (0.0, 0.0, 0.0, 0.0)))
        self.publish("wrench_cmd", WrenchCmd(s, 0.0, Z3))
        self.publish("att_adapt", Adaptation(s, Z3))


CLASSES = {
    "dynamics_node": BareDynamics,
    "sensors_node": BareSensors,
    "reference_node": BareReference,
    "position_ctrl_node": BarePosition,
    "attitude_ctrl_node": BareAttitude,
}
BARE_MODULES = {name: ["benchmarks.bare_graph", "--role", name] for name in CLASSES}
"""Node name -> ``python -m`` arguments that run its bare twin."""


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    role = argv[argv.index("--role") + 1]
    ros_args = argv[argv.index("--ros-args") :] if "--ros-args" in argv else []
    return main_for(CLASSES[role], [sys.argv[0], *ros_args])


if __name__ == "__main__":
    sys.exit(main())
