"""quadsim.live.scene: the 3D scene as plain values, checked in closed form (no socket)."""

from __future__ import annotations

import math

import pytest

from quad_common.frames import euler_from_quat, quat_from_euler
from quad_common.vehicle import VehicleParams
from quadsim.live.scene import (
    CHUNK_POINTS,
    SCENE_PERIOD_NS,
    TRAIL_PERIOD_NS,
    Scene,
    VehicleShape,
    planned_path,
    rotor_colour,
)

VEHICLE = VehicleParams(arm_length=0.3, mass=2.0, lift_coefficient=2e-5, max_rotor_speed=1000.0)


def _close(a, b, tol=1e-12) -> bool:
    return all(abs(x - y) <= tol for x, y in zip(a, b, strict=True))


def test_the_rotors_sit_at_the_arm_length_in_the_mixer_order_and_the_discs_are_to_scale() -> None:
    shape = VehicleShape(VEHICLE)
    e = shape.rotors_entity(7, (0.0, 0.0, 0.0, 0.0))
    assert (e.id, e.frame_id, e.stamp_ns, e.frame_locked) == ("rotors", "base_link", 7, True)
    # quad_common.mixer: 1 front (+x), 2 right (-y), 3 rear (-x), 4 left (+y).
    centres = [c.position[:2] for c in e.cylinders]
    assert centres == [(0.3, 0.0), (0.0, -0.3), (-0.3, 0.0), (0.0, 0.3)]
    assert all(c.diameter == pytest.approx(0.3) for c in e.cylinders)
    v = shape.vehicle(7)
    assert (v.id, v.frame_id, v.frame_locked) == ("vehicle", "base_link", True)
    body, *arms = v.boxes
    assert body.size == pytest.approx((0.15, 0.15, 0.06)) and body.position == (0.0, 0.0, 0.0)
    # Each arm runs from the centre to its rotor: centred half-way, the arm length long.
    for arm, rotor in zip(arms, shape.rotors, strict=True):
        assert _close(arm.position, (0.5 * rotor[0], 0.5 * rotor[1], 0.0))
        assert max(arm.size) == pytest.approx(0.3)
    assert arms[0].colour != arms[1].colour == arms[2].colour == arms[3].colour  # the front is marked


def test_the_thrust_arrow_is_twice_the_arm_at_hover_and_follows_alpha_w_squared() -> None:
    shape = VehicleShape(VEHICLE)
    w_hover = math.sqrt(VEHICLE.mass * VEHICLE.gravity / (4 * VEHICLE.lift_coefficient))
    (arrow,) = shape.rotors_entity(0, (w_hover,) * 4).arrows
    assert arrow.direction == (0.0, 0.0, 1.0)
    assert arrow.length == pytest.approx(2 * 0.3, rel=1e-12)
    (double,) = shape.rotors_entity(0, (w_hover * math.sqrt(2),) * 4).arrows
    assert double.length == pytest.approx(4 * 0.3, rel=1e-12)
    (down,) = shape.rotors_entity(0, (-w_hover,) * 4).arrows  # limits off: rotors may push down
    assert down.direction == (0.0, 0.0, -1.0) and down.length == pytest.approx(0.6)
    assert shape.rotors_entity(0, (0.0,) * 4).arrows == ()


def test_rotor_colour_runs_blue_green_red_with_the_speed_and_saturates() -> None:
    assert rotor_colour(0.0, 1000.0)[:3] == (0.0, 0.0, 1.0)
    assert rotor_colour(500.0, 1000.0)[:3] == (0.0, 1.0, 0.0)
    assert rotor_colour(1000.0, 1000.0)[:3] == (1.0, 0.0, 0.0)
    assert rotor_colour(9600.0, 1000.0) == rotor_colour(1000.0, 1000.0)
    assert rotor_colour(-250.0, 1000.0) == rotor_colour(250.0, 1000.0)
    shape = VehicleShape(VEHICLE)
    discs = shape.rotors_entity(0, (0.0, 500.0, 1000.0, 250.0)).cylinders
    assert [d.colour for d in discs] == [rotor_colour(w, 1000.0) for w in (0.0, 500.0, 1000.0, 250.0)]


def test_the_ghost_has_the_setpoint_attitude_at_the_vehicle_position() -> None:
    scene = Scene(VehicleShape(VEHICLE))
    angles = (0.1, -0.2, 0.3)
    scene.pose(5, (1.0, 2.0, 3.0), (1.0, 0.0, 0.0, 0.0))
    scene.attitude_setpoint(angles)
    update = scene.update()
    ghost = next(e for e in update.entities if e.id == "setpoint")
    assert (ghost.frame_id, ghost.frame_locked) == ("setpoint", True)
    assert [b.position for b in ghost.boxes] == [b.position for b in VehicleShape(VEHICLE).frame()]
    assert all(b.colour.a < 1.0 for b in ghost.boxes)  # translucent
    tf = {t.child: t for t in update.transforms}["setpoint"]
    assert tf.parent == "world" and tf.translation == (1.0, 2.0, 3.0)
    assert _close(tf.rotation, quat_from_euler(*angles))


