"""What every node of the graph shares: QoS, the lockstep gate driven by messages, timeouts,
the common parameters, and ``main``.

Only the nodes import this module (it imports rclpy); the cores never do.

A node built on :class:`GraphNode` declares its inputs (contract keys with their producers'
decimations) and implements :meth:`GraphNode.compute`, called once per due step with each
input's value at that step, in step order:

- **lockstep** (parameter ``lockstep``, default true): a step is computed when every input's
  required message is held (:class:`quad_common.lockstep.Gate`); when the graph has started and
  the node has waited ``lockstep_timeout`` seconds of wall time without progress, it proceeds
  with what it holds, counts the step and the missing inputs, and logs a warning;
- **free-running**: the node computes at each due step of ``/clock`` with the latest input of
  each kind, whatever its stamp (as on a real vehicle).

Every input message is validated after decoding (:mod:`quad_common.validate`, with the node's
:attr:`GraphNode.limits` and the header's frame id): an invalid one is dropped before the gate or
the handler (the node keeps its last valid input), counted in :attr:`GraphNode.rejected` by topic
and reason, and logged once per topic and reason naming the field. In lockstep an invalid message
with a sound stamp still tells the gate that its producer reached that step
(:meth:`quad_common.lockstep.Gate.offer_unusable`): the step goes on at once with the previous
value instead of waiting for the timeout.

Each node publishes a ``diagnostic_msgs/DiagnosticStatus`` on the global ``/diagnostics`` every
``diagnostics_period`` s of wall time (steady clock) and once when it is destroyed: steps,
lockstep timeouts, rejected messages per topic and reason, and the node's own counters; level OK,
WARN when a count grew since the last report, ERROR when the node reports a failure (the plant left
its envelope) or an input has delivered only invalid messages for more than
:data:`STARVED_AFTER` s.

Contract topics are relative names under the node's namespace (``/quad`` unless remapped with
``-r __ns:=/other``): two vehicles can share one graph.
"""

from __future__ import annotations

import dataclasses
import functools
import time
from collections.abc import Callable, Sequence
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.task import Future
from rclpy.time import Time

from quad_common import cdr, msgs
from quad_common.lockstep import Gate, InputSpec, Step
from quad_common.memory import peak_rss_mib
from quad_common.topics import QOS_DEPTH, by_key
from quad_common.validate import Limits, Reason, checker

__all__ = [
    "CONTRACT_QOS",
    "DIAGNOSTICS_TOPIC",
    "HARDWARE_ID",
    "STARVED_AFTER",
    "GraphNode",
    "all_fields",
    "main_for",
    "make_executor",
    "spin_nodes",
]

CONTRACT_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=QOS_DEPTH,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
"""Every contract topic: reliable (lockstep must not lose a message), keep last 1000 (one second
of the fastest topic buffered for a slow reader such as the recorder), transient local (a reader
that matches late still gets what was published: nobody misses the take-off)."""

DEFAULT_NAMESPACE = "quad"
STARTUP_TIMEOUT = 30.0
"""Wall time a node waits for the inputs of its first step before going on without them, s."""
DIAGNOSTICS_TOPIC = "/diagnostics"
"""The ROS standard diagnostics topic (global; not part of the vehicle's topic contract)."""
HARDWARE_ID = "quadsim"
"""``hardware_id`` of every node's DiagnosticStatus."""
STARVED_AFTER = 1.0
"""Wall time after which an input that has delivered only invalid messages (since its last valid
one, or since the start) makes the node's diagnostics level ERROR, s."""


def _descriptor(
    description: str,
    *,
    read_only: bool = False,
    float_range: tuple[float, float] | None = None,
    int_range: tuple[int, int] | None = None,
) -> ParameterDescriptor:
    d = ParameterDescriptor(description=description, read_only=read_only)
    if float_range is not None:
        d.floating_point_range = [FloatingPointRange(from_value=float_range[0], to_value=float_range[1])]
    if int_range is not None:
        d.integer_range = [IntegerRange(from_value=int_range[0], to_value=int_range[1], step=1)]
    return d


