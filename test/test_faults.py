"""Invalid input messages: every node drops them, counts them by topic and reason, and reports them
on /diagnostics; the flight does not change (in the manner of PX4's setpoint-validity tests).

- Node level, without spinning (the raw subscription callbacks are fed CDR bytes by hand): a step
  whose only message of an input was invalid is computed at once with the previous value, as the
  core computes it with that value; messages with an unsound stamp are not taken as progress;
  diagnostics levels; the report reaches /diagnostics, also once at destruction.
- Graph level: ``hover`` in lockstep in one process (``quadsim.graph.launch.run_graph(mode="single")``)
  where the reference node, the sensors node and the position controller are subclasses that
  publish, after each of many clean messages, a corrupted copy on the same publisher: every
  numeric field of ``odom``, ``reference``, ``attitude_setpoint`` and ``thrust_setpoint`` set to
  NaN, +inf and an out-of-range value in turn, plus a stamp behind, a stamp ahead, a wrong frame
  and bytes that do not decode. The bag equals the direct loop's byte for byte, every copy is
  counted by each node that reads the topic, and /diagnostics shows the counts.
"""

from __future__ import annotations

import math
import time
from collections import Counter, defaultdict
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.context import Context
from rclpy.parameter import Parameter

from quad_attitude_ctrl.attitude_ctrl_node import AttitudeCtrlNode
from quad_attitude_ctrl.config import AttitudeCtrlConfig
from quad_common import cdr
from quad_common.topics import by_key, resolve
from quad_common.validate import FIELDS, Reason
from quad_common.wire import AttitudeSetpoint, Odom, ThrustSetpoint
from quad_dynamics.core import Status
from quad_dynamics.dynamics_node import DynamicsNode
from quad_position_ctrl.config import PositionCtrlConfig
from quad_position_ctrl.position_ctrl_node import PositionCtrlNode
from quad_reference.reference_node import ReferenceNode
from quad_ros import rosnode
from quad_ros.rosnode import make_executor
from quad_sensors.sensors_node import SensorsNode
from quadsim.bags.reader import BagReader
from quadsim.bags.rosmsg import deserialize

NS = 1_000_000_000
MS = 1_000_000


def _payloads(bag: Path) -> dict[str, list[tuple[int, bytes]]]:
    out: dict[str, list[tuple[int, bytes]]] = defaultdict(list)
    with BagReader(bag) as reader:
        for topic, _type, stamp, data in reader.messages():
            out[topic].append((stamp, bytes(data)))
    return {t: sorted(v) for t, v in out.items()}


def _wrong_frame(key: str, data: bytes) -> bytes:
    """The message with its header frame id replaced by another of the same length."""
    frame = by_key(key).frame_id.encode()
    other = {b"world": b"earth", b"base_link": b"base_lonk"}[frame]
    old = len(frame + b"\0").to_bytes(4, "little") + frame + b"\0"
    new = len(other + b"\0").to_bytes(4, "little") + other + b"\0"
    assert data.count(old) == 1
    return data.replace(old, new)


def _put(value: Any, name: str, index: int | None, x: float) -> Any:
    if index is None:
        return value._replace(**{name: x})
    comps = list(getattr(value, name))
    comps[index] = x
    return value._replace(**{name: tuple(comps)})


_OUT = {
    "position": (2.0e4,) * 3,
    "quaternion": (2.0,) * 4,
    "speed": (1.0e3,) * 3,
    "body_rate": (1.0e3,) * 3,
    "acceleration": (1.0e5,) * 3,
    "yaw_rate": (1.0e3,),
    "yaw_acceleration": (1.0e6,),
    "euler": (2.0, -2.0, 4.0),
    "thrust": (-1.0,),
}
"""An out-of-range value per rule and component."""

Corrupt = Callable[[Any], bytes]


