"""Monte Carlo speed: N runs of a scenario through `quadsim.study.sweep.run_sweep`, as `quadsim sweep`
flies them.

    .venv/bin/python benchmarks/run_sweep.py [--runs 1000] [--duration 20] [--workers 2] [--repeat 1]
                                             [--scenario paper-sim-feasible] [--json out/bench-sweep.json]

Each run is a sample of the scenario's uncertainty set (mass, inertia z, force-disturbance amplitude,
mean wind, seed): the batched path flies them in tasks of at most 512 vehicles
spread over the worker processes. The figure is the wall time of `run_sweep` (sampling, validation
and worker start-up included), with runs per second and vehicle-steps per second in its note; the
target (issues 5 and 7): 1000 x 20 s of paper-sim-feasible at 1 kHz in <= 60 s on this 2-core machine.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.figures import Figure, emit
from quadsim.study.sweep import SweepPlan, parse_vary, run_sweep

VARIES = (
    "plant.vehicle.mass*=uniform(0.8, 1.2)",
    "plant.vehicle.inertia[2]*=uniform(0.9, 1.0)",
    "environment.force.terms[2].amplitude=uniform(0.0, 3.5)",
    "environment.wind.mean+=normal(0.0, 0.5)",
)
TARGET_S = 60.0


def measure(
    *, runs: int = 1000, duration: float = 20.0, workers: int = 2, repeat: int = 1,
    scenario: str = "paper-sim-feasible",
) -> list[Figure]:  # fmt: skip
    """Wall time of the sweep (sampling and validation included), median of ``repeat``."""
    plan = SweepPlan(scenario, runs, tuple(parse_vary(v) for v in VARIES), duration=duration)
    walls, flying = [], []
    result = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        result = run_sweep(plan, workers=workers)
        walls.append(time.perf_counter() - t0)
        flying.append(result.wall_time)
    assert result is not None
    med = statistics.median(walls)
    steps = result.vehicle_steps
    full = runs == 1000 and duration == 20.0
    return [
        Figure(
            f"Monte Carlo: {runs} x {duration:g} s {scenario} at 1 kHz, {workers} workers",
            "s",
            tuple(walls),
            target=TARGET_S if full else None,
            higher_is_better=False,
            context_target=True,  # no anchor: reported, not judged (a wall time of a shared machine)
            note=f"{runs / med:.1f} runs/s, {steps / med:.3g} vehicle-steps/s; flying "
            f"{statistics.median(flying):.1f} s, the rest sampling and validating"
            + (f"; not batched: {result.unbatched}" if result.unbatched else ""),
        )
    ]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper-sim-feasible")
    ap.add_argument("--runs", type=int, default=1000)
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--json", type=Path)
    a = ap.parse_args()
    figures = measure(
        runs=a.runs, duration=a.duration, workers=a.workers, repeat=a.repeat, scenario=a.scenario
    )
    emit(figures, a.json)


if __name__ == "__main__":
    main()
