"""Motion capture: exact pose, delay line, noise statistics, latency validation."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from quad_common.frames import quat_from_euler
from quad_common.params import ParameterError
from quad_common.wire import Odom
from quad_sensors.mocap import Mocap, MocapParams, latency_steps

DT = 1e-3
QUIET = MocapParams(position_noise_std=0.0, attitude_noise_std=0.0, latency=0.0)


def truth_of(k: int) -> Odom:
    """A pose that changes every step, so any delay shows."""
    t = k * DT
    return Odom(
        k * 1_000_000,
        (float(k), 2.0 * t, -t * t),
        quat_from_euler(0.1 * t, -0.2 * t, 0.3 + t),
        (1.0, 0.0, 0.0),
        (0.0, 0.0, 0.0),
    )


def run(p: MocapParams, steps: int, seed: int = 0) -> dict[int, tuple]:
    m = Mocap(p, np.random.default_rng(seed), DT)
    out = {}
    for k in range(steps):
        truth = truth_of(k)
        m.push(truth)
        if k % m.n == 0:
            out[k] = (m.sample(k * 1_000_000, truth), m.captured)
    return out


def test_zero_noise_zero_latency_is_truth():
    for k, (s, cap) in run(QUIET, 500).items():
        t = truth_of(k)
        assert s.stamp_ns == k * 1_000_000
        assert s.position == t.position and s.orientation == t.orientation
        assert cap == t


@pytest.mark.parametrize("n_delay", [1, 5, 37])
def test_latency_delays_by_exactly_n_steps(n_delay):
    p = MocapParams(position_noise_std=0.0, attitude_noise_std=0.0, latency=n_delay * DT)
    assert Mocap(p, np.random.default_rng(0), DT).latency_steps == n_delay
    out = run(p, 800)
    assert sorted(out) == list(range(0, 800, 10))
    for k, (s, cap) in out.items():
        src = truth_of(max(k - n_delay, 0))  # before N steps: the first pose
        assert s.position == src.position and s.orientation == src.orientation
        assert cap == src
        assert s.stamp_ns == k * 1_000_000  # delivery time


def test_latency_must_be_whole_steps():
    with pytest.raises(ParameterError) as e:
        Mocap(MocapParams(latency=0.0025), np.random.default_rng(0), 1e-3)
    assert e.value.key == "mocap.latency"
    assert latency_steps(0.02, 1e-3) == 20
    assert latency_steps(0.043, 1e-3) == 43  # 0.043 / 0.001 = 42.99999999999999
    with pytest.raises(ParameterError):
        MocapParams(latency=-0.001)
    with pytest.raises(ParameterError) as e:
        Mocap(MocapParams(rate_hz=75.0), np.random.default_rng(0), DT)
    assert e.value.key == "mocap.rate_hz"


def test_noise_std():
    sp, sa = 0.003, 0.004
    p = MocapParams(rate_hz=1000.0, position_noise_std=sp, attitude_noise_std=sa, latency=0.0)
    out = run(p, 20000, seed=11)
    ks = sorted(out)
    pos_err = np.array([np.subtract(out[k][0].position, truth_of(k).position) for k in ks])
    q_meas = np.array([out[k][0].orientation for k in ks])[:, [1, 2, 3, 0]]  # scipy: scalar last
    q_true = np.array([truth_of(k).orientation for k in ks])[:, [1, 2, 3, 0]]
    rot_err = (Rotation.from_quat(q_true).inv() * Rotation.from_quat(q_meas)).as_rotvec()
    assert len(pos_err) == 20000
    np.testing.assert_allclose(np.std(pos_err, axis=0), sp, rtol=0.05)
    np.testing.assert_allclose(np.std(rot_err, axis=0), sa, rtol=0.05)
    assert np.all(np.abs(np.mean(pos_err, axis=0)) < 4 * sp / np.sqrt(20000))
