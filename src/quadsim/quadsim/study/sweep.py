"""Monte Carlo over a scenario's uncertainty set (``quadsim sweep``) on the ROS-free path.

A sweep is a scenario, a number of runs and a list of *vary* specifications, each
``KEY OP DIST``:

* ``KEY``: a dotted scenario key, with ``[i]`` to pick a list entry, e.g. ``plant.vehicle.mass``,
  ``plant.vehicle.inertia[2]``, ``environment.force.terms[0].amplitude``, ``seed``.
* ``OP``: ``=`` sets the key to the sample, ``*=`` multiplies its value by it, ``+=`` adds it.
  On a vector key (``plant.vehicle.inertia``) every component gets its own independent draw.
* ``DIST``: ``uniform(lo, hi)``, ``normal(mean, std)`` or ``choice(a, b, ...)`` (any YAML values).

A *grid* (``GridAxis``: one or more keys set together to each of a list of values) makes a study:
the runs fly the cartesian product of the axes (the last axis varying fastest), ``runs`` samples
of the *vary* specifications at each point. A sweep can be written down as a *spec file*
(:func:`load_spec`, ``quadsim sweep --spec FILE``): YAML with ``scenario`` and optionally
``runs`` (per grid point, default 1), ``vary`` (list of ``KEY OP DIST``), ``grid`` (list of
``{keys: [KEY, ...], values: [V, ...]}``), ``set`` (list of ``KEY=VALUE``), ``controller``,
``duration``, ``seed`` (the sampler's), ``transient`` and ``fail_distance``.

Sampling is reproducible and stable: specification ``j`` draws from
``numpy.random.default_rng([seed, j])``, so adding a specification never changes the samples
of the others. Unless ``seed`` itself is varied, run ``i`` flies with scenario seed
``base seed + i % runs`` (so noise and turbulence differ between the samples of a point and are
the same at every grid point; without a grid, ``base seed + i``). Every sampled scenario is
built and validated before anything flies; a sample outside a key's range is an error naming
the run, the key and the distribution (truncate the distribution instead).

Runs whose scenarios share a :func:`quadsim.sim.batch.structure` fly together in
:func:`quadsim.sim.batch.fly_batch` (equal to :func:`quadsim.sim.flight.fly` to 1e-9); a scenario the
batched path does not cover (:func:`quadsim.sim.batch.unsupported`) flies alone on ``fly``. Work is
cut into tasks of at most ``max_batch`` runs and spread over local worker processes, or over a
Dask distributed cluster when a scheduler address is given (optional dependency
``distributed``): the same tasks, so the same numbers.

Per run the metrics are those of :func:`run_metrics` (position-loop samples, error = reference
minus true position). The failure criterion is stated with the results: a run fails when it does
not fly its whole duration (it left the envelope) or when its largest position error after the
start transient exceeds ``fail_distance``.
"""

from __future__ import annotations

import copy
import dataclasses
import enum
import json
import math
import os
import re
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import yaml

from quad_common.params import to_mapping
from quadsim.sim.flight import FlightResult, fly
from quadsim.sim.scenario import (
    Scenario,
    ScenarioError,
    apply_overrides,
    load_raw,
    scenario_from_mapping,
    shipped_scenarios,
)
from quadsim.study.metrics import default_transient

__all__ = [
    "Distribution",
    "GridAxis",
    "Op",
    "SweepError",
    "SweepPlan",
    "SweepResult",
    "Vary",
    "failure_rate",
    "fly_scenarios",
    "load_spec",
    "parse_vary",
    "run_metrics",
    "run_sweep",
    "statistics",
]

