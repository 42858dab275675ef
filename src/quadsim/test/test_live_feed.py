"""quadsim.live.feed: what reaches a live viewer, with a recording outlet instead of a socket."""

from __future__ import annotations

import pytest
from rclpy.serialization import serialize_message

from quad_common import cdr
from quad_common.vehicle import VehicleParams
from quad_common.wire import AttitudeSetpoint, Odom, RotorSpeeds
from quad_ros import msgs
from quadsim.bags.reader import BagReader
from quadsim.bags.writer import BagWriter
from quadsim.live.feed import ATTITUDE_TOPIC, MAX_SCENE_HZ, LiveFeed, LiveSink, TappedWriter
from quadsim.live.scene import SCENE_PERIOD_NS, Scene, VehicleShape
from quadsim.live.server import contract_fixers
from quadsim.sim.record import CONTRACT_QOS_PROFILE

ODOM, ROTORS, SETPOINT = (
    "/quad/ground_truth/odom",
    "/quad/ground_truth/rotor_speeds",
    "/quad/attitude_setpoint",
)


class Outlet:
    def __init__(self, subscribed=()) -> None:
        self.subscribed = frozenset(subscribed)
        self.raws: list[tuple[str, int, bytes]] = []
        self.scenes = []
        self.times: list[int] = []
        self.restarts = 0
        self.resend = False

    def raw(self, topic, stamp_ns, data) -> None:
        self.raws.append((topic, stamp_ns, bytes(data)))

    def scene(self, update, attitude_cdr) -> None:
        self.scenes.append((update, attitude_cdr))

    def time(self, stamp_ns) -> None:
        self.times.append(stamp_ns)

    def restart(self) -> None:
        self.restarts += 1

    def take_resend(self) -> bool:
        r, self.resend = self.resend, False
        return r


class Clock:
    """A wall clock the test moves: ``rtf`` simulated seconds per wall second."""

    def __init__(self, rtf: float = 1.0) -> None:
        self.rtf = rtf
        self.sim_ns = 0

    def __call__(self) -> float:
        return self.sim_ns * 1e-9 / self.rtf


