"""The loss check of benchmarks/run_recorder.py: a bag against its source, per topic."""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.run_recorder import compare, digest, fly_bag  # noqa: E402
from quadsim.bags.reader import BagReader  # noqa: E402
from quadsim.bags.writer import BagWriter  # noqa: E402
from quadsim.sim.record import CONTRACT_QOS_PROFILE  # noqa: E402


def test_compare_finds_each_missing_extra_and_altered_message(tmp_path: Path) -> None:
    source = tmp_path / "source"
    sim, n = fly_bag("paper-sim-feasible", source, duration=0.05)
    src = digest(source)
    assert sim == 0.05  # 50 steps of 1 ms (stamped 0 ... 49 ms)
    assert src.messages == n
    assert len(src.stamps) == 17
    assert len(src.stamps["/quad/odom"]) == 50  # 1 kHz: one per step
    assert list(src.stamps["/quad/odom"]) == [i * 1_000_000 for i in range(50)]
    assert compare(src, src).none

    # A "recording" without the 3rd /quad/odom, with one /quad/motor_cmd twice and one /quad/imu
    # byte flipped.
    copy = tmp_path / "copy"
    seen: dict[str, int] = {}
    with BagReader(source) as reader, BagWriter(copy) as writer:
        for t in reader.topics():
            writer.add_topic(t.name, t.type, CONTRACT_QOS_PROFILE)
        for topic, _type, stamp, data in reader.messages():
            k = seen[topic] = seen.get(topic, 0) + 1
            data = bytes(data)
            if topic == "/quad/odom" and k == 3:
                dropped = stamp
                continue
            if topic == "/quad/imu" and k == 2:
                data = data[:-9] + bytes([data[-9] ^ 0x01]) + data[-8:]
            writer.write(topic, stamp, data, exact=True)
            if topic == "/quad/motor_cmd" and k == 5:
                writer.write(topic, stamp, data, exact=True)
    loss = compare(src, digest(copy))
    assert loss.missing == {"/quad/odom": 1}
    assert loss.where["/quad/odom"] == (dropped * 1e-9, dropped * 1e-9) == (0.002, 0.002)
    assert loss.extra == {"/quad/motor_cmd": 1}
    assert loss.corrupt == ["/quad/imu"]
    assert loss.lost == 1
    assert not loss.none
