"""The rotor speeds' power above 20 Hz: a measure of chattering, accumulated while a run flies.

Definition (the metric ``rotor_hf_power`` of :func:`quadsim.study.sweep.run_metrics`): the true rotor
speeds w_r (the ground truth ``ground_truth/rotor_speeds`` publishes, one sample per simulation
step, rad/s) go through a 4th-order Butterworth high-pass filter with its corner at 20 Hz
(``scipy.signal.butter(4, 20, 'highpass', fs=1/dt)``, started at rest), and the power is the mean
of the squared output over the four rotors and the samples of a window, (rad/s)^2. By Parseval it
is the part of the speeds' variance above ~20 Hz: what a motor lag of 20 ms and a position loop
of a few rad/s do not ask for, i.e. switching of the robust term passed to the rotors.

The filter runs on blocks of samples (``scipy.signal.sosfilt`` with its state carried between
blocks, which gives the same floats as one call over the whole run), and the energy
``sum_r y_r^2`` is summed sample after sample into a running total: :class:`HighBand` records that
total at marked samples (the position-loop updates), so that any window between two marks has
``power = (E_b - E_a) / (4 (k_b - k_a))``. The batched loop (quadsim.sim.batch) runs the same
operations on arrays of vehicles, float for float.
"""

from __future__ import annotations

import array
from collections.abc import Sequence

import numpy as np

__all__ = ["CORNER_HZ", "ORDER", "HighBand", "highpass", "window_power"]

CORNER_HZ = 20.0
"""Corner of the high-pass filter, Hz."""
ORDER = 4
"""Order of the Butterworth high-pass filter."""
BLOCK = 2048
"""Samples filtered at once."""


def highpass(dt: float) -> np.ndarray | None:
    """Second-order sections of the filter at sample time ``dt`` s; None when 20 Hz is not below
    the Nyquist frequency (then the power is not defined: NaN)."""
    fs = 1.0 / dt
    if fs <= 2.0 * CORNER_HZ:
        return None
    from scipy import signal  # here, not at import: scipy.signal costs ~0.5 s, on quadsim run's start-up path

    return signal.butter(ORDER, CORNER_HZ, "highpass", fs=fs, output="sos")


def _sosfilt(sos: np.ndarray, x: np.ndarray, zi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    from scipy import signal  # imported once highpass() has been called: a dictionary look-up

    return signal.sosfilt(sos, x, axis=0, zi=zi)


def energies(y: np.ndarray) -> np.ndarray:
    """sum over the rotors (axis 1, in order) of y^2."""
    return y[:, 0] * y[:, 0] + y[:, 1] * y[:, 1] + y[:, 2] * y[:, 2] + y[:, 3] * y[:, 3]


def prefix(total: np.ndarray | float, e: np.ndarray) -> np.ndarray:
    """Running totals after each sample of ``e`` (axis 0), summed one after the other from ``total``."""
    return np.cumsum(np.concatenate((np.asarray(total)[None, ...], e)), axis=0)[1:]


class HighBand:
    """The running high-band energy of one vehicle's four rotor speeds.

    Push one sample per step into ``buf`` (``buf.extend(speeds)``, four floats), call
    :meth:`mark` at the samples whose running total is wanted (after pushing that sample) and
    :meth:`flush` when ``buf`` holds ``4 * BLOCK`` values and at the end; ``energy`` then holds
    one running total per mark, (rad/s)^2.
    """

    __slots__ = ("_marks", "_n", "_sos", "_total", "_zi", "buf", "energy")

    def __init__(self, dt: float) -> None:
        self._sos = highpass(dt)
        self._zi = None if self._sos is None else np.zeros((self._sos.shape[0], 2, 4))
        self.buf = array.array("d")
        self._n = 0
        """Samples flushed."""
        self._total = 0.0
        self._marks: list[int] = []
        """Pending marks: sample counts (samples pushed so far) not yet turned into totals."""
        self.energy: list[float] = []

    def mark(self) -> None:
        """Record the running total after the samples pushed so far."""
        self._marks.append(self._n + len(self.buf) // 4)

    def flush(self) -> None:
        """Filter the pushed samples and turn the pending marks into totals."""
        m = len(self.buf) // 4
        if self._sos is None:
            self.energy.extend([float("nan")] * len(self._marks))
            self._marks.clear()
            self._n += m
            del self.buf[:]
            return
        if m:
            x = np.frombuffer(self.buf, dtype=np.float64).reshape(m, 4).copy()
            y, self._zi = _sosfilt(self._sos, x, self._zi)
            run = prefix(self._total, energies(y))
        else:
            run = np.zeros(0)
        n0 = self._n
        for c in self._marks:
            self.energy.append(self._total if c == n0 else float(run[c - n0 - 1]))
        if m:
            self._total = float(run[-1])
        self._marks.clear()
        self._n += m
        del self.buf[:]


def window_power(t: Sequence[float], energy: Sequence[float], dt: float, t_from: float) -> float:
    """Mean high-band power (rad/s)^2 per rotor and sample between the first mark at or after
    ``t_from`` and the last mark (marks at times ``t`` s); NaN when the window is empty."""
    tt = np.asarray(t, dtype=float)
    if tt.size < 2 or len(energy) != tt.size:
        return float("nan")
    i0 = int(np.searchsorted(tt, t_from - 1e-12))
    if i0 >= tt.size - 1:
        return float("nan")
    samples = round((tt[-1] - tt[i0]) / dt)
    return (float(energy[-1]) - float(energy[i0])) / (4.0 * samples) if samples > 0 else float("nan")


class HighBandBatch:
    """:class:`HighBand` for the vehicles of a batch: the same operations on arrays (axis -1: the
    vehicle), so every vehicle's totals are those of its own :class:`HighBand`, float for float."""

    def __init__(self, dt: float, vehicles: int, marks: int) -> None:
        self._sos = highpass(dt)
        n_sec = 0 if self._sos is None else self._sos.shape[0]
        self._zi = np.zeros((n_sec, 2, 4, vehicles))
        self._buf = np.empty((BLOCK, 4, vehicles))
        self._m = 0
        self._n = 0
        self._total = np.zeros(vehicles)
        self._marks: list[tuple[int, int]] = []
        self.energy = np.full((vehicles, marks), np.nan)
        """Running totals per original vehicle and mark."""

    def push(self, w: np.ndarray) -> bool:
        """One sample (4, N) of the active vehicles; True when the block is full (flush then)."""
        self._buf[self._m] = w
        self._m += 1
        return self._m == BLOCK

    def mark(self, j: int) -> None:
        """Record, as mark ``j``, the running totals after the samples pushed so far."""
        self._marks.append((j, self._n + self._m))

    def flush(self, ids: np.ndarray) -> None:
        """Filter the pushed samples; ``ids``: the original index of each active vehicle."""
        m = self._m
        sel = ids if ids.size != self.energy.shape[0] else slice(None)
        if self._sos is not None:
            if m:
                y, self._zi = _sosfilt(self._sos, self._buf[:m], self._zi)
                run = prefix(self._total, energies(y))
            n0 = self._n
            for j, c in self._marks:
                self.energy[sel, j] = self._total if c == n0 else run[c - n0 - 1]
            if m:
                self._total = run[-1].copy()
        self._marks.clear()
        self._n += m
        self._m = 0

    def compact(self, keep: np.ndarray) -> None:
        """Keep the vehicles of mask ``keep`` (after a flush)."""
        self._zi = self._zi[..., keep]
        self._buf = self._buf[..., keep]
        self._total = self._total[keep]
