"""The Foxglove WebSocket server of the live view (foxglove-sdk; subprotocol ``foxglove.sdk.v1``).

Channels:

- every contract topic (or every topic of a played bag): its ROS 2 type as the schema name, the
  ``ros2msg`` definition text the bag holds (:func:`quadsim.bags.schemas.message_definition`) and
  ``cdr`` payloads, so Foxglove's Plot and Raw Messages panels read them as they read the bag;
- ``/foxglove/scene`` (``foxglove.SceneUpdate``), ``/foxglove/transforms``
  (``foxglove.FrameTransforms``, world -> base_link), the SDK's own protobuf schemas;
- ``/foxglove/attitude`` (geometry_msgs/msg/Vector3Stamped, cdr): the true attitude as ZYX Euler
  angles beside the setpoint's.

Message log times and the server time (capability ``time``) are simulation time, ns. Nothing is
sent on a channel nobody subscribed to. Subscriptions are tracked by the server listener (called
from the SDK's threads) into :attr:`LiveServer.subscribed`, a frozenset replaced on each change,
which the feed reads without a lock.
"""

from __future__ import annotations

import ipaddress
import math
import threading
from collections.abc import Iterable, Sequence
from typing import Any, NamedTuple

from quad_common.topics import CONTRACT, resolve
from quadsim.live.feed import ATTITUDE_TOPIC, SCENE_TOPIC, SCENE_TOPICS, TRANSFORMS_TOPIC
from quadsim.live.scene import Entity, Transform, Update

__all__ = [
    "DEFAULT_ADDRESS",
    "ChannelSpec",
    "LiveError",
    "LiveServer",
    "contract_channels",
    "contract_fixers",
    "parse_address",
]

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765
"""Foxglove's default WebSocket port."""
DEFAULT_ADDRESS = f"{DEFAULT_HOST}:{DEFAULT_PORT}"
SUBPROTOCOL = "foxglove.sdk.v1"


class LiveError(ValueError):
    """The live view cannot serve: a malformed ``[HOST:]PORT``, a port in use, an unknown host."""


class ChannelSpec(NamedTuple):
    """One raw channel: a ROS 2 topic as a bag stores it."""

    topic: str
    type_name: str
    schema_encoding: str
    """``ros2msg`` or ``ros2idl``."""
    schema_text: str


def parse_address(text: str) -> tuple[str, int]:
    """``PORT``, ``HOST:PORT`` or ``[IPV6]:PORT`` -> (host, port); a bare port binds 127.0.0.1.
    Port 0 asks the system for a free one. Raises :class:`LiveError` naming what is wrong."""
    where = f"--foxglove {text!r}"
    host, sep, port_text = text.rpartition(":")
    if not sep:
        host, port_text = DEFAULT_HOST, text
    elif host.startswith("["):
        if not host.endswith("]"):
            raise LiveError(f"{where}: an IPv6 host is written [ADDRESS]:PORT")
        host = host[1:-1]
        try:
            ipaddress.IPv6Address(host)
        except ValueError:
            raise LiveError(f"{where}: {host!r} is not an IPv6 address") from None
    elif not host:
        raise LiveError(f"{where}: empty host (write PORT or HOST:PORT)")
    elif ":" in host:
        raise LiveError(f"{where}: write an IPv6 host in brackets, [ADDRESS]:PORT")
    if not port_text.isdigit() or not 0 <= int(port_text) <= 65535:
        raise LiveError(f"{where}: the port must be an integer in 0..65535, got {port_text!r}")
    return host, int(port_text)


def contract_channels(namespace: str = "/quad") -> list[ChannelSpec]:
    """The channels of every contract topic under ``namespace``, with the bag's schema text."""
    from quadsim.bags.schemas import message_definition

    out = []
    for topic in CONTRACT:
        definition = message_definition(topic.type_name)
        out.append(
            ChannelSpec(resolve(topic.name, namespace), topic.type_name, definition.encoding, definition.text)
        )
    return out


def contract_fixers(namespace: str = "/quad") -> dict[str, Any]:
    """Topic -> the bag writer's CDR fixer (payload cut at its end, padding zeroed), for the
    contract topics under ``namespace``: what goes out is what the bag holds."""
    from quadsim.bags.schemas import cdr_fixer

    out = {}
    for topic in CONTRACT:
        fix = cdr_fixer(topic.type_name, zero_padding=True)
        if fix is not None:
            out[resolve(topic.name, namespace)] = fix
    return out


