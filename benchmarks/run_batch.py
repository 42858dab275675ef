"""Batched flight speed: N perturbed vehicles of a scenario stepped together (quadsim.sim.batch).

    .venv/bin/python benchmarks/run_batch.py [--quick] [--sizes 1 10 100 500 1000] [--duration S]
                                             [--workers 2] [--runs 1000] [--profile N] [--json out.json]
                                             [--scenario paper-sim-feasible]

For each N: the wall time of ``fly_batch`` on N perturbed samples (set-up, stepping and building the
N logs; the samples are made beforehand), runs/s, vehicle-steps/s, the cost of one step of the whole
batch and of one vehicle-step; then ``fly()`` on one vehicle for the ratio; then the sweep's case:
--runs runs cut into --workers batches, one per worker process (the lead's target: 1000 runs of 20 s
in <= 60 s with 2 workers). Samples come from quadsim.study.sweep's sampler (VARIES): the mass,
inertia z, a force amplitude, the wind, a gain; seed + run index. --quick: 2 s runs, N up to
500. --profile N: the cProfile top of one batch of N. --scenario another shipped scenario (e.g.
``outdoor-wind``: GPS, barometer, IMU and Dryden turbulence): its mass, inertia z and seed vary.
Wall-clock figures drop when other jobs share the 2 cores.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import json
import pstats
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from quadsim.sim.batch import fly_batch
from quadsim.sim.flight import fly
from quadsim.sim.scenario import Scenario
from quadsim.study.summary import summarize
from quadsim.study.sweep import SweepPlan, parse_vary

NAME = "paper-sim-feasible"


VARIES = (
    "plant.vehicle.mass*=uniform(0.8, 1.2)",
    "plant.vehicle.inertia[2]*=uniform(0.9, 1.0)",
    "environment.force.terms[2].amplitude=uniform(0.0, 3.5)",
    "environment.wind.mean+=normal(0.0, 1.0)",
    "controller.position.kp*=uniform(0.8, 1.2)",
)
"""The perturbations of paper-sim-feasible, as `quadsim sweep --vary` specs (seed + run index per run)."""
OTHER_VARIES = VARIES[:2]
"""Those of any other scenario: the mass and inertia z."""
_scenario = NAME


def samples(n: int, duration: float, seed: int = 0) -> list[Scenario]:
    """n perturbed copies of the scenario lasting ``duration`` s (the sweep's sampler)."""
    varies = VARIES if _scenario == NAME else OTHER_VARIES
    plan = SweepPlan(_scenario, n, tuple(parse_vary(v) for v in varies), duration=duration, seed=seed)
    return plan.scenarios()


def _row(label: str, runs: int, steps: int, wall: float) -> dict:
    return {
        "case": label,
        "runs": runs,
        "steps": steps,
        "wall_s": wall,
        "runs_per_s": runs / wall,
        "vehicle_steps_per_s": runs * steps / wall,
        "us_per_step": wall / steps * 1e6,
        "us_per_vehicle_step": wall / (runs * steps) * 1e6,
    }


def _worker(scs: list[Scenario]) -> list[float]:
    """One worker's batch; returns the position RMSE of each run (small to send back)."""
    return [float(np.linalg.norm(summarize(r).position_rmse)) for r in fly_batch(scs)]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="2 s runs, N up to 500")
    ap.add_argument("--sizes", type=int, nargs="+")
    ap.add_argument("--duration", type=float)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--runs", type=int, default=1000, help="runs of the multi-process case (0: skip)")
    ap.add_argument("--profile", type=int, metavar="N", help="print the cProfile top of one batch of N")
    ap.add_argument("--json", type=Path)
    ap.add_argument("--scenario", default=NAME, help="a shipped scenario (default %(default)s)")
    args = ap.parse_args()
    global _scenario
    _scenario = args.scenario
    duration = args.duration if args.duration is not None else (2.0 if args.quick else 20.0)
    sizes = args.sizes or ([1, 10, 100, 500] if args.quick else [1, 10, 100, 500, 1000])
    rows = []

    if args.profile:
        scs = samples(args.profile, duration)
        prof = cProfile.Profile()
        prof.enable()
        fly_batch(scs)
        prof.disable()
        buf = io.StringIO()
        pstats.Stats(prof, stream=buf).sort_stats("tottime").print_stats(15)
        print(buf.getvalue())

    (one,) = samples(1, duration, seed=99)
    t0 = time.perf_counter()
    r = fly(one)
    fly_row = _row("fly(), 1 vehicle", 1, r.steps, time.perf_counter() - t0)
    for n in sizes:
        scs = samples(n, duration)
        t0 = time.perf_counter()
        results = fly_batch(scs)
        wall = time.perf_counter() - t0
        steps = max(res.steps for res in results)
        rows.append(_row(f"fly_batch, N = {n}", n, steps, wall))
    rows.append(fly_row)
    if args.runs:
        scs = samples(args.runs, duration, seed=1)
        w = max(1, args.workers)
        size = -(-len(scs) // w)
        chunks = [scs[i : i + size] for i in range(0, len(scs), size)]
        t0 = time.perf_counter()
        with ProcessPoolExecutor(max_workers=w) as pool:
            rmse = [x for part in pool.map(_worker, chunks) for x in part]
        wall = time.perf_counter() - t0
        assert len(rmse) == len(scs)
        rows.append(_row(f"{args.runs} runs, {w} workers", args.runs, round(duration / one.dt), wall))

    print(f"{_scenario}, {duration:g} s at dt = 1 ms per run ({round(duration / one.dt)} steps)")
    head = f"{'case':24} {'wall s':>8} {'runs/s':>9} {'veh-steps/s':>12} {'us/step':>9} {'us/veh-step':>12}"
    print(head)
    for row in rows:
        print(
            f"{row['case']:24} {row['wall_s']:8.2f} {row['runs_per_s']:9.2f} "
            f"{row['vehicle_steps_per_s']:12.4g} {row['us_per_step']:9.1f} {row['us_per_vehicle_step']:12.3f}"
        )
    per_fly = fly_row["us_per_vehicle_step"]
    for row in rows:
        if row["case"].startswith("fly_batch") or "workers" in row["case"]:
            print(f"  {row['case']:24} {per_fly / row['us_per_vehicle_step']:6.1f}x fly() per vehicle-step")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
