"""benchmarks/handmade_bag.py: the hand-made record writer the bag benchmark times beside mcap's.

Its bags must hold what the product's hold (else the benchmark would compare unlike work): the
same messages, metadata.yaml, custom data and summary counts, read back by BagReader, rosbags and
mcap's reader, from the same 0.3 s of paper-sim-feasible.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from mcap.reader import make_reader
from rosbags.rosbag2 import Reader as RosbagsReader

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks import run_recorder  # noqa: E402
from benchmarks.bag_writer import contract_messages, time_writer  # noqa: E402
from benchmarks.handmade_bag import HandmadeBagWriter  # noqa: E402
from quadsim.bags.reader import BagReader  # noqa: E402
from quadsim.bags.writer import BagWriter  # noqa: E402


def _summary(path: Path) -> tuple[int, dict[int, int], int, list[str]]:
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        stats = reader.get_summary().statistics
        names = [m.name for m in reader.iter_metadata()]
    return stats.message_count, dict(stats.channel_message_counts), stats.schema_count, names


def test_the_hand_made_writer_writes_the_bag_the_library_writes(tmp_path: Path) -> None:
    items = contract_messages(0.3)
    for exact in (True, False):
        a, b = tmp_path / f"lib{exact}" / "run", tmp_path / f"hand{exact}" / "run"
        time_writer(BagWriter, items, a, exact)
        time_writer(HandmadeBagWriter, items, b, exact)
        assert (a / "metadata.yaml").read_text() == (b / "metadata.yaml").read_text()
        with BagReader(a) as ra, BagReader(b) as rb:
            got = [(t, s, bytes(d)) for t, _ty, s, d in ra.messages()]
            assert got == [(t, s, bytes(d)) for t, _ty, s, d in rb.messages()]
            assert ra.custom_data == rb.custom_data == {"quadsim.mode": "benchmark"}
            assert ra.topics() == rb.topics() and not ra.recovered and not rb.recovered
        assert sorted(got, key=lambda m: m[1]) == sorted(items, key=lambda m: m[1])
        assert _summary(a / "run_0.mcap") == _summary(b / "run_0.mcap")
        with RosbagsReader(b) as r:
            assert sum(1 for _ in r.messages()) == len(items)


def test_the_recorder_launched_with_the_hand_made_writer_writes_through_it() -> None:
    """The prefix bag_writer.py puts before the recorder's launch makes the recorder, run as the
    launch runs it (runpy), write through the hand-made writer; and the whole launch compiles."""
    compile(run_recorder._HANDMADE + run_recorder._LAUNCH, "<launch>", "exec")
    probe = (
        run_recorder._HANDMADE
        + "import runpy\n"
        + "g = runpy.run_module('quadsim.graph.recorder', run_name='probe')\n"
        + "print(g['BagWriter'].__module__, g['BagWriter'].__name__)\n"
    )
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["benchmarks.handmade_bag", "HandmadeBagWriter"]
