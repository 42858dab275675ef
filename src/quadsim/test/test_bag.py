"""Bags written by quadsim.bags.writer, read back by independent readers (rosbags, mcap) and by BagReader.

The contract types are filled with seeded random values; every field is compared after the round
trip. Layout facts (metadata.yaml, the rosbag2 metadata record, schema text, channel metadata,
sequence numbers, chunking) are checked against the rosbag2 Jazzy rules they follow, with the
expected values built here from the installed .msg/.json files or by rosbags' own code.
"""

from __future__ import annotations

import array
import os
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from builtin_interfaces.msg import Duration
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, Transform, Twist, Vector3Stamped, WrenchStamped
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader
from nav_msgs.msg import Odometry
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.rosbag2 import Reader as RosbagsReader
from rosbags.serde import SerdeError
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import FluidPressure, Imu, JointState, NavSatFix
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from quadsim.bags import schemas
from quadsim.bags.format import (
    BEST_EFFORT_KEEP_LAST_5_VOLATILE,
    RELIABLE_KEEP_LAST_10_VOLATILE,
    BagClosedError,
    BagExistsError,
    BagPathError,
    BagWriteError,
    MessageTypeError,
    QosProfile,
    TopicError,
    qos_profiles_yaml,
)
from quadsim.bags.reader import BagReader
from quadsim.bags.rosmsg import deserialize
from quadsim.bags.schemas import CdrError, UnknownMessageTypeError
from quadsim.bags.writer import BagWriter

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
SEP = "=" * 80 + "\n"
T0 = 1_700_000_000_123_456_789  # ns, a realistic epoch start so starting_time is not trivially 0

CONTRACT = {
    "/odom": "nav_msgs/msg/Odometry",
    "/rotors": "sensor_msgs/msg/JointState",
    "/wrench": "geometry_msgs/msg/WrenchStamped",
    "/imu": "sensor_msgs/msg/Imu",
    "/baro": "sensor_msgs/msg/FluidPressure",
    "/gps": "sensor_msgs/msg/NavSatFix",
    "/pose_ref": "geometry_msgs/msg/PoseStamped",
    "/trajectory": "trajectory_msgs/msg/MultiDOFJointTrajectory",
    "/accel_cmd": "geometry_msgs/msg/Vector3Stamped",
    "/clock": "rosgraph_msgs/msg/Clock",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
}


# --------------------------------------------------------------------------------------------
# Random contract messages
# --------------------------------------------------------------------------------------------


def _f(rng: np.random.Generator) -> float:
    return float(rng.normal(0.0, 100.0))


def _stamp(msg_header: Any, t_ns: int) -> None:
    msg_header.stamp.sec = t_ns // 1_000_000_000
    msg_header.stamp.nanosec = t_ns % 1_000_000_000


def _vec(v: Any, rng: np.random.Generator) -> None:
    v.x, v.y, v.z = _f(rng), _f(rng), _f(rng)


def _quat(q: Any, rng: np.random.Generator) -> None:
    w = rng.normal(size=4)
    w /= np.linalg.norm(w)
    q.w, q.x, q.y, q.z = (float(c) for c in w)


def make_message(type_name: str, rng: np.random.Generator, t_ns: int) -> Any:
    """A contract message with every field set from ``rng``."""
    if type_name == "nav_msgs/msg/Odometry":
        m = Odometry()
        _stamp(m.header, t_ns)
        m.header.frame_id = "world"
        m.child_frame_id = "base_link"
        _vec(m.pose.pose.position, rng)
        _quat(m.pose.pose.orientation, rng)
        m.pose.covariance = rng.normal(size=36).tolist()
        _vec(m.twist.twist.linear, rng)
        _vec(m.twist.twist.angular, rng)
        m.twist.covariance = rng.normal(size=36).tolist()
    elif type_name == "sensor_msgs/msg/JointState":
        m = JointState()
        _stamp(m.header, t_ns)
        m.header.frame_id = "base_link"
        m.name = ["rotor_1", "rotor_2", "rotor_3", "rotor_4"]
        m.velocity = rng.uniform(0.0, 2000.0, size=4).tolist()
    elif type_name == "geometry_msgs/msg/WrenchStamped":
        m = WrenchStamped()
        _stamp(m.header, t_ns)
        m.header.frame_id = "base_link"
        _vec(m.wrench.force, rng)
        _vec(m.wrench.torque, rng)
    elif type_name == "sensor_msgs/msg/Imu":
        m = Imu()
        _stamp(m.header, t_ns)
        m.header.frame_id = "imu_link"
        _quat(m.orientation, rng)
        m.orientation_covariance = rng.normal(size=9).tolist()
        _vec(m.angular_velocity, rng)
        m.angular_velocity_covariance = rng.normal(size=9).tolist()
        _vec(m.linear_acceleration, rng)
        m.linear_acceleration_covariance = rng.normal(size=9).tolist()
    elif type_name == "sensor_msgs/msg/FluidPressure":
        m = FluidPressure()
        _stamp(m.header, t_ns)
        m.header.frame_id = "baro_link"
        m.fluid_pressure = float(rng.uniform(9e4, 1.1e5))
        m.variance = float(rng.uniform(0.0, 10.0))
    elif type_name == "sensor_msgs/msg/NavSatFix":
        m = NavSatFix()
        _stamp(m.header, t_ns)
        m.header.frame_id = "gps_link"
        m.status.status = int(rng.integers(-1, 3))
        m.status.service = int(rng.integers(1, 16))
        m.latitude, m.longitude, m.altitude = (
            float(rng.uniform(-90, 90)),
            float(rng.uniform(-180, 180)),
            _f(rng),
        )
        m.position_covariance = rng.normal(size=9).tolist()
        m.position_covariance_type = int(rng.integers(0, 4))
    elif type_name == "geometry_msgs/msg/PoseStamped":
        m = PoseStamped()
        _stamp(m.header, t_ns)
        m.header.frame_id = "world"
        _vec(m.pose.position, rng)
        _quat(m.pose.orientation, rng)
    elif type_name == "trajectory_msgs/msg/MultiDOFJointTrajectory":
        m = MultiDOFJointTrajectory()
        _stamp(m.header, t_ns)
        m.header.frame_id = "world"
        m.joint_names = ["base_link"]
        point = MultiDOFJointTrajectoryPoint()
        tf = Transform()
        _vec(tf.translation, rng)
        _quat(tf.rotation, rng)
        vel, acc = Twist(), Twist()
        for tw in (vel, acc):
            _vec(tw.linear, rng)
            _vec(tw.angular, rng)
        point.transforms, point.velocities, point.accelerations = [tf], [vel], [acc]
        point.time_from_start = Duration(sec=int(rng.integers(0, 100)), nanosec=int(rng.integers(0, 10**9)))
        m.points = [point]
    elif type_name == "geometry_msgs/msg/Vector3Stamped":
        m = Vector3Stamped()
        _stamp(m.header, t_ns)
        m.header.frame_id = "base_link"
        _vec(m.vector, rng)
    elif type_name == "rosgraph_msgs/msg/Clock":
        m = Clock()
        m.clock.sec = t_ns // 1_000_000_000
        m.clock.nanosec = t_ns % 1_000_000_000
    elif type_name == "diagnostic_msgs/msg/DiagnosticArray":
        m = DiagnosticArray()
        _stamp(m.header, t_ns)
        status = DiagnosticStatus()
        status.level = bytes([int(rng.integers(0, 4))])
        status.name = "quadsim: controller"
        status.message = f"adaptive gain {rng.uniform():.6f}"
        status.hardware_id = "sim"
        status.values = [
            KeyValue(key="tracking_error_m", value=f"{rng.uniform():.9f}"),
            KeyValue(key="é", value=""),
        ]
        m.status = [status]
    else:  # pragma: no cover - the table above is the contract
        raise AssertionError(type_name)
    return m


