"""An outside ROS 2 node that publishes junk on the contract topics: the tests' foreign publisher.

Written as somebody else's program would be (plain rclpy, standard message classes, nothing of
this project's): run as ``python test/outside_publisher.py [--qos contract|default|sensor]
[--rate HZ] [--namespace /quad]`` in the graph's domain. Every tick it publishes, on each of
``odom``, ``imu``, ``reference``, ``attitude_setpoint``, ``thrust_setpoint`` and ``motor_cmd``:

- a message with the default header (stamp 0) whose content is NaN, +inf or -1e12 in turn;
- and, once it has heard ``/clock`` (time t, as late as this process hears it), valid messages
  stamped on the graph's grid: t + 10 s (ahead of every producer, and beyond the free-running
  nodes' ``max_stamp_ahead`` however late this process hears the clock: on a loaded machine it fell
  a second behind), 1e6 s, and from t = 2 s on t - 1 s (behind every producer and behind the
  launcher's recorder, which the plant keeps within 300 ms of itself).

It prints ``ready`` once its publishers exist and, with ``--matched TOPIC=N`` (repeatable), once
the publisher of each TOPIC has matched N subscriptions or ``--match-timeout`` s have passed: a
participant that joins a running graph is discovered up to seconds later (Fast DDS), and a test that
starts it mid-run waits for that instead of guessing a time. On SIGINT or SIGTERM it prints one JSON
line with what it sent per topic and the topics still short of their subscriptions when it said
``ready`` (``{"sent": {topic: n}, "unmatched": [topic, ...]}``), then exits 0.
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
import time

import rclpy
from geometry_msgs.msg import Transform, Twist, Vector3Stamped, WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

QOS = {
    "contract": QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=1000,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    ),
    "default": QoSProfile(depth=10),
    "sensor": qos_profile_sensor_data,
}
BAD = (math.nan, math.inf, -1.0e12)
NS = 1_000_000_000
GRID = 10_000_000
"""The position loop's period (the coarsest grid the junk's valid stamps sit on), ns."""


def _stamp(header, ns: int) -> None:
    header.stamp.sec, header.stamp.nanosec = divmod(ns, NS)


def odom(ns: int, x: float) -> Odometry:
    m = Odometry()
    _stamp(m.header, ns)
    m.header.frame_id, m.child_frame_id = "world", "base_link"
    m.pose.pose.position.x, m.pose.pose.position.z = x, 1.0
    m.pose.pose.orientation.w = 1.0
    return m


def imu(ns: int, x: float) -> Imu:
    m = Imu()
    _stamp(m.header, ns)
    m.header.frame_id = "base_link"
    m.orientation.w = 1.0
    m.angular_velocity.x = x
    m.linear_acceleration.z = 9.81
    return m


def reference(ns: int, z: float) -> MultiDOFJointTrajectory:
    m = MultiDOFJointTrajectory()
    _stamp(m.header, ns)
    m.header.frame_id = "world"
    t = Transform()
    t.translation.z = z
    t.rotation.w = 1.0
    m.points = [MultiDOFJointTrajectoryPoint(transforms=[t], velocities=[Twist()], accelerations=[Twist()])]
    return m


def attitude(ns: int, phi: float) -> Vector3Stamped:
    m = Vector3Stamped()
    _stamp(m.header, ns)
    m.header.frame_id = "world"
    m.vector.x = phi
    return m


def thrust(ns: int, u1: float) -> WrenchStamped:
    m = WrenchStamped()
    _stamp(m.header, ns)
    m.header.frame_id = "base_link"
    m.wrench.force.z = u1
    return m


def motors(ns: int, w: float) -> JointState:
    m = JointState()
    _stamp(m.header, ns)
    m.header.frame_id = "base_link"
    m.name = ["rotor_1", "rotor_2", "rotor_3", "rotor_4"]
    m.velocity = [w, 500.0, 500.0, 500.0]
    return m


# topic -> (message class, maker, a valid value of the varied field)
TOPICS = {
    "odom": (Odometry, odom, 0.0),
    "imu": (Imu, imu, 0.0),
    "reference": (MultiDOFJointTrajectory, reference, 1.0),
    "attitude_setpoint": (Vector3Stamped, attitude, 0.01),
    "thrust_setpoint": (WrenchStamped, thrust, 10.0),
    "motor_cmd": (JointState, motors, 500.0),
}


class Outside(Node):
    def __init__(self, namespace: str, qos: QoSProfile, rate: float) -> None:
        super().__init__("outside_publisher", namespace=namespace)
        self.pubs = {t: self.create_publisher(cls, t, qos) for t, (cls, _m, _v) in TOPICS.items()}
        self.sent = dict.fromkeys(TOPICS, 0)
        self.now_ns: int | None = None
        self.i = 0
        self.create_subscription(Clock, "/clock", self.on_clock, qos_profile_sensor_data)
        self.create_timer(1.0 / rate, self.tick)

    def on_clock(self, msg: Clock) -> None:
        self.now_ns = msg.clock.sec * NS + msg.clock.nanosec

    def tick(self) -> None:
        bad = BAD[self.i % len(BAD)]
        self.i += 1
        stamps = []
        if self.now_ns is not None:
            t = self.now_ns - self.now_ns % GRID
            stamps = [t + 10 * NS, 1_000_000 * NS]
            if t >= 2 * NS:
                stamps.append(t - NS)
        for topic, (_cls, make, good) in TOPICS.items():
            pub = self.pubs[topic]
            pub.publish(make(0, bad))
            for ns in stamps:
                pub.publish(make(ns, good))
            self.sent[topic] += 1 + len(stamps)


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--qos", choices=sorted(QOS), default="contract")
    p.add_argument("--rate", type=float, default=50.0)
    p.add_argument("--namespace", default="/quad")
    p.add_argument("--matched", action="append", default=[], metavar="TOPIC=N")
    p.add_argument("--match-timeout", type=float, default=5.0)
    args = p.parse_args()
    wanted = {t: int(n) for t, _, n in (m.partition("=") for m in args.matched)}
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)

    def stop(signum: int, frame: object) -> None:
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, stop)
    node = Outside(args.namespace.strip("/"), QOS[args.qos], args.rate)
    deadline = time.monotonic() + args.match_timeout
    while (short := [t for t, n in wanted.items() if node.pubs[t].get_subscription_count() < n]) and (
        time.monotonic() < deadline
    ):
        rclpy.spin_once(node, timeout_sec=0.05)  # the junk goes out meanwhile (it is counted)
    print("ready", flush=True)
    try:
        rclpy.spin(node)
    except KeyboardInterrupt:
        pass
    finally:
        sent = {f"{args.namespace.rstrip('/')}/{t}": n for t, n in node.sent.items()}
        node.destroy_node()
        rclpy.try_shutdown()
    print(json.dumps({"sent": sent, "unmatched": short}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