class GraphNode(Node):
    """Base of the five nodes: common parameters, contract publishers/subscriptions, the gate.

    Common parameters (all read-only: they fix the schedule):

    - ``dt`` (s): the simulation base step;
    - ``duration`` (s): the run length; the node computes no step at or after it (0: no end);
    - ``lockstep`` (bool), ``lockstep_timeout`` (s of wall time);
    - ``diagnostics_period`` (s of wall time between two ``/diagnostics`` reports).

    A node sets :attr:`limits` (the validity ranges of its inputs) before it subscribes, and may
    override :meth:`diagnostic_values` and :meth:`diagnostic_error`.
    """

    def __init__(self, name: str, *, namespace: str = DEFAULT_NAMESPACE, **kwargs: Any) -> None:
        kwargs.setdefault("automatically_declare_parameters_from_overrides", False)
        super().__init__(name, namespace=namespace, **kwargs)
        self.dt: float = self._ro("dt", 0.001, "Simulation base step, s", float_range=(1e-6, 1.0))
        self.duration: float = self._ro(
            "duration",
            0.0,
            "Run length, s (the last step computed is duration/dt - 1); 0: no end",
            float_range=(0.0, 1e7),
        )
        self.lockstep: bool = self._ro(
            "lockstep", True, "Deterministic lockstep (true) or free-running on /clock (false)"
        )
        self.exit_when_done: bool = self._ro(
            "exit_when_done",
            True,
            "Exit after the last step (false: stay until stopped; the launcher's choice)",
        )
        self.lockstep_timeout: float = self._ro(
            "lockstep_timeout",
            10.0,
            "Wall time to wait for a missing input before going on, s",
            float_range=(0.01, 3600.0),
        )
        self.diagnostics_period: float = self._ro(
            "diagnostics_period",
            1.0,
            "Wall time between two reports on /diagnostics, s",
            float_range=(0.01, 3600.0),
        )
        self.step_ns = round(self.dt * 1e9)
        if abs(self.step_ns - self.dt * 1e9) > 1e-6 or self.step_ns <= 0:
            raise ValueError(f"dt: must be a positive whole number of nanoseconds, got {self.dt!r}")
        self.end_k: int | None = round(self.duration / self.dt) - 1 if self.duration > 0.0 else None
        self._pubs: dict[str, Any] = {}
        self._encode: dict[str, Callable[[Any], bytes]] = {}
        self.limits = Limits()
        self.mode_changes: list[tuple[int, str]] = []
        """(stamp ns, new mode) of each failsafe mode change logged by :meth:`log_mode`."""
        self.check_as: dict[str, str] = {}
        """Input key -> the check it gets when the node reads only part of it (quad_common.validate
        ``odom_attitude``); set before subscribing."""
        """Validity ranges of the inputs (quad_common.validate); set before subscribing."""
        self.rejected: dict[str, dict[Reason, int]] = {}
        """Topic (contract name) -> reason -> input messages dropped (``Reason.DOES_NOT_DECODE``:
        not CDR of the topic's type; the others: failed quad_common.validate.check)."""
        self._invalid_since: dict[str, float] = {}
        """Topic -> time.monotonic() of its first invalid message since its last valid one."""
        self._reported_counts = (0, 0)
        self._final_report_sent = False
        self.last_step_ns = -1
        """Stamp of the last step computed, ns (-1: none yet)."""
        self.gate: Gate | None = None
        self._free_inputs: dict[str, Any] = {}
        self._started = False
        self._last_progress = time.monotonic()
        self.timeouts = 0
        """Steps computed after a lockstep timeout."""
        self._cpu_first_step = 0.0
        self.steps = 0
        """Steps computed."""
        self.done_future = Future()
        """Completed (result True) when :attr:`done` becomes true: what a spin loop waits on."""
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        # use_sim_time in lockstep: the node's ROS clock is set to the time of the step it is
        # computing (exactly the simulation time of its inputs and outputs), instead of following
        # /clock asynchronously through rclpy's TimeSource subscription, which would cost a
        # Python callback per step for nothing the node uses (~70 us per step per node here).
        # Free-running, the TimeSource follows /clock as usual.
        self._sim_clock = False
        self._free_clock = False
        """Free-running on /clock: the node's time for the stamp check is its ROS clock."""
        if self.lockstep and self.get_parameter("use_sim_time").value:
            self._time_source.detach_node()
            self._sim_clock = True
        elif not self.lockstep and self.get_parameter("use_sim_time").value:
            self._free_clock = True
        self._diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
        self._diag_timer = self.create_timer(
            self.diagnostics_period, self.publish_diagnostics, clock=self._steady
        )

    @property
    def done(self) -> bool:
        """True when the node has computed its last step (or the run ended)."""
        return self.done_future.done()

    @done.setter
    def done(self, value: bool) -> None:
        if value and not self.done_future.done():
            self.done_future.set_result(True)

    # -- parameters ----------------------------------------------------------------------------

    def _ro(self, name: str, default: Any, description: str, **ranges: Any) -> Any:
        """Declare a read-only parameter and return its value."""
        return self.declare_parameter(name, default, _descriptor(description, read_only=True, **ranges)).value

    def decimation_param(self, name: str, default: int, description: str) -> int:
        """A read-only decimation parameter (integer >= 0; 0 = the producer is off)."""
        return int(self._ro(name, default, description, int_range=(0, 1_000_000)))

    def reject_unknown_parameters(self) -> None:
        """Raise ValueError naming every parameter given to this node (params file, ``-p``) that it
        does not declare: a misspelt key must not be silently ignored."""
        unknown = sorted(set(self._parameter_overrides) - set(self._parameters))
        if unknown:
            raise ValueError(
                f"{self.get_fully_qualified_name()}: unknown parameter(s) {', '.join(unknown)} "
                "(not declared by this node)"
            )

    # -- topics --------------------------------------------------------------------------------

    def publisher(self, key: str) -> None:
        """Create the publisher of contract topic ``key`` (relative name, contract QoS)."""
        topic = by_key(key)
        self._pubs[key] = self.create_publisher(msgs.message_class(key), topic.name, CONTRACT_QOS)
        self._encode[key] = cdr.ENCODE[key]

    def publish(self, key: str, value: Any) -> None:
        """Publish the wire value of ``key``, encoded straight to CDR (quad_common.cdr: the bytes
        rclpy would serialise, without building a message object)."""
        self._pubs[key].publish(self._encode[key](value))

    def subscribe(
        self,
        key: str,
        handler: Callable[[Any], None],
        on_unusable: Callable[[int], None] | None = None,
    ) -> None:
        """Subscribe contract topic ``key`` raw; ``handler`` receives its decoded, valid wire value.

        A message that does not decode (truncated, not CDR, a sequence too short) or fails
        :func:`quad_common.validate.check` (with :attr:`limits`, its header's frame id, the
        node's :meth:`now_ns` and the newest stamp accepted on the topic) is dropped, counted in
        :attr:`rejected` by topic and reason, and logged once per topic and reason; when its stamp
        is sound, ``on_unusable(stamp_ns)`` is called (lockstep: the gate holds the previous
        value for that step)."""
        decode = functools.partial(cdr.decode_with_frame, key)
        check = checker(self.check_as.get(key, key), self.limits)
        name = by_key(key).name
        is_clock = key == "clock"
        now_ns = self.now_ns
        newest: list[int | None] = [None]
        invalid_since = self._invalid_since

        def on_raw(data: bytes) -> None:
            try:
                value, frame_id = decode(data)
            except cdr.CdrDecodeError as exc:
                self._reject(name, Reason.DOES_NOT_DECODE, str(exc))
                return
            fault = check(value, frame_id, now_ns(), newest[0])
            stamp = value if is_clock else value[0]
            if fault is None:
                newest[0] = stamp
                if name in invalid_since:
                    del invalid_since[name]
                handler(value)
                return
            self._reject(name, fault.reason, f"{fault.field} in {value!r} (frame {frame_id!r})")
            if on_unusable is not None and fault.stamp_usable:
                on_unusable(stamp)

        self.create_subscription(msgs.message_class(key), name, on_raw, CONTRACT_QOS, raw=True)

    def _reject(self, topic: str, reason: Reason, detail: str) -> None:
        """Count a dropped input message; log the first of each topic and reason."""
        by_reason = self.rejected.setdefault(topic, {})
        n = by_reason.get(reason, 0) + 1
        by_reason[reason] = n
        self._invalid_since.setdefault(topic, time.monotonic())
        if n == 1:
            self.get_logger().error(
                f"{topic}: dropped a message ({reason.value}): {detail} "
                "(counted on /diagnostics; logged once per topic and reason)"
            )

    def now_ns(self) -> int | None:
        """The node's current time for the stamp check of its inputs, ns: in lockstep the stamp of
        its next step; free-running on /clock its ROS clock (None before the first /clock);
        otherwise None (no future check)."""
        if self.lockstep and self.gate is not None:
            return self.gate.next_k * self.step_ns
        if self._free_clock:
            t = self.get_clock().now().nanoseconds
            return t if t > 0 else None
        return None

    # -- the gate --------------------------------------------------------------------------------

    def setup_inputs(
        self,
        decimation: int,
        inputs: Sequence[InputSpec],
        *,
        start_k: int = 0,
        always_lockstep: bool = False,
        free_trigger: str = "odom",
    ) -> None:
        """Declare the node's own decimation and its inputs, and subscribe them.

        In lockstep (or with ``always_lockstep``) the inputs feed the gate. Free-running, they
        are only held, and the node computes when a message of ``free_trigger`` arrives whose
        stamp reaches one of its due steps, with the latest value of each input (a backlog of
        missed steps is skipped, not replayed), as a controller on a real vehicle runs on each
        new state estimate.
        """
        self._decimation = decimation
        if self.lockstep or always_lockstep:
            self.gate = Gate(self.step_ns, decimation, inputs, start_k=start_k, end_k=self.end_k)
            for spec in inputs:
                handler, unusable = self._make_gate_handlers(spec.name)
                self.subscribe(spec.name, handler, unusable)
        else:
            self._free_next = start_k
            self._free_trigger = free_trigger
            for spec in inputs:
                self.subscribe(spec.name, self._make_free_handler(spec.name))
        self._timer = self.create_timer(
            max(0.005, self.lockstep_timeout / 4.0), self._check_timeout, clock=self._steady
        )

    def _make_gate_handlers(self, name: str) -> tuple[Callable[[Any], None], Callable[[int], None]]:
        """The handlers of a valid message and of an invalid one with a sound stamp."""
        gate = self.gate
        assert gate is not None
        stamp_of = _stamp_of

        def handler(value: Any) -> None:
            gate.offer(name, stamp_of(value), value)
            if not self._started:  # the wait for the first step counts from the first input
                self._started = True
                self._last_progress = time.monotonic()
            self.pump()

        def unusable(stamp_ns: int) -> None:
            gate.offer_unusable(name, stamp_ns)
            if not self._started:
                self._started = True
                self._last_progress = time.monotonic()
            self.pump()

        return handler, unusable

    def _make_free_handler(self, name: str) -> Callable[[Any], None]:
        held = self._free_inputs
        trigger = name == self._free_trigger

        def handler(value: Any) -> None:
            held[name] = value
            if trigger:
                self._free_step(_stamp_of(value))

        return handler

    def _free_step(self, ns: int) -> None:
        k = ns // self.step_ns
        k -= k % self._decimation
        if k < self._free_next or (self.end_k is not None and k > self.end_k):
            return
        self._free_next = k + self._decimation
        self.steps += 1
        self.last_step_ns = k * self.step_ns
        self.compute(Step(k, k * self.step_ns, dict(self._free_inputs), ()))
        if self.end_k is not None and self._free_next > self.end_k:
            self.done = True

    def pump(self) -> None:
        """Compute every step that is ready."""
        gate = self.gate
        if gate is None:
            return
        progressed = False
        while self.may_step() and gate.ready():
            self._run_step(gate.take())
            progressed = True
        if progressed:
            self._last_progress = time.monotonic()
        if gate.finished:
            self.done = True

    def may_step(self) -> bool:
        """Whether the node may compute now, apart from its inputs (override: the plant waits for
        the start of time and for the recorder)."""
        return True

    def _check_timeout(self) -> None:
        gate = self.gate
        if gate is None or not self._started or self.done or gate.finished:
            return
        # Before its first step a node may be waiting for discovery to match a publisher (under
        # load a participant announcement can take seconds; transient local delivers what was
        # sent before the match): wait longer then.
        limit = self.lockstep_timeout if self.steps else max(self.lockstep_timeout, STARTUP_TIMEOUT)
        if time.monotonic() - self._last_progress < limit:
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
        self._run_step(step)
        self._last_progress = time.monotonic()
        self.pump()

    def _run_step(self, step: Step) -> None:
        """Compute one step, with the node's ROS clock at its time (lockstep sim time)."""
        if not self.steps:
            self._cpu_first_step = time.process_time()
        self.steps += 1
        self.last_step_ns = step.stamp_ns
        if self._sim_clock:
            self._clock.set_ros_time_override(Time(nanoseconds=step.stamp_ns, clock_type=ClockType.ROS_TIME))
        self.compute(step)

    def log_mode(self, mode: str, stamp_ns: int) -> None:
        """Log a change of the loop's failsafe mode (quad_common.failsafe): a warning when it
        leaves ``nominal``, information when it is back."""
        self.mode_changes.append((stamp_ns, mode))
        text = f"failsafe: {mode} at t = {stamp_ns * 1e-9:.3f} s"
        if mode == "nominal":  # (rclpy: one severity per logging call site)
            self.get_logger().info(text)
        else:
            self.get_logger().warning(text)

    def compute(self, step: Step) -> None:  # pragma: no cover - abstract
        """Compute one due step (override)."""
        raise NotImplementedError

    # -- diagnostics -----------------------------------------------------------------------------

    def diagnostic_values(self) -> list[tuple[str, str]]:
        """The node's own counters for /diagnostics, (key, value) pairs (override)."""
        return []

    def diagnostic_error(self) -> str | None:
        """A failure that makes the diagnostics level ERROR, or None (override)."""
        return None

    def diagnostic_status(self) -> DiagnosticStatus:
        """This node's DiagnosticStatus now. The level compares the counts with those of the last
        call: WARN when rejected messages or lockstep timeouts grew since then, OK when not;
        ERROR (whatever the counts) when :meth:`diagnostic_error` reports a failure or an input
        has delivered only invalid messages for more than :data:`STARVED_AFTER` s."""
        now = time.monotonic()
        rejected = sum(n for by_reason in self.rejected.values() for n in by_reason.values())
        counts = (rejected, self.timeouts)
        new_rejected = counts[0] - self._reported_counts[0]
        new_timeouts = counts[1] - self._reported_counts[1]
        self._reported_counts = counts
        errors = []
        failure = self.diagnostic_error()
        if failure:
            errors.append(failure)
        for topic, since in sorted(self._invalid_since.items()):
            if now - since > STARVED_AFTER:
                errors.append(f"{topic}: only invalid messages for {now - since:.1f} s")
        st = DiagnosticStatus(name=self.get_fully_qualified_name(), hardware_id=HARDWARE_ID)
        if errors:
            st.level, st.message = DiagnosticStatus.ERROR, "; ".join(errors)
        elif new_rejected or new_timeouts:
            st.level = DiagnosticStatus.WARN
            st.message = (
                f"{new_rejected} input messages rejected, {new_timeouts} lockstep timeouts "
                "since the last report"
            )
        else:
            st.level, st.message = DiagnosticStatus.OK, "ok"
        values = [
            ("steps computed", str(self.steps)),
            ("last step time", f"{max(self.last_step_ns, 0) * 1e-9:.9f}"),
            ("lockstep timeouts", str(self.timeouts)),
            ("rejected messages", str(rejected)),
        ]
        for topic in sorted(self.rejected):
            for reason, n in sorted(self.rejected[topic].items(), key=lambda item: item[0].value):
                values.append((f"rejected {topic}: {reason.value}", str(n)))
        values.extend(self.diagnostic_values())
        st.values = [KeyValue(key=k, value=v) for k, v in values]
        return st

    def publish_diagnostics(self) -> None:
        """Publish :meth:`diagnostic_status` on /diagnostics (the steady-clock timer calls it)."""
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.status = [self.diagnostic_status()]
        self._diag_pub.publish(msg)

    # -- shutdown --------------------------------------------------------------------------------

    def destroy_node(self) -> None:
        """Publish a last /diagnostics report (waiting briefly for its subscribers), then destroy."""
        if not self._final_report_sent:
            self._final_report_sent = True
            try:
                if self.context.ok():
                    self.publish_diagnostics()
                    self._diag_pub.wait_for_all_acked(Duration(seconds=0.5))
            except Exception:  # the context is shutting down: nothing more can be sent
                pass
        super().destroy_node()

    def flush(self, timeout: float = 10.0) -> bool:
        """Wait (at most ``timeout`` s in all) until every subscriber acknowledged what this node
        published (reliable QoS): called before exiting so that nothing in flight is lost. True
        when all were; False (logged) when a subscriber did not answer in time."""
        deadline = time.monotonic() + timeout
        for key, pub in self._pubs.items():
            left = deadline - time.monotonic()
            try:
                if left <= 0 or not pub.wait_for_all_acked(Duration(seconds=left)):
                    self.get_logger().warning(
                        f"{key}: not every subscriber acknowledged within {timeout:g} s"
                    )
                    return False
            except Exception:  # the context is already shut down: nothing more to do
                return False
        return True

    def report(self) -> str:
        """One line for the log at exit."""
        gate = self.gate
        lost = {k: v for k, v in gate.missed.items() if v} if gate else {}
        cpu = time.process_time()
        stepping = cpu - self._cpu_first_step if self.steps else 0.0
        rejected = {t: {r.value: n for r, n in by.items()} for t, by in self.rejected.items()}
        extra = "".join(f", {k} {v}" for k, v in self.report_values())
        return (
            f"{self.steps} steps computed, {self.timeouts} lockstep timeouts, {cpu:.2f} s CPU "
            f"({stepping:.2f} s from the first step), peak RSS {peak_rss_mib():.1f} MiB"
            + extra
            + (f", inputs missed: {lost}" if lost else "")
            + (f", input messages rejected: {rejected}" if rejected else "")
        )

    def report_values(self) -> list[tuple[str, str]]:
        """The node's own figures for its line at exit, (name, value) pairs (override)."""
        return []


