"""The base of the graph's nodes (:class:`GraphNode`) and what their executables share: QoS,
endpoints with ROS 2's QoS overrides, the lockstep gate driven by messages and its timeouts, the
common parameters, ``/diagnostics``, and ``main``.

Only the nodes import this module (it imports rclpy). What it decides is pure and lives beside the
gate: which input message is taken (:mod:`quad_common.admission`), the level of a report
(:mod:`quad_common.health`), the lockstep rule (:mod:`quad_common.lockstep`). How a node steps,
validates, reports and meets its peers: ``docs/graph.md``, "The node base".
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import sys
import time
import traceback
from collections.abc import Callable, Sequence
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.event_handler import (
    PublisherEventCallbacks,
    QoSOfferedIncompatibleQoSInfo,
    QoSRequestedIncompatibleQoSInfo,
    QoSSubscriptionMatchedInfo,
    SubscriptionEventCallbacks,
    qos_policy_name_from_kind,
)
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSCompatibility,
    QoSPolicyKind,
    QoSProfile,
    ReliabilityPolicy,
    qos_check_compatible,
)
from rclpy.qos_overriding_options import QoSOverridingOptions
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future
from rclpy.time import Time

from quad_common import cdr
from quad_common.admission import Verdict, admit_free, admit_lockstep, resumes_after_timeout
from quad_common.controllers import ControllerFault
from quad_common.health import STARVED_AFTER, Counts, Level, assess, starved, status_values, tally
from quad_common.lockstep import Gate, InputSpec, StampSequence, Step
from quad_common.memory import peak_rss_mib
from quad_common.topics import QOS_DEPTH, by_key, lockstep_readers
from quad_common.validate import Limits, Reason, checker, view
from quad_ros import msgs
from quad_ros.joinbarrier import wait_for_release
from quad_ros.stopsignal import StopRequest

__all__ = [
    "CONTRACT_QOS",
    "DIAGNOSTICS_TOPIC",
    "HARDWARE_ID",
    "QOS_OVERRIDES",
    "STARVED_AFTER",
    "SUBSCRIPTION_QOS",
    "GraphNode",
    "all_fields",
    "create_publisher",
    "create_subscription",
    "incompatible_peers",
    "init",
    "main_for",
    "make_executor",
    "own_profile",
    "sole_producer",
    "spin_nodes",
    "stop_requested",
]

CONTRACT_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=QOS_DEPTH,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
"""What every contract publisher offers: reliable (lockstep must not lose a message), keep last 1000
(one second of the fastest topic buffered for a slow reader such as the recorder), transient local
(a transient-local reader that matches late, such as a viewer started mid-flight, still gets the
history). The most any subscription can request: every subscription is compatible with it."""

SUBSCRIPTION_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=QOS_DEPTH,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
"""What every subscription of the graph requests: reliable, keep last 1000, volatile. Volatile is
compatible with volatile and transient-local publishers alike (rclpy's default publisher, a bridge,
another simulator); reliable keeps lockstep lossless and is what rclpy's default publisher offers.
A best-effort publisher needs the override ``reliability: best_effort`` (``docs/graph.md``, "The node
base")."""

QOS_OVERRIDES = QoSOverridingOptions(
    policy_kinds=(
        QoSPolicyKind.HISTORY,
        QoSPolicyKind.DEPTH,
        QoSPolicyKind.RELIABILITY,
        QoSPolicyKind.DURABILITY,
    )
)
"""The policies every endpoint lets a user override by parameter, ROS 2's standard way:
``qos_overrides.<fully qualified topic>.<publisher|subscription>.<history|depth|reliability|durability>``
(read-only parameters, read when the endpoint is created)."""

DEFAULT_NAMESPACE = "quad"
STARTUP_TIMEOUT = 30.0
"""Wall time a node waits for the inputs of its first step before going on without them, s."""
DIAGNOSTICS_TOPIC = "/diagnostics"
"""The ROS standard diagnostics topic (global; not part of the vehicle's topic contract)."""
HARDWARE_ID = "quadsim"
"""``hardware_id`` of every node's DiagnosticStatus."""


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


def own_profile(qos: QoSProfile) -> QoSProfile:
    """A copy of ``qos`` for one endpoint. rclpy writes an endpoint's QoS overrides into the very
    profile it is given: handed a shared one (:data:`CONTRACT_QOS`), an override of one topic would
    change every endpoint created after it in the process (in single mode, every node's), and the
    shared constant itself."""
    return copy.copy(qos)


def create_publisher(
    node: Node,
    msg_type: Any,
    topic: str,
    qos: QoSProfile,
    *,
    on_incompatible: Callable[[str, str, str], None] | None = None,
) -> Any:
    """``node.create_publisher`` with the standard QoS overrides (:data:`QOS_OVERRIDES`) and, when
    given, ``on_incompatible(topic, "publisher", policy)`` called on rclpy's offered-incompatible-QoS
    event (``policy``: the last incompatible policy's name, e.g. ``DURABILITY``)."""
    callbacks = PublisherEventCallbacks()
    if on_incompatible is not None:
        resolved = node.resolve_topic_name(topic)

        def incompatible(info: QoSOfferedIncompatibleQoSInfo) -> None:
            on_incompatible(resolved, "publisher", qos_policy_name_from_kind(info.last_policy_kind))

        callbacks = PublisherEventCallbacks(incompatible_qos=incompatible)
    return node.create_publisher(
        msg_type, topic, own_profile(qos), qos_overriding_options=QOS_OVERRIDES, event_callbacks=callbacks
    )


def create_subscription(
    node: Node,
    msg_type: Any,
    topic: str,
    callback: Callable[[Any], None],
    qos: QoSProfile,
    *,
    raw: bool = False,
    on_incompatible: Callable[[str, str, str], None] | None = None,
    on_matched: Callable[[int], None] | None = None,
) -> Any:
    """``node.create_subscription`` with the standard QoS overrides (:data:`QOS_OVERRIDES`);
    ``on_incompatible(topic, "subscription", policy)`` on rclpy's requested-incompatible-QoS event and
    ``on_matched(publishers now matched)`` on its matched event, when given."""
    resolved = node.resolve_topic_name(topic)
    kwargs: dict[str, Any] = {}
    if on_incompatible is not None:

        def incompatible(info: QoSRequestedIncompatibleQoSInfo) -> None:
            on_incompatible(resolved, "subscription", qos_policy_name_from_kind(info.last_policy_kind))

        kwargs["incompatible_qos"] = incompatible
    if on_matched is not None:

        def matched(info: QoSSubscriptionMatchedInfo) -> None:
            on_matched(info.current_count)

        kwargs["matched"] = matched
    return node.create_subscription(
        msg_type,
        topic,
        callback,
        own_profile(qos),
        raw=raw,
        qos_overriding_options=QOS_OVERRIDES,
        event_callbacks=SubscriptionEventCallbacks(**kwargs),
    )


def incompatible_peers(node: Node, topic: str, side: str, qos: QoSProfile) -> list[str]:
    """Fully qualified names of the nodes whose endpoints on ``topic`` cannot talk to this node's
    ``side`` (``"publisher"``: their subscriptions; ``"subscription"``: their publishers) of QoS
    ``qos``, from the graph (what an incompatible-QoS event does not say)."""
    if side == "publisher":
        peers = node.get_subscriptions_info_by_topic(topic)
        pairs = [(qos, e.qos_profile, e) for e in peers]
    else:
        peers = node.get_publishers_info_by_topic(topic)
        pairs = [(e.qos_profile, qos, e) for e in peers]
    out = []
    for offered, requested, e in pairs:
        if qos_check_compatible(offered, requested)[0] == QoSCompatibility.ERROR:
            # An endpoint is discovered before its node's name (ros_discovery_info) arrives.
            known = e.node_name != "_NODE_NAME_UNKNOWN_"
            out.append(f"{e.node_namespace.rstrip('/')}/{e.node_name}" if known else "a node not yet named")
    return sorted(set(out))


def sole_producer(node: Node, topic: str, producer: str) -> bool:
    """True when the graph shows exactly one publisher on ``topic`` (resolved) and it belongs to a
    node named ``producer``: every message on the topic is then that producer's. (A matched count
    alone cannot say it: an outside publisher may have matched first.)"""
    infos = node.get_publishers_info_by_topic(topic)
    return len(infos) == 1 and infos[0].node_name == producer


class GraphNode(Node):
    """Base of the five nodes: common parameters, contract publishers/subscriptions, the gate.

    Common parameters (all read-only: they fix the schedule):

    - ``dt`` (s): the simulation base step;
    - ``duration`` (s): the run length; the node computes no step at or after it (0: no end);
    - ``lockstep`` (bool), ``lockstep_timeout`` (s of wall time);
    - ``wait_for_readers`` (bool), ``wait_for_recorder`` (bool): what a lockstep node waits for
      before its first step (``docs/graph.md``, "The node base"); ``position_loop`` (bool): whether the
      graph has its position loop (quad_common.topics.lockstep_readers);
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
        self.wait_for_readers: bool = self._ro(
            "wait_for_readers",
            True,
            "Lockstep: compute the first step only once every publisher has matched the graph's "
            "readers of its topic and every input has a publisher (false: at once; a first message "
            "published before its reader matched is then lost)",
        )
        self.position_loop: bool = self._ro(
            "position_loop",
            True,
            "The graph has its position loop (false: a full-level controller in attitude_ctrl_node "
            "reads odom and reference instead; the readers a node waits for change accordingly)",
        )
        self.wait_for_recorder: bool = self._ro(
            "wait_for_recorder",
            False,
            "Lockstep: a recorder reads every topic; wait for it too before the first step "
            "(the launcher sets it; by hand, with `ros2 run quadsim recorder`)",
        )
        self.max_stamp_ahead: float = self._ro(
            "max_stamp_ahead",
            0.05,
            "Free-running: how far an input's stamp may lie ahead of the node's clock (/clock, or the "
            "system clock), s; a later one is dropped (an outside publisher's future stamps must not "
            "shut the producer's messages out as stamps in the past)",
            float_range=(0.0, 3600.0),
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
        self._subs: dict[str, Any] = {}
        """Contract key -> its subscription (the inputs)."""
        self._encode: dict[str, Callable[[Any], bytes]] = {}
        self.publishers_matched: dict[str, int] = {}
        """Input topic -> publishers its subscription has matched now (rclpy's matched event)."""
        self.incompatible: dict[tuple[str, str], str] = {}
        """(topic, ``publisher`` | ``subscription``) -> the last QoS policy an incompatible endpoint
        of another node failed on (rclpy's incompatible-QoS events)."""
        self._matched = True
        """Lockstep with ``wait_for_readers``: False until every endpoint has matched its peers."""
        self._created = time.monotonic()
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
        self._reported_counts = Counts(0, 0, 0)
        self._final_report_sent = False
        self.last_step_ns = -1
        """Stamp of the last step computed, ns (-1: none yet)."""
        self.gate: Gate | None = None
        self.accepting_inputs = True
        """Lockstep: False while nothing of the run can have been sent yet (the plant before it
        starts time): every input message is then another publisher's, dropped and counted."""
        self._sequences: dict[str, StampSequence] = {}
        self._free_inputs: dict[str, Any] = {}
        self._started = False
        self._ready_since: float | None = None
        """time.monotonic() when the node was ready for its first step (matched; the plant: time started)."""
        self.no_first_input: list[str] = []
        """Set (the inputs, each with its publishers now) once the node has waited
        ``lockstep_timeout`` s, ready, without any input: it has nothing to time out from."""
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
        self._diag_pub = create_publisher(self, DiagnosticArray, DIAGNOSTICS_TOPIC, QoSProfile(depth=10))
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
        does not declare, a misspelt key must not be silently ignored; but ignore, in one log line,
        what the ROS 2 rules give it for other nodes (:func:`check_overrides`)."""
        endpoints = [(p.topic_name, "publisher") for p in self._pubs.values()]
        endpoints += [(s.topic_name, "subscription") for s in self._subs.values()]
        check_overrides(self, endpoints)

    # -- topics --------------------------------------------------------------------------------

    def publisher(self, key: str) -> None:
        """Create the publisher of contract topic ``key`` (relative name, :data:`CONTRACT_QOS` with
        the standard overrides)."""
        topic = by_key(key)
        self._pubs[key] = create_publisher(
            self, msgs.message_class(key), topic.name, CONTRACT_QOS, on_incompatible=self._on_incompatible
        )
        self._encode[key] = cdr.ENCODE[key]

    def _on_incompatible(self, topic: str, side: str, policy: str) -> None:
        """An endpoint of another node cannot talk to ours (rclpy's incompatible-QoS event): log it
        once per topic, side and policy, and report ERROR on /diagnostics while it lasts."""
        first = self.incompatible.get((topic, side)) != policy
        self.incompatible[(topic, side)] = policy
        if first:
            self.get_logger().error(self._incompatible_text(topic, side, policy))

    def _incompatible_text(self, topic: str, side: str, policy: str) -> str:
        ours = self._endpoint_qos(topic, side)
        peers = incompatible_peers(self, topic, side, ours) if ours is not None else []
        who = ", ".join(peers) if peers else "another node"
        if side == "subscription":
            return (
                f"incompatible QoS on {topic}: {who} publishes what this subscription cannot take "
                f"({policy}); to accept it set qos_overrides.{topic}.subscription.{policy.lower()} "
                "to what it offers"
            )
        return f"incompatible QoS on {topic}: {who} requests what this publisher does not offer ({policy})"

    def _endpoint_qos(self, topic: str, side: str) -> QoSProfile | None:
        table = self._pubs if side == "publisher" else self._subs
        for endpoint in table.values():
            if self.resolve_topic_name(endpoint.topic_name) == topic:
                return endpoint.qos_profile
        if side == "publisher" and topic == DIAGNOSTICS_TOPIC:
            return self._diag_pub.qos_profile
        return None

    def publish(self, key: str, value: Any) -> None:
        """Publish the wire value of ``key``, encoded straight to CDR (quad_common.cdr: the bytes
        rclpy would serialise, without building a message object)."""
        self._pubs[key].publish(self._encode[key](value))

    def subscribe(
        self,
        key: str,
        handler: Callable[[Any], None],
        on_unusable: Callable[[int], None] | None = None,
        sequence: StampSequence | None = None,
    ) -> None:
        """Subscribe contract topic ``key`` raw; ``handler`` receives its decoded, valid wire value.

        A message that does not decode (truncated, not CDR, a sequence too short) is dropped; one
        that decodes is admitted or not by :func:`quad_common.admission.admit_lockstep` (with
        ``sequence``: lockstep, the producer's stamp sequence; an invalid message at its next stamp
        calls ``on_unusable(stamp_ns)``, the gate then holding the previous value) or
        :func:`quad_common.admission.admit_free` (free-running: within ``max_stamp_ahead`` of the
        node's clock). A dropped message is counted in :attr:`rejected` by topic and reason and
        logged once per topic and reason.
        """
        decode = functools.partial(cdr.decode_with_frame, key)
        check = checker(self.check_as.get(key, key), self.limits)
        check_whole = checker(key, self.limits)
        check_free = checker(
            self.check_as.get(key, key), dataclasses.replace(self.limits, max_ahead=self.max_stamp_ahead)
        )
        read = view(self.check_as.get(key, key))
        name = by_key(key).name
        is_clock = key == "clock"
        now_ns = self.now_ns
        invalid_since = self._invalid_since
        reject = self._reject
        publishers = self.publishers_matched
        publishers[name] = 0
        resolved = self.resolve_topic_name(name)
        producer = by_key(key).publisher
        newest: list[int | None] = [None]
        """Free-running: the newest stamp taken."""
        gate = self.gate
        ahead_ns = round(self.max_stamp_ahead * 1e9)
        take, unusable = Verdict.TAKE, Verdict.UNUSABLE

        def sole() -> bool:
            return sole_producer(self, resolved, producer)

        def resumes(stamp_ns: int) -> bool:
            assert gate is not None
            return resumes_after_timeout(gate, key, stamp_ns, ahead_ns)

        def on_free(data: bytes) -> None:
            try:
                value, frame_id = decode(data)
            except cdr.CdrDecodeError as exc:
                reject(name, Reason.DOES_NOT_DECODE, str(exc), producer=False)
                return
            verdict = admit_free(value, frame_id, now_ns(), newest[0], check_free)
            if verdict.verdict is take:
                newest[0] = value if is_clock else value[0]
                if name in invalid_since:
                    del invalid_since[name]
                handler(value)
                return
            assert verdict.reason is not None
            reject(name, verdict.reason, verdict.detail, producer=verdict.producer)

        def on_lockstep(data: bytes) -> None:
            assert sequence is not None
            try:
                value, frame_id = decode(data)
            except cdr.CdrDecodeError as exc:
                reject(name, Reason.DOES_NOT_DECODE, str(exc), producer=False)
                return
            if not self.accepting_inputs:
                reject(name, Reason.BEFORE_START, f"{value!r}", producer=False)
                return
            stamp = value if is_clock else value[0]
            used = read(value)  # what the node reads of it: a copy that differs elsewhere is no conflict
            verdict = admit_lockstep(
                value,
                frame_id,
                stamp,
                used,
                sequence,
                check=check,
                check_whole=check_whole,
                sole_producer=sole,
                resumes=resumes,
            )
            v = verdict.verdict
            if v is take:
                sequence.take(stamp, used)
                if name in invalid_since:
                    del invalid_since[name]
                handler(value)
                return
            if v is Verdict.IGNORE:
                return
            assert verdict.reason is not None
            reject(name, verdict.reason, verdict.detail, producer=verdict.producer)
            if v is unusable:
                sequence.take(stamp, used)
                if on_unusable is not None:
                    on_unusable(stamp)

        def matched(count: int) -> None:
            publishers[name] = count

        self._subs[key] = create_subscription(
            self,
            msgs.message_class(key),
            name,
            on_lockstep if sequence is not None else on_free,
            SUBSCRIPTION_QOS,
            raw=True,
            on_incompatible=self._on_incompatible,
            on_matched=matched,
        )

    def _reject(self, topic: str, reason: Reason, detail: str, *, producer: bool = True) -> None:
        """Count a dropped input message; log the first of each topic and reason. ``producer``:
        it may be the input's producer's (a fault in its content at the stamp the producer sends
        next): only those make an input *starved* (ERROR after :data:`STARVED_AFTER` s); a message
        that is not the producer's by its stamp says nothing about the producer."""
        by_reason = self.rejected.setdefault(topic, {})
        n = by_reason.get(reason, 0) + 1
        by_reason[reason] = n
        if producer:
            self._invalid_since.setdefault(topic, time.monotonic())
        if n == 1:
            self.get_logger().error(
                f"{topic}: dropped a message ({reason.value}): {detail} "
                "(counted on /diagnostics; logged once per topic and reason)"
            )

    def now_ns(self) -> int | None:
        """The node's current time for the stamp check of its free-running inputs, ns: its ROS
        clock (simulated time on /clock, None before the first /clock; else the system clock, the
        time a real vehicle's driver stamps with)."""
        t = self.get_clock().now().nanoseconds
        return t if t > 0 else None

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
                sequence = self._sequences[spec.name] = StampSequence(spec.decimation * self.step_ns)
                self.subscribe(spec.name, handler, unusable, sequence)
            if self.lockstep and self.wait_for_readers:
                self._matched = False
                self._match_timer = self.create_timer(0.01, self._on_match_timer, clock=self._steady)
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
        if gate is None or not (self._matched or self.endpoints_matched()):
            return
        progressed = False
        while self.may_step() and gate.ready():
            self._run_step(gate.take())
            progressed = True
        if progressed:
            self._last_progress = time.monotonic()
        if gate.finished:
            self.done = True

    def unmatched(self) -> list[str]:
        """What the node still waits for before its first lockstep step: each publisher with fewer
        matched subscriptions than its topic's readers (:data:`quad_common.topics.LOCKSTEP_READERS`,
        plus one for the recorder with ``wait_for_recorder``), and each input without a publisher."""
        out = []
        extra = 1 if self.wait_for_recorder else 0
        readers = lockstep_readers(self.position_loop)
        for key, pub in self._pubs.items():
            need = len(readers.get(key, ())) + extra
            have = pub.get_subscription_count()
            if have < need:
                out.append(f"{by_key(key).name} ({have} of {need} readers)")
        for key, sub in self._subs.items():
            if sub.get_publisher_count() < 1:
                out.append(f"{by_key(key).name} (no publisher)")
        return out

    def endpoints_matched(self) -> bool:
        """True once every endpoint has matched its peers (:meth:`unmatched` is empty), or when
        :data:`STARTUP_TIMEOUT` s have passed since the node started (logged, naming what is
        missing: a graph must never wait for ever)."""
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
        timer = getattr(self, "_match_timer", None)
        if timer is not None:
            timer.cancel()
        return True

    def _on_match_timer(self) -> None:
        if self.endpoints_matched():
            self._last_progress = time.monotonic()
            self.pump()

    def may_step(self) -> bool:
        """Whether the node may compute now, apart from its inputs (override: the plant waits for
        the start of time and for the recorder)."""
        return True

    def _check_timeout(self) -> None:
        gate = self.gate
        if gate is None or self.done or gate.finished or not self._matched:
            return
        if not self._started:
            self._note_no_first_input()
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
        for name in step.missing:
            # The producer's next message is now the one the next step needs: a sequence that an
            # outside publisher moved (taken for the producer's) cannot hold the input for ever.
            seq = self._sequences.get(name)
            if seq is not None:
                seq.restart_at(gate.required_ns(name))
        self.timeouts += 1
        self.get_logger().warning(
            f"lockstep timeout at step {step.k} (t = {step.stamp_ns * 1e-9:.3f} s): went on without "
            f"{', '.join(step.missing)} after {limit:g} s (timeouts so far: {self.timeouts})"
        )
        self._run_step(step)
        self._last_progress = time.monotonic()
        self.pump()

    def _note_no_first_input(self) -> None:
        """A lockstep node's wait counts from its first input, so one that never gets any has
        nothing to time out from (its producer is not there, or never computes): say so once,
        after ``lockstep_timeout`` s of being ready, in the log and on /diagnostics (WARN)."""
        if self.no_first_input or not self.may_step():
            return
        now = time.monotonic()
        if self._ready_since is None:
            self._ready_since = now
            return
        if now - self._ready_since < self.lockstep_timeout:
            return
        self.no_first_input = [
            f"{by_key(key).name} ({sub.get_publisher_count()} publishers)" for key, sub in self._subs.items()
        ]
        self.get_logger().warning(
            f"no input yet after {self.lockstep_timeout:g} s ready for the first step: "
            f"{', '.join(self.no_first_input)}; waiting (a lockstep node's wait counts from its first input)"
        )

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
        ERROR (whatever the counts) when :meth:`diagnostic_error` reports a failure, an input
        has delivered only invalid messages for more than :data:`STARVED_AFTER` s, an endpoint of
        another node has QoS incompatible with ours (while it is there), or a lockstep input got a
        conflicting message since the last report (two publishers sent one step: the step may have
        used the other's). WARN, besides, while a lockstep input has more than one publisher."""
        counts = tally(self.rejected, self.timeouts)
        new = counts.since(self._reported_counts)
        self._reported_counts = counts
        errors = []
        failure = self.diagnostic_error()
        if failure:
            errors.append(failure)
        errors += starved(self._invalid_since, time.monotonic(), STARVED_AFTER)
        for (topic, side), policy in sorted(self.incompatible.items()):
            qos = self._endpoint_qos(topic, side)
            if qos is not None and incompatible_peers(self, topic, side, qos):
                errors.append(self._incompatible_text(topic, side, policy))
        no_input = self.no_first_input if not self._started else []
        level, message = assess(errors, new, self.shared_inputs(), no_input)
        st = DiagnosticStatus(name=self.get_fully_qualified_name(), hardware_id=HARDWARE_ID)
        st.level, st.message = _LEVEL[level], message
        values = status_values(
            steps=self.steps,
            last_step_ns=self.last_step_ns,
            counts=counts,
            rejected=self.rejected,
            publishers=self.publishers_matched,
            incompatible=self.incompatible,
        )
        values.extend(self.diagnostic_values())
        st.values = [KeyValue(key=k, value=v) for k, v in values]
        return st

    def shared_inputs(self) -> list[tuple[str, int]]:
        """(topic, publishers) of each lockstep input that more than one publisher feeds now."""
        if self.gate is None:
            return []
        return [(self.resolve_topic_name(t), n) for t, n in sorted(self.publishers_matched.items()) if n > 1]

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


_LEVEL = {
    Level.OK: DiagnosticStatus.OK,
    Level.WARN: DiagnosticStatus.WARN,
    Level.ERROR: DiagnosticStatus.ERROR,
}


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
    one subscriber process at 1 kHz: 68-83 against 84-94 us per message). Raises KeyboardInterrupt
    once a stop was requested by signal (:func:`init`). Not for a loop that
    must look at something at a fixed pace while events never stop (the single-process graph,
    which is never idle: quadsim.graph.launch keeps ``spin_once`` there).
    """
    ctx = nodes[0].context
    future = Future()
    if wake is not None:
        wake.add_done_callback(lambda _f: future.done() or future.set_result(True))
    _WAKERS.append(future)
    try:
        while ctx.ok() and not until():
            if _STOP.requested:
                raise KeyboardInterrupt
            executor.spin_until_future_complete(future, timeout_sec=period)
    finally:
        _WAKERS.remove(future)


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


_STOP = StopRequest()
"""SIGINT/SIGTERM to an executable started with :func:`init` (:mod:`quad_ros.stopsignal`:
its handler takes no lock, so a second signal inside the first cannot deadlock the node)."""
_WAKERS: list[Future] = []
"""The futures the spin loops wait on (:func:`spin_nodes`): a stop request completes them, so an
executor that is never idle (the EventsExecutor looks at its timeout only when idle) still returns
at once. Completed on the stop request's own thread: rclpy's Future takes a non-reentrant lock,
which the interrupted main thread may be holding (the executor looks at the future between
events); taken inside the handler, on that thread, it deadlocked the node for ever (seen: a plant
that got SIGTERM from its dying parent mid-run never exited)."""


def _wake_all() -> None:
    for future in list(_WAKERS):
        if not future.done():
            future.set_result(False)


_ARGS: dict[int, list[str]] = {}
"""id(context) -> the ROS arguments it was initialised with (for :func:`check_overrides`)."""


def remember_args(context: Any, args: Sequence[str] | None) -> None:
    """Note the arguments ``context`` was initialised with (``None``: this process's argv)."""
    _ARGS[id(context)] = list(sys.argv if args is None else args)


def check_overrides(node: Node, endpoints: Sequence[tuple[str, str]]) -> None:
    """The parameter-override rule of :mod:`quad_common.overrides` for ``node``, whose endpoints
    are ``endpoints`` (fully qualified topic, ``publisher`` | ``subscription``): overrides meant
    for other nodes are logged in one line and ignored; what remains undeclared raises
    ValueError naming it."""
    from quad_common.overrides import classify, params_files, wildcard_keys
    from quad_common.topics import CONTRACT, resolve

    undeclared = set(node._parameter_overrides) - set(node._parameters)
    if not undeclared:
        return
    ns = node.get_namespace()
    fqn = node.get_fully_qualified_name()
    files = params_files(_ARGS.get(id(node.context), sys.argv))
    contract = {resolve(t.name, ns) for t in CONTRACT}
    verdict = classify(undeclared, endpoints, contract, wildcard_keys(files, fqn))
    if verdict.ignored:
        node.get_logger().info(f"ignored, meant for other nodes: {', '.join(verdict.ignored)}")
    if verdict.refused:
        refused = ", ".join(verdict.refused)
        raise ValueError(f"{fqn}: unknown parameter(s) {refused} (not declared by this node)")


def stop_requested() -> bool:
    """True once SIGINT or SIGTERM reached an executable started with :func:`init`."""
    return _STOP.requested


def init(args: Sequence[str] | None = None) -> None:
    """``rclpy.init`` for an executable that stops cleanly on Ctrl-C and SIGTERM.

    rclpy's own signal handler shuts the context down inside the signal, so whatever runs after it
    (the last log line, a pending callback's publish) fails with "publisher's context is invalid";
    and an exception raised by a handler would surface inside whatever callback the executor is
    running. Here SIGINT and SIGTERM only note the request (:func:`stop_requested`); the spin loop
    (:func:`spin_nodes`) sees it within its period, between callbacks, and raises
    KeyboardInterrupt there: the executable logs, destroys its node and shuts the context down
    itself, in that order, and prints nothing alarming.
    """
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    remember_args(rclpy.get_default_context(), args)
    _STOP.install()
    _STOP.on_stop(_wake_all)


def main_for(factory: Callable[[], GraphNode], args: Sequence[str] | None = None) -> int:
    """``main`` of a node executable: init, spin until done or Ctrl-C, flush, destroy, shutdown.

    Returns the process exit code: 0, or 2 when the node refused its parameters (the reason is
    printed, naming the parameter). On Ctrl-C or SIGTERM the node logs its last line and exits 0
    without waiting for its subscribers' acknowledgements.
    """
    try:
        wait_for_release()  # under the launcher: join the graph with the other nodes at once
    except KeyboardInterrupt:
        return 0
    init(args)
    node = None
    code = 0
    interrupted = False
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
    except ControllerFault as exc:  # a controller's own failure: named, then the user's traceback
        print(f"error: {exc}", flush=True)
        if exc.__cause__ is not None:
            traceback.print_exception(exc.__cause__, file=sys.stderr)
        code = 3
    except (KeyboardInterrupt, ExternalShutdownException):
        interrupted = True
    finally:
        try:
            if node is not None:
                if rclpy.ok() and not interrupted:
                    node.flush()
                node.get_logger().info(node.report())
                node.destroy_node()
        except KeyboardInterrupt:  # a second Ctrl-C while closing: close all the same
            if node is not None:
                node.destroy_node()
        finally:
            rclpy.try_shutdown()
    return code