def corruptions(key: str) -> list[tuple[Corrupt, Reason, str | None]]:
    """Every numeric field of ``key`` (each component) at NaN, +inf and out of range, then a stamp
    1 ns behind the newest, a stamp 2 s ahead (off the producer's sequence), a wrong frame and bytes
    that do not decode; with
    the field corrupted (None: the whole message)."""
    enc = cdr.ENCODE[key]
    cases: list[tuple[Corrupt, Reason, str | None]] = []
    for name, rule in FIELDS[key]:
        outs = _OUT[rule]
        indices: list[int | None] = (
            list(range(len(outs))) if rule not in ("yaw_rate", "yaw_acceleration", "thrust") else [None]
        )
        for i, out in zip(indices, outs, strict=True):
            bad_range = Reason.QUATERNION_NORM if rule == "quaternion" else Reason.OUT_OF_RANGE
            for x, reason in ((math.nan, Reason.NOT_FINITE), (math.inf, Reason.NOT_FINITE), (out, bad_range)):
                cases.append((lambda w, n=name, i=i, x=x: enc(_put(w, n, i, x)), reason, name))
    cases += [
        # off the stamp grid by 1 ns: no clean message has the same bytes
        (lambda w: enc(w._replace(stamp_ns=w.stamp_ns - 1)), Reason.STAMP_PAST, None),
        (lambda w: enc(w._replace(stamp_ns=w.stamp_ns + 2 * NS + 1)), Reason.STAMP_AHEAD, None),
        (lambda w: _wrong_frame(key, enc(w)), Reason.WRONG_FRAME, None),
        (lambda w: enc(w)[:20], Reason.DOES_NOT_DECODE, None),
    ]
    return cases


# --- node level: callbacks fed by hand ------------------------------------------------------


@pytest.fixture()
def ctx() -> Iterator[Context]:
    c = Context()
    rclpy.init(context=c, domain_id=78)
    yield c
    c.try_shutdown()


def _feeders(node: rosnode.GraphNode) -> dict[str, Callable[[bytes], None]]:
    """Contract key -> the node's raw subscription callback of that topic."""
    keys = {resolve(by_key(k).name): k for k in FIELDS}
    return {keys[s.topic_name]: s.callback for s in node.subscriptions if s.topic_name in keys}


def _odom(k: int) -> Odom:
    c, s = math.cos(0.01 * k), math.sin(0.01 * k)
    return Odom(k * MS, (0.01 * k, 0.0, 1.0), (c, 0.0, 0.0, s), (0.1, 0.0, 0.0), (0.0, 0.02, 0.01 * k))


def _values(status: DiagnosticStatus) -> dict[str, str]:
    return {kv.key: kv.value for kv in status.values}