class _Listener:
    """The SDK's ServerListener: which topics have subscribers (called from the SDK's threads)."""

    def __init__(self, server: LiveServer) -> None:
        self._server = server
        self._lock = threading.Lock()
        self._counts: dict[str, int] = {}

    def on_subscribe(self, client: Any, channel: Any) -> None:
        self._change(channel.topic, +1)

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        self._change(channel.topic, -1)

    def _change(self, topic: str, delta: int) -> None:
        server = self._server
        with self._lock:
            n = self._counts.get(topic, 0) + delta
            self._counts[topic] = max(n, 0)
            server.subscribed = frozenset(t for t, c in self._counts.items() if c > 0)
            if delta > 0:
                if topic in SCENE_TOPICS:
                    server._resend = True
                server.first_subscriber.set()


class LiveServer:
    """A Foxglove WebSocket server on ``host:port`` with ``channels`` and the scene channels.

    Raises:
        LiveError: the server cannot listen there (port in use, unknown host).
    """

    def __init__(
        self, host: str, port: int, channels: Iterable[ChannelSpec], *, name: str = "quadsim"
    ) -> None:
        import foxglove
        from foxglove.channels import FrameTransformsChannel, SceneUpdateChannel
        from foxglove.websocket import Capability

        from quadsim.bags.schemas import message_definition

        self.subscribed: frozenset[str] = frozenset()
        self.first_subscriber = threading.Event()
        """Set when a client first subscribes to any channel."""
        self._resend = False
        self._ctx = foxglove.Context()
        self._raw: dict[str, Any] = {}
        for spec in channels:
            schema = foxglove.Schema(
                name=spec.type_name, encoding=spec.schema_encoding, data=spec.schema_text.encode("utf-8")
            )
            self._raw[spec.topic] = foxglove.Channel(
                spec.topic, schema=schema, message_encoding="cdr", context=self._ctx
            ).base
        vec = message_definition("geometry_msgs/msg/Vector3Stamped")
        self._attitude = foxglove.Channel(
            ATTITUDE_TOPIC,
            schema=foxglove.Schema(
                name="geometry_msgs/msg/Vector3Stamped", encoding=vec.encoding, data=vec.text.encode("utf-8")
            ),
            message_encoding="cdr",
            context=self._ctx,
        ).base
        self._scene = SceneUpdateChannel(SCENE_TOPIC, context=self._ctx)
        self._transforms = FrameTransformsChannel(TRANSFORMS_TOPIC, context=self._ctx)
        try:
            self._server = foxglove.start_server(
                name=name,
                host=host,
                port=port,
                capabilities=[Capability.Time],
                server_listener=_Listener(self),
                context=self._ctx,
            )
        except RuntimeError as exc:
            why = str(exc).removeprefix("FoxgloveError: ").removeprefix("Failed to bind port: ")
            raise LiveError(f"--foxglove {_join(host, port)}: cannot listen: {why}") from None
        self.host = host
        self.port: int = self._server.port
        """The port listened on (the system's choice when 0 was asked)."""

    @property
    def url(self) -> str:
        return f"ws://{_join(self.host, self.port)}"

    # -- the feed's outlet ------------------------------------------------------------------------

    def raw(self, topic: str, stamp_ns: int, data: bytes) -> None:
        channel = self._raw.get(topic)
        if channel is not None:
            channel.log(bytes(data), stamp_ns, None)

    def scene(self, update: Update, attitude_cdr: bytes) -> None:
        subscribed = self.subscribed
        t = update.stamp_ns
        if SCENE_TOPIC in subscribed:
            self._scene.log(scene_update(update.entities), log_time=t)
        if TRANSFORMS_TOPIC in subscribed:
            self._transforms.log(frame_transforms(update.transforms), log_time=t)
        if ATTITUDE_TOPIC in subscribed:
            self._attitude.log(bytes(attitude_cdr), t, None)

    def time(self, stamp_ns: int) -> None:
        self._server.broadcast_time(stamp_ns)

    def restart(self) -> None:
        from foxglove.messages import SceneEntityDeletion, SceneEntityDeletionType, SceneUpdate

        self._scene.log(SceneUpdate(deletions=[SceneEntityDeletion(type=SceneEntityDeletionType.All)]))
        self._resend = True

    def take_resend(self) -> bool:
        resend, self._resend = self._resend, False
        return resend

    def wait_for_subscriber(self, timeout: float) -> bool:
        """Block until a client subscribed to a channel (True) or ``timeout`` s passed (False)."""
        return self.first_subscriber.wait(timeout)

    def stop(self) -> None:
        """Stop serving (idempotent); connected clients are disconnected."""
        self._server.stop()


