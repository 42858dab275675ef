"""The batched sensor stage (quadsim.sim.batched_sensors) against the single loop's SensorSuite,
float for float, on every shipped scenario; the sensor kernels compiled against their Python form."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quad_common.kernels import jit
from quad_dynamics.core import DynamicsCore
from quad_sensors import baro, faults, gps, imu, measured, mocap
from quad_sensors.sensors import SensorSuite
from quadsim.sim.batched_sensors import MeasuredBatch, unsupported
from quadsim.sim.flight import Stages, fly
from quadsim.sim.scenario import load_scenario, shipped_scenarios

pytestmark = pytest.mark.slow  # compiles the stage's loops and flies whole scenarios

STEPS = 3000

# Per vehicle: a seed and noise settings that keep the structure (which code runs when).
VARIANTS = (
    (),
    (
        "sensors.imu.attitude_noise=0.0",
        "sensors.mocap.position_noise_std=0.003",
        "sensors.gps.horizontal_noise_std=0.0",
        "sensors.imu.gyro_bias_initial=[0.01,-0.02,0.0]",
    ),
    (
        "sensors.imu.gyro_noise_density=0.0",
        "sensors.imu.gyro_bias_walk_density=0.0",
        "sensors.mocap.attitude_noise_std=0.0",
        "sensors.baro.noise_std=3.0",
        "sensors.measured.velocity_noise_std=0.0",
        "sensors.gps.vertical_noise_std=0.0",
    ),
)
SEEDS = (0, 7, 123456789)


def _record(scenario, steps: int, extra: tuple[str, ...] = ()):
    """Plant states (17,) at each step, the truth Odom the single loop hands the sensors, and
    the acceleration where the IMU is due (the values ``fly`` passes), for ``steps`` steps."""
    xs, truths, accs = [], [], {}
    orig_truth, orig_acc = DynamicsCore.truth, DynamicsCore.acceleration

    def truth(self):
        t = orig_truth(self)
        xs.append(np.array(self.plant.x[:17], dtype=float))
        truths.append(t)
        return t

    def acceleration(self):
        a = orig_acc(self)
        accs[len(xs) - 1] = a
        return a

    DynamicsCore.truth, DynamicsCore.acceleration = truth, acceleration
    try:
        fly(load_scenario(scenario, list(extra), duration=steps * 0.001 + 1e-9))
    finally:
        DynamicsCore.truth, DynamicsCore.acceleration = orig_truth, orig_acc
    return xs[:steps], truths[:steps], accs


def _suite(name: str, i: int, extra: tuple[str, ...] = ()) -> SensorSuite:
    return Stages(load_scenario(name, [*VARIANTS[i], *extra], seed=SEEDS[i])).sensors


def _odom_row(m) -> list[float]:
    return [*m.position, *m.orientation, *m.linear_velocity, *m.angular_velocity]


def _same(a: list[float], b: list[float]) -> bool:
    return all(x == y or (math.isnan(x) and math.isnan(y)) for x, y in zip(a, b, strict=True))


_RECORDED: dict = {}


def _recorded(name: str, extra: tuple[str, ...] = ()):
    if (name, extra) not in _RECORDED:
        _RECORDED[name, extra] = _record(name, STEPS, extra)
    return _RECORDED[name, extra]


def _compare(
    name: str,
    extra: tuple[str, ...] = (),
    compact_at: int | None = None,
    per_vehicle: tuple[tuple[str, ...], ...] = ((), (), ()),
) -> None:
    """Three vehicles (seeds and noise of VARIANTS, plus ``extra``, plus ``per_vehicle[i]``) on
    the recorded truth of ``name`` (with ``extra``): the batch's odom equals each suite's, float
    for float. With ``compact_at``, the middle vehicle is dropped at that step and the other two
    must go on unchanged."""
    scenario = load_scenario(name, [*extra, *per_vehicle[0]])
    assert unsupported(scenario.sensors) is None
    xs, truths, accs = _recorded(name, extra)
    singles = [_suite(name, i, (*extra, *per_vehicle[i])) for i in range(3)]
    batch = MeasuredBatch([_suite(name, i, (*extra, *per_vehicle[i])) for i in range(3)], scenario.dt)
    live = [0, 1, 2]
    n_imu = batch.imu_decimation
    published = 0
    for k in range(len(xs)):
        if k == compact_at:
            batch.compact(np.array([True, False, True]))
            live = [0, 2]
        n = len(live)
        S = np.repeat(xs[k][:, None], n, axis=1)
        due = n_imu and k % n_imu == 0
        acc = np.repeat(np.array(accs[k])[:, None], n, axis=1) if due else None
        mask = batch.step(k, S, acc)
        outs = [s.step(k, truths[k], accs[k] if due else (0.0, 0.0, 0.0)).measured for s in singles]
        outs = [outs[i] for i in live]
        if mask is None:
            assert all(o is None for o in outs), k
            continue
        for v, o in enumerate(outs):
            assert bool(mask[v]) == (o is not None), (k, v)
            if o is not None:
                published += 1
                got = batch.odom[:, v].tolist()
                assert _same(got, _odom_row(o)), (k, live[v], got, _odom_row(o))
    assert published > 2 * STEPS // int(batch.decimations[4])  # most steps that are due published


@pytest.mark.parametrize("name", sorted(shipped_scenarios()))
def test_batched_measured_state_equals_the_suites(name: str) -> None:
    _compare(name)


# Everything else MeasuredParams and the sensors allow that changes which code runs.
STRUCTURES = (
    ("sensors.measured.velocity_source=differentiated",),
    ("sensors.measured.velocity_source=differentiated", "sensors.measured.velocity_tau=0.0"),
    ("sensors.measured.delay=0.01",),
    ("sensors.measured.rate_hz=100.0", "sensors.measured.delay=0.02"),
    ("sensors.measured.timeout=0.004",),  # sources lost between samples: the NaN fields
    ("sensors.mocap.latency=0.0", "sensors.mocap.rate_hz=250.0", "sensors.imu.rate_hz=500.0"),
    ("sensors.measured.enabled=false",),
)


@pytest.mark.parametrize("name", ["hover-disturbed", "outdoor-wind", "hover"])
@pytest.mark.parametrize("extra", STRUCTURES, ids=lambda e: ",".join(x.split(".", 2)[-1] for x in e))
def test_every_structure_equals_the_suites(name: str, extra: tuple[str, ...]) -> None:
    if "enabled=false" in extra[0]:
        scenario = load_scenario(name, list(extra))
        batch = MeasuredBatch([Stages(scenario).sensors], scenario.dt)
        xs = _recorded(name)[0]
        assert all(batch.step(k, xs[k][:, None], None) is None for k in range(1, 100, 3))
        return
    _compare(name, extra)


@pytest.mark.parametrize("name", ["hover-disturbed", "outdoor-wind"])
def test_compact_drops_a_vehicle_and_the_others_go_on(name: str) -> None:
    _compare(name, compact_at=1234)


def test_unsupported_refuses_nothing_now_faults_batch() -> None:
    sc = load_scenario("hover-disturbed", ["sensors.faults=[{sensor: mocap, kind: dropout, start: 1.0}]"])
    assert unsupported(sc.sensors) is None
    assert all(unsupported(load_scenario(n).sensors) is None for n in shipped_scenarios())


# ---------------------------------------------------------------------------- faults


def _faults(*items: str) -> tuple[str, ...]:
    return ("sensors.faults=[" + ", ".join("{" + i + "}" for i in items) + "]",) if items else ()


# Per vehicle (three), different faults: every kind on every sensor, overlapping windows (the
# first listed acts), a freeze straight after a bias (it repeats the last clean sample), a freeze
# from t = 0 (no clean sample yet: the first one), open windows, and losses long enough for the
# measured state's timeout (its NaN fields) and for a vehicle without any fault beside the others.
MOCAP_FAULTS = (
    (
        _faults(
            "sensor: mocap, kind: dropout, start: 0.5, end: 1.2",
            "sensor: imu, kind: freeze, start: 1.5, end: 1.8",
            "sensor: mocap, kind: bias, start: 2.0, end: 2.5, bias: [0.1, -0.2, 0.05]",
        ),
        _faults(
            "sensor: mocap, kind: freeze, start: 0.3, end: 0.9",
            "sensor: imu, kind: dropout, start: 1.0, end: 1.6",
            "sensor: mocap, kind: dropout, start: 2.2",
        ),
        _faults(
            "sensor: imu, kind: bias, start: 0.2, end: 2.0, bias: [0.01, -0.02, 0.03]",
            "sensor: mocap, kind: bias, start: 0.5, end: 1.5, bias: [0.3, 0.0, -0.1]",
            "sensor: mocap, kind: freeze, start: 1.0, end: 2.0",
            "sensor: mocap, kind: freeze, start: 2.0",
        ),
    ),
    ((), _faults("sensor: mocap, kind: dropout, start: 0.7, end: 1.9"), ()),
)
GPS_FAULTS = (
    (
        _faults(
            "sensor: gps, kind: bias, start: 0.5, end: 1.5, bias: [1.0, -0.5, 0.3]",
            "sensor: baro, kind: freeze, start: 1.0, end: 2.0",
            "sensor: imu, kind: dropout, start: 2.2, end: 2.6",
        ),
        _faults(
            "sensor: gps, kind: dropout, start: 0.4, end: 1.4",
            "sensor: baro, kind: bias, start: 1.5, end: 2.5, bias: [40.0, 0.0, 0.0]",
            "sensor: gps, kind: freeze, start: 2.0",
        ),
        _faults(
            "sensor: baro, kind: dropout, start: 0.3, end: 1.0",
            "sensor: gps, kind: freeze, start: 0.0, end: 0.5",
            "sensor: imu, kind: freeze, start: 1.0, end: 1.5",
            "sensor: imu, kind: bias, start: 1.2, end: 2.5, bias: [0.0, 0.05, 0.0]",
        ),
    ),
    (
        _faults("sensor: gps, kind: dropout, start: 0.2"),
        (),
        _faults("sensor: baro, kind: dropout, start: 1.0"),
    ),
)


@pytest.mark.parametrize(
    "extra", [(), ("sensors.measured.velocity_source=differentiated",)], ids=["noise", "diff"]
)
@pytest.mark.parametrize(
    ("name", "faults"),
    [
        ("hover-disturbed", MOCAP_FAULTS[0]),
        ("hover-disturbed", MOCAP_FAULTS[1]),
        ("outdoor-wind", GPS_FAULTS[0]),
        ("outdoor-wind", GPS_FAULTS[1]),
        ("hover", MOCAP_FAULTS[0]),
    ],
    ids=["mocap-a", "mocap-b", "gps-a", "gps-b", "truth"],
)
def test_faulted_measured_state_equals_the_suites(name: str, faults, extra: tuple[str, ...]) -> None:
    _compare(name, extra, per_vehicle=faults)


def test_faulted_compact_keeps_each_vehicles_faults() -> None:
    _compare("outdoor-wind", compact_at=1500, per_vehicle=GPS_FAULTS[0])


# ---------------------------------------------------------------------------- kernels


def _unit(rng, n=4):
    q = rng.standard_normal(n)
    return tuple((q / np.sqrt(q @ q)).tolist())


def _v(rng, n=3, s=1.0):
    return tuple((rng.standard_normal(n) * s).tolist())


def _frame(rng):
    return gps.LocalTangentFrame(
        rng.uniform(-80, 80), rng.uniform(-180, 180), rng.uniform(-100, 3000)
    ).coefficients


def _cases(rng):
    """(kernel, arguments) pairs on random arguments, every switch both ways."""
    b = lambda: bool(rng.integers(2))  # noqa: E731
    f = _frame(rng)
    mc = measured.MeasuredCoefficients(
        float(rng.choice([math.inf, 2e7])), b(), b(), 0.02, 101325.0 + rng.normal(), 488.0, f
    )
    row = rng.standard_normal(10)
    row[6:10] = _unit(rng)
    stamps = [int(x) for x in rng.integers(0, 10**8, 4)]
    wins = tuple(
        (float(k0), float(k0 + rng.integers(1, 30)) if b() else math.inf, float(rng.integers(1, 4)), *_v(rng))
        for k0 in rng.integers(0, 50, 3)
    )
    return [
        (
            imu.imu_sample,
            (imu.ImuCoefficients(9.81, b(), b(), b(), True), _unit(rng), _v(rng), _v(rng, s=5), row),
        ),
        (
            baro.baro_pressure,
            (baro.BaroCoefficients(488.0, 101325.0, b()), rng.uniform(-100, 5000), rng.normal()),
        ),
        (baro.altitude_from_pressure, (rng.uniform(1.0, 110000.0), 101325.0)),
        (gps.gps_fix, (gps.GpsCoefficients(f, b(), b()), *_v(rng, s=3000), *_v(rng))),
        (gps.geodetic_to_enu, (f, rng.uniform(-80, 80), rng.uniform(-180, 180), rng.uniform(-100, 3000))),
        (gps.enu_to_geodetic, (f, *_v(rng, s=5000))),
        (gps.ecef_to_geodetic, _v(rng, s=6.4e6)),
        (gps.geodetic_to_ecef, (rng.uniform(-90, 90), rng.uniform(-180, 180), rng.uniform(-100, 3000))),
        (mocap.mocap_pose, (mocap.MocapCoefficients(b(), b(), True), _v(rng), _unit(rng), row[3:10].copy())),
        (measured.differentiator_gain, (float(rng.choice([0.0, 0.02])), rng.uniform(1e-3, 0.1))),
        (
            measured.low_passed_difference,
            (rng.normal(), rng.uniform(0, 1), rng.uniform(10, 1000), *_v(rng, 2)),
        ),
        (measured.mocap_velocity, (b(), _unit(rng), _unit(rng), _v(rng), _v(rng))),
        (measured.gps_velocity, (b(), _unit(rng), _v(rng), rng.normal(), rng.normal())),
        (measured.baro_velocity, (b(), _unit(rng), _v(rng), rng.normal())),
        (measured.baro_height, (mc, rng.uniform(80000.0, 102000.0))),
        (measured.mocap_output, (mc, *stamps[:3], _v(rng), _unit(rng), _v(rng), _v(rng), _unit(rng))),
        (measured.gps_baro_output, (mc, *stamps, *_v(rng, 6), _v(rng), _unit(rng))),
        (faults.active_fault, (int(rng.integers(0, 60)), wins)),
        (faults.active_fault, (int(rng.integers(0, 60)), np.array(wins))),
        (faults.fault_memory, (int(rng.integers(4)), _v(rng, 7), _v(rng, 7), b(), _v(rng, 7), b())),
        (faults.biased_vector, (_v(rng), wins[0])),
        (faults.biased_pressure, (rng.uniform(80000.0, 102000.0), wins[1])),
        (
            faults.biased_fix,
            (f, rng.uniform(-80, 80), rng.uniform(-180, 180), rng.uniform(-100, 3000), wins[2]),
        ),
    ]


def _flat(x):
    if isinstance(x, tuple):
        return [y for e in x for y in _flat(e)]
    return [float(x)]


_JITTED: dict = {}


def _jitted(fn):
    if fn not in _JITTED:
        _JITTED[fn] = jit(lambda *args: fn(*args))
    return _JITTED[fn]


def test_each_kernel_compiled_equals_its_python_form() -> None:
    rng = np.random.default_rng(2026)
    for _ in range(300):
        for fn, args in _cases(rng):
            py, nb = fn(*args), _jitted(fn)(*args)
            assert _same(_flat(nb), _flat(py)), (fn.__name__, args, nb, py)
