"""quadsim.study.sweep: sampling, validation, execution engines, statistics, files and re-flying a run."""

from __future__ import annotations

import csv
import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from quadsim.sim.flight import fly
from quadsim.sim.scenario import ScenarioError, load_scenario
from quadsim.study.sweep import (
    METRIC_KEYS,
    SweepError,
    SweepPlan,
    failure_rate,
    parse_vary,
    plan_tasks,
    run_metrics,
    run_sweep,
    statistics,
)
from quadsim.study.sweep_files import compare_row, load_sweep, write_sweep

FEASIBLE = "paper-sim-feasible"
VARIES = (
    "plant.vehicle.mass*=uniform(0.8, 1.2)",
    "plant.vehicle.inertia[2]*=uniform(0.9, 1.0)",
    "environment.force.terms[2].amplitude=uniform(0.0, 3.5)",
    "environment.wind.mean+=normal(0.0, 1.0)",
)


def _plan(runs: int = 6, duration: float = 2.0, scenario: str = FEASIBLE, **kw) -> SweepPlan:
    return SweepPlan(scenario, runs, tuple(parse_vary(v) for v in VARIES), duration=duration, **kw)


# ------------------------------------------------------------------ specification and sampling


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("plant.vehicle.mass", "must be KEY=DIST"),
        ("plant.vehicle.mass=beta(1, 2)", "uniform(lo, hi)"),
        ("plant.vehicle.mass=uniform(2, 1)", "lo < hi"),
        ("plant.vehicle.mass=uniform(1)", "two finite numbers"),
        ("plant.vehicle.mass=normal(1, -1)", "std >= 0"),
        ("plant.vehicle.mass=uniform(1, .nan)", "finite"),
        ("plant.vehicle.mass=choice()", "at least one value"),
        ("plant.vehicle.mass*=choice(a, b)", "needs numbers"),
        ("plant..mass=uniform(1, 2)", "not a dotted key"),
        ("plant.vehicle.mass=uniform(1, [)", "not valid YAML"),
    ],
)
def test_a_bad_vary_names_what_is_wrong(text: str, needle: str) -> None:
    with pytest.raises(SweepError, match=None) as exc:
        parse_vary(text)
    assert needle in str(exc.value)


def test_an_unknown_key_or_index_is_named() -> None:
    with pytest.raises(SweepError, match=r"plant\.vehicle\.wings: no such scenario key"):
        SweepPlan("hover", 2, (parse_vary("plant.vehicle.wings=uniform(1, 2)"),)).samples()
    with pytest.raises(SweepError, match=r"inertia\[3\]: \[3\] does not exist"):
        SweepPlan("hover", 2, (parse_vary("plant.vehicle.inertia[3]=uniform(1, 2)"),)).samples()


def test_samples_follow_their_distributions_and_operators() -> None:
    base = load_scenario(FEASIBLE)
    plan = _plan(runs=4000)
    samples = plan.samples()
    mass = np.array([s["plant.vehicle.mass"] for s in samples])
    assert mass.min() >= 0.8 * base.plant.vehicle.mass and mass.max() <= 1.2 * base.plant.vehicle.mass
    assert abs(mass.mean() / base.plant.vehicle.mass - 1.0) < 0.01  # uniform mean, sigma/sqrt(n) ~ 0.002
    iz = np.array([s["plant.vehicle.inertia[2]"] for s in samples]) / base.plant.vehicle.inertia[2]
    assert iz.min() >= 0.9 and iz.max() <= 1.0
    wind = np.array([s["environment.wind.mean"] for s in samples]) - np.array(base.environment.wind.mean)
    assert wind.shape == (4000, 3)
    assert np.all(np.abs(wind.mean(axis=0)) < 0.06) and np.allclose(wind.std(axis=0), 1.0, atol=0.05)
    # one independent draw per component of a vector key: the components are uncorrelated
    assert abs(np.corrcoef(wind[:, 0], wind[:, 1])[0, 1]) < 0.06
    # unless varied, run i flies with the scenario's seed + i
    assert [s["seed"] for s in samples[:3]] == [base.seed, base.seed + 1, base.seed + 2]


def test_sampling_is_reproducible_and_one_spec_never_moves_another() -> None:
    a = _plan(runs=20).samples()
    assert a == _plan(runs=20).samples()
    assert a != _plan(runs=20, seed=1).samples()
    only_first = SweepPlan(FEASIBLE, 20, (parse_vary(VARIES[0]),)).samples()
    assert [s["plant.vehicle.mass"] for s in only_first] == [s["plant.vehicle.mass"] for s in a]


