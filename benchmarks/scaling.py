"""How cost grows: real-time factor against inner-loop rate and flight duration, Monte Carlo wall time
against the number of runs, with the growth exponent of each series fitted from the data.

    .venv/bin/python benchmarks/scaling.py [--quick] [--repeat 3] [--out-dir out/bench]

All three sections fly ``paper-sim-feasible`` (it flies its whole 20 s; the printed ``paper-sim``
leaves its envelope at 8.3 s).

1. **Rate** (bench-rate.png): inner-loop rate R = 250, 500, 1000, 2000 Hz, i.e. ``dt = 1/R``,
   ``controller.attitude.rate = R`` and the measured state at R (it runs at the base step). The
   position loop and the sensors keep their rates in Hz where these divide the step; where one does
   not, it takes the slowest rate R/n not slower than its own (R at most), and the mocap latency the
   nearest whole number of steps: :func:`rate_overrides` says which key changed. The direct loop
   (``quadsim.sim.flight.fly``, timed as benchmarks/run_direct.py: wall clock and CPU of the timing
   thread around the call) flies 20 s, the node graph in ``single`` mode (benchmarks/run_graph.py
   ``_one``, recorded, RTF from its first to its last step) 10 s.
2. **Duration** (bench-duration.png): 10, 100, 1000 s through the direct loop, each run in a fresh
   subprocess that also reports its peak memory growth (peak RSS after the flight minus the resident
   set before it, with the high-water mark reset before the flight; VmHWM rather than ru_maxrss,
   which also counts the parent's RSS at fork: the FlightLog keeps the position-loop samples of the
   whole flight), and
   10, 100 s through the single-mode graph.
3. **Monte Carlo** (bench-montecarlo.png): 10, 100, 1000, 10000 runs of 20 s with 2 workers through
   ``quadsim.study.sweep.run_sweep`` with benchmarks/run_sweep.py's VARIES, timed as run_sweep.py does
   (sampling and validation included).

Each point is the median of ``repeat`` runs (min and max kept in the JSON), except the 1000 s flight
and the 10000-run sweep: one run each. For every series the exponent b of cost ~ x^b is fitted by
least squares on log-log and named ("flat (b = 0.01)", "linear (b = 1.02)"; within 0.1 of 0, 1 or
-1). The raw series, fits and sentences go to ``<out-dir>/bench-scaling.json``. ``--quick``: a smoke
version (250 and 2000 Hz, 1-5 s flights, 10 and 100 runs of 1 s, one run per point) that finishes in
well under a minute.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
if str(HERE.parent) not in sys.path:
    sys.path.insert(0, str(HERE.parent))  # `benchmarks.*` importable when run as a script

from benchmarks.figures import Figure, format_table  # noqa: E402
from benchmarks.run_sweep import VARIES  # noqa: E402
from quad_common.schedule import decimation  # noqa: E402
from quadsim.sim.flight import fly  # noqa: E402
from quadsim.sim.scenario import Scenario, load_scenario  # noqa: E402
from quadsim.study.sweep import SweepPlan, parse_vary, run_sweep  # noqa: E402

__all__ = ["fit_exponent", "growth_sentence", "main", "measure", "rate_overrides"]

SCENARIO = "paper-sim-feasible"
RATES_HZ = (250, 500, 1000, 2000)
DURATIONS_DIRECT_S = (10.0, 100.0, 1000.0)
DURATIONS_GRAPH_S = (10.0, 100.0)
MC_RUNS = (10, 100, 1000, 10000)
MC_WORKERS = 2
SINGLE_RUN_DURATION_S = 1000.0
"""Points at or beyond this duration (s) are flown once."""
SINGLE_RUN_RUNS = 10000
"""Sweeps of at least this many runs are flown once."""
GRAPH_RTF_MAX = 1000.0
"""A single-mode graph RTF above this is a broken measurement (its bare ceiling is ~4x at 1 kHz)."""
TOLERANCE = 0.1
"""|b - b0| within which a fitted exponent is called flat (0), linear (1) or inverse (-1)."""

_CHILD = r"""
import json, resource, sys, time
from quad_common.memory import peak_rss_mib
from quadsim.sim.flight import fly
from quadsim.sim.scenario import load_scenario


