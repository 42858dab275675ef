"""``--telemetry-rate HZ`` (scenario key ``telemetry_rate``): the four per-step telemetry topics
every n-th step, the same bag in every mode; the default stays every step."""

from __future__ import annotations

from pathlib import Path

import pytest
from graph_helpers import payloads, run_cli

from quadsim.sim.scenario import ScenarioError, load_scenario

TELEMETRY = (
    "/quad/ground_truth/rotor_speeds",
    "/quad/ground_truth/disturbance",
    "/quad/wrench_cmd",
    "/quad/attitude_ctrl/adaptation",
)


def _bag(tmp_path: Path, mode: str, *extra: str, name: str = "") -> dict:
    bag = tmp_path / (name or mode)
    proc = run_cli("run", "hover", "--mode", mode, "--duration", "0.5", "--bag", str(bag), "--quiet", *extra)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return payloads(bag)


def test_telemetry_at_100_hz_is_the_same_bag_in_every_mode(tmp_path: Path) -> None:
    direct = _bag(tmp_path, "direct", "--telemetry-rate", "100")
    for topic in TELEMETRY:
        stamps = [s for s, _ in direct[topic]]
        assert stamps == [k * 10_000_000 for k in range(50)], topic  # every 10th step of 0.5 s
    assert len(direct["/quad/motor_cmd"]) == 500  # the loop itself still runs at 1 kHz
    assert len(direct["/quad/ground_truth/odom"]) == 500
    full = _bag(tmp_path, "direct", name="direct-full")
    assert all(len(full[t]) == 500 for t in TELEMETRY)
    assert {t: v for t, v in full.items() if t not in TELEMETRY} == {
        t: v for t, v in direct.items() if t not in TELEMETRY
    }  # nothing else changes
    assert all(set(direct[t]) <= set(full[t]) for t in TELEMETRY)  # a subset of the same messages
    assert _bag(tmp_path, "single", "--telemetry-rate", "100") == direct
    assert _bag(tmp_path, "processes", "--telemetry-rate", "100") == direct


def test_a_telemetry_rate_that_does_not_divide_the_loop_is_refused() -> None:
    with pytest.raises(ScenarioError, match="telemetry_rate"):
        load_scenario("hover", ["telemetry_rate=300.0"])  # 1000/300 is not an integer
    with pytest.raises(ScenarioError, match="telemetry_rate"):
        load_scenario("hover", ["telemetry_rate=1000.0", "controller.attitude.rate=500.0"])  # faster
