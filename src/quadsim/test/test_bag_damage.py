"""Damaged and hostile bags: quadsim info, analyze, play and replay-check on each (issue 17).

A recorded bag (0.08 s of paper-sim-feasible, direct, 4 KiB chunks: about 10, each followed by
17 message indexes) is damaged in every region -- bit flips in the header, the chunks (schemas
and channels live in the first), the message indexes, the metadata records, the summary
(schemas, channels, statistics, chunk indexes, metadata indexes, offsets) and the footer;
truncation at every record boundary and inside records; a wrong or missing metadata.yaml; a
schema that does not match its messages; messages whose CDR is short or long; a chunk that
claims a huge size -- and each tool must hold the contract: no traceback, no hang, memory
within a small multiple of the file; either a non-zero exit with one line naming the file and
what is wrong, or the readable part used and the loss said; and never a message that is not the
recorded one.

Hypothesis runs derandomized with few examples in CI (a few seconds per property); the long
profile, ``HYPOTHESIS_PROFILE=bag-fuzz-long``, tries thousands.
"""

from __future__ import annotations

import io
import os
import shutil
import struct
import tracemalloc
import zlib
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path
from typing import Any

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mcap.writer import Writer

from quad_common import cdr
from quad_common.topics import CONTRACT, resolve
from quadsim import cli
from quadsim.bags.format import BagError
from quadsim.bags.reader import BagReader
from quadsim.graph import player, replay
from quadsim.sim.flight import fly
from quadsim.sim.record import CONTRACT_QOS_PROFILE, open_bag
from quadsim.sim.scenario import load_scenario
from quadsim.study.loader import load_flight
from quadsim.study.metrics import metrics

