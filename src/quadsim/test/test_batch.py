"""quadsim.sim.batch: the vectorised flight equals the single-vehicle direct loop, value for value.

Every comparison is against :func:`quadsim.sim.flight.fly` on the same scenario: the logged samples
(t, position, reference, euler, setpoint, thrust) to 1e-9 absolute (they are in fact bit for bit
equal, which the shipped-scenario tests also assert), the counters, final estimates, status and
end step exactly.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import re

import numpy as np
import pytest

from quad_common.controllers import ControllerFault
from quad_dynamics.core import Status
from quad_position_ctrl import controller as position_controller
from quadsim.sim.batch import BatchError, fly_batch, structure, unsupported
from quadsim.sim.flight import FlightResult, fly
from quadsim.sim.scenario import load_raw, load_scenario, scenario_from_mapping, shipped_scenarios
from quadsim.study.summary import summarize

pytestmark = pytest.mark.slow  # every test flies batches of whole scenarios

FEASIBLE = "paper-sim-feasible"
TOL = 1e-9
_FIELDS = ("t", "position", "reference", "euler", "setpoint", "thrust", "saturated", "updates", "rotor_hf")
PRINTED_START = {"reference.lateral_delay": 0.0, "reference.lateral_rate": 0.0}
"""The circle opening with the climb, as printed: the vehicles go far within 3 s."""


def _assert_same(a: FlightResult, b: FlightResult, exact: bool = False) -> None:
    """b (batched) equals a (fly): status, steps, counters exactly; samples to TOL (or bitwise)."""
    assert b.scenario is a.scenario
    assert (b.status, b.steps, b.end_time) == (a.status, a.steps, a.end_time)
    la, lb = a.log, b.log
    for name in _FIELDS:
        x, y = np.asarray(getattr(la, name), float), np.asarray(getattr(lb, name), float)
        assert x.shape == y.shape, name
        if x.size:
            assert np.max(np.abs(x - y)) <= TOL, name
        if exact:
            assert getattr(la, name) == getattr(lb, name), name
    assert (lb.tilt_clamps, lb.mixer_saturations, lb.attitude_updates) == (
        la.tilt_clamps,
        la.mixer_saturations,
        la.attitude_updates,
    )
    np.testing.assert_allclose(lb.pos_estimate, la.pos_estimate, rtol=0.0, atol=TOL)
    np.testing.assert_allclose(lb.att_estimate, la.att_estimate, rtol=0.0, atol=TOL)


def _sample(rng: np.random.Generator, i: int, duration: float, name: str = FEASIBLE, **opts) -> object:
    """A perturbed copy of ``name``: mass, inertia, disturbance amplitude and frequency, wind,
    gains, nominal mass, noise std, seed; options: ``pd``, ``payload`` (on every 3rd sample),
    ``envelope`` (max_distance), ``overrides`` (dotted key -> value on the mapping)."""
    data, src = load_raw(name)
    d = copy.deepcopy(data)
    d["duration"] = duration
    v = d["plant"]["vehicle"]
    v["mass"] = float(v["mass"] * rng.uniform(0.8, 1.2))
    f = rng.uniform(0.8, 1.2)
    ix, iy, iz = v["inertia"]
    v["inertia"] = [ix * f, iy * f, float(iz * f * rng.uniform(0.9, 1.0))]  # keeps ix + iy >= iz
    env = d["environment"]
    env["force"]["terms"][2]["amplitude"] = float(rng.uniform(0.0, 3.5))
    env["force"]["terms"][0]["offset"] = float(rng.uniform(-0.5, 0.5))
    env["torque"]["terms"][0]["frequency_hz"] = float(rng.uniform(0.2, 0.6))
    env["wind"]["mean"] = [float(2.0 + rng.normal()) for _ in range(3)]
    c = d["controller"]
    c["position"]["kp"] = [float(25.0 * rng.uniform(0.8, 1.2)) for _ in range(3)]
    c["attitude"]["kd"] = [float(50.0 * rng.uniform(0.8, 1.2)) for _ in range(3)]
    c["nominal"]["mass"] = float(c["nominal"]["mass"] * rng.uniform(0.9, 1.1))
    d["sensors"]["measured"]["velocity_noise_std"] = float(rng.uniform(0.0, 0.05))
    d["seed"] = int(rng.integers(0, 10_000))
    if opts.get("payload") and i % 3 == 0:
        d["plant"]["payload"] = {
            "enabled": True,
            "time": 1.0 + 0.013 * i,
            "mass": 0.6,
            "inertia": [0.01, 0.01, 0.02],
        }
    if opts.get("pd"):
        c["type"] = "pd"
    if opts.get("envelope") is not None:
        d["envelope"] = {"max_distance": opts["envelope"]}
    for key, value in opts.get("overrides", {}).items():
        node = d
        *path, last = key.split(".")
        for part in path:
            node = node.setdefault(part, {})
        node[last] = value
    return scenario_from_mapping(d, src)


# ------------------------------------------------------------------ the shipped scenarios


@pytest.mark.parametrize(("name", "duration"), [(FEASIBLE, 3.0), ("hover", 3.0)])
def test_shipped_scenario_equals_fly_bit_for_bit(name: str, duration: float) -> None:
    sc = load_scenario(name, duration=duration)
    (b,) = fly_batch([sc])
    a = fly(sc)
    _assert_same(a, b, exact=True)
    assert b.status is Status.COMPLETED and b.steps == sc.steps
    assert len(b.log.t) == sc.steps // 10 and b.log.mixer_saturations == a.log.mixer_saturations
    sa, sb = summarize(a), summarize(b)
    assert dataclasses.replace(sb, wall_time=0.0, real_time_factor=0.0) == dataclasses.replace(
        sa, wall_time=0.0, real_time_factor=0.0
    )


def test_paper_sim_diverges_at_the_same_step() -> None:
    """The printed study leaves the envelope at ~8.3 s: same status, same step, same log."""
    sc = load_scenario("paper-sim")
    (b,) = fly_batch([sc])
    a = fly(sc)
    assert a.status is not Status.COMPLETED and 8.0 < a.end_time < 8.6
    _assert_same(a, b, exact=True)


# ------------------------------------------------------------------ perturbed batches


@pytest.mark.parametrize("pd", [False, True], ids=["adaptive", "pd"])
def test_perturbed_batch_equals_fly_per_sample(pd: bool) -> None:
    rng = np.random.default_rng(11 if pd else 7)
    scs = [_sample(rng, i, 3.0, pd=pd, payload=True) for i in range(9)]
    assert len({structure(s) for s in scs}) == 1
    assert len({s.plant.vehicle.mass for s in scs}) == 9  # really different vehicles
    results = fly_batch(scs)
    assert len(results) == 9
    assert len({r.wall_time for r in results}) == 1 and results[0].wall_time > 0.0
    logs = [r.log.position[-1] for r in results]
    assert len(set(logs)) == 9  # the vehicles flew differently
    for sc, b in zip(scs, results, strict=True):
        _assert_same(fly(sc), b)
        if pd:
            assert b.log.pos_estimate == (0.0, 0.0, 0.0) and b.log.att_estimate == (0.0, 0.0, 0.0)
        else:
            assert max(b.log.pos_estimate) > 0.0


def test_vehicles_stopping_at_different_steps() -> None:
    """Vehicles that leave their envelope stop there with their own status; the others fly on."""
    rng = np.random.default_rng(3)
    limits = [0.9, None, 1.05, None, 1.2, None, 0.95, 1.3]
    scs = [_sample(rng, i, 3.0, envelope=d, overrides=PRINTED_START) for i, d in enumerate(limits)]
    results = fly_batch(scs)
    stopped = [r.steps for r in results if r.status is Status.FLYAWAY]
    assert len(set(stopped)) >= 3 and all(s < 3000 for s in stopped)
    assert [r.status is Status.COMPLETED for r in results] == [d is None for d in limits]
    for sc, b in zip(scs, results, strict=True):
        a = fly(sc)
        _assert_same(a, b)
        assert len(b.log.t) == math.ceil(a.steps / 10)


def test_one_mixed_batch_equals_each_sample_batched_alone() -> None:
    """No cross-talk: a vehicle's numbers do not depend on its companions (or on their stops)."""
    rng = np.random.default_rng(5)
    scs = [
        _sample(rng, i, 1.5, payload=True, envelope=(0.6 if i == 1 else None), overrides=PRINTED_START)
        for i in range(4)
    ]
    together = fly_batch(scs)
    assert together[1].status is Status.FLYAWAY
    for sc, b in zip(scs, together, strict=True):
        (alone,) = fly_batch([sc])
        assert (alone.status, alone.steps) == (b.status, b.steps)
        for name in _FIELDS:
            assert getattr(alone.log, name) == getattr(b.log, name)
        assert alone.log.pos_estimate == b.log.pos_estimate


