"""The robustness benchmark (``quadsim bench``): the same uncertainty and disturbance families,
the same failure criterion and the same statistics for every controller, from one spec file.

A *suite* is a YAML spec (``studies/bench-<name>.yaml``, :func:`load_bench_spec`)::

    suite: quick            # its name (the output directory's)
    version: 1              # of the suite: change it when its numbers are meant to change
    scenarios: [hover]      # every experiment runs on every scenario
    controllers: [pd, adaptive, adaptive_integral, se3]   # any controller string
    trials: 8               # N seeded trials per cell (controller x scenario x experiment)
    seed: 0                 # the sampler's (trial i flies with scenario seed + i)
    fail_distance: 1.0      # m, the failure criterion of quadsim sweep
    transient: null         # s, start transient excluded from the metrics (default: the metrics' rule)
    duration: null          # s, overrides the scenarios' duration
    set: []                 # KEY=VALUE applied to every scenario
    when_to_fail: {trials: 8, steps: 4}   # trials per bisection point, bisection steps
    experiments:            # family name -> intensity (the cell's), range (when-to-fail's), options
      force: {intensity: 2.0, range: [0.0, 40.0]}

Every experiment is a family of :data:`FAMILIES` with an intensity scale I (its unit stated):
a cell flies ``trials`` runs at the experiment's intensity (failure rate with its Wilson 95 %
interval, RMSE after the transient p50 / p95 and the mean of its worst 10 % (CVaR), mixer
saturation p50, the worst run); *when-to-fail* is the intensity at which the failure rate over
``when_to_fail.trials`` seeded runs crosses 50 %, by bisection over ``range`` (:class:`Bisection`,
with its bracket); for the ``delay`` family that is the *delay margin*. Draws at different
intensities are the same unit draws scaled (the sweep's sampler), so the failure rate is a
function of I over fixed seeds. Before any cell, each controller flies each scenario as given
(``trials`` runs, nothing added): one that fails half of them or more cannot fly the nominal
scenario, is named so, and gets no cells there.

Each cell is a :class:`quadsim.study.sweep.SweepPlan` written as a sweep directory
(``cells/<controller>--<scenario>--<experiment>/``), so ``quadsim rerun DIR INDEX`` flies any of
its runs (its worst named in ``bench.json``) through the node graph with a bag. The runs of one
round of every cell fly together on :func:`quadsim.study.sweep.fly_scenarios` (batched where the
sweep batches), so ``bench.json`` does not depend on the number of workers or the cluster.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from quadsim.sim.scenario import ScenarioError
from quadsim.study.metrics import default_transient
from quadsim.study.sweep import (
    SweepError,
    SweepPlan,
    failure_criterion,
    failure_rate,
    parse_vary,
    read_spec,
    scenario_is_shipped,
    worst_runs,
)

__all__ = [
    "FAMILIES",
    "BenchError",
    "BenchSpec",
    "Bisection",
    "Experiment",
    "cvar",
    "load_bench_spec",
    "run_bench",
    "suite_path",
]

SCHEMA = 1
"""Version of ``bench.json``."""
CVAR_SHARE = 0.1
"""CVaR: the mean of the worst 10 % of the runs."""


class BenchError(ValueError):
    """A bench spec, controller or output directory is not acceptable (one line, naming the key)."""


# --------------------------------------------------------------------------------------------
# Families: an intensity I -> scenario overrides and sampled keys
# --------------------------------------------------------------------------------------------

Build = Callable[[Mapping[str, Any], float, Mapping[str, Any]], tuple[list[str], list[str]]]
"""(complete scenario mapping, intensity, options) -> (``KEY=VALUE`` overrides, ``KEY OP DIST`` varies)."""


@dataclass(frozen=True)
class Family:
    """An uncertainty or disturbance family with an intensity scale."""

    name: str
    unit: str
    what: str
    """What intensity I means, for the output."""
    options: Mapping[str, Any]
    """Option -> default."""
    build: Build
    max_intensity: float = math.inf
    """Largest meaningful I (inclusive)."""


def _f(x: float) -> str:
    return repr(float(x))


def _uniform(key: str, op: str, lo: float, hi: float) -> str:
    return f"{key}{op}uniform({_f(lo)}, {_f(hi)})"


def _axes(opts: Mapping[str, Any]) -> list[str]:
    axes = opts["axes"]
    if not isinstance(axes, list) or not axes or not set(axes) <= {"x", "y", "z"}:
        raise BenchError(f"axes: must be a non-empty list of x, y, z, got {axes!r}")
    return axes


_GRID = 101
"""Values of the inertia factor's grid (a choice: one draw for the three axes)."""


