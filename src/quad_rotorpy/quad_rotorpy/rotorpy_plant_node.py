"""rotorpy_plant_node: RotorPy 3.0.0 as the plant of the graph, written as an outside simulator.

It speaks the topic contract (docs/topics.md) with standard messages built from rclpy's message
classes: it publishes ``/clock`` (every ``clock_decimation`` steps in lockstep, every step when
free-running), ``ground_truth/odom`` (nav_msgs/Odometry, twist in base_link),
``ground_truth/rotor_speeds`` (sensor_msgs/JointState), ``ground_truth/disturbance``
(geometry_msgs/WrenchStamped: zero, RotorPy applies no external wrench) and
``ground_truth/accel`` (geometry_msgs/AccelStamped, every ``accel_decimation`` steps) for every
step k, then integrates k -> k+1 (:class:`quad_rotorpy.plant.RotorPyPlant`) with the motor
command due at k (``motor_cmd``, sensor_msgs/JointState velocities, rad/s; zero-order hold).

Lockstep (default): step k is integrated only once the ``motor_cmd`` stamped at the latest
attitude step <= k is held (the graph's rule, docs/graph.md). The rule is applied by
``quad_common.lockstep.Gate``, the pure statement of that rule which any plant joining this
graph in lockstep has to implement; the node uses nothing else of the project's node layer (no
GraphNode base, no hand-made CDR codec, no wire tuples), which an outside simulator would not
have. After ``lockstep_timeout`` s of wall time without the command (30 s before the first
step) it goes on with the last one and logs a warning. Free-running (``lockstep: false``): a
wall-clock timer steps at ``realtime_factor`` times real time with the latest command.

Time starts as in dynamics_node (:mod:`quad_rotorpy.start`); with ``recorder_window`` > 0 the
plant stays within that many steps of the recorder's acknowledgement on ``recorder/progress``.
A ``motor_cmd`` that is not four finite speeds within 20 x ``rotor_speed_max`` in frame
``base_link``, or whose stamp goes back or is more than 1 s ahead of the next step, is dropped,
counted by reason and logged once per reason (lockstep: an invalid message with a sound stamp
still tells the gate its producer reached that step; the previous command is held).

Exit code: 0 when the run completed, 3 when the plant left its envelope, 2 for bad parameters.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from collections.abc import Sequence
from typing import Any

import rclpy
from geometry_msgs.msg import AccelStamped, WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from quad_common.lockstep import Gate, InputSpec
from quad_common.topics import start_topics
from quad_ros.joinbarrier import wait_for_release
from quad_ros.rosnode import QOS_OVERRIDES, check_overrides, init, make_executor, own_profile, spin_nodes
from quad_ros.rosparams import ParamBinding
from quad_rotorpy.config import RotorPyPlantConfig
from quad_rotorpy.plant import ROTORPY_VERSION, RotorPyPlant, Status
from quad_rotorpy.start import StartHandshake

__all__ = ["RotorPyPlantNode", "main"]

QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
"""What the contract's publishers offer (docs/topics.md): reliable, keep last 1000, transient local."""
SUB_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
"""What its subscriptions request: reliable, keep last 1000, volatile (any reliable publisher)."""
READERS = {"clock": 1, "odom": 1, "accel": 1, "rotors": 0, "disturbance": 0}
"""Lockstep readers of each publisher in the graph (quad_common.topics.LOCKSTEP_READERS: the
reference node reads /clock, the sensors node ground_truth/odom and ground_truth/accel)."""
ROTOR_NAMES = ["rotor_1", "rotor_2", "rotor_3", "rotor_4"]
STARTUP_TIMEOUT = 30.0
"""Wall time to wait for the first motor command before going on without it, s."""
MAX_AHEAD_NS = 1_000_000_000
ROTOR_MARGIN = 20.0
_NS = 1_000_000_000
_DEFAULT_WAIT = ["sensors_node", "reference_node", "position_ctrl_node", "attitude_ctrl_node"]


def _stamp(ns: int, stamp: Any) -> None:
    stamp.sec, stamp.nanosec = divmod(ns, _NS)