def test_integral_variant_batches_bit_for_bit_with_stops() -> None:
    """``adaptive_integral`` (integral term, dead zone) on perturbed vehicles, some of which leave
    their envelope mid-run (the high-band filter state and the integral are compacted with them):
    every log, counter and final estimate equals fly's, bit for bit; the integral term acts."""
    rng = np.random.default_rng(21)
    limits = [None, 0.9, None, 1.1, None, None]
    over = {**PRINTED_START, "controller.type": "adaptive_integral"}
    scs = [_sample(rng, i, 2.5, envelope=d, overrides=over) for i, d in enumerate(limits)]
    assert all(unsupported(s) is None for s in scs) and len({structure(s) for s in scs}) == 1
    results = fly_batch(scs)
    assert any(r.status is Status.FLYAWAY for r in results)
    for sc, b in zip(scs, results, strict=True):
        a = fly(sc)
        _assert_same(a, b, exact=True)
        assert b.log.rotor_hf[-1] > 0.0
    plain = fly(
        dataclasses.replace(scs[0], controller=dataclasses.replace(scs[0].controller, type="adaptive"))
    )
    assert plain.log.position != results[0].log.position


VARIANTS = {
    "decimations": {
        "sensors.measured.rate_hz": 250.0,
        "controller.attitude.rate": 500.0,
        "controller.position.rate": 50.0,
    },
    "desired-yaw-no-filter-sign": {
        "controller.position.mapping_yaw": "desired",
        "controller.attitude.filter_frequency": 0.0,
        "controller.position.adaptive.boundary_layer": 0.0,
        "controller.attitude.adaptive.boundary_layer": 0.0,
        "controller.attitude.adaptive.robust_sign": "printed",
        "controller.position.adaptive.shape": "scalar",
    },
    "terms-gusts-no-lag-circle": {
        "environment.force": {
            "terms": [
                {"kind": "constant", "axis": "all", "value": 0.3},
                {"kind": "step", "axis": "x", "t0": 0.6, "value": 2.0},
                {"kind": "impulse", "axis": "y", "t0": 0.8, "width": 0.05, "value": 20.0},
                {"kind": "ramp", "axis": "z", "t0": 0.2, "t1": 1.2, "v0": -1.0, "v1": 1.5},
                {"kind": "sine", "axis": "all", "amplitude": 0.5, "frequency_hz": 1.3, "phase": 0.2},
            ]
        },
        "environment.wind.gusts": {"terms": [{"kind": "step", "axis": "x", "t0": 0.7, "value": 1.0}]},
        "plant.motor.lag_enabled": False,
        "reference": {
            "kind": "circle",
            "radius": 0.5,
            "t_ramp": 1.0,
            "envelope_rate": 5.0,
            "yaw_follows_velocity": True,
        },
    },
    "no-limits-no-ground-takeoff": {
        "plant.motor.limits_enabled": False,
        "controller.attitude.mixer_limits": False,
        "plant.ground": False,
        "plant.inertia_drift.enabled": False,
        "plant.air_angular_velocity": [0.1, -0.2, 0.3],
        "plant.initial": {"position": [0.1, -0.1, 0.2], "yaw": 0.3},
        "reference": {
            "kind": "takeoff_land",
            "t_wait": 0.1,
            "height": 0.8,
            "t_climb": 0.6,
            "t_hover": 0.2,
            "t_descend": 0.5,
        },
    },
    # anti-windup: the holds on both loops, on the ground and while a clamp acts, the leakage
    "holds-ground-leakage": {
        "controller.position.adaptive.hold_when_saturated": True,
        "controller.attitude.adaptive.hold_when_saturated": True,
        "controller.position.adaptive.ground_hold_height": 0.05,
        "controller.attitude.adaptive.ground_hold_height": 0.05,
        "controller.position.adaptive.leakage": 2.0,
        "controller.attitude.adaptive.leakage": 0.5,
        "controller.position.max_tilt": 0.2,
    },
    "airmode-holds-scalar": {
        "controller.attitude.mixer_priority": "roll_pitch",
        "controller.position.adaptive.hold_when_saturated": True,
        "controller.attitude.adaptive.hold_when_saturated": True,
        "controller.position.adaptive.shape": "scalar",
        "controller.position.max_tilt": 0.2,
    },
}


