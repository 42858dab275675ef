"""Random streams of a run: one independent generator per stage, all from the scenario seed.

The dynamics node and the direct loop both call ``stream(seed, STREAM_DYNAMICS)``, the sensors
node and the direct loop ``stream(seed, STREAM_SENSORS)``, so both paths draw the same numbers.
"""

from __future__ import annotations

import numpy as np

__all__ = ["STREAM_DYNAMICS", "STREAM_SENSORS", "stream"]

STREAM_DYNAMICS = 0
"""Wind turbulence and random disturbance terms."""
STREAM_SENSORS = 1
"""Sensor noise and biases."""


def stream(seed: int, index: int) -> np.random.Generator:
    """The generator of stream ``index`` of run ``seed`` (numpy SeedSequence spawning)."""
    return np.random.default_rng(np.random.SeedSequence(seed).spawn(index + 1)[index])