SCHEMA = 1
"""Version of ``sweep.json``."""
MAX_BATCH = 512
"""Default largest number of runs in one task (one batch)."""
MIN_BATCH = 2
"""Smaller groups fly on ``fly``: a batch costs about one ``fly`` per step whatever its size (28 us
against 30 us on paper-sim-feasible; benchmarks/run_batch.py), so two vehicles already gain."""
METRIC_KEYS = (
    "completed",
    "failed",
    "status",
    "end_time",
    "rmse",
    "rmse_x",
    "rmse_y",
    "rmse_z",
    "rmse_after",
    "rmse_after_x",
    "rmse_after_y",
    "rmse_after_z",
    "steady_error_x",
    "steady_error_y",
    "steady_error_z",
    "max_error",
    "max_error_after",
    "attitude_rmse_roll",
    "attitude_rmse_pitch",
    "attitude_rmse_yaw",
    "peak_tilt",
    "peak_thrust",
    "saturation_fraction",
    "saturation_after",
    "rotor_hf_power",
    "tilt_clamp_fraction",
    "pos_estimate_x",
    "pos_estimate_y",
    "pos_estimate_z",
    "att_estimate_x",
    "att_estimate_y",
    "att_estimate_z",
)
"""Columns of the metrics of one run, in table order (units in :func:`run_metrics`)."""
SUMMARY_METRICS = (
    "rmse",
    "rmse_after",
    "max_error_after",
    "attitude_rmse_roll",
    "attitude_rmse_pitch",
    "attitude_rmse_yaw",
    "peak_tilt",
    "peak_thrust",
    "saturation_fraction",
    "saturation_after",
    "rotor_hf_power",
    "steady_error_z",
    "end_time",
)
"""Metrics given summary statistics and a distribution figure."""


class SweepError(ValueError):
    """A sweep specification, sample, output directory or sweep file is not acceptable."""


class Op(enum.Enum):
    """How a sample acts on the scenario's value."""

    SET = "="
    SCALE = "*="
    ADD = "+="


_DIST_RE = re.compile(r"^\s*(uniform|normal|choice)\s*\((.*)\)\s*$", re.S)


@dataclass(frozen=True)
class Distribution:
    """A distribution to draw samples from."""

    kind: Literal["uniform", "normal", "choice"]
    args: tuple[Any, ...]
    """uniform: (lo, hi) with lo < hi; normal: (mean, std) with std >= 0; choice: the values."""

    def __post_init__(self) -> None:
        a = self.args
        if self.kind in ("uniform", "normal"):
            if len(a) != 2 or not all(_is_number(v) and math.isfinite(v) for v in a):
                raise SweepError(f"{self}: needs two finite numbers")
            if self.kind == "uniform" and not a[0] < a[1]:
                raise SweepError(f"{self}: needs lo < hi")
            if self.kind == "normal" and not a[1] >= 0:
                raise SweepError(f"{self}: needs std >= 0")
        elif not a:
            raise SweepError(f"{self}: needs at least one value")

    def sample(self, rng: np.random.Generator, size: tuple[int, ...]) -> np.ndarray:
        """``size`` draws (an object array for ``choice``)."""
        if self.kind == "uniform":
            return rng.uniform(float(self.args[0]), float(self.args[1]), size)
        if self.kind == "normal":
            return rng.normal(float(self.args[0]), float(self.args[1]), size)
        idx = rng.integers(0, len(self.args), size)
        out = np.empty(size, dtype=object)
        for pos in np.ndindex(*size):
            out[pos] = copy.deepcopy(self.args[int(idx[pos])])
        return out

    def __str__(self) -> str:
        return f"{self.kind}({', '.join(json.dumps(v) for v in self.args)})"


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


@dataclass(frozen=True)
class Vary:
    """One ``KEY OP DIST`` specification."""

    key: str
    op: Op
    dist: Distribution

    def __str__(self) -> str:
        return f"{self.key}{self.op.value}{self.dist}"


_VARY_RE = re.compile(r"^\s*([^=*+\s]+)\s*(\*=|\+=|=)\s*(.+)$", re.S)


def parse_vary(text: str) -> Vary:
    """Parse ``KEY=DIST``, ``KEY*=DIST`` or ``KEY+=DIST``; SweepError naming what is wrong."""
    m = _VARY_RE.match(text)
    if not m:
        raise SweepError(f"--vary {text!r}: must be KEY=DIST, KEY*=DIST or KEY+=DIST")
    key, op, dist = m.group(1), Op(m.group(2)), m.group(3)
    _path_tokens(key)
    d = _DIST_RE.match(dist)
    if not d:
        raise SweepError(
            f"--vary {text!r}: DIST must be uniform(lo, hi), normal(mean, std) or choice(a, ...)"
        )
    try:
        args = yaml.safe_load(f"[{d.group(2)}]")
    except yaml.YAMLError as exc:
        raise SweepError(f"--vary {text!r}: arguments are not valid YAML: {exc}") from None
    try:
        distribution = Distribution(d.group(1), tuple(args))  # type: ignore[arg-type]
    except SweepError as exc:
        raise SweepError(f"--vary {text!r}: {exc}") from None
    if op is not Op.SET and distribution.kind == "choice" and not all(_is_number(v) for v in args):
        raise SweepError(f"--vary {text!r}: {op.value} needs numbers")
    return Vary(key, op, distribution)