def test_only_the_rotors_are_sent_again_unless_everything_is_asked_for() -> None:
    scene = Scene(VehicleShape(VEHICLE), [(0.0, 0.0, 0.0), (0.0, 0.0, 1.0)])
    scene.pose(0, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0))
    scene.reference_position(0, (0.0, 0.0, 0.5))
    first = {e.id for e in scene.update().entities}
    assert first == {"rotors", "vehicle", "setpoint", "reference", "reference_path"}
    scene.pose(SCENE_PERIOD_NS, (0.0, 0.0, 0.01), (1.0, 0.0, 0.0, 0.0))
    update = scene.update()
    assert [e.id for e in update.entities] == ["rotors"]
    tf = {t.child: t for t in update.transforms}
    assert tf["base_link"].translation == (0.0, 0.0, 0.01) and tf["reference"].translation == (0.0, 0.0, 0.5)
    scene.resend = True
    assert {e.id for e in scene.update().entities} == first


def test_the_transform_is_the_true_pose_and_the_attitude_its_zyx_angles() -> None:
    scene = Scene(VehicleShape(VEHICLE))
    q = quat_from_euler(0.05, 0.02, -1.0)
    scene.pose(123, (1.0, -2.0, 0.5), q)
    update = scene.update()
    (tf,) = update.transforms  # no setpoint nor reference yet
    assert (tf.parent, tf.child, tf.stamp_ns, tf.translation, tf.rotation) == (
        "world", "base_link", 123, (1.0, -2.0, 0.5), q,
    )  # fmt: skip
    assert _close(update.attitude, euler_from_quat(q)) and _close(update.attitude, (0.05, 0.02, -1.0), 1e-12)


def _fly(scene: Scene, seconds: float, step_ns: int = 10_000_000) -> None:
    for k in range(round(seconds * 1e9 / step_ns) + 1):
        t = k * step_ns
        scene.pose(t, (0.0, 0.0, t * 1e-9), (1.0, 0.0, 0.0, 0.0))


def test_the_trail_has_a_point_every_period_in_unbroken_chunks_and_sends_only_what_changed() -> None:
    scene = Scene(VehicleShape(VEHICLE))
    seconds = (CHUNK_POINTS + 10) * TRAIL_PERIOD_NS * 1e-9
    _fly(scene, seconds)
    first = {e.id: e for e in scene.update().entities}  # the first update carries everything
    zs = [p[2] for p in first["trail/0"].lines[0].points]
    assert len(zs) == CHUNK_POINTS
    assert zs == pytest.approx([k * TRAIL_PERIOD_NS * 1e-9 for k in range(CHUNK_POINTS)])
    second = first["trail/1"].lines[0].points
    assert second[0] == first["trail/0"].lines[0].points[-1]  # no gap between chunks
    assert len(second) == 1 + 11
    # One more point: only the open chunk is sent again.
    scene.pose(round(seconds * 1e9) + TRAIL_PERIOD_NS, (0.0, 0.0, 99.0), (1.0, 0.0, 0.0, 0.0))
    ids = [e.id for e in scene.update().entities]
    assert "trail/1" in ids and "trail/0" not in ids
    assert [e.id for e in scene.update().entities if e.id.startswith("trail")] == []  # nothing new
    scene.resend = True  # a viewer subscribed late
    assert {"trail/0", "trail/1"} <= {e.id for e in scene.update().entities}


def test_the_planned_path_is_sent_when_everything_is_and_a_received_path_grows_otherwise() -> None:
    path = planned_path(lambda t: (t, 0.0, 1.0), 1.0, 0.25)
    assert path == ((0.0, 0.0, 1.0), (0.25, 0.0, 1.0), (0.5, 0.0, 1.0), (0.75, 0.0, 1.0), (1.0, 0.0, 1.0))
    assert planned_path(lambda t: (t, 0.0, 0.0), 0.3, 0.25)[-1] == (0.3, 0.0, 0.0)  # ends at the end
    scene = Scene(VehicleShape(VEHICLE), path)
    _fly(scene, 0.1)
    ids = {e.id: e for e in scene.update().entities}
    assert ids["reference_path"].lines[0].points == path
    assert "reference_path" not in {e.id for e in scene.update().entities}
    received = Scene(VehicleShape(VEHICLE))
    for k in range(5):
        received.reference_position(k * TRAIL_PERIOD_NS, (k * 1.0, 0.0, 1.0))
    _fly(received, 0.01)
    update = received.update()
    got = {e.id: e for e in update.entities}
    assert got["reference_path/0"].lines[0].points == tuple((k * 1.0, 0.0, 1.0) for k in range(5))
    assert {t.child: t for t in update.transforms}["reference"].translation == (4.0, 0.0, 1.0)


def test_scene_period_is_an_integer_number_of_trail_grid_steps() -> None:
    # The feed decodes the ground truth on a 10 ms grid: both periods must lie on it.
    assert SCENE_PERIOD_NS % 10_000_000 == 0 and TRAIL_PERIOD_NS % 10_000_000 == 0