def hwm():  # peak RSS of this address space, bytes: VmHWM (ru_maxrss also counts the parent's at fork)
    return round(peak_rss_mib() * 2**20)


fly(load_scenario(sys.argv[1], duration=0.05))  # lazy imports and caches, as the in-process warm-up
sc = load_scenario(sys.argv[1], duration=float(sys.argv[2]))
try:  # reset the high-water mark to the current RSS (Linux >= 4.0): the peak is then the flight's
    with open("/proc/self/clear_refs", "w") as f:
        f.write("5")
    method = "VmHWM after the flight - RSS before it (high-water mark reset before the flight)"
except OSError:
    method = "peak RSS after - peak RSS before the flight (high-water mark not resettable: lower bound)"
with open("/proc/self/statm") as f:
    rss0 = int(f.read().split()[1]) * resource.getpagesize()
if method.startswith("peak"):
    rss0 = max(rss0, hwm())
t0, c0 = time.perf_counter(), time.thread_time()
r = fly(sc)
wall, cpu = time.perf_counter() - t0, time.thread_time() - c0
peak = hwm()
print(json.dumps({"sim_s": r.end_time, "steps": r.steps, "status": r.status.name, "wall_s": wall,
                  "cpu_s": cpu, "rss_before_b": rss0, "peak_rss_b": peak, "log_samples": len(r.log.t),
                  "memory_method": method}))