def all_fields(cls: type) -> tuple[str, ...]:
    """Every top-level field name of a parameter dataclass (to make them all read-only)."""
    return tuple(f.name for f in dataclasses.fields(cls))


def _stamp_of(value: Any) -> int:
    """Stamp of a wire value (ns): its ``stamp_ns`` field, or the value itself for /clock."""
    return value if type(value) is int else value.stamp_ns


def spin_nodes(
    nodes: Sequence[Node],
    executor: Any,
    until: Callable[[], bool],
    wake: Future | None = None,
    period: float = 0.1,
) -> None:
    """Spin ``executor`` (holding ``nodes``) until ``until()`` is true or the context ends.

    ``until`` is looked at as soon as ``wake`` completes (or the context shuts down) and
    otherwise about every ``period`` s: the EventsExecutor looks at its timeout only when it
    runs out of ready events, which a graph node does between two steps. In between, the
    executor serves its events without returning to Python (in C++), which costs 5-15 us less
    CPU per message than a ``spin_once`` per event (measured here with one publisher process and
    one subscriber process at 1 kHz: 68-83 against 84-94 us per message). Not for a loop that
    must look at something at a fixed pace while events never stop (the single-process graph,
    which is never idle: quadsim.launch keeps ``spin_once`` there).
    """
    ctx = nodes[0].context
    future = wake if wake is not None else Future()
    while ctx.ok() and not until():
        executor.spin_until_future_complete(future, timeout_sec=period)