@dataclass(frozen=True)
class GridAxis:
    """One axis of a study grid: ``keys`` (dotted scenario keys) all set to each of ``values``."""

    keys: tuple[str, ...]
    values: tuple[Any, ...]

    def __post_init__(self) -> None:
        if not self.keys:
            raise SweepError("grid axis: needs at least one key")
        if not self.values:
            raise SweepError(f"grid axis {', '.join(self.keys)}: needs at least one value")
        for key in self.keys:
            _path_tokens(key)

    def to_json(self) -> dict[str, Any]:
        return {"keys": list(self.keys), "values": list(self.values)}

    @staticmethod
    def from_json(d: Any) -> GridAxis:
        if not isinstance(d, Mapping) or set(d) != {"keys", "values"}:
            raise SweepError(f"grid axis {d!r}: must be a mapping with exactly keys and values")
        keys, values = d["keys"], d["values"]
        if isinstance(keys, str):
            keys = [keys]
        if not isinstance(keys, list) or not all(isinstance(k, str) for k in keys):
            raise SweepError(f"grid axis {d!r}: keys must be a list of dotted keys")
        if not isinstance(values, list):
            raise SweepError(f"grid axis {d!r}: values must be a list")
        return GridAxis(tuple(keys), tuple(values))


# --------------------------------------------------------------------------------------------
# Dotted keys with list indices on plain mappings
# --------------------------------------------------------------------------------------------

_TOKEN_RE = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)")


def _path_tokens(key: str) -> list[str | int]:
    tokens: list[str | int] = []
    for part in key.split("."):
        m = _TOKEN_RE.fullmatch(part)
        if not m:
            raise SweepError(f"{key}: not a dotted key (name, name.sub, name[i])")
        tokens.append(m.group(1))
        tokens.extend(int(i) for i in re.findall(r"\[(\d+)\]", m.group(2)))
    return tokens


def _get(data: Any, key: str) -> Any:
    node = data
    for tok in _path_tokens(key):
        if isinstance(tok, int):
            if not isinstance(node, list) or tok >= len(node):
                raise SweepError(f"{key}: [{tok}] does not exist (not a list, or too short)")
        elif not isinstance(node, Mapping) or tok not in node:
            raise SweepError(f"{key}: no such scenario key ({tok!r})")
        node = node[tok]
    return node


def _set(data: Any, key: str, value: Any) -> None:
    tokens = _path_tokens(key)
    _get(data, key)  # exists
    node = data
    for tok in tokens[:-1]:
        node = node[tok]
    node[tokens[-1]] = value


