"""quadsim.live.server: the address, the scene as the SDK's messages (decoded back with protobuf
from the SDK's own schema), the channels and a port in use (a real socket on 127.0.0.1)."""

from __future__ import annotations

import socket

import pytest
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

from quad_common.frames import quat_rotate
from quad_common.topics import CONTRACT
from quad_common.vehicle import VehicleParams
from quadsim.bags.schemas import message_definition
from quadsim.live.scene import Scene, Transform, VehicleShape
from quadsim.live.server import (
    LiveError,
    LiveServer,
    arrow_orientation,
    contract_channels,
    frame_transforms,
    parse_address,
    scene_update,
)


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("8765", ("127.0.0.1", 8765)),
        ("0.0.0.0:9000", ("0.0.0.0", 9000)),
        ("localhost:0", ("localhost", 0)),
        ("[::1]:8765", ("::1", 8765)),
    ],
)
def test_an_address_is_port_or_host_port(text: str, expected: tuple[str, int]) -> None:
    assert parse_address(text) == expected


@pytest.mark.parametrize(
    ("text", "why"),
    [
        ("", "port must be an integer"),
        ("host:", "port must be an integer"),
        ("127.0.0.1:65536", "0..65535"),
        ("127.0.0.1:-1", "port must be an integer"),
        (":8765", "empty host"),
        ("::1:8765", "brackets"),
        ("[::1:8765", "\\[ADDRESS\\]:PORT"),
        ("[nothost]:1", "not an IPv6 address"),
        ("abc", "port must be an integer"),
    ],
)
def test_a_bad_address_is_refused_naming_what_is_wrong(text: str, why: str) -> None:
    with pytest.raises(LiveError, match=why):
        parse_address(text)


def test_a_port_in_use_is_one_clear_error() -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        with pytest.raises(
            LiveError, match=f"--foxglove 127.0.0.1:{port}: cannot listen: .*[Aa]ddress already in use"
        ):
            LiveServer("127.0.0.1", port, [])


def test_an_unknown_host_is_one_clear_error() -> None:
    with pytest.raises(LiveError, match="cannot listen"):
        LiveServer("no-such-host.invalid", 0, [])


@pytest.mark.parametrize(
    "direction", [(1, 0, 0), (0, 0, 1), (0, 0, -1), (0, 1, 0), (-1, 0, 0), (0.6, 0, 0.8)]
)
def test_an_arrow_along_x_is_turned_onto_its_direction(direction) -> None:
    q = arrow_orientation(direction)
    assert sum(c * c for c in q) == pytest.approx(1.0)
    assert quat_rotate(q, (1.0, 0.0, 0.0)) == pytest.approx(direction, abs=1e-12)


def _decoder(schema):
    fds = descriptor_pb2.FileDescriptorSet.FromString(schema.data)
    pool = descriptor_pool.DescriptorPool()
    for f in fds.file:
        pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))


def test_the_scene_reaches_the_sdk_message_in_metres_with_foxgloves_quaternion_order() -> None:
    from foxglove.messages import FrameTransforms, SceneUpdate

    shape = VehicleShape(VehicleParams(arm_length=0.25))
    scene = Scene(shape, [(0.0, 0.0, 0.0), (0.0, 0.0, 1.0)])
    q = (0.9, 0.1, -0.2, 0.3746)
    scene.pose(1_500_000_000, (1.0, 2.0, 3.0), q)
    scene.rotor_speeds((500.0, 600.0, 700.0, 800.0))
    scene.attitude_setpoint((0.1, 0.0, 0.0))
    update = scene.update()
    decoded = _decoder(SceneUpdate.get_schema()).FromString(scene_update(update.entities).encode())
    by_id = {e.id: e for e in decoded.entities}
    assert set(by_id) == {"rotors", "vehicle", "setpoint", "reference", "reference_path"}
    rotors = by_id["rotors"]
    assert (rotors.frame_id, rotors.frame_locked) == ("base_link", True)
    assert (rotors.timestamp.seconds, rotors.timestamp.nanos) == (1, 500_000_000)
    assert [(c.pose.position.x, c.pose.position.y) for c in rotors.cylinders] == [
        (0.25, 0.0), (0.0, -0.25), (-0.25, 0.0), (0.0, 0.25),
    ]  # fmt: skip
    assert rotors.cylinders[0].size.x == pytest.approx(0.25)
    (arrow,) = rotors.arrows
    want = shape.rotors_entity(0, scene.speeds).arrows[0].length
    assert arrow.shaft_length + arrow.head_length == pytest.approx(want)
    body = by_id["vehicle"].cubes[0]
    assert (body.size.x, body.size.y, body.size.z) == pytest.approx((0.125, 0.125, 0.05))
    assert by_id["setpoint"].frame_id == "setpoint"
    path = by_id["reference_path"].lines[0]
    assert [(p.x, p.y, p.z) for p in path.points] == [(0.0, 0.0, 0.0), (0.0, 0.0, 1.0)]
    tf = _decoder(FrameTransforms.get_schema()).FromString(
        frame_transforms([Transform("world", "base_link", 5, (1.0, 2.0, 3.0), q)]).encode()
    )
    (t,) = tf.transforms
    assert (t.parent_frame_id, t.child_frame_id) == ("world", "base_link")
    assert (t.rotation.w, t.rotation.x, t.rotation.y, t.rotation.z) == q  # ours is (w, x, y, z)
    assert (t.translation.x, t.translation.y, t.translation.z) == (1.0, 2.0, 3.0)


def test_every_contract_topic_is_a_channel_with_the_bags_schema_text() -> None:
    specs = {s.topic: s for s in contract_channels("/uav")}
    assert len(specs) == len(CONTRACT)
    odom = specs["/uav/ground_truth/odom"]
    definition = message_definition("nav_msgs/msg/Odometry")
    assert (odom.type_name, odom.schema_encoding, odom.schema_text) == (
        "nav_msgs/msg/Odometry", definition.encoding, definition.text,
    )  # fmt: skip
    assert "/clock" in specs