settings.register_profile(
    "bag-fuzz",
    max_examples=12,
    derandomize=True,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
settings.register_profile(
    "bag-fuzz-long",
    max_examples=3000,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
# Slow: fuzzing. In this process: the player publishes into a stand-in node, replay-check stops
# before its nodes (the tier rule would take quadsim.graph for a node graph).
pytestmark = pytest.mark.slow
PROFILE = "bag-fuzz-long" if os.environ.get("HYPOTHESIS_PROFILE") == "bag-fuzz-long" else "bag-fuzz"

NAMES = {t.key: resolve(t.name, "/quad") for t in CONTRACT}


class _Collect:
    def __init__(self) -> None:
        self.items: list[tuple[str, int, bytes]] = []

    def write(self, key: str, stamp_ns: int, value: object) -> None:
        self.items.append((NAMES[key], stamp_ns, cdr.ENCODE[key](value)))

    def close(self) -> None:
        pass


@pytest.fixture(scope="module")
def pristine(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """The recorded bag, its messages and the byte ranges of its top-level records."""
    sc = load_scenario("paper-sim-feasible", [], duration=0.08)
    sink = _Collect()
    fly(sc, sink=sink)
    path = tmp_path_factory.mktemp("pristine") / "run"
    writer = open_bag(path, sc, mode="direct", chunk_size=4096)
    for topic in CONTRACT:
        writer.add_topic(NAMES[topic.key], topic.type_name, CONTRACT_QOS_PROFILE)
    for name, stamp, data in sink.items:
        writer.write(name, stamp, data, exact=True)
    writer.close()
    data = (path / "run_0.mcap").read_bytes()
    records, pos = [], 8
    while pos < len(data) - 8:
        length = int.from_bytes(data[pos + 1 : pos + 9], "little")
        records.append((data[pos], pos, pos + 9 + length))
        pos += 9 + length
    assert pos == len(data) - 8
    with BagReader(path) as r:
        messages = {(t, s, bytes(d)) for t, _ty, s, d in r.messages()}
    assert len(messages) == len(sink.items) > 600
    assert sum(1 for op, _, _ in records if op == 0x06) >= 8
    return {"path": path, "data": data, "records": records, "messages": messages, "scenario": sc}


def _damaged_copy(pristine: dict[str, Any], tmp: Path, data: bytes, name: str = "run") -> Path:
    bag = tmp / name
    if bag.exists():
        shutil.rmtree(bag)
    bag.mkdir(parents=True)
    shutil.copy(pristine["path"] / "metadata.yaml", bag / "metadata.yaml")
    (bag / f"{name}_0.mcap").write_bytes(data)
    if name != "run":
        text = (bag / "metadata.yaml").read_text().replace("run_0.mcap", f"{name}_0.mcap")
        (bag / "metadata.yaml").write_text(text)
    return bag


def _cli(*argv: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        code = cli.main(list(argv))
    return code, out.getvalue(), err.getvalue()


def _traced(*argv: str) -> tuple[int, str, str, int]:
    """:func:`_cli` and the peak of the memory Python allocated meanwhile, bytes."""
    tracemalloc.start()
    try:
        code, out, err = _cli(*argv)
        return code, out, err, tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


class _FakePublisher:
    def __init__(self, sent: list) -> None:
        self.sent = sent

    def publish(self, data: Any) -> None:
        self.sent.append(data)

    def get_subscription_count(self) -> int:
        return 1

    def wait_for_all_acked(self, timeout: Any) -> bool:
        return True


class _FakeNode:
    """What player.play needs of an rclpy node: publishers that keep what they are given."""

    def __init__(self) -> None:
        self.sent: dict[str, list] = {}

    def create_publisher(self, cls: type, topic: str, qos: Any, **options: Any) -> _FakePublisher:
        return _FakePublisher(self.sent.setdefault(topic, []))


def check_contract(bag: Path, pristine: dict[str, Any], monkeypatch: pytest.MonkeyPatch) -> None:
    """Every tool on ``bag``: the contract of the module docstring."""
    full = len(pristine["messages"])
    # The reader: only recorded messages; fewer than recorded only with the loss said.
    try:
        with BagReader(bag) as r:
            got = [(t, s, bytes(d)) for t, _ty, s, d in r.messages(check=True)]
            said = r.recovered or bool(r.damage)
            lines = [str(d) for d in r.damage]
    except BagError as exc:
        assert str(bag) in str(exc) and "\n" not in str(exc)
        got, said, lines = None, True, []
    if got is not None:
        assert set(got) <= pristine["messages"], "a message that was not recorded came out"
        assert len(got) == len(set(got))
        if len(got) < full:
            assert said, "messages were lost and nothing says so"
        assert all(str(bag) in line and "\n" not in line for line in lines)

    # quadsim info
    code, out, err = _cli("info", str(bag))
    assert code in (0, 2)
    if code == 2:
        assert err.count("\n") == 1 and str(bag) in err and not out
    else:
        n = int(out.split("\nmessages  ")[1].split()[0])
        assert n <= full
        if n < full:
            assert "RECOVERED" in out or "DAMAGED" in out

    # quadsim analyze (the reading and the metrics; the figures are test_analysis' business)
    try:
        flight = load_flight(bag)
    except BagError as exc:
        assert str(bag) in str(exc)
    else:
        m = metrics(flight)
        if sum(len(v) for v in flight.stamps.values()) < full:
            assert flight.recovered or flight.damage
            assert m["warnings"]

    # quadsim play (publishing into a stand-in node, as fast as it can)
    node = _FakeNode()
    try:
        stats = player.play(bag, player.PlayOptions(rate=1e9), node)
    except BagError as exc:
        assert str(bag) in str(exc)
    else:
        sent = sum(len(v) for v in node.sent.values())
        assert sent == sum(stats.counts.values()) <= full
        if sent < full:
            assert stats.damage or BagReader(bag).recovered

    # quadsim replay-check (the reading: the nodes are test_replay's business)
    monkeypatch.setattr(replay, "_replay_one", lambda *a, **k: None)
    try:
        result = replay.replay_check(bag, ["position", "attitude"])
    except (BagError, replay.ReplayError) as exc:
        assert "\n" not in str(exc)
    else:
        assert isinstance(result.notes, list)


# -- bit flips ---------------------------------------------------------------------------------

REGIONS = ("Header", "Metadata", "Chunk", "Message Index", "Data End", "Schema", "Channel", "Statistics",
           "Chunk Index", "Metadata Index", "Summary Offset", "Footer")  # fmt: skip
_OPCODE = {1: "Header", 2: "Footer", 3: "Schema", 4: "Channel", 6: "Chunk", 7: "Message Index",
           8: "Chunk Index", 0x0B: "Statistics", 0x0C: "Metadata", 0x0D: "Metadata Index",
           0x0E: "Summary Offset", 0x0F: "Data End"}  # fmt: skip


@settings(settings.get_profile(PROFILE))
@given(region=st.sampled_from(REGIONS), where=st.floats(0.0, 1.0, exclude_max=True), bit=st.integers(0, 7),
       which=st.integers(0, 10_000))  # fmt: skip
def test_a_bit_flip_in_any_region(
    pristine: dict[str, Any], tmp_path: Path, monkeypatch: pytest.MonkeyPatch, region: str, where: float,
    bit: int, which: int,
) -> None:  # fmt: skip
    spans = [(a, b) for op, a, b in pristine["records"] if _OPCODE.get(op) == region]
    a, b = spans[which % len(spans)]
    data = bytearray(pristine["data"])
    data[a + int(where * (b - a))] ^= 1 << bit
    check_contract(_damaged_copy(pristine, tmp_path, bytes(data)), pristine, monkeypatch)


def test_a_flip_in_a_chunk_payload_loses_that_chunk_and_says_where(
    pristine: dict[str, Any], tmp_path: Path
) -> None:
    _, a, b = [r for r in pristine["records"] if r[0] == 0x06][5]
    data = bytearray(pristine["data"])
    data[(a + b) // 2] ^= 0x10
    bag = _damaged_copy(pristine, tmp_path, bytes(data))
    code, out, _ = _cli("info", str(bag))
    assert code == 0
    damaged = [ln for ln in out.splitlines() if ln.startswith("  ") and "run_0.mcap" in ln]
    assert len(damaged) == 1 and f"at byte {a}: chunk 6 of" in damaged[0] and "messages lost" in damaged[0]
    with BagReader(bag) as r:
        n = sum(1 for _ in r.messages())
        assert r.lost == len(pristine["messages"]) - n > 0  # exactly what the chunk's index listed
        assert f"{r.lost} messages lost" in damaged[0]


# -- truncation --------------------------------------------------------------------------------


def test_truncation_at_every_record_boundary_and_inside_each_record(
    pristine: dict[str, Any], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    records = pristine["records"]
    inside = [r for r in records if r[0] != 0x07] + [r for r in records if r[0] == 0x07][
        :17
    ]  # one chunk's MIs
    cuts = sorted(
        {a for _, a, _ in records} | {c for _, a, b in inside for c in ((a + b) // 2, a + 5)} | {3, 8, 12}
    )
    previous = -1
    for cut in cuts:
        bag = _damaged_copy(pristine, tmp_path, pristine["data"][:cut])
        if cut < 8:
            with pytest.raises(BagError, match="not even the MCAP magic"):
                BagReader(bag)
            continue
        with BagReader(bag) as r:
            assert r.recovered
            n = sum(1 for _ in r.messages())
        assert n >= previous or cut <= 17  # a longer prefix never reads fewer messages
        previous = n
    for cut in cuts[:: max(1, len(cuts) // 12)]:  # the tools on a dozen of them
        check_contract(_damaged_copy(pristine, tmp_path, pristine["data"][:cut]), pristine, monkeypatch)


@settings(settings.get_profile(PROFILE))
@given(fraction=st.floats(0.0, 1.0, exclude_max=True))
def test_truncation_anywhere(
    pristine: dict[str, Any], tmp_path: Path, monkeypatch: pytest.MonkeyPatch, fraction: float
) -> None:
    data = pristine["data"]
    check_contract(
        _damaged_copy(pristine, tmp_path, data[: int(fraction * len(data))]), pristine, monkeypatch
    )


# -- metadata.yaml -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    "text",
    [None, "", "not: [yaml", "- a list\n", "rosbag2_bagfile_information: 3\n",
     "rosbag2_bagfile_information:\n  relative_file_paths: [elsewhere.mcap]\n", "&a [*a]", "wrong counts"],
    ids=["missing", "empty", "not-yaml", "a-list", "no-mapping", "names-a-missing-file", "alias-loop",
         "wrong-counts"],
)  # fmt: skip
def test_a_wrong_or_missing_metadata_yaml(
    pristine: dict[str, Any], tmp_path: Path, monkeypatch: pytest.MonkeyPatch, text: str | None
) -> None:
    bag = _damaged_copy(pristine, tmp_path, pristine["data"])
    meta = bag / "metadata.yaml"
    if text is None:
        meta.unlink()
    elif text == "wrong counts":
        doc = yaml.safe_load(meta.read_text())
        doc["rosbag2_bagfile_information"]["message_count"] = 7
        doc["rosbag2_bagfile_information"]["custom_data"]["quadsim.scenario_name"] = "not-this-one"
        meta.write_text(yaml.safe_dump(doc))
    else:
        meta.write_text(text)
    with BagReader(bag) as r:
        assert sum(1 for _ in r.messages()) == len(pristine["messages"])  # the MCAP file is sound
        assert r.custom_data["quadsim.scenario_name"] == "paper-sim-feasible"
        if text is not None:
            assert [d.part for d in r.damage] == ["metadata.yaml"] and str(meta) in str(r.damage[0])
    check_contract(bag, pristine, monkeypatch)


# -- foreign writers: schemas that do not match, short and long CDR, huge claims --------------------


def _rewrite(pristine: dict[str, Any], path: Path, *, schema_of: dict[str, tuple[str, bytes]] | None = None,
             message: Any = None) -> Path:  # fmt: skip
    """The pristine bag's messages through mcap's writer, with a schema replaced per topic
    (``topic -> (name, text)``) and each message passed through ``message(topic, k, data)``."""
    path.mkdir(parents=True)
    with BagReader(pristine["path"]) as r, open(path / f"{path.name}_0.mcap", "wb") as f:
        w = Writer(f, chunk_size=8192)
        w.start("ros2", "test")
        defs = r.definitions()
        ids = {}
        for t in r.topics():
            name, text = (schema_of or {}).get(t.name, (t.type, defs[t.type][1].encode()))
            sid = w.register_schema(name, "ros2msg", text)
            ids[t.name] = w.register_channel(t.name, "cdr", sid, r.channel_metadata()[t.name])
        seen: dict[str, int] = {}
        for topic, _ty, stamp, data in r.messages():
            k = seen[topic] = seen.get(topic, 0) + 1
            data = message(topic, k, bytes(data)) if message else bytes(data)
            w.add_message(ids[topic], stamp, data, stamp, k)
        w.add_metadata("quadsim", r.custom_data)
        w.finish()
    return path


def test_a_schema_that_does_not_match_its_messages(
    pristine: dict[str, Any], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    with BagReader(pristine["path"]) as r:
        defs = r.definitions()
    vec = defs["geometry_msgs/msg/Vector3Stamped"][1].encode()
    # /quad/odom: named Odometry, defined as Vector3Stamped; /quad/imu: named Vector3Stamped.
    swap = {
        "/quad/odom": ("nav_msgs/msg/Odometry", vec),
        "/quad/imu": ("geometry_msgs/msg/Vector3Stamped", vec),
    }
    bag = _rewrite(pristine, tmp_path / "mismatch", schema_of=swap)
    with BagReader(bag) as r:
        got = list(r.messages(check=True))
        topics = {t for t, *_ in got}
        reasons = {d.topic: d.reason for d in r.damage}
    assert "/quad/odom" not in topics and "/quad/imu" not in topics and "/quad/ground_truth/odom" in topics
    assert "other fields than the installed one" in reasons["/quad/odom"]
    assert "bytes past the end of its geometry_msgs/msg/Vector3Stamped CDR payload" in reasons["/quad/imu"]
    check_contract(bag, pristine, monkeypatch)


def test_messages_whose_cdr_is_short_or_long(
    pristine: dict[str, Any], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def damage(topic: str, k: int, data: bytes) -> bytes:
        if topic == "/quad/odom" and k % 7 == 3:
            return data[: len(data) // 2]
        if topic == "/quad/motor_cmd" and k % 5 == 1:
            return data + bytes(64)
        return data

    bag = _rewrite(pristine, tmp_path / "cdr", message=damage)
    with BagReader(bag) as r:
        got = [(t, s, bytes(d)) for t, _ty, s, d in r.messages(check=True)]
        rejected = {d.topic: d for d in r.damage}
    odom = [m for m in pristine["messages"] if m[0] == "/quad/odom"]
    assert rejected["/quad/odom"].lost == sum(1 for k in range(1, len(odom) + 1) if k % 7 == 3)
    assert "too short" in rejected["/quad/odom"].reason
    assert "64 bytes past the end" in rejected["/quad/motor_cmd"].reason
    assert set(got) <= pristine["messages"]
    code, out, _ = _cli("info", str(bag))
    assert code == 0 and "DAMAGED: 2 parts" in out
    check_contract(bag, pristine, monkeypatch)


@pytest.mark.parametrize("claim", [1 << 40, (1 << 64) - 1, 300 << 20])
def test_a_chunk_that_claims_a_huge_size(
    pristine: dict[str, Any], tmp_path: Path, monkeypatch: pytest.MonkeyPatch, claim: int
) -> None:
    _, a, _ = [r for r in pristine["records"] if r[0] == 0x06][2]
    data = bytearray(pristine["data"])
    struct.pack_into("<Q", data, a + 9 + 16, claim)  # the chunk's uncompressed_size
    bag = _damaged_copy(pristine, tmp_path, bytes(data))
    code, out, _, peak = _traced("info", str(bag))
    assert code == 0 and "claims" in out and "chunk 3 of" in out
    assert peak < 8 * len(data) + (20 << 20)  # the file, a chunk, the stamps: not the claim
    check_contract(bag, pristine, monkeypatch)


@pytest.mark.parametrize("field", ["record length", "string length", "chunk record length"])
def test_huge_lengths_allocate_nothing_of_their_size(
    pristine: dict[str, Any], tmp_path: Path, field: str
) -> None:
    data = bytearray(pristine["data"])
    meta = next(a for op, a, _ in pristine["records"] if op == 0x0C)
    chunk = [a for op, a, _ in pristine["records"] if op == 0x06][1]
    if field == "record length":
        struct.pack_into("<Q", data, meta + 1, (1 << 62))
    elif field == "string length":
        struct.pack_into("<I", data, meta + 9, 0xFFFFFFF0)  # the metadata record's name
    else:
        struct.pack_into("<Q", data, chunk + 1, (1 << 63))
    # the summary CRC still holds; no footer either: both ways of reading are tried
    for blob in (bytes(data), bytes(data[: len(data) // 2])):
        bag = _damaged_copy(pristine, tmp_path, blob)
        code, _, err, peak = _traced("info", str(bag))
        assert code in (0, 2) and (code == 0 or err.count("\n") == 1)
        assert peak < 8 * len(blob) + (20 << 20)


def test_not_a_bag_at_all_is_one_line_and_exit_2(tmp_path: Path) -> None:
    magic = b"\x89MCAP0\r\n"
    blobs = {"empty": b"", "text": b"hello", "zeros": bytes(4096), "magic-only": magic,
             "magic-garbage": magic + bytes(range(256)) * 20}  # fmt: skip
    for name, blob in blobs.items():
        f = tmp_path / f"{name}.mcap"
        f.write_bytes(blob)
        code, out, err = _cli("info", str(f))
        if code == 0:  # only a file that could be a writer killed at once
            assert name == "magic-only" and "RECOVERED" in out
            continue
        assert code == 2 and err.count("\n") == 1 and str(f) in err, (name, err)
        code, _, err = _cli("analyze", str(f), "--out", str(tmp_path / "out"))
        assert code == 2 and err.count("\n") == 1 and str(f) in err


def test_the_cli_on_damaged_bags(pristine: dict[str, Any], tmp_path: Path) -> None:
    """analyze, play and replay-check through the command line, as a user runs them."""
    chunks = [r for r in pristine["records"] if r[0] == 0x06]
    data = bytearray(pristine["data"])
    _, a, b = chunks[len(chunks) // 2]
    data[(a + b) // 2] ^= 0x01
    bag = _damaged_copy(pristine, tmp_path, bytes(data), "flip")
    code, out, err = _cli("analyze", str(bag), "--out", str(tmp_path / "an"), "--json")
    assert code == 0
    import json

    m = json.loads(out)
    assert m["damage"] and "the bag is damaged" in m["warnings"][0] and m["lost"] > 0
    code, out, err = _cli("replay-check", str(bag), "--nodes", "position")
    assert "compared up to t = " in out and code == 0, (out, err)
    # Every chunk damaged: nothing readable, one line, exit 2.
    for _, a, b in chunks:
        data[(a + b) // 2 + 1] ^= 0x01
    dead = _damaged_copy(pristine, tmp_path, bytes(data), "dead")
    for argv in (["info"], ["analyze"], ["play", "--rate", "1000"], ["replay-check"]):
        code, out, err = _cli(*argv, str(dead))
        assert code == 2 and err.count("\n") == 1 and str(dead) in err and "no message readable" in err, (
            argv,
            err,
        )


def test_crc_of_an_intact_bag_is_checked_and_holds(pristine: dict[str, Any]) -> None:
    data = pristine["data"]
    end = next(a for op, a, _ in pristine["records"] if op == 0x0F)
    assert int.from_bytes(data[end + 9 : end + 13], "little") == zlib.crc32(data[:end])
    with BagReader(pristine["path"]) as r:
        assert sum(1 for _ in r.messages(check=True)) == len(pristine["messages"])
        assert r.damage == [] and r.lost == 0 and not r.recovered