def test_the_hold_variants_do_hold() -> None:
    """The anti-windup variants above change the flight (so their equality is not vacuous)."""
    for variant in ("holds-ground-leakage", "airmode-holds-scalar"):
        sc = _sample(np.random.default_rng(len(variant)), 0, 1.5, payload=True, overrides=VARIANTS[variant])
        plain = dataclasses.replace(
            sc,
            controller=dataclasses.replace(
                sc.controller,
                position=dataclasses.replace(
                    sc.controller.position,
                    adaptive=dataclasses.replace(
                        sc.controller.position.adaptive, hold_when_saturated=False, ground_hold_height=0.0
                    ),
                ),
            ),
        )
        assert fly(sc).log.pos_estimate != fly(plain).log.pos_estimate, variant


@pytest.mark.parametrize("variant", list(VARIANTS))
def test_structural_variants_equal_fly(variant: str) -> None:
    rng = np.random.default_rng(len(variant))
    scs = [_sample(rng, i, 1.5, payload=True, overrides=VARIANTS[variant]) for i in range(3)]
    for sc, b in zip(scs, fly_batch(scs), strict=True):
        _assert_same(fly(sc), b)


# ------------------------------------------------------------------ every shipped scenario, every law


@pytest.mark.parametrize("controller", ["adaptive", "adaptive_integral", "pd", "se3"])
@pytest.mark.parametrize("name", sorted(shipped_scenarios()))
def test_every_shipped_scenario_and_law_equals_fly(name: str, controller: str) -> None:
    """Each shipped scenario (sensors, Dryden, payload, ground, take-off included) with each batched
    law, two vehicles with their own seeds and masses: equal to their single flights, bit for bit."""
    over = [f"controller.type={controller}"]
    mass = load_scenario(name).plant.vehicle.mass
    keys = [[*over, f"seed={7 + i}", f"plant.vehicle.mass={mass * (1.0 + 0.03 * i)}"] for i in range(2)]
    scs = [load_scenario(name, k, duration=1.5) for k in keys]
    assert unsupported(scs[0]) is None and structure(scs[0]) == structure(scs[1])
    for sc, b in zip(scs, fly_batch(scs), strict=True):
        _assert_same(fly(sc), b, exact=True)