class RotorPyPlantNode(Node):
    """RotorPy behind the topic contract (see the module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        kwargs.setdefault("namespace", "quad")
        kwargs.setdefault("automatically_declare_parameters_from_overrides", False)
        super().__init__("rotorpy_plant_node", **kwargs)
        self._steady = RosClock(clock_type=ClockType.STEADY_TIME)
        self.dt: float = self._ro("dt", 0.001, "Simulation step, s")
        self.duration: float = self._ro("duration", 0.0, "Run length, s (> 0)")
        self.lockstep: bool = self._ro("lockstep", True, "Deterministic lockstep (true) or free-running")
        self.lockstep_timeout: float = self._ro("lockstep_timeout", 10.0, "Wait for a missing command, s")
        self.exit_when_done: bool = self._ro("exit_when_done", True, "Exit after the last step")
        self.realtime_factor: float = self._ro("realtime_factor", 1.0, "Free-running pace, sim s per wall s")
        self.recorder_window: int = self._ro(
            "recorder_window", 0, "Steps the plant may run ahead of recorder/progress (0: none)"
        )
        self.wait_for_readers: bool = self._ro(
            "wait_for_readers", True, "Lockstep: start time only once every endpoint has matched its peers"
        )
        self.wait_for_recorder: bool = self._ro(
            "wait_for_recorder", False, "Count one more reader (the recorder) on every publisher"
        )
        self.position_loop: bool = self._ro(
            "position_loop", True, "The graph has its position loop (false: no setpoint topics to wait for)"
        )
        start = self._ro("start", "graph", "When time starts: graph | service | now")
        wait_for = self._ro("wait_for_nodes", _DEFAULT_WAIT, "Nodes that must be up before time starts")
        self.step_ns = round(self.dt * 1e9)
        if self.step_ns <= 0 or abs(self.step_ns - self.dt * 1e9) > 1e-6:
            raise ValueError(f"dt: must be a positive whole number of nanoseconds, got {self.dt!r}")
        if not self.duration > 0.0:
            raise ValueError("duration: the plant needs a run length > 0 s")
        if not self.realtime_factor > 0.0:
            raise ValueError(f"realtime_factor: must be > 0, got {self.realtime_factor}")
        self.end_k = round(self.duration / self.dt) - 1
        fields = tuple(f.name for f in dataclasses.fields(RotorPyPlantConfig))
        self.binding = ParamBinding(self, RotorPyPlantConfig(), read_only=fields)
        cfg: RotorPyPlantConfig = self.binding.value
        self.plant = RotorPyPlant(cfg, self.dt)
        self.accel_n = cfg.accel_decimation
        self.clock_n = cfg.clock_decimation if self.lockstep else 1
        self.telemetry_n = cfg.telemetry_decimation
        self.max_speed = ROTOR_MARGIN * cfg.vehicle.rotor_speed_max
        self.status = Status.RUNNING
        self.exit_code = 0
        self.done = False
        self.steps = 0
        self.timeouts = 0
        self.window_waits = 0
        self.rejected: dict[str, int] = {}
        self.last_published_ns = -1
        self._held = (0.0, 0.0, 0.0, 0.0)
        self._newest_cmd_ns = -1
        self._acked_k = -1
        self._blocked_since: float | None = None
        self._last_progress = time.monotonic()
        self._cpu0 = 0.0
        self._wall0 = 0.0
        self._running = False
        self._pubs = {
            "clock": self._publisher(Clock, "/clock"),
            "odom": self._publisher(Odometry, "ground_truth/odom"),
            "rotors": self._publisher(JointState, "ground_truth/rotor_speeds"),
            "disturbance": self._publisher(WrenchStamped, "ground_truth/disturbance"),
        }
        if self.accel_n:
            self._pubs["accel"] = self._publisher(AccelStamped, "ground_truth/accel")
        self._msg_clock = Clock()
        self._msg_odom = Odometry()
        self._msg_odom.header.frame_id = "world"
        self._msg_odom.child_frame_id = "base_link"
        self._msg_rotors = JointState()
        self._msg_rotors.header.frame_id = "base_link"
        self._msg_rotors.name = list(ROTOR_NAMES)
        self._msg_dist = WrenchStamped()
        self._msg_dist.header.frame_id = "world"
        self._msg_accel = AccelStamped()
        self._msg_accel.header.frame_id = "world"
        self.gate: Gate | None = None
        if self.lockstep:
            self.gate = Gate(
                self.step_ns, 1, [InputSpec("motor_cmd", cfg.motor_cmd_decimation)], end_k=self.end_k
            )
            self._timeout_timer = self.create_timer(
                max(0.005, self.lockstep_timeout / 4.0), self._check_timeout, clock=self._steady
            )
        self._cmd_sub = self._subscription(JointState, "motor_cmd", self._on_cmd)
        if self.recorder_window:
            self._subscription(Clock, "recorder/progress", self._on_progress)
        self._created = time.monotonic()
        self._matched = not (self.lockstep and self.wait_for_readers)
        topics = start_topics(self.position_loop)
        self.start = StartHandshake(
            self, start, wait_for, self._begin, self._steady, self.endpoints_matched, topics=topics
        )

    def _publisher(self, msg_type: Any, topic: str) -> Any:
        """A publisher offering :data:`QOS`, with ROS 2's standard QoS override parameters, as the
        contract's other nodes have (``rosnode.QOS_OVERRIDES``: an override of a topic the node does
        not have is refused like any unknown parameter), on its own copy of the profile
        (``rosnode.own_profile``: rclpy writes the overrides into the profile it is given)."""
        return self.create_publisher(msg_type, topic, own_profile(QOS), qos_overriding_options=QOS_OVERRIDES)

    def _subscription(self, msg_type: Any, topic: str, callback: Any) -> Any:
        """A subscription requesting :data:`SUB_QOS`, likewise."""
        return self.create_subscription(
            msg_type, topic, callback, own_profile(SUB_QOS), qos_overriding_options=QOS_OVERRIDES
        )

    def _ro(self, name: str, default: Any, description: str) -> Any:
        from rcl_interfaces.msg import ParameterDescriptor

        return self.declare_parameter(
            name, default, ParameterDescriptor(description=description, read_only=True)
        ).value

    def reject_unknown_parameters(self) -> None:
        """ValueError naming every given parameter this node does not declare, but for those the
        ROS 2 rules give it for other nodes (quad_ros.rosnode.check_overrides)."""
        endpoints = [(p.topic_name, "publisher") for p in self._pubs.values()]
        endpoints.append((self._cmd_sub.topic_name, "subscription"))
        check_overrides(self, endpoints)

    # -- start -------------------------------------------------------------------------------------

    def unmatched(self) -> list[str]:
        """Publishers with fewer matched subscriptions than their lockstep readers (plus the
        recorder with ``wait_for_recorder``), and motor_cmd without a publisher."""
        extra = 1 if self.wait_for_recorder else 0
        out = [
            f"{pub.topic_name} ({pub.get_subscription_count()} of {READERS[key] + extra} readers)"
            for key, pub in self._pubs.items()
            if pub.get_subscription_count() < READERS[key] + extra
        ]
        if self._cmd_sub.get_publisher_count() < 1:
            out.append("motor_cmd (no publisher)")
        return out

    def endpoints_matched(self) -> bool:
        """True once :meth:`unmatched` is empty, or STARTUP_TIMEOUT s after the node started
        (logged, naming what is missing: the graph never waits for ever)."""
        if self._matched:
            return True
        missing = self.unmatched()
        if missing and time.monotonic() - self._created < STARTUP_TIMEOUT:
            return False
        if missing:
            self.get_logger().warning(
                f"went on after {STARTUP_TIMEOUT:g} s without the readers of {', '.join(missing)}: "
                "their first messages may be lost"
            )
        self._matched = True
        return True

    def _begin(self) -> None:
        self._running = True
        self.get_logger().info(
            f"time starts: {self.end_k + 1} steps of {self.dt:g} s on RotorPy {ROTORPY_VERSION}, "
            f"{'lockstep' if self.lockstep else f'free-running at {self.realtime_factor:g}x'}"
        )
        self._wall0 = time.monotonic()
        self._cpu0 = time.process_time()
        self._last_progress = time.monotonic()
        self.publish_state()
        if self.lockstep:
            self.pump()
        else:
            self._free_timer = self.create_timer(
                self.dt / self.realtime_factor, self._free_tick, clock=self._steady
            )

    # -- input -------------------------------------------------------------------------------------

    def _reject(self, reason: str, detail: str) -> None:
        n = self.rejected.get(reason, 0) + 1
        self.rejected[reason] = n
        if n == 1:
            self.get_logger().error(
                f"motor_cmd: dropped a message ({reason}): {detail} (logged once per reason)"
            )

    def _on_cmd(self, msg: JointState) -> None:
        ns = msg.header.stamp.sec * _NS + msg.header.stamp.nanosec
        if not self._running:  # no motor command of the run exists before time starts
            self._reject("before time started", f"stamp {ns} ns")
            return
        if ns < self._newest_cmd_ns:
            self._reject("stamp in the past", f"stamp {ns} ns after {self._newest_cmd_ns} ns")
            return
        gate = self.gate
        now = (gate.next_k if gate is not None else self.plant.k) * self.step_ns
        if ns > now + MAX_AHEAD_NS:
            self._reject("stamp in the future", f"stamp {ns} ns at step time {now} ns")
            return
        self._newest_cmd_ns = ns
        v = msg.velocity
        fault = None
        if msg.header.frame_id != "base_link":
            fault = ("wrong frame", f"frame {msg.header.frame_id!r}")
        elif len(v) != 4:
            fault = ("wrong length", f"{len(v)} velocities")
        elif not all(math.isfinite(x) for x in v):
            fault = ("not finite", f"velocity {list(v)}")
        elif any(abs(x) > self.max_speed for x in v):
            fault = ("rotor limit", f"velocity {list(v)} beyond {self.max_speed:g} rad/s")
        if fault is not None:
            self._reject(*fault)
            if gate is not None:
                gate.offer_unusable("motor_cmd", ns)
                self.pump()
            return
        speeds = (float(v[0]), float(v[1]), float(v[2]), float(v[3]))
        if gate is None:
            self._held = speeds
            return
        gate.offer("motor_cmd", ns, speeds)
        self.pump()

    def _on_progress(self, msg: Clock) -> None:
        self._acked_k = (msg.clock.sec * _NS + msg.clock.nanosec) // self.step_ns
        self.pump()

    def _window_open(self) -> bool:
        """Flow control as in dynamics_node: at most ``recorder_window`` steps ahead of the
        recorder's acknowledgement; a recorder silent for 30 s is no longer waited for."""
        if not self.recorder_window or self.plant.k - self._acked_k <= self.recorder_window:
            self._blocked_since = None
            return True
        now = time.monotonic()
        if self._blocked_since is None:
            self._blocked_since = now
            self.window_waits += 1
        elif now - self._blocked_since > max(self.lockstep_timeout, 30.0):
            self.get_logger().warning("the recorder acknowledged nothing for 30 s: no longer waiting for it")
            self.recorder_window = 0
            return True
        return False

    # -- stepping ----------------------------------------------------------------------------------

    def pump(self) -> None:
        """Integrate every step whose command is held."""
        gate = self.gate
        if gate is None:
            return
        progressed = False
        while self._running and not self.done and self._window_open() and gate.ready():
            step = gate.take()
            cmd = step.values["motor_cmd"]
            self._integrate(cmd if cmd is not None else self._held, step.k)
            progressed = True
        if progressed:
            self._last_progress = time.monotonic()

    def _check_timeout(self) -> None:
        gate = self.gate
        if gate is None or not self._running or self.done:
            return
        limit = self.lockstep_timeout if self.steps else max(self.lockstep_timeout, STARTUP_TIMEOUT)
        if time.monotonic() - self._last_progress < limit or not self._window_open():
            return
        if gate.ready():
            self.pump()
            return
        step = gate.force()
        self.timeouts += 1
        self.get_logger().warning(
            f"lockstep timeout at step {step.k} (t = {step.stamp_ns * 1e-9:.3f} s): went on without "
            f"{', '.join(step.missing)} after {limit:g} s (timeouts so far: {self.timeouts})"
        )
        cmd = step.values["motor_cmd"]
        self._integrate(cmd if cmd is not None else self._held, step.k)
        self._last_progress = time.monotonic()
        self.pump()

    def _free_tick(self) -> None:
        if not self.done:
            self._integrate(self._held, self.plant.k)

    def _integrate(self, speeds: tuple[float, float, float, float], k: int) -> None:
        self._held = speeds
        self.steps += 1
        status = self.plant.step(speeds)
        if status is not Status.RUNNING:
            self._finish(status)
        elif k >= self.end_k:
            self._finish(Status.COMPLETED)
        else:
            self.publish_state()

    def publish_state(self) -> None:
        """Publish the ground truth of the current step (all stamped k dt)."""
        plant = self.plant
        k = plant.k
        ns = k * self.step_ns
        pubs = self._pubs
        if k % self.clock_n == 0:
            _stamp(ns, self._msg_clock.clock)
            pubs["clock"].publish(self._msg_clock)
        m = self._msg_odom
        _stamp(ns, m.header.stamp)
        p = m.pose.pose.position
        p.x, p.y, p.z = plant.position()
        o = m.pose.pose.orientation
        o.w, o.x, o.y, o.z = plant.orientation()
        t = m.twist.twist
        t.linear.x, t.linear.y, t.linear.z = plant.body_velocity()
        t.angular.x, t.angular.y, t.angular.z = plant.body_rates()
        pubs["odom"].publish(m)
        if self.accel_n and k % self.accel_n == 0:
            a = self._msg_accel
            _stamp(ns, a.header.stamp)
            lin = a.accel.linear
            lin.x, lin.y, lin.z = plant.acceleration()
            pubs["accel"].publish(a)
        if k % self.telemetry_n == 0:
            r = self._msg_rotors
            _stamp(ns, r.header.stamp)
            r.velocity = list(plant.rotor_speeds())
            pubs["rotors"].publish(r)
            _stamp(ns, self._msg_dist.header.stamp)
            pubs["disturbance"].publish(self._msg_dist)
        self.last_published_ns = ns

    def _finish(self, status: Status) -> None:
        self.status = status
        self.done = True
        t = self.plant.k * self.dt
        wall = max(time.monotonic() - self._wall0, 1e-9)
        if status is Status.COMPLETED:
            # "in W s": the flight's wall time by the plant's own clock (the launcher reads it)
            self.get_logger().info(f"completed at t = {t:.3f} s in {wall:.4f} s ({t / wall:.2f}x real time)")
        else:
            self.exit_code = 3
            self.get_logger().error(f"left the envelope at t = {t:.3f} s: {status.value}")
        if hasattr(self, "_free_timer"):
            self._free_timer.cancel()

    # -- shutdown ----------------------------------------------------------------------------------

    def flush(self, timeout: float = 10.0) -> bool:
        """Wait until every subscriber acknowledged what this node published (reliable QoS)."""
        deadline = time.monotonic() + timeout
        for pub in self._pubs.values():
            left = deadline - time.monotonic()
            if left <= 0 or not pub.wait_for_all_acked(Duration(seconds=left)):
                return False
        return True

    def report(self) -> str:
        """One line for the log at exit (the launcher's memory benchmark reads its peak RSS)."""
        from quad_common.memory import peak_rss_mib

        cpu = time.process_time()
        rejected = f", input messages rejected: {self.rejected}" if self.rejected else ""
        return (
            f"{self.steps} steps computed, {self.timeouts} lockstep timeouts, {cpu:.2f} s CPU "
            f"({cpu - self._cpu0 if self.steps else 0.0:.2f} s from the first step), peak RSS "
            f"{peak_rss_mib():.1f} MiB, recorder waits {self.window_waits}{rejected}"
        )


def main(args: Sequence[str] | None = None) -> int:
    """``ros2 run quad_rotorpy rotorpy_plant_node``."""
    try:
        wait_for_release()  # under quadsim's launcher: join the graph with the other nodes at once
    except KeyboardInterrupt:
        return 0
    # Signals only note the stop (quad_ros.rosnode.init): with rclpy's own handler a Ctrl-C
    # that came while the node was being built shut the context down under it, and the next
    # create_publisher raised "rcl node's context is invalid" (a traceback, exit code 1).
    init(args)
    node = None
    code = 0
    try:
        try:
            node = RotorPyPlantNode()
            node.reject_unknown_parameters()
        except ValueError as exc:  # a bad parameter: one clear line, no traceback
            print(f"error: {exc}", flush=True)
            return 2
        executor = make_executor()
        executor.add_node(node)
        spin_nodes([node], executor, lambda: node.done and node.exit_when_done)
        code = node.exit_code
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            try:
                if rclpy.ok():
                    node.flush()
            except KeyboardInterrupt:
                pass
            node.get_logger().info(node.report())
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