def test_a_step_whose_only_message_was_invalid_runs_at_once_with_the_held_value(ctx: Context) -> None:
    node = AttitudeCtrlNode(
        context=ctx,
        parameter_overrides=[
            Parameter("lockstep_timeout", value=600.0),
            Parameter("wait_for_readers", value=False),  # nothing subscribes here: compute at once
        ],
    )
    try:
        published: list[tuple[str, Any]] = []
        node.publish = lambda key, value: published.append((key, value))  # type: ignore[method-assign]
        feed = _feeders(node)
        assert set(feed) == {"odom", "attitude_sp", "thrust_sp"}
        att0, att10 = AttitudeSetpoint(0, (0.05, -0.02, 0.1)), AttitudeSetpoint(10 * MS, (0.1, 0.0, 0.2))
        thrust0 = ThrustSetpoint(0, 50.0)
        for key, value in (("odom", _odom(0)), ("attitude_sp", att0), ("thrust_sp", thrust0)):
            feed[key](cdr.ENCODE[key](value))
        for k in (3, 6, 9):
            feed["odom"](cdr.ENCODE["odom"](_odom(k)))
        feed["attitude_sp"](cdr.ENCODE["attitude_sp"](att10))
        assert node.gate.next_k == 10 and node.gate.waiting_for() == ("thrust_sp",)
        # thrust_setpoint of step 10: NaN, its only message. The step runs now (no timeout).
        feed["thrust_sp"](cdr.ENCODE["thrust_sp"](ThrustSetpoint(10 * MS, math.nan)))
        assert node.timeouts == 0 and node.gate.forced == 0
        assert node.gate.next_k == 12  # steps 10 and 11 (odom 9 held) computed
        assert node.rejected == {"thrust_setpoint": {Reason.NOT_FINITE: 1}}
        # What the core computes with the previous thrust held at steps 10 and 11.
        core = AttitudeCtrlConfig().make_controller()
        expected = []
        for k in range(12):
            odom = _odom(k - k % 3)
            att = att0 if k < 10 else att10
            expected.append(core.update(k * MS, odom, att, thrust0).motor)
        motors = [v for key, v in published if key == "motor_cmd"]
        assert motors == expected
        other = AttitudeCtrlConfig().make_controller()
        for k in range(10):
            other.update(k * MS, _odom(k - k % 3), att0, thrust0)
        assert other.update(10 * MS, _odom(9), att10, ThrustSetpoint(10 * MS, 60.0)).motor != expected[10]

        # Stamps off the producer's sequence say nothing about progress: step 12 still waits for
        # odom 12.
        feed["odom"](cdr.ENCODE["odom"](_odom(12)._replace(stamp_ns=12 * MS + 2 * NS)))
        feed["odom"](cdr.ENCODE["odom"](_odom(6)))
        feed["odom"](b"\x00\x01\x00\x00garbage")
        assert node.gate.next_k == 12 and node.gate.waiting_for() == ("odom",)
        assert node.rejected["odom"] == {
            Reason.STAMP_AHEAD: 1,
            Reason.STAMP_PAST: 1,
            Reason.DOES_NOT_DECODE: 1,
        }
        # A wrong frame with a sound stamp is progress: steps 12..14 run with odom 9 held.
        feed["odom"](_wrong_frame("odom", cdr.ENCODE["odom"](_odom(12))))
        assert node.gate.next_k == 15 and node.rejected["odom"][Reason.WRONG_FRAME] == 1
        expected += [core.update(k * MS, _odom(9), att10, thrust0).motor for k in (12, 13, 14)]
        assert [v for key, v in published if key == "motor_cmd"] == expected

        st = node.diagnostic_status()
        values = _values(st)
        assert (st.name, st.hardware_id, st.level) == (
            "/quad/attitude_ctrl_node",
            "quadsim",
            DiagnosticStatus.WARN,
        )
        assert values["steps computed"] == "15" and values["lockstep timeouts"] == "0"
        assert values["rejected messages"] == "5"
        assert values["rejected thrust_setpoint: not finite"] == "1"
        assert values["rejected odom: wrong frame"] == "1"
        assert values["rejected odom: does not decode"] == "1"
        assert values["last step time"] == "0.014000000"
        assert values["mixer saturations"] == str(node.saturations)
        assert node.diagnostic_status().level == DiagnosticStatus.OK  # nothing new since
    finally:
        node.destroy_node()


def test_an_input_with_only_invalid_messages_makes_the_level_error(
    ctx: Context, monkeypatch: pytest.MonkeyPatch
) -> None:
    node = PositionCtrlNode(context=ctx)
    try:
        feed = _feeders(node)
        n = PositionCtrlConfig().odom_decimation  # the producer's period, steps
        feed["odom"](cdr.ENCODE["odom"](_odom(0)))
        assert node.diagnostic_status().level == DiagnosticStatus.OK
        # From the producer's next stamp on, only invalid messages:
        feed["odom"](cdr.ENCODE["odom"](_odom(n)._replace(position=(math.inf, 0.0, 0.0))))
        st = node.diagnostic_status()
        assert st.level == DiagnosticStatus.WARN  # within rosnode.STARVED_AFTER = 1 s of wall time
        monkeypatch.setattr(rosnode, "STARVED_AFTER", -1.0)  # "more than 1 s" has passed
        st = node.diagnostic_status()
        assert st.level == DiagnosticStatus.ERROR and st.message.startswith("odom: only invalid messages")
        feed["odom"](cdr.ENCODE["odom"](_odom(2 * n)))  # a valid one: no longer starved
        assert node.diagnostic_status().level == DiagnosticStatus.OK
        assert _values(node.diagnostic_status())["tilt clamps"] == "0"
    finally:
        node.destroy_node()