"""
"""One direct flight in a fresh interpreter: timing as run_direct.py, plus the peak memory growth."""


# -- fits ---------------------------------------------------------------------------------------


def fit_exponent(x: Sequence[float], y: Sequence[float]) -> float:
    """Least-squares slope b of log y = a + b log x (cost ~ x^b); needs two distinct x > 0, y > 0."""
    pts = [(math.log(a), math.log(b)) for a, b in zip(x, y, strict=True) if a > 0 and b > 0]
    if len({p[0] for p in pts}) < 2:
        return math.nan
    mx = statistics.fmean(p[0] for p in pts)
    my = statistics.fmean(p[1] for p in pts)
    sxx = sum((p[0] - mx) ** 2 for p in pts)
    return sum((p[0] - mx) * (p[1] - my) for p in pts) / sxx


def fit_line(x: Sequence[float], y: Sequence[float]) -> tuple[float, float]:
    """Least-squares (intercept, slope) of y = a + c x."""
    mx, my = statistics.fmean(x), statistics.fmean(y)
    sxx = sum((a - mx) ** 2 for a in x)
    c = sum((a - mx) * (b - my) for a, b in zip(x, y, strict=True)) / sxx if sxx > 0 else math.nan
    return my - c * mx, c


def growth_sentence(b: float, tolerance: float = TOLERANCE) -> str:
    """The growth a fitted exponent describes: ``"linear (b = 1.02)"``, ``"flat (b = 0.01)"``, ..."""
    if not math.isfinite(b):
        return "not fitted (fewer than two points)"
    if abs(b) <= tolerance:
        word = "flat"
    elif abs(b - 1.0) <= tolerance:
        word = "linear"
    elif abs(b + 1.0) <= tolerance:
        word = "inversely proportional"
    elif 0.0 < b < 1.0:
        word = "sublinear"
    elif b > 1.0:
        word = "superlinear"
    elif -1.0 < b < 0.0:
        word = "falling, slower than 1/x"
    else:
        word = "falling, faster than 1/x"
    return f"{word} (b = {b:.2f})"


# -- scenarios ----------------------------------------------------------------------------------


def _divides(rate_hz: float, dt: float) -> bool:
    try:
        decimation(rate_hz, dt)
    except ValueError:
        return False
    return True


def rate_overrides(rate_hz: float, name: str = SCENARIO) -> tuple[list[str], dict[str, str]]:
    """``--set`` overrides that run scenario ``name`` with its inner loop at ``rate_hz`` (Hz).

    dt = 1/rate_hz s, ``controller.attitude.rate`` = rate_hz, and the measured state at rate_hz
    where it ran at the base step. The position loop and every enabled sensor keep their rate (Hz)
    where it divides the new step, else take R/n with the largest n for which R/n is not slower than
    their rate (n >= 1); the mocap latency (s), if not a whole number of steps, takes the nearest.
    Returns (overrides, the keys changed beyond dt and the two rates: key -> ``"old -> new"``).
    """
    base = load_scenario(name)
    dt = 1.0 / rate_hz
    over: dict[str, float] = {"dt": dt, "controller.attitude.rate": float(rate_hz)}
    s = base.sensors
    hz_keys = {"controller.position.rate": base.controller.position.rate}
    for sensor in ("imu", "baro", "gps", "mocap"):
        p = getattr(s, sensor)
        if p.enabled:
            hz_keys[f"sensors.{sensor}.rate_hz"] = p.rate_hz
    if s.measured.enabled and s.measured.rate_hz is not None:
        if decimation(s.measured.rate_hz, base.dt, "sensors.measured.rate_hz") == 1:
            over["sensors.measured.rate_hz"] = float(rate_hz)  # tied to the base step
        else:
            hz_keys["sensors.measured.rate_hz"] = s.measured.rate_hz
    changed: dict[str, str] = {}
    for key, hz in hz_keys.items():
        if not _divides(hz, dt):
            n = max(1, math.floor(rate_hz / hz * (1.0 + 1e-9)))
            over[key] = rate_hz / n
            changed[key] = f"{hz:.6g} -> {rate_hz / n:.6g} Hz"
    if s.mocap.enabled:
        steps = s.mocap.latency / dt
        if abs(steps - round(steps)) > 1e-9 * max(1.0, steps):
            over["sensors.mocap.latency"] = round(steps) * dt
            changed["sensors.mocap.latency"] = f"{s.mocap.latency:g} -> {round(steps) * dt:g} s"
    return [f"{k}={v!r}" for k, v in over.items()], changed


def _rate_scenario(rate_hz: float, duration: float) -> tuple[Scenario, dict[str, str]]:
    overrides, changed = rate_overrides(rate_hz)
    sc = load_scenario(SCENARIO, overrides, duration=duration)
    sc.rates()  # raises ParameterError naming the key if a rate does not divide (load checks it too)
    return sc, changed


# -- timed runs ---------------------------------------------------------------------------------


def _direct(sc: Scenario) -> dict[str, Any]:
    """One direct flight timed as run_direct.py: wall clock and CPU of this thread around ``fly``."""
    t0, c0 = time.perf_counter(), time.thread_time()
    r = fly(sc)
    wall, cpu = time.perf_counter() - t0, time.thread_time() - c0
    return {"sim_s": r.end_time, "steps": r.steps, "status": r.status.name, "wall_s": wall, "cpu_s": cpu}


def _direct_child(duration: float) -> dict[str, Any]:
    """One direct flight of ``duration`` s in a fresh interpreter, with its peak memory growth."""
    proc = subprocess.run(
        [sys.executable, "-c", _CHILD, SCENARIO, repr(duration)],
        capture_output=True,
        text=True,
        check=False,
    )
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("{")]
    if proc.returncode != 0 or not lines:
        raise RuntimeError(f"direct child ({duration:g} s) failed: {proc.stderr.strip()[-500:]}")
    out = json.loads(lines[-1])
    out["rss_growth_mib"] = (out["peak_rss_b"] - out["rss_before_b"]) / 2**20
    return out


def _graph(sc: Scenario) -> dict[str, Any]:
    """One single-mode graph flight (recorded), as run_graph.py's ``_one``."""
    from benchmarks.run_graph import _one

    rtf, wall, total = _one(sc, "single", False)
    if not (0.0 < rtf <= GRAPH_RTF_MAX):
        raise RuntimeError(
            f"single-mode graph: run.real_time_factor {rtf:.3g} (wall_time {wall:.3g} s, whole run "
            f"{total:.3g} s) is not a plausible measurement: the launcher's wall_time looks wrong"
        )
    return {"rtf": rtf, "wall_s": wall, "total_s": total, "sim_s": rtf * wall}


def _sweep(runs: int, duration: float) -> dict[str, Any]:
    """One Monte Carlo sweep timed as run_sweep.py (sampling and validation included)."""
    plan = SweepPlan(SCENARIO, runs, tuple(parse_vary(v) for v in VARIES), duration=duration)
    t0 = time.perf_counter()
    result = run_sweep(plan, workers=MC_WORKERS)
    wall = time.perf_counter() - t0
    return {
        "wall_s": wall,
        "flying_s": result.wall_time,
        "vehicle_steps": result.vehicle_steps,
        "failed": sum(bool(r["failed"]) for r in result.rows),
        "unbatched": dict(result.unbatched),
    }