def _build_uncertainty(
    m: Mapping[str, Any], i: float, opts: Mapping[str, Any]
) -> tuple[list[str], list[str]]:
    keys = opts["keys"]
    known = {"mass": "plant.vehicle.mass", "inertia": "plant.vehicle.inertia"}
    if not isinstance(keys, list) or not keys or not set(keys) <= set(known):
        raise BenchError(f"keys: must be a non-empty list of mass, inertia, got {keys!r}")
    varies = []
    for k in keys:
        if k == "inertia":  # one factor for the three axes: independent ones break the triangle inequality
            # factors on a 1/1024 grid: I_x f + I_y f = I_z f exactly for a body on the triangle's edge
            grid = ", ".join(
                _f(round((1.0 - i + 2.0 * i * j / (_GRID - 1)) * 1024) / 1024) for j in range(_GRID)
            )
            varies.append(f"{known[k]}*=choice({grid})")
        else:
            varies.append(_uniform(known[k], "*=", 1.0 - i, 1.0 + i))
    return [], varies


def _build_wind(m: Mapping[str, Any], i: float, opts: Mapping[str, Any]) -> tuple[list[str], list[str]]:
    varies = [_uniform(f"environment.wind.mean[{'xyz'.index(a)}]", "+=", -i, i) for a in _axes(opts)]
    ratio = float(opts["turbulence"])
    if not ratio >= 0.0:
        raise BenchError(f"turbulence: must be >= 0 (Dryden sigma per m/s of I), got {ratio!r}")
    sets = []
    if ratio > 0.0:
        sets = [f"environment.wind.turbulence.sigma_{c}={_f(ratio * i)}" for c in "uvw"]
    return sets, varies


def _build_schedule(which: str) -> Build:
    def build(m: Mapping[str, Any], i: float, opts: Mapping[str, Any]) -> tuple[list[str], list[str]]:
        axes = _axes(opts)
        terms = list(m["environment"][which]["terms"])
        direction = opts["direction"]
        if direction is not None:
            if not (isinstance(direction, list) and len(direction) == 3):
                raise BenchError(
                    f"direction: must be [x, y, z] (a constant I * direction), got {direction!r}"
                )
            new = [
                {"kind": "constant", "axis": a, "value": float(i) * float(d)}
                for a, d in zip("xyz", direction, strict=True)
                if d
            ]
            return [f"environment.{which}.terms={json.dumps(terms + new)}"], []
        base = len(terms)
        new = [{"kind": "constant", "axis": a, "value": 0.0} for a in axes]
        varies = [
            _uniform(f"environment.{which}.terms[{base + j}].value", "=", -i, i) for j in range(len(axes))
        ]
        return [f"environment.{which}.terms={json.dumps(terms + new)}"], varies

    return build


def _build_rotor_efficiency(
    m: Mapping[str, Any], i: float, opts: Mapping[str, Any]
) -> tuple[list[str], list[str]]:
    rotors = opts["rotors"]
    if not isinstance(rotors, list) or not rotors or not set(rotors) <= {1, 2, 3, 4}:
        raise BenchError(f"rotors: must be a non-empty list of rotor numbers 1-4, got {rotors!r}")
    t = opts["time"]
    if t is None:
        t = default_transient(float(m["duration"]))
    fixed = bool(opts["fixed"])
    factors = [1.0 - i if (fixed and r in rotors) else 1.0 for r in (1, 2, 3, 4)]
    sets = [f"plant.rotor_efficiency={json.dumps({'enabled': True, 'time': float(t), 'factors': factors})}"]
    varies = (
        []
        if fixed
        else [_uniform(f"plant.rotor_efficiency.factors[{r - 1}]", "=", 1.0 - i, 1.0) for r in rotors]
    )
    return sets, varies