def test_every_run_scenario_carries_its_sample() -> None:
    plan = _plan(runs=3)
    samples = plan.samples()
    for sc, s in zip(plan.scenarios(samples), samples, strict=True):
        assert sc.plant.vehicle.mass == s["plant.vehicle.mass"]
        assert sc.plant.vehicle.inertia[2] == s["plant.vehicle.inertia[2]"]
        assert sc.environment.force.terms[2].amplitude == s["environment.force.terms[2].amplitude"]
        assert list(sc.environment.wind.mean) == s["environment.wind.mean"]
        assert sc.seed == s["seed"] and sc.duration == 2.0


def test_a_sample_out_of_range_is_an_error_naming_run_key_and_distribution() -> None:
    plan = SweepPlan("hover", 50, (parse_vary("plant.vehicle.mass=normal(0.5, 1.0)"),))
    with pytest.raises(ScenarioError) as exc:
        plan.scenarios()
    msg = str(exc.value)
    assert "sweep run" in msg and "plant.vehicle.mass: must be > 0" in msg
    assert "normal(0.5, 1.0)" in msg


def test_a_bad_plan_is_refused() -> None:
    with pytest.raises(SweepError, match="--runs"):
        SweepPlan("hover", 0)
    with pytest.raises(SweepError, match="--fail-distance"):
        SweepPlan("hover", 2, fail_distance=math.nan)
    with pytest.raises(SweepError, match="--transient"):
        SweepPlan("hover", 2, transient=-1.0)


# ------------------------------------------------------------------ statistics


def test_wilson_interval_matches_its_closed_form() -> None:
    z = 1.959964
    r = failure_rate(0, 10)
    assert r["rate"] == 0.0 and r["low"] == 0.0
    assert r["high"] == pytest.approx(z * z / (10 + z * z), rel=1e-12)  # the p = 0 closed form
    r = failure_rate(5, 10)
    half = z * math.sqrt(0.25 / 10 + z * z / 400) / (1 + z * z / 10)
    assert r["low"] == pytest.approx(0.5 - half) and r["high"] == pytest.approx(0.5 + half)


def test_statistics_are_numpys_and_skip_non_finite_values() -> None:
    values = [0.3, 1.0, math.nan, 2.0, 7.5]
    st = statistics([{"rmse": v} for v in values], ["rmse"])["rmse"]
    finite = np.array([0.3, 1.0, 2.0, 7.5])
    assert st["n"] == 4
    assert st["mean"] == pytest.approx(finite.mean()) and st["std"] == pytest.approx(finite.std(ddof=1))
    assert st["p50"] == pytest.approx(np.median(finite)) and st["max"] == 7.5 and st["min"] == 0.3


# ------------------------------------------------------------------ running


@pytest.mark.parametrize("controller", ["adaptive", "adaptive_integral", "pd", "se3"])
def test_every_shipped_scenario_sweeps_batched(controller: str) -> None:
    """Every shipped scenario with every shipped controller is planned on the batched loop."""
    from quadsim.sim.scenario import shipped_scenarios

    for name in shipped_scenarios():
        scs = SweepPlan(name, 4, overrides=(f"controller.type={controller}",)).scenarios()
        tasks, reasons = plan_tasks(scs, workers=2)
        assert reasons == {} and all(t.batched for t in tasks), (name, reasons)


def test_small_groups_fly_alone_and_unbatchable_runs_are_reported() -> None:
    scenarios = _plan(runs=20).scenarios()
    tasks, reasons = plan_tasks(scenarios, workers=2)
    assert [t.batched for t in tasks] == [True, True] and sorted(i for t in tasks for i in t.indices) == list(
        range(20)
    )
    tasks, _ = plan_tasks(scenarios[:1], workers=2)
    assert not any(t.batched for t in tasks)
    own = SweepPlan("hover", 2, overrides=("controller.type=examples/pid.py:Pid",)).scenarios()
    tasks, reasons = plan_tasks(own, workers=1, min_batch=1)
    assert not any(t.batched for t in tasks) and list(reasons.values()) == [2]
    assert "examples/pid.py:Pid" in next(iter(reasons))


@pytest.mark.slow
def test_each_row_is_the_metrics_of_that_sample_flown_alone() -> None:
    plan = _plan(runs=5)
    result = run_sweep(plan, workers=1, min_batch=1)  # batched
    scenarios = plan.scenarios(result.samples)
    for i in (0, 3):
        alone = run_metrics(fly(scenarios[i]), plan.transient, plan.fail_distance)
        for key in METRIC_KEYS:
            a, b = alone[key], result.rows[i][key]
            if isinstance(a, float) and not math.isnan(a):
                assert b == pytest.approx(a, abs=1e-9), key
            else:
                assert str(a) == str(b), key
    assert result.vehicle_steps == 5 * 2000
    assert not result.unbatched


