"""Sensor faults: dropout (NaN samples, the measured state loses the source), freeze, bias."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quad_common.params import ParameterError, from_mapping
from quad_common.wire import Odom
from quad_sensors.faults import SensorFault
from quad_sensors.sensors import SensorSuite, SensorSuiteParams

DT = 0.001


def _truth(k: int) -> Odom:
    t = k * DT
    return Odom(
        k * 1_000_000, (0.1 * t, -0.2 * t, 1.0), (1.0, 0.0, 0.0, 0.0), (0.1, -0.2, 0.0), (0.0, 0.0, 0.0)
    )


def _fly(faults: list[dict], steps: int = 1000, **measured) -> list:
    params = from_mapping(SensorSuiteParams, {"faults": faults, "measured": {"rate_hz": 1000.0, **measured}})
    suite = SensorSuite(params, np.random.default_rng(3), DT)
    return [suite.step(k, _truth(k), (0.0, 0.0, 0.0)) for k in range(steps)]


def _finite(v) -> bool:
    return all(math.isfinite(x) for x in v)


def test_outside_their_window_faults_change_nothing() -> None:
    clean = _fly([])
    late = _fly([{"sensor": "mocap", "kind": "dropout", "start": 5.0}])
    assert late == clean


def test_a_mocap_dropout_publishes_nan_and_the_measured_state_loses_position_not_attitude() -> None:
    out = _fly([{"sensor": "mocap", "kind": "dropout", "start": 0.2, "end": 0.4}])
    clean = _fly([])
    assert out[:200] == clean[:200]  # nothing changes before the fault
    mocap = [(k, o.mocap) for k, o in enumerate(out) if o.mocap is not None]
    for k, s in mocap:
        dropped = 200 <= k < 400
        assert (not _finite(s.position)) == dropped and (not _finite(s.orientation)) == dropped
        assert s.stamp_ns == k * 1_000_000  # published on the grid all the same
    # default timeout: 3 mocap periods (30 ms) + the 5 ms latency after the last valid sample (k = 190)
    assert all(_finite(out[k].measured.position) for k in range(190, 226))
    for k in (226, 300, 399):
        m = out[k].measured
        assert not _finite(m.position) and not _finite(m.linear_velocity)
        assert _finite(m.orientation) and _finite(m.angular_velocity)  # the AHRS and the gyro
        assert m.orientation == out[k - k % 3].imu.orientation
    for k in (420, 999):  # back: position from mocap again
        assert _finite(out[k].measured.position)


def test_freeze_repeats_the_last_sample_with_new_stamps() -> None:
    out = _fly([{"sensor": "mocap", "kind": "freeze", "start": 0.2, "end": 0.3}])
    clean = _fly([])
    before = clean[190].mocap
    for k in range(200, 300, 10):
        assert out[k].mocap == before._replace(stamp_ns=k * 1_000_000)
    assert out[310].mocap == clean[310].mocap


def test_bias_offsets_each_sensor() -> None:
    faults = [
        {"sensor": "mocap", "kind": "bias", "start": 0.1, "bias": [0.5, -0.25, 0.1]},
        {"sensor": "imu", "kind": "bias", "start": 0.1, "bias": [0.01, 0.02, -0.03]},
        {"sensor": "baro", "kind": "bias", "start": 0.1, "bias": [12.0, 0.0, 0.0]},
        {"sensor": "gps", "kind": "bias", "start": 0.1, "bias": [3.0, -4.0, 0.0]},
    ]
    out, clean = _fly(faults), _fly([])
    from quad_sensors.gps import GpsParams, LocalTangentFrame

    g = GpsParams()
    frame = LocalTangentFrame(g.lat0, g.lon0, g.alt0)
    for k in (300, 900):
        d = np.subtract(out[k].mocap.position, clean[k].mocap.position)
        assert d == pytest.approx([0.5, -0.25, 0.1], abs=1e-12)
        d = np.subtract(out[k].imu.angular_velocity, clean[k].imu.angular_velocity)
        assert d == pytest.approx([0.01, 0.02, -0.03], abs=1e-15)
        assert out[k].baro.pressure - clean[k].baro.pressure == pytest.approx(12.0, abs=1e-9)
        a = frame.geodetic_to_enu(out[k].gps.latitude, out[k].gps.longitude, out[k].gps.altitude)
        b = frame.geodetic_to_enu(clean[k].gps.latitude, clean[k].gps.longitude, clean[k].gps.altitude)
        assert np.subtract(a, b) == pytest.approx([3.0, -4.0, 0.0], abs=1e-6)


@pytest.mark.parametrize(
    ("fault", "key"),
    [
        ({"sensor": "mocap", "start": 2.0, "end": 1.0}, "faults[0].end"),
        ({"sensor": "mocap", "kind": "dropout", "bias": [1.0, 0.0, 0.0]}, "faults[0].bias"),
        ({"sensor": "sonar"}, "faults[0].sensor"),
        ({"sensor": "mocap", "start": -1.0}, "faults[0].start"),
    ],
)
def test_a_bad_fault_is_refused_naming_its_key(fault: dict, key: str) -> None:
    with pytest.raises(ParameterError) as exc:
        from_mapping(SensorSuiteParams, {"faults": [fault]})
    assert exc.value.key == key


def test_a_fault_on_a_disabled_sensor_is_refused() -> None:
    gps_off = from_mapping(type(SensorSuiteParams().gps), {"enabled": False})
    with pytest.raises(ParameterError, match="gps is not enabled"):
        SensorSuiteParams(gps=gps_off, faults=(SensorFault(sensor="gps"),))
