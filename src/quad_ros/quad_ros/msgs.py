"""The one conversion between :mod:`quad_common.wire` tuples and ROS 2 messages.

This module (and only this one in quad_common) imports message packages; the cores never do.
Every field is copied as a float64, so a value survives the trip message -> wire -> message
unchanged and the node graph computes what the direct loop computes.

``fill_*`` functions write into a message object the caller reuses (no allocation per
message); ``*_from_msg`` build the wire tuple from a received message.
"""

from __future__ import annotations

from builtin_interfaces.msg import Time
from geometry_msgs.msg import AccelStamped, PoseStamped, Transform, Twist, Vector3Stamped, WrenchStamped
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import FluidPressure, Imu, JointState, NavSatFix, NavSatStatus
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from quad_common.topics import by_key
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

ROTOR_NAMES = ["rotor_1", "rotor_2", "rotor_3", "rotor_4"]

_NS = 1_000_000_000


def set_stamp(stamp: Time, ns: int) -> None:
    """builtin_interfaces/Time from integer nanoseconds."""
    stamp.sec, stamp.nanosec = divmod(ns, _NS)


def stamp_ns(stamp: Time) -> int:
    """Integer nanoseconds of a builtin_interfaces/Time."""
    return stamp.sec * _NS + stamp.nanosec


def new_message(key: str):
    """A message object for the contract topic ``key``, with its constant fields set."""
    topic = by_key(key)
    cls = {
        "clock": Clock,
        "gt_odom": Odometry,
        "odom": Odometry,
        "gt_rotors": JointState,
        "motor_cmd": JointState,
        "gt_disturbance": WrenchStamped,
        "gt_accel": AccelStamped,
        "thrust_sp": WrenchStamped,
        "wrench_cmd": WrenchStamped,
        "imu": Imu,
        "baro": FluidPressure,
        "gps": NavSatFix,
        "mocap": PoseStamped,
        "reference": MultiDOFJointTrajectory,
        "attitude_sp": Vector3Stamped,
        "pos_adapt": Vector3Stamped,
        "att_adapt": Vector3Stamped,
    }[key]
    msg = cls()
    if hasattr(msg, "header"):
        msg.header.frame_id = topic.frame_id
    if isinstance(msg, Odometry):
        msg.child_frame_id = "base_link"
    elif isinstance(msg, JointState):
        msg.name = list(ROTOR_NAMES)
    elif isinstance(msg, NavSatFix):
        msg.status.status = NavSatStatus.STATUS_FIX
        msg.status.service = NavSatStatus.SERVICE_GPS
        msg.position_covariance_type = NavSatFix.COVARIANCE_TYPE_DIAGONAL_KNOWN
    elif isinstance(msg, MultiDOFJointTrajectory):
        msg.joint_names = ["base_link"]
        point = MultiDOFJointTrajectoryPoint()
        point.transforms = [Transform()]
        point.velocities = [Twist()]
        point.accelerations = [Twist()]
        msg.points = [point]
    return msg


# --- wire -> message -----------------------------------------------------------------------


def fill_clock(msg: Clock, ns: int) -> Clock:
    set_stamp(msg.clock, ns)
    return msg


def fill_odom(msg: Odometry, w: Odom) -> Odometry:
    set_stamp(msg.header.stamp, w.stamp_ns)
    p = msg.pose.pose.position
    p.x, p.y, p.z = w.position
    o = msg.pose.pose.orientation
    o.w, o.x, o.y, o.z = w.orientation
    t = msg.twist.twist
    t.linear.x, t.linear.y, t.linear.z = w.linear_velocity
    t.angular.x, t.angular.y, t.angular.z = w.angular_velocity
    return msg


def fill_accel(msg: AccelStamped, w: Accel) -> AccelStamped:
    set_stamp(msg.header.stamp, w.stamp_ns)
    a = msg.accel.linear
    a.x, a.y, a.z = w.linear
    return msg


def fill_rotors(msg: JointState, w: RotorSpeeds) -> JointState:
    set_stamp(msg.header.stamp, w.stamp_ns)
    msg.velocity = list(w.speeds)
    return msg


def _fill_wrench(msg: WrenchStamped, ns: int, force: tuple, torque: tuple) -> WrenchStamped:
    set_stamp(msg.header.stamp, ns)
    f, t = msg.wrench.force, msg.wrench.torque
    f.x, f.y, f.z = force
    t.x, t.y, t.z = torque
    return msg


def fill_disturbance(msg: WrenchStamped, w: Disturbance) -> WrenchStamped:
    return _fill_wrench(msg, w.stamp_ns, w.force, w.torque)


def fill_thrust(msg: WrenchStamped, w: ThrustSetpoint) -> WrenchStamped:
    return _fill_wrench(msg, w.stamp_ns, (0.0, 0.0, w.thrust), (0.0, 0.0, 0.0))


def fill_wrench_cmd(msg: WrenchStamped, w: WrenchCmd) -> WrenchStamped:
    return _fill_wrench(msg, w.stamp_ns, (0.0, 0.0, w.thrust), w.torque)


def fill_imu(msg: Imu, w: ImuSample) -> Imu:
    set_stamp(msg.header.stamp, w.stamp_ns)
    o = msg.orientation
    o.w, o.x, o.y, o.z = w.orientation
    a, b = msg.angular_velocity, msg.linear_acceleration
    a.x, a.y, a.z = w.angular_velocity
    b.x, b.y, b.z = w.linear_acceleration
    return msg


def fill_baro(msg: FluidPressure, w: BaroSample) -> FluidPressure:
    set_stamp(msg.header.stamp, w.stamp_ns)
    msg.fluid_pressure = w.pressure
    msg.variance = w.variance
    return msg


