"""The recorder node: every contract topic into a rosbag2 MCAP bag, and a count of what is lost.

It subscribes each topic *raw* (the CDR bytes as they arrive: nothing is deserialised) with the
graph's subscription QoS (reliable, volatile, keep last 1000, with the standard
``qos_overrides.<topic>.subscription.<policy>`` parameters; the nodes wait for the recorder's
subscriptions before their first message, ``wait_for_recorder``) and writes through the same
:class:`quadsim.bags.writer.BagWriter` as the direct loop.

- **Log time** = the message's own stamp (header stamp; ``/clock``'s time), simulation time: a
  bag replays with the run's timing, and two runs give the same bag content.
- **Nothing after the end**: a message stamped later than the newest ``ground_truth/odom`` (the
  plant publishes it at every step it reaches) is held until the plant reaches it. A node may
  compute a step before the plant has reached it (lockstep lets the attitude loop run ahead
  while its inputs are held); if the run ends first, such messages are not part of the flight
  and are dropped when the bag is closed (counted in ``beyond_end``).
- **Loss accounting**: given each topic's decimation, the stamps (each must follow the previous
  by exactly one period, starting at 0): :meth:`Recorder.missing` says, for the run's final
  step, how many messages each topic lacks. (The publishers' sequence numbers would also do, but
  rclpy's EventsExecutor cannot deliver message info with a message; in lockstep the stamp grid
  is the stronger check: it also catches a message never sent.) The bag's own per-channel
  sequence numbers are written by the bag writer.
- **Only the flight**: given the decimations, each topic follows its producer's stamp sequence
  (:class:`quad_common.lockstep.StampSequence`): a message stamped behind, repeating or (unless
  the contract's producer is the topic's only publisher: then it skipped) ahead of it is left out
  of the bag and counted in :attr:`Recorder.rejected` by topic and reason; so is, unless the
  producer is the only publisher, a first message that is not a plausible message of its type
  (:func:`plausible`: an outside publisher's default header is stamp 0, the stamp of every topic's
  first message). Another node
  publishing on a contract topic, a ``ros2 topic pub`` or a stale bag being played, cannot put its
  messages into the flight's bag
  (what it cannot tell: such a message stamped exactly the producer's next stamp and arriving
  before the producer's; the producer's then counts as a conflict)."""

from __future__ import annotations

import math
import sys
import threading
from collections.abc import Mapping
from time import monotonic
from typing import Any

from rclpy.node import Node

from quad_common.cdr import leading_stamp_ns
from quad_common.lockstep import Arrival, StampSequence
from quad_common.topics import CONTRACT, resolve
from quad_ros import msgs
from quad_ros.rosnode import (
    CONTRACT_QOS,
    SUBSCRIPTION_QOS,
    create_publisher,
    create_subscription,
    sole_producer,
)
from quadsim.bags.format import BagWriteError
from quadsim.bags.writer import BagWriter
from quadsim.sim.record import CONTRACT_QOS_PROFILE

__all__ = ["Recorder", "TopicStats", "prepare"]


_NS = 1_000_000_000


class TopicStats:
    """What arrived on one topic."""

    __slots__ = ("count", "gaps", "last_stamp", "name", "period", "stamp_errors")

    def __init__(self, name: str, period_ns: int) -> None:
        self.name = name
        self.period = period_ns
        """Expected stamp interval (0: unknown, not checked)."""
        self.count = 0
        """Messages written to the bag."""
        self.last_stamp = -1
        self.gaps = 0
        """Stamps skipped (expected periods with no message)."""
        self.stamp_errors = 0
        """Stamps out of order, repeated or off the period grid."""