def _plain(value: Any) -> Any:
    if isinstance(value, bytes) and len(value) == 1:
        return value[0]
    if isinstance(value, (np.integer, np.floating)):
        return value.item()
    return value


def assert_same(expected: Any, actual: Any, path: str = "") -> None:
    """Every field of the rclpy message ``expected`` equals the same field of ``actual``."""
    if hasattr(expected, "get_fields_and_field_types"):
        for name in expected.get_fields_and_field_types():
            assert_same(getattr(expected, name), getattr(actual, name), f"{path}.{name}")
        return
    if isinstance(expected, (list, tuple, array.array, np.ndarray)):
        assert len(expected) == len(actual), path
        for i, (e, a) in enumerate(zip(expected, actual, strict=True)):
            assert_same(e, a, f"{path}[{i}]")
        return
    assert _plain(expected) == _plain(actual), f"{path}: {expected!r} != {actual!r}"


def write_contract_bag(path: Path, seed: int = 7, steps: int = 40) -> list[tuple[str, int, Any]]:
    """A bag with every contract topic; returns ``(topic, stamp_ns, message)`` in write order."""
    rng = np.random.default_rng(seed)
    written = []
    with BagWriter(
        path, custom_data={"scenario": "name: hover\nduration: 2.0  # s\n", "seed": str(seed)}
    ) as w:
        for topic, type_name in CONTRACT.items():
            qos = BEST_EFFORT_KEEP_LAST_5_VOLATILE if topic == "/imu" else RELIABLE_KEEP_LAST_10_VOLATILE
            w.add_topic(topic, type_name, qos)
        for k in range(steps):
            for j, (topic, type_name) in enumerate(CONTRACT.items()):
                if topic == "/gps" and k % 5:
                    continue
                t = T0 + k * 1_000_000 + j  # distinct stamps, log-time order = write order
                msg = make_message(type_name, rng, t)
                w.write(topic, t, msg)
                written.append((topic, t, msg))
    return written


@pytest.fixture(scope="module")
def contract_bag(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[tuple[str, int, Any]]]:
    path = tmp_path_factory.mktemp("bags") / "contract"
    return path, write_contract_bag(path)


# --------------------------------------------------------------------------------------------
# Round trips
# --------------------------------------------------------------------------------------------


def test_layout_of_the_bag_directory(contract_bag: tuple[Path, list]) -> None:
    path, _ = contract_bag
    assert sorted(p.name for p in path.iterdir()) == ["contract_0.mcap", "metadata.yaml"]


def test_rosbags_reads_every_field(contract_bag: tuple[Path, list]) -> None:
    path, written = contract_bag
    with RosbagsReader(path) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        types = {c.topic: c.msgtype for c in reader.connections}
        got = [(c.topic, t, TYPESTORE.deserialize_cdr(raw, c.msgtype)) for c, t, raw in reader.messages()]
        assert reader.message_count == len(written)
        assert reader.start_time == written[0][1]
        assert reader.duration == written[-1][1] - written[0][1] + 1  # rosbags: end is exclusive
        digests = {c.topic: c.digest for c in reader.connections}
        depth = {c.topic: c.ext.offered_qos_profiles[0].depth for c in reader.connections}
        custom = reader.storage.metadata.custom
        assert reader.ros_distro == "jazzy"
    assert types == CONTRACT
    assert counts == {t: sum(1 for w in written if w[0] == t) for t in CONTRACT}
    assert len(got) == len(written)
    for (topic, t, msg), (rtopic, rt, rmsg) in zip(written, got, strict=True):
        assert (topic, t) == (rtopic, rt)
        assert_same(msg, rmsg, topic)
    for topic, type_name in CONTRACT.items():
        assert digests[topic] == TYPESTORE.hash_rihs01(type_name)  # hash from .json == rosbags' own
    assert depth["/imu"] == 5 and depth["/odom"] == 10
    assert custom == {"scenario": "name: hover\nduration: 2.0  # s\n", "seed": "7"}


