"""Lost inputs in flight (issue 6): motion capture drops out during `hover` (measured state from
motion capture); the failsafe holds, lands when the loss lasts, and recovers when it ends."""

from __future__ import annotations

import json

import numpy as np

from quad_dynamics.core import Status
from quadsim.bags.reader import BagReader
from quadsim.sim.flight import FlightResult, fly
from quadsim.sim.scenario import load_scenario

MOCAP = ["sensors.measured.source=mocap", "sensors.measured.rate_hz=1000.0"]
FAILSAFE = ["controller.position.failsafe.enabled=true", "controller.attitude.failsafe.enabled=true"]


def _fly(extra: list[str], duration: float) -> FlightResult:
    return fly(load_scenario("hover", MOCAP + extra, duration=duration))


def _errors(r: FlightResult) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = np.asarray(r.log.t)
    p = np.asarray(r.log.position)
    return t, p, np.linalg.norm(np.asarray(r.log.reference) - p, axis=1)


def test_a_two_second_dropout_stays_within_half_a_metre_and_recovers() -> None:
    r = _fly([*FAILSAFE, "sensors.faults=[{sensor: mocap, kind: dropout, start: 5.0, end: 7.0}]"], 12.0)
    assert r.status is Status.COMPLETED
    t, _p, e = _errors(r)
    assert e[t >= 3.0].max() < 0.5  # measured: 1.1 cm
    assert e[-1] < 0.02
    modes = [(round(tt, 2), loop, m) for tt, loop, m in r.log.modes if loop == "position"]
    # lost 0.2 s after the state went stale (last valid mocap sample at 4.99 s + 35 ms timeout)
    assert [m for _t, _l, m in modes] == ["hold", "nominal"]
    assert 5.2 <= modes[0][0] <= 5.3 and 7.0 <= modes[1][0] <= 7.1


def test_motion_capture_lost_for_good_lands_and_without_the_failsafe_it_does_not() -> None:
    fault = ["sensors.faults=[{sensor: mocap, kind: dropout, start: 5.0}]"]
    r = _fly([*FAILSAFE, *fault], 25.0)
    assert r.status is Status.COMPLETED
    t, p, _e = _errors(r)
    assert [m for _t, loop, m in r.log.modes if loop == "position"] == ["hold", "land"]
    assert abs(p[-1, 2]) < 0.02 and np.abs(p[-1] - p[-2]).max() / (t[-1] - t[-2]) < 0.05  # at rest
    assert np.abs(p[:, :2]).max() < 0.5
    blind = _fly(fault, 25.0)
    _t, q, _e = _errors(blind)
    assert blind.status is not Status.COMPLETED or q[-1, 2] > 0.5  # flies on, blind


def test_the_node_graph_flies_a_dropout_and_its_failsafe_as_the_direct_loop(tmp_path) -> None:
    """Single mode, 2.5 s of hover with motion capture lost from 1.0 to 1.6 s: the nodes drop the
    NaN samples (the attitude loop keeps the AHRS attitude), the failsafe holds and recovers, and
    the bag equals the direct loop's message for message."""
    from graph_helpers import payloads, run_cli

    common = ["hover", "--duration", "2.5", "--quiet", *(a for s in MOCAP + FAILSAFE for a in ("--set", s))]
    common += ["--set", "sensors.faults=[{sensor: mocap, kind: dropout, start: 1.0, end: 1.6}]"]
    for mode in ("processes", "single", "direct"):
        out = run_cli("run", *common, "--mode", mode, "--bag", str(tmp_path / mode))
        assert out.returncode == 0, out.stdout + out.stderr
    direct = payloads(tmp_path / "direct")
    assert payloads(tmp_path / "single") == direct
    assert payloads(tmp_path / "processes") == direct
    r = _fly([*FAILSAFE, "sensors.faults=[{sensor: mocap, kind: dropout, start: 1.0, end: 1.6}]"], 2.5)
    changes = [[round(t, 3), loop, m] for t, loop, m in r.log.modes]
    assert [m for _t, loop, m in changes if loop == "position"] == ["hold", "nominal"]
    # the mode changes are recorded in the bag, the same whichever way it was flown
    for mode in ("processes", "single", "direct"):
        with BagReader(tmp_path / mode) as reader:
            assert json.loads(reader.custom_data["quadsim.failsafe_modes"]) == changes, mode
    info = run_cli("info", str(tmp_path / "processes"))
    assert "failsafe  position hold at 1.230 s, position nominal at 1.600 s" in info.stdout, info.stdout
