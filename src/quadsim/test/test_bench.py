"""The robustness benchmark (quadsim.study.bench): its statistics in closed form, the bisection on a
synthetic failure function, the two checks against linear theory (PD's delay margin and its
when-to-fail under a constant vertical force), determinism over workers, the quick suite end to end
and bad input."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy.optimize import brentq

from quadsim.cli import main
from quadsim.study.bench import (
    FAMILIES,
    BenchError,
    Bisection,
    cvar,
    load_bench_spec,
    run_bench,
    suite_path,
)
from quadsim.study.bench_files import write_bench
from quadsim.study.sweep import failure_rate
from quadsim.study.sweep_files import load_sweep

# ------------------------------------------------------------------ statistics


@pytest.mark.parametrize(("k", "n"), [(0, 10), (3, 10), (10, 10), (37, 200), (1, 1)])
def test_wilson_interval_is_the_closed_form(k: int, n: int) -> None:
    """(p + z^2/2n -+ z sqrt(p(1-p)/n + z^2/4n^2)) / (1 + z^2/n), z = 1.959964 (95 %)."""
    z = 1.959964
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    fr = failure_rate(k, n)
    assert fr["rate"] == p
    assert fr["low"] == pytest.approx(max(0.0, centre - half), abs=1e-15)
    assert fr["high"] == pytest.approx(min(1.0, centre + half), abs=1e-15)
    # 0 of 10: [0, z^2/(n + z^2)] exactly
    if k == 0:
        assert fr["high"] == pytest.approx(z * z / (n + z * z), rel=1e-12)


def test_cvar_is_the_mean_of_the_worst_tenth() -> None:
    v = list(range(1, 101))  # worst 10: 91..100
    assert cvar(v) == pytest.approx(95.5)
    assert cvar([3.0, 1.0, 2.0]) == 3.0  # ceil(0.3) = 1 value
    assert math.isnan(cvar([]))


# ------------------------------------------------------------------ bisection


def _drive(b: Bisection, rate) -> dict:
    evaluated = 0
    while not b.done:
        xs = b.pending()
        evaluated += len(xs)
        b.feed([rate(x) for x in xs])
    out = b.result()
    out["evaluated"] = evaluated
    return out


@pytest.mark.parametrize("crossing", [0.1234, 3.3, 7.77, 9.99])
def test_bisection_brackets_the_crossing_of_a_monotone_failure_rate(crossing: float) -> None:
    """A logistic failure rate crossing 50 % at ``crossing`` on [0, 10]: after 12 halvings the bracket
    holds the crossing and is 10 / 2^12 wide; 2 + 12 evaluations."""
    rate = lambda x: 1.0 / (1.0 + math.exp(-(x - crossing) * 8.0))  # noqa: E731
    out = _drive(Bisection(0.0, 10.0, 12), rate)
    a, b = out["bracket"]
    assert out["state"] == "crossed" and a < crossing <= b
    assert b - a == pytest.approx(10.0 / 2**12)
    assert out["evaluated"] == 14
    assert all(rate(x) < 0.5 for x, r in out["points"] if x <= a)


def test_bisection_ends_at_the_range_and_on_its_quantum() -> None:
    assert _drive(Bisection(0.0, 1.0, 5), lambda x: 1.0)["state"] == "fails at the lower end"
    never = _drive(Bisection(0.0, 1.0, 5), lambda x: 0.0)
    assert never["state"] == "does not fail in the range" and never["bracket"] == [1.0, None]
    # 1 ms quantum on [0, 100 ms], crossing at 48.6 ms: ends one quantum wide, on the grid
    q = _drive(Bisection(0.0, 0.1, 20, quantum=0.001), lambda x: float(x > 0.0486))
    a, b = q["bracket"]
    assert round(a * 1000) == 48 and round(b * 1000) == 49
    assert q["evaluated"] < 12


# ------------------------------------------------------------------ the checks against theory


def _spec_file(tmp_path: Path, **data) -> Path:
    base = {"suite": "t", "scenarios": ["hover"], "controllers": ["pd"], "trials": 1}
    path = tmp_path / "spec.yaml"
    path.write_text(yaml.safe_dump({**base, **data}), encoding="utf-8")
    return path


# hover: the paper's plant (m = 5 kg, linear drag L_z = 6 N s/m), PD with kp = kd = 25, k1 = L/m = 1.2,
# the position loop at 100 Hz, motor lag tau = 20 ms switched on (rotor limits off: no saturation).
_M, _LZ, _KP, _KD, _K1, _TAU, _T = 5.0, 6.0, 25.0, 25.0, 1.2, 0.02, 0.01
_LAG = "plant.motor={lag_enabled: true, time_constant: 0.02, limits_enabled: false}"


def _vertical_loop(w: float) -> complex:
    """Open loop of the altitude axis at w rad/s, delay excluded: the controller
    m (kp + (kd - k1) s) (the drag compensation k1 acts on the measured, hence delayed, velocity),
    the 100 Hz zero-order hold (1 - e^{-sT}) / (sT), the motor lag 1 / (tau s + 1) (linearised
    thrust), the plant 1 / (m s^2 + L s)."""
    s = 1j * w
    hold = (1 - np.exp(-s * _T)) / (s * _T)
    return complex(_M * (_KP + (_KD - _K1) * s) * hold / (_TAU * s + 1) / (_M * s * s + _LZ * s))


@pytest.mark.slow
def test_pd_delay_margin_contains_the_phase_margin_over_the_crossover(tmp_path: Path) -> None:
    """Linear theory: a delay D adds -w D to the phase, so the loop reaches -180 deg at the crossover
    when D = PM / w_c (48.6 ms here: w_c = 21.8 rad/s, PM = 60.6 deg, the hold's -w T/2 included).
    The measured delay margin (vertical loop alone: the attitude stays level, every rotor equal) is
    bracketed on a 1 ms grid; a run fails when |e| exceeds 1 mm after 10 s of a 40 s flight, so a
    growing oscillation is caught (at 49 ms it grows ~3x per 10 s; at 48 ms it decays)."""
    wc = brentq(lambda w: abs(_vertical_loop(w)) - 1.0, 1.0, 200.0)
    pm = math.pi + np.angle(_vertical_loop(wc))
    predicted = pm / wc
    assert 0.045 < predicted < 0.052
    spec = load_bench_spec(
        _spec_file(
            tmp_path,
            set=[_LAG],
            duration=40.0,
            transient=10.0,
            fail_distance=0.001,
            when_to_fail={"trials": 1, "steps": 8},
            experiments={"delay": {"intensity": 0.02, "range": [0.02, 0.08]}},
        )
    )
    doc = run_bench(spec, workers=1)
    (cell,) = doc["cells"]
    w = cell["when_to_fail"]
    a, b = w["bracket"]
    assert w["state"] == "crossed" and b - a == pytest.approx(0.001)
    assert a <= predicted <= b, (w, predicted)


@pytest.mark.slow
def test_pd_fails_where_the_steady_offset_of_a_vertical_force_crosses_the_failure_distance(
    tmp_path: Path,
) -> None:
    """A constant downward force F leaves PD with the steady offset e = F / (m kp) (no integral
    action; drag vanishes at rest): with the failure distance 0.2 m it fails from F* = m kp 0.2 = 25 N.
    The transient (10 s) is long against the slowest pole (1.08 /s), so the bracket holds F*."""
    spec = load_bench_spec(
        _spec_file(
            tmp_path,
            duration=20.0,
            transient=10.0,
            fail_distance=0.2,
            when_to_fail={"trials": 1, "steps": 6},
            experiments={"force": {"intensity": 10.0, "range": [1.0, 41.0], "direction": [0, 0, -1]}},
        )
    )
    doc = run_bench(spec, workers=1)
    (cell,) = doc["cells"]
    a, b = cell["when_to_fail"]["bracket"]
    predicted = _M * _KP * 0.2
    assert a < predicted < b and b - a == pytest.approx(40.0 / 2**6)
    # at the cell's 10 N it flies, its steady offset 10 / 125 = 8 cm below the reference
    assert cell["failed"] == 0


# ------------------------------------------------------------------ determinism, the quick suite


def _small(tmp_path: Path, name: str = "quick") -> Path:
    """The quick suite, shortened (3 s flights, 2 trials, 1 bisection step), same experiments."""
    data = yaml.safe_load(suite_path(name).read_text(encoding="utf-8"))
    data.update(trials=2, duration=3.0, when_to_fail={"trials": 2, "steps": 1})
    path = tmp_path / f"bench-{name}-small.yaml"
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    return path


def test_the_quick_suite_is_valid_and_names_every_family() -> None:
    spec = load_bench_spec(suite_path("quick"))
    assert spec.controllers == ("pd", "adaptive", "adaptive_integral", "se3")
    assert {e.family for _, e in spec.experiments} == set(FAMILIES)


@pytest.mark.graph
def test_bench_json_is_the_same_on_one_and_two_workers(tmp_path: Path) -> None:
    data = yaml.safe_load(_small(tmp_path).read_text(encoding="utf-8"))
    data.update(
        controllers=["pd", "se3"], experiments={k: data["experiments"][k] for k in ("force", "delay")}
    )
    path = tmp_path / "det.yaml"
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    spec = load_bench_spec(path)
    one, two = run_bench(spec, workers=1), run_bench(spec, workers=2)
    files = [write_bench(d, tmp_path / f"w{i}", figures=False) for i, d in enumerate((one, two))]
    assert files[0]["bench.json"].read_bytes() == files[1]["bench.json"].read_bytes()
    assert files[0]["bench.md"].read_bytes() == files[1]["bench.md"].read_bytes()


@pytest.mark.graph
def test_bench_json_is_the_same_on_a_dask_cluster(tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    spec = load_bench_spec(_tiny(tmp_path))
    local = write_bench(run_bench(spec, workers=1), tmp_path / "local", figures=False)
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None, host="127.0.0.1"
    ) as cluster:
        doc = run_bench(spec, workers=2, address=cluster.scheduler_address)
    remote = write_bench(doc, tmp_path / "remote", figures=False)
    assert remote["bench.json"].read_bytes() == local["bench.json"].read_bytes()


@pytest.mark.slow
def test_the_quick_suite_end_to_end(tmp_path: Path, capsys) -> None:
    """Every family on the four shipped controllers: the files, a row per controller, every cell's
    statistics and bracket, and a cell's sweep directory that quadsim rerun reads."""
    out = tmp_path / "out"
    assert (
        main(["bench", "--spec", str(_small(tmp_path)), "--out", str(out), "--workers", "1", "--quiet"]) == 0
    )
    doc = json.loads((out / "bench.json").read_text())
    assert {p.name for p in out.iterdir()} >= {"bench.json", "bench.md", "bench.html", "figures", "cells"}
    assert not (out / ".partial").exists()
    assert [c["controller"] for c in doc["controllers"]] == ["pd", "adaptive", "adaptive_integral", "se3"]
    n_exp = len(doc["experiments"])
    flying = [c for c in doc["controllers"] if c["flies_nominal"]]
    assert len(doc["cells"]) == n_exp * len(flying) and flying
    for c in doc["cells"]:
        assert c["trials"] == 2 and 0 <= c["failed"] <= 2
        fr = c["failure_rate"]
        assert fr["low"] <= fr["rate"] <= fr["high"]
        assert c["when_to_fail"]["state"] in (
            "crossed",
            "fails at the lower end",
            "does not fail in the range",
        )
        assert c["path"] == "batchable" or c["path"].startswith("single loop (")
        plan, _, table = load_sweep(out / "cells" / c["name"])
        assert len(table) == 2 and plan.controller == c["controller"]
    md = (out / "bench.md").read_text()
    table = [line for line in md.splitlines() if line.startswith("| ")]
    assert [row.split(" | ")[0][2:] for row in table[1:5]] == ["pd", "adaptive", "adaptive_integral", "se3"]
    assert "a run fails when" in md
    assert "se3" in capsys.readouterr().out
    worst = doc["cells"][0]
    assert (
        main(["rerun", str(out / "cells" / worst["name"]), str(worst["worst_run"]), "--mode", "direct"]) == 0
    )
    assert "matches row" in capsys.readouterr().out


@pytest.mark.graph
def test_a_cells_worst_run_flies_again_through_the_node_graph_with_a_bag(tmp_path: Path, capsys) -> None:
    out = tmp_path / "out"
    assert (
        main(["bench", "--spec", str(_tiny(tmp_path)), "--out", str(out), "--workers", "1", "--quiet"]) == 0
    )
    (cell,) = json.loads((out / "bench.json").read_text())["cells"]
    bag = tmp_path / "worst"
    args = [
        "rerun",
        str(out / "cells" / cell["name"]),
        str(cell["worst_run"]),
        "--mode",
        "single",
        "--bag",
        str(bag),
    ]
    assert main([*args, "--quiet"]) == 0
    assert "matches row" in capsys.readouterr().out
    assert any(bag.iterdir())


# ------------------------------------------------------------------ bad input


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (
            {"experiments": {"gravity": {"intensity": 1.0, "range": [0, 1]}}},
            "experiments.gravity: not an experiment",
        ),
        (
            {"experiments": {"force": {"intensity": 1.0, "range": [2, 1]}}},
            "experiments.force.range: needs lo < hi",
        ),
        (
            {"experiments": {"force": {"intensity": -1.0, "range": [0, 1]}}},
            "experiments.force.intensity: must be",
        ),
        (
            {"experiments": {"force": {"intensity": 1, "range": [0, 1], "colour": 1}}},
            "experiments.force.colour",
        ),
        (
            {"experiments": {"uncertainty": {"intensity": 0.5, "range": [0, 2]}}},
            "experiments.uncertainty.range",
        ),
        ({"controllers": ["pd", "nosuch"]}, "controllers[1]: nosuch"),
        ({"scenarios": ["nosuch-scenario"]}, "scenarios[0]: "),
        ({"trials": 0}, "trials: must be an integer >= 1"),
        ({"colour": "red"}, "colour: not a bench spec key"),
        ({"set": ["plant.vehicle.nosuch=1"]}, "plant.vehicle.nosuch"),
    ],
)
def test_bad_input_is_one_line_naming_the_file_and_key_and_writes_nothing(
    tmp_path: Path, capsys, change: dict, message: str
) -> None:
    data = {"experiments": {"force": {"intensity": 1.0, "range": [0.0, 10.0]}}, **change}
    path = _spec_file(tmp_path, **data)
    out = tmp_path / "out"
    assert main(["bench", "--spec", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(path) in err and message in err, err
    assert not out.exists()
    with pytest.raises(BenchError):
        load_bench_spec(path)


def test_an_unknown_suite_is_one_line(capsys, tmp_path: Path) -> None:
    assert main(["bench", "--suite", "nosuch", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "bench-nosuch.yaml" in err
    assert not (tmp_path / "o").exists()


# ------------------------------------------------------------------ any controller


@pytest.mark.slow
def test_a_users_file_controller_is_benched_and_its_source_recorded(tmp_path: Path) -> None:
    """A controller of one's own (examples/pid.py, by its file string) gets its cells like the shipped
    ones, on the single loop, and its cell directory records which code flew (quadsim rerun checks it)."""
    pid = str(Path(__file__).resolve().parents[3] / "examples" / "pid.py") + ":Pid"
    torque = {"torque": {"intensity": 0.1, "range": [0.0, 1.0]}}
    spec = load_bench_spec(
        _spec_file(
            tmp_path,
            controllers=["pd", pid],
            duration=1.0,
            when_to_fail={"trials": 2, "steps": 0},
            experiments=torque,
        )
    )
    doc = run_bench(spec)
    out = write_bench(doc, tmp_path / "out", figures=False)
    mine = [c for c in doc["cells"] if c["controller"] == pid]
    assert len(mine) == 1 and mine[0]["path"].startswith("single loop (controller.type")
    sweep = json.loads((out["cells"] / mine[0]["name"] / "sweep.json").read_text())
    assert sweep["controller_sources"][pid].startswith("sha256:")


# ------------------------------------------------------------------ interrupting and resuming


def _tiny(tmp_path: Path) -> Path:
    return _spec_file(
        tmp_path,
        duration=1.0,
        trials=2,
        when_to_fail={"trials": 2, "steps": 1},
        experiments={"force": {"intensity": 5.0, "range": [0.0, 400.0]}},
    )


@pytest.mark.slow
def test_a_cache_of_flown_plans_resumes_without_flying_them_again(tmp_path: Path) -> None:
    spec = load_bench_spec(_tiny(tmp_path))
    kept: dict[str, list] = {}
    first = run_bench(spec, on_evaluation=lambda key, rows: kept.setdefault(key, rows))
    again = run_bench(spec, cache=kept)
    assert again["_speed"]["rounds"] == 0 and first["_speed"]["rounds"] >= 2
    strip = lambda d: {k: v for k, v in d.items() if not k.startswith("_")}  # noqa: E731
    assert strip(again) == strip(first)


@pytest.mark.slow
def test_ctrl_c_keeps_the_finished_plans_and_the_same_command_resumes(
    tmp_path: Path, capsys, monkeypatch
) -> None:
    import quadsim.study.bench as bench

    real = bench.run_bench
    path, out = _tiny(tmp_path), tmp_path / "out"

    def interrupted(spec, **kw):
        def stop(key, rows):
            kw["on_evaluation"](key, rows)
            raise KeyboardInterrupt  # after the first complete plan

        return real(spec, **{**kw, "on_evaluation": stop})

    monkeypatch.setattr(bench, "run_bench", interrupted)
    assert main(["bench", "--spec", str(path), "--out", str(out), "--workers", "1", "--quiet"]) == 130
    err = capsys.readouterr().err
    assert "interrupted; 1 plans kept in" in err and "the same command resumes" in err
    assert (out / ".partial" / "plans.jsonl").exists() and not (out / "bench.json").exists()
    monkeypatch.setattr(bench, "run_bench", real)
    assert main(["bench", "--spec", str(path), "--out", str(out), "--workers", "1", "--quiet"]) == 0
    assert "resuming: 1 plans already flown" in capsys.readouterr().err
    assert (out / "bench.json").exists() and not (out / ".partial").exists()
