"""The 3D scene of a flight, as plain values: the vehicle to scale, its setpoint ghost, the
reference, the flown trail and the frame transforms.

Pure code: no socket, no rclpy, no Foxglove import (``quadsim.live.server`` turns these values
into the SDK's ``foxglove.SceneUpdate`` and ``foxglove.FrameTransforms``). Frames are REP 103/105:
``world`` ENU, ``base_link`` FLU; lengths in m, angles in rad, times in integer ns of simulation
time, quaternions ``(w, x, y, z)`` body to world as everywhere in the project.

What is drawn (sizes from the scenario's :class:`quad_common.vehicle.VehicleParams`, arm length
``d``; the scenario gives no propeller or frame size, so those are fixed fractions of ``d``):

- frames: ``world`` -> ``base_link`` (the true pose), ``world`` -> ``setpoint`` (at the vehicle's
  position, with the commanded attitude of ``attitude_setpoint``: phi_d, theta_d, psi_d, ZYX) and
  ``world`` -> ``reference`` (at the reference position), sent with every update;
- entity ``vehicle`` (frame ``base_link``, frame-locked): a body box ``0.5 d x 0.5 d x 0.2 d`` and
  four arms from the centre to the rotor axes (rotor 1, the front, in red: the heading);
- entity ``rotors`` (``base_link``, frame-locked; sent with every update): four rotor discs of
  diameter ``d`` at the rotor positions of :mod:`quad_common.mixer` whose colour goes from blue
  (stopped) through green to red (at ``max_rotor_speed`` and above), and the thrust vector along
  body +z, ``2 d`` long at hover thrust (``alpha sum w|w|`` of the true rotor speeds; pointing
  down when the rotors push down);
- entity ``setpoint`` (frame ``setpoint``, frame-locked): the body and arms again, translucent:
  the attitude the controller asks for, beside the one it has;
- entity ``reference`` (frame ``reference``, frame-locked): a sphere;
- entity ``reference_path`` (frame ``world``): the planned path (the scenario's reference
  sampled every :data:`PATH_PERIOD_S`) when the scenario is known, else the reference positions
  received so far (chunked like the trail);
- entities ``trail/N`` (frame ``world``): the flown path, one point every
  :data:`TRAIL_PERIOD_NS` of simulation time, in chunks of :data:`CHUNK_POINTS` points (each
  chunk starts at the previous one's last point, so the line is unbroken): a chunk once full is
  sent once, only the open one again as it grows.

What moves, moves by its frame: the entities that do not change (everything but ``rotors`` and
the open trail chunk) are sent once, and again when a viewer subscribes (``Scene.resend``); each
update is then one small entity and three transforms (building the SDK's messages costs some
25 us per primitive here, so resending the whole vehicle 50 times a second would cost more than
the rest of the live view).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

from quad_common.frames import Quat, Vec3, euler_from_quat, quat_from_euler
from quad_common.vehicle import VehicleParams

__all__ = [
    "CHUNK_POINTS",
    "PATH_PERIOD_S",
    "SCENE_PERIOD_NS",
    "TRAIL_PERIOD_NS",
    "Arrow",
    "Box",
    "Cylinder",
    "Entity",
    "Polyline",
    "Rgba",
    "Scene",
    "Sphere",
    "Transform",
    "Update",
    "VehicleShape",
    "planned_path",
    "rotor_colour",
]

SCENE_PERIOD_NS = 30_000_000
"""Simulation time between two scene updates (33 Hz at real time), ns."""
TRAIL_PERIOD_NS = 50_000_000
"""Simulation time between two points of the trail (and of a received reference path), ns."""
CHUNK_POINTS = 200
"""Points per trail chunk (10 s of flight)."""
PATH_PERIOD_S = 0.05
"""Sampling interval of the planned reference path, s."""

_IDENTITY: Quat = (1.0, 0.0, 0.0, 0.0)


class Rgba(NamedTuple):
    """A colour, each channel in [0, 1]."""

    r: float
    g: float
    b: float
    a: float = 1.0


class Box(NamedTuple):
    """A box centred at ``position`` with edges ``size`` (m) along its rotated axes."""

    position: Vec3
    orientation: Quat
    size: Vec3
    colour: Rgba


class Cylinder(NamedTuple):
    """A cylinder centred at ``position``, axis along its local z, ``diameter`` and ``height`` m."""

    position: Vec3
    orientation: Quat
    diameter: float
    height: float
    colour: Rgba


class Sphere(NamedTuple):
    position: Vec3
    diameter: float
    colour: Rgba


class Arrow(NamedTuple):
    """An arrow from ``position`` along ``direction`` (a unit vector), ``length`` m long overall."""

    position: Vec3
    direction: Vec3
    length: float
    shaft_diameter: float
    head_length: float
    head_diameter: float
    colour: Rgba


class Polyline(NamedTuple):
    """A line strip through ``points`` (m), ``thickness`` m wide."""

    points: tuple[Vec3, ...]
    thickness: float
    colour: Rgba


class Entity(NamedTuple):
    """One scene entity: what replaces, in the viewer, the entity of the same ``id``."""

    id: str
    frame_id: str
    stamp_ns: int
    boxes: tuple[Box, ...] = ()
    cylinders: tuple[Cylinder, ...] = ()
    spheres: tuple[Sphere, ...] = ()
    arrows: tuple[Arrow, ...] = ()
    lines: tuple[Polyline, ...] = ()
    frame_locked: bool = False


class Transform(NamedTuple):
    """``child`` expressed in ``parent``: a point p of ``child`` is ``rotate(rotation, p) + translation``."""

    parent: str
    child: str
    stamp_ns: int
    translation: Vec3
    rotation: Quat


class Update(NamedTuple):
    """What one scene update sends: entities (replacing those of the same id) and transforms."""

    stamp_ns: int
    entities: tuple[Entity, ...]
    transforms: tuple[Transform, ...]
    attitude: Vec3
    """ZYX Euler angles (phi, theta, psi) of the true attitude, rad (for the attitude plot)."""


BODY = Rgba(0.25, 0.25, 0.28)
ARM = Rgba(0.55, 0.55, 0.6)
FRONT_ARM = Rgba(0.85, 0.1, 0.1)
GHOST = Rgba(0.3, 0.8, 1.0, 0.35)
THRUST = Rgba(1.0, 0.85, 0.0)
TRAIL = Rgba(1.0, 0.5, 0.0)
REFERENCE = Rgba(0.1, 0.8, 0.2)
REFERENCE_PATH = Rgba(0.1, 0.8, 0.2, 0.6)


def rotor_colour(speed: float, max_speed: float) -> Rgba:
    """Blue at rest, green at half of ``max_speed``, red at ``max_speed`` and above (by ``|speed|``,
    rad/s; a rotor pushing down, possible with the limits off, is coloured by its magnitude)."""
    f = abs(speed) / max_speed if max_speed > 0 else 0.0
    f = 1.0 if f > 1.0 else f
    if f < 0.5:
        u = 2.0 * f
        return Rgba(0.0, u, 1.0 - u, 0.85)
    u = 2.0 * f - 1.0
    return Rgba(u, 1.0 - u, 0.0, 0.85)


class VehicleShape:
    """The vehicle's dimensions, from its parameters (see the module docstring)."""

    def __init__(self, vehicle: VehicleParams) -> None:
        d = vehicle.arm_length
        self.arm_length = d
        self.max_rotor_speed = vehicle.max_rotor_speed
        self.lift_coefficient = vehicle.lift_coefficient
        self.hover_thrust = vehicle.mass * vehicle.gravity
        """m g, N."""
        self.body = (0.5 * d, 0.5 * d, 0.2 * d)
        self.rotor_diameter = d
        self.rotor_height = 0.03 * d
        self.rotor_z = 0.12 * d
        """Height of the rotor discs above the centre (on top of the arms), m."""
        self.arm_width = 0.08 * d
        # quad_common.mixer: 1 front (+x), 2 right (-y), 3 rear (-x), 4 left (+y).
        self.rotors: tuple[Vec3, ...] = ((d, 0.0, 0.0), (0.0, -d, 0.0), (-d, 0.0, 0.0), (0.0, d, 0.0))

    def frame(self, ghost: bool = False) -> tuple[Box, ...]:
        """Body and four arms (boxes) in the vehicle's own frame."""
        d, w = self.arm_length, self.arm_width
        boxes = [Box((0.0, 0.0, 0.0), _IDENTITY, self.body, GHOST if ghost else BODY)]
        for i, (rx, ry, _rz) in enumerate(self.rotors):
            size = (d, w, w) if rx != 0.0 else (w, d, w)
            colour = GHOST if ghost else (FRONT_ARM if i == 0 else ARM)
            boxes.append(Box((0.5 * rx, 0.5 * ry, 0.0), _IDENTITY, size, colour))
        return tuple(boxes)

    def vehicle(self, stamp_ns: int) -> Entity:
        """Entity ``vehicle`` in ``base_link`` (frame-locked): body and arms."""
        return Entity("vehicle", "base_link", stamp_ns, boxes=self.frame(), frame_locked=True)

    def rotors_entity(self, stamp_ns: int, speeds: Sequence[float]) -> Entity:
        """Entity ``rotors`` in ``base_link`` (frame-locked): the rotor discs coloured by ``speeds``
        (rad/s, rotors 1..4) and the thrust arrow."""
        discs = tuple(
            Cylinder(
                (rx, ry, self.rotor_z),
                _IDENTITY,
                self.rotor_diameter,
                self.rotor_height,
                rotor_colour(w, self.max_rotor_speed),
            )
            for (rx, ry, _), w in zip(self.rotors, speeds, strict=True)
        )
        thrust = self.lift_coefficient * sum(w * abs(w) for w in speeds)
        arrows: tuple[Arrow, ...] = ()
        if thrust != 0.0:
            length = 2.0 * self.arm_length * abs(thrust) / self.hover_thrust
            d = self.arm_length
            up = (0.0, 0.0, 1.0 if thrust > 0 else -1.0)
            arrows = (
                Arrow((0.0, 0.0, 0.0), up, length, 0.06 * d, min(0.3 * d, 0.5 * length), 0.15 * d, THRUST),
            )
        return Entity("rotors", "base_link", stamp_ns, cylinders=discs, arrows=arrows, frame_locked=True)

    def ghost(self, stamp_ns: int) -> Entity:
        """Entity ``setpoint`` in frame ``setpoint`` (frame-locked): the body and arms, translucent."""
        return Entity("setpoint", "setpoint", stamp_ns, boxes=self.frame(ghost=True), frame_locked=True)