def _join(host: str, port: int) -> str:
    return f"[{host}]:{port}" if ":" in host else f"{host}:{port}"


# -- the scene as the SDK's messages ----------------------------------------------------------


def _time(ns: int) -> Any:
    from foxglove.messages import Timestamp

    sec, nsec = divmod(ns, 1_000_000_000)
    return Timestamp(sec, nsec)


def _pose(position: Sequence[float], q: Sequence[float]) -> Any:
    from foxglove.messages import Pose, Quaternion, Vector3

    return Pose(
        position=Vector3(x=position[0], y=position[1], z=position[2]),
        orientation=Quaternion(x=q[1], y=q[2], z=q[3], w=q[0]),
    )


def _colour(c: Sequence[float]) -> Any:
    from foxglove.messages import Color

    return Color(r=c[0], g=c[1], b=c[2], a=c[3])


def arrow_orientation(direction: Sequence[float]) -> tuple[float, float, float, float]:
    """The unit quaternion (w, x, y, z) turning +x (a Foxglove arrow's axis) onto the unit vector
    ``direction`` (the shortest arc; half a turn about z for -x)."""
    dx, dy, dz = direction
    w, x, y, z = 1.0 + dx, 0.0, -dz, dy
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if n < 1e-9:
        return (0.0, 0.0, 0.0, 1.0)
    return (w / n, x / n, y / n, z / n)


def entity_message(e: Entity) -> Any:
    """A :class:`quadsim.live.scene.Entity` as a ``foxglove.SceneEntity``."""
    from foxglove.messages import (
        ArrowPrimitive,
        CubePrimitive,
        CylinderPrimitive,
        LinePrimitive,
        LinePrimitiveLineType,
        Point3,
        SceneEntity,
        SpherePrimitive,
        Vector3,
    )

    identity = (1.0, 0.0, 0.0, 0.0)

    def vec(x: float, y: float, z: float) -> Any:
        return Vector3(x=x, y=y, z=z)

    cubes = [
        CubePrimitive(pose=_pose(b.position, b.orientation), size=vec(*b.size), color=_colour(b.colour))
        for b in e.boxes
    ]
    cylinders = [
        CylinderPrimitive(
            pose=_pose(c.position, c.orientation),
            size=vec(c.diameter, c.diameter, c.height),
            bottom_scale=1.0,
            top_scale=1.0,
            color=_colour(c.colour),
        )
        for c in e.cylinders
    ]
    spheres = [
        SpherePrimitive(
            pose=_pose(s.position, identity),
            size=vec(s.diameter, s.diameter, s.diameter),
            color=_colour(s.colour),
        )
        for s in e.spheres
    ]
    arrows = [
        ArrowPrimitive(
            pose=_pose(a.position, arrow_orientation(a.direction)),
            shaft_length=a.length - a.head_length,
            shaft_diameter=a.shaft_diameter,
            head_length=a.head_length,
            head_diameter=a.head_diameter,
            color=_colour(a.colour),
        )
        for a in e.arrows
    ]
    lines = [
        LinePrimitive(
            type=LinePrimitiveLineType.LineStrip,
            pose=_pose((0.0, 0.0, 0.0), identity),
            thickness=line.thickness,
            scale_invariant=False,
            points=[Point3(x=p[0], y=p[1], z=p[2]) for p in line.points],
            color=_colour(line.colour),
        )
        for line in e.lines
    ]
    return SceneEntity(
        timestamp=_time(e.stamp_ns),
        frame_id=e.frame_id,
        id=e.id,
        frame_locked=e.frame_locked,
        cubes=cubes,
        cylinders=cylinders,
        spheres=spheres,
        arrows=arrows,
        lines=lines,
    )


def scene_update(entities: Sequence[Entity]) -> Any:
    """A ``foxglove.SceneUpdate`` replacing ``entities``."""
    from foxglove.messages import SceneUpdate

    return SceneUpdate(entities=[entity_message(e) for e in entities])


def frame_transforms(transforms: Sequence[Transform]) -> Any:
    """A ``foxglove.FrameTransforms`` of ``transforms``."""
    from foxglove.messages import FrameTransform, FrameTransforms, Quaternion, Vector3

    return FrameTransforms(
        transforms=[
            FrameTransform(
                timestamp=_time(t.stamp_ns),
                parent_frame_id=t.parent,
                child_frame_id=t.child,
                translation=Vector3(x=t.translation[0], y=t.translation[1], z=t.translation[2]),
                rotation=Quaternion(x=t.rotation[1], y=t.rotation[2], z=t.rotation[3], w=t.rotation[0]),
            )
            for t in transforms
        ]
    )