@pytest.mark.parametrize("controller", ["adaptive", "se3"])
def test_faults_and_failsafes_per_vehicle_equal_fly(controller: str) -> None:
    """Each vehicle its own sensor faults (a mocap dropout of its own length, an IMU freeze), both
    loops' failsafes: every vehicle goes through its own hold, land or recovery, as in its flight."""
    base = [
        f"controller.type={controller}",
        "sensors.measured.source=mocap",
        "sensors.measured.rate_hz=1000.0",
        "controller.position.failsafe.enabled=true",
        "controller.attitude.failsafe.enabled=true",
    ]
    faults = [
        "[{sensor: mocap, kind: dropout, start: 1.0, end: 1.3}]",
        "[{sensor: mocap, kind: dropout, start: 0.8}]",
        "[{sensor: imu, kind: freeze, start: 1.2, end: 1.5},"
        " {sensor: mocap, kind: bias, start: 1.6, bias: [0.1, 0, 0]}]",
    ]
    keys = [[*base, f"sensors.faults={f}", f"seed={i}"] for i, f in enumerate(faults)]
    scs = [load_scenario("hover", k, duration=4.0) for k in keys]
    assert len({structure(s) for s in scs}) == 1
    results = fly_batch(scs)
    modes = []
    for sc, b in zip(scs, results, strict=True):
        a = fly(sc)
        _assert_same(a, b, exact=True)
        assert b.log.modes == a.log.modes
        modes.append(tuple(m for _, _, m in a.log.modes))
    assert ("hold", "nominal") in {m[:2] for m in modes} and any("land" in m for m in modes)