def _stats(samples: Sequence[float]) -> dict[str, Any]:
    return {
        "samples": list(samples),
        "median": statistics.median(samples),
        "min": min(samples),
        "max": max(samples),
    }


def _point(x: float, runs: list[dict[str, Any]], metrics: dict[str, Callable[[dict], float]]) -> dict:
    """A series point: x, the raw runs and, per metric, its samples with median, min and max."""
    return {"x": x, "n": len(runs), "runs": runs} | {
        k: _stats([f(r) for r in runs]) for k, f in metrics.items()
    }


def _us_per_step(key: str) -> Callable[[dict], float]:
    return lambda r: r[key] / r["steps"] * 1e6


def _rtf(key: str) -> Callable[[dict], float]:
    return lambda r: r["sim_s"] / r[key]


_DIRECT_METRICS = {
    "rtf": _rtf("wall_s"),
    "rtf_cpu": _rtf("cpu_s"),
    "us_per_step": _us_per_step("wall_s"),
    "us_per_step_cpu": _us_per_step("cpu_s"),
}


def _graph_metrics(dt: float) -> dict[str, Callable[[dict], float]]:
    return {"rtf": lambda r: r["rtf"], "us_per_step": lambda r: dt / r["rtf"] * 1e6}


def _load() -> list[float]:
    return [round(v, 2) for v in os.getloadavg()]


def _log(msg: str) -> None:
    print(f"[scaling] {msg}", file=sys.stderr, flush=True)


# -- sections -----------------------------------------------------------------------------------


def _rate_section(rates: Sequence[int], d_direct: float, d_graph: float, repeat: int) -> dict[str, Any]:
    sec: dict[str, Any] = {
        "x_unit": "Hz",
        "durations_s": {"direct": d_direct, "graph_single": d_graph},
        "load_before": _load(),
        "changed_keys": {},
        "direct": [],
        "graph_single": [],
    }
    fly(load_scenario(SCENARIO, duration=0.2))  # warm-up: lazy imports and caches, not timed
    for rate in rates:
        sc, changed = _rate_scenario(rate, d_direct)
        sec["changed_keys"][str(rate)] = changed
        runs = [_direct(sc) for _ in range(repeat)]
        sec["direct"].append(_point(rate, runs, _DIRECT_METRICS))
        _log(f"rate {rate} Hz direct: RTF {sec['direct'][-1]['rtf']['median']:.1f}")
        gsc, _ = _rate_scenario(rate, d_graph)
        gruns = [_graph(gsc) for _ in range(repeat)]
        sec["graph_single"].append(_point(rate, gruns, _graph_metrics(gsc.dt)))
        _log(f"rate {rate} Hz graph single: RTF {sec['graph_single'][-1]['rtf']['median']:.2f}")
    sec["load_after"] = _load()
    return sec


def _duration_section(d_direct: Sequence[float], d_graph: Sequence[float], repeat: int) -> dict[str, Any]:
    sec: dict[str, Any] = {"x_unit": "s", "load_before": _load(), "direct": [], "graph_single": []}
    for d in d_direct:
        n = 1 if d >= SINGLE_RUN_DURATION_S else repeat
        runs = [_direct_child(d) for _ in range(n)]
        metrics = _DIRECT_METRICS | {"rss_growth_mib": lambda r: r["rss_growth_mib"]}
        sec["direct"].append(_point(d, runs, metrics))
        _log(
            f"duration {d:g} s direct: RTF {sec['direct'][-1]['rtf']['median']:.1f}, "
            f"memory +{sec['direct'][-1]['rss_growth_mib']['median']:.1f} MiB"
        )
    for d in d_graph:
        sc = load_scenario(SCENARIO, duration=d)
        n = 1 if d >= SINGLE_RUN_DURATION_S else repeat
        runs = [_graph(sc) for _ in range(n)]
        sec["graph_single"].append(_point(d, runs, _graph_metrics(sc.dt)))
        _log(f"duration {d:g} s graph single: RTF {sec['graph_single'][-1]['rtf']['median']:.2f}")
    sec["load_after"] = _load()
    return sec


