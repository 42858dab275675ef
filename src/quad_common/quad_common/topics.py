"""The topic contract: one table that the recorder, the launcher, the nodes and the docs read.

Names are relative to the vehicle namespace (``/quad`` by default) except ``/clock``.
``docs/topics.md`` is this table in prose; ``test_topics`` keeps the two in step.
"""

from __future__ import annotations

from typing import NamedTuple

__all__ = [
    "CONTRACT",
    "LOCKSTEP_READERS",
    "QOS_DEPTH",
    "Topic",
    "by_key",
    "lockstep_readers",
    "node_topics",
    "resolve",
    "start_topics",
]

QOS_DEPTH = 1000
"""History depth of every contract topic, offered and requested (keep last): one second of the
fastest topic buffered for a slow reader. rclpy's profiles (quad_ros.rosnode.CONTRACT_QOS,
SUBSCRIPTION_QOS) and the one bags record (quadsim.sim.record.CONTRACT_QOS_PROFILE) take it from here."""


class Topic(NamedTuple):
    """One topic of the contract."""

    key: str
    """Short identifier used in code (``"gt_odom"``)."""
    name: str
    """Name relative to the namespace (``"ground_truth/odom"``); absolute when it starts with /."""
    type_name: str
    """ROS 2 type, ``pkg/msg/Type``."""
    frame_id: str
    """header.frame_id (empty for types without a header)."""
    publisher: str
    """Node that publishes it."""
    rate: str
    """Which rate of the schedule it follows (``"step"`` = every simulation step)."""


CONTRACT: tuple[Topic, ...] = (
    Topic("clock", "/clock", "rosgraph_msgs/msg/Clock", "", "dynamics_node", "step"),
    Topic("gt_odom", "ground_truth/odom", "nav_msgs/msg/Odometry", "world", "dynamics_node", "step"),
    Topic(
        "gt_rotors",
        "ground_truth/rotor_speeds",
        "sensor_msgs/msg/JointState",
        "base_link",
        "dynamics_node",
        "step",
    ),
    Topic(
        "gt_disturbance",
        "ground_truth/disturbance",
        "geometry_msgs/msg/WrenchStamped",
        "world",
        "dynamics_node",
        "step",
    ),
    Topic(
        "gt_accel",
        "ground_truth/accel",
        "geometry_msgs/msg/AccelStamped",
        "world",
        "dynamics_node",
        "imu",
    ),
    Topic("imu", "imu", "sensor_msgs/msg/Imu", "base_link", "sensors_node", "imu"),
    Topic("baro", "baro", "sensor_msgs/msg/FluidPressure", "base_link", "sensors_node", "baro"),
    Topic("gps", "gps", "sensor_msgs/msg/NavSatFix", "base_link", "sensors_node", "gps"),
    Topic("mocap", "mocap/pose", "geometry_msgs/msg/PoseStamped", "world", "sensors_node", "mocap"),
    Topic("odom", "odom", "nav_msgs/msg/Odometry", "world", "sensors_node", "measured"),
    Topic(
        "reference",
        "reference",
        "trajectory_msgs/msg/MultiDOFJointTrajectory",
        "world",
        "reference_node",
        "position",
    ),
    Topic(
        "attitude_sp",
        "attitude_setpoint",
        "geometry_msgs/msg/Vector3Stamped",
        "world",
        "position_ctrl_node",
        "position",
    ),
    Topic(
        "thrust_sp",
        "thrust_setpoint",
        "geometry_msgs/msg/WrenchStamped",
        "base_link",
        "position_ctrl_node",
        "position",
    ),
    Topic(
        "pos_adapt",
        "position_ctrl/adaptation",
        "geometry_msgs/msg/Vector3Stamped",
        "world",
        "position_ctrl_node",
        "position",
    ),
    Topic(
        "motor_cmd", "motor_cmd", "sensor_msgs/msg/JointState", "base_link", "attitude_ctrl_node", "attitude"
    ),
    Topic(
        "wrench_cmd",
        "wrench_cmd",
        "geometry_msgs/msg/WrenchStamped",
        "base_link",
        "attitude_ctrl_node",
        "attitude",
    ),
    Topic(
        "att_adapt",
        "attitude_ctrl/adaptation",
        "geometry_msgs/msg/Vector3Stamped",
        "base_link",
        "attitude_ctrl_node",
        "attitude",
    ),
)

_BY_KEY = {t.key: t for t in CONTRACT}

LOCKSTEP_READERS: dict[str, tuple[str, ...]] = {
    "clock": ("reference_node",),
    "gt_odom": ("sensors_node",),
    "gt_accel": ("sensors_node",),
    "odom": ("position_ctrl_node", "attitude_ctrl_node"),
    "reference": ("position_ctrl_node",),
    "attitude_sp": ("attitude_ctrl_node",),
    "thrust_sp": ("attitude_ctrl_node",),
    "motor_cmd": ("dynamics_node",),
}
"""Contract key -> the nodes of the graph that read it in lockstep (the plant reads ``motor_cmd``,
whichever node it is). The recorder reads every topic besides. Before its first lockstep step a
node waits until each of its publishers has matched that many subscriptions (plus the recorder's),
so that no first message is published before its reader is there to take it
(quad_ros.rosnode, ``wait_for_readers``)."""


def lockstep_readers(position_loop: bool = True) -> dict[str, tuple[str, ...]]:
    """:data:`LOCKSTEP_READERS` of a graph with its position loop, or of one without it, where a
    full-level controller in ``attitude_ctrl_node`` reads ``odom`` and ``reference``
    (quad_common.controllers)."""
    if position_loop:
        return LOCKSTEP_READERS
    out = {k: v for k, v in LOCKSTEP_READERS.items() if k not in ("attitude_sp", "thrust_sp")}
    out["odom"] = ("attitude_ctrl_node",)
    out["reference"] = ("attitude_ctrl_node",)
    return out


def by_key(key: str) -> Topic:
    """The contract entry with this key."""
    return _BY_KEY[key]


_START_KEYS = ("gt_odom", "odom", "reference", "attitude_sp", "thrust_sp", "motor_cmd")
"""The loop's topics a plant sees both ends of before it starts time (not /clock, which the plant
publishes itself, nor the accel, which an IMU-less scenario does not have)."""


def start_topics(position_loop: bool = True) -> tuple[str, ...]:
    """Names (relative) of the topics that need a publisher and a subscriber before a plant
    starts time: the loop's, less those a graph without its position loop has no reader of."""
    readers = lockstep_readers(position_loop)
    return tuple(by_key(k).name for k in _START_KEYS if k in readers)


def node_topics(node: str, position_loop: bool = True) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(inputs, outputs) of ``node`` in the lockstep loop, contract keys in contract order: what a
    node of one's own in its place must read and publish (``--external``, replay-check)."""
    inputs = tuple(k for k, readers in lockstep_readers(position_loop).items() if node in readers)
    return inputs, tuple(t.key for t in CONTRACT if t.publisher == node)


def resolve(name: str, namespace: str = "/quad") -> str:
    """Absolute topic name of a contract name under ``namespace``."""
    if name.startswith("/"):
        return name
    ns = namespace.rstrip("/")
    return f"{ns}/{name}" if ns else f"/{name}"
