"""The node graph through the launcher: processes and single mode against the direct loop.

Multi-process: every run gets its own ROS domain from the launcher (localhost discovery), so
two runs at once never see each other's traffic.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
from graph_helpers import QUADSIM, long_run_stopped_by, payloads, run_cli

from quad_common.topics import CONTRACT, resolve
from quadsim.bags.reader import BagReader
from quadsim.bags.rosmsg import deserialize
from quadsim.sim.config import topic_decimations
from quadsim.sim.scenario import load_scenario

DURATION = 4.0


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """hover for 4 s: two processes-mode runs at the same time (they load each other: the
    schedule must not depend on timing), then single mode, then the direct loop."""
    root = tmp_path_factory.mktemp("graph")
    bags = {name: root / name for name in ("processes_a", "processes_b", "single", "direct")}
    common = ["hover", "--duration", str(DURATION), "--quiet"]
    procs = [
        subprocess.Popen(
            [*QUADSIM, "run", *common, "--mode", "processes", "--bag", str(bags[n])],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        for n in ("processes_a", "processes_b")
    ]
    outs = [p.communicate(timeout=300)[0] for p in procs]
    for p, out in zip(procs, outs, strict=True):
        assert p.returncode == 0, out
        assert "mode processes: completed" in out
    single = run_cli("run", *common, "--mode", "single", "--bag", str(bags["single"]))
    assert single.returncode == 0, single.stdout + single.stderr
    direct = run_cli("run", *common, "--mode", "direct", "--bag", str(bags["direct"]))
    assert direct.returncode == 0, direct.stdout + direct.stderr
    return bags


def test_every_contract_topic_at_its_rate_read_by_rosbags(runs: dict[str, Path]) -> None:
    from rosbags.highlevel import AnyReader

    scenario = load_scenario("hover", duration=DURATION)
    steps = scenario.steps
    dec = topic_decimations(scenario)
    for mode in ("processes_a", "single"):
        with AnyReader([runs[mode]]) as reader:
            counts = {c.topic: c.msgcount for c in reader.connections}
            assert set(counts) == {resolve(t.name) for t in CONTRACT}
            for topic in CONTRACT:
                n = dec[topic.key]
                expected = -(-steps // n) if n else 0
                assert counts[resolve(topic.name)] == expected, (mode, topic.name)
            odom = [c for c in reader.connections if c.topic == "/quad/ground_truth/odom"]
            last = None
            for conn, _t, raw in reader.messages(connections=odom):
                last = reader.deserialize(raw, conn.msgtype)
            p = last.pose.pose.position
            assert math.dist((p.x, p.y, p.z), (0.0, 0.0, 1.0)) < 0.02


def test_graph_modes_reproduce_the_direct_loop_message_for_message(runs: dict[str, Path]) -> None:
    direct = payloads(runs["direct"])
    for mode in ("processes_a", "processes_b", "single"):
        assert payloads(runs[mode]) == direct, mode


def test_ground_truth_positions_match_direct_to_1e9(runs: dict[str, Path]) -> None:
    def positions(bag: Path) -> list[tuple[float, float, float]]:
        with BagReader(bag) as reader:
            return [
                (m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z)
                for m in (
                    deserialize(ty, d)
                    for _t, ty, _s, d in reader.messages({"/quad/ground_truth/odom"})
                )
            ]

    ref = positions(runs["direct"])
    assert len(ref) == round(DURATION / 0.001)
    for mode in ("processes_a", "single"):
        got = positions(runs[mode])
        assert len(got) == len(ref)
        assert (
            max(max(abs(a - b) for a, b in zip(p, q, strict=True)) for p, q in zip(got, ref, strict=True))
            < 1e-9
        )


def test_se3_controller_in_single_mode_reproduces_the_direct_loop(tmp_path: Path) -> None:
    """--controller se3 reaches both controller nodes (law and gains as ROS parameters): a short
    hover in single mode equals the direct loop message for message, and its thrust setpoints are
    those of the SE(3) cores flown in process, not the paper loop's."""
    from quadsim.sim.flight import fly

    common = ["hover", "--duration", "1.0", "--controller", "se3", "--quiet"]
    for mode in ("single", "direct"):
        out = run_cli("run", *common, "--mode", mode, "--bag", str(tmp_path / mode))
        assert out.returncode == 0, out.stdout + out.stderr
    direct = payloads(tmp_path / "direct")
    assert payloads(tmp_path / "single") == direct
    with BagReader(tmp_path / "single") as reader:
        assert reader.custom_data["quadsim.controller"] == "se3"
        thrust = [
            deserialize(ty, d).wrench.force.z
            for _t, ty, _s, d in reader.messages({"/quad/thrust_setpoint"})
        ]
    se3 = fly(load_scenario("hover", duration=1.0, controller="se3")).log.thrust
    pd = fly(load_scenario("hover", duration=1.0, controller="pd")).log.thrust
    assert thrust == se3 and len(se3) == 100
    assert max(abs(a - b) for a, b in zip(se3, pd, strict=True)) > 0.1


