"""Time schedules of a 3-vector signal: sums of simple terms, deterministic given the seed.

Used for the external disturbance force F_a(t) (world frame, N) and torque F_b(t) (body frame,
N m), for wind gusts (world frame, m/s) and for any other 3-vector input. The unit of a
schedule's values is the unit of the signal it drives.

A schedule is a sum of terms. Each term is a scalar function of time t (s) added to one axis
(``0``, ``1``, ``2`` or ``"x"``, ``"y"``, ``"z"``) or to all three (``"all"``, the default):

=========  ============================================  ===========================================
kind       fields                                        value at time t
=========  ============================================  ===========================================
constant   value                                         value
step       t0, value                                     value for t >= t0, else 0
impulse    t0, width, value                              value on [t0, t0 + width), else 0; its
                                                         impulse (time integral) is value * width
ramp       t0, t1, v0, v1                                v0 for t <= t0, linear to v1 at t1, v1 after
sine       amplitude, frequency_hz, phase, offset        offset + amplitude sin(2 pi f t + phase)
random     low, high, period, seed_offset, tau           uniform draws in [low, high] held for
                                                         ``period`` s, optionally smoothed (tau)
=========  ============================================  ===========================================

Sampling. The simulator steps at a fixed dt and evaluates every exogenous input once per step
at t_k = k dt, holding it over the step. A pulse therefore delivers dt * value times the number
of t_k in [t0, t0 + width): exactly value * width when t0 and width are multiples of dt.

Random terms. :func:`make_schedule` draws, in term order, one integer from the caller's
generator per random term and seeds the term's own generator with ``[that integer,
seed_offset]``; the term then draws its whole table for the given duration at construction.
Hence the values are a pure function of the seed and the parameters, the caller's generator
advances by exactly one draw per random term whatever the duration, a longer duration only
appends entries to the table, and changing ``seed_offset`` re-draws one term without touching
the others. Segment j covers [j period, (j + 1) period); before t = 0 the first value holds,
after the duration the last one does. With ``tau > 0`` the table is passed through the
first-order filter tau dy/dt = u - y with y(0) = u_0, evaluated in closed form on the
piecewise-constant input (y_j at the segment starts is precomputed,
y(t) = u_j + (y_j - u_j) exp(-(t - j period) / tau) inside segment j): value(t) stays a pure
function of t, and every value is a convex combination of draws, so it stays in [low, high]
(clamped against rounding).

``Schedule.value(t)`` is cheap (plain floats, one closure call per term); ``Schedule.evaluator``
is the same function specialised to the terms (fewer calls, identical floats) and
``Schedule.constant`` the value of a time-independent schedule, for the per-step path.
``Schedule.bound()`` gives the bound (lo, hi) of the signal per axis over
t in [0, duration]: the sum of the term bounds, each exact for its term (sine and random:
see :meth:`SineTerm.bound`, :meth:`RandomTerm.bound`). A sum of terms can stay strictly
inside the sum of bounds.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from quad_common.frames import Vec3
from quad_common.params import ParameterError, Params, check_nonneg, check_positive, from_mapping

__all__ = [
    "MAX_RANDOM_TABLE",
    "TERM_KINDS",
    "AxisSpec",
    "ConstantTerm",
    "ImpulseTerm",
    "RampTerm",
    "RandomTerm",
    "Schedule",
    "ScheduleParams",
    "SineTerm",
    "StepTerm",
    "Term",
    "axis_index",
    "make_schedule",
    "schedule_from_mapping",
]

AxisSpec = int | str
"""0, 1, 2, "x", "y", "z" or "all"."""

_AXIS_NAMES = {0: 0, 1: 1, 2: 2, "x": 0, "y": 1, "z": 2, "all": 3}
_ALL = 3

MAX_RANDOM_TABLE = 10_000_000
"""Largest number of segments one random term may draw (duration / period + 1)."""

_TWO_PI = 2.0 * math.pi


def axis_index(axis: AxisSpec) -> int:
    """0, 1 or 2 for one axis, 3 for all axes; raises ParameterError("axis", ...) otherwise."""
    if isinstance(axis, bool) or axis not in _AXIS_NAMES:
        raise ParameterError("axis", f"must be one of 0, 1, 2, 'x', 'y', 'z', 'all', got {axis!r}")
    return _AXIS_NAMES[axis]


ScalarFn = Callable[[float], float]


def _zero(t: float) -> float:
    return 0.0


@dataclass(frozen=True)
class _TermBase(Params):
    axis: int | str = "all"
    """Axis the term is added to: 0, 1, 2, "x", "y", "z", or "all"."""

    def validate(self) -> None:
        axis_index(self.axis)

    def compile(self, rng: np.random.Generator | None, duration: float) -> ScalarFn:
        """The scalar function t (s) -> value, unit of the signal."""
        raise NotImplementedError

    def bound(self, duration: float) -> tuple[float, float]:
        """(min, max) of the term over t in [0, duration] s."""
        raise NotImplementedError


@dataclass(frozen=True)
class ConstantTerm(_TermBase):
    """A constant ``value`` (unit of the signal)."""

    kind: Literal["constant"] = "constant"
    value: float = 0.0
    """Unit of the signal."""

    def compile(self, rng: np.random.Generator | None, duration: float) -> ScalarFn:
        v = float(self.value)
        return lambda t: v

    def bound(self, duration: float) -> tuple[float, float]:
        return (float(self.value), float(self.value))


@dataclass(frozen=True)
class StepTerm(_TermBase):
    """``value`` for t >= t0, 0 before."""

    kind: Literal["step"] = "step"
    t0: float = 0.0
    """Switch time, s."""
    value: float = 0.0
    """Unit of the signal."""

    def compile(self, rng: np.random.Generator | None, duration: float) -> ScalarFn:
        t0, v = float(self.t0), float(self.value)
        return lambda t: v if t >= t0 else 0.0

    def bound(self, duration: float) -> tuple[float, float]:
        vals = []
        if self.t0 > 0.0:
            vals.append(0.0)
        if self.t0 <= duration:
            vals.append(float(self.value))
        return (min(vals), max(vals))


@dataclass(frozen=True)
class ImpulseTerm(_TermBase):
    """Rectangular pulse: ``value`` on [t0, t0 + width), 0 elsewhere; impulse value * width."""

    kind: Literal["impulse"] = "impulse"
    t0: float = 0.0
    """Start of the pulse, s."""
    width: float = 0.01
    """Duration of the pulse, s (> 0)."""
    value: float = 0.0
    """Height of the pulse, unit of the signal (impulse = value * width, unit times s)."""

    def validate(self) -> None:
        super().validate()
        check_positive(self, "width")

    @property
    def impulse(self) -> float:
        """Time integral of the pulse, value * width (unit of the signal times s)."""
        return self.value * self.width

    def compile(self, rng: np.random.Generator | None, duration: float) -> ScalarFn:
        t0, t1, v = float(self.t0), float(self.t0 + self.width), float(self.value)
        return lambda t: v if t0 <= t < t1 else 0.0

    def bound(self, duration: float) -> tuple[float, float]:
        t1 = self.t0 + self.width
        vals = []
        if self.t0 > 0.0 or t1 <= duration:
            vals.append(0.0)
        if self.t0 <= duration and t1 > 0.0:
            vals.append(float(self.value))
        return (min(vals), max(vals))


@dataclass(frozen=True)
class RampTerm(_TermBase):
    """``v0`` up to t0, linear from ``v0`` at t0 to ``v1`` at t1, ``v1`` from t1 on."""

    kind: Literal["ramp"] = "ramp"
    t0: float = 0.0
    """Start of the ramp, s."""
    t1: float = 1.0
    """End of the ramp, s (> t0)."""
    v0: float = 0.0
    """Value up to t0, unit of the signal."""
    v1: float = 0.0
    """Value from t1 on, unit of the signal."""

    def validate(self) -> None:
        super().validate()
        if not self.t1 > self.t0:
            raise ParameterError("t1", f"must be > t0 = {self.t0}, got {self.t1}")

    def compile(self, rng: np.random.Generator | None, duration: float) -> ScalarFn:
        t0, t1, v0, v1 = float(self.t0), float(self.t1), float(self.v0), float(self.v1)
        slope = (v1 - v0) / (t1 - t0)

        def f(t: float) -> float:
            if t <= t0:
                return v0
            if t >= t1:
                return v1
            return v0 + slope * (t - t0)

        return f

    def bound(self, duration: float) -> tuple[float, float]:
        # Piecewise linear and continuous: the extremes lie at the ends or the breakpoints.
        f = self.compile(None, duration)
        pts = [0.0, duration] + [t for t in (self.t0, self.t1) if 0.0 < t < duration]
        vals = [f(t) for t in pts]
        return (min(vals), max(vals))


@dataclass(frozen=True)
class SineTerm(_TermBase):
    """``offset + amplitude sin(2 pi frequency_hz t + phase)``."""

    kind: Literal["sine"] = "sine"
    amplitude: float = 0.0
    """Unit of the signal (a negative amplitude flips the sign)."""
    frequency_hz: float = 1.0
    """Hz (>= 0)."""
    phase: float = 0.0
    """rad."""
    offset: float = 0.0
    """Unit of the signal."""

    def validate(self) -> None:
        super().validate()
        check_nonneg(self, "frequency_hz")

    def coefficients(self) -> tuple[float, float, float, float]:
        """(offset, amplitude, angular frequency rad/s, phase rad): value = off + a sin(w t + ph)."""
        return (float(self.offset), float(self.amplitude), _TWO_PI * self.frequency_hz, float(self.phase))

    def compile(self, rng: np.random.Generator | None, duration: float) -> ScalarFn:
        off, a, w, ph = self.coefficients()
        return lambda t: off + a * math.sin(w * t + ph)

    def bound(self, duration: float) -> tuple[float, float]:
        """Exact extremes over [0, duration]: offset -/+ |amplitude| once a full period fits,
        otherwise the values at the ends and at the crest/trough times inside."""
        a, f = abs(self.amplitude), self.frequency_hz
        if f > 0.0 and duration * f >= 1.0:
            return (self.offset - a, self.offset + a)
        fn = self.compile(None, duration)
        vals = [fn(0.0), fn(duration)]
        if f > 0.0:
            w = _TWO_PI * f
            # crest/trough where w t + phase = pi/2 + n pi
            n_lo = math.ceil((self.phase - math.pi / 2) / math.pi)
            n_hi = math.floor((w * duration + self.phase - math.pi / 2) / math.pi)
            for n in range(n_lo, n_hi + 1):
                t = (math.pi / 2 + n * math.pi - self.phase) / w
                if 0.0 <= t <= duration:
                    s = 1.0 if n % 2 == 0 else -1.0
                    vals.append(self.offset + self.amplitude * s)
        return (min(vals), max(vals))


@dataclass(frozen=True)
class RandomTerm(_TermBase):
    """Uniform draws in [low, high] held for ``period`` s, optionally first-order smoothed.

    Bounded by construction: every value lies in [low, high], with or without smoothing.
    """

    kind: Literal["random"] = "random"
    low: float = 0.0
    """Lower bound, unit of the signal."""
    high: float = 0.0
    """Upper bound, unit of the signal (>= low)."""
    period: float = 1.0
    """Hold time of each draw, s (> 0)."""
    seed_offset: int = 0
    """Mixed into this term's seed (>= 0): changes its realisation alone."""
    tau: float = 0.0
    """Smoothing time constant, s (0 = none)."""

    def validate(self) -> None:
        super().validate()
        if not self.high >= self.low:
            raise ParameterError("high", f"must be >= low = {self.low}, got {self.high}")
        check_positive(self, "period")
        check_nonneg(self, "tau")
        if isinstance(self.seed_offset, bool) or not isinstance(self.seed_offset, int):
            raise ParameterError("seed_offset", f"must be an integer, got {self.seed_offset!r}")
        if self.seed_offset < 0:
            raise ParameterError("seed_offset", f"must be >= 0, got {self.seed_offset}")

    def table_size(self, duration: float) -> int:
        """Number of segments drawn for ``duration`` s: floor(duration / period) + 1."""
        return math.floor(duration / self.period) + 1

    def compile(self, rng: np.random.Generator | None, duration: float) -> ScalarFn:
        if rng is None:
            raise ValueError("a random schedule term needs a numpy.random.Generator")
        n = self.table_size(duration)
        if n > MAX_RANDOM_TABLE:
            raise ParameterError("period", f"duration / period = {n} segments exceeds {MAX_RANDOM_TABLE}")
        entropy = int(rng.integers(0, 2**62))
        own = np.random.default_rng([entropy, int(self.seed_offset)])
        lo, hi, period = float(self.low), float(self.high), float(self.period)
        u = own.uniform(lo, hi, size=n).tolist()
        u = [min(max(v, lo), hi) for v in u]
        last = n - 1
        if self.tau == 0.0:

            def f(t: float) -> float:
                j = int(t // period) if t > 0.0 else 0
                return u[j if j < last else last]

            return f

        tau = float(self.tau)
        a = math.exp(-period / tau)
        y = [u[0]] * n  # filter state at the segment starts, y(0) = u_0
        for j in range(1, n):
            y[j] = u[j - 1] + (y[j - 1] - u[j - 1]) * a

        def g(t: float) -> float:
            if t <= 0.0:
                return y[0]
            j = int(t // period)
            if j > last:
                j = last
            uj = u[j]
            e = math.exp(-max(t - j * period, 0.0) / tau)
            v = uj + (y[j] - uj) * e
            return lo if v < lo else hi if v > hi else v

        return g

    def bound(self, duration: float) -> tuple[float, float]:
        """(low, high): the range the term is guaranteed to stay in (a realisation may not reach it)."""
        return (float(self.low), float(self.high))


Term = ConstantTerm | StepTerm | ImpulseTerm | RampTerm | SineTerm | RandomTerm

TERM_KINDS: dict[str, type] = {
    "constant": ConstantTerm,
    "step": StepTerm,
    "impulse": ImpulseTerm,
    "ramp": RampTerm,
    "sine": SineTerm,
    "random": RandomTerm,
}


@dataclass(frozen=True)
class ScheduleParams(Params):
    """A 3-vector schedule: the sum of ``terms`` (empty = identically zero)."""

    terms: tuple[Term, ...] = ()
    """Terms, summed; random terms draw their tables in this order."""

    def validate(self) -> None:
        for i, term in enumerate(self.terms):
            if not isinstance(term, tuple(TERM_KINDS.values())):
                raise ParameterError(f"terms[{i}]", f"is not a schedule term, got {type(term).__name__}")

    @property
    def has_random(self) -> bool:
        """True when a term draws random numbers."""
        return any(isinstance(t, RandomTerm) for t in self.terms)


class Schedule:
    """A compiled schedule: ``value(t)`` (Vec3, unit of the signal) and ``bound()``.

    For the per-step path, :attr:`evaluator` is ``value`` as one plain function, specialised
    to the terms (one sine per axis, one term per axis, ...), and :attr:`constant` the value of
    a schedule that does not depend on time. Both give exactly the floats of ``value``: each
    axis is still ``0.0`` plus its terms in term order.
    """

    __slots__ = ("_bound", "_terms", "constant", "duration", "evaluator", "params")

    def __init__(self, params: ScheduleParams, rng: np.random.Generator | None, duration: float) -> None:
        if not (math.isfinite(duration) and duration >= 0.0):
            raise ParameterError("duration", f"must be finite and >= 0, got {duration!r}")
        self.params = params
        self.duration = float(duration)
        self._terms = tuple((t.compile(rng, self.duration), axis_index(t.axis)) for t in params.terms)
        lo = [0.0, 0.0, 0.0]
        hi = [0.0, 0.0, 0.0]
        for term in params.terms:
            b_lo, b_hi = term.bound(self.duration)
            ax = axis_index(term.axis)
            for i in range(3) if ax == _ALL else (ax,):
                lo[i] += b_lo
                hi[i] += b_hi
        self._bound = ((lo[0], lo[1], lo[2]), (hi[0], hi[1], hi[2]))
        self.constant: Vec3 | None = (
            self.value(0.0) if all(isinstance(t, ConstantTerm) for t in params.terms) else None
        )
        """The value at every t when no term depends on time (no terms or constants only), else None."""
        self.evaluator: Callable[[float], Vec3] = self._specialise()
        """t (s) -> value(t), as one plain function."""

    def _specialise(self) -> Callable[[float], Vec3]:
        const = self.constant
        if const is not None:
            return lambda t: const
        terms = self.params.terms
        axes = [axis_index(t.axis) for t in terms]
        if len(terms) == 1 and axes[0] == _ALL:
            fn = self._terms[0][0]

            def one_for_all(t: float) -> Vec3:
                v = 0.0 + fn(t)
                return (v, v, v)

            return one_for_all
        if _ALL in axes or len(set(axes)) != len(axes):
            return self.value
        # At most one term per axis: axis i is 0.0 + term_i(t).
        if sorted(axes) == [0, 1, 2] and all(isinstance(t, SineTerm) for t in terms):
            by_axis = sorted(zip(axes, terms, strict=True), key=lambda p: p[0])
            (o0, a0, w0, p0), (o1, a1, w1, p1), (o2, a2, w2, p2) = (t.coefficients() for _, t in by_axis)
            # off + a sin(.) is -0.0 only when off is -0.0: otherwise 0.0 + it is the same float.
            if not any(o == 0.0 and math.copysign(1.0, o) < 0.0 for o in (o0, o1, o2)):
                sin = math.sin

                def sines(t: float) -> Vec3:
                    return (
                        o0 + a0 * sin(w0 * t + p0),
                        o1 + a1 * sin(w1 * t + p1),
                        o2 + a2 * sin(w2 * t + p2),
                    )

                return sines
        fns: list[ScalarFn] = [_zero, _zero, _zero]
        for fn, ax in self._terms:
            fns[ax] = fn
        fx, fy, fz = fns

        def per_axis(t: float) -> Vec3:
            return (0.0 + fx(t), 0.0 + fy(t), 0.0 + fz(t))

        return per_axis

    def value(self, t: float) -> Vec3:
        """The signal at time ``t`` (s), unit of the signal; a pure function of t."""
        x = y = z = 0.0
        for fn, ax in self._terms:
            v = fn(t)
            if ax == 0:
                x += v
            elif ax == 1:
                y += v
            elif ax == 2:
                z += v
            else:
                x += v
                y += v
                z += v
        return (x, y, z)

    def bound(self) -> tuple[Vec3, Vec3]:
        """(lo, hi) per axis over t in [0, duration]: the sum of the exact term bounds."""
        return self._bound


def make_schedule(
    params: ScheduleParams, rng: np.random.Generator | None = None, duration: float = 0.0
) -> Schedule:
    """Compile ``params`` for a run of ``duration`` s.

    ``rng`` is needed only when a term is random; it advances by one draw per random term, in
    term order. Random tables cover [0, duration]; later times hold the last value.
    """
    return Schedule(params, rng, duration)


def schedule_from_mapping(data: Mapping[str, Any] | None) -> ScheduleParams:
    """Load ``{terms: [{kind: ..., axis: ..., ...}, ...]}`` (None or {} = no terms).

    Unknown keys or kinds, wrong types and invalid values raise ParameterError naming the
    dotted key (``terms[2].width``).
    """
    if data is None:
        return ScheduleParams()
    if not isinstance(data, Mapping):
        raise ParameterError("", f"must be a mapping, got {type(data).__name__}")
    for key in data:
        if key != "terms":
            raise ParameterError(str(key), "unknown key (known: terms)")
    raw = data.get("terms", ())
    if raw is None:
        raw = ()
    if not isinstance(raw, (list, tuple)):
        raise ParameterError("terms", f"must be a list, got {type(raw).__name__}")
    terms = []
    for i, item in enumerate(raw):
        key = f"terms[{i}]"
        if not isinstance(item, Mapping):
            raise ParameterError(key, f"must be a mapping, got {type(item).__name__}")
        if "kind" not in item:
            raise ParameterError(f"{key}.kind", f"is required (one of {', '.join(TERM_KINDS)})")
        kind = item["kind"]
        cls = TERM_KINDS.get(kind) if isinstance(kind, str) else None
        if cls is None:
            raise ParameterError(f"{key}.kind", f"unknown kind {kind!r} (known: {', '.join(TERM_KINDS)})")
        try:
            terms.append(from_mapping(cls, item))
        except ParameterError as exc:
            raise exc.prefixed(key) from None
    return ScheduleParams(terms=tuple(terms))