def test_the_dynamics_leaving_its_envelope_is_an_error(ctx: Context) -> None:
    node = DynamicsNode(context=ctx, parameter_overrides=[Parameter("duration", value=1.0)])
    try:
        assert node.diagnostic_status().level == DiagnosticStatus.OK
        assert _values(node.diagnostic_status())["status"] == "running"
        node.status = Status.OVERSPEED
        st = node.diagnostic_status()
        assert (st.level, st.message) == (DiagnosticStatus.ERROR, "left the envelope: over-speed")
        node.status = Status.COMPLETED
        assert node.diagnostic_status().level == DiagnosticStatus.OK
        assert node.limits.max_rotor_speed == 20.0 * 1500.0  # the plant's rotors with the margin
    finally:
        node.destroy_node()


def test_reports_reach_diagnostics_and_a_last_one_is_sent_at_destruction(ctx: Context) -> None:
    node = ReferenceNode(context=ctx)
    listener = rclpy.create_node("listener", context=ctx)
    got: list[DiagnosticArray] = []
    listener.create_subscription(DiagnosticArray, "/diagnostics", got.append, 10)
    executor = make_executor(context=ctx)
    executor.add_node(listener)

    def spin_until(n: int) -> None:
        deadline = time.monotonic() + 20.0
        while len(got) < n:
            assert time.monotonic() < deadline, "no /diagnostics report"
            executor.spin_once(timeout_sec=0.05)

    destroyed = False
    try:
        node.publish_diagnostics()
        spin_until(1)
        (st,) = got[0].status
        assert (st.name, st.hardware_id, st.level) == ("/quad/reference_node", "quadsim", DiagnosticStatus.OK)
        assert _values(st)["rejected messages"] == "0"
        feed = _feeders(node)
        feed["clock"](cdr.ENCODE["clock"](5 * NS))  # 5 s ahead of the producer's first (0): dropped
        node.destroy_node()
        destroyed = True
        spin_until(2)
        (st,) = got[1].status
        assert st.level == DiagnosticStatus.WARN
        assert _values(st)["rejected /clock: stamp ahead of its sequence"] == "1"
    finally:
        executor.remove_node(listener)
        listener.destroy_node()
        if not destroyed:
            node.destroy_node()


# --- graph level: a hover with corrupted copies on every controller input ---------------------

DURATION = 3.0
START_NS = 100 * MS
"""Injections start at 0.1 s (after lift-off) and run until every case was sent twice."""
ROUNDS = 2
PERIOD = 0.05
"""diagnostics_period of the nodes in this test, s of wall time."""


class _Harness:
    def __init__(self) -> None:
        self.injected: Counter[bytes] = Counter()
        self.seen: Counter[bytes] = Counter()
        self.sent: dict[str, Counter[Reason]] = defaultdict(Counter)
        self.sent_attitude: dict[str, Counter[Reason]] = defaultdict(Counter)
        """What the attitude loop reads of those: odom's orientation and body rates only."""
        self.recorded_injected: Counter[str] = Counter()
        self.last_injection_ns = 0
        self.nodes: dict[str, rosnode.GraphNode] = {}
        self.reports: list[tuple[str, int, dict[str, str]]] = []