def test_bag_records_the_mode_and_the_scenario(runs: dict[str, Path]) -> None:
    with BagReader(runs["processes_a"]) as reader:
        custom = reader.custom_data
    assert custom["quadsim.mode"] == "processes"
    assert custom["quadsim.scenario_name"] == "hover"


def test_a_node_killed_mid_run_fails_the_run_and_leaves_a_readable_bag(tmp_path: Path) -> None:
    killed: list[float] = []

    def kill(_proc: subprocess.Popen, pids: dict) -> None:
        os.kill(pids["attitude_ctrl_node"], signal.SIGKILL)
        killed.append(time.monotonic())

    code, out, elapsed, bag = long_run_stopped_by(tmp_path, kill)
    assert code == 1, out
    assert "attitude_ctrl_node exited with code -9" in out
    assert elapsed < 15.0  # noticed, the others stopped, the bag closed
    lines = (tmp_path / "logs" / "launcher.log").read_text().splitlines()
    (line,) = [ln for ln in lines if "exited" in ln]
    assert lines[0] == line and " bag closed: peak RSS " in lines[-1]  # then the launcher closed the bag
    noticed, text = line.split(" ", 1)
    assert text == "attitude_ctrl_node exited with code -9: stopping the other nodes"
    assert float(noticed) - killed[0] < 1.0  # both CLOCK_MONOTONIC
    with BagReader(bag) as reader:
        assert not reader.recovered  # closed properly, with its summary
        n = sum(1 for _ in reader.messages({"/clock"}))
    assert n > 0


def test_sigint_to_the_launcher_stops_everything_and_closes_the_bag(tmp_path: Path) -> None:
    code, out, _elapsed, bag = long_run_stopped_by(
        tmp_path, lambda proc, _pids: proc.send_signal(signal.SIGINT)
    )
    assert code == 130, out
    assert "interrupted" in out
    with BagReader(bag) as reader:
        assert not reader.recovered
        assert reader.message_count > 0


def test_free_running_flies_at_the_asked_pace(tmp_path: Path) -> None:
    """--rtf: the plant steps on a wall timer, controllers on each new odom; not deterministic,
    so only the flight is checked (hover reaches and holds 1 m) and that it was paced."""
    t0 = time.monotonic()
    out = run_cli("run", "hover", "--duration", "3", "--mode", "single", "--rtf", "2.0", "--quiet",
               "--bag", str(tmp_path / "free"))  # fmt: skip
    wall = time.monotonic() - t0
    assert out.returncode == 0, out.stdout + out.stderr
    assert "mode single: completed" in out.stdout
    with BagReader(tmp_path / "free") as reader:
        last = None
        for _t, ty, _s, d in reader.messages({"/quad/ground_truth/odom"}):
            last = deserialize(ty, d)
    p = last.pose.pose.position
    assert math.dist((p.x, p.y, p.z), (0.0, 0.0, 1.0)) < 0.05
    assert wall > 3.0 / 2.0  # paced: 3 s of flight at 2x real time take at least 1.5 s


@pytest.mark.parametrize("duration", ["0.502", "0.503"])
def test_single_mode_ends_at_the_last_step_whatever_the_sensor_phase(tmp_path: Path, duration: str) -> None:
    """Regression: with the measured state at the IMU's 333 Hz (decimation 3), a run of 503 steps
    ((steps - 1) mod 3 = 1) was judged by the recorder's newest stamp when the plant finished; in
    one executor the recorder had not been served the last step yet, and the run 'ended at
    0.501 s'. The verdict now takes the plant's last published step and the bag equals direct."""
    common = ["hover", "--duration", duration, "--quiet", "--set", "sensors.measured.source=mocap"]
    common += ["--set", "sensors.measured.rate_hz=null"]
    for mode in ("single", "direct"):
        out = run_cli("run", *common, "--mode", mode, "--bag", str(tmp_path / mode))
        assert out.returncode == 0, out.stdout + out.stderr
    assert payloads(tmp_path / "single") == payloads(tmp_path / "direct")
