"""The one loop schedule shared by the direct loop and the lockstep node graph.

Time is an integer step count k of the base step ``dt`` (default 1 ms). Every periodic activity
(sensor, controller) runs at an integer decimation n of the base step: it acts at the steps
k with ``k % n == 0`` and its output carries the stamp ``k * dt`` (integer nanoseconds).
Between updates its consumers hold the latest value (zero-order hold).

Within one step k the order is fixed: sensors -> reference -> position controller ->
attitude controller -> plant integrates from k to k+1 with the motor command of step k.
"""

from __future__ import annotations

from quad_common.params import ParameterError

__all__ = ["decimation", "dt_ns", "due", "stamp_ns"]


def dt_ns(dt: float) -> int:
    """The base step in integer nanoseconds; ``dt`` (s) must be a whole number of ns."""
    n = round(dt * 1e9)
    if n <= 0 or abs(n - dt * 1e9) > 1e-6:
        raise ParameterError("dt", f"must be a positive whole number of nanoseconds, got {dt!r} s")
    return n


def decimation(rate_hz: float, dt: float, key: str = "rate") -> int:
    """The integer n with ``rate_hz == 1 / (n dt)``; ParameterError naming ``key`` otherwise."""
    if not rate_hz > 0.0:
        raise ParameterError(key, f"must be > 0 Hz, got {rate_hz!r}")
    n_float = 1.0 / (rate_hz * dt)
    n = round(n_float)
    if n < 1 or abs(n - n_float) > 1e-6 * n_float:
        raise ParameterError(
            key,
            f"{rate_hz!r} Hz is not an integer decimation of the {1.0 / dt:g} Hz step "
            f"(1/(rate*dt) = {n_float:.6g}); use e.g. {1.0 / (max(n, 1) * dt):.6g} Hz",
        )
    return n


def stamp_ns(k: int, step_ns: int) -> int:
    """Stamp of step k, ns."""
    return k * step_ns


def due(k: int, n: int) -> bool:
    """True when an activity of decimation n acts at step k."""
    return k % n == 0
