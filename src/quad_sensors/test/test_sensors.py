"""The sensor suite: schedule, stamps, exact zero-noise outputs, seeding and parameter errors."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from quad_common.frames import quat_from_euler, quat_rotate_inverse
from quad_common.params import ParameterError, from_mapping, to_mapping
from quad_common.wire import Odom
from quad_sensors.baro import pressure_from_altitude
from quad_sensors.measured import MeasuredParams
from quad_sensors.sensors import SensorOutputs, SensorSuite, SensorSuiteParams

DT = 1e-3
G = 9.81
FIELDS = ("imu", "baro", "gps", "mocap", "measured")


def truth_of(k: int) -> Odom:
    t = k * DT
    return Odom(
        k * 1_000_000,
        (math.sin(t), math.cos(2 * t), 1.0 + 0.5 * t),
        quat_from_euler(0.2 * math.sin(t), 0.1 * math.cos(3 * t), t),
        (0.3, -0.2 * t, 0.1),
        (0.1 * t, 0.2, -0.3 * math.sin(t)),
    )


def accel_of(k: int) -> tuple[float, float, float]:
    t = k * DT
    return (-math.sin(t), -4.0 * math.cos(2 * t), 0.0)


def run(params: SensorSuiteParams, steps: int, seed: int = 0, dt: float = DT) -> list[SensorOutputs]:
    suite = SensorSuite(params, np.random.default_rng(seed), dt, G)
    return [suite.step(k, truth_of(k), accel_of(k)) for k in range(steps)]


def quiet() -> SensorSuiteParams:
    return from_mapping(
        SensorSuiteParams,
        {
            "imu": {
                "gyro_noise_density": 0.0,
                "gyro_bias_walk_density": 0.0,
                "accel_noise_density": 0.0,
                "accel_bias_walk_density": 0.0,
                "attitude_noise": 0.0,
            },
            "baro": {"noise_std": 0.0},
            "gps": {"horizontal_noise_std": 0.0, "vertical_noise_std": 0.0},
            "mocap": {"position_noise_std": 0.0, "attitude_noise_std": 0.0, "latency": 0.0},
            "measured": {"velocity_noise_std": 0.0},
        },
    )


def test_samples_appear_exactly_when_due_with_exact_stamps():
    suite = SensorSuite(SensorSuiteParams(), np.random.default_rng(0), DT, G)
    assert suite.decimations == {"imu": 3, "baro": 20, "gps": 100, "mocap": 10, "measured": 3}
    outs = [suite.step(k, truth_of(k), accel_of(k)) for k in range(3001)]
    for k, o in enumerate(outs):
        assert o.stamp_ns == k * 1_000_000 and isinstance(o.stamp_ns, int)
        for name, n in suite.decimations.items():
            sample = getattr(o, name)
            assert (sample is not None) == (k % n == 0), (name, k)
            if sample is not None:
                assert sample.stamp_ns == o.stamp_ns


def test_other_base_step_and_rates():
    p = from_mapping(
        SensorSuiteParams,
        {
            "imu": {"rate_hz": 250},
            "baro": {"rate_hz": 25},
            "gps": {"rate_hz": 5},
            "measured": {"rate_hz": 500},
        },
    )
    suite = SensorSuite(p, np.random.default_rng(0), 0.5e-3, G)
    assert suite.decimations == {"imu": 8, "baro": 80, "gps": 400, "mocap": 20, "measured": 4}
    assert suite.step(7, truth_of(7), accel_of(7)).stamp_ns == 3_500_000


@pytest.mark.parametrize(
    ("key", "rate"),
    [("imu", 300.0), ("baro", 30.0), ("gps", 3.0), ("mocap", 75.0), ("measured", 450.0)],
)
def test_rate_that_is_not_a_decimation_names_the_key(key, rate):
    p = SensorSuiteParams()
    p = dataclasses.replace(p, **{key: dataclasses.replace(getattr(p, key), rate_hz=rate)})
    with pytest.raises(ParameterError) as e:
        SensorSuite(p, np.random.default_rng(0), DT)
    assert e.value.key == f"{key}.rate_hz"


def test_bad_latency_and_dt():
    p = from_mapping(SensorSuiteParams, {"mocap": {"latency": 0.0015}})
    with pytest.raises(ParameterError) as e:
        SensorSuite(p, np.random.default_rng(0), DT)
    assert e.value.key == "mocap.latency"
    with pytest.raises(ParameterError) as e:
        SensorSuite(SensorSuiteParams(), np.random.default_rng(0), 1e-3 + 1e-13)
    assert e.value.key == "dt"


def test_source_needs_its_sensors():
    for mapping in (
        {"mocap": {"enabled": False}},
        {"imu": {"enabled": False}},
        {"measured": {"source": "gps_baro"}, "baro": {"enabled": False}},
        {"measured": {"source": "gps_baro"}, "gps": {"enabled": False}},
    ):
        with pytest.raises(ParameterError) as e:
            from_mapping(SensorSuiteParams, mapping)
        assert e.value.key == "measured.source"
    # fine without: truth needs nothing, and a disabled measured state needs nothing
    from_mapping(SensorSuiteParams, {"measured": {"source": "truth"}, "imu": {"enabled": False}})
    from_mapping(SensorSuiteParams, {"measured": {"enabled": False}, "mocap": {"enabled": False}})


def test_mapping_round_trip_and_errors():
    p = from_mapping(
        SensorSuiteParams, {"measured": {"source": "gps_baro", "velocity_source": "differentiated"}}
    )
    assert p.measured.source == "gps_baro"
    assert from_mapping(SensorSuiteParams, to_mapping(p)) == p
    with pytest.raises(ParameterError) as e:
        from_mapping(SensorSuiteParams, {"imu": {"gyro_noise": 1.0}})
    assert e.value.key == "imu.gyro_noise"
    with pytest.raises(ParameterError) as e:
        from_mapping(SensorSuiteParams, {"measured": {"source": "lidar"}})
    assert e.value.key == "measured.source"
    with pytest.raises(ParameterError) as e:
        from_mapping(SensorSuiteParams, {"imu": {"gyro_bias_initial": [0.0, 1.0]}})
    assert e.value.key == "imu.gyro_bias_initial"


def test_zero_noise_everything_is_truth():
    p = quiet()
    p = dataclasses.replace(p, mocap=dataclasses.replace(p.mocap, rate_hz=1000.0 / 3.0))
    outs = run(p, 1200)
    frame = SensorSuite(p, np.random.default_rng(0), DT).gps.frame
    for k, o in enumerate(outs):
        t, a = truth_of(k), accel_of(k)
        if o.imu is not None:
            assert o.imu.angular_velocity == t.angular_velocity
            assert o.imu.orientation == t.orientation
            assert o.imu.linear_acceleration == quat_rotate_inverse(t.orientation, (a[0], a[1], a[2] + G))
        if o.mocap is not None:
            assert (o.mocap.position, o.mocap.orientation) == (t.position, t.orientation)
        if o.measured is not None:
            assert o.measured == t
        if o.baro is not None:
            assert o.baro.pressure == pressure_from_altitude(488.0 + t.position[2])
        if o.gps is not None:
            enu = frame.geodetic_to_enu(o.gps.latitude, o.gps.longitude, o.gps.altitude)
            np.testing.assert_allclose(enu, t.position, rtol=0, atol=1e-6)


def test_hover_at_rest_reads_g():
    suite = SensorSuite(quiet(), np.random.default_rng(0), DT, 9.80665)
    rest = Odom(0, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    assert suite.step(0, rest, (0.0, 0.0, 0.0)).imu.linear_acceleration == (0.0, 0.0, 9.80665)


def _samples(outs: list[SensorOutputs], name: str) -> list:
    return [getattr(o, name) for o in outs if getattr(o, name) is not None]


def test_seed_determinism():
    a, b, c = (
        run(SensorSuiteParams(), 1000, seed=5),
        run(SensorSuiteParams(), 1000, seed=5),
        run(SensorSuiteParams(), 1000, seed=6),
    )
    assert a == b
    for name in FIELDS:
        assert _samples(a, name) != _samples(c, name)


def test_one_sensor_noise_is_independent_of_the_others():
    base = SensorSuiteParams(measured=MeasuredParams(source="truth"))
    full = run(base, 2000, seed=3)
    for off in ("imu", "baro", "gps", "mocap"):
        p = dataclasses.replace(base, **{off: dataclasses.replace(getattr(base, off), enabled=False)})
        outs = run(p, 2000, seed=3)
        assert _samples(outs, off) == []
        for name in ("imu", "baro", "gps", "mocap"):
            if name != off:
                assert _samples(outs, name) == _samples(full, name), (off, name)
    # re-tuning one sensor's noise changes nothing elsewhere either
    p = dataclasses.replace(
        base, imu=dataclasses.replace(base.imu, gyro_noise_density=0.0, attitude_noise=0.0)
    )
    outs = run(p, 2000, seed=3)
    assert _samples(outs, "mocap") == _samples(full, "mocap")
    assert _samples(outs, "imu") != _samples(full, "imu")


def test_parent_generator_stream_is_not_consumed():
    rng = np.random.default_rng(17)
    SensorSuite(SensorSuiteParams(), rng, DT)
    assert rng.random() == np.random.default_rng(17).random()
