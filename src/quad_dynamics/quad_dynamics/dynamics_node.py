"""dynamics_node: integrates the plant, and is the graph's only clock.

Publishes ``ground_truth/{odom, rotor_speeds, disturbance, accel}`` for every step k (accel at
the IMU decimation) and ``/clock`` every ``clock_decimation`` steps (every step when
free-running), then integrates k -> k+1 with the motor command due at k
(``motor_cmd``, the attitude loop's decimation; zero-order hold between commands).

Lockstep (default): step k is integrated only once the motor command stamped at the latest
attitude step <= k has arrived. Time does not start until the graph is complete (parameter
``start``: ``graph`` waits until every node named in ``wait_for_nodes`` is up and every topic it
exchanges has both ends; ``service`` waits for a call of ``~/start`` (std_srvs/srv/Trigger);
``now`` starts at once); with ``graph`` and ``service`` it then also waits until its publishers
have matched their readers (``wait_for_readers``, quad_ros.rosnode), so that no first message
is lost. Free-running (``lockstep: false``): a wall-clock timer steps the plant
at ``realtime_factor`` times real time with whatever motor command arrived last.

Exit code: 0 when the run completed, 3 when the plant left its envelope (the reason is logged).
"""

from __future__ import annotations

import sys
import time

from rosgraph_msgs.msg import Clock
from std_srvs.srv import Trigger

from quad_common.lockstep import InputSpec, Step
from quad_common.seeds import STREAM_DYNAMICS, stream
from quad_common.topics import start_topics
from quad_common.validate import Limits
from quad_common.wire import Accel
from quad_dynamics.config import DynamicsConfig
from quad_dynamics.core import DynamicsCore, Status
from quad_ros.rosnode import SUBSCRIPTION_QOS, GraphNode, all_fields, create_subscription, main_for
from quad_ros.rosparams import ParamBinding

__all__ = ["DynamicsNode", "main"]

_ZERO4 = (0.0, 0.0, 0.0, 0.0)
_DEFAULT_WAIT = ["sensors_node", "reference_node", "position_ctrl_node", "attitude_ctrl_node"]
RECORDER_SILENCE_FLOOR = 30.0
"""The least wall time, s, a plant held by ``recorder_window`` waits for a silent recorder before
it goes on without it (the wait is ``max(lockstep_timeout, this)``: the recorder is not in the
loop and lags under load, so it is not given up at a short lockstep timeout; the first give-up,
5 s, was raised to 30 s for that reason, with the lockstep timeout's 2 s to 10 s)."""