def _mc_section(runs_list: Sequence[int], duration: float, repeat: int) -> dict[str, Any]:
    sec: dict[str, Any] = {
        "x_unit": "runs",
        "duration_s": duration,
        "workers": MC_WORKERS,
        "varies": list(VARIES),
        "load_before": _load(),
        "sweep": [],
    }
    for n in runs_list:
        k = 1 if n >= SINGLE_RUN_RUNS else repeat
        runs = [_sweep(n, duration) for _ in range(k)]
        metrics = {
            "wall_s": lambda r: r["wall_s"],
            "runs_per_s": lambda r, n=n: n / r["wall_s"],
            "s_per_1000_runs": lambda r, n=n: r["wall_s"] * 1000.0 / n,
        }
        sec["sweep"].append(_point(n, runs, metrics))
        _log(f"MC {n} runs: wall {sec['sweep'][-1]['wall_s']['median']:.1f} s")
    sec["load_after"] = _load()
    return sec


def _series(points: list[dict], metric: str) -> tuple[list[float], list[float]]:
    return [p["x"] for p in points], [p[metric]["median"] for p in points]


def _fits(raw: dict[str, Any]) -> dict[str, Any]:
    """Fitted exponents, the MC start-up intercept and the growth sentences, from the medians."""
    fits: dict[str, Any] = {}
    for sec_name, sec in (("rate", raw["rate"]), ("duration", raw["duration"])):
        for path in ("direct", "graph_single"):
            for metric in ("us_per_step", "us_per_step_cpu", "rtf", "rtf_cpu", "rss_growth_mib"):
                pts = sec[path]
                if metric not in pts[0]:
                    continue
                b = fit_exponent(*_series(pts, metric))
                fits[f"{sec_name}/{path}/{metric}"] = {"b": b, "sentence": growth_sentence(b)}
    mc = raw["montecarlo"]["sweep"]
    x, wall = _series(mc, "wall_s")
    b_all = fit_exponent(x, wall)
    fits["montecarlo/wall_s"] = {"b": b_all, "sentence": growth_sentence(b_all)}
    big = mc[-2:] if len(mc) >= 3 else mc
    b_big = fit_exponent(*_series(big, "wall_s"))
    fits["montecarlo/wall_s/large_n"] = {
        "b": b_big,
        "sentence": growth_sentence(b_big),
        "runs": [p["x"] for p in big],
    }
    a, c = fit_line(x, wall)
    fits["montecarlo/wall_s/line"] = {"startup_s": a, "s_per_run": c}
    return fits


def _sentences(raw: dict[str, Any]) -> list[str]:
    f = raw["fits"]
    rate = raw["rate"]
    dur = raw["duration"]
    r_lo, r_hi = rate["direct"][0]["x"], rate["direct"][-1]["x"]
    d_lo, d_hi = dur["direct"][0]["x"], dur["direct"][-1]["x"]
    mc = raw["montecarlo"]["sweep"]
    line = f["montecarlo/wall_s/line"]
    big = f["montecarlo/wall_s/large_n"]["runs"]

    def s(key: str) -> str:
        return f[key]["sentence"]

    out = [
        f"rate {r_lo:g}-{r_hi:g} Hz: direct us/step {s('rate/direct/us_per_step')} by wall, "
        f"{s('rate/direct/us_per_step_cpu')} by thread CPU, RTF {s('rate/direct/rtf')}; "
        f"graph single us/step {s('rate/graph_single/us_per_step')}, RTF {s('rate/graph_single/rtf')}",
        f"duration {d_lo:g}-{d_hi:g} s: direct us/step {s('duration/direct/us_per_step')} by wall, "
        f"{s('duration/direct/us_per_step_cpu')} by thread CPU, peak memory growth "
        f"{s('duration/direct/rss_growth_mib')}; graph single us/step "
        f"{s('duration/graph_single/us_per_step')}",
        f"Monte Carlo {mc[0]['x']:g}-{mc[-1]['x']:g} runs: wall {s('montecarlo/wall_s')} over all N, "
        f"{s('montecarlo/wall_s/large_n')} over N = {big[0]:g}-{big[-1]:g}; "
        f"wall = {line['startup_s']:.1f} s {'-' if line['s_per_run'] < 0 else '+'} "
        f"{abs(line['s_per_run']) * 1000:.1f} s per 1000 runs (least squares on all N)",
    ]
    return out


