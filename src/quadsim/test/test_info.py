"""quadsim info: counts, rates and gaps of a bag, and what a damaged bag still gives."""

from __future__ import annotations

import io
import re
import sys
from pathlib import Path

from quad_ros import msgs
from quadsim.bags.info import bag_info
from quadsim.bags.reader import BagReader
from quadsim.bags.writer import BagWriter
from quadsim.cli import main
from quadsim.sim.flight import fly
from quadsim.sim.record import BagSink
from quadsim.sim.scenario import load_scenario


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


def test_a_bag_cut_at_60_percent_is_read_to_its_last_chunk_and_says_so(tmp_path: Path, capsys) -> None:
    scenario = load_scenario("hover", duration=2.0)
    with BagSink(tmp_path / "run", scenario) as sink:
        fly(scenario, sink=sink)
    full = bag_info(tmp_path / "run")
    with BagReader(tmp_path / "run") as reader:
        full_stamps = [(topic, t) for topic, _, t, _ in reader.messages()]
    mcap = tmp_path / "run" / "run_0.mcap"
    (tmp_path / "run" / "metadata.yaml").unlink()
    data = mcap.read_bytes()
    mcap.write_bytes(data[: int(len(data) * 0.6)])
    cut = bag_info(tmp_path / "run")
    assert cut.recovered and not full.recovered
    assert 0.5 < cut.messages / full.messages < 0.7  # about 60 % of the bytes: about 60 % of the messages
    # The recovered part is the bag's first messages: per topic, the first counts of the full bag.
    prefix = full_stamps[: cut.messages]
    assert cut.end_s == prefix[-1][1] * 1e-9 and cut.start_s == 0.0
    counts = {t.name: t.count for t in cut.topics}
    assert counts == {t.name: sum(1 for topic, _ in prefix if topic == t.name) for t in full.topics}
    assert cut.scenario == "hover"  # the scenario is written at open, not only at close
    assert main(["info", str(tmp_path / "run")]) == 0
    out = capsys.readouterr().out
    assert "RECOVERED" in out
    assert f"{cut.messages} messages, {cut.end_s:.3f} s. The end is missing." in out
    assert "the scenario asked for 2 s" in out


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_bar_on_a_terminal_only(tmp_path: Path, monkeypatch, capsys) -> None:
    import quadsim.bags.info

    n = 5000
    _clock_bag(tmp_path / "b", [k * 1_000_000 for k in range(n)])
    monkeypatch.setattr(quadsim.bags.info, "PROGRESS_MIN_MESSAGES", 1000)
    assert bag_info(tmp_path / "b").messages == n
    assert capsys.readouterr().err == ""  # not a terminal: nothing
    term = _Terminal()
    monkeypatch.setattr(sys, "stderr", term)
    monkeypatch.setenv("COLUMNS", "72")
    assert bag_info(tmp_path / "b").messages == n
    text = term.getvalue()
    assert text.startswith("\r") and text.endswith("\n") and text.count("\n") == 1
    lines = text[1:-1].split("\r")
    every = n // quadsim.bags.info.PROGRESS_STEPS  # 25 messages
    assert len(lines) == n // every + 1  # every 25 messages, then the final line
    pattern = re.compile(r"loading b \[([#.]+)\]\s+(\d+)%\s+(\d+)/5000 messages\s+[\d.]+ s")
    done = []
    for line in lines:
        m = pattern.fullmatch(line)
        assert m is not None and len(line) <= 71, line
        k = int(m[3])
        assert int(m[2]) == 100 * k // n and m[1].count("#") == len(m[1]) * k // n
        done.append(k)
    assert done == [*range(every, n + 1, every), n]
    # Fewer messages than the threshold: no bar even on a terminal.
    monkeypatch.setattr(quadsim.bags.info, "PROGRESS_MIN_MESSAGES", n + 1)
    term.truncate(0)
    term.seek(0)
    bag_info(tmp_path / "b")
    assert term.getvalue() == ""


def test_a_missing_bag_names_the_path(tmp_path: Path, capsys) -> None:
    assert main(["info", str(tmp_path / "nope")]) == 2
    assert str(tmp_path / "nope") in capsys.readouterr().err
