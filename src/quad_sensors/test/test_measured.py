"""Measured state: sources, delays, velocity estimates (noise, finite difference and its lag)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from quad_common.frames import quat_from_euler, quat_rotate, quat_rotate_inverse
from quad_common.wire import ImuSample, MocapSample, Odom
from quad_sensors.baro import BaroParams
from quad_sensors.gps import GpsParams
from quad_sensors.imu import ImuParams
from quad_sensors.measured import Differentiator, MeasuredParams, MeasuredState, differentiator_lag
from quad_sensors.mocap import MocapParams
from quad_sensors.sensors import SensorSuite, SensorSuiteParams

DT = 1e-3
G = 9.81
STEP_NS = 1_000_000


def quiet(**measured) -> SensorSuiteParams:
    return SensorSuiteParams(
        imu=ImuParams(
            gyro_noise_density=0.0,
            gyro_bias_walk_density=0.0,
            accel_noise_density=0.0,
            accel_bias_walk_density=0.0,
            attitude_noise=0.0,
        ),
        baro=BaroParams(noise_std=0.0),
        gps=GpsParams(horizontal_noise_std=0.0, vertical_noise_std=0.0),
        mocap=MocapParams(position_noise_std=0.0, attitude_noise_std=0.0, latency=0.0),
        measured=MeasuredParams(velocity_noise_std=0.0, **measured),
    )


def wobbly(k: int) -> Odom:
    """A truth whose every field changes every step."""
    t = k * DT
    return Odom(
        k * STEP_NS,
        (math.sin(t), 2.0 * t, 1.0 + t * t),
        quat_from_euler(0.3 * math.sin(3 * t), -0.2 * t, 0.5 + t),
        (math.cos(t), 0.5 - t, 0.1 * t),
        (0.2 * t, -0.1, math.sin(5 * t)),
    )


def ballistic(k: int, v0, acc, q) -> Odom:
    """Constant world acceleration ``acc`` from velocity ``v0`` at constant attitude ``q``."""
    t = k * DT
    pos = tuple(v0[i] * t + 0.5 * acc[i] * t * t for i in range(3))
    vw = tuple(v0[i] + acc[i] * t for i in range(3))
    return Odom(k * STEP_NS, pos, q, quat_rotate_inverse(q, vw), (0.0, 0.0, 0.0))


def run(params: SensorSuiteParams, truth_of, steps: int, seed: int = 0):
    suite = SensorSuite(params, np.random.default_rng(seed), DT, G)
    return suite, [suite.step(k, truth_of(k), (0.0, 0.0, 0.0)) for k in range(steps)]


def test_truth_source_is_exact_even_with_noisy_sensors():
    p = dataclasses.replace(SensorSuiteParams(), measured=MeasuredParams(source="truth"))
    _, outs = run(p, wobbly, 300)
    for k, o in enumerate(outs):
        if k % 3 == 0:
            t = wobbly(k)
            assert o.measured == Odom(
                k * STEP_NS, t.position, t.orientation, t.linear_velocity, t.angular_velocity
            )
        else:
            assert o.measured is None


def test_mocap_source_zero_noise_is_truth_exactly():
    p = quiet(source="mocap")
    p = dataclasses.replace(p, mocap=dataclasses.replace(p.mocap, rate_hz=1000.0 / 3.0))
    _, outs = run(p, wobbly, 600)
    for k in range(0, 600, 3):
        assert outs[k].measured == wobbly(k)


def test_mocap_source_holds_and_delays():
    """Position, attitude and truth_noise velocity are those of step k_m - N (k_m: last mocap step)."""
    n_delay = 7
    p = quiet(source="mocap")
    p = dataclasses.replace(p, mocap=dataclasses.replace(p.mocap, latency=n_delay * DT))
    _, outs = run(p, wobbly, 1000)
    for k in range(0, 1000, 3):
        m = outs[k].measured
        src = wobbly(max(k - k % 10 - n_delay, 0))
        assert m.stamp_ns == k * STEP_NS
        assert (m.position, m.orientation, m.linear_velocity) == (
            src.position,
            src.orientation,
            src.linear_velocity,
        )
        assert m.angular_velocity == wobbly(k).angular_velocity  # gyro, current


def test_gps_baro_source_zero_noise():
    p = quiet(source="gps_baro", rate_hz=100.0)
    p = dataclasses.replace(
        p,
        imu=dataclasses.replace(p.imu, rate_hz=100.0),
        gps=dataclasses.replace(p.gps, rate_hz=100.0),
        baro=dataclasses.replace(p.baro, rate_hz=100.0),
    )
    _, outs = run(p, wobbly, 1000)
    for k in range(0, 1000, 10):
        m, t = outs[k].measured, wobbly(k)
        np.testing.assert_allclose(m.position, t.position, rtol=0, atol=1e-6)
        assert m.orientation == t.orientation and m.angular_velocity == t.angular_velocity
        np.testing.assert_allclose(m.linear_velocity, t.linear_velocity, rtol=0, atol=1e-12)


def test_gps_baro_holds_each_source():
    """Default rates: east/north from the last GPS fix (10 Hz), up from the last baro sample (50 Hz)."""
    _, outs = run(quiet(source="gps_baro"), wobbly, 600)
    for k in range(0, 600, 3):
        m = outs[k].measured
        g, b = wobbly(k - k % 100), wobbly(k - k % 20)
        np.testing.assert_allclose(m.position, (g.position[0], g.position[1], b.position[2]), atol=1e-6)
        vw = quat_rotate(m.orientation, m.linear_velocity)
        vg, vb = quat_rotate(g.orientation, g.linear_velocity), quat_rotate(b.orientation, b.linear_velocity)
        np.testing.assert_allclose(vw, (vg[0], vg[1], vb[2]), atol=1e-12)
        assert m.orientation == wobbly(k).orientation


def test_angular_velocity_is_the_gyro_with_its_bias():
    p = quiet(source="mocap")
    p = dataclasses.replace(p, imu=dataclasses.replace(p.imu, gyro_bias_initial=(0.01, -0.02, 0.005)))
    _, outs = run(p, wobbly, 60)
    for k in range(0, 60, 3):
        w = wobbly(k).angular_velocity
        assert outs[k].measured.angular_velocity == outs[k].imu.angular_velocity
        assert outs[k].measured.angular_velocity == (w[0] + 0.01, w[1] - 0.02, w[2] + 0.005)


def test_truth_noise_velocity_std():
    sigma = 0.05
    ms = MeasuredState(MeasuredParams(velocity_noise_std=sigma), np.random.default_rng(8), DT, 1000.0 / 3.0)
    q = quat_from_euler(0.2, 0.1, -1.0)
    v_true_w = (1.0, -2.0, 0.5)
    cap = Odom(0, (0.0, 0.0, 1.0), q, quat_rotate_inverse(q, v_true_w), (0.0, 0.0, 0.0))
    ms.on_imu(ImuSample(0, q, (0.0, 0.0, 0.0), (0.0, 0.0, G)))
    errs = []
    for j in range(20000):
        ms.on_mocap(MocapSample(j, cap.position, q), cap)
        errs.append(np.subtract(quat_rotate(q, ms.output(j, cap).linear_velocity), v_true_w))
    np.testing.assert_allclose(np.std(errs, axis=0), sigma, rtol=0.05)
    assert np.all(np.abs(np.mean(errs, axis=0)) < 4 * sigma / math.sqrt(20000))


def _feed_mocap(ms: MeasuredState, truth_of, samples: int, period_ns: int):
    out = []
    for j in range(samples):
        t = truth_of(j)
        s = MocapSample(j * period_ns, t.position, t.orientation)
        ms.on_imu(ImuSample(j * period_ns, t.orientation, t.angular_velocity, (0.0, 0.0, G)))
        ms.on_mocap(s, t)
        out.append(ms.output(j * period_ns, t))
    return out


@pytest.mark.parametrize("tau", [0.0, 0.005, 0.02, 0.1])
def test_differentiated_constant_velocity_converges(tau):
    """Starting at rest, the estimate error of a constant velocity is exactly (1 - a)^j v."""
    period = 0.01
    q = quat_from_euler(0.1, -0.2, 0.7)
    v = (1.5, -0.5, 0.25)

    def truth_of(j):
        t = j * period
        return Odom(
            0, (3.0 + v[0] * t, -1.0 + v[1] * t, 2.0 + v[2] * t), q, quat_rotate_inverse(q, v), (0.0,) * 3
        )

    p = MeasuredParams(velocity_source="differentiated", velocity_tau=tau)
    ms = MeasuredState(p, np.random.default_rng(0), DT, 100.0)
    a = 1.0 - math.exp(-period / tau) if tau > 0 else 1.0
    outs = _feed_mocap(ms, truth_of, 300, 10_000_000)
    for j, o in enumerate(outs):
        vw = quat_rotate(o.orientation, o.linear_velocity)
        expected = [vi * (1.0 - (1.0 - a) ** j) for vi in v]
        np.testing.assert_allclose(vw, expected, rtol=0, atol=1e-9)
    np.testing.assert_allclose(outs[-1].linear_velocity, quat_rotate_inverse(q, v), atol=1e-9)


def test_differentiated_lag_under_constant_acceleration():
    period, tau = 0.01, 0.02
    v0, acc = (0.5, -1.0, 2.0), (1.0, 2.0, -3.0)
    q = (1.0, 0.0, 0.0, 0.0)

    def truth_of(j):
        return ballistic(j * 10, v0, acc, q)

    ms = MeasuredState(
        MeasuredParams(velocity_source="differentiated", velocity_tau=tau),
        np.random.default_rng(0),
        DT,
        100.0,
    )
    lag = differentiator_lag(period, tau)
    a = 1.0 - math.exp(-period / tau)
    assert lag == pytest.approx(period / 2 + period * (1 - a) / a, rel=1e-15)
    assert lag == pytest.approx(0.0204, abs=1e-4)  # the figure quoted in the docstring
    outs = _feed_mocap(ms, truth_of, 400, 10_000_000)
    for j in range(150, 400):
        t = j * period
        np.testing.assert_allclose(
            outs[j].linear_velocity, [v0[i] + acc[i] * (t - lag) for i in range(3)], atol=1e-8
        )


def test_differentiated_through_suite_includes_latency():
    """Mocap 100 Hz, 5 ms latency: the estimate is the true velocity of lag + latency before the sample."""
    v0, acc = (0.5, -1.0, 0.2), (1.0, 2.0, -0.5)
    q = quat_from_euler(0.0, 0.0, 0.9)
    p = quiet(source="mocap", velocity_source="differentiated", velocity_tau=0.02)
    p = dataclasses.replace(p, mocap=dataclasses.replace(p.mocap, latency=0.005))
    _, outs = run(p, lambda k: ballistic(k, v0, acc, q), 3000)
    lag = differentiator_lag(0.01, 0.02)
    for k in range(1500, 3000, 3):
        t_sample = (k - k % 10) * DT
        vw = quat_rotate(outs[k].measured.orientation, outs[k].measured.linear_velocity)
        np.testing.assert_allclose(
            vw, [v0[i] + acc[i] * (t_sample - 0.005 - lag) for i in range(3)], atol=1e-8
        )


def test_differentiated_gps_baro_converges():
    v = (2.0, -1.0, 0.5)
    q = quat_from_euler(0.05, -0.1, 2.0)
    p = quiet(source="gps_baro", velocity_source="differentiated", velocity_tau=0.05)
    _, outs = run(p, lambda k: ballistic(k, v, (0.0, 0.0, 0.0), q), 4000)
    np.testing.assert_allclose(
        outs[3999 - 3999 % 3].measured.linear_velocity, quat_rotate_inverse(q, v), atol=1e-6
    )


def test_velocity_is_output_in_body_frame():
    """Yawed +90 deg and flying world +x: body velocity is (0, -1, 0) (REP 105)."""
    q = quat_from_euler(0.0, 0.0, math.pi / 2)
    p = quiet(source="mocap", velocity_source="differentiated", velocity_tau=0.0)
    _, outs = run(p, lambda k: ballistic(k, (1.0, 0.0, 0.0), (0.0, 0.0, 0.0), q), 100)
    np.testing.assert_allclose(outs[99].measured.linear_velocity, (0.0, -1.0, 0.0), atol=1e-9)


def test_no_output_before_the_sources_have_reported():
    for source in ("mocap", "gps_baro"):
        ms = MeasuredState(MeasuredParams(source=source), np.random.default_rng(0), DT, 100.0)
        assert ms.output(0, wobbly(0)) is None
    ms = MeasuredState(MeasuredParams(source="truth"), np.random.default_rng(0), DT, 100.0)
    assert ms.output(5, wobbly(0)) == wobbly(0)._replace(stamp_ns=5)


def test_differentiator_handles_repeated_stamps():
    d = Differentiator(0.0, 2)
    assert d.update(0, (0.0, 0.0)) == (0.0, 0.0)
    assert d.update(10_000_000, (0.1, -0.2)) == pytest.approx((10.0, -20.0))
    assert d.update(10_000_000, (0.5, 0.5)) == pytest.approx((10.0, -20.0))  # same time: no difference


def test_truth_source_restamps_the_truth():
    ms = MeasuredState(MeasuredParams(source="truth"), np.random.default_rng(0), DT, 100.0)
    t = wobbly(7)
    assert ms.output(7 * STEP_NS, t) == t  # same stamp: the truth itself
    o = ms.output(8 * STEP_NS, t)
    assert o == Odom(8 * STEP_NS, t.position, t.orientation, t.linear_velocity, t.angular_velocity)