def test_mcap_reader_reads_every_message(contract_bag: tuple[Path, list]) -> None:
    path, written = contract_bag
    with open(path / "contract_0.mcap", "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        assert reader.get_header().profile == "ros2"
        got = list(reader.iter_messages(log_time_order=True))
        summary = reader.get_summary()
    assert len(got) == len(written)
    for (topic, t, msg), (schema, channel, record) in zip(written, got, strict=True):
        assert channel.topic == topic and channel.message_encoding == "cdr"
        assert schema.name == CONTRACT[topic] and schema.encoding == "ros2msg"
        assert record.log_time == record.publish_time == t
        assert deserialize_message(record.data, type(msg)) == msg
    stats = summary.statistics
    assert stats.message_count == len(written)
    assert (stats.message_start_time, stats.message_end_time) == (written[0][1], written[-1][1])
    assert stats.schema_count == stats.channel_count == len(CONTRACT)
    assert stats.chunk_count == len(summary.chunk_indexes) >= 1
    assert all(ci.compression == "zstd" for ci in summary.chunk_indexes)
    # "quadsim" (the custom data known at open, first in the file) and "rosbag2".
    assert stats.metadata_count == 2
    assert [m.name for m in summary.metadata_indexes] == ["quadsim", "rosbag2"]
    # A linear read checks the data-section CRC and each chunk's CRC as well.
    with open(path / "contract_0.mcap", "rb") as f:
        records = list(StreamReader(f, validate_crcs=True).records)
    assert sum(type(r).__name__ == "Message" for r in records) == len(written)


def test_bag_reader_api(contract_bag: tuple[Path, list]) -> None:
    path, written = contract_bag
    with BagReader(path) as reader:
        assert not reader.recovered
        topics = reader.topics()
        assert [t.name for t in topics] == list(CONTRACT)
        assert {t.name: t.type for t in topics} == CONTRACT
        assert {t.name: t.count for t in topics} == {
            t: sum(1 for w in written if w[0] == t) for t in CONTRACT
        }
        assert {t.name: t.qos for t in topics}["/imu"] == BEST_EFFORT_KEEP_LAST_5_VOLATILE
        assert {t.name: t.qos for t in topics}["/clock"] == RELIABLE_KEEP_LAST_10_VOLATILE
        msgs = list(reader.messages())
        assert [(m[0], m[2]) for m in msgs] == [(w[0], w[1]) for w in written]
        for (_, _, msg), (_, type_name, _, data) in zip(written, msgs, strict=True):
            assert deserialize(type_name, data) == msg
        only = list(reader.messages(["/gps", "/baro"]))
        assert [(m[0], m[2]) for m in only] == [(w[0], w[1]) for w in written if w[0] in ("/gps", "/baro")]
        assert next(iter(reader.messages("/clock")))[2] == written[9][1]
        assert reader.custom_data["seed"] == "7"
        assert (reader.start_ns, reader.end_ns, reader.message_count) == (
            written[0][1],
            written[-1][1],
            len(written),
        )
    # The .mcap file alone: metadata comes from the rosbag2 metadata record.
    with BagReader(path / "contract_0.mcap") as single:
        assert single.custom_data["seed"] == "7"
        assert [(m[0], m[2]) for m in single.messages()] == [(w[0], w[1]) for w in written]


# --------------------------------------------------------------------------------------------
# Metadata
# --------------------------------------------------------------------------------------------


def _expected_qos(profile: QosProfile) -> dict[str, Any]:
    inf = {"sec": 9223372036, "nsec": 854775807}
    return {
        "history": profile.history,
        "depth": profile.depth,
        "reliability": profile.reliability,
        "durability": profile.durability,
        "deadline": inf,
        "lifespan": inf,
        "liveliness": "automatic",
        "liveliness_lease_duration": inf,
        "avoid_ros_namespace_conventions": False,
    }


def test_metadata_yaml(contract_bag: tuple[Path, list]) -> None:
    path, written = contract_bag
    doc = yaml.safe_load((path / "metadata.yaml").read_text())
    info = doc["rosbag2_bagfile_information"]
    start, end = written[0][1], written[-1][1]
    assert list(info) == [
        "version", "storage_identifier", "duration", "starting_time", "message_count",
        "topics_with_message_count", "compression_format", "compression_mode",
        "relative_file_paths", "files", "custom_data", "ros_distro",
    ]  # fmt: skip
    assert info["version"] == 9 and info["storage_identifier"] == "mcap" and info["ros_distro"] == "jazzy"
    assert info["duration"] == {"nanoseconds": end - start}
    assert info["starting_time"] == {"nanoseconds_since_epoch": start}
    assert info["message_count"] == len(written)
    assert info["compression_format"] == "" and info["compression_mode"] == ""
    assert info["relative_file_paths"] == ["contract_0.mcap"]
    assert info["files"] == [
        {
            "path": "contract_0.mcap",
            "starting_time": {"nanoseconds_since_epoch": start},
            "duration": {"nanoseconds": end - start},
            "message_count": len(written),
        }
    ]
    assert info["custom_data"] == {"scenario": "name: hover\nduration: 2.0  # s\n", "seed": "7"}
    entries = info["topics_with_message_count"]
    assert [e["topic_metadata"]["name"] for e in entries] == list(CONTRACT)
    for e in entries:
        meta = e["topic_metadata"]
        assert list(meta) == [
            "name",
            "type",
            "serialization_format",
            "offered_qos_profiles",
            "type_description_hash",
        ]
        assert meta["type"] == CONTRACT[meta["name"]] and meta["serialization_format"] == "cdr"
        assert e["message_count"] == sum(1 for w in written if w[0] == meta["name"])
        profile = (
            BEST_EFFORT_KEEP_LAST_5_VOLATILE if meta["name"] == "/imu" else RELIABLE_KEEP_LAST_10_VOLATILE
        )
        assert meta["offered_qos_profiles"] == [_expected_qos(profile)]  # version 9: a list, not a string
        assert meta["type_description_hash"] == TYPESTORE.hash_rihs01(meta["type"])
    # yaml-cpp's block layout: sequences indented under their key.
    text = (path / "metadata.yaml").read_text()
    assert "\n  topics_with_message_count:\n    - topic_metadata:\n        name: /odom\n" in text
    assert '\n  compression_format: ""\n' in text


def test_rosbag2_metadata_record_matches_metadata_yaml(contract_bag: tuple[Path, list]) -> None:
    path, _ = contract_bag
    with open(path / "contract_0.mcap", "rb") as f:
        records = [(m.name, m.metadata) for m in make_reader(f).iter_metadata()]
    assert [name for name, _ in records] == ["quadsim", "rosbag2"]
    assert records[0][1] == {"scenario": "name: hover\nduration: 2.0  # s\n", "seed": "7"}
    assert list(records[1][1]) == ["serialized_metadata"]
    serialized = records[1][1]["serialized_metadata"]
    from_file = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert yaml.safe_load(serialized) == from_file
    assert serialized.startswith("version: 9\nstorage_identifier: mcap\n")


def test_empty_bag(tmp_path: Path) -> None:
    with BagWriter(tmp_path / "empty") as w:
        w.add_topic("/clock", "rosgraph_msgs/msg/Clock")
    info = yaml.safe_load((tmp_path / "empty" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["message_count"] == 0 and info["custom_data"] is None
    assert info["starting_time"] == {"nanoseconds_since_epoch": 2**63 - 1}  # rosbag2's time_point::max()
    assert info["topics_with_message_count"][0]["message_count"] == 0
    with RosbagsReader(tmp_path / "empty") as r:
        assert r.message_count == 0 and [c.topic for c in r.connections] == ["/clock"]
    with BagReader(tmp_path / "empty") as r:
        assert r.topics()[0].count == 0 and list(r.messages()) == []


# --------------------------------------------------------------------------------------------
# Schemas and channels
# --------------------------------------------------------------------------------------------


def _msg_text(type_name: str) -> str:
    pkg, _, name = type_name.split("/")
    for prefix in os.environ["AMENT_PREFIX_PATH"].split(os.pathsep):
        path = Path(prefix) / "share" / pkg / "msg" / f"{name}.msg"
        if path.is_file():
            return path.read_bytes().decode("utf-8")
    raise AssertionError(f"{type_name}.msg not installed")


def _transitive_deps(cls: type) -> set[str]:
    """Nested message types of ``cls`` from rclpy's introspection, as ``pkg/Type``."""
    out: set[str] = set()

    def visit(c: type) -> None:
        for typ in c.SLOT_TYPES:
            value = getattr(typ, "value_type", typ)
            if type(value).__name__ == "NamespacedType":
                name = f"{value.namespaces[0]}/{value.name}"
                if name not in out:
                    out.add(name)
                    visit(getattr(__import__(".".join(value.namespaces), fromlist=[value.name]), value.name))

    visit(cls)
    return out


def _sections(text: str) -> dict[str, str]:
    parts = text.split("\n" + SEP)
    out = {"": parts[0]}
    for part in parts[1:]:
        head, _, body = part.partition("\n")
        assert head.startswith("MSG: "), head
        out[head[5:]] = body
    return out


def test_schema_text_exact_for_vector3stamped(contract_bag: tuple[Path, list]) -> None:
    expected = (
        _msg_text("geometry_msgs/msg/Vector3Stamped")
        + f"\n{SEP}MSG: geometry_msgs/Vector3\n"
        + _msg_text("geometry_msgs/msg/Vector3")
        + f"\n{SEP}MSG: std_msgs/Header\n"
        + _msg_text("std_msgs/msg/Header")
        + f"\n{SEP}MSG: builtin_interfaces/Time\n"
        + _msg_text("builtin_interfaces/msg/Time")
    )
    assert schemas.message_definition("geometry_msgs/msg/Vector3Stamped") == ("ros2msg", expected)
    path, _ = contract_bag
    with BagReader(path) as reader:
        assert reader.definitions()["geometry_msgs/msg/Vector3Stamped"] == ("ros2msg", expected)


@pytest.mark.parametrize("type_name", sorted(set(CONTRACT.values())))
def test_schema_layout_and_rosbags_equivalence(type_name: str) -> None:
    encoding, text = schemas.message_definition(type_name)
    assert encoding == "ros2msg"
    own = _msg_text(type_name)
    assert text.startswith(own) and text.splitlines()[0] == own.splitlines()[0]
    sections = _sections(text)
    assert sections[""] == own
    deps = set(sections) - {""}
    assert deps == _transitive_deps(schemas.message_class(type_name))
    assert text.count(SEP) == len(deps)  # each dependency exactly once
    for dep, body in sections.items():
        if dep:
            pkg, name = dep.split("/")
            assert body == _msg_text(f"{pkg}/msg/{name}")
    # rosbags generates its own definition from its typestore: same types, same fields.
    theirs = _sections(TYPESTORE.generate_msgdef(type_name, ros_version=2)[0])
    assert set(theirs) == set(sections)
    for dep, body in sections.items():
        full = type_name if dep == "" else f"{dep.split('/')[0]}/msg/{dep.split('/')[1]}"
        assert get_types_from_msg(body, full) == get_types_from_msg(theirs[dep], full), dep


def test_schema_of_a_nested_type_odometry() -> None:
    text = schemas.message_definition("nav_msgs/msg/Odometry").text
    headers = re.findall(r"^MSG: (.*)$", text, flags=re.MULTILINE)
    # depth first, each file's dependencies in sorted order (rosbag2's std::set)
    assert headers == [
        "geometry_msgs/PoseWithCovariance",
        "geometry_msgs/Pose",
        "geometry_msgs/Point",
        "geometry_msgs/Quaternion",
        "geometry_msgs/TwistWithCovariance",
        "geometry_msgs/Twist",
        "geometry_msgs/Vector3",
        "std_msgs/Header",
        "builtin_interfaces/Time",
    ]
    assert text.splitlines()[0] == _msg_text("nav_msgs/msg/Odometry").splitlines()[0]
    assert all(line == "=" * 80 for line in re.findall(r"^=+$", text, flags=re.MULTILINE))


def test_channel_metadata(contract_bag: tuple[Path, list]) -> None:
    path, _ = contract_bag
    with BagReader(path) as reader:
        meta = reader.channel_metadata()
    assert set(meta) == set(CONTRACT)
    expected_default = (
        "- history: keep_last\n  depth: 10\n  reliability: reliable\n  durability: volatile\n"
        "  deadline:\n    sec: 9223372036\n    nsec: 854775807\n"
        "  lifespan:\n    sec: 9223372036\n    nsec: 854775807\n"
        "  liveliness: automatic\n"
        "  liveliness_lease_duration:\n    sec: 9223372036\n    nsec: 854775807\n"
        "  avoid_ros_namespace_conventions: false"
    )
    for topic, m in meta.items():
        assert list(m) == ["offered_qos_profiles", "topic_type_hash"]
        assert (
            m["topic_type_hash"]
            == schemas.type_hash(CONTRACT[topic])
            == TYPESTORE.hash_rihs01(CONTRACT[topic])
        )
        assert re.fullmatch(r"RIHS01_[0-9a-f]{64}", m["topic_type_hash"])
        if topic != "/imu":
            assert m["offered_qos_profiles"] == expected_default
    assert yaml.safe_load(meta["/imu"]["offered_qos_profiles"]) == [
        _expected_qos(BEST_EFFORT_KEEP_LAST_5_VOLATILE)
    ]
    assert qos_profiles_yaml([]) == "[]"


def test_sequence_numbers_count_per_channel(contract_bag: tuple[Path, list]) -> None:
    path, written = contract_bag
    seqs: dict[str, list[int]] = {}
    with open(path / "contract_0.mcap", "rb") as f:
        for _, channel, record in make_reader(f).iter_messages(log_time_order=True):
            seqs.setdefault(channel.topic, []).append(record.sequence)
    for topic in CONTRACT:
        n = sum(1 for w in written if w[0] == topic)
        assert seqs[topic] == list(range(1, n + 1)), topic


# --------------------------------------------------------------------------------------------
# CDR bytes: the serialize_message length bug and zeroed padding
# --------------------------------------------------------------------------------------------


def _joint_state_cdr_size(m: JointState, *, align_empty: bool) -> int:
    """Payload bytes by the XCDR1 rules (``align_empty``: also align an empty sequence's elements)."""

    def align(o: int, a: int) -> int:
        return (o + a - 1) // a * a

    o = 8  # stamp: int32 + uint32
    o = align(o, 4) + 4 + len(m.header.frame_id.encode()) + 1
    o = align(o, 4) + 4
    for name in m.name:
        o = align(o, 4) + 4 + len(name.encode()) + 1
    for seq in (m.position, m.velocity, m.effort):
        o = align(o, 4) + 4
        if len(seq) or align_empty:
            o = align(o, 8)
        o += 8 * len(seq)
    return o


def test_joint_state_length_bug_cause_and_fix() -> None:
    m = JointState()
    m.header.frame_id = "base_link"
    m.name = ["rotor_1", "rotor_2", "rotor_3", "rotor_4"]
    m.velocity = [1.0, 2.0, 3.0, 4.0]
    raw = serialize_message(m)
    assert len(raw) == 132 == 4 + _joint_state_cdr_size(m, align_empty=True)
    with pytest.raises(SerdeError, match="size mismatch"):
        TYPESTORE.deserialize_cdr(raw, "sensor_msgs/msg/JointState")
    fixed = schemas.cdr_fixer("sensor_msgs/msg/JointState")(raw)
    assert len(fixed) == 128 == 4 + _joint_state_cdr_size(m, align_empty=False)
    decoded = TYPESTORE.deserialize_cdr(bytes(fixed), "sensor_msgs/msg/JointState")
    assert bytes(TYPESTORE.serialize_cdr(decoded, "sensor_msgs/msg/JointState")) == bytes(fixed)
    assert deserialize_message(bytes(fixed), JointState) == m
    assert schemas.has_length_bug("sensor_msgs/msg/JointState")
    assert not schemas.has_length_bug("sensor_msgs/msg/Imu")  # fixed-size arrays only
    # Only the types with 8-byte sequences need cutting: without zeroing the others pass through.
    imu = serialize_message(Imu())
    assert schemas.cdr_fixer("sensor_msgs/msg/Imu", zero_padding=False)(imu) is imu


def test_joint_state_lengths_over_random_shapes() -> None:
    rng = np.random.default_rng(11)
    fix = schemas.cdr_fixer("sensor_msgs/msg/JointState")
    for _ in range(300):
        m = JointState()
        m.header.frame_id = "f" * int(rng.integers(0, 12))
        m.name = ["j" * int(rng.integers(0, 9)) for _ in range(int(rng.integers(0, 5)))]
        m.position, m.velocity, m.effort = (
            rng.normal(size=int(rng.integers(0, 3))).tolist() for _ in range(3)
        )
        raw = serialize_message(m)
        assert len(raw) == 4 + _joint_state_cdr_size(m, align_empty=True)
        fixed = fix(raw)
        assert len(fixed) == 4 + _joint_state_cdr_size(m, align_empty=False)
        decoded = TYPESTORE.deserialize_cdr(bytes(fixed), "sensor_msgs/msg/JointState")
        canonical = TYPESTORE.serialize_cdr(decoded, "sensor_msgs/msg/JointState")
        assert bytes(canonical) == bytes(fixed)


@pytest.mark.parametrize("type_name", sorted(set(CONTRACT.values())))
def test_fixed_bytes_equal_an_independent_serializer(type_name: str) -> None:
    rng = np.random.default_rng(3)
    fix = schemas.cdr_fixer(type_name)
    assert fix is not None
    for k in range(20):
        raw = serialize_message(make_message(type_name, rng, T0 + k))
        fixed = bytes(fix(raw))
        canonical = bytes(TYPESTORE.serialize_cdr(TYPESTORE.deserialize_cdr(fixed, type_name), type_name))
        assert fixed == canonical
        # only cut and zeroed: every byte kept is the serializer's or a zeroed padding byte
        assert len(raw) >= len(fixed)
        assert all(f == r or f == 0 for f, r in zip(fixed, raw[: len(fixed)], strict=True))
        if not schemas.has_length_bug(type_name):
            assert len(raw) - len(fixed) <= 3


def test_fixer_rejects_short_or_foreign_bytes() -> None:
    fix = schemas.cdr_fixer("sensor_msgs/msg/Imu")
    raw = serialize_message(Imu())
    with pytest.raises(CdrError):
        fix(raw[:-8])
    with pytest.raises(CdrError):
        fix(b"\x01\x00\x00\x00" + raw[4:])


def test_bags_are_reproducible(tmp_path: Path) -> None:
    write_contract_bag(tmp_path / "a" / "run", seed=5, steps=10)
    write_contract_bag(tmp_path / "b" / "run", seed=5, steps=10)
    first = (tmp_path / "a" / "run" / "run_0.mcap").read_bytes()
    assert first == (tmp_path / "b" / "run" / "run_0.mcap").read_bytes()
    meta = [(tmp_path / d / "run" / "metadata.yaml").read_text() for d in ("a", "b")]
    assert meta[0] == meta[1]


def test_bytes_messages_are_accepted_and_repaired(tmp_path: Path) -> None:
    m = JointState()
    m.name = ["rotor_1", "rotor_2", "rotor_3", "rotor_4"]
    m.velocity = [1.0, 2.0, 3.0, 4.0]
    with BagWriter(tmp_path / "raw", zero_padding=False) as w:
        w.add_topic("/rotors", "sensor_msgs/msg/JointState")
        w.write("/rotors", 10, serialize_message(m))
        w.write("/rotors", 20, m)
    with RosbagsReader(tmp_path / "raw") as r:
        datas = [raw for _, _, raw in r.messages()]
    assert [len(d) for d in datas] == [4 + _joint_state_cdr_size(m, align_empty=False)] * 2
    for d in datas:
        assert list(TYPESTORE.deserialize_cdr(d, "sensor_msgs/msg/JointState").velocity) == [
            1.0,
            2.0,
            3.0,
            4.0,
        ]


# --------------------------------------------------------------------------------------------
# Errors, overwrite, closing, crashes
# --------------------------------------------------------------------------------------------


def test_refuses_to_overwrite(tmp_path: Path) -> None:
    path = tmp_path / "run"
    write_contract_bag(path, steps=2)
    before = (path / "run_0.mcap").read_bytes()
    with pytest.raises(BagExistsError) as info:
        BagWriter(path)
    assert isinstance(info.value, FileExistsError) and str(path) in str(info.value)
    assert (path / "run_0.mcap").read_bytes() == before
    with BagWriter(path, overwrite=True) as w:
        w.add_topic("/clock", "rosgraph_msgs/msg/Clock")
        w.write("/clock", 5, Clock())
    with BagReader(path) as r:
        assert [(t.name, t.count) for t in r.topics()] == [("/clock", 1)]
    (path / "notes.txt").write_text("keep me")
    with pytest.raises(BagExistsError, match="not bag files"):
        BagWriter(path, overwrite=True)
    assert (path / "notes.txt").read_text() == "keep me" and (path / "metadata.yaml").exists()
    (tmp_path / "plain_file").write_text("x")
    with pytest.raises(BagExistsError):
        BagWriter(tmp_path / "plain_file", overwrite=True)


def test_unwritable_path_raises_before_writing(tmp_path: Path) -> None:
    blocker = tmp_path / "blocker"
    blocker.write_text("a file, not a directory")
    with pytest.raises(BagPathError) as info:
        BagWriter(blocker / "bag")
    assert isinstance(info.value, OSError) and str(blocker / "bag") in str(info.value)
    assert blocker.read_text() == "a file, not a directory"


def test_unknown_type_and_topic_errors(tmp_path: Path) -> None:
    with BagWriter(tmp_path / "err") as w:
        with pytest.raises(
            UnknownMessageTypeError, match=r"nope_msgs/msg/Nope.*share/nope_msgs/msg/Nope\.msg"
        ):
            w.add_topic("/x", "nope_msgs/msg/Nope")
        with pytest.raises(UnknownMessageTypeError, match="<package>/msg/<Type>"):
            w.add_topic("/x", "sensor_msgs/Imu")
        with pytest.raises(TopicError):
            w.add_topic("imu", "sensor_msgs/msg/Imu")
        cid = w.add_topic("/imu", "sensor_msgs/msg/Imu")
        assert w.add_topic("/imu", "sensor_msgs/msg/Imu") == cid
        with pytest.raises(TopicError):
            w.add_topic("/imu", "sensor_msgs/msg/FluidPressure")
        with pytest.raises(TopicError):
            w.write("/nope", 1, Imu())
        with pytest.raises(MessageTypeError):
            w.write("/imu", 1, FluidPressure())
        with pytest.raises(ValueError):
            w.write("/imu", -1, Imu())
        with pytest.raises(CdrError):
            w.write("/imu", 1, b"\x00\x01\x00\x00\x00")
        w.write("/imu", 7, Imu())
    with pytest.raises(BagClosedError):
        w.write("/imu", 8, Imu())
    with pytest.raises(BagClosedError):
        w.set_custom_data("late", "x")
    w.close()  # idempotent
    with BagReader(tmp_path / "err") as r:  # the failed calls left nothing behind
        assert [(t.name, t.type, t.count) for t in r.topics()] == [("/imu", "sensor_msgs/msg/Imu", 1)]
        assert list(r.definitions()) == ["sensor_msgs/msg/Imu"]


def test_context_manager_closes_on_exception(tmp_path: Path) -> None:
    path = tmp_path / "boom"
    with pytest.raises(RuntimeError, match="controller diverged"), BagWriter(path) as w:
        w.add_topic("/clock", "rosgraph_msgs/msg/Clock")
        for k in range(50):
            w.write("/clock", k * 1_000_000, make_message("rosgraph_msgs/msg/Clock", None, k * 1_000_000))
        raise RuntimeError("controller diverged")
    assert w.closed
    info = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["message_count"] == 50 and info["duration"] == {"nanoseconds": 49_000_000}
    with BagReader(path) as r:
        assert not r.recovered and r.message_count == 50
    with open(path / "boom_0.mcap", "rb") as f:
        assert make_reader(f).get_summary().statistics.message_count == 50


def test_chunks_bounded_by_size_and_time(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    with BagWriter(tmp_path / "small", chunk_size=4096) as w:
        w.add_topic("/odom", "nav_msgs/msg/Odometry")
        for k in range(200):
            w.write("/odom", k * 1_000_000, make_message("nav_msgs/msg/Odometry", rng, k))
    with open(tmp_path / "small" / "small_0.mcap", "rb") as f:
        summary = make_reader(f).get_summary()
    fix = schemas.cdr_fixer("nav_msgs/msg/Odometry")
    record = 31 + len(fix(serialize_message(make_message("nav_msgs/msg/Odometry", rng, 0))))
    # The first chunk also holds the Schema and the Channel record (mcap writes them there).
    schema, channel = summary.schemas[1], summary.channels[1]

    def text(value: str) -> int:
        return 4 + len(value.encode())

    head = 9 + 2 + text(schema.name) + text(schema.encoding) + 4 + len(schema.data)
    head += 9 + 4 + text(channel.topic) + text(channel.message_encoding) + 4
    head += sum(text(k) + text(v) for k, v in channel.metadata.items())
    sizes = [ci.uncompressed_size for ci in summary.chunk_indexes]
    sizes[0] -= head
    assert sum(sizes) == 200 * record
    assert all(4096 <= s < 4096 + record for s in sizes[:-1]) and 0 < sizes[-1] < 4096 + record
    assert len(sizes) == -(-200 // -(-4096 // record))  # ceil(200 / messages per chunk)
    with BagWriter(tmp_path / "slow") as w:  # 1 kHz of tiny messages: the 1 s bound closes chunks
        w.add_topic("/clock", "rosgraph_msgs/msg/Clock")
        for k in range(3500):
            w.write("/clock", k * 1_000_000, Clock())
    with open(tmp_path / "slow" / "slow_0.mcap", "rb") as f:
        indexes = make_reader(f).get_summary().chunk_indexes
    assert [ci.message_end_time - ci.message_start_time for ci in indexes] == [10**9] * 3 + [496_000_000]


@pytest.mark.slow
def test_crash_loses_at_most_the_pending_chunk(tmp_path: Path) -> None:
    rng = np.random.default_rng(2)
    w = BagWriter(tmp_path / "live")
    try:
        for topic in ("/odom", "/imu", "/rotors", "/clock"):
            w.add_topic(topic, CONTRACT[topic])
        written = []
        for k in range(3000):  # 3 s at 1 kHz
            for topic in ("/odom", "/imu", "/rotors", "/clock"):
                t = k * 1_000_000
                msg = make_message(CONTRACT[topic], rng, t)
                w.write(topic, t, msg)
                written.append((topic, t, msg))
        # What a crash now would leave on disk: the bytes written so far, no summary, no metadata.yaml.
        on_disk = (tmp_path / "live" / "live_0.mcap").read_bytes()
    finally:
        w.close()
    crashed = tmp_path / "crashed"
    crashed.mkdir()
    (crashed / "crashed_0.mcap").write_bytes(on_disk)
    with BagReader(crashed) as r:
        assert r.recovered and r.metadata is None
        got = list(r.messages())
        assert {t.name: t.type for t in r.topics()} == {
            t: CONTRACT[t] for t in ("/odom", "/imu", "/rotors", "/clock")
        }
    assert 0 < len(got) < len(written)
    for (topic, t, msg), (gtopic, _, gt, data) in zip(written, got, strict=False):
        assert (topic, t) == (gtopic, gt)
        assert deserialize_message(data, type(msg)) == msg
    lost = written[len(got) :]
    assert lost[-1][1] - lost[0][1] < 1_000_000_000  # less than one second of the run
    pending = sum(31 + len(schemas.cdr_fixer(CONTRACT[t])(serialize_message(m))) for t, _, m in lost)
    assert 0 < pending < 256 * 1024  # exactly the unfinished chunk
    # A torn write (file cut inside the last chunk) loses that chunk only.
    offset, chunk_starts = 8, []
    while offset < len(on_disk):
        if on_disk[offset] == 0x06:
            chunk_starts.append(offset)
        offset += 9 + int.from_bytes(on_disk[offset + 1 : offset + 9], "little")
    assert offset == len(on_disk) and len(chunk_starts) >= 2
    (crashed / "crashed_0.mcap").write_bytes(on_disk[: chunk_starts[-1] + 100])
    with BagReader(crashed) as r:
        torn = list(r.messages())
    assert 0 < len(torn) < len(got)
    assert [(m[0], m[2]) for m in torn] == [(w_[0], w_[1]) for w_ in written[: len(torn)]]


def test_not_a_bag(tmp_path: Path) -> None:
    from quadsim.bags.format import BagFormatError

    (tmp_path / "x.mcap").write_bytes(b"not an mcap file at all")
    with pytest.raises(BagFormatError, match=r"x\.mcap"):
        BagReader(tmp_path / "x.mcap")
    with pytest.raises(BagPathError):
        BagReader(tmp_path / "missing")
    (tmp_path / "emptydir").mkdir()
    with pytest.raises(BagFormatError):
        BagReader(tmp_path / "emptydir")


def test_qos_profile_validation_and_parsing() -> None:
    from quad_common.params import ParameterError

    with pytest.raises(ParameterError):
        QosProfile(reliability="sometimes")  # type: ignore[arg-type]
    with pytest.raises(ParameterError):
        QosProfile(depth=0)
    assert QosProfile(history="keep_all", depth=0).history == "keep_all"
    v8 = {"history": 1, "depth": 7, "reliability": 2, "durability": 1}
    assert QosProfile.from_rosbag2(v8) == QosProfile("best_effort", "transient_local", "keep_last", 7)
    assert QosProfile.from_rosbag2(QosProfile(depth=3).rosbag2_mapping()) == QosProfile(depth=3)


# --------------------------------------------------------------------------------------------
# Crash recovery
# --------------------------------------------------------------------------------------------


def test_a_bag_never_closed_still_holds_the_custom_data_of_its_opening(tmp_path: Path) -> None:
    writer = BagWriter(tmp_path / "crashed", custom_data={"quadsim.scenario_name": "hover"})
    writer.add_topic("/clock", "rosgraph_msgs/msg/Clock")
    writer._finish_chunk()  # what a crash leaves: chunks on disk, no summary, no metadata.yaml
    writer._file.close()
    with BagReader(tmp_path / "crashed") as reader:
        assert reader.recovered
        assert reader.custom_data == {"quadsim.scenario_name": "hover"}


def test_a_failed_write_closes_the_writer_keeps_what_is_on_disk_and_says_so(tmp_path: Path) -> None:
    """Disk full mid-run: the write that fails raises BagWriteError (an OSError naming the file),
    every later write raises it again, close() is quiet, and the chunks already on disk read back."""
    import errno

    rng = np.random.default_rng(2)
    w = BagWriter(tmp_path / "full", chunk_size=4096)
    w.add_topic("/odom", "nav_msgs/msg/Odometry")
    written = 0
    for k in range(60):  # several chunks reach the disk
        w.write("/odom", k * 1_000_000, make_message("nav_msgs/msg/Odometry", rng, k))
        written += 1

    def full(data: Any) -> int:
        raise OSError(errno.ENOSPC, "No space left on device")

    w._file.write = full
    with pytest.raises(BagWriteError) as exc:
        for k in range(60, 400):
            w.write("/odom", k * 1_000_000, make_message("nav_msgs/msg/Odometry", rng, k))
    assert exc.value.errno == errno.ENOSPC and exc.value.filename == str(w.mcap_path)
    assert "No space left on device" in str(exc.value) and isinstance(exc.value, OSError)
    assert w.failed is exc.value
    with pytest.raises(BagWriteError):
        w.write("/odom", 10**9, make_message("nav_msgs/msg/Odometry", rng, 0))
    w.close()  # quiet: nothing more can be written
    assert w.closed
    with BagReader(tmp_path / "full") as reader:
        assert reader.recovered
        stamps = [s for _t, _ty, s, _d in reader.messages()]
    assert stamps == [k * 1_000_000 for k in range(len(stamps))] and 0 < len(stamps) <= written
