"""Direct-mode bags: every contract topic, at its rate, readable by the independent rosbags reader."""

from __future__ import annotations

import pytest
import yaml
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from quad_common.topics import CONTRACT, resolve
from quadsim.cli import main
from quadsim.sim.flight import fly
from quadsim.sim.record import BagSink
from quadsim.sim.scenario import load_scenario, shipped_scenarios

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


@pytest.mark.parametrize("name", sorted(shipped_scenarios()))
def test_each_scenario_writes_a_bag_rosbags_reads(tmp_path, name):
    sc = load_scenario(name, duration=1.0)
    with BagSink(tmp_path / "bag", sc) as sink:
        result = fly(sc, sink=sink)
    with Reader(tmp_path / "bag") as reader:
        topics = {c.topic: c for c in reader.connections}
        assert set(topics) == {resolve(t.name) for t in CONTRACT}
        for con in reader.connections:
            assert con.msgcount == sink.counts[con.topic]
        odom = []
        for con, _, raw in reader.messages():
            msg = TYPESTORE.deserialize_cdr(raw, con.msgtype)
            if con.topic == "/quad/ground_truth/odom":
                p = msg.pose.pose.position
                odom.append((p.x, p.y, p.z))
    steps = result.steps
    assert topics["/quad/ground_truth/odom"].msgcount == steps
    assert topics["/clock"].msgcount == -(-steps // sc.rates().position)  # /clock at the position rate
    rates = sc.rates()
    assert topics["/quad/motor_cmd"].msgcount == -(-steps // rates.attitude)
    assert topics["/quad/reference"].msgcount == -(-steps // rates.position)
    # The bag holds exactly the positions the loop flew (position-loop samples of the log).
    assert odom[:: rates.position] == [tuple(p) for p in result.log.position]


def test_bag_keeps_the_scenario_and_refuses_to_overwrite(tmp_path, capsys):
    bag = tmp_path / "hover"
    assert main(["run", "hover", "--mode", "direct", "--duration", "0.5", "--bag", str(bag), "--quiet"]) == 0
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    stored = yaml.safe_load(meta["custom_data"]["quadsim.scenario"])
    assert stored["name"] == "hover"
    assert stored["duration"] == 0.5
    before = (bag / "metadata.yaml").read_bytes()
    assert main(["run", "hover", "--mode", "direct", "--duration", "0.5", "--bag", str(bag), "--quiet"]) == 2
    assert "exists" in capsys.readouterr().err
    assert (bag / "metadata.yaml").read_bytes() == before


def test_cli_rejects_a_bad_value_with_exit_2_and_writes_nothing(tmp_path, capsys):
    bag = tmp_path / "never"
    code = main(["run", "hover", "--set", "plant.vehicle.mass=-2", "--bag", str(bag)])
    assert code == 2
    err = capsys.readouterr().err
    assert "hover.yaml: plant.vehicle.mass" in err
    assert not bag.exists()


def test_cli_usage_errors_exit_2():
    with pytest.raises(SystemExit) as info:
        main(["run"])
    assert info.value.code == 2
    assert main(["run", "no-such-scenario"]) == 2


def test_scenarios_lists_each_shipped_file(capsys):
    assert main(["scenarios"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in out] == list(shipped_scenarios())