def fill_gps(msg: NavSatFix, w: GpsSample) -> NavSatFix:
    set_stamp(msg.header.stamp, w.stamp_ns)
    msg.latitude, msg.longitude, msg.altitude = w.latitude, w.longitude, w.altitude
    vx, vy, vz = w.variance
    msg.position_covariance = [vx, 0.0, 0.0, 0.0, vy, 0.0, 0.0, 0.0, vz]
    return msg


def fill_mocap(msg: PoseStamped, w: MocapSample) -> PoseStamped:
    set_stamp(msg.header.stamp, w.stamp_ns)
    p, o = msg.pose.position, msg.pose.orientation
    p.x, p.y, p.z = w.position
    o.w, o.x, o.y, o.z = w.orientation
    return msg


def fill_reference(msg: MultiDOFJointTrajectory, w: ReferencePoint) -> MultiDOFJointTrajectory:
    set_stamp(msg.header.stamp, w.stamp_ns)
    point = msg.points[0]
    tf, vel, acc = point.transforms[0], point.velocities[0], point.accelerations[0]
    tf.translation.x, tf.translation.y, tf.translation.z = w.position
    tf.rotation.w, tf.rotation.x, tf.rotation.y, tf.rotation.z = w.orientation
    vel.linear.x, vel.linear.y, vel.linear.z = w.velocity
    vel.angular.z = w.yaw_rate
    acc.linear.x, acc.linear.y, acc.linear.z = w.acceleration
    acc.angular.z = w.yaw_acceleration
    return msg


def _fill_v3(msg: Vector3Stamped, ns: int, v: tuple) -> Vector3Stamped:
    set_stamp(msg.header.stamp, ns)
    msg.vector.x, msg.vector.y, msg.vector.z = v
    return msg


def fill_attitude_sp(msg: Vector3Stamped, w: AttitudeSetpoint) -> Vector3Stamped:
    return _fill_v3(msg, w.stamp_ns, w.angles)


def fill_adaptation(msg: Vector3Stamped, w: Adaptation) -> Vector3Stamped:
    return _fill_v3(msg, w.stamp_ns, w.estimate)


FILL = {
    "gt_odom": fill_odom,
    "odom": fill_odom,
    "gt_rotors": fill_rotors,
    "motor_cmd": fill_rotors,
    "gt_disturbance": fill_disturbance,
    "gt_accel": fill_accel,
    "imu": fill_imu,
    "baro": fill_baro,
    "gps": fill_gps,
    "mocap": fill_mocap,
    "reference": fill_reference,
    "attitude_sp": fill_attitude_sp,
    "thrust_sp": fill_thrust,
    "wrench_cmd": fill_wrench_cmd,
    "pos_adapt": fill_adaptation,
    "att_adapt": fill_adaptation,
}
"""Contract key -> filler of that topic's message from its wire tuple."""


# --- message -> wire -----------------------------------------------------------------------


def odom_from_msg(msg: Odometry) -> Odom:
    p, o = msg.pose.pose.position, msg.pose.pose.orientation
    t = msg.twist.twist
    return Odom(
        stamp_ns(msg.header.stamp),
        (p.x, p.y, p.z),
        (o.w, o.x, o.y, o.z),
        (t.linear.x, t.linear.y, t.linear.z),
        (t.angular.x, t.angular.y, t.angular.z),
    )


def rotors_from_msg(msg: JointState) -> RotorSpeeds:
    v = msg.velocity
    return RotorSpeeds(stamp_ns(msg.header.stamp), (v[0], v[1], v[2], v[3]))


def reference_from_msg(msg: MultiDOFJointTrajectory) -> ReferencePoint:
    point = msg.points[0]
    tf, vel, acc = point.transforms[0], point.velocities[0], point.accelerations[0]
    return ReferencePoint(
        stamp_ns(msg.header.stamp),
        (tf.translation.x, tf.translation.y, tf.translation.z),
        (tf.rotation.w, tf.rotation.x, tf.rotation.y, tf.rotation.z),
        (vel.linear.x, vel.linear.y, vel.linear.z),
        (acc.linear.x, acc.linear.y, acc.linear.z),
        vel.angular.z,
        acc.angular.z,
    )


def attitude_sp_from_msg(msg: Vector3Stamped) -> AttitudeSetpoint:
    v = msg.vector
    return AttitudeSetpoint(stamp_ns(msg.header.stamp), (v.x, v.y, v.z))


def thrust_from_msg(msg: WrenchStamped) -> ThrustSetpoint:
    return ThrustSetpoint(stamp_ns(msg.header.stamp), msg.wrench.force.z)


def accel_from_msg(msg: AccelStamped) -> Accel:
    a = msg.accel.linear
    return Accel(stamp_ns(msg.header.stamp), (a.x, a.y, a.z))


def clock_from_msg(msg: Clock) -> int:
    """Simulation time of a /clock message, ns."""
    return stamp_ns(msg.clock)


FROM_MSG = {
    "clock": clock_from_msg,
    "gt_odom": odom_from_msg,
    "odom": odom_from_msg,
    "gt_accel": accel_from_msg,
    "motor_cmd": rotors_from_msg,
    "reference": reference_from_msg,
    "attitude_sp": attitude_sp_from_msg,
    "thrust_sp": thrust_from_msg,
}
"""Contract key -> builder of its wire value from a received message (the topics nodes read)."""


def message_class(key: str) -> type:
    """The rclpy message class of contract topic ``key``."""
    return type(new_message(key))