def test_switches_differ_within_one_batch() -> None:
    """Motor lag, limits, ground, mixer priority, filter, adaptation shape: each vehicle runs the
    kernels with its own coefficients, so one batch mixes them (and each equals its flight)."""
    rng = np.random.default_rng(17)
    over = [
        {"plant.motor.lag_enabled": False},
        {"controller.attitude.mixer_priority": "roll_pitch", "controller.position.adaptive.shape": "scalar"},
        {"plant.ground": False, "controller.attitude.filter_frequency": 0.0},
        {"controller.attitude.adaptive.boundary_layer": 0.0, "plant.motor.limits_enabled": False},
    ]
    scs = [_sample(rng, i, 1.5, payload=True, overrides=o) for i, o in enumerate(over)]
    assert len({structure(s) for s in scs}) == 1
    for sc, b in zip(scs, fly_batch(scs), strict=True):
        _assert_same(fly(sc), b, exact=True)


def test_a_coefficient_changed_in_its_one_place_moves_both_paths(monkeypatch: pytest.MonkeyPatch) -> None:
    """The law is written once: the position loop's tilt limit changed where its coefficients are
    made moves the single loop and the batch alike (equal to each other, not to the unchanged)."""
    sc = load_scenario(FEASIBLE, duration=2.0)
    before = fly(sc)
    make = position_controller.position_coefficients

    def narrower(params: object, nominal: object) -> object:
        c = make(params, nominal)  # type: ignore[arg-type]
        return c._replace(tan_tilt=0.5 * c.tan_tilt)

    monkeypatch.setattr(position_controller, "position_coefficients", narrower)
    a = fly(sc)
    (b,) = fly_batch([sc])
    assert a.log.tilt_clamps > before.log.tilt_clamps and a.log.position != before.log.position
    _assert_same(a, b, exact=True)


# ------------------------------------------------------------------ a controller of one's own, on arrays


def test_a_controller_written_on_arrays_batches_and_equals_its_single_flights() -> None:
    """examples/batched_pid.py (batchable, numpy on floats or arrays): one instance flies the batch,
    each vehicle's flight equals its single flight, where the same class flies one vehicle."""
    spec = "examples/batched_pid.py:BatchedPid"
    mass = load_scenario(FEASIBLE).plant.vehicle.mass
    masses = (0.9 * mass, mass, 1.1 * mass)
    keys = [[f"controller.type={spec}", f"plant.vehicle.mass={m}", f"seed={i}"] for i, m in enumerate(masses)]
    scs = [load_scenario(FEASIBLE, k, duration=3.0) for k in keys]
    assert all(unsupported(s) is None for s in scs) and len({structure(s) for s in scs}) == 1
    for sc, b in zip(scs, fly_batch(scs), strict=True):
        _assert_same(fly(sc), b, exact=True)
    other = load_scenario(FEASIBLE, [f"controller.type={spec}", "controller.params.kp=5.0"], duration=3.0)
    assert structure(other) != structure(scs[0])  # one instance per batch: its parameters split batches


