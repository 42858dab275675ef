"""quadsim.sim.highband: the rotor speeds' power above 20 Hz, against its closed form (Parseval)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadsim.sim.highband import BLOCK, HighBand, HighBandBatch, highpass, window_power

DT = 1e-3


def _fly_signal(w: np.ndarray, every: int = 10) -> tuple[list[float], list[float]]:
    """Push samples w (n, 4) as fly() does (a mark every ``every`` samples, a flush per block)."""
    hb = HighBand(DT)
    t = []
    for k, row in enumerate(w):
        hb.buf.extend(row.tolist())
        if k % every == 0:
            hb.mark()
            t.append(k * DT)
        if k % BLOCK == BLOCK - 1:
            hb.flush()
    hb.flush()
    return t, hb.energy


@pytest.mark.parametrize(("f_hz", "expected"), [(100.0, 0.5 * 3.0**2), (2.0, 0.0)])
def test_a_sine_above_the_corner_keeps_its_power_and_one_below_loses_it(f_hz: float, expected: float) -> None:
    """A 3 rad/s sine on top of 600 rad/s: at 100 Hz its power A^2 / 2 = 4.5 passes (the
    Butterworth gain at 5x the corner is 1 - 1e-6), at 2 Hz it is gone (gain (2/20)^4 = 1e-4)."""
    t = np.arange(0, 6.0, DT)
    w = 600.0 + 3.0 * np.sin(2 * math.pi * f_hz * t)[:, None] * np.ones(4)
    tt, energy = _fly_signal(w)
    p = window_power(tt, energy, DT, 2.0)
    assert p == pytest.approx(expected, abs=5e-3 * 4.5)


def test_blocks_marks_and_the_batch_give_the_same_floats() -> None:
    rng = np.random.default_rng(3)
    n = 5 * BLOCK + 17
    w = 500.0 + rng.normal(0.0, 20.0, (n, 4, 3))
    batch = HighBandBatch(DT, 3, math.ceil(n / 10))
    for k in range(n):
        if batch.push(w[k]):
            batch.flush(np.arange(3))
        if k % 10 == 0:
            batch.mark(k // 10)
        if k == 3001:  # a flush at an arbitrary step (a vehicle stopped) changes nothing
            batch.flush(np.arange(3))
    batch.flush(np.arange(3))
    for v in range(3):
        _, energy = _fly_signal(w[:, :, v])
        assert batch.energy[v].tolist() == energy
    # the running total is the sum of squares of the filtered speeds (scipy, one call)
    from scipy import signal

    y = signal.sosfilt(highpass(DT), w[:, :, 2], axis=0)  # the last vehicle's
    assert energy[-1] == pytest.approx(float(np.sum(y[: (n - 1) // 10 * 10 + 1] ** 2)), rel=1e-12)


def test_no_power_without_a_band_above_20_hz() -> None:
    assert highpass(0.03) is None
    hb = HighBand(0.03)
    hb.buf.extend([1.0, 2.0, 3.0, 4.0])
    hb.mark()
    hb.flush()
    assert math.isnan(hb.energy[0])
    assert math.isnan(window_power([0.0], [0.0], DT, 0.0))
