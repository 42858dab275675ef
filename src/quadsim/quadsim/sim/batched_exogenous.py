"""The plant's exogenous inputs for many vehicles at once, from the kernels the dynamics core calls.

:class:`ExogenousBatch` gives, for N vehicles and a run of steps, exactly the floats of the
:class:`quad_dynamics.plant.Exogenous` each vehicle's :class:`quad_dynamics.core.DynamicsCore`
hands its plant at step k: the wind (mean, gusts, Dryden turbulence), the force and torque
schedules (every term kind, random ones included), the mass and the inertia. It is built from
those very cores (as :class:`quadsim.sim.flight.Stages` builds them) and reads only their public
values: each schedule's compiled terms (:attr:`quad_dynamics.schedules.Schedule.terms`: the
kernels' coefficients, and the tables a random term drew at construction), the wind's
:attr:`~quad_dynamics.wind.Wind.dryden` filters and a fresh copy of its noise source
(:meth:`~quad_dynamics.wind.Wind.turbulence_noise`, which draws what the core's wind draws, in the
same blocks), :func:`quad_dynamics.core.mass_model` and :func:`~quad_dynamics.core.inertia_model`.
The per-step values come from the same kernel functions (``step_value``, ``dryden_step``,
``inertia_at``, ...), compiled by numba in a loop over vehicles (:func:`quad_common.kernels.jit`):
nothing here restates a law.

Nothing exogenous depends on the vehicle's state (the Dryden airspeed is a constant of the run,
:mod:`quad_dynamics.wind`), so the inputs come in blocks of steps: :meth:`ExogenousBatch.block`.
The turbulence is a recursion, so the blocks are taken in order from step 0.

Rows of a block, per step and vehicle: wind 0-2 (world, m/s), force 3-5 (world, N), torque 6-8
(body, N m), mass 9 (kg), inertia 10-12 (kg m^2), the fields of ``Exogenous`` in order. The
``ground_truth/disturbance`` telemetry of a core is rows 3-8 (:meth:`DynamicsCore.disturbance`);
the rotor efficiency switch (``plant.rotor_efficiency.first_step(dt)``) is not an exogenous input
and is not here.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np

from quad_common.kernels import jit, kernel
from quad_dynamics.core import (
    DynamicsCore,
    EnvironmentParams,
    InertiaModel,
    MassModel,
    inertia_at,
    inertia_model,
    mass_at,
    mass_model,
)
from quad_dynamics.plant import InertiaDrift, PayloadStep, PlantParams
from quad_dynamics.schedules import (
    ConstantCoefficients,
    ConstantTerm,
    ImpulseCoefficients,
    ImpulseTerm,
    RampCoefficients,
    RampTerm,
    RandomCoefficients,
    RandomTerm,
    Schedule,
    ScheduleParams,
    SineCoefficients,
    SineTerm,
    StepCoefficients,
    StepTerm,
    add_to_axis,
    constant_value,
    impulse_value,
    ramp_value,
    random_value,
    sine_value,
    step_value,
)
from quad_dynamics.wind import (
    NOISE_BLOCK,
    DrydenCoefficients,
    DrydenNoise,
    DrydenParams,
    WindParams,
    dryden_step,
    turbulent_wind,
)

__all__ = ["AT_BLOCK", "ROWS", "ExogenousBatch", "unsupported"]

ROWS = 13
"""Rows per step and vehicle: wind 0-2, force 3-5, torque 6-8, mass 9, inertia 10-12."""
AT_BLOCK = 256
"""Steps :meth:`ExogenousBatch.at` computes at a time."""

_KIND_CODES = {"constant": 0, "step": 1, "impulse": 2, "ramp": 3, "sine": 4, "random": 5}
"""Schedule term kinds and their codes in the packed arrays (-1: no term)."""
_NCOEF = max(len(c._fields) for c in (RampCoefficients, SineCoefficients, RandomCoefficients))
_GUSTS, _FORCE, _TORQUE = 0, 1, 2

_KNOWN_FIELDS: dict[type, frozenset[str]] = {
    EnvironmentParams: frozenset({"wind", "force", "torque"}),
    WindParams: frozenset({"mean", "gusts", "turbulence"}),
    DrydenParams: frozenset(
        {"sigma_u", "sigma_v", "sigma_w", "L_u", "L_v", "L_w", "airspeed", "airspeed_min"}
    ),
    ScheduleParams: frozenset({"terms"}),
    ConstantTerm: frozenset({"axis", "kind", "value"}),
    StepTerm: frozenset({"axis", "kind", "t0", "value"}),
    ImpulseTerm: frozenset({"axis", "kind", "t0", "width", "value"}),
    RampTerm: frozenset({"axis", "kind", "t0", "t1", "v0", "v1"}),
    SineTerm: frozenset({"axis", "kind", "amplitude", "frequency_hz", "phase", "offset"}),
    RandomTerm: frozenset({"axis", "kind", "low", "high", "period", "seed_offset", "tau"}),
    InertiaDrift: frozenset({"enabled", "t_start", "t_end", "inertia_end"}),
    PayloadStep: frozenset({"enabled", "time", "mass", "inertia"}),
}
"""The fields of each parameter class whose effect on the exogenous inputs this module reproduces
(through the cores' public coefficients); any other field must keep its default."""


def _unknown_field(obj: Any, key: str) -> str | None:
    known = _KNOWN_FIELDS.get(type(obj))
    if known is None:
        return f"{key}: {type(obj).__name__} is not batched (no kernel reproduces it)"
    for f in dataclasses.fields(obj):
        if f.name in known:
            continue
        if f.default is not dataclasses.MISSING:
            default = f.default
        elif f.default_factory is not dataclasses.MISSING:
            default = f.default_factory()
        else:
            return f"{key}.{f.name} is not batched (new field, not reproduced)"
        if getattr(obj, f.name) != default:
            return f"{key}.{f.name} is not batched (new field, not reproduced)"
    return None


def unsupported(plant: PlantParams, environment: EnvironmentParams) -> str | None:
    """None when :class:`ExogenousBatch` reproduces the exogenous inputs of a run with these
    parameters (every shipped feature: it does), else a one-line reason starting with the key
    (``environment.force.terms[2].kind: ...``): a parameter class, field or term kind added
    since this module was written."""
    env = environment
    checks: list[tuple[Any, str]] = [
        (env, "environment"),
        (env.wind, "environment.wind"),
        (env.wind.turbulence, "environment.wind.turbulence"),
        (plant.inertia_drift, "plant.inertia_drift"),
        (plant.payload, "plant.payload"),
    ]
    for key, sched in (
        ("environment.wind.gusts", env.wind.gusts),
        ("environment.force", env.force),
        ("environment.torque", env.torque),
    ):
        checks.append((sched, key))
        for i, term in enumerate(sched.terms):
            kind = getattr(term, "kind", type(term).__name__)
            if kind not in _KIND_CODES:
                return f"{key}.terms[{i}].kind: {kind} terms are not batched (no kernel here)"
            checks.append((term, f"{key}.terms[{i}]"))
    for obj, key in checks:
        why = _unknown_field(obj, key)
        if why is not None:
            return why
    return None


# ------------------------------------------------------------------------------ compiled loop
# The packed arrays give each kernel its NamedTuple back, field by field in declaration order
# (the packing below writes them in that order). A schedule is evaluated term by term over the
# steps of a block (the kind chosen once per term and block, no arrays handled per step: each
# array passed costs reference counts), summed in term order onto 0.0 as Schedule.value sums.


@kernel
def _term_values(
    kind: int, c: np.ndarray, u: np.ndarray, y: np.ndarray, k0: int, b: int, h: float, vals: np.ndarray
) -> None:
    """vals[j] = the term's value at t = (k0 + j) h, j < b."""
    c0, c1, c2, c3, c4 = c[0], c[1], c[2], c[3], c[4]
    if kind == 0:
        cc = ConstantCoefficients(c0)
        for j in range(b):
            vals[j] = constant_value(cc, (k0 + j) * h)
    elif kind == 1:
        sc = StepCoefficients(c0, c1)
        for j in range(b):
            vals[j] = step_value(sc, (k0 + j) * h)
    elif kind == 2:
        ic = ImpulseCoefficients(c0, c1, c2)
        for j in range(b):
            vals[j] = impulse_value(ic, (k0 + j) * h)
    elif kind == 3:
        rc = RampCoefficients(c0, c1, c2, c3, c4)
        for j in range(b):
            vals[j] = ramp_value(rc, (k0 + j) * h)
    elif kind == 4:
        nc = SineCoefficients(c0, c1, c2, c3)
        for j in range(b):
            vals[j] = sine_value(nc, (k0 + j) * h)
    else:
        qc = RandomCoefficients(c0, c1, c2, c3, int(c4))
        for j in range(b):
            vals[j] = random_value(qc, u, y, (k0 + j) * h)


@kernel
def _schedule_values(
    i: int,
    s: int,
    row: int,
    kinds: np.ndarray,
    axes: np.ndarray,
    coef: np.ndarray,
    toff: np.ndarray,
    yoff: np.ndarray,
    tlen: np.ndarray,
    tables: np.ndarray,
    k0: int,
    b: int,
    h: float,
    vals: np.ndarray,
    out: np.ndarray,
) -> None:
    """out[j, row:row + 3, i] = ``Schedule.value(t)`` of schedule s of vehicle i at t = (k0 + j) h."""
    for j in range(b):
        out[j, row, i] = 0.0
        out[j, row + 1, i] = 0.0
        out[j, row + 2, i] = 0.0
    for m in range(kinds.shape[2]):
        kind = kinds[i, s, m]
        if kind < 0:
            break
        axis = axes[i, s, m]
        p, q, n = toff[i, s, m], yoff[i, s, m], tlen[i, s, m]
        _term_values(kind, coef[i, s, m], tables[p : p + n], tables[q : q + n], k0, b, h, vals)
        for j in range(b):
            x, y, z = add_to_axis((out[j, row, i], out[j, row + 1, i], out[j, row + 2, i]), axis, vals[j])
            out[j, row, i] = x
            out[j, row + 1, i] = y
            out[j, row + 2, i] = z


def _fill(
    k0: int,
    b: int,
    out: np.ndarray,
    dt: np.ndarray,
    mean: np.ndarray,
    gusty: np.ndarray,
    turbulent: np.ndarray,
    dryden: np.ndarray,
    x: np.ndarray,
    noise: np.ndarray,
    kinds: np.ndarray,
    axes: np.ndarray,
    coef: np.ndarray,
    toff: np.ndarray,
    yoff: np.ndarray,
    tlen: np.ndarray,
    tables: np.ndarray,
    mass: np.ndarray,
    inertia: np.ndarray,
) -> None:
    """out[j, :, i] = the exogenous inputs of vehicle i at step k0 + j, j < b (all within one
    noise block: row (k0 + j) % NOISE_BLOCK of ``noise[i]``); ``x[i]``, the filter state, advances."""
    r0 = k0 % NOISE_BLOCK
    vals = np.empty(b)
    for i in range(out.shape[2]):
        h = dt[i]
        gi, turb = gusty[i], turbulent[i]
        # the schedules: gusts into the wind rows (the mean is added below), force, torque
        if gi:
            _schedule_values(i, 0, 0, kinds, axes, coef, toff, yoff, tlen, tables, k0, b, h, vals, out)
        _schedule_values(i, 1, 3, kinds, axes, coef, toff, yoff, tlen, tables, k0, b, h, vals, out)
        _schedule_values(i, 2, 6, kinds, axes, coef, toff, yoff, tlen, tables, k0, b, h, vals, out)
        d = dryden[i]
        dc = DrydenCoefficients(
            d[0], d[1], d[2], d[3], d[4], d[5], d[6], d[7],
            d[8], d[9], d[10], d[11], d[12], d[13], d[14], d[15],
        )  # fmt: skip
        xs = (x[i, 0], x[i, 1], x[i, 2], x[i, 3], x[i, 4])
        q = mass[i]
        mm = MassModel(q[0] != 0.0, q[1], q[2], q[3])
        p = inertia[i]
        im = InertiaModel(
            p[0] != 0.0,
            p[1],
            p[2],
            p[3],
            (p[4], p[5], p[6]),
            (p[7], p[8], p[9]),
            (p[10], p[11], p[12]),
            p[13] != 0.0,
            p[14],
            (p[15], p[16], p[17]),
        )
        mx, my, mz = mean[i, 0], mean[i, 1], mean[i, 2]
        for j in range(b):
            t = (k0 + j) * h
            # Wind.step: mean + gusts(t_k) with gust terms, the mean as it is without
            steady = (mx + out[j, 0, i], my + out[j, 1, i], mz + out[j, 2, i]) if gi else (mx, my, mz)
            if turb:
                r = r0 + j
                e = (noise[i, r, 0], noise[i, r, 1], noise[i, r, 2], noise[i, r, 3], noise[i, r, 4])
                turbulence, xs = dryden_step(dc, xs, e)
                steady = turbulent_wind(dc, steady, turbulence)
            out[j, 0, i] = steady[0]
            out[j, 1, i] = steady[1]
            out[j, 2, i] = steady[2]
            out[j, 9, i] = mass_at(mm, t)
            ix, iy, iz = inertia_at(im, t)
            out[j, 10, i] = ix
            out[j, 11, i] = iy
            out[j, 12, i] = iz
        for m in range(5):
            x[i, m] = xs[m]


_fill_jit: Any = None


def _compiled_fill() -> Any:
    global _fill_jit
    if _fill_jit is None:
        _fill_jit = jit(_fill)
    return _fill_jit


# ------------------------------------------------------------------------------ packing


def _pack_schedules(scheds: list[tuple[Schedule, Schedule, Schedule]]) -> dict[str, np.ndarray]:
    n = len(scheds)
    nterms = max([len(s.terms) for v in scheds for s in v] + [1])
    kinds = np.full((n, 3, nterms), -1, dtype=np.int64)
    axes = np.zeros((n, 3, nterms), dtype=np.int64)
    coef = np.zeros((n, 3, nterms, _NCOEF))
    toff = np.zeros((n, 3, nterms), dtype=np.int64)
    yoff = np.zeros((n, 3, nterms), dtype=np.int64)
    tlen = np.zeros((n, 3, nterms), dtype=np.int64)
    chunks: list[np.ndarray] = []
    size = 0
    for i, v in enumerate(scheds):
        for s, sched in enumerate(v):
            for m, term in enumerate(sched.terms):
                kinds[i, s, m] = _KIND_CODES[term.kind]
                axes[i, s, m] = term.axis
                c = term.coefficients
                coef[i, s, m, : len(c)] = [float(f) for f in c]
                if term.kind == "random":
                    toff[i, s, m] = yoff[i, s, m] = size
                    tlen[i, s, m] = term.u.size
                    chunks.append(term.u)
                    size += term.u.size
                    if term.y.size:
                        yoff[i, s, m] = size
                        chunks.append(term.y)
                        size += term.y.size
    tables = np.concatenate(chunks) if chunks else np.zeros(1)
    return {
        "kinds": kinds, "axes": axes, "coef": coef, "toff": toff, "yoff": yoff, "tlen": tlen, "tables": tables
    }  # fmt: skip


def _floats(values: Sequence[Any]) -> list[float]:
    out: list[float] = []
    for v in values:
        if isinstance(v, tuple):
            out.extend(float(f) for f in v)
        else:
            out.append(float(v))
    return out


class ExogenousBatch:
    """The exogenous inputs of N vehicles, step after step, equal to their cores' (float for float).

    ``cores``: each vehicle's :class:`DynamicsCore` as built for its run (not stepped: ``k == 0``);
    they are only read (their generators are not touched), so they may fly on afterwards.
    """

    def __init__(self, cores: Sequence[DynamicsCore]) -> None:
        cores = list(cores)
        for c in cores:
            if c.k != 0:
                raise ValueError(f"ExogenousBatch needs cores at step 0, got one at step {c.k}")
        n = len(cores)
        self.n = n
        """Vehicles in the batch (after :meth:`compact`, those kept)."""
        self.k = 0
        """The step the next :meth:`block` starts at."""
        self.dt = np.array([c.dt for c in cores], dtype=np.float64)
        winds = [c.wind for c in cores]
        self.mean = np.array([w.mean for w in winds], dtype=np.float64).reshape(n, 3)
        self.gusty = np.array([w.has_gusts for w in winds], dtype=np.bool_)
        self.turbulent = np.array([w.dryden is not None for w in winds], dtype=np.bool_)
        nd = len(DrydenCoefficients._fields)
        self.dryden = np.array(
            [_floats(w.dryden) if w.dryden is not None else [0.0] * nd for w in winds], dtype=np.float64
        ).reshape(n, nd)
        self._sources: list[DrydenNoise | None] = [w.turbulence_noise() if w.dryden else None for w in winds]
        self.x = np.array(
            [s.initial_state() if s is not None else (0.0,) * 5 for s in self._sources], dtype=np.float64
        ).reshape(n, 5)
        self._noise = np.zeros((n, NOISE_BLOCK, 5) if self.turbulent.any() else (n, 1, 5))
        self._sched = _pack_schedules([(c.wind.gusts, c.force, c.torque) for c in cores])
        self.mass = np.array([_floats(mass_model(c.params)) for c in cores], dtype=np.float64).reshape(
            n, len(MassModel._fields)
        )
        self.inertia = np.array([_floats(inertia_model(c.params)) for c in cores], dtype=np.float64).reshape(
            n, 18
        )
        self._buf = np.empty((0, ROWS, n))
        self._buf_k0 = 0

    def at(self, k: int) -> np.ndarray:
        """The inputs of step k, (13, N) (a view, valid until the next call): steps are taken in
        order (k = 0, 1, 2, ...; the same k again is fine), computed :data:`AT_BLOCK` at a time."""
        j = k - self._buf_k0
        if not 0 <= j < self._buf.shape[0]:
            self._buf_k0 = self.k
            self._buf = self.block(k, AT_BLOCK)
            j = 0
        return self._buf[j]

    def block(self, k0: int, b: int, out: np.ndarray | None = None) -> np.ndarray:
        """The inputs of steps k0 .. k0 + b - 1, shape (b, 13, N): ``out[j, :, i]`` is vehicle i's
        ``Exogenous`` at step k0 + j, flattened (wind, force, torque, mass, inertia).

        Blocks come in order: k0 is 0 first, then the previous k0 + b (the turbulence is a
        recursion); ``out``, when given, is a float64 array of at least that shape, filled in place."""
        if k0 != self.k:
            raise ValueError(f"blocks come in order: the next starts at step {self.k}, not {k0}")
        if b < 0:
            raise ValueError(f"b must be >= 0, got {b}")
        out = np.empty((b, ROWS, self.n)) if out is None else out[:b]
        fill = _compiled_fill()
        s = self._sched
        k, end = k0, k0 + b
        while k < end:
            if k % NOISE_BLOCK == 0:
                self._draw()
            stop = min(end, (k // NOISE_BLOCK + 1) * NOISE_BLOCK)
            fill(
                k, stop - k, out[k - k0 : stop - k0], self.dt, self.mean, self.gusty, self.turbulent,
                self.dryden, self.x, self._noise, s["kinds"], s["axes"], s["coef"], s["toff"], s["yoff"],
                s["tlen"], s["tables"], self.mass, self.inertia,
            )  # fmt: skip
            k = stop
        self.k = end
        return out

    def _draw(self) -> None:
        """Each turbulent vehicle's next noise block, from its own copy of its core's noise source."""
        for i, src in enumerate(self._sources):
            if src is not None:
                self._noise[i] = src.block()

    def compact(self, keep: np.ndarray) -> None:
        """Keep only the vehicles where ``keep`` (bool, N) is True (the others stopped), in order."""
        keep = np.asarray(keep, dtype=bool)
        if keep.shape != (self.n,):
            raise ValueError(f"keep must be a bool array of shape ({self.n},), got {keep.shape}")
        for name in ("dt", "mean", "gusty", "turbulent", "dryden", "x", "_noise", "mass", "inertia"):
            setattr(self, name, np.ascontiguousarray(getattr(self, name)[keep]))
        s = self._sched
        for name in ("kinds", "axes", "coef", "toff", "yoff", "tlen"):
            s[name] = np.ascontiguousarray(s[name][keep])
        self._sources = [src for src, kp in zip(self._sources, keep, strict=True) if kp]
        self._buf = np.ascontiguousarray(self._buf[:, :, keep])
        self.n = int(keep.sum())