def _classes(h: _Harness) -> dict[str, type]:
    override = [Parameter("diagnostics_period", value=PERIOD)]

    def on_report(msg: DiagnosticArray) -> None:
        for st in msg.status:
            h.reports.append((st.name, st.level[0], _values(st)))

    def injecting(base: type, keys: tuple[str, ...], listen: bool = False) -> type:
        class Injecting(base):  # type: ignore[misc, valid-type]
            def __init__(self, **kw: Any) -> None:
                super().__init__(parameter_overrides=override, **kw)
                h.nodes[self.get_name()] = self
                self._cases = {k: corruptions(k) * ROUNDS for k in keys}
                if listen:  # the test's ear on /diagnostics
                    self.create_subscription(DiagnosticArray, "/diagnostics", on_report, 100)

            def publish(self, key: str, value: Any) -> None:
                super().publish(key, value)
                cases = self._cases.get(key)
                if cases and value.stamp_ns >= START_NS:
                    make, reason, field = cases.pop(0)
                    raw = make(value)
                    h.injected[raw] += 1
                    h.sent[by_key(key).name][reason] += 1
                    if key != "odom" or field not in ("position", "linear_velocity"):
                        h.sent_attitude[by_key(key).name][reason] += 1
                    h.last_injection_ns = max(h.last_injection_ns, value.stamp_ns)
                    self._pubs[key].publish(raw)  # the same publisher: after the clean one

        return Injecting

    def watched(base: type) -> type:
        class Watched(base):  # type: ignore[misc, valid-type]
            def __init__(self, **kw: Any) -> None:
                super().__init__(parameter_overrides=override, **kw)
                h.nodes[self.get_name()] = self

        return Watched

    return {
        "dynamics_node": watched(DynamicsNode),
        "sensors_node": injecting(SensorsNode, ("odom",), listen=True),
        "reference_node": injecting(ReferenceNode, ("reference",)),
        "position_ctrl_node": injecting(PositionCtrlNode, ("attitude_sp", "thrust_sp")),
        "attitude_ctrl_node": watched(AttitudeCtrlNode),
    }