def prepare(writer: BagWriter, namespace: str = "/quad") -> None:
    """Do ahead what a :class:`Recorder` on ``writer`` would do first and needs no ROS context
    for: declare the contract's topics in the bag (their schemas) and load the C type support of
    their message classes. The launcher calls it while its node server is still importing, so
    that less is left for when the nodes and the recorder join the graph together (start-up,
    issue 15). Declaring a topic twice is a no-op (:meth:`BagWriter.add_topic`)."""
    for topic in CONTRACT:
        writer.add_topic(resolve(topic.name, namespace), topic.type_name, CONTRACT_QOS_PROFILE)
        type(msgs.message_class(topic.key)).__import_type_support__()  # type: ignore[attr-defined]


class Recorder(Node):
    """Records every contract topic under ``namespace`` into ``writer``.

    Args:
        writer: an open bag writer (the recorder adds the topics; the caller closes it).
        namespace: vehicle namespace of the contract topics.
        decimations: contract key -> decimation of its producer (steps), for the stamp check;
            keys not given, or 0 (producer off), are not stamp-checked. Every contract topic is
            recorded either way (an empty topic says the producer was off).
        step_ns: base step, ns (with ``decimations``).
        ack_every: every this many steps of ``ground_truth/odom`` received, publish that time on
            ``recorder/progress`` (rosgraph_msgs/Clock) so that the dynamics node can keep within
            its ``recorder_window`` of the recorder (flow control); 0: never.
        free_running: the graph is free-running: the controllers skip steps by design, so a stamp
            of theirs ahead of its sequence (on the grid) is taken while it is no more than
            :data:`FREE_AHEAD` s ahead of the plant's newest ground truth, whoever else publishes.
    """

    def __init__(
        self,
        writer: BagWriter,
        *,
        namespace: str = "/quad",
        decimations: Mapping[str, int] | None = None,
        step_ns: int = 1_000_000,
        ack_every: int = 0,
        free_running: bool = False,
        **kwargs: Any,
    ) -> None:
        super().__init__("recorder", namespace=namespace, **kwargs)
        self.writer = writer
        self._lock = threading.Lock()
        self.clock_ns = -1
        self.write_error: BagWriteError | None = None
        """Set when the bag could not be written (disk full): nothing more is recorded."""
        """Newest step the plant reached (its ``ground_truth/odom``), ns (-1 before the first)."""
        self._pending: list[tuple[int, str, bytes]] = []
        self.beyond_end = 0
        """Messages dropped at close because they were stamped after the plant's last step."""
        self.last_arrival = 0.0
        """time.monotonic() of the newest message received."""
        self.time_started = threading.Event()
        """Set when the plant's first ground truth (step 0) arrives: simulated time has started."""
        self.started_at: float | None = None
        """time.monotonic() of that arrival."""
        self.clock_at: float | None = None
        """time.monotonic() of the arrival of the newest step (the one :attr:`clock_ns` names):
        at the end of a run, when the plant's last step arrived."""
        self.errors = 0
        """Messages that could not be written (not CDR...), each logged."""
        self.stats: dict[str, TopicStats] = {}
        self.rejected: dict[str, dict[str, int]] = {}
        """Topic -> reason -> messages left out of the bag as not the flight's (see the module
        docstring): ``stamp in the past``, ``stamp repeated``, ``conflicting message``, ``stamp
        ahead of its sequence``, ``implausible first message``."""
        self._latest: dict[str, bytes] = {}
        self._gt_name = resolve("ground_truth/odom", namespace)
        self._ref_name = resolve("reference", namespace)
        self.max_error = 0.0
        """Largest position tracking error seen by :meth:`tracking_error`, m."""
        self.keys: dict[str, str] = {}
        self._step_ns = step_ns
        self._free_running = free_running
        self._ack_every = ack_every * step_ns
        self._next_ack = 0
        self._progress = None
        if ack_every:
            from rosgraph_msgs.msg import Clock

            self._progress = create_publisher(
                self, Clock, "recorder/progress", CONTRACT_QOS, on_incompatible=self._on_incompatible
            )
            self._ack_msg = Clock()
            self._acked = -1
            # Also on a wall-clock timer: when the plant waits for the recorder no new ground
            # truth arrives, but the lagging topics still catch up and must be acknowledged.
            from rclpy.clock import Clock as RclClock
            from rclpy.clock import ClockType

            self._ack_timer = self.create_timer(
                0.01, self._acknowledge_locked, clock=RclClock(clock_type=ClockType.STEADY_TIME)
            )
        decimations = decimations or {}
        prepare(writer, namespace)  # (a no-op when the launcher has done it ahead)
        for topic in CONTRACT:
            n = decimations.get(topic.key, 0)
            name = resolve(topic.name, namespace)
            self.stats[name] = TopicStats(name, n * step_ns)
            self.keys[name] = topic.key
            create_subscription(
                self,
                msgs.message_class(topic.key),
                name,
                self._handler(name, StampSequence(n * step_ns) if n else None, topic.publisher),
                SUBSCRIPTION_QOS,
                raw=True,
                on_incompatible=self._on_incompatible,
            )

    def _on_incompatible(self, topic: str, side: str, policy: str) -> None:
        self.get_logger().error(
            f"incompatible QoS on {topic}: another node's endpoint cannot talk to this {side} ({policy}); "
            f"its messages are not recorded"
        )

    def _leave_out(self, name: str, reason: str) -> None:
        by_reason = self.rejected.setdefault(name, {})
        by_reason[reason] = by_reason.get(reason, 0) + 1

    def _handler(self, name: str, sequence: StampSequence | None, producer: str):
        stats = self.stats[name]
        key = self.keys[name]
        is_truth = name == self._gt_name
        skips = self._free_running and producer in ("position_ctrl_node", "attitude_ctrl_node")
        free_ahead = round(FREE_AHEAD * 1e9)
        keep = name in (self._gt_name, self._ref_name)
        latest = self._latest

        def sole() -> bool:
            return sole_producer(self, name, producer)

        def on_message(data: bytes) -> None:
            self.last_arrival = monotonic()
            try:
                stamp = leading_stamp_ns(data)
            except ValueError as exc:
                self.errors += 1
                self.get_logger().error(f"{name}: {exc}; message not recorded")
                return
            if sequence is not None:
                arrival = sequence.classify(stamp, data)
                if (
                    arrival is Arrival.AHEAD
                    and sequence.on_grid(stamp)
                    and ((skips and stamp <= self.clock_ns + free_ahead) or sole())
                ):
                    arrival = Arrival.NEXT  # the producer skipped steps (a gap, counted)
                first = arrival is Arrival.NEXT and not sequence.started
                if first and not sole() and not plausible(key, data):
                    self._leave_out(name, "implausible first message")
                    return
                if arrival is not Arrival.NEXT:
                    self._leave_out(name, _LEFT_OUT[arrival])
                    return
                sequence.take(stamp, data)
            if keep:
                latest[name] = data
            with self._lock:
                if is_truth:
                    self._write(stats, name, stamp, data)
                    if stamp > self.clock_ns:
                        if self.clock_ns < 0:
                            self.started_at = self.last_arrival
                            self.time_started.set()
                        self.clock_ns = stamp
                        self.clock_at = self.last_arrival
                        self._release()
                        if self._progress is not None and stamp >= self._next_ack:
                            self._next_ack = stamp + self._ack_every
                            self._acknowledge()
                elif stamp <= self.clock_ns:
                    self._write(stats, name, stamp, data)
                else:
                    self._pending.append((stamp, name, data))

        return on_message

    def _acknowledge(self) -> None:
        """Publish the newest step up to which every stamp-checked topic has arrived (the
        executor does not serve the subscriptions in arrival order, so one topic can lag another:
        the slowest one sets the pace)."""
        upto = self.clock_ns
        for st in self.stats.values():
            if st.period:
                if st.count == 0:
                    return
                upto = min(upto, st.last_stamp + st.period - self._step_ns)
        if upto > self._acked:
            self._acked = upto
            self._ack_msg.clock.sec, self._ack_msg.clock.nanosec = divmod(upto, _NS)
            self._progress.publish(self._ack_msg)

    def _acknowledge_locked(self) -> None:
        with self._lock:
            self._acknowledge()

    def _release(self) -> None:
        clock = self.clock_ns
        keep = []
        for item in self._pending:
            if item[0] <= clock:
                self._write(self.stats[item[1]], item[1], item[0], item[2])
            else:
                keep.append(item)
        self._pending = keep

    def _write(self, stats: TopicStats, name: str, stamp: int, data: bytes) -> None:
        period = stats.period
        last = stats.last_stamp
        if period:
            expected = last + period if last >= 0 else 0
            if stamp > expected and (stamp - expected) % period == 0:
                stats.gaps += (stamp - expected) // period
            elif stamp != expected:
                stats.stamp_errors += 1
        if self.write_error is not None:
            return
        try:
            self.writer.write(name, stamp, data)
        except BagWriteError as exc:  # disk full: the writer closed its file; the launcher stops
            self.write_error = exc
            self.get_logger().error(f"{exc}; recording stopped")
            return
        except ValueError as exc:
            self.errors += 1
            self.get_logger().error(f"{name}: {exc}; message not recorded")
            return
        stats.count += 1
        stats.last_stamp = stamp

    def finish(self) -> None:
        """Drop what is stamped after the plant's last step (not part of the flight); call before
        closing the writer, after spinning has stopped."""
        with self._lock:
            self._release()
            self.beyond_end = len(self._pending)
            self._pending = []

    def missing(self, final_ns: int | None = None) -> dict[str, int]:
        """Topic -> messages lacking up to ``final_ns`` (default: the plant's last step) by the stamp
        grid. Topics without a known period are not checked."""
        final = self.clock_ns if final_ns is None else final_ns
        out: dict[str, int] = {}
        with self._lock:
            for name, st in self.stats.items():
                lost = st.gaps + st.stamp_errors
                if st.period and final >= 0:
                    expected = final // st.period + 1
                    lost = max(lost, expected - st.count)
                if lost:
                    out[name] = lost
        return out

    def complete(self, final_ns: int) -> bool:
        """True when every stamp-checked topic holds all its messages up to ``final_ns``."""
        with self._lock:
            if self.clock_ns < final_ns:
                return False
            return all(st.count >= final_ns // st.period + 1 for st in self.stats.values() if st.period)

    def tracking_error(self) -> float | None:
        """|reference - true position| from the newest of each, m (None before both arrived);
        also updates :attr:`max_error`. For the progress line: sampled, not exact."""
        from rclpy.serialization import deserialize_message

        gt, ref = self._latest.get(self._gt_name), self._latest.get(self._ref_name)
        if gt is None or ref is None:
            return None
        p = deserialize_message(gt, msgs.message_class("gt_odom")).pose.pose.position
        r = deserialize_message(ref, msgs.message_class("reference")).points[0].transforms[0].translation
        err = ((p.x - r.x) ** 2 + (p.y - r.y) ** 2 + (p.z - r.z) ** 2) ** 0.5
        self.max_error = max(self.max_error, err)
        return err

    def counts(self) -> dict[str, int]:
        """Topic -> messages written."""
        return {name: st.count for name, st in self.stats.items()}


FREE_AHEAD = 0.1
"""Free-running: how far a controller's stamp may lie ahead of the plant's newest ground truth the
recorder holds and still be the controller's (it computes on a measured state of a step the plant
has published), s."""

PLAUSIBLE_MAGNITUDE = 1.0e6
"""Largest magnitude of a number in a plausible message of a topic no node reads (imu, baro, gps,
mocap, rotor speeds, disturbance, wrench, adaptation estimates): Pa, m, rad/s, N, N m; a flight's
first message is far inside it."""


def plausible(key: str, data: bytes) -> bool:
    """Whether ``data`` is a plausible message of contract topic ``key``: the node-side rules
    (quad_common.validate, every field) where a node reads the topic; otherwise it deserializes and
    every number in it is finite and within :data:`PLAUSIBLE_MAGNITUDE`."""
    from quad_common import cdr
    from quad_common.validate import FIELDS, Limits, check

    if key in FIELDS:
        try:
            value, frame_id = cdr.decode_with_frame(key, data)
        except cdr.CdrDecodeError:
            return False
        return check(key, value, frame_id, Limits(), None) is None
    from rclpy.serialization import deserialize_message

    try:
        msg = deserialize_message(data, msgs.message_class(key))
    except Exception:  # rclpy raises its own errors for bytes that are not the type
        return False
    return all(math.isfinite(x) and abs(x) <= PLAUSIBLE_MAGNITUDE for x in _numbers(msg))


def _numbers(msg: Any) -> list[float]:
    """Every float of a message, nested messages and arrays included."""
    out: list[float] = []
    stack = [msg]
    while stack:
        m = stack.pop()
        for field in m.get_fields_and_field_types():
            v = getattr(m, field)
            if isinstance(v, float):
                out.append(v)
            elif hasattr(v, "get_fields_and_field_types"):
                stack.append(v)
            elif isinstance(v, (list, tuple)) or hasattr(v, "tolist"):
                for item in v.tolist() if hasattr(v, "tolist") else v:
                    if isinstance(item, float):
                        out.append(item)
                    elif hasattr(item, "get_fields_and_field_types"):
                        stack.append(item)
    return out


_LEFT_OUT = {
    Arrival.PAST: "stamp in the past",
    Arrival.AHEAD: "stamp ahead of its sequence",
    Arrival.REPEATED: "stamp repeated",
    Arrival.CONFLICT: "conflicting message",
}


def main(args: list[str] | None = None) -> int:
    """``ros2 run quadsim recorder --ros-args -p bag:=PATH [-p scenario:=NAME_OR_FILE]
    [-p overwrite:=true] [-r __ns:=/quad]``: record the contract topics until Ctrl-C, then close the
    bag (no stamp check: the schedule is not known here). With ``scenario`` the bag stores it, as
    the launcher's bags do."""
    import rclpy
    from rclpy.executors import ExternalShutdownException

    from quad_ros.rosnode import init, make_executor, spin_nodes

    init(args)
    probe = rclpy.create_node("recorder_args", namespace="quad")
    bag = probe.declare_parameter("bag", "").value
    overwrite = probe.declare_parameter("overwrite", False).value
    scenario_name = probe.declare_parameter("scenario", "").value
    ns = probe.get_namespace()
    probe.destroy_node()
    if not bag:
        print("error: bag: give the bag directory with -p bag:=PATH", flush=True)
        rclpy.try_shutdown()
        return 2
    try:
        if scenario_name:  # the bag then says what flew, as the launcher's do (quadsim analyze, info)
            from quadsim.sim.record import open_bag
            from quadsim.sim.scenario import load_scenario

            writer = open_bag(bag, load_scenario(scenario_name), mode="recorder", overwrite=overwrite)
        else:
            writer = BagWriter(bag, overwrite=overwrite, custom_data={"quadsim.mode": "recorder"})
    except (OSError, ValueError) as exc:
        print(f"error: bag: {exc}", flush=True)
        rclpy.try_shutdown()
        return 2
    node = Recorder(writer, namespace=ns, ack_every=50)
    executor = make_executor()
    executor.add_node(node)
    try:
        # Not EventsExecutor.spin(): it busy-waits here without serving the node.
        spin_nodes([node], executor, lambda: False)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.finish()
        writer.close()
        node.destroy_node()
        rclpy.try_shutdown()
        print(f"bag: {writer.path} ({sum(node.counts().values())} messages)", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