@pytest.mark.graph
def test_worker_processes_give_the_same_rows_as_one_process() -> None:
    plan = _plan(runs=6)
    one = run_sweep(plan, workers=1, min_batch=1)
    two = run_sweep(plan, workers=2, max_batch=2, min_batch=2)
    alone = run_sweep(plan, workers=1)  # 6 < MIN_BATCH: one by one on fly()
    assert two.rows == one.rows == alone.rows


@pytest.mark.slow
def test_the_failure_criterion_marks_runs_that_diverge_or_stray() -> None:
    # paper-sim as printed leaves its envelope at ~8.3 s: every run of 9 s fails, not completed
    diverging = run_sweep(SweepPlan("paper-sim", 2, duration=9.0), workers=1)
    assert all(r["failed"] and not r["completed"] and r["status"] != "completed" for r in diverging.rows)
    assert all(8.0 < r["end_time"] < 9.0 for r in diverging.rows)
    # hover (perfect model) stays within 0.5 mm after the 1 s transient: 0.1 mm fails it, 1 mm does not
    strict = run_sweep(SweepPlan("hover", 2, duration=4.0, fail_distance=1e-4), workers=1)
    loose = run_sweep(SweepPlan("hover", 2, duration=4.0, fail_distance=1e-3), workers=1)
    assert all(r["failed"] and r["completed"] for r in strict.rows)
    assert not any(r["failed"] for r in loose.rows)


@pytest.mark.graph
def test_a_dask_cluster_gives_the_same_rows_as_the_local_run() -> None:
    distributed = pytest.importorskip("distributed")
    plan = _plan(runs=4)
    local = run_sweep(plan, workers=2, min_batch=2)
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None, host="127.0.0.1"
    ) as cluster:
        remote = run_sweep(plan, workers=2, address=cluster.scheduler_address, min_batch=2)
    assert remote.engine.startswith("dask ")
    assert remote.rows == local.rows


def test_an_unreachable_scheduler_is_a_sweep_error() -> None:
    pytest.importorskip("distributed")
    with pytest.raises(SweepError, match="cannot reach a Dask scheduler"):
        run_sweep(_plan(runs=1, duration=0.1), address="tcp://127.0.0.1:9", connect_timeout=1.0)


# ------------------------------------------------------------------ files and re-flying


def test_written_sweep_round_trips_and_rows_compare_equal(tmp_path) -> None:
    plan = _plan(runs=3)
    result = run_sweep(plan, workers=1)
    files = write_sweep(result, tmp_path, figures=False)
    assert set(files) == {"runs", "sweep", "summary"}
    plan2, samples, table = load_sweep(tmp_path)
    assert plan2 == plan and samples == result.samples
    for row, trow in zip(result.rows, table, strict=True):
        assert max(compare_row(row, trow).values()) == 0.0
    with (tmp_path / "runs.csv").open() as fh:
        header = next(csv.reader(fh))
    assert header[:2] == ["index", "plant.vehicle.mass"] and "environment.wind.mean[2]" in header
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["runs"] == 3 and "fails when" in summary["failure_criterion"]
    # a changed number is seen
    bad = dict(table[0], rmse_after=repr(float(table[0]["rmse_after"]) * (1 + 1e-6)))
    assert compare_row(result.rows[0], bad)["rmse_after"] > 0


def test_load_sweep_names_what_is_missing(tmp_path) -> None:
    with pytest.raises(SweepError, match=r"missing sweep\.json"):
        load_sweep(tmp_path)
    (tmp_path / "sweep.json").write_text("{}")
    (tmp_path / "runs.csv").write_text("index\n")
    with pytest.raises(SweepError, match="schema"):
        load_sweep(tmp_path)


