"""quadsim info: counts, rates and gaps of a bag, and what a damaged bag still gives."""

from __future__ import annotations

from pathlib import Path

from quad_common import msgs
from quadsim.bag import BagWriter
from quadsim.cli import main
from quadsim.flight import fly
from quadsim.info import bag_info
from quadsim.record import BagSink
from quadsim.scenario import load_scenario


def _clock_bag(path: Path, stamps: list[int]) -> None:
    with BagWriter(path, custom_data={"quadsim.scenario_name": "synthetic"}) as w:
        w.add_topic("/clock", "rosgraph_msgs/msg/Clock")
        msg = msgs.new_message("clock")
        for s in stamps:
            w.write("/clock", s, msgs.fill_clock(msg, s))


def test_counts_rate_and_gaps_by_the_stamp_grid(tmp_path: Path) -> None:
    ms = 1_000_000
    stamps = [k * 10 * ms for k in range(100) if k not in (20, 21, 22, 50)]
    _clock_bag(tmp_path / "b", stamps)
    info = bag_info(tmp_path / "b")
    (topic,) = info.topics
    assert topic.count == 96
    assert topic.period_s == 0.01
    assert topic.gaps == 4
    assert topic.disorder == 0
    assert abs(topic.rate_hz - 95 / 0.99) < 1e-9
    assert info.scenario == "synthetic" and not info.recovered


def test_a_bag_cut_short_is_read_to_its_last_chunk_and_says_so(tmp_path: Path, capsys) -> None:
    scenario = load_scenario("hover", duration=2.0)
    with BagSink(tmp_path / "run", scenario) as sink:
        fly(scenario, sink=sink)
    full = bag_info(tmp_path / "run")
    mcap = tmp_path / "run" / "run_0.mcap"
    (tmp_path / "run" / "metadata.yaml").unlink()
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) // 2])
    cut = bag_info(tmp_path / "run")
    assert cut.recovered
    assert 0 < cut.messages < full.messages
    assert cut.scenario == "hover"  # the scenario is written at open, not only at close
    assert main(["info", str(tmp_path / "run")]) == 0
    out = capsys.readouterr().out
    assert "RECOVERED" in out and f"{cut.messages} messages" in out and "The end is missing" in out


def test_a_missing_bag_names_the_path(tmp_path: Path, capsys) -> None:
    assert main(["info", str(tmp_path / "nope")]) == 2
    assert str(tmp_path / "nope") in capsys.readouterr().err
