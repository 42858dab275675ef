"""quadsim replay-check: a bag made by the same code is reproduced exactly; a changed gain is caught."""

from __future__ import annotations

from pathlib import Path

import pytest

from quadsim.bags.writer import BagWriter
from quadsim.cli import main
from quadsim.graph.replay import ReplayError, replay_check
from quadsim.sim.flight import fly
from quadsim.sim.record import BagSink
from quadsim.sim.scenario import load_scenario


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("replay") / "feasible"
    scenario = load_scenario("paper-sim-feasible", duration=1.0)
    with BagSink(path, scenario) as sink:
        fly(scenario, sink=sink)
    return path


def test_the_same_code_reproduces_every_output_exactly(bag: Path) -> None:
    result = replay_check(bag)
    assert result.passed(0.0)
    assert result.compared["motor_cmd"] == 1000
    assert result.compared["attitude_setpoint"] == 100
    assert all(v == 0.0 for fields in result.max_diff.values() for v in fields.values())


def test_a_changed_gain_is_caught_and_named(bag: Path, capsys) -> None:
    code = main(
        ["replay-check", str(bag), "--nodes", "position", "--set", "controller.position.kd=[20.0,20.0,20.0]"]
    )
    out = capsys.readouterr().out
    assert code == 1
    assert "FAIL" in out
    result = replay_check(bag, ["position"], ["controller.position.kd=[20.0,20.0,20.0]"])
    assert result.max_diff["thrust_setpoint"]["force.z"] > 0.0
    assert result.max_diff["attitude_setpoint"]["x"] > 0.0
    # ... but not beyond what the tolerance accepts when it is loose enough.
    assert main(["replay-check", str(bag), "--nodes", "position", "--tolerance", "0"]) == 0


def test_a_bag_without_a_scenario_is_refused(tmp_path: Path, capsys) -> None:
    with BagWriter(tmp_path / "bare") as w:
        w.add_topic("/clock", "rosgraph_msgs/msg/Clock")
    with pytest.raises(ReplayError, match="no scenario"):
        replay_check(tmp_path / "bare")
    assert main(["replay-check", str(tmp_path / "bare")]) == 2
    assert main(["replay-check", str(tmp_path / "bare"), "--nodes", "mixer"]) == 2
