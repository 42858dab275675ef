"""The values that cross between stages, shaped exactly like the contract's messages.

Every core stage takes and returns these tuples, field for field what its ROS message carries
(all float64, stamps in integer nanoseconds of simulation time). A node only copies fields
between a message and one of these; the direct loop passes them straight on. Because no
conversion happens in one path and not the other, the direct loop and the node graph compute
the same numbers bit for bit.

Frames: positions and linear accelerations of references are world ENU; orientations are unit
quaternions (w, x, y, z) body (``base_link``, FLU) to world; twists of odometry are in
``base_link`` (REP 105). Units are SI (m, m/s, rad, rad/s, N, N m, Pa).
"""

from __future__ import annotations

from typing import NamedTuple

from quad_common.frames import Quat, Vec3

__all__ = [
    "Accel",
    "Adaptation",
    "AttitudeSetpoint",
    "BaroSample",
    "Disturbance",
    "GpsSample",
    "ImuSample",
    "MocapSample",
    "Odom",
    "ReferencePoint",
    "RotorSpeeds",
    "ThrustSetpoint",
    "WrenchCmd",
]


class Accel(NamedTuple):
    """geometry_msgs/AccelStamped, frame ``world``: the plant's kinematic acceleration (what the
    IMU model needs and an Odometry does not carry). ``linear`` is world ENU, m/s^2, gravity not
    included; angular acceleration is not published (zero)."""

    stamp_ns: int
    linear: Vec3


class Odom(NamedTuple):
    """nav_msgs/Odometry: frame ``world``, child ``base_link``, twist in ``base_link``."""

    stamp_ns: int
    position: Vec3
    """m, world."""
    orientation: Quat
    """body to world."""
    linear_velocity: Vec3
    """m/s, base_link."""
    angular_velocity: Vec3
    """rad/s, base_link."""


class RotorSpeeds(NamedTuple):
    """sensor_msgs/JointState ``velocity`` of rotor_1..rotor_4, rad/s (signed, see mixer)."""

    stamp_ns: int
    speeds: tuple[float, float, float, float]


class Disturbance(NamedTuple):
    """geometry_msgs/WrenchStamped: force F_a in world (N), torque F_b in base_link (N m)."""

    stamp_ns: int
    force: Vec3
    torque: Vec3


class ImuSample(NamedTuple):
    """sensor_msgs/Imu, frame ``base_link``: attitude estimate, gyro, accelerometer."""

    stamp_ns: int
    orientation: Quat
    angular_velocity: Vec3
    """rad/s."""
    linear_acceleration: Vec3
    """specific force, m/s^2 (reads +g on z at rest)."""


class BaroSample(NamedTuple):
    """sensor_msgs/FluidPressure, Pa."""

    stamp_ns: int
    pressure: float
    variance: float


class GpsSample(NamedTuple):
    """sensor_msgs/NavSatFix: WGS-84 degrees and metres, diagonal ENU position variance."""

    stamp_ns: int
    latitude: float
    longitude: float
    altitude: float
    variance: Vec3


class MocapSample(NamedTuple):
    """geometry_msgs/PoseStamped, frame ``world``."""

    stamp_ns: int
    position: Vec3
    orientation: Quat


class ReferencePoint(NamedTuple):
    """trajectory_msgs/MultiDOFJointTrajectory with one point, frame ``world``.

    ``orientation`` is the yaw-only quaternion of psi_d; ``yaw_rate``/``yaw_acceleration`` go in
    the angular z of the point's velocity/acceleration twists.
    """

    stamp_ns: int
    position: Vec3
    orientation: Quat
    velocity: Vec3
    acceleration: Vec3
    yaw_rate: float
    yaw_acceleration: float


class AttitudeSetpoint(NamedTuple):
    """geometry_msgs/Vector3Stamped: x = phi_d, y = theta_d, z = psi_d, rad."""

    stamp_ns: int
    angles: Vec3


class ThrustSetpoint(NamedTuple):
    """geometry_msgs/WrenchStamped: force.z = U1, N (body z)."""

    stamp_ns: int
    thrust: float


class WrenchCmd(NamedTuple):
    """geometry_msgs/WrenchStamped, base_link: force.z = U1 (N), torque = U2..U4 (N m)."""

    stamp_ns: int
    thrust: float
    torque: Vec3


class Adaptation(NamedTuple):
    """geometry_msgs/Vector3Stamped: the adaptive bound estimates per axis."""

    stamp_ns: int
    estimate: Vec3