class DynamicsNode(GraphNode):
    """The plant of one vehicle as a node (see the module docstring)."""

    def __init__(self, **kwargs: object) -> None:
        super().__init__("dynamics_node", **kwargs)
        self.binding = ParamBinding(self, DynamicsConfig(), read_only=all_fields(DynamicsConfig))
        cfg = self.binding.value
        if self.end_k is None:
            raise ValueError("duration: the dynamics node needs a run length > 0 s")
        self.start_mode: str = self._ro("start", "graph", "When time starts: graph | service | now")
        if self.start_mode not in ("graph", "service", "now"):
            raise ValueError(f"start: must be graph, service or now, got {self.start_mode!r}")
        self.wait_for: list[str] = list(
            self._ro(
                "wait_for_nodes", _DEFAULT_WAIT, "Nodes that must be up before time starts (start: graph)"
            )
        )
        self.recorder_window: int = int(
            self._ro(
                "recorder_window",
                0,
                "Steps the plant may run ahead of what the recorder acknowledged on recorder/progress "
                "(0: no recorder is waited for)",
                int_range=(0, 1_000_000),
            )
        )
        self._acked_k = -1
        self._blocked_since: float | None = None
        self.window_waits = 0
        """Times the plant waited for the recorder."""
        self.realtime_factor: float = self._ro(
            "realtime_factor", 1.0, "Free-running pace, simulated s per wall s", float_range=(1e-3, 1e3)
        )
        self.core = DynamicsCore(
            cfg.plant,
            cfg.environment,
            cfg.envelope,
            stream(cfg.seed, STREAM_DYNAMICS),
            self.dt,
            self.duration,
        )
        self.accel_n = cfg.accel_decimation
        self.clock_n = cfg.clock_decimation if self.lockstep else 1
        self.telemetry_n = cfg.telemetry_decimation
        for key in ("clock", "gt_odom", "gt_rotors", "gt_disturbance"):
            self.publisher(key)
        if self.accel_n:
            self.publisher("gt_accel")
        self.status = Status.RUNNING
        self.last_published_ns = -1
        """Stamp of the last ground truth published, ns (-1: none yet)."""
        self.exit_code = 0
        self._held_cmd = _ZERO4
        # Motor commands are checked against the simulated vehicle's rotors (with a margin: with the
        # mixer limits off a controller commands beyond them, and the plant applies what it gets).
        self.limits = Limits.for_vehicle(cfg.plant.vehicle)
        if self.lockstep:
            self.setup_inputs(1, [InputSpec("motor_cmd", cfg.motor_cmd_decimation)])
            self.accepting_inputs = False  # no motor command of the run exists before time starts
            self._running = False
        else:
            self.subscribe("motor_cmd", self._hold_cmd)
            self._running = False
        if self.recorder_window:
            create_subscription(
                self,
                Clock,
                "recorder/progress",
                self._on_progress,
                SUBSCRIPTION_QOS,
                on_incompatible=self._on_incompatible,
            )
            # A plant held by the window steps again on the recorder's next acknowledgement; if
            # none comes, nothing else would wake it to notice that the recorder is gone (a
            # benchmark graph sat 17 min at step 424): look again each second.
            self.create_timer(1.0, self._recheck_window, clock=self._steady)
        self._start_requested = False
        if self.start_mode == "now":
            self._matched = True  # at once, as asked: nothing is waited for
        self._start_srv = self.create_service(Trigger, "~/start", self._on_start)
        self._graph_timer = self.create_timer(0.02, self._check_graph, clock=self._steady)

    # -- start -------------------------------------------------------------------------------------

    def _on_start(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        if self._running or self._start_requested:
            response.success, response.message = False, "already running"
        else:
            self._start_requested = True
            self._check_graph()
            response.success = True
            response.message = "time started" if self._running else "time starts once every reader matched"
        return response

    def graph_complete(self) -> bool:
        """Every node of ``wait_for_nodes`` is up and every lockstep topic has both ends."""
        ns = self.get_namespace().rstrip("/")
        present = {f"{n_ns.rstrip('/')}/{name}" for name, n_ns in self.get_node_names_and_namespaces()}
        for name in self.wait_for:
            fqn = name if name.startswith("/") else f"{ns}/{name}"
            if fqn not in present:
                return False
        for rel in start_topics(self.position_loop):
            topic = f"{ns}/{rel}"
            if self.count_publishers(topic) < 1 or self.count_subscribers(topic) < 1:
                return False
        return True

    def _check_graph(self) -> None:
        if self._running:
            self._graph_timer.cancel()
            return
        if self.start_mode == "now":
            self._begin()
            return
        wanted = self._start_requested if self.start_mode == "service" else self.graph_complete()
        if wanted and self.endpoints_matched():
            self._begin()

    def _begin(self) -> None:
        self._running = True
        self.accepting_inputs = True
        self._graph_timer.cancel()
        self.get_logger().info(
            f"time starts: {self.end_k + 1} steps of {self.dt:g} s, "
            f"{'lockstep' if self.lockstep else f'free-running at {self.realtime_factor:g}x'}"
        )
        self._wall0 = time.monotonic()
        self.publish_state()
        if self.lockstep:
            self.pump()
        else:
            period = self.dt / self.realtime_factor
            self._free_timer = self.create_timer(period, self._free_tick, clock=self._steady)

    # -- stepping ----------------------------------------------------------------------------------

    def publish_state(self) -> None:
        """Publish the ground truth of the current step (all stamped k dt)."""
        core = self.core
        k = core.k
        stamp = k * self.step_ns
        if k % self.clock_n == 0:
            self.publish("clock", stamp)
        self.publish("gt_odom", core.truth())
        if self.accel_n and k % self.accel_n == 0:
            self.publish("gt_accel", Accel(stamp, core.acceleration()))
        if k % self.telemetry_n == 0:
            self.publish("gt_rotors", core.rotor_speeds())
            self.publish("gt_disturbance", core.disturbance())
        self.last_published_ns = stamp

    def _on_progress(self, msg: Clock) -> None:
        self._acked_k = (msg.clock.sec * 1_000_000_000 + msg.clock.nanosec) // self.step_ns
        self.pump()

    def _recheck_window(self) -> None:
        if self._blocked_since is not None:
            self.pump()

    def _window_open(self) -> bool:
        """Flow control: the plant stays within ``recorder_window`` steps of the recorder, so that
        the recorder, which is not in the loop, never falls so far behind that a publisher's
        history (depth 1000) overwrites a message it has not received. A recorder that stops
        acknowledging for ``max(lockstep_timeout, RECORDER_SILENCE_FLOOR)`` s is no longer waited
        for (logged)."""
        if not self.recorder_window or self.core.k - self._acked_k <= self.recorder_window:
            self._blocked_since = None
            return True
        now = time.monotonic()
        if self._blocked_since is None:
            self._blocked_since = now
            self.window_waits += 1
        elif now - self._blocked_since > max(self.lockstep_timeout, RECORDER_SILENCE_FLOOR):
            self.get_logger().warning(
                f"the recorder acknowledged nothing for {now - self._blocked_since:.1f} s: "
                "no longer waiting for it (messages may be lost from the bag)"
            )
            self.recorder_window = 0
            return True
        return False

    def may_step(self) -> bool:
        return self._running and self._window_open()

    def now_ns(self) -> int | None:
        """The plant's own time, ns: the simulated time of the step it integrates next (it is the
        graph's clock, so its ROS clock is wall time; stamps are simulated time)."""
        return self.core.k * self.step_ns

    def compute(self, step: Step) -> None:
        cmd = step.values["motor_cmd"]
        self._integrate(cmd.speeds if cmd is not None else self._held_cmd, step.k)

    def _integrate(self, speeds: tuple[float, float, float, float], k: int) -> None:
        self._held_cmd = speeds
        status = self.core.step(speeds)
        if status is not Status.RUNNING:
            self._finish(status)
        elif self.end_k is not None and k >= self.end_k:
            self._finish(Status.COMPLETED)
        else:
            self.publish_state()

    def _hold_cmd(self, cmd: object) -> None:
        self._held_cmd = cmd.speeds  # type: ignore[attr-defined]

    def _free_tick(self) -> None:
        if not self.done:
            self._integrate(self._held_cmd, self.core.k)

    def diagnostic_values(self) -> list[tuple[str, str]]:
        return [("status", self.status.value), ("recorder waits", str(self.window_waits))]

    def report_values(self) -> list[tuple[str, str]]:
        return [("recorder waits", str(self.window_waits))]

    def diagnostic_error(self) -> str | None:
        if self.status in (Status.RUNNING, Status.COMPLETED):
            return None
        return f"left the envelope: {self.status.value}"

    def _finish(self, status: Status) -> None:
        self.status = status
        self.done = True
        t = self.core.k * self.dt
        wall = time.monotonic() - self._wall0
        if status is Status.COMPLETED:
            # "in W s": the flight's wall time by the plant's own clock (the launcher reads it)
            self.get_logger().info(f"completed at t = {t:.3f} s in {wall:.4f} s ({t / wall:.2f}x real time)")
        else:
            self.exit_code = 3
            self.get_logger().error(f"left the envelope at t = {t:.3f} s: {status.value}")
        if hasattr(self, "_free_timer"):
            self._free_timer.cancel()


def main(args: list[str] | None = None) -> int:
    """``ros2 run quad_dynamics dynamics_node``."""
    return main_for(DynamicsNode, args)


if __name__ == "__main__":
    sys.exit(main())