def planned_path(sample, duration: float, period: float = PATH_PERIOD_S) -> tuple[Vec3, ...]:
    """Positions ``sample(t)`` (m) at t = 0, period, ... up to ``duration`` s, and at ``duration``."""
    n = max(1, math.ceil(duration / period - 1e-9))
    return tuple(sample(min(i * period, duration)) for i in range(n + 1))


class _Chunks:
    """A path growing point by point, kept as chunks of at most CHUNK_POINTS points."""

    def __init__(self, prefix: str, colour: Rgba, thickness: float) -> None:
        self.prefix = prefix
        self.colour = colour
        self.thickness = thickness
        self.closed: list[tuple[Vec3, ...]] = []
        self.open: list[Vec3] = []
        self.dirty: list[int] = []
        """Indices of chunks changed since :meth:`take_dirty`."""

    def add(self, point: Vec3) -> None:
        if not self.open and self.closed:
            self.open.append(self.closed[-1][-1])
        self.open.append(point)
        index = len(self.closed)
        if len(self.open) >= CHUNK_POINTS:
            self.closed.append(tuple(self.open))
            self.open = []
        if index not in self.dirty:
            self.dirty.append(index)

    def count(self) -> int:
        return len(self.closed) + (1 if self.open else 0)

    def entity(self, index: int, stamp_ns: int) -> Entity | None:
        points = self.closed[index] if index < len(self.closed) else tuple(self.open)
        if len(points) < 2:
            return None
        return Entity(
            f"{self.prefix}/{index}", "world", stamp_ns,
            lines=(Polyline(points, self.thickness, self.colour),),
        )  # fmt: skip

    def take(self, stamp_ns: int, everything: bool) -> list[Entity]:
        """The entities of the chunks changed since the last call (every chunk when ``everything``)."""
        indices = range(self.count()) if everything else self.dirty
        self.dirty = []
        return [e for e in (self.entity(i, stamp_ns) for i in indices) if e is not None]