def _measured_period(m: Mapping[str, Any]) -> float:
    """The measured state's output period, s (the delay's quantum)."""
    from quadsim.sim.scenario import scenario_from_mapping

    sc = scenario_from_mapping(dict(m), "bench")
    return sc.rates().measured * sc.dt


def _build_delay(m: Mapping[str, Any], i: float, opts: Mapping[str, Any]) -> tuple[list[str], list[str]]:
    q = _measured_period(m)
    return [f"sensors.measured.delay={_f(round(i / q) * q)}"], []


FAMILIES: dict[str, Family] = {
    f.name: f
    for f in (
        Family("uncertainty", "", "mass x U(1 - I, 1 + I), inertia x one of 101 factors in [1 - I, 1 + I]",
               {"keys": ["mass", "inertia"]}, _build_uncertainty, max_intensity=0.95),
        Family("wind", "m/s", "mean wind + U(-I, I) per axis (axes), Dryden sigma = turbulence x I",
               {"axes": ["x", "y"], "turbulence": 0.0}, _build_wind),
        Family("force", "N", "a constant world force, U(-I, I) per axis (or I x direction)",
               {"axes": ["x", "y", "z"], "direction": None}, _build_schedule("force")),
        Family("torque", "N m", "a constant body torque, U(-I, I) per axis (or I x direction)",
               {"axes": ["x", "y", "z"], "direction": None}, _build_schedule("torque")),
        Family("rotor_efficiency", "", "the rotors' thrust and torque x U(1 - I, 1) from time (fixed: 1 - I)",
               {"rotors": [1], "time": None, "fixed": False}, _build_rotor_efficiency, max_intensity=1.0),
        Family("delay", "s", "the controllers see the measured state I late (whole output periods)",
               {}, _build_delay, max_intensity=1.0),
    )
}  # fmt: skip
"""The experiment families, by name."""


# --------------------------------------------------------------------------------------------
# The spec
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Experiment:
    """One family at a stated intensity, with the range its when-to-fail is searched in."""

    family: str
    intensity: float
    range: tuple[float, float]
    options: Mapping[str, Any] = field(default_factory=dict)

    def overrides(self, mapping: Mapping[str, Any], intensity: float) -> tuple[list[str], list[str]]:
        """(overrides, varies) at ``intensity``; nothing at 0 (the nominal scenario)."""
        if intensity == 0.0:
            return [], []
        fam = FAMILIES[self.family]
        return fam.build(mapping, intensity, {**fam.options, **self.options})


