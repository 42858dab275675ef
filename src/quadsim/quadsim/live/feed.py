"""From the contract's CDR messages to what a live viewer is sent: the scene, and the raw messages.

:class:`LiveFeed` is called with every message of a flight, ``(topic, stamp ns, CDR bytes)``, in
roughly stamp order: by the launcher's recorder (through :class:`TappedWriter`, which sees each
message after it is in the bag), by the player, or by the ``quadsim view`` node. It does as
little as it can per message, because in processes mode it runs in the launcher's recorder
thread, beside ~8300 messages/s:

- a topic nobody subscribed to and the scene does not read costs one dictionary look-up;
- the scene's inputs are kept as raw bytes (newest only) and decoded with
  :mod:`quad_common.cdr` only at the scene's moments: ``ground_truth/odom`` every 10 ms of
  simulation time (the trail's and the scene's grid), the others when a scene update is built;
- the trail is kept whether or not a viewer is connected (a late viewer sees the whole flight);
  scene updates are built only while someone subscribes to a scene channel, every
  :data:`quadsim.live.scene.SCENE_PERIOD_NS` of simulation time and at most
  :data:`MAX_SCENE_HZ` per wall second (a run faster than real time is not sent faster); the
  server time goes out at the same moments while anyone subscribes to anything;
- a raw message goes out only on a channel someone subscribed to, as the bag holds it (the bag
  writer's CDR fixer: payload cut at its end, padding zeroed), at most ``max_rate_hz`` per topic
  (the first message of each 1/max_rate_hz slot of simulation time, and at most twice that many
  per wall second, for runs faster than real time; 0: every message).

Simulation time going back (``quadsim play --loop``, a new run on the domain ``quadsim view``
watches) starts the scene again. A message that does not decode is counted in
:attr:`LiveFeed.rejected` (by topic) and not drawn.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from typing import Any, Protocol

from quad_common.cdr import DECODE, ENCODE, CdrDecodeError
from quad_common.topics import CONTRACT, resolve
from quad_common.wire import AttitudeSetpoint
from quadsim.live.scene import SCENE_PERIOD_NS, Scene, Update

__all__ = [
    "ATTITUDE_TOPIC",
    "DEFAULT_MAX_RATE_HZ",
    "MAX_SCENE_HZ",
    "SCENE_TOPICS",
    "LiveFeed",
    "LiveSink",
    "Outlet",
    "TappedWriter",
]

SCENE_TOPIC = "/foxglove/scene"
TRANSFORMS_TOPIC = "/foxglove/transforms"
ATTITUDE_TOPIC = "/foxglove/attitude"
"""geometry_msgs/msg/Vector3Stamped, frame ``world``: the true attitude as ZYX Euler angles
(x = phi, y = theta, z = psi, rad), at the scene rate: the contract carries the attitude only as
a quaternion, the setpoint (``attitude_setpoint``) as these three angles."""
SCENE_TOPICS = (SCENE_TOPIC, TRANSFORMS_TOPIC, ATTITUDE_TOPIC)
DEFAULT_MAX_RATE_HZ = 50.0
"""Default cap on the raw messages forwarded per topic (see the module docstring)."""
MAX_SCENE_HZ = 45.0
"""Scene updates (and server time messages) per wall second at most."""
_POSE_GRID_NS = 10_000_000
"""ground_truth/odom is decoded on this grid of simulation time (divides the scene's 30 ms and
the trail's 50 ms)."""


class Outlet(Protocol):
    """Where a feed sends (the Foxglove server; a list in tests)."""

    subscribed: frozenset[str]
    """Topics someone subscribed to now (replaced, never mutated, when that changes)."""

    def raw(self, topic: str, stamp_ns: int, data: bytes) -> None: ...
    def scene(self, update: Update, attitude_cdr: bytes) -> None: ...
    def time(self, stamp_ns: int) -> None: ...
    def restart(self) -> None: ...
    def take_resend(self) -> bool:
        """True once after a viewer subscribed to the scene (it needs every entity again)."""
        ...


class LiveFeed:
    """Turns the messages of one vehicle (contract topics under ``namespace``) into live output.

    Args:
        scene: a fresh :class:`quadsim.live.scene.Scene` (the vehicle's shape, the planned path).
        outlet: where the output goes.
        fixers: topic -> the function giving the bytes the bag holds (identity when absent).
        max_rate_hz: cap on raw messages per topic (0: none).
        clock: wall clock, s (time.monotonic; replaced in tests).
    """

    def __init__(
        self,
        scene: Scene,
        outlet: Outlet,
        *,
        namespace: str = "/quad",
        fixers: Mapping[str, Callable[[bytes], bytes]] | None = None,
        max_rate_hz: float = DEFAULT_MAX_RATE_HZ,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if not max_rate_hz >= 0.0:
            raise ValueError(f"max_rate_hz must be >= 0, got {max_rate_hz!r}")
        self._fresh = lambda: Scene(scene.shape, scene.planned)
        self.scene = scene
        self.outlet = outlet
        self.clock = clock
        self.rejected: dict[str, int] = {}
        self._fixers = dict(fixers or {})
        self._slot_ns = round(1e9 / max_rate_hz) if max_rate_hz > 0 else 0
        self._wall_gap = 0.5 / max_rate_hz if max_rate_hz > 0 else 0.0
        self._last_slot: dict[str, int] = {}
        self._last_wall: dict[str, float] = {}
        name = {t.key: resolve(t.name, namespace) for t in CONTRACT}
        self._odom, self._rotors = name["gt_odom"], name["gt_rotors"]
        self._setpoint, self._reference = name["attitude_sp"], name["reference"]
        self._latest: dict[str, bytes] = {}
        self._kept = frozenset((self._rotors, self._setpoint, self._reference))
        self._next_pose = 0
        self._next_scene = 0
        self._last_scene_wall = -1e9
        self._newest = -1

    # -- per message ----------------------------------------------------------------------------

    def __call__(self, topic: str, stamp_ns: int, data: bytes) -> None:
        """One message (the tap)."""
        if topic == self._odom:
            if stamp_ns < self._newest:
                self._restart()
            self._newest = stamp_ns
            if stamp_ns >= self._next_pose:
                self._pose(stamp_ns, data)
        elif topic in self._kept:
            self._latest[topic] = data
        if topic in self.outlet.subscribed:
            self._forward(topic, stamp_ns, data)

    def _forward(self, topic: str, stamp_ns: int, data: bytes) -> None:
        slot_ns = self._slot_ns
        if slot_ns:
            slot = stamp_ns // slot_ns
            last = self._last_slot.get(topic)
            now = self.clock()
            if last is not None and (
                slot == last or (slot > last and now - self._last_wall[topic] < self._wall_gap)
            ):
                return
            self._last_slot[topic] = slot
            self._last_wall[topic] = now
        fix = self._fixers.get(topic)
        if fix is not None:
            try:
                data = fix(data)
            except ValueError:  # quadsim.bags.schemas.CdrError: not the topic's type
                self.rejected[topic] = self.rejected.get(topic, 0) + 1
                return
        self.outlet.raw(topic, stamp_ns, data)

    # -- the scene --------------------------------------------------------------------------------

    def _decode(self, key: str, topic: str, data: bytes) -> Any:
        try:
            return DECODE[key](data)
        except CdrDecodeError:
            self.rejected[topic] = self.rejected.get(topic, 0) + 1
            return None

    def _pose(self, stamp_ns: int, data: bytes) -> None:
        self._next_pose = (stamp_ns // _POSE_GRID_NS + 1) * _POSE_GRID_NS
        odom = self._decode("gt_odom", self._odom, data)
        if odom is None:
            return
        scene = self.scene
        scene.pose(stamp_ns, odom.position, odom.orientation)
        if scene.planned is None:
            ref = self._take("reference", self._reference)
            if ref is not None:
                scene.reference_position(ref.stamp_ns, ref.position)
        subscribed = self.outlet.subscribed
        if not subscribed or stamp_ns < self._next_scene:
            return
        now = self.clock()
        if now - self._last_scene_wall < 1.0 / MAX_SCENE_HZ:
            return
        self._last_scene_wall = now
        self._next_scene = (stamp_ns // SCENE_PERIOD_NS + 1) * SCENE_PERIOD_NS
        self.outlet.time(stamp_ns)
        if subscribed.isdisjoint(SCENE_TOPICS):
            return
        rotors = self._take("motor_cmd", self._rotors)  # the JointState reader of quad_common.cdr
        if rotors is not None:
            scene.rotor_speeds(rotors.speeds)
        setpoint = self._take("attitude_sp", self._setpoint)
        if setpoint is not None:
            scene.attitude_setpoint(setpoint.angles)
        ref = self._take("reference", self._reference)
        if ref is not None:
            scene.reference_position(ref.stamp_ns, ref.position)
        if self.outlet.take_resend():
            scene.resend = True
        update = scene.update()
        attitude = ENCODE["attitude_sp"](AttitudeSetpoint(stamp_ns, update.attitude))
        self.outlet.scene(update, attitude)

    def _take(self, key: str, topic: str) -> Any:
        data = self._latest.pop(topic, None)
        return None if data is None else self._decode(key, topic, data)

    def _restart(self) -> None:
        self.scene = self._fresh()
        self._latest.clear()
        self._last_slot.clear()
        self._last_wall.clear()
        self._next_pose = self._next_scene = 0
        self._last_scene_wall = -1e9
        self.outlet.restart()


class TappedWriter:
    """A bag writer that hands every message it wrote to ``tap`` as well (the live view of a run).

    Everything else is the wrapped writer's: the bag is written exactly as without the tap, and
    the tap sees a message only once it is in the bag. An exception of the tap is counted in
    :attr:`tap_errors` (the first is printed) and never reaches the recorder.
    """

    def __init__(self, writer: Any, tap: Callable[[str, int, bytes], None]) -> None:
        self._writer = writer
        self._tap = tap
        self.tap_errors = 0

    def write(self, topic: str, stamp_ns: int, message: Any, *, exact: bool = False) -> None:
        self._writer.write(topic, stamp_ns, message, exact=exact)
        if isinstance(message, (bytes, bytearray, memoryview)):
            try:
                self._tap(topic, stamp_ns, message)
            except Exception as exc:  # the live view must never stop a recording
                self.tap_errors += 1
                if self.tap_errors == 1:
                    import sys

                    print(f"quadsim: live view: {type(exc).__name__}: {exc} (not drawn)", file=sys.stderr)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._writer, name)


class LiveSink:
    """A :class:`quadsim.sim.flight.Sink` for the direct loop without a bag: each published value
    encoded as its node would publish it (:data:`quad_common.cdr.ENCODE`) and handed to ``tap``
    under its topic name in ``namespace``."""

    def __init__(self, tap: Callable[[str, int, bytes], None], namespace: str = "/quad") -> None:
        self._tap = tap
        self._names = {t.key: resolve(t.name, namespace) for t in CONTRACT}

    def write(self, key: str, stamp_ns: int, value: object) -> None:
        self._tap(self._names[key], stamp_ns, ENCODE[key](value))