def _quadsim(*args: str, cwd) -> subprocess.CompletedProcess:
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    return subprocess.run(
        [sys.executable, "-m", "quadsim.cli", *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_cli_sweep_writes_table_statistics_figures_and_refuses_to_overwrite(tmp_path) -> None:
    out = tmp_path / "sw"
    args = ["sweep", FEASIBLE, "--runs", "4", "--duration", "1.5", "--workers", "1", "--out", str(out)]
    args += [a for v in VARIES[:2] for a in ("--vary", v)]
    r = _quadsim(*args, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "4 runs" in r.stdout and "failed" in r.stdout and "rmse_after" in r.stdout
    for name in (
        "runs.csv",
        "sweep.json",
        "summary.json",
        "distributions.png",
        "sensitivity.png",
        "worst.png",
    ):
        assert (out / name).stat().st_size > 0, name
    assert (out / "worst.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    again = _quadsim(*args, cwd=tmp_path)
    assert again.returncode == 2 and "exists" in again.stderr
    bad = _quadsim("sweep", "hover", "--runs", "3", "--vary", "plant.vehicle.mass=normal(0.1, 5)",
                   "--out", str(tmp_path / "bad"), cwd=tmp_path)  # fmt: skip
    assert bad.returncode == 2 and "plant.vehicle.mass" in bad.stderr and "sweep run" in bad.stderr
    assert not (tmp_path / "bad").exists()


def test_a_run_of_the_sweep_flown_again_through_the_node_graph_gives_its_row(tmp_path) -> None:
    out = tmp_path / "sw"
    args = ["sweep", FEASIBLE, "--runs", "3", "--duration", "1.0", "--workers", "1", "--out", str(out)]
    args += ["--no-figures", *(a for v in VARIES for a in ("--vary", v))]
    assert _quadsim(*args, cwd=tmp_path).returncode == 0
    direct = _quadsim("rerun", str(out), "2", "--mode", "direct", cwd=tmp_path)
    assert direct.returncode == 0, direct.stderr + direct.stdout
    assert "matches row 2" in direct.stdout
    graph = _quadsim("rerun", str(out), "1", "--mode", "single", "--quiet", cwd=tmp_path)
    assert graph.returncode == 0, graph.stderr + graph.stdout
    assert "matches row 1" in graph.stdout
    # a table edited after the sweep is caught
    rows = list(csv.DictReader((out / "runs.csv").open()))
    rows[2]["rmse"] = repr(float(rows[2]["rmse"]) + 1e-3)
    with (out / "runs.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    changed = _quadsim("rerun", str(out), "2", "--mode", "direct", cwd=tmp_path)
    assert changed.returncode == 1 and "DIFFERS" in changed.stdout and "rmse" in changed.stdout
    assert _quadsim("rerun", str(out), "3", "--mode", "direct", cwd=tmp_path).returncode == 2


# ------------------------------------------------------------------ grids and spec files


def test_a_grid_flies_the_product_of_its_axes_with_common_seeds(tmp_path) -> None:
    from quadsim.study.sweep import GridAxis, load_spec

    spec = tmp_path / "study.yaml"
    spec.write_text(
        "scenario: paper-sim-feasible\nruns: 2\nduration: 0.5\n"
        "vary: ['plant.vehicle.mass*=uniform(0.9, 1.1)']\n"
        "grid:\n"
        "  - {keys: [controller.type], values: [adaptive, pd]}\n"
        "  - keys: [controller.position.adaptive.boundary_layer,\n"
        "           controller.integral.position.boundary_layer]\n"
        "    values: [0.0, 0.01, 0.02]\n"
    )
    plan = load_spec(spec)
    assert plan.points == 6 and plan.total == 12 and plan.runs == 2
    samples = plan.samples()
    assert [s["controller.type"] for s in samples[::2]] == ["adaptive"] * 3 + ["pd"] * 3
    assert [s["controller.position.adaptive.boundary_layer"] for s in samples[:6:2]] == [0.0, 0.01, 0.02]
    assert all(
        s["controller.integral.position.boundary_layer"] == s["controller.position.adaptive.boundary_layer"]
        for s in samples
    )
    assert [s["seed"] for s in samples[:4]] == [1, 2, 1, 2]  # seed + sample index at every point
    scs = plan.scenarios(samples)
    assert scs[7].controller.type == "pd" and scs[7].controller.position.adaptive.boundary_layer == 0.0
    result = run_sweep(plan, workers=1)
    write_sweep(result, tmp_path / "out", figures=False)
    plan2, samples2, table = load_sweep(tmp_path / "out")
    assert plan2 == plan and samples2 == samples and len(table) == 12
    assert GridAxis.from_json(plan.grid[0].to_json()) == plan.grid[0]
    for bad, needle in (
        ("runs: 2\n", "scenario: required"),
        ("scenario: hover\nfoo: 1\n", "foo: not a sweep spec key"),
        ("scenario: hover\ngrid: [{keys: [seed]}]\n", "exactly keys and values"),
        ("scenario: hover\ngrid: [{keys: [nope.key], values: [1]}]\n", "no such scenario key"),
    ):
        spec.write_text(bad)
        with pytest.raises(SweepError, match=needle):
            load_spec(spec).samples()
