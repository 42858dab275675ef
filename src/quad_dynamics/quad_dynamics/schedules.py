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
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from functools import partial
from typing import Any, Literal, NamedTuple

import numpy as np

from quad_common.frames import Vec3
from quad_common.kernels import kernel
from quad_common.params import ParameterError, Params, check_nonneg, check_positive, from_mapping

__all__ = [
    "MAX_RANDOM_TABLE",
    "TERM_KINDS",
    "AxisSpec",
    "CompiledTerm",
    "ConstantCoefficients",
    "ConstantTerm",
    "ImpulseCoefficients",
    "ImpulseTerm",
    "RampCoefficients",
    "RampTerm",
    "RandomCoefficients",
    "RandomTerm",
    "Schedule",
    "ScheduleParams",
    "SineCoefficients",
    "SineTerm",
    "StepCoefficients",
    "StepTerm",
    "Term",
    "add_to_axis",
    "axis_index",
    "constant_value",
    "impulse_value",
    "make_schedule",
    "ramp_value",
    "random_value",
    "schedule_from_mapping",
    "sine_value",
    "step_value",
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


# ---------------------------------------------------------------------- kernels: each term's value
# One function per term kind (quad_common.kernels): the schedules below call them as Python, the
# batched loop (quadsim.sim.batched_exogenous) from compiled loops over vehicles.


class ConstantCoefficients(NamedTuple):
    """A :class:`ConstantTerm`: value (unit of the signal)."""

    value: float


class StepCoefficients(NamedTuple):
    """A :class:`StepTerm`: switch time t0 (s), value."""

    t0: float
    value: float


class ImpulseCoefficients(NamedTuple):
    """An :class:`ImpulseTerm`: the pulse [t0, t1) (s, t1 = t0 + width) and its height."""

    t0: float
    t1: float
    value: float


class RampCoefficients(NamedTuple):
    """A :class:`RampTerm`: t0, t1 (s), v0, v1 and slope = (v1 - v0) / (t1 - t0) (per s)."""

    t0: float
    t1: float
    v0: float
    v1: float
    slope: float


class SineCoefficients(NamedTuple):
    """A :class:`SineTerm`: value = offset + amplitude sin(omega t + phase), omega in rad/s."""

    offset: float
    amplitude: float
    omega: float
    phase: float


class RandomCoefficients(NamedTuple):
    """A :class:`RandomTerm` once drawn (its tables apart): the bounds, the hold ``period`` (s),
    the smoothing ``tau`` (s, 0 = none) and ``last``, the index of the table's last segment."""

    low: float
    high: float
    period: float
    tau: float
    last: int


@kernel
def constant_value(c: ConstantCoefficients, t: float) -> float:
    """A constant term's value at t (s)."""
    return c.value


@kernel
def step_value(c: StepCoefficients, t: float) -> float:
    """A step term's value at t (s)."""
    return c.value if t >= c.t0 else 0.0


@kernel
def impulse_value(c: ImpulseCoefficients, t: float) -> float:
    """An impulse term's value at t (s)."""
    return c.value if c.t0 <= t < c.t1 else 0.0


@kernel
def ramp_value(c: RampCoefficients, t: float) -> float:
    """A ramp term's value at t (s)."""
    t0, t1, v0, v1, slope = c
    if t <= t0:
        return v0
    if t >= t1:
        return v1
    return v0 + slope * (t - t0)


@kernel
def sine_value(c: SineCoefficients, t: float) -> float:
    """A sine term's value at t (s)."""
    offset, amplitude, omega, phase = c
    return offset + amplitude * math.sin(omega * t + phase)


@kernel
def random_value(c: RandomCoefficients, u: Sequence[float], y: Sequence[float], t: float) -> float:
    """A random term's value at t (s) from its tables: ``u`` the draws (one per segment), ``y`` the
    smoothing filter's state at the segment starts (unused when tau = 0). Lists in Python, float64
    arrays when compiled."""
    low, high, period, tau, last = c
    if tau == 0.0:
        j = int(t // period) if t > 0.0 else 0
        return u[j if j < last else last]
    if t <= 0.0:
        return y[0]
    j = int(t // period)
    if j > last:
        j = last
    uj = u[j]
    d = t - j * period
    if d < 0.0:  # max(d, 0.0), as Python's max picks it (-0.0 and nan stay)
        d = 0.0
    e = math.exp(-d / tau)
    v = uj + (y[j] - uj) * e
    return low if v < low else high if v > high else v


@kernel
def add_to_axis(acc: Vec3, axis: int, v: float) -> Vec3:
    """``acc`` (a schedule's running sum) with a term's value ``v`` added to ``axis`` (0, 1, 2; 3 = all)."""
    x, y, z = acc
    if axis == 0:
        return (x + v, y, z)
    if axis == 1:
        return (x, y + v, z)
    if axis == 2:
        return (x, y, z + v)
    return (x + v, y + v, z + v)


def _frozen(values: Sequence[float]) -> np.ndarray:
    a = np.array(values, dtype=np.float64)
    a.flags.writeable = False
    return a


_NONE = _frozen(())


class CompiledTerm(NamedTuple):
    """One term of a :class:`Schedule`, compiled for its run (public, frozen): its kind, its axis
    (0, 1, 2; 3 = all), the coefficients of its kernel and, for a random term, its tables."""

    kind: str
    """A key of :data:`TERM_KINDS`."""
    axis: int
    coefficients: tuple
    """ConstantCoefficients, StepCoefficients, ... (the kernel ``<kind>_value``'s first argument)."""
    u: np.ndarray = _NONE
    """Random: the draws, one per segment (float64, read-only; empty otherwise)."""
    y: np.ndarray = _NONE
    """Random with tau > 0: the smoothing filter's state at the segment starts (empty otherwise)."""

    def function(self) -> ScalarFn:
        """t (s) -> the term's value: its kernel with the coefficients bound (tables as lists)."""
        if self.kind == "random":
            u = self.u.tolist()
            return partial(random_value, self.coefficients, u, self.y.tolist() if self.y.size else u)
        return partial(globals()[_KERNELS[self.kind].__name__], self.coefficients)  # as the module holds it


@dataclass(frozen=True)
class _TermBase(Params):
    axis: int | str = "all"
    """Axis the term is added to: 0, 1, 2, "x", "y", "z", or "all"."""

    def validate(self) -> None:
        axis_index(self.axis)

    def compile(self, rng: np.random.Generator | None, duration: float) -> ScalarFn:
        """The scalar function t (s) -> value, unit of the signal."""
        return self.prepare(rng, duration).function()

    def prepare(self, rng: np.random.Generator | None, duration: float) -> CompiledTerm:
        """The term compiled for a run of ``duration`` s (a random term draws its tables here)."""
        return CompiledTerm(self.kind, axis_index(self.axis), self.coefficients())  # type: ignore[attr-defined]

    def bound(self, duration: float) -> tuple[float, float]:
        """(min, max) of the term over t in [0, duration] s."""
        raise NotImplementedError


@dataclass(frozen=True)
class ConstantTerm(_TermBase):
    """A constant ``value`` (unit of the signal)."""

    kind: Literal["constant"] = "constant"
    value: float = 0.0
    """Unit of the signal."""

    def coefficients(self) -> ConstantCoefficients:
        """The coefficients of :func:`constant_value`."""
        return ConstantCoefficients(float(self.value))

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

    def coefficients(self) -> StepCoefficients:
        """The coefficients of :func:`step_value`."""
        return StepCoefficients(float(self.t0), float(self.value))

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

    def coefficients(self) -> ImpulseCoefficients:
        """The coefficients of :func:`impulse_value`."""
        return ImpulseCoefficients(float(self.t0), float(self.t0 + self.width), float(self.value))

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

    def coefficients(self) -> RampCoefficients:
        """The coefficients of :func:`ramp_value`."""
        t0, t1, v0, v1 = float(self.t0), float(self.t1), float(self.v0), float(self.v1)
        return RampCoefficients(t0, t1, v0, v1, (v1 - v0) / (t1 - t0))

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

    def coefficients(self) -> SineCoefficients:
        """(offset, amplitude, angular frequency rad/s, phase rad): value = off + a sin(w t + ph);
        the coefficients of :func:`sine_value`."""
        return SineCoefficients(
            float(self.offset), float(self.amplitude), _TWO_PI * self.frequency_hz, float(self.phase)
        )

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

    def prepare(self, rng: np.random.Generator | None, duration: float) -> CompiledTerm:
        """Draw the table for ``duration`` s: one integer from ``rng`` seeds the term's own stream."""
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
        tau = float(self.tau)
        c = RandomCoefficients(lo, hi, period, tau, n - 1)
        axis = axis_index(self.axis)
        if tau == 0.0:
            return CompiledTerm(self.kind, axis, c, _frozen(u))
        a = math.exp(-period / tau)
        y = [u[0]] * n  # filter state at the segment starts, y(0) = u_0
        for j in range(1, n):
            y[j] = u[j - 1] + (y[j - 1] - u[j - 1]) * a
        return CompiledTerm(self.kind, axis, c, _frozen(u), _frozen(y))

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

_KERNELS: dict[str, Callable[..., float]] = {
    "constant": constant_value,
    "step": step_value,
    "impulse": impulse_value,
    "ramp": ramp_value,
    "sine": sine_value,
    "random": random_value,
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

    __slots__ = ("_bound", "_terms", "constant", "duration", "evaluator", "params", "terms")

    def __init__(self, params: ScheduleParams, rng: np.random.Generator | None, duration: float) -> None:
        if not (math.isfinite(duration) and duration >= 0.0):
            raise ParameterError("duration", f"must be finite and >= 0, got {duration!r}")
        self.params = params
        self.duration = float(duration)
        self.terms: tuple[CompiledTerm, ...] = tuple(t.prepare(rng, self.duration) for t in params.terms)
        """The terms compiled for the run (their kernels' coefficients and tables), in order."""
        self._terms = tuple((t.function(), t.axis) for t in self.terms)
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
            c0, c1, c2 = (t.coefficients() for _, t in by_axis)
            # off + a sin(.) is -0.0 only when off is -0.0: otherwise 0.0 + it is the same float.
            if not any(c.offset == 0.0 and math.copysign(1.0, c.offset) < 0.0 for c in (c0, c1, c2)):

                def sines(t: float) -> Vec3:
                    return (sine_value(c0, t), sine_value(c1, t), sine_value(c2, t))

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
        acc = (0.0, 0.0, 0.0)
        for fn, ax in self._terms:
            acc = add_to_axis(acc, ax, fn(t))
        return acc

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