def odom_bytes(stamp_ns: int, z: float) -> bytes:
    return cdr.ENCODE["gt_odom"](
        Odom(stamp_ns, (0.0, 0.0, z), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    )


def fly(feed: LiveFeed, clock: Clock, seconds: float, t0_ns: int = 0) -> None:
    """The plant's topics at 1 kHz: ground truth climbing at 1 m/s, rotors, a setpoint at 100 Hz."""
    for k in range(round(seconds * 1000)):
        t = t0_ns + k * 1_000_000
        clock.sim_ns = t
        feed(ODOM, t, odom_bytes(t, t * 1e-9))
        feed(ROTORS, t, cdr.ENCODE["gt_rotors"](RotorSpeeds(t, (400.0, 410.0, 420.0, 430.0))))
        if k % 10 == 0:
            feed(SETPOINT, t, cdr.ENCODE["attitude_sp"](AttitudeSetpoint(t, (0.01, 0.02, 0.0))))


def new_feed(outlet: Outlet, clock: Clock, **kw) -> LiveFeed:
    return LiveFeed(Scene(VehicleShape(VehicleParams())), outlet, clock=clock, **kw)


def test_without_a_subscriber_nothing_is_sent_but_the_trail_is_kept_for_a_late_viewer() -> None:
    outlet, clock = Outlet(), Clock()
    feed = new_feed(outlet, clock)
    fly(feed, clock, 1.0)
    assert outlet.raws == [] and outlet.scenes == [] and outlet.times == []
    outlet.subscribed = frozenset({"/foxglove/scene"})
    outlet.resend = True  # what the server says when a viewer subscribes to the scene
    fly(feed, clock, 0.05, t0_ns=1_000_000_000)
    update = outlet.scenes[0][0]
    (trail,) = [e for e in update.entities if e.id == "trail/0"]
    zs = [p[2] for p in trail.lines[0].points]
    assert zs[:3] == pytest.approx([0.0, 0.05, 0.1]) and zs[-1] == pytest.approx(1.0)  # the whole flight


def test_raw_messages_go_out_at_the_capped_rate_on_the_stamp_grid_or_all_with_rate_0() -> None:
    outlet, clock = Outlet({ODOM}), Clock()
    fly(new_feed(outlet, clock, max_rate_hz=100.0), clock, 0.5)
    assert [t for topic, t, _ in outlet.raws] == [k * 10_000_000 for k in range(50)]
    assert {topic for topic, _, _ in outlet.raws} == {ODOM}  # only what was subscribed to
    outlet, clock = Outlet({ODOM}), Clock()
    fly(new_feed(outlet, clock, max_rate_hz=0.0), clock, 0.5)
    assert len(outlet.raws) == 500


def test_faster_than_real_time_the_wall_clock_caps_raw_messages_and_scene_updates() -> None:
    outlet, clock = Outlet({ODOM, "/foxglove/scene"}), Clock(rtf=40.0)
    fly(new_feed(outlet, clock, max_rate_hz=100.0), clock, 4.0)  # 0.1 s of wall time
    # At most twice the cap per wall second for raw topics, MAX_SCENE_HZ for the scene.
    assert len(outlet.raws) <= 2 * 100 * 0.1 + 1
    assert 1 <= len(outlet.scenes) <= MAX_SCENE_HZ * 0.1 + 1


def test_forwarded_bytes_are_the_bytes_the_bag_holds(tmp_path) -> None:
    msg = msgs.new_message("gt_rotors")
    msg.velocity = [1.0, 2.0, 3.0, 4.0]
    raw = serialize_message(msg)  # rclpy's bytes: trailing bytes past the payload (schemas docstring)
    outlet = Outlet({ROTORS})
    feed = new_feed(outlet, Clock(), fixers=contract_fixers())
    feed(ROTORS, 0, raw)
    with BagWriter(tmp_path / "bag") as writer:
        writer.add_topic(ROTORS, "sensor_msgs/msg/JointState", CONTRACT_QOS_PROFILE)
        writer.write(ROTORS, 0, raw)
    with BagReader(tmp_path / "bag") as reader:
        ((_, _, _, in_bag),) = list(reader.messages())
    assert len(raw) > len(in_bag)
    assert outlet.raws == [(ROTORS, 0, bytes(in_bag))]


def test_scene_updates_and_the_server_time_come_every_30_ms_of_simulation_time() -> None:
    outlet, clock = Outlet({"/foxglove/scene", ATTITUDE_TOPIC}), Clock()
    fly(new_feed(outlet, clock), clock, 0.3)
    stamps = [u.stamp_ns for u, _ in outlet.scenes]
    assert stamps == [k * SCENE_PERIOD_NS for k in range(10)]
    assert outlet.times == stamps  # the server time, from the stamps, at the same moments
    update, attitude = outlet.scenes[-1]
    # Once everything was sent, the rotors (and the trail as it grows): the rest moves by its frame.
    assert all(e.id in ("rotors", "trail/0") for u, _ in outlet.scenes[1:] for e in u.entities)
    assert {t.child for t in update.transforms} == {"base_link", "setpoint"}
    sent = {e.id for u, _ in outlet.scenes for e in u.entities}
    assert {"vehicle", "setpoint", "trail/0"} <= sent  # once, and when it grew
    assert cdr.DECODE["attitude_sp"](attitude) == AttitudeSetpoint(update.stamp_ns, update.attitude)
    assert len(update.entities[0].arrows) == 1  # the rotor speeds reached the scene


def test_time_going_back_starts_the_scene_again() -> None:
    outlet, clock = Outlet({"/foxglove/scene"}), Clock()
    feed = new_feed(outlet, clock)
    fly(feed, clock, 0.3)
    before = len(outlet.scenes)
    fly(feed, clock, 0.1)  # play --loop: from the start again
    assert outlet.restarts == 1
    trails = [e for u, _ in outlet.scenes[before:] for e in u.entities if e.id == "trail/0"]
    assert outlet.scenes[before][0].stamp_ns == 0
    assert len(trails[-1].lines[0].points) == 2  # 0 and 50 ms: the first loop's trail is gone


def test_a_message_that_does_not_decode_is_counted_not_drawn() -> None:
    outlet, clock = Outlet({"/foxglove/scene", ROTORS}), Clock()
    feed = new_feed(outlet, clock, fixers=contract_fixers())
    feed(ODOM, 0, b"\x00\x01\x00\x00" + bytes(20))
    feed(ROTORS, 0, b"\x00\x01\x00\x00\x01")
    assert feed.rejected == {ODOM: 1, ROTORS: 1}
    assert outlet.scenes == [] and outlet.raws == []


class Writer:
    def __init__(self, fail: bool = False) -> None:
        self.written = []
        self.fail = fail
        self.path = "somewhere"

    def write(self, topic, stamp_ns, message, *, exact=False) -> None:
        if self.fail:
            raise OSError("disk full")
        self.written.append((topic, stamp_ns, message, exact))


def test_the_tapped_writer_writes_first_and_a_failing_tap_never_reaches_the_recorder(capsys) -> None:
    seen = []
    w = Writer()
    tapped = TappedWriter(w, lambda *m: seen.append(m))
    tapped.write("/a", 5, b"xyz", exact=True)
    assert w.written == [("/a", 5, b"xyz", True)] and seen == [("/a", 5, b"xyz")]
    assert tapped.path == "somewhere"  # everything else is the writer's

    def broken(*m):
        raise RuntimeError("boom")

    tapped = TappedWriter(w, broken)
    tapped.write("/a", 6, b"x")
    tapped.write("/a", 7, b"x")
    assert tapped.tap_errors == 2 and len(w.written) == 3
    assert capsys.readouterr().err.count("boom") == 1  # said once
    failing = TappedWriter(Writer(fail=True), lambda *m: seen.append(m))
    with pytest.raises(OSError):
        failing.write("/a", 8, b"x")
    assert seen[-1][1] == 5  # a message the bag did not take is not shown


def test_the_direct_loop_sink_hands_the_bytes_a_node_publishes() -> None:
    got = []
    LiveSink(lambda *m: got.append(m)).write("attitude_sp", 3, AttitudeSetpoint(3, (0.1, 0.2, 0.3)))
    assert got == [(SETPOINT, 3, cdr.ENCODE["attitude_sp"](AttitudeSetpoint(3, (0.1, 0.2, 0.3))))]