# -- plots --------------------------------------------------------------------------------------


def _plot_line(ax: Any, points: list[dict], metric: str, label: str, style: str = "o-") -> None:
    x = [p["x"] for p in points]
    med = [p[metric]["median"] for p in points]
    lo = [m - p[metric]["min"] for m, p in zip(med, points, strict=True)]
    hi = [p[metric]["max"] - m for m, p in zip(med, points, strict=True)]
    ax.errorbar(x, med, yerr=[lo, hi], fmt=style, capsize=3, label=label)


def _style(ax: Any, xs: Sequence[float], xlabel: str, ylabel: str, *, ylog: bool = True) -> None:
    """Log x with a tick at each point, log y ticks at 1, 2, 5 x 10^k, plain labels, grid, legend."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    plain = FuncFormatter(lambda v, _: f"{v:g}")
    ax.set_xscale("log")
    ax.set_xticks(list(xs))
    ax.xaxis.set_major_formatter(plain)
    ax.xaxis.set_minor_formatter(NullFormatter())
    if ylog:
        ax.set_yscale("log")
        ax.yaxis.set_major_locator(LogLocator(base=10.0, subs=(1.0, 2.0, 5.0)))
        ax.yaxis.set_major_formatter(plain)
        lo, hi = ax.get_ylim()
        ax.yaxis.set_minor_formatter(plain if hi / lo < 2.5 else NullFormatter())
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)


def _paths_plot(ax: Any, sec: dict, sec_name: str, metric: str, f: dict, what: dict[str, str]) -> None:
    """The direct loop (wall and thread CPU) and the single-mode graph (wall) of one section."""
    cpu = "rtf_cpu" if metric == "rtf" else "us_per_step_cpu"
    b = f[f"{sec_name}/direct/{metric}"]["b"]
    _plot_line(ax, sec["direct"], metric, f"direct loop{what['direct']}, wall (b = {b:.2f})")
    b = f[f"{sec_name}/direct/{cpu}"]["b"]
    _plot_line(ax, sec["direct"], cpu, f"direct loop, thread CPU (b = {b:.2f})", "s--")
    b = f[f"{sec_name}/graph_single/{metric}"]["b"]
    _plot_line(ax, sec["graph_single"], metric, f"node graph single{what['graph']}, wall (b = {b:.2f})", "^-")


def _plots(raw: dict[str, Any], out_dir: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    f = raw["fits"]
    paths = []
    rate, dur, mc = raw["rate"], raw["duration"], raw["montecarlo"]
    rtf_label, step_label = "real-time factor (simulated s / wall s)", "cost per simulated step (us)"

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.4))
    what = {
        "direct": f", {rate['durations_s']['direct']:g} s",
        "graph": f", {rate['durations_s']['graph_single']:g} s",
    }
    for ax, metric, ylabel in zip(axes, ("rtf", "us_per_step"), (rtf_label, step_label), strict=True):
        _paths_plot(ax, rate, "rate", metric, f, what)
        _style(ax, [p["x"] for p in rate["direct"]], "inner-loop rate (Hz), dt = 1/rate", ylabel)
    axes[0].set_title(f"{SCENARIO}: real-time factor against inner-loop rate")
    axes[1].set_title("cost per simulated step against inner-loop rate")
    fig.tight_layout()
    paths.append(out_dir / "bench-rate.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    fig, axes = plt.subplots(1, 3, figsize=(16, 4.4))
    for ax, metric, ylabel in zip(axes[:2], ("rtf", "us_per_step"), (rtf_label, step_label), strict=True):
        _paths_plot(ax, dur, "duration", metric, f, {"direct": "", "graph": ""})
        _style(ax, [p["x"] for p in dur["direct"]], "flight duration (simulated s)", ylabel)
    b = f["duration/direct/rss_growth_mib"]["b"]
    _plot_line(axes[2], dur["direct"], "rss_growth_mib", f"direct loop, fresh process (b = {b:.2f})")
    xs = [p["x"] for p in dur["direct"]]
    _style(
        axes[2], xs, "flight duration (simulated s)", "peak memory growth during the flight (MiB)", ylog=False
    )
    axes[0].set_title(f"{SCENARIO} at 1 kHz: real-time factor against duration")
    axes[1].set_title("cost per simulated step against duration")
    axes[2].set_title("direct loop: peak RSS growth (FlightLog)")
    fig.tight_layout()
    paths.append(out_dir / "bench-duration.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.4))
    label = f"run_sweep, {mc['workers']} workers, {mc['duration_s']:g} s runs"
    b = f["montecarlo/wall_s"]["b"]
    _plot_line(axes[0], mc["sweep"], "wall_s", f"{label} (b = {b:.2f})")
    line = f["montecarlo/wall_s/line"]
    xs = [p["x"] for p in mc["sweep"]]
    grid = [xs[0] * (xs[-1] / xs[0]) ** (i / 50) for i in range(51)]
    fit = [line["startup_s"] + line["s_per_run"] * x for x in grid]
    axes[0].plot(
        [x for x, y in zip(grid, fit, strict=True) if y > 0],
        [y for y in fit if y > 0],
        ":",
        color="grey",
        label=f"least squares: {line['startup_s']:.1f} s + {line['s_per_run'] * 1e3:.1f} s per 1000 runs",
    )
    b = fit_exponent(*_series(mc["sweep"], "runs_per_s"))
    _plot_line(axes[1], mc["sweep"], "runs_per_s", f"{label} (b = {b:.2f})")
    _style(axes[0], xs, "number of runs", "wall time (s), sampling and validation included")
    _style(axes[1], xs, "number of runs", "runs per wall second (1/s)")
    axes[0].set_title(f"Monte Carlo of {SCENARIO}: wall time")
    axes[1].set_title("Monte Carlo throughput")
    fig.tight_layout()
    paths.append(out_dir / "bench-montecarlo.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    return paths


# -- the API ------------------------------------------------------------------------------------


def _fig(name: str, unit: str, point: dict, metric: str, note: str = "") -> Figure:
    return Figure(name, unit, tuple(point[metric]["samples"]), note=note)


def _headlines(raw: dict[str, Any]) -> list[Figure]:
    f = raw["fits"]
    rate, dur, mc = raw["rate"], raw["duration"], raw["montecarlo"]
    rd, rg = rate["direct"], rate["graph_single"]
    changed = {r: c for r, c in rate["changed_keys"].items() if c}
    changed_note = "; ".join(
        f"{r} Hz: " + ", ".join(f"{k} {v}" for k, v in c.items()) for r, c in changed.items()
    )
    figs = [
        _fig(
            f"direct us/step at {rd[-1]['x']:g} Hz ({rate['durations_s']['direct']:g} s)",
            "us",
            rd[-1],
            "us_per_step",
            f"thread CPU {rd[-1]['us_per_step_cpu']['median']:.1f} us; per-step cost against rate "
            f"{f['rate/direct/us_per_step']['sentence']} by wall, "
            f"{f['rate/direct/us_per_step_cpu']['sentence']} by CPU",
        ),
        _fig(
            f"direct us/step at {rd[0]['x']:g} Hz ({rate['durations_s']['direct']:g} s)",
            "us",
            rd[0],
            "us_per_step",
            f"thread CPU {rd[0]['us_per_step_cpu']['median']:.1f} us; keys changed to stay valid: "
            + (changed_note or "none"),
        ),
        _fig(
            f"graph single us/step at {rg[-1]['x']:g} Hz ({rate['durations_s']['graph_single']:g} s)",
            "us",
            rg[-1],
            "us_per_step",
            f"per-step cost against rate {f['rate/graph_single/us_per_step']['sentence']}",
        ),
        _fig(f"graph single us/step at {rg[0]['x']:g} Hz", "us", rg[0], "us_per_step"),
        _fig(
            f"direct us/step, {dur['direct'][-1]['x']:g} s flight",
            "us",
            dur["direct"][-1],
            "us_per_step",
            f"thread CPU {dur['direct'][-1]['us_per_step_cpu']['median']:.1f} us; against duration "
            f"{f['duration/direct/us_per_step']['sentence']} by wall, "
            f"{f['duration/direct/us_per_step_cpu']['sentence']} by CPU"
            + ("; one run" if dur["direct"][-1]["n"] == 1 else ""),
        ),
        _fig(
            f"direct peak memory growth, {dur['direct'][-1]['x']:g} s flight",
            "MiB",
            dur["direct"][-1],
            "rss_growth_mib",
            f"FlightLog grows with duration: {f['duration/direct/rss_growth_mib']['sentence']} "
            "(peak RSS of a fresh process minus RSS before the flight)",
        ),
        _fig(
            f"graph single us/step, {dur['graph_single'][-1]['x']:g} s flight",
            "us",
            dur["graph_single"][-1],
            "us_per_step",
            f"against duration {f['duration/graph_single/us_per_step']['sentence']}",
        ),
        _fig(
            f"MC s per 1000 runs at {mc['sweep'][-1]['x']:g} runs",
            "s",
            mc["sweep"][-1],
            "s_per_1000_runs",
            f"wall against runs {f['montecarlo/wall_s']['sentence']} over all N, "
            f"{f['montecarlo/wall_s/large_n']['sentence']} at large N; fixed start-up "
            f"{f['montecarlo/wall_s/line']['startup_s']:.1f} s"
            + ("; one run" if mc["sweep"][-1]["n"] == 1 else ""),
        ),
        _fig(f"MC s per 1000 runs at {mc['sweep'][0]['x']:g} runs", "s", mc["sweep"][0], "s_per_1000_runs"),
    ]
    return figs


def measure(*, out_dir: Path, quick: bool = False, repeat: int = 3) -> tuple[list[Figure], dict]:
    """Measure the three scaling series, write bench-rate.png, bench-duration.png, bench-montecarlo.png
    and bench-scaling.json (the raw series) into ``out_dir``; return the headline figures and the raw
    series. ``quick``: a smoke version well under a minute (one run per point). Each point is the
    median of ``repeat`` runs (the 1000 s flight and the 10000-run sweep: one run)."""
    if repeat < 1:
        raise ValueError(f"repeat must be >= 1, got {repeat}")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if quick:
        cfg = {
            "rates": (250, 2000),
            "rate_direct_s": 2.0,
            "rate_graph_s": 1.0,
            "dur_direct": (1.0, 5.0),
            "dur_graph": (1.0, 2.0),
            "mc_runs": (10, 100),
            "mc_s": 1.0,
        }
        repeat = 1
    else:
        cfg = {
            "rates": RATES_HZ,
            "rate_direct_s": 20.0,
            "rate_graph_s": 10.0,
            "dur_direct": DURATIONS_DIRECT_S,
            "dur_graph": DURATIONS_GRAPH_S,
            "mc_runs": MC_RUNS,
            "mc_s": 20.0,
        }
    t0 = time.perf_counter()
    raw: dict[str, Any] = {
        "scenario": SCENARIO,
        "quick": quick,
        "repeat": repeat,
        "cpus": os.cpu_count(),
        "python": sys.version.split()[0],
    }
    raw["rate"] = _rate_section(cfg["rates"], cfg["rate_direct_s"], cfg["rate_graph_s"], repeat)
    raw["duration"] = _duration_section(cfg["dur_direct"], cfg["dur_graph"], repeat)
    raw["montecarlo"] = _mc_section(cfg["mc_runs"], cfg["mc_s"], repeat)
    raw["elapsed_s"] = time.perf_counter() - t0
    raw["fits"] = _fits(raw)
    raw["sentences"] = _sentences(raw)
    raw["pngs"] = [str(p) for p in _plots(raw, out_dir)]
    (out_dir / "bench-scaling.json").write_text(json.dumps(raw, indent=1) + "\n")
    return _headlines(raw), raw


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smoke version, well under a minute")
    ap.add_argument("--repeat", type=int, default=3, help="runs per point (median; min-max kept)")
    ap.add_argument("--out-dir", type=Path, default=Path("out/bench"), help="PNGs and bench-scaling.json")
    a = ap.parse_args(argv)
    figures, raw = measure(out_dir=a.out_dir, quick=a.quick, repeat=a.repeat)
    print(format_table(figures))
    print("\ngrowth:")
    for s in raw["sentences"]:
        print(f"  {s}")
    print(f"\n{raw['elapsed_s']:.0f} s; wrote {', '.join(raw['pngs'])}, {a.out_dir / 'bench-scaling.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