@dataclass(frozen=True)
class BenchSpec:
    """A suite (see the module docstring)."""

    suite: str
    version: int
    scenarios: tuple[str, ...]
    controllers: tuple[str, ...]
    experiments: tuple[tuple[str, Experiment], ...]
    trials: int = 8
    seed: int = 0
    fail_distance: float = 1.0
    transient: float | None = None
    duration: float | None = None
    overrides: tuple[str, ...] = ()
    w2f_trials: int = 8
    w2f_steps: int = 4
    source: str = ""
    """The spec file."""

    def to_json(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["experiments"] = {name: dataclasses.asdict(e) for name, e in self.experiments}
        d.pop("source")
        return d


_SPEC_KEYS = (
    "suite", "version", "scenarios", "controllers", "experiments", "trials", "seed", "fail_distance",
    "transient", "duration", "set", "when_to_fail",
)  # fmt: skip
_EXPERIMENT_KEYS = ("intensity", "range", "family")


def suite_path(name: str) -> Path:
    """The spec file of a shipped suite: ``studies/bench-<name>.yaml`` of the repository."""
    root = Path(__file__).resolve().parents[4]
    return root / "studies" / f"bench-{name}.yaml"


def load_bench_spec(path: str | Path, validate: bool = True) -> BenchSpec:
    """The suite of a spec file; BenchError naming the file and the key. ``validate``: also build
    every scenario it can fly (:func:`validate_spec`)."""
    p = Path(path)
    data = read_spec(p, "bench", BenchError)

    def bad(key: str, why: str) -> BenchError:
        return BenchError(f"{p}: {key}: {why}")

    unknown = sorted(set(data) - set(_SPEC_KEYS))
    if unknown:
        raise bad(unknown[0], f"not a bench spec key ({', '.join(_SPEC_KEYS)})")
    for key in ("suite", "scenarios", "controllers", "experiments"):
        if key not in data:
            raise bad(key, "required")

    def strings(key: str, required: bool = True) -> tuple[str, ...]:
        v = data.get(key) or []
        if not isinstance(v, list) or not all(isinstance(x, str) and x for x in v) or (required and not v):
            raise bad(key, "must be a non-empty list of strings" if required else "must be a list of strings")
        return tuple(v)

    def number(key: str, value: Any, lo: float, integer: bool = False, open_lo: bool = False) -> Any:
        ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
        ok = ok and (value > lo if open_lo else value >= lo) and (not integer or float(value).is_integer())
        if not ok:
            kind = "an integer" if integer else "a finite number"
            raise bad(key, f"must be {kind} {'>' if open_lo else '>='} {lo:g}, got {value!r}")
        return int(value) if integer else float(value)

    suite = data["suite"]
    if not isinstance(suite, str) or not suite or "/" in suite:
        raise bad("suite", f"must be a name (no /), got {suite!r}")
    scenarios = []
    for name in strings("scenarios"):
        if not scenario_is_shipped(name) and not Path(name).is_absolute():
            name = str((p.parent / name).resolve())
        scenarios.append(name)
    w2f = data.get("when_to_fail") or {}
    if not isinstance(w2f, Mapping) or set(w2f) - {"trials", "steps"}:
        raise bad("when_to_fail", "must be a mapping with trials and steps")
    experiments = data["experiments"]
    if not isinstance(experiments, Mapping) or not experiments:
        raise bad("experiments", f"must be a mapping of name -> {{intensity, range}} ({', '.join(FAMILIES)})")
    exps = []
    for name, e in experiments.items():
        key = f"experiments.{name}"
        if not isinstance(e, Mapping):
            raise bad(key, "must be a mapping with intensity and range")
        family = e.get("family", name)
        if family not in FAMILIES:
            raise bad(key if "family" not in e else f"{key}.family",
                      f"not an experiment ({', '.join(FAMILIES)})")  # fmt: skip
        fam = FAMILIES[family]
        opts = {k: v for k, v in e.items() if k not in _EXPERIMENT_KEYS}
        extra = sorted(set(opts) - set(fam.options))
        if extra:
            known = ", ".join([*_EXPERIMENT_KEYS, *fam.options])
            raise bad(f"{key}.{extra[0]}", f"not an option of {family} ({known})")
        for k in ("intensity", "range"):
            if k not in e:
                raise bad(f"{key}.{k}", "required")
        intensity = number(f"{key}.intensity", e["intensity"], 0.0)
        rng = e["range"]
        if not (isinstance(rng, list) and len(rng) == 2):
            raise bad(f"{key}.range", f"must be [lo, hi], got {rng!r}")
        lo = number(f"{key}.range", rng[0], 0.0)
        hi = number(f"{key}.range", rng[1], 0.0)
        if not lo < hi:
            raise bad(f"{key}.range", f"needs lo < hi, got {rng!r}")
        top = fam.max_intensity
        for what, v in (("intensity", intensity), ("range", hi)):
            if v > top:
                raise bad(f"{key}.{what}", f"{v:g} is beyond the family's largest intensity {top:g}")
        exps.append((str(name), Experiment(family, intensity, (lo, hi), opts)))
    transient = data.get("transient")
    duration = data.get("duration")
    spec = BenchSpec(
        suite=suite,
        version=number("version", data.get("version", 1), 1, integer=True),
        scenarios=tuple(scenarios),
        controllers=strings("controllers"),
        experiments=tuple(exps),
        trials=number("trials", data.get("trials", 8), 1, integer=True),
        seed=number("seed", data.get("seed", 0), 0, integer=True),
        fail_distance=number("fail_distance", data.get("fail_distance", 1.0), 0.0, open_lo=True),
        transient=None if transient is None else number("transient", transient, 0.0),
        duration=None if duration is None else number("duration", duration, 0.0, open_lo=True),
        overrides=strings("set", required=False),
        w2f_trials=number("when_to_fail.trials", w2f.get("trials", 8), 1, integer=True),
        w2f_steps=number("when_to_fail.steps", w2f.get("steps", 4), 0, integer=True),
        source=str(p),
    )
    if validate:
        validate_spec(spec)
    return spec


def validate_spec(spec: BenchSpec) -> None:
    """Build every scenario the suite can fly (each controller, each experiment at its intensity
    and at the top of its range) before anything flies; BenchError naming the spec and key."""
    from quad_common.controllers import ControllerError
    from quadsim.sim.flight import check_controllers

    src = spec.source or "bench"
    for j, scenario in enumerate(spec.scenarios):
        for i, controller in enumerate(spec.controllers):
            plan = _nominal_plan(spec, scenario, controller, 1)
            try:
                dataclasses.replace(plan, overrides=()).base()
            except (SweepError, ScenarioError) as exc:
                raise BenchError(f"{src}: scenarios[{j}]: {exc}") from None
            try:
                base, _, _ = plan.base()
            except (SweepError, ScenarioError) as exc:
                raise BenchError(f"{src}: set: {exc}") from None
            try:
                check_controllers(base)
            except ControllerError as exc:
                raise BenchError(f"{src}: controllers[{i}]: {controller}: {exc}") from None
            if i:
                continue  # the experiments' keys do not depend on the controller
            for name, e in spec.experiments:
                for what, value in (("intensity", e.intensity), ("range", e.range[1])):
                    try:
                        cell_plan(spec, scenario, controller, e, value, 1).scenarios()
                    except BenchError as exc:
                        raise BenchError(f"{src}: experiments.{name}.{exc}") from None
                    except (SweepError, ScenarioError) as exc:
                        raise BenchError(f"{src}: experiments.{name}.{what} ({value:g}): {exc}") from None


# --------------------------------------------------------------------------------------------
# Plans
# --------------------------------------------------------------------------------------------


def _nominal_plan(spec: BenchSpec, scenario: str, controller: str, trials: int) -> SweepPlan:
    return SweepPlan(
        scenario=scenario,
        runs=trials,
        overrides=spec.overrides,
        controller=controller,
        duration=spec.duration,
        seed=spec.seed,
        transient=spec.transient,
        fail_distance=spec.fail_distance,
    )


def cell_plan(
    spec: BenchSpec, scenario: str, controller: str, exp: Experiment | None, intensity: float, trials: int
) -> SweepPlan:
    """The sweep of ``trials`` runs of ``controller`` on ``scenario`` under ``exp`` at ``intensity``
    (``exp`` None: the nominal scenario)."""
    plan = _nominal_plan(spec, scenario, controller, trials)
    if exp is None:
        return plan
    _, mapping, _ = plan.base()
    sets, varies = exp.overrides(mapping, intensity)
    return dataclasses.replace(
        plan, overrides=(*plan.overrides, *sets), varies=tuple(parse_vary(v) for v in varies)
    )


def plan_key(plan: SweepPlan) -> str:
    """What identifies a plan's runs (equal plans fly once)."""
    return hashlib.sha256(json.dumps(plan.to_json(), sort_keys=True).encode()).hexdigest()[:20]


# --------------------------------------------------------------------------------------------
# Statistics
# --------------------------------------------------------------------------------------------


def cvar(values: Sequence[float], share: float = CVAR_SHARE) -> float:
    """Mean of the worst (largest) ``ceil(share n)`` values; NaN when there are none."""
    v = np.sort(np.asarray(values, dtype=float))[::-1]
    if v.size == 0:
        return math.nan
    return float(v[: max(1, math.ceil(share * v.size - 1e-12))].mean())


def cell_statistics(rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Failure rate (Wilson 95 %), RMSE after the transient over the runs that flew their whole
    duration (p50, p95, CVaR of the worst 10 %), mixer saturation after the transient p50, worst run."""
    n = len(rows)
    failed = sum(bool(r["failed"]) for r in rows)
    flew = [r for r in rows if r["completed"]]
    rmse = [float(r["rmse_after"]) for r in flew if math.isfinite(float(r["rmse_after"]))]
    sat = [float(r["saturation_after"]) for r in flew if math.isfinite(float(r["saturation_after"]))]
    pct = lambda v, q: float(np.percentile(v, q)) if v else math.nan  # noqa: E731
    return {
        "trials": n,
        "failed": failed,
        "failure_rate": failure_rate(failed, n),
        "completed": len(flew),
        "rmse_after_p50": pct(rmse, 50),
        "rmse_after_p95": pct(rmse, 95),
        "rmse_after_cvar10": cvar(rmse),
        "saturation_after_p50": pct(sat, 50),
        "worst_run": worst_runs(rows, 1)[0] if rows else None,
    }


# --------------------------------------------------------------------------------------------
# Bisection
# --------------------------------------------------------------------------------------------


class Bisection:
    """The intensity at which a failure rate crosses ``level``, by bisection over ``[lo, hi]``.

    Driven from outside: :meth:`pending` says which intensities to evaluate next, :meth:`feed`
    takes their failure rates (in that order). First both ends; if ``lo`` already fails
    (rate >= level) or ``hi`` does not, that is the answer; else ``steps`` halvings of the bracket
    ``[a, b]`` with rate(a) < level <= rate(b) (each midpoint rounded to a multiple of ``quantum``
    when given, ending when the bracket is one quantum wide). For a monotone rate the crossing
    lies in the final bracket.
    """

    def __init__(self, lo: float, hi: float, steps: int, level: float = 0.5, quantum: float | None = None):
        if not lo < hi:
            raise ValueError(f"bisection needs lo < hi, got [{lo}, {hi}]")
        self.lo, self.hi, self.steps, self.level, self.quantum = lo, hi, steps, level, quantum
        self.points: dict[float, float] = {}
        """Intensity -> failure rate, every point evaluated."""
        self.a: float | None = None
        self.b: float | None = None
        self._next: list[float] = [lo, hi]
        self._left = steps

    def pending(self) -> list[float]:
        """Intensities to evaluate next (empty once done)."""
        return list(self._next)

    @property
    def done(self) -> bool:
        return not self._next

    def feed(self, rates: Sequence[float]) -> None:
        """The failure rates of :meth:`pending`'s intensities."""
        if len(rates) != len(self._next):
            raise ValueError(f"{len(self._next)} rates expected, got {len(rates)}")
        for x, r in zip(self._next, rates, strict=True):
            self.points[x] = float(r)
        if self.a is None and self.b is None:  # the two ends
            if self.points[self.lo] >= self.level:
                self._next = []
                self.b = self.lo
                return
            if self.points[self.hi] < self.level:
                self._next = []
                self.a = self.hi
                return
            self.a, self.b = self.lo, self.hi
        else:
            (x,) = self._next
            if self.points[x] >= self.level:
                self.b = x
            else:
                self.a = x
            self._left -= 1
        self._next = []
        if self._left <= 0:
            return
        assert self.a is not None and self.b is not None
        mid = 0.5 * (self.a + self.b)
        if self.quantum:
            mid = round(mid / self.quantum) * self.quantum
            if not self.a < mid < self.b:
                return
        self._next = [mid]

    def result(self) -> dict[str, Any]:
        """``bracket`` [a, b] (a: the largest intensity seen to stay below the level, b: the smallest
        at or above it; None where the range ends first), ``estimate`` (their midpoint) and the points."""
        a, b = self.a, self.b
        if a is not None and b is not None:
            state, est = "crossed", 0.5 * (a + b)
        elif b is not None:
            state, est = "fails at the lower end", None
        else:
            state, est = "does not fail in the range", None
        return {
            "state": state,
            "bracket": [a, b],
            "estimate": est,
            "points": [[x, self.points[x]] for x in sorted(self.points)],
        }


# --------------------------------------------------------------------------------------------
# Running
# --------------------------------------------------------------------------------------------


@dataclass
class Evaluation:
    """The runs of one plan."""

    plan: SweepPlan
    key: str
    label: str
    """What it is, for the progress line."""
    rows: list[dict[str, Any]] | None = None

    @property
    def rate(self) -> float:
        assert self.rows is not None
        return sum(bool(r["failed"]) for r in self.rows) / len(self.rows)


@dataclass
class Cell:
    """One controller on one scenario under one experiment."""

    controller: str
    scenario: str
    experiment: str
    exp: Experiment
    name: str
    evaluation: Evaluation | None = None
    search: Bisection | None = None
    searched: dict[float, Evaluation] = field(default_factory=dict)


Progress = Callable[[dict[str, Any]], None]


def _cell_name(controller: str, scenario: str, experiment: str) -> str:
    safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in controller)
    return f"{safe}--{Path(scenario).stem}--{experiment}"


def run_bench(
    spec: BenchSpec,
    *,
    workers: int = 1,
    address: str | None = None,
    progress: Progress | None = None,
    cache: Mapping[str, list[dict[str, Any]]] | None = None,
    on_evaluation: Callable[[str, list[dict[str, Any]]], None] | None = None,
) -> dict[str, Any]:
    """Fly the suite; the content of ``bench.json`` (plus ``_cells``, ``_speed`` for the writer).

    ``cache``: rows of plans already flown (by :func:`plan_key`), e.g. of an interrupted run;
    ``on_evaluation(key, rows)`` is called as each plan's runs are complete.
    """
    import time

    from quadsim.sim.batch import unsupported
    from quadsim.study.sweep import fly_scenarios

    known: dict[str, list[dict[str, Any]]] = dict(cache or {})
    speed = {"vehicle_steps": 0, "wall_time_s": 0.0, "batched_runs": 0, "single_runs": 0, "rounds": 0}

    def fly_round(evals: list[Evaluation], label: str) -> None:
        todo: dict[str, Evaluation] = {}
        for ev in evals:
            if ev.key in known:
                ev.rows = known[ev.key]
            else:
                todo.setdefault(ev.key, ev)
        scenarios: list[Any] = []
        owner: list[tuple[str, int]] = []
        for key, ev in todo.items():
            scs = ev.plan.scenarios()
            scenarios.extend(scs)
            owner.extend((key, j) for j in range(len(scs)))
        got: dict[str, list[dict[str, Any] | None]] = {k: [None] * ev.plan.total for k, ev in todo.items()}
        left = {k: ev.plan.total for k, ev in todo.items()}

        def on_task(done: int, total: int, indices: tuple[int, ...], rows: list[dict[str, Any]]) -> None:
            for i, row in zip(indices, rows, strict=True):
                k, j = owner[i]
                got[k][j] = row
                left[k] -= 1
                if left[k] == 0:
                    known[k] = [r for r in got[k] if r is not None]
                    if on_evaluation is not None:
                        on_evaluation(k, known[k])
            if progress is not None:
                current = todo[owner[indices[-1]][0]].label
                progress({"round": label, "done": done, "total": total, "current": current})

        if scenarios:
            t0 = time.perf_counter()
            _, _, _, batched = fly_scenarios(
                scenarios,
                workers=workers,
                address=address,
                transient=spec.transient,
                fail_distance=spec.fail_distance,
                progress=on_task,
            )
            speed["wall_time_s"] += time.perf_counter() - t0
            speed["batched_runs"] += batched
            speed["single_runs"] += len(scenarios) - batched
            speed["vehicle_steps"] += sum(
                round(r["end_time"] / sc.dt)
                for sc, (k, j) in zip(scenarios, owner, strict=True)
                for r in [known[k][j]]
            )
            speed["rounds"] += 1
        for ev in evals:
            ev.rows = known[ev.key]

    def evaluation(plan: SweepPlan, label: str) -> Evaluation:
        return Evaluation(plan, plan_key(plan), label)

    # Round 1: every controller on every scenario as given.
    nominal: dict[tuple[str, str], Evaluation] = {
        (c, s): evaluation(cell_plan(spec, s, c, None, 0.0, spec.trials), f"{c} on {Path(s).stem}, nominal")
        for s in spec.scenarios
        for c in spec.controllers
    }
    fly_round(list(nominal.values()), "nominal")
    flies = {k: ev.rate < 0.5 for k, ev in nominal.items()}
    # Round 2: the cells at their intensity, and the ends of every when-to-fail search.
    cells: list[Cell] = []
    for s in spec.scenarios:
        _, mapping, _ = _nominal_plan(spec, s, spec.controllers[0], 1).base()
        for c in spec.controllers:
            if not flies[(c, s)]:
                continue
            for name, e in spec.experiments:
                quantum = _measured_period(mapping) if e.family == "delay" else None
                cell = Cell(c, s, name, e, _cell_name(c, s, name))
                label = f"{c} on {Path(s).stem}, {name}"
                cell.evaluation = evaluation(cell_plan(spec, s, c, e, e.intensity, spec.trials), label)
                cell.search = Bisection(e.range[0], e.range[1], spec.w2f_steps, 0.5, quantum)
                cells.append(cell)
    round_no = 0
    while True:
        evals: list[Evaluation] = []
        for cell in cells:
            assert cell.search is not None
            for x in cell.search.pending():
                plan = cell_plan(spec, cell.scenario, cell.controller, cell.exp, x, spec.w2f_trials)
                cell.searched[x] = evaluation(
                    plan, f"{cell.controller} on {Path(cell.scenario).stem}, {cell.experiment} at {x:g}"
                )
                evals.append(cell.searched[x])
            if round_no == 0:
                assert cell.evaluation is not None
                evals.append(cell.evaluation)
        if not evals:
            break
        fly_round(evals, "cells" if round_no == 0 else f"bisection {round_no} of {spec.w2f_steps}")
        for cell in cells:
            assert cell.search is not None
            xs = cell.search.pending()
            if xs:
                cell.search.feed([cell.searched[x].rate for x in xs])
        round_no += 1

    # The document.
    out_scenarios = []
    for s in spec.scenarios:
        base, mapping, _ = _nominal_plan(spec, s, spec.controllers[0], 1).base()
        out_scenarios.append(
            {
                "scenario": s if scenario_is_shipped(s) else str(Path(s).name),
                "duration": base.duration,
                "failure_criterion": failure_criterion(
                    _nominal_plan(spec, s, spec.controllers[0], 1), base.duration
                ),
            }
        )
    controllers_out = []
    for c in spec.controllers:
        for s in spec.scenarios:
            ev = nominal[(c, s)]
            assert ev.rows is not None
            sc0 = ev.plan.scenarios()[0]
            controllers_out.append(
                {
                    "controller": c,
                    "scenario": s if scenario_is_shipped(s) else str(Path(s).name),
                    "flies_nominal": flies[(c, s)],
                    "nominal": cell_statistics(ev.rows),
                    "path": "batchable" if unsupported(sc0) is None else f"single loop ({unsupported(sc0)})",
                }
            )
    cells_out = []
    for cell in cells:
        assert cell.evaluation is not None and cell.evaluation.rows is not None and cell.search is not None
        fam = FAMILIES[cell.exp.family]
        sc0 = cell.evaluation.plan.scenarios()[0]
        stats = cell_statistics(cell.evaluation.rows)
        why = unsupported(sc0)
        cells_out.append(
            {
                "name": cell.name,
                "controller": cell.controller,
                "scenario": cell.scenario if scenario_is_shipped(cell.scenario) else Path(cell.scenario).name,
                "experiment": cell.experiment,
                "family": cell.exp.family,
                "unit": fam.unit,
                "intensity": cell.exp.intensity,
                **stats,
                "when_to_fail": {
                    **cell.search.result(),
                    "trials": spec.w2f_trials,
                    "range": list(cell.exp.range),
                },
                "path": "batchable" if why is None else f"single loop ({why})",
                "rerun": f"quadsim rerun DIR/cells/{cell.name} {stats['worst_run']} --bag worst-{cell.name}",
            }
        )
    doc = {
        "schema": SCHEMA,
        "suite": spec.suite,
        "version": spec.version,
        "spec": spec.to_json(),
        "experiments": {
            name: {
                "family": e.family,
                "unit": FAMILIES[e.family].unit,
                "what": FAMILIES[e.family].what,
                "intensity": e.intensity,
                "range": list(e.range),
                "options": dict(e.options),
            }
            for name, e in spec.experiments
        },
        "scenarios": out_scenarios,
        "statistics": (
            f"failure rate with its Wilson 95 % interval over {spec.trials} seeded trials; RMSE after the "
            f"transient over the trials that flew their whole duration: p50, p95 and CVaR (mean of the worst "
            f"{CVAR_SHARE:.0%}); when-to-fail: the intensity where the failure rate over {spec.w2f_trials} "
            f"trials crosses 50 %, bisection ({spec.w2f_steps} steps) with its bracket; delay margin: "
            "when-to-fail of the delay family (the largest delay seen to fly: the bracket's lower end)"
        ),
        "controllers": controllers_out,
        "cells": cells_out,
    }
    doc["_cells"] = {c.name: c.evaluation for c in cells}
    doc["_speed"] = speed
    return doc
