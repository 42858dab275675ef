"""Blocked noise helpers: zero channels draw nothing, walks continue across blocks, exp map."""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation

from quad_sensors.noise import NormalStream, RowSource, normal_block, random_walk_block, rotation_block


def test_zero_std_draws_nothing():
    rng = np.random.default_rng(1)
    s = NormalStream(rng, 0.0)
    assert [s.draw() for _ in range(10)] == [0.0] * 10 and s.draw3() == (0.0, 0.0, 0.0)
    assert normal_block(rng, 0.0, 4, 3).tolist() == [[0.0] * 3] * 4
    assert rotation_block(rng, 0.0, 2).tolist() == [[1.0, 0.0, 0.0, 0.0]] * 2
    assert rng.random() == np.random.default_rng(1).random()  # generator untouched


def test_stream_values_are_the_generator_values_scaled():
    s = NormalStream(np.random.default_rng(2), 0.5, block=6)
    got = [s.draw3() for _ in range(4)]  # crosses a block boundary
    ref = (np.random.default_rng(2).standard_normal(12) * 0.5).tolist()
    assert got == [tuple(ref[i : i + 3]) for i in range(0, 12, 3)]


def test_random_walk_continues_across_blocks():
    a1, nxt = random_walk_block(np.random.default_rng(3), 0.1, 5, (1.0, -1.0))
    rng = np.random.default_rng(3)
    first, nxt = random_walk_block(rng, 0.1, 5, (1.0, -1.0))
    second, _ = random_walk_block(rng, 0.1, 5, nxt)
    inc = np.random.default_rng(3).standard_normal((10, 2)) * 0.1
    ref = np.vstack(([1.0, -1.0], np.add([1.0, -1.0], np.cumsum(inc, axis=0)[:-1])))
    np.testing.assert_array_equal(first, a1)
    np.testing.assert_allclose(np.vstack((first, second)), ref, rtol=0, atol=1e-14)
    assert first[0].tolist() == [1.0, -1.0]


def test_rotation_block_is_the_exp_map():
    rng = np.random.default_rng(4)
    q = rotation_block(rng, 0.3, 500)
    d = np.random.default_rng(4).standard_normal((500, 3)) * 0.3
    np.testing.assert_allclose(Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_rotvec(), d, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-15)
    # the small-angle branch agrees with the closed form
    tiny = rotation_block(np.random.default_rng(5), 1e-10, 3)
    dt = np.random.default_rng(5).standard_normal((3, 3)) * 1e-10
    angle = np.linalg.norm(dt, axis=1)
    np.testing.assert_allclose(tiny[:, 0], np.cos(angle / 2), rtol=0, atol=1e-16)
    np.testing.assert_allclose(tiny[:, 1:], dt * (np.sin(angle / 2) / angle)[:, None], rtol=1e-12)
    assert math.isclose(tiny[0, 0], 1.0)


def test_row_source_refills():
    calls = []

    def fill(n):
        calls.append(n)
        return np.arange(2 * n, dtype=float).reshape(n, 2) + 100 * len(calls)

    rows = RowSource(fill, rows=3)
    got = [rows.next() for _ in range(7)]
    assert calls == [3, 3, 3]
    assert got[0] == [100.0, 101.0] and got[3] == [200.0, 201.0] and got[6] == [300.0, 301.0]
