"""Robustness benchmark speed: a suite through `quadsim.study.bench.run_bench`, as `quadsim bench`
flies it, beside one direct loop (`quadsim.sim.flight.fly`) of the suite's first scenario, same run.

    .venv/bin/python benchmarks/run_bench.py [--suite paper] [--trials 200] [--workers 2]
                                             [--duration S] [--json out/bench-bench.json]

Figures: the suite's wall time (the goal for `paper` with 200 trials per cell and the four shipped
controllers: under 15 minutes on this 2-core machine, shown as context, not judged: a shared
machine's wall time) and its vehicle-steps per second against the direct loop's steps per second
(the anchor: how much the batched path and the workers gain over flying every run alone).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.figures import Figure, emit
from quadsim.sim.flight import fly
from quadsim.sim.scenario import load_scenario
from quadsim.study.bench import load_bench_spec, run_bench, suite_path

GOAL_S = 15 * 60.0


def measure(
    *, suite: str = "paper", trials: int | None = 200, workers: int = 2, duration: float | None = None,
    w2f_trials: int | None = None,
) -> list[Figure]:  # fmt: skip
    """Wall time and vehicle-steps per second of the suite, and the direct loop's steps per second."""
    spec = load_bench_spec(suite_path(suite), validate=False)
    given = {"trials": trials, "duration": duration, "w2f_trials": w2f_trials}
    spec = dataclasses.replace(spec, **{k: v for k, v in given.items() if v is not None})
    sc = load_scenario(
        spec.scenarios[0], list(spec.overrides), controller=spec.controllers[0], duration=duration
    )
    fly(sc)  # warm: imports and first calls out of the figure
    t0 = time.perf_counter()
    one = fly(sc)
    anchor = one.steps / (time.perf_counter() - t0)
    t0 = time.perf_counter()
    doc = run_bench(spec, workers=workers)
    wall = time.perf_counter() - t0
    sp = doc["_speed"]
    rate = sp["vehicle_steps"] / wall
    what = f"bench {suite}: {len(spec.controllers)} controllers, {spec.trials} trials/cell, {workers} workers"
    note = (
        f"{sp['batched_runs']} runs batched, {sp['single_runs']} on the single loop, {sp['rounds']} rounds; "
        f"anchor: one direct loop of {sc.name} with {spec.controllers[0]}"
    )
    goal = GOAL_S if suite == "paper" and trials == 200 else None
    return [
        Figure(f"{what}: wall time", "s", (wall,), target=goal, higher_is_better=False, context_target=True,
               note=note),
        Figure(f"{what}: vehicle-steps per second", "steps/s", (rate,), anchor_name="one direct loop",
               anchor=anchor, note=note),
    ]  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--suite", default="paper")
    ap.add_argument("--trials", type=int, default=200)
    ap.add_argument("--w2f-trials", type=int)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--duration", type=float)
    ap.add_argument("--json", type=Path)
    a = ap.parse_args()
    emit(
        measure(
            suite=a.suite, trials=a.trials, workers=a.workers, duration=a.duration, w2f_trials=a.w2f_trials
        ),
        a.json,
    )


if __name__ == "__main__":
    main()