def test_a_controller_without_an_array_form_is_named_and_a_bad_array_answer_is_a_fault(
    tmp_path: pytest.TempPathFactory,
) -> None:
    pid = load_scenario(FEASIBLE, ["controller.type=examples/pid.py:Pid"], duration=1.0)
    assert unsupported(pid) == (
        "controller.type: examples/pid.py:Pid is not batched: only a position-level class with an array form"
        " batches (batchable; docs/controllers.md)"
    )
    bad = tmp_path / "bad.py"  # type: ignore[operator]
    bad.write_text(
        "from quad_common.controllers import AttitudeThrust\n"
        "class Bad:\n    level = 'position'\n    batchable = True\n"
        "    def __init__(self, nominal):\n        pass\n"
        "    def update(self, stamp_ns, state, reference):\n"
        "        return AttitudeThrust((0.0, 0.0), 1.0)\n"
    )
    sc = load_scenario(FEASIBLE, [f"controller.type={bad}:Bad"], duration=1.0)
    with pytest.raises(ControllerFault, match=r"controller .*bad.py:Bad failed at step 0 .*3 angles"):
        fly_batch([sc, sc])


# ------------------------------------------------------------------ structure and errors


def test_structure_ignores_per_vehicle_numbers_and_switches_and_names_the_schedule() -> None:
    rng = np.random.default_rng(1)
    a, b = _sample(rng, 0, 2.0), _sample(rng, 3, 2.0, payload=True)
    assert a.plant.vehicle.mass != b.plant.vehicle.mass and b.plant.payload.enabled
    assert structure(a) == structure(b) and hash(structure(a)) == hash(structure(b))
    lag = _sample(rng, 4, 2.0, overrides={"plant.motor.lag_enabled": False})
    assert structure(lag) == structure(a)
    cases = {
        "controller.type": {"controller.type": "pd"},
        "controller.position.failsafe.enabled": {"controller.position.failsafe.enabled": True},
        "duration": {"duration": 2.5},
        "controller.position.rate": {"controller.position.rate": 50.0},
        "sensors.measured.delay": {"sensors.measured.delay": 0.01},
        "reference": {"reference": {"kind": "hover"}},
    }
    for key, overrides in cases.items():
        c = _sample(rng, 1, 2.0, overrides=overrides)
        assert structure(c) != structure(a)
        with pytest.raises(BatchError, match=rf"^{key}: scenario 1 "):
            fly_batch([a, c])


def _with(sc: object, **changes: object) -> object:
    return dataclasses.replace(sc, **changes)  # type: ignore[type-var]


def test_unsupported_names_the_key() -> None:
    sc = load_scenario(FEASIBLE, duration=1.0)
    assert unsupported(sc) is None
    for source in ("mocap", "gps_baro"):
        assert (
            unsupported(load_scenario(FEASIBLE, [f"sensors.measured.source={source}"], duration=1.0)) is None
        )
    cases = {
        "sensors.measured.enabled": ["sensors.measured.enabled=false"],
    }
    for reason, overrides in cases.items():
        s = load_scenario(FEASIBLE, overrides, duration=1.0)
        why = unsupported(s)
        assert why is not None and why.startswith(reason), why
        with pytest.raises(BatchError, match=r"^" + re.escape(reason) + r": .*\(scenario 1, "):
            fly_batch([sc, s])
    own = _with(sc, controller=_with(sc.controller, type="examples/pid.py:Pid"))
    assert unsupported(own).startswith("controller.type: examples/pid.py:Pid is not batched: ")  # type: ignore[union-attr]


def test_empty_batch() -> None:
    assert fly_batch([]) == []