@pytest.fixture(scope="module")
def faulted(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    from quadsim.graph import recorder as recorder_module
    from quadsim.graph.launch import run_graph
    from quadsim.sim.flight import fly
    from quadsim.sim.record import BagSink, open_bag
    from quadsim.sim.scenario import load_scenario

    root = tmp_path_factory.mktemp("faults")
    scenario = load_scenario("hover", duration=DURATION)
    with BagSink(root / "direct", scenario) as sink:
        fly(scenario, sink)
    h = _Harness()
    base = recorder_module.Recorder

    class FilteringRecorder(base):  # type: ignore[misc, valid-type]
        """The recorder keeps the flight: it sees the corrupted copies (counted), and leaves them
        out of the bag and of its stamp-grid accounting."""

        def _handler(self, name: str, *args: Any) -> Callable[[bytes], None]:
            inner = super()._handler(name, *args)

            def on_message(data: bytes) -> None:
                raw = bytes(data)
                if h.injected[raw] > h.seen[raw]:
                    h.seen[raw] += 1
                    h.recorded_injected[name] += 1
                    return
                inner(data)

            return on_message

    mp = pytest.MonkeyPatch()
    mp.setattr(recorder_module, "Recorder", FilteringRecorder)
    try:
        writer = open_bag(root / "single", scenario, mode="single")
        try:
            run = run_graph(scenario, writer, mode="single", classes=_classes(h))
        finally:
            writer.close()
    finally:
        mp.undo()
    return {"run": run, "h": h, "direct": root / "direct", "single": root / "single"}


def test_the_flight_equals_the_clean_run_message_for_message(faulted: dict[str, Any]) -> None:
    run, h = faulted["run"], faulted["h"]
    assert (run.exit_code, run.status, run.timeouts, run.missing) == (0, "completed", 0, {})
    assert _payloads(faulted["single"]) == _payloads(faulted["direct"])
    # The corrupted copies really went over DDS: the recorder saw each one.
    assert h.recorded_injected == Counter({resolve(t): sum(c.values()) for t, c in h.sent.items()})
    assert sum(h.injected.values()) == ROUNDS * sum(len(corruptions(k)) for k in FIELDS if k in (
        "odom", "reference", "attitude_sp", "thrust_sp"))  # fmt: skip
    assert START_NS < h.last_injection_ns < 0.5 * DURATION * NS


def test_the_vehicle_stays_within_0_2_m_of_its_setpoint(faulted: dict[str, Any]) -> None:
    truth, ref = {}, {}
    with BagReader(faulted["single"]) as reader:
        for topic, ty, stamp, data in reader.messages({"/quad/ground_truth/odom", "/quad/reference"}):
            m = deserialize(ty, data)
            if topic == "/quad/reference":
                p = m.points[0].transforms[0].translation
                ref[stamp] = (p.x, p.y, p.z)
            else:
                p = m.pose.pose.position
                truth[stamp] = (p.x, p.y, p.z)
    assert len(ref) == round(DURATION * 100)
    err = max(math.dist(truth[s], r) for s, r in ref.items())
    assert err < 0.2
    assert ref[max(ref)] == (0.0, 0.0, 1.0) and math.dist(truth[max(ref)], (0.0, 0.0, 1.0)) < 0.05


def test_every_injected_message_is_counted_by_each_node_that_reads_the_topic(faulted: dict[str, Any]) -> None:
    h = faulted["h"]
    sent = {topic: dict(c) for topic, c in h.sent.items()}
    assert set(sent) == {"odom", "reference", "attitude_setpoint", "thrust_setpoint"}
    assert sent["odom"] == {
        Reason.NOT_FINITE: ROUNDS * 2 * 13,
        Reason.OUT_OF_RANGE: ROUNDS * 9,
        Reason.QUATERNION_NORM: ROUNDS * 4,
        Reason.STAMP_PAST: ROUNDS,
        Reason.STAMP_AHEAD: ROUNDS,
        Reason.WRONG_FRAME: ROUNDS,
        Reason.DOES_NOT_DECODE: ROUNDS,
    }
    nodes = h.nodes
    reads = {
        "position_ctrl_node": ("odom", "reference"),
        "attitude_ctrl_node": ("odom", "attitude_setpoint", "thrust_setpoint"),
        "sensors_node": (),
        "reference_node": (),
        "dynamics_node": (),
    }
    # the attitude loop reads odom's orientation and body rates only (check odom_attitude): it
    # counts none of the position and linear velocity corruptions (2 fields x 3 components x 3 values)
    att = {topic: dict(c) for topic, c in h.sent_attitude.items()}
    assert sum(sent["odom"].values()) - sum(att["odom"].values()) == ROUNDS * 3 * 6
    for name, topics in reads.items():
        counted = att if name == "attitude_ctrl_node" else sent
        assert nodes[name].rejected == {t: counted[t] for t in topics}, name
        assert nodes[name].timeouts == 0


def test_diagnostics_shows_the_counts(faulted: dict[str, Any]) -> None:
    h = faulted["h"]
    sent = h.sent
    after = h.last_injection_ns * 1e-9 + 0.05
    by_node: dict[str, list[tuple[int, dict[str, str]]]] = defaultdict(list)
    for name, level, values in h.reports:
        by_node[name].append((level, values))
    assert set(by_node) == {f"/quad/{n}" for n in h.nodes}
    for name, reports in by_node.items():
        node = h.nodes[name.rsplit("/", 1)[1]]
        levels = {level for level, _ in reports}
        late = [values for _, values in reports if float(values["last step time"]) > after]
        assert late, f"{name}: no report after the injections ({len(reports)} reports)"
        final = late[-1]
        expected = {
            f"rejected {topic}: {reason.value}": str(n)
            for topic, c in node.rejected.items()
            for reason, n in c.items()
        }
        assert {k: v for k, v in final.items() if k.startswith("rejected ") and ":" in k} == expected
        assert final["rejected messages"] == str(sum(sum(c.values()) for c in node.rejected.values()))
        if node.rejected:
            assert DiagnosticStatus.WARN[0] in levels  # a report saw the counts grow
            assert {t for t in node.rejected} <= set(sent)
        else:
            assert levels == {DiagnosticStatus.OK[0]}, name
        assert DiagnosticStatus.ERROR[0] not in levels, name  # a clean message followed each copy
    assert by_node["/quad/dynamics_node"][-1][1]["status"] == "running"
    assert "mixer saturations" in by_node["/quad/attitude_ctrl_node"][-1][1]
    assert "tilt clamps" in by_node["/quad/position_ctrl_node"][-1][1]
