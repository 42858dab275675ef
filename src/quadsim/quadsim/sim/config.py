"""A scenario as the configuration of each node of the graph: the one place where scenario keys
become node parameters.

The direct loop (:class:`quadsim.sim.flight.Stages`) builds its five cores from these same objects,
and the launcher writes them as each node's ROS parameters, so the two modes cannot drift apart.
"""

from __future__ import annotations

from typing import NamedTuple

from quad_attitude_ctrl.config import AttitudeCtrlConfig
from quad_common.schedule import decimation
from quad_dynamics.config import DynamicsConfig
from quad_position_ctrl.config import PositionCtrlConfig
from quad_reference.config import ReferenceConfig
from quad_sensors.config import SensorsConfig
from quadsim.sim.scenario import Scenario

__all__ = ["NODE_NAMES", "GraphConfig", "graph_config", "topic_decimations"]

NODE_NAMES = ("dynamics_node", "sensors_node", "reference_node", "position_ctrl_node", "attitude_ctrl_node")
"""The five nodes, in the order of the loop schedule."""


class GraphConfig(NamedTuple):
    """Every node's configuration plus the schedule's common values."""

    dt: float
    """Base step, s."""
    duration: float
    """Run length, s."""
    dynamics: DynamicsConfig
    sensors: SensorsConfig
    reference: ReferenceConfig
    position: PositionCtrlConfig
    attitude: AttitudeCtrlConfig

    def by_node(self) -> dict[str, object]:
        """Node name -> its configuration object."""
        return dict(
            zip(
                NODE_NAMES,
                (self.dynamics, self.sensors, self.reference, self.position, self.attitude),
                strict=True,
            )
        )


def graph_config(scenario: Scenario) -> GraphConfig:
    """The configuration of every node for ``scenario`` (controller type applied: the law and,
    for ``se3``, its gains go to both controller nodes)."""
    sc = scenario
    ctrl = sc.controller.effective()
    rates = sc.rates()
    return GraphConfig(
        dt=sc.dt,
        duration=sc.duration,
        dynamics=DynamicsConfig(
            plant=sc.plant,
            environment=sc.environment,
            envelope=sc.envelope,
            seed=sc.seed,
            motor_cmd_decimation=rates.attitude,
            accel_decimation=rates.imu,
            clock_decimation=rates.position,
            telemetry_decimation=rates.telemetry,
        ),
        sensors=SensorsConfig(
            sensors=sc.sensors, seed=sc.seed, gravity=sc.plant.vehicle.gravity, accel_decimation=rates.imu
        ),
        reference=ReferenceConfig(
            reference=sc.reference, decimation=rates.position, clock_decimation=rates.position
        ),
        position=PositionCtrlConfig(
            controller=ctrl.position,
            law=ctrl.law,
            se3=ctrl.se3.position,
            nominal=ctrl.nominal,
            odom_decimation=max(rates.measured, 1),
        ),
        attitude=AttitudeCtrlConfig(
            controller=ctrl.attitude,
            law=ctrl.law,
            se3=ctrl.se3.attitude,
            nominal=ctrl.nominal,
            odom_decimation=max(rates.measured, 1),
            setpoint_decimation=rates.position,
            telemetry_decimation=rates.telemetry,
        ),
    )


def topic_decimations(scenario: Scenario) -> dict[str, int]:
    """Contract key -> decimation (steps) at which its producer publishes; 0 = never (off)."""
    sc = scenario
    r = sc.rates()
    s = sc.sensors

    def sensor(name: str) -> int:
        p = getattr(s, name)
        return decimation(p.rate_hz, sc.dt, f"sensors.{name}.rate_hz") if p.enabled else 0

    out = {"clock": r.position, "gt_odom": 1, "gt_rotors": r.telemetry, "gt_disturbance": r.telemetry}
    out["gt_accel"] = r.imu
    out.update(imu=r.imu, baro=sensor("baro"), gps=sensor("gps"), mocap=sensor("mocap"), odom=r.measured)
    for key in ("reference", "attitude_sp", "thrust_sp", "pos_adapt"):
        out[key] = r.position
    out["motor_cmd"] = r.attitude
    for key in ("wrench_cmd", "att_adapt"):
        out[key] = max(r.attitude, r.telemetry)
    return out