class Scene:
    """The scene of one flight, fed with the decoded values of the contract topics.

    ``planned`` is the reference path when the scenario is known (else the received reference
    positions are drawn as they come). Feed :meth:`pose` every ground-truth step (it keeps the
    trail; cheap), the others whenever they arrive; :meth:`update` builds what a viewer needs
    at that moment. ``resend`` asks the next update to carry every static and trail entity
    again (a viewer that subscribed late has none of them).
    """

    def __init__(self, shape: VehicleShape, planned: Sequence[Vec3] | None = None) -> None:
        self.shape = shape
        self.planned = tuple(planned) if planned is not None else None
        d = shape.arm_length
        self.trail = _Chunks("trail", TRAIL, 0.1 * d)
        self.received_path = _Chunks("reference_path", REFERENCE_PATH, 0.07 * d)
        self.position: Vec3 = (0.0, 0.0, 0.0)
        self.orientation: Quat = _IDENTITY
        self.stamp_ns = -1
        self.speeds: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
        self.setpoint: Vec3 | None = None
        self.reference: Vec3 | None = None
        self._next_trail = 0
        self._next_ref = 0
        self.resend = True

    def pose(self, stamp_ns: int, position: Vec3, orientation: Quat) -> None:
        """The true pose at ``stamp_ns`` (``ground_truth/odom``)."""
        self.stamp_ns, self.position, self.orientation = stamp_ns, position, orientation
        if stamp_ns >= self._next_trail:
            self.trail.add(position)
            self._next_trail = (stamp_ns // TRAIL_PERIOD_NS + 1) * TRAIL_PERIOD_NS

    def rotor_speeds(self, speeds: Sequence[float]) -> None:
        self.speeds = tuple(speeds)  # type: ignore[assignment]

    def attitude_setpoint(self, angles: Vec3) -> None:
        self.setpoint = angles

    def reference_position(self, stamp_ns: int, position: Vec3) -> None:
        self.reference = position
        if self.planned is None and stamp_ns >= self._next_ref:
            self.received_path.add(position)
            self._next_ref = (stamp_ns // TRAIL_PERIOD_NS + 1) * TRAIL_PERIOD_NS

    def update(self) -> Update:
        """The update for the newest pose (call after at least one :meth:`pose`)."""
        t = self.stamp_ns
        shape = self.shape
        d = shape.arm_length
        entities = [shape.rotors_entity(t, self.speeds)]
        everything, self.resend = self.resend, False
        if everything:
            ball = Sphere((0.0, 0.0, 0.0), 0.3 * d, REFERENCE)
            entities += [
                shape.vehicle(t),
                shape.ghost(t),
                Entity("reference", "reference", t, spheres=(ball,), frame_locked=True),
            ]
            if self.planned is not None and len(self.planned) >= 2:
                line = Polyline(self.planned, 0.07 * d, REFERENCE_PATH)
                entities.append(Entity("reference_path", "world", t, lines=(line,)))
        if self.planned is None:
            entities.extend(self.received_path.take(t, everything))
        entities.extend(self.trail.take(t, everything))
        transforms = [Transform("world", "base_link", t, self.position, self.orientation)]
        if self.setpoint is not None:
            transforms.append(
                Transform("world", "setpoint", t, self.position, quat_from_euler(*self.setpoint))
            )
        if self.reference is not None:
            transforms.append(Transform("world", "reference", t, self.reference, _IDENTITY))
        return Update(t, tuple(entities), tuple(transforms), euler_from_quat(self.orientation))
