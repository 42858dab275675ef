"""The controllers fly RotorPy 3.0.0 (``quadsim run --plant rotorpy``) through the topic contract.

- With RotorPy's aerodynamics off and what RotorPy does not model switched off in our plant (linear
  drag, aerodynamic moment, gyroscopic term, disturbance schedules, wind, inertia drift), and the
  ground off (the two ground models differ: RotorPy's holds a vehicle in a 1 mm band until it
  climbs at 1 m/s), the RotorPy plant's bag equals our plant's: ``hover`` (instantaneous motors) to
  rounding, ``paper-sim-feasible`` (20 ms motor lag; rotor minimum 0 so that both spin up from rest
  alike) to the tolerances below, which are our RK4's truncation error on the motor lag amplified
  by the saturated lift-off (RotorPy's RK45 is 500x closer to the exact motor response:
  src/quad_rotorpy/test/test_rotorpy_plant.py).
- With RotorPy's aerodynamics on, ``hover`` holds within 2 cm (processes mode), and the bag says
  which plant flew and what it did not model; free-running (``--rtf``), it holds within 5 cm and
  the bag says it was free-running.
- Every shipped scenario flies on RotorPy.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from graph_helpers import run_cli

from quadsim.bags.diff import bag_difference, numeric_fields
from quadsim.bags.reader import BagReader
from quadsim.bags.rosmsg import deserialize
from quadsim.sim.scenario import shipped_scenarios
from quadsim.study.loader import load_flight

# What RotorPy does not model the way our plant does, switched off (and the ground: see above).
SAME_PHYSICS = [
    "rotorpy.aero.enabled=false",
    "plant.linear_drag=[0.0, 0.0, 0.0]",
    "plant.angular_drag=[0.0, 0.0, 0.0]",
    "plant.rotor_inertia=0.0",
    "environment.force.terms=[]",
    "environment.torque.terms=[]",
    "environment.wind.mean=[0.0, 0.0, 0.0]",
    "plant.inertia_drift.enabled=false",
    "plant.ground=false",
]

HOVER_TOLERANCE = 1e-11
"""Every number of every topic of hover (measured 2026-12-20: 4.6e-13 rad/s on the rotor speeds
and commands of ~590 rad/s, 5.6e-16 m/s on the odometry): rounding."""
FEASIBLE_TOLERANCE = {
    "pose.pose.position": 1e-4,  # m, measured 2.2e-5
    "pose.pose.orientation": 1e-4,  # measured 1.3e-5
    "twist.twist.linear": 2e-4,  # m/s, measured 4.9e-5
    "twist.twist.angular": 1e-3,  # rad/s, measured 2.2e-4
}
"""ground_truth/odom of paper-sim-feasible (measured over 20 s; the mixer saturates in the lift-off)."""
FEASIBLE_ROTOR_TOLERANCE = 1.0
"""rad/s, ground_truth/rotor_speeds of paper-sim-feasible (measured 0.18 of up to 950)."""


def _fly(tmp_path: Path, name: str, scenario: str, *args: str) -> Path:
    bag = tmp_path / name
    proc = run_cli("run", scenario, "--bag", str(bag), "--quiet", *args, timeout=600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return bag


def _sets(items: list[str]) -> list[str]:
    return [a for item in items for a in ("--set", item)]


def _same_messages(diff: dict) -> None:
    for topic, d in diff.items():
        assert (d.only_a, d.only_b, d.text_differs) == (0, 0, 0), (topic, d)
        assert d.compared > 0, topic


def test_hover_on_rotorpy_equals_our_plant(tmp_path: Path) -> None:
    sets = [*_sets(SAME_PHYSICS), "--duration", "6"]  # the climb and 4 s of hover
    ours = _fly(tmp_path, "ours", "hover", "--mode", "direct", *sets)
    rp = _fly(tmp_path, "rotorpy", "hover", "--mode", "single", "--plant", "rotorpy", *sets)
    diff = bag_difference(ours, rp)
    assert len(diff) == 17
    _same_messages(diff)
    worst = {t: d.max_abs for t, d in diff.items()}
    assert max(worst.values()) < HOVER_TOLERANCE, worst


def _group_max(a: Path, b: Path, topic: str) -> dict[str, float]:
    def by_stamp(path: Path) -> dict[int, object]:
        with BagReader(path) as r:
            return {s: deserialize(ty, d) for _, ty, s, d in r.messages([topic])}

    ma, mb = by_stamp(a), by_stamp(b)
    out: dict[str, float] = {}
    for stamp, msg in ma.items():
        for (name, va), (_, vb) in zip(numeric_fields(msg), numeric_fields(mb[stamp]), strict=True):
            if not isinstance(va, str):
                key = ".".join(name.split(".")[:3])
                out[key] = max(out.get(key, 0.0), abs(va - vb))
    return out


def test_paper_sim_feasible_on_rotorpy_equals_our_plant(tmp_path: Path) -> None:
    sets = _sets([*SAME_PHYSICS, "plant.vehicle.min_rotor_speed=0.0"])
    # The first 10 s: the saturated lift-off (where the plants differ most, at 6.1 s) and a circle.
    sets += ["--duration", "10"]
    ours = _fly(tmp_path, "ours", "paper-sim-feasible", "--mode", "direct", *sets)
    rp = _fly(tmp_path, "rotorpy", "paper-sim-feasible", "--mode", "single", "--plant", "rotorpy", *sets)
    _same_messages(bag_difference(ours, rp))
    odom = _group_max(ours, rp, "/quad/ground_truth/odom")
    for group, tol in FEASIBLE_TOLERANCE.items():
        assert odom[group] < tol, (group, odom)
    # Not equal by accident of both standing still: the vehicle flew the 1 m circle.
    flight = load_flight(rp)
    assert np.ptp(flight.position.values[:, 0]) > 1.5
    rotors = _group_max(ours, rp, "/quad/ground_truth/rotor_speeds")
    assert max(rotors.values()) < FEASIBLE_ROTOR_TOLERANCE, rotors


def test_hover_on_rotorpy_aerodynamics_holds_within_2_cm(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    proc = run_cli("run", "hover", "--plant", "rotorpy", "--mode", "processes", "--duration", "6",
                   "--bag", str(bag), "--quiet", timeout=600)  # fmt: skip
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    first = proc.stdout.splitlines()[0]
    assert first.startswith("plant: RotorPy 3.0.0 (aerodynamics on)"), first
    assert "rotor gyroscopic term" in first and "ground contact" in first
    flight = load_flight(bag)
    t, p = flight.position.t, flight.position.values
    err = np.linalg.norm(p - np.array([0.0, 0.0, 1.0]), axis=1)
    assert err[t >= 4.0].max() < 0.02  # measured 0.44 cm
    with BagReader(bag) as r:
        custom = r.custom_data
    assert custom["quadsim.plant"] == "rotorpy 3.0.0"
    assert custom["quadsim.plant_aerodynamics"] == "on"
    not_modelled = json.loads(custom["quadsim.plant_not_modelled"])
    assert any(s.startswith("rotor gyroscopic term") for s in not_modelled), not_modelled
    assert any(s.startswith("linear drag") for s in not_modelled), not_modelled


def test_rotorpy_free_running_holds_hover_and_the_bag_says_it_cannot_be_replayed(tmp_path: Path) -> None:
    """The RotorPy plant free-running (``--rtf``: it steps on a wall timer, the controllers on each
    new odom): not deterministic, so the flight is checked (hover reaches and holds 1 m within
    5 cm; measured 2.1 cm at 2.5-3 s) and the bag says how it was paced (``quadsim.pace``, shown by
    ``quadsim info``). ``replay-check`` refuses it at once, naming why: its controllers' inputs
    were not paired step by step (before, it waited 10 s and said a fresh node gave no output)."""
    bag = tmp_path / "bag"
    proc = run_cli("run", "hover", "--plant", "rotorpy", "--mode", "single", "--rtf", "2", "--duration", "3",
                   "--bag", str(bag), "--quiet", timeout=300)  # fmt: skip
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert "mode single: completed" in proc.stdout
    flight = load_flight(bag)
    t, p = flight.position.t, flight.position.values
    assert t[-1] > 2.9
    assert np.linalg.norm(p[t >= 2.5] - np.array([0.0, 0.0, 1.0]), axis=1).max() < 0.05
    with BagReader(bag) as r:
        assert r.custom_data["quadsim.plant"] == "rotorpy 3.0.0"
        assert r.custom_data["quadsim.pace"] == "free-running at 2x real time"
    info = run_cli("info", str(bag))
    assert "plant rotorpy 3.0.0  pace free-running at 2x real time" in info.stdout, info.stdout
    check = run_cli("replay-check", str(bag), timeout=60)
    assert check.returncode == 2, check.stdout + check.stderr
    assert "flown free-running at 2x real time" in check.stderr and "needs a lockstep bag" in check.stderr


def test_the_graph_started_by_hand_flies_rotorpy_from_quadsim_params(tmp_path: Path) -> None:
    """What a user with a ROS install does (``ros2 run`` of each node): ``quadsim params hover
    --plant rotorpy`` writes the RotorPy plant's section in place of ``dynamics_node`` (and says on
    stderr what RotorPy does not model); the five nodes, each its own process started with
    ``python -m`` and that file, fly 1 s in lockstep with no launcher and no recorder, each
    computing every one of its steps and exiting 0 at the end."""
    import os
    import subprocess
    import sys
    from functools import partial

    import yaml

    from quad_ros.forkstart import die_with_parent
    from quadsim.graph.launch import DomainLease
    from quadsim.graph.nodes import MODULES

    params = tmp_path / "rotorpy.yaml"
    done = run_cli("params", "hover", "--plant", "rotorpy", "--duration", "1", "--out", str(params))
    assert done.returncode == 0, done.stderr
    assert done.stderr.startswith("plant: RotorPy 3.0.0 (aerodynamics on) -- not modelled:"), done.stderr
    sections = [name.rsplit("/", 1)[1] for name in yaml.safe_load(params.read_text())]
    assert sections == ["rotorpy_plant_node", "sensors_node", "reference_node", "position_ctrl_node",
                        "attitude_ctrl_node"]  # fmt: skip
    modules = {name: MODULES[name] for name in sections}  # each node's `python -m` module
    steps = {"rotorpy_plant_node": 1000, "sensors_node": 1000, "reference_node": 100,
             "position_ctrl_node": 100, "attitude_ctrl_node": 1000}  # fmt: skip
    with DomainLease() as lease:
        env = dict(os.environ, ROS_DOMAIN_ID=str(lease.domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
        ros = ["--ros-args", "--params-file", str(params), "-r", "__ns:=/quad"]
        logs = {name: tmp_path / f"{name}.log" for name in modules}
        procs = {}
        for name, module in modules.items():
            with logs[name].open("w") as log:  # (the child keeps its own copy)
                procs[name] = subprocess.Popen(
                    [sys.executable, "-m", module, *ros],
                    stdout=log,
                    stderr=subprocess.STDOUT,
                    env=env,
                    preexec_fn=partial(die_with_parent, os.getpid()),  # none outlives a killed test
                )
        try:
            for proc in procs.values():
                proc.wait(timeout=180)
        finally:
            for proc in procs.values():
                if proc.poll() is None:
                    proc.kill()
                    proc.wait()
    outs = {name: log.read_text() for name, log in logs.items()}
    for name, proc in procs.items():
        assert proc.returncode == 0, (name, outs[name][-2000:])
        assert f"{steps[name]} steps computed, 0 lockstep timeouts" in outs[name], (name, outs[name][-2000:])


@pytest.mark.parametrize("scenario", sorted(shipped_scenarios()))
def test_every_shipped_scenario_flies_on_rotorpy(tmp_path: Path, scenario: str) -> None:
    """Each scenario's first 0.3 s on RotorPy, recorded in lockstep. ``paper-sim`` (the printed,
    unflyable study) leaves the envelope at once: its mixer, without limits, asks for negative
    rotor thrust (signed speeds) to make the printed alpha_d's yaw torque, which RotorPy clips at
    0 rad/s (named in the start line); our plant applies it and leaves at 8.3 s."""
    bag = tmp_path / "bag"
    proc = run_cli("run", scenario, "--plant", "rotorpy", "--mode", "single", "--duration", "0.3",
                   "--bag", str(bag), "--quiet", timeout=300)  # fmt: skip
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    with BagReader(bag) as r:
        counts = {t.name: t.count for t in r.topics()}
        assert r.custom_data["quadsim.plant"] == "rotorpy 3.0.0"
    if scenario == "paper-sim":
        assert "left the envelope -- over-spin" in proc.stdout
        assert "signed rotor speeds with the limits off" in proc.stdout.splitlines()[0]
        assert counts["/quad/ground_truth/odom"] == counts["/quad/motor_cmd"] > 10
        return
    assert "mode single: completed" in proc.stdout
    assert counts["/quad/ground_truth/odom"] == 300
    assert counts["/quad/motor_cmd"] == 300
