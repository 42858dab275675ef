"""Blocked Gaussian noise and small random rotations for the sensors (hot-path friendly).

One numpy call per sample costs about a microsecond; the sensors instead draw their noise in
blocks (one ``Generator.standard_normal`` call per channel and block), pre-scaled by the
channel's standard deviation and converted to lists of Python floats, and index into them:

- :class:`NormalStream`: one channel, values fetched one or three at a time;
- :class:`RowSource`: rows of several channels at once (a sensor's whole noise for one sample),
  built by a block function from :func:`normal_block`, :func:`random_walk_block` and
  :func:`rotation_block`.

Every channel is owned by its own child generator, so the values one channel receives depend
only on its generator and on how many samples it has consumed. A channel of std 0 draws
nothing and contributes exact zeros (or the identity rotation).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from quad_common.frames import Vec3

__all__ = [
    "BLOCK",
    "NormalStream",
    "RowSource",
    "normal_block",
    "random_walk_block",
    "rotation_block",
    "spawn",
]

BLOCK = 4095
"""Values drawn per refill (a multiple of 3 and 5, so 1- and 3-vector draws use every value)."""


def spawn(rng: np.random.Generator, n: int) -> list[np.random.Generator]:
    """``n`` independent children of ``rng`` (``Generator.spawn``; the parent's stream is untouched)."""
    return rng.spawn(n)


class NormalStream:
    """Independent N(0, std^2) draws from one generator, fetched in blocks.

    ``std`` is in the unit of the channel (Pa, m, rad/s, ...). With ``std == 0`` nothing is ever
    drawn and every value is exactly ``0.0``.
    """

    __slots__ = ("_buf", "_i", "_n", "_rng", "_std")

    def __init__(self, rng: np.random.Generator, std: float, block: int = BLOCK) -> None:
        if std < 0.0 or not math.isfinite(std):
            raise ValueError(f"std must be finite and >= 0, got {std!r}")
        self._rng = rng
        self._std = float(std)
        self._n = int(block)
        self._buf: list[float] = []
        self._i = 0

    @property
    def std(self) -> float:
        """Standard deviation of every draw, channel unit."""
        return self._std

    @property
    def block_size(self) -> int:
        """Values drawn per refill."""
        return self._n

    def block(self) -> np.ndarray:
        """The next ``block_size`` values of the channel as an array (what a refill takes), for a
        consumer that indexes them itself (:mod:`quadsim.sim.batched_sensors`). Only one of
        ``block`` and ``draw``/``draw3`` may be used on one stream. Exact zeros when ``std == 0``."""
        if self._std == 0.0:
            return np.zeros(self._n)
        return self._rng.standard_normal(self._n) * self._std

    def _refill(self) -> None:
        self._buf = self.block().tolist()
        self._i = 0

    def draw(self) -> float:
        """One value."""
        if self._i >= len(self._buf):
            self._refill()
        v = self._buf[self._i]
        self._i += 1
        return v

    def draw3(self) -> Vec3:
        """Three independent values (one per axis)."""
        i = self._i
        buf = self._buf
        if i + 3 > len(buf):
            self._refill()
            i = 0
            buf = self._buf
        self._i = i + 3
        return (buf[i], buf[i + 1], buf[i + 2])


def normal_block(rng: np.random.Generator, std: float, rows: int, width: int) -> np.ndarray:
    """``rows x width`` independent N(0, std^2) values; exact zeros (nothing drawn) when ``std == 0``."""
    if std == 0.0:
        return np.zeros((rows, width))
    return rng.standard_normal((rows, width)) * std


def random_walk_block(
    rng: np.random.Generator, step_std: float, rows: int, start: tuple[float, ...]
) -> tuple[np.ndarray, tuple[float, ...]]:
    """A random walk of ``rows`` samples beginning at ``start``: row j is ``start`` plus j
    independent N(0, step_std^2) increments per component. Returns the rows and the value the
    next block starts from (``start`` plus all ``rows`` increments)."""
    width = len(start)
    base = np.asarray(start, dtype=float)
    if step_std == 0.0:
        return np.broadcast_to(base, (rows, width)).copy(), tuple(start)
    csum = np.cumsum(rng.standard_normal((rows, width)) * step_std, axis=0)
    out = np.empty((rows, width))
    out[0] = base
    out[1:] = base + csum[:-1]
    return out, tuple((base + csum[-1]).tolist())


def rotation_block(rng: np.random.Generator, std: float, rows: int) -> np.ndarray:
    """``rows x 4`` unit quaternions ``exp(d/2)`` of rotation vectors d with independent
    N(0, std^2) components (rad); the identity (1, 0, 0, 0) exactly, nothing drawn, when ``std == 0``."""
    out = np.zeros((rows, 4))
    if std == 0.0:
        out[:, 0] = 1.0
        return out
    d = rng.standard_normal((rows, 3)) * std
    angle = np.sqrt(np.einsum("ij,ij->i", d, d))
    small = angle < 1e-8
    safe = np.where(small, 1.0, angle)
    s = np.where(small, 0.5 - angle * angle / 48.0, np.sin(0.5 * safe) / safe)
    out[:, 0] = np.where(small, 1.0 - angle * angle / 8.0, np.cos(0.5 * angle))
    out[:, 1:] = d * s[:, None]
    return out


class RowSource:
    """Rows (lists of floats) produced ``rows`` at a time by ``fill(rows) -> ndarray``."""

    __slots__ = ("_fill", "_i", "_n", "_rows")

    def __init__(self, fill: Callable[[int], np.ndarray], rows: int = 1024) -> None:
        self._fill = fill
        self._n = int(rows)
        self._rows: list[list[float]] = []
        self._i = 0

    @property
    def block_rows(self) -> int:
        """Rows produced per refill."""
        return self._n

    def block(self) -> np.ndarray:
        """The next ``block_rows`` rows as an array (what a refill takes), for a consumer that
        indexes them itself (:mod:`quadsim.sim.batched_sensors`). Only one of ``block`` and
        ``next`` may be used on one source."""
        return self._fill(self._n)

    def next(self) -> list[float]:
        """The next row."""
        i = self._i
        if i >= len(self._rows):
            self._rows = self.block().tolist()
            i = 0
        self._i = i + 1
        return self._rows[i]
