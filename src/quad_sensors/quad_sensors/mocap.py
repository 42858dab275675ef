"""Motion capture (the paper's indoor "visual tracker"): pose with noise and latency.

A sample due at step k reports the true pose of step ``k - N``, ``N = latency / dt`` (a delay
line of whole base steps; a latency that is not a multiple of dt is a ParameterError), with
white Gaussian errors: std ``position_noise_std`` (m) on each world axis and a random body-frame
rotation vector of std ``attitude_noise_std`` (rad) per axis, ``q_m = q * exp(d/2)``. The
sample's stamp is the delivery time k dt (the loop schedule's rule); the pose it carries is
``latency`` older. Before N steps have passed the oldest pose seen (that of the first step) is
reported: the vehicle is assumed to have been where it started.

:meth:`Mocap.push` must see the truth of every base step (consecutive k); :meth:`Mocap.sample`
is called at the due steps only. ``captured`` is the true state the last sample was made from
(the measured state's ``truth_noise`` velocity uses its velocity, so it is delayed alike).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from quad_common.frames import Quat, Vec3
from quad_common.kernels import kernel
from quad_common.params import ParameterError, Params, check_nonneg, check_positive, check_range
from quad_common.schedule import decimation
from quad_common.wire import MocapSample, Odom
from quad_sensors.noise import RowSource, normal_block, rotation_block, spawn

__all__ = ["NOISE_WIDTH", "Mocap", "MocapCoefficients", "MocapParams", "latency_steps", "mocap_pose"]


def latency_steps(latency: float, dt: float, key: str = "latency") -> int:
    """The whole number of base steps ``dt`` (s) in ``latency`` (s); else ParameterError naming ``key``."""
    if latency < 0.0:
        raise ParameterError(key, f"must be >= 0 s, got {latency!r}")
    ratio = latency / dt
    n = round(ratio)
    if abs(n - ratio) > 1e-6 * max(1.0, ratio):
        raise ParameterError(
            key, f"{latency!r} s is not a whole number of {dt!r} s steps (ratio {ratio:.6g})"
        )
    return n


@dataclass(frozen=True)
class MocapParams(Params):
    """Motion-capture model parameters."""

    enabled: bool = True
    """Produce pose samples."""
    rate_hz: float = 100.0
    """Sample rate, Hz (an integer decimation of the base step)."""
    position_noise_std: float = 0.001
    """Std of the position error per world axis, m."""
    attitude_noise_std: float = 0.002
    """Std of the attitude error per body axis, rad."""
    latency: float = 0.005
    """Delay from capture to delivery, s (a whole number of base steps)."""

    def validate(self) -> None:
        check_positive(self, "rate_hz")
        check_nonneg(self, "position_noise_std")
        check_range(self, "attitude_noise_std", 0.0, 0.5)
        check_range(self, "latency", 0.0, 1.0)


NOISE_WIDTH = 7
"""Values per noise row: position error (3), attitude error quaternion (4)."""


class MocapCoefficients(NamedTuple):
    """What :func:`mocap_pose` needs of one mocap system (``Mocap.coefficients``)."""

    pos_err: bool
    """position_noise_std > 0."""
    att_err: bool
    """attitude_noise_std > 0."""
    noisy: bool
    """Either: a noise row is drawn per sample (else none is, and ``e`` is ignored)."""


@kernel
def mocap_pose(c: MocapCoefficients, pos: Vec3, q: Quat, e: Sequence[float]) -> tuple[Vec3, Quat]:
    """(position, orientation) of the pose sample of the captured true pose; ``e`` the sample's
    noise row (:data:`NOISE_WIDTH` values, read only when ``c.noisy``)."""
    if c.pos_err:
        pos = (pos[0] + e[0], pos[1] + e[1], pos[2] + e[2])
    if c.att_err:
        w, x, y, z = q
        bw, bx, by, bz = e[3], e[4], e[5], e[6]
        qw = w * bw - x * bx - y * by - z * bz
        qx = w * bx + x * bw + y * bz - z * by
        qy = w * by - x * bz + y * bw + z * bx
        qz = w * bz + x * by - y * bx + z * bw
        s = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        q = (qw * s, qx * s, qy * s, qz * s)
    return pos, q


_NO_ROW = (0.0,) * NOISE_WIDTH


class Mocap:
    """The motion-capture system; ``rng`` feeds two channels (position, attitude)."""

    BLOCK_ROWS = 512

    def __init__(self, params: MocapParams, rng: np.random.Generator, dt: float) -> None:
        self.params = params
        self.n = decimation(params.rate_hz, dt, "mocap.rate_hz")
        """Decimation of the base step."""
        self.latency_steps = latency_steps(params.latency, dt, "mocap.latency")
        """Delay in base steps."""
        self._line: deque[Odom] = deque(maxlen=self.latency_steps + 1)
        self._ch = spawn(rng, 2)
        pos_err = params.position_noise_std > 0.0
        att_err = params.attitude_noise_std > 0.0
        noisy = pos_err or att_err
        self.coefficients = MocapCoefficients(pos_err, att_err, noisy)
        """What :func:`mocap_pose` needs."""
        self.noise: RowSource | None = RowSource(self._fill, self.BLOCK_ROWS) if noisy else None
        """The noise rows (one per sample) when ``coefficients.noisy``, else None."""
        self.captured: Odom | None = None
        """The true state the last sample was made from."""

    def _fill(self, rows: int) -> np.ndarray:
        """Rows [position error (3), attitude error quaternion (4)] of ``rows`` samples."""
        p = self.params
        return np.hstack(
            (
                normal_block(self._ch[0], p.position_noise_std, rows, 3),
                rotation_block(self._ch[1], p.attitude_noise_std, rows),
            )
        )

    def push(self, truth: Odom) -> None:
        """Record the truth of the current base step (call once per step, before :meth:`sample`)."""
        if self.latency_steps:
            self._line.append(truth)

    def sample(self, stamp_ns: int, truth: Odom) -> MocapSample:
        """The pose sample delivered now (``truth`` is the current state; the pose is ``latency`` old)."""
        cap = self._line[0] if self._line else truth
        self.captured = cap
        noise = self.noise
        e = noise.next() if noise is not None else _NO_ROW
        pos, q = mocap_pose(self.coefficients, cap.position, cap.orientation, e)
        return MocapSample(stamp_ns, pos, q)