def make_executor(context: Any = None) -> Any:
    """The EventsExecutor (about twice the SingleThreadedExecutor's throughput here)."""
    import os

    if os.environ.get("QUADSIM_EXECUTOR") == "single":  # for debugging: rclpy's reference executor
        from rclpy.executors import SingleThreadedExecutor

        return SingleThreadedExecutor(context=context)
    import io
    import sys

    from rclpy.experimental import EventsExecutor

    # EventsExecutor calls faulthandler.enable(), which needs a real stderr file descriptor;
    # under a capturing harness (pytest's capsys) stderr has none: use the process's own.
    saved = sys.stderr
    try:
        saved.fileno()
    except (AttributeError, OSError, io.UnsupportedOperation):
        sys.stderr = sys.__stderr__
    try:
        return EventsExecutor(context=context)
    finally:
        sys.stderr = saved


def main_for(factory: Callable[[], GraphNode], args: Sequence[str] | None = None) -> int:
    """``main`` of a node executable: init, spin until done or Ctrl-C, flush, destroy, shutdown.

    Returns the process exit code: 0, or 2 when the node refused its parameters (the reason is
    printed, naming the parameter).
    """
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        try:
            node = factory()
            node.reject_unknown_parameters()
        except ValueError as exc:  # ParameterError and friends: a clear line, no traceback
            print(f"error: {exc}", flush=True)
            return 2
        executor = make_executor()
        executor.add_node(node)
        wake = node.done_future if node.exit_when_done else None
        spin_nodes([node], executor, lambda: node.done and node.exit_when_done, wake)
        code = getattr(node, "exit_code", 0)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            try:
                if rclpy.ok():
                    node.flush()
            except KeyboardInterrupt:  # stopped while flushing: exit quietly all the same
                pass
            node.get_logger().info(node.report())
            node.destroy_node()
        rclpy.try_shutdown()
    return code