# --------------------------------------------------------------------------------------------
# The plan: scenario, samples, per-run scenarios
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SweepPlan:
    """What a sweep flies: everything needed to rebuild any of its runs."""

    scenario: str
    """Shipped scenario name or path."""
    runs: int
    varies: tuple[Vary, ...] = ()
    overrides: tuple[str, ...] = ()
    """``--set KEY=VALUE`` applied to the scenario before sampling."""
    controller: str | None = None
    duration: float | None = None
    seed: int = 0
    """Seed of the sampler."""
    transient: float | None = None
    """Start transient excluded from the ``*_after`` metrics, s (default: analysis' rule)."""
    fail_distance: float = 1.0
    """Largest position error after the transient before a run counts as failed, m."""
    grid: tuple[GridAxis, ...] = ()
    """Study axes: ``runs`` runs fly at every point of their cartesian product."""

    def __post_init__(self) -> None:
        if not 1 <= self.runs <= 10_000_000:
            raise SweepError(f"--runs: must lie in 1..10000000, got {self.runs}")
        if not self.total <= 10_000_000:
            raise SweepError(f"{self.total} runs (runs x grid points): must be at most 10000000")
        if self.seed < 0:
            raise SweepError(f"--seed: must be >= 0, got {self.seed}")
        if not (self.fail_distance > 0 and math.isfinite(self.fail_distance)):
            raise SweepError(f"--fail-distance: must be a finite number > 0 m, got {self.fail_distance}")
        if self.transient is not None and not (self.transient >= 0 and math.isfinite(self.transient)):
            raise SweepError(f"--transient: must be a finite number >= 0 s, got {self.transient}")

    @property
    def points(self) -> int:
        """Grid points (1 without a grid)."""
        return math.prod(len(a.values) for a in self.grid)

    @property
    def total(self) -> int:
        """Runs flown: ``runs`` at every grid point."""
        return self.runs * self.points

    def grid_values(self, point: int) -> dict[str, Any]:
        """The value of every grid key at grid point ``point`` (the last axis varies fastest)."""
        out: dict[str, Any] = {}
        for axis in reversed(self.grid):
            point, i = divmod(point, len(axis.values))
            for key in axis.keys:
                out[key] = copy.deepcopy(axis.values[i])
        return {k: out[k] for a in self.grid for k in a.keys}

    def base(self) -> tuple[Scenario, dict[str, Any], str]:
        """The scenario before sampling, its complete mapping and its source."""
        data, source = load_raw(self.scenario)
        data = apply_overrides(data, self.overrides)
        extra = {"duration": self.duration, "controller.type": self.controller}
        data = apply_overrides(data, [f"{k}={json.dumps(v)}" for k, v in extra.items() if v is not None])
        sc = scenario_from_mapping(data, source)
        return sc, to_mapping(sc), source

    def samples(self) -> list[dict[str, Any]]:
        """Per run, the final value of every varied key (plain YAML values), in spec order."""
        _, mapping, _ = self.base()
        total = self.total
        out: list[dict[str, Any]] = [{} for _ in range(total)]
        for axis in self.grid:
            for key in axis.keys:
                _get(mapping, key)  # exists
        if self.grid:
            for i in range(total):
                out[i].update(self.grid_values(i // self.runs))
        for j, v in enumerate(self.varies):
            base = _get(mapping, v.key)
            vector = isinstance(base, list)
            if vector and not all(_is_number(b) for b in base) and v.op is not Op.SET:
                raise SweepError(f"--vary {v}: {v.key} is not a list of numbers")
            if not vector and v.op is not Op.SET and not _is_number(base):
                raise SweepError(f"--vary {v}: {v.key} is {base!r}, not a number")
            per_component = vector and v.dist.kind != "choice"
            size = (total, len(base)) if per_component else (total,)
            draws = v.dist.sample(np.random.default_rng([self.seed, j]), size)
            for i in range(total):
                d = draws[i]
                if per_component:
                    value = [_apply(v.op, b, float(x)) for b, x in zip(base, d, strict=True)]
                elif vector and v.op is not Op.SET:
                    value = [_apply(v.op, b, _plain(d)) for b in base]
                else:
                    value = _apply(v.op, base, _plain(d))
                out[i][v.key] = value
        if not any(v.key == "seed" for v in self.varies):
            base_seed = int(mapping["seed"])
            for i in range(total):
                out[i]["seed"] = base_seed + i % self.runs
        return out

    def scenarios(self, samples: list[dict[str, Any]] | None = None) -> list[Scenario]:
        """Every run's scenario, validated; ScenarioError naming the run, key and reason."""
        _, mapping, source = self.base()
        samples = self.samples() if samples is None else samples
        dist = {v.key: v for v in self.varies}
        out = []
        for i, sample in enumerate(samples):
            data = copy.deepcopy(mapping)
            for key, value in sample.items():
                _set(data, key, value)
            where = f"{source} (sweep run {i}"
            try:
                out.append(scenario_from_mapping(data, where + ")"))
            except ScenarioError as exc:
                culprit = next((str(dist[k]) for k in dist if exc.key.startswith(k.split("[")[0])), None)
                note = f"; sampled by --vary {culprit}" if culprit else ""
                raise ScenarioError(where + ")", exc.key, exc.reason + note) from None
        return out

    def to_json(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["varies"] = [str(v) for v in self.varies]
        d["overrides"] = list(self.overrides)
        d["grid"] = [a.to_json() for a in self.grid]
        return d

    @staticmethod
    def from_json(d: Mapping[str, Any]) -> SweepPlan:
        d = dict(d)
        d["varies"] = tuple(parse_vary(v) for v in d.get("varies", ()))
        d["overrides"] = tuple(d.get("overrides", ()))
        d["grid"] = tuple(GridAxis.from_json(a) for a in d.get("grid", ()))
        return SweepPlan(**d)


def _plain(v: Any) -> Any:
    if isinstance(v, np.generic):
        return v.item()
    return v


def _apply(op: Op, base: Any, x: Any) -> Any:
    if op is Op.SET:
        return float(x) if isinstance(x, np.floating) else x
    if op is Op.SCALE:
        return float(base) * float(x)
    return float(base) + float(x)


# --------------------------------------------------------------------------------------------
# Metrics of one run
# --------------------------------------------------------------------------------------------


def run_metrics(result: FlightResult, transient: float | None = None, fail_distance: float = 1.0) -> dict:
    """The table row of one flight (position-loop samples; e = reference - true position).

    ``rmse*``/``max_error*`` in m (``rmse`` = sqrt(mean |e|^2), ``max_error`` = max |e|; ``_after``:
    samples at or after the transient; ``rmse_after_x`` etc. per axis), ``steady_error_*`` m (the
    mean of e per axis after the transient: the steady offset), ``attitude_rmse_*`` rad (setpoint -
    true, yaw wrapped), ``peak_tilt`` rad, ``peak_thrust`` N, ``saturation_fraction`` of inner-loop
    updates with the mixer saturated (``saturation_after``: of those after the transient),
    ``rotor_hf_power`` (rad/s)^2 (the true rotor speeds' mean power above 20 Hz after the transient,
    :mod:`quadsim.sim.highband`), ``tilt_clamp_fraction`` of outer-loop updates clamped, the final
    adaptive estimates, ``end_time`` s, ``completed`` (flew its whole duration) and ``failed`` (not
    completed, or ``max_error_after`` > ``fail_distance`` m).
    """
    from quad_dynamics.core import Status
    from quadsim.sim.highband import window_power
    from quadsim.study.summary import summarize

    s = summarize(result)
    log = result.log
    tr = default_transient(result.scenario.duration) if transient is None else transient
    nan = math.nan
    rmse = rmse_after = max_err = max_after = nan
    axes_after = steady = (nan, nan, nan)
    sat_after = hf = nan
    if log.t:
        t = np.asarray(log.t)
        e = np.asarray(log.reference) - np.asarray(log.position)
        n2 = np.einsum("ij,ij->i", e, e)
        rmse = float(np.sqrt(np.mean(n2)))
        max_err = float(np.sqrt(np.max(n2)))
        late = t >= tr - 1e-12
        after = n2[late]
        if after.size:
            rmse_after = float(np.sqrt(np.mean(after)))
            max_after = float(np.sqrt(np.max(after)))
            axes_after = tuple(float(v) for v in np.sqrt(np.mean(e[late] ** 2, axis=0)))
            steady = tuple(float(v) for v in np.mean(e[late], axis=0))
            i0 = int(np.argmax(late))
            if len(log.updates) == len(log.t):
                n_after = log.attitude_updates - log.updates[i0]
                sat_after = (log.mixer_saturations - log.saturated[i0]) / n_after if n_after else nan
            hf = window_power(log.t, log.rotor_hf, result.scenario.dt, tr)
    completed = result.status is Status.COMPLETED
    failed = (not completed) or not (max_after <= fail_distance)
    n_pos = len(log.t)
    row = {
        "completed": completed,
        "failed": failed,
        "status": result.status.value,
        "end_time": result.end_time,
        "rmse": rmse,
        "rmse_x": s.position_rmse[0],
        "rmse_y": s.position_rmse[1],
        "rmse_z": s.position_rmse[2],
        "rmse_after": rmse_after,
        "rmse_after_x": axes_after[0],
        "rmse_after_y": axes_after[1],
        "rmse_after_z": axes_after[2],
        "steady_error_x": steady[0],
        "steady_error_y": steady[1],
        "steady_error_z": steady[2],
        "max_error": max_err,
        "max_error_after": max_after,
        "attitude_rmse_roll": s.attitude_rmse[0],
        "attitude_rmse_pitch": s.attitude_rmse[1],
        "attitude_rmse_yaw": s.attitude_rmse[2],
        "peak_tilt": s.peak_tilt,
        "peak_thrust": s.peak_thrust,
        "saturation_fraction": s.mixer_saturations / s.attitude_updates if s.attitude_updates else nan,
        "saturation_after": sat_after,
        "rotor_hf_power": hf,
        "tilt_clamp_fraction": s.tilt_clamps / n_pos if n_pos else nan,
    }
    for prefix, est in (("pos_estimate", s.position_estimate), ("att_estimate", s.attitude_estimate)):
        for axis, value in zip("xyz", est, strict=True):
            row[f"{prefix}_{axis}"] = float(value)
    return row


# --------------------------------------------------------------------------------------------
# Running
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Task:
    """Runs flown together by one worker: batched, or one after the other on ``fly``."""

    indices: tuple[int, ...]
    scenarios: tuple[Scenario, ...]
    batched: bool
    transient: float | None
    fail_distance: float


def fly_task(task: Task) -> list[dict]:
    """The metric rows of a task's runs, in its order (top level: picklable for any executor)."""
    if task.batched:
        from quadsim.sim.batch import fly_batch

        results = fly_batch(list(task.scenarios))
    else:
        results = [fly(sc) for sc in task.scenarios]
    return [run_metrics(r, task.transient, task.fail_distance) for r in results]


def plan_tasks(
    scenarios: Sequence[Scenario],
    workers: int,
    max_batch: int = MAX_BATCH,
    transient: float | None = None,
    fail_distance: float = 1.0,
    min_batch: int = MIN_BATCH,
) -> tuple[list[Task], dict[str, int]]:
    """Cut the runs into tasks; also, per reason, how many runs cannot be batched."""
    from quadsim.sim.batch import structure, unsupported

    groups: dict[Any, list[int]] = {}
    alone: list[int] = []
    reasons: dict[str, int] = {}
    for i, sc in enumerate(scenarios):
        why = unsupported(sc)
        if why is None:
            groups.setdefault(structure(sc), []).append(i)
        else:
            alone.append(i)
            reasons[why] = reasons.get(why, 0) + 1
    tasks: list[Task] = []
    for members in list(groups.values()):
        if len(members) < min_batch:  # a batch's fixed cost per step exceeds a few single flights
            alone.extend(members)
            continue
        size = max(min_batch, min(max_batch, math.ceil(len(members) / max(workers, 1))))
        for a in range(0, len(members), size):
            idx = tuple(members[a : a + size])
            tasks.append(Task(idx, tuple(scenarios[i] for i in idx), True, transient, fail_distance))
    alone.sort()
    for a in range(0, len(alone), 4):
        idx = tuple(alone[a : a + 4])
        tasks.append(Task(idx, tuple(scenarios[i] for i in idx), False, transient, fail_distance))
    return tasks, reasons


@dataclass
class SweepResult:
    """What a sweep measured."""

    plan: SweepPlan
    samples: list[dict[str, Any]]
    rows: list[dict[str, Any]]
    """Per run, in index order: the metrics of :func:`run_metrics`."""
    wall_time: float
    """s, sampling excluded."""
    vehicle_steps: int
    """Simulation steps flown, all runs."""
    unbatched: dict[str, int] = field(default_factory=dict)
    """Reason -> runs flown on the single-vehicle path."""
    engine: str = "local"
    scenarios: list[Scenario] = field(default_factory=list)
    """Every run's scenario, in index order."""
    batched_runs: int = 0
    """Runs flown on the batched path (quadsim.sim.batch); the others flew the single loop."""

    @property
    def runs_per_second(self) -> float:
        return len(self.rows) / self.wall_time if self.wall_time > 0 else math.inf

    @property
    def vehicle_steps_per_second(self) -> float:
        return self.vehicle_steps / self.wall_time if self.wall_time > 0 else math.inf


def run_sweep(
    plan: SweepPlan,
    *,
    workers: int = 1,
    address: str | None = None,
    max_batch: int = MAX_BATCH,
    min_batch: int = MIN_BATCH,
    progress: Callable[[int, int], None] | None = None,
    connect_timeout: float = 10.0,
    scenarios: Sequence[Scenario] | None = None,
) -> SweepResult:
    """Sample, validate, then fly every run of ``plan``.

    ``workers`` local processes (1: in this process), or the Dask distributed scheduler at
    ``address`` (then ``workers`` only sets how the runs are cut: one task per worker and batch).
    Groups of batchable runs smaller than ``min_batch`` fly one by one (faster below ~20).
    ``progress(done, total)`` is called as tasks finish; ``connect_timeout`` (s) bounds the
    wait for the scheduler. ``scenarios``: the plan's, already built by ``plan.scenarios()``.
    """
    if workers < 1:
        raise SweepError(f"--workers: must be >= 1, got {workers}")
    samples = plan.samples()
    if scenarios is None:
        scenarios = plan.scenarios(samples)
    elif len(scenarios) != plan.total:
        raise SweepError(f"{len(scenarios)} scenarios given for {plan.total} runs")
    t0 = time.perf_counter()
    final, reasons, engine, batched = fly_scenarios(
        scenarios,
        workers=workers,
        address=address,
        max_batch=max_batch,
        min_batch=min_batch,
        transient=plan.transient,
        fail_distance=plan.fail_distance,
        progress=None if progress is None else lambda done, total, _i, _r: progress(done, total),
        connect_timeout=connect_timeout,
    )
    wall = time.perf_counter() - t0
    steps = sum(round(r["end_time"] / sc.dt) for r, sc in zip(final, scenarios, strict=True))
    return SweepResult(plan, samples, final, wall, steps, reasons, engine, list(scenarios), batched)


def fly_scenarios(
    scenarios: Sequence[Scenario],
    *,
    workers: int = 1,
    address: str | None = None,
    max_batch: int = MAX_BATCH,
    min_batch: int = MIN_BATCH,
    transient: float | None = None,
    fail_distance: float = 1.0,
    progress: Callable[[int, int, tuple[int, ...], list[dict]], None] | None = None,
    connect_timeout: float = 10.0,
) -> tuple[list[dict], dict[str, int], str, int]:
    """The metric rows of ``scenarios`` (in their order), flown as :func:`run_sweep` flies them.

    Also, per reason, the runs that could not be batched, the engine's name and how many runs
    flew batched. ``progress(done, total, indices, rows)`` is called as each task finishes, with
    its run indices and their rows. The rows do not depend on ``workers``, ``address`` or the batching.
    """
    tasks, reasons = plan_tasks(scenarios, workers, max_batch, transient, fail_distance, min_batch)
    rows: list[dict | None] = [None] * len(scenarios)
    done = 0

    def collect(task: Task, out: list[dict]) -> None:
        nonlocal done
        for i, row in zip(task.indices, out, strict=True):
            rows[i] = row
        done += len(task.indices)
        if progress is not None:
            progress(done, len(scenarios), task.indices, out)

    engine = "local"
    if address is not None:
        engine = f"dask {address}"
        for task, out in _dask_map(address, tasks, connect_timeout):
            collect(task, out)
    elif workers == 1 or len(tasks) == 1:
        for task in tasks:
            collect(task, fly_task(task))
    else:
        import concurrent.futures as cf
        import multiprocessing

        ctx = multiprocessing.get_context("spawn")
        pool = cf.ProcessPoolExecutor(max_workers=min(workers, len(tasks)), mp_context=ctx)
        try:
            futures = {pool.submit(fly_task, task): task for task in tasks}
            for fut in cf.as_completed(futures):
                collect(futures[fut], fut.result())
        except BaseException:  # Ctrl-C, a failed task: the tasks not started are not waited for
            pool.shutdown(wait=False, cancel_futures=True)
            raise
        pool.shutdown()
    final = [r for r in rows if r is not None]
    assert len(final) == len(scenarios)
    batched = sum(len(t.indices) for t in tasks if t.batched)
    return final, reasons, engine, batched


def _dask_map(address: str, tasks: list[Task], timeout: float) -> Iterable[tuple[Task, list[dict]]]:
    try:
        from distributed import Client
    except ImportError:
        raise SweepError(
            "--address needs the optional dependency 'distributed' (pip install distributed)"
        ) from None
    try:
        client = Client(address, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        raise SweepError(f"--address {address}: cannot reach a Dask scheduler: {exc}") from None
    try:
        futures = [client.submit(fly_task, task, pure=False) for task in tasks]
        for task, fut in zip(tasks, futures, strict=True):  # in order: every task runs meanwhile
            yield task, fut.result()
    finally:
        client.close()


# --------------------------------------------------------------------------------------------
# Statistics
# --------------------------------------------------------------------------------------------


def failure_rate(failed: int, n: int, z: float = 1.959964) -> dict[str, float]:
    """Rate with its Wilson score interval (95 % by default)."""
    if n == 0:
        return {"rate": math.nan, "low": math.nan, "high": math.nan}
    p = failed / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return {"rate": p, "low": max(0.0, centre - half), "high": min(1.0, centre + half)}


def statistics(rows: Sequence[Mapping[str, Any]], keys: Iterable[str] = SUMMARY_METRICS) -> dict[str, dict]:
    """Per metric: count of finite values, mean, std, min, p5, p50, p95, max."""
    out = {}
    for key in keys:
        v = np.array([float(r[key]) for r in rows], dtype=float)
        v = v[np.isfinite(v)]
        if v.size == 0:
            out[key] = {"n": 0}
            continue
        p5, p50, p95 = np.percentile(v, [5, 50, 95])
        out[key] = {
            "n": int(v.size),
            "mean": float(v.mean()),
            "std": float(v.std(ddof=1)) if v.size > 1 else 0.0,
            "min": float(v.min()),
            "p5": float(p5),
            "p50": float(p50),
            "p95": float(p95),
            "max": float(v.max()),
        }
    return out


def failure_criterion(plan: SweepPlan, duration: float) -> str:
    tr = default_transient(duration) if plan.transient is None else plan.transient
    return (
        f"a run fails when it does not fly its whole {duration:g} s (left the envelope) or when its "
        f"position error |e| exceeds {plan.fail_distance:g} m after the first {tr:g} s"
    )


# --------------------------------------------------------------------------------------------
# Files
# --------------------------------------------------------------------------------------------


def sample_columns(samples: Sequence[Mapping[str, Any]]) -> list[str]:
    """Table columns of the samples: vector values become ``key[i]``."""
    cols: list[str] = []
    for key, value in samples[0].items() if samples else ():
        cols.extend(f"{key}[{i}]" for i in range(len(value))) if isinstance(value, list) else cols.append(key)
    return cols


def worst_runs(rows: Sequence[Mapping[str, Any]], n: int, key: str = "rmse_after") -> list[int]:
    """Indices of the ``n`` worst runs: failed first, then by ``key`` (NaN worst)."""

    def badness(i: int) -> tuple[bool, float]:
        v = float(rows[i][key])
        return (bool(rows[i]["failed"]), math.inf if math.isnan(v) else v)

    return sorted(range(len(rows)), key=badness, reverse=True)[:n]


def cpu_workers() -> int:
    """Default worker count: the CPUs this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


_SPEC_KEYS = {
    "scenario", "runs", "vary", "grid", "set", "controller", "duration", "seed", "transient", "fail_distance",
}  # fmt: skip


def scenario_is_shipped(name: str) -> bool:
    return name in shipped_scenarios()


def read_spec(path: Path, what: str, error: type[ValueError] = SweepError) -> Mapping[str, Any]:
    """The YAML mapping of a spec file; ``error`` (one line naming the file) when it cannot be read,
    is not YAML or not a mapping. ``what``: the kind of spec, for the message."""
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise error(f"{path}: cannot read the {what} spec: {exc.strerror or exc}") from None
    except yaml.YAMLError as exc:
        raise error(f"{path}: not valid YAML: {' '.join(str(exc).split())}") from None
    if not isinstance(data, Mapping):
        raise error(f"{path}: a {what} spec must be a mapping")
    return data


def load_spec(path: str | Path) -> SweepPlan:
    """The sweep of a spec file (see the module docstring); SweepError naming the file and key."""
    p = Path(path)
    data = read_spec(p, "sweep")
    unknown = sorted(set(data) - _SPEC_KEYS)
    if unknown:
        raise SweepError(f"{p}: {unknown[0]}: not a sweep spec key ({', '.join(sorted(_SPEC_KEYS))})")
    if "scenario" not in data or not isinstance(data["scenario"], str):
        raise SweepError(f"{p}: scenario: required, a shipped scenario name or a path")
    scenario = data["scenario"]
    if not scenario_is_shipped(scenario) and not Path(scenario).is_absolute():
        scenario = str((p.parent / scenario).resolve())

    def strings(key: str) -> tuple[str, ...]:
        v = data.get(key) or []
        if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
            raise SweepError(f"{p}: {key}: must be a list of strings")
        return tuple(v)

    grid = data.get("grid") or []
    if not isinstance(grid, list):
        raise SweepError(f"{p}: grid: must be a list of {{keys, values}}")
    try:
        return SweepPlan(
            scenario=scenario,
            runs=int(data.get("runs", 1)),
            varies=tuple(parse_vary(v) for v in strings("vary")),
            overrides=strings("set"),
            controller=data.get("controller"),
            duration=data.get("duration"),
            seed=int(data.get("seed", 0)),
            transient=data.get("transient"),
            fail_distance=float(data.get("fail_distance", 1.0)),
            grid=tuple(GridAxis.from_json(a) for a in grid),
        )
    except (SweepError, TypeError, ValueError) as exc:
        raise SweepError(f"{p}: {exc}") from None
