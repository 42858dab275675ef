"""Monte Carlo speed: N runs of a scenario through `quadsim.sweep.run_sweep`, as `quadsim sweep` flies them.

    .venv/bin/python benchmarks/run_sweep.py [--runs 1000] [--duration 20] [--workers 2] [--repeat 1]
                                             [--scenario paper-sim-feasible] [--json out/bench-sweep.json]

Each run is a sample of the scenario's uncertainty set (mass, inertia z, force-disturbance amplitude,
mean wind, seed): the batched path flies them in tasks of at most 512 vehicles
spread over the worker processes. Prints wall time (sampling and validation excluded; worker start-up
included), runs per second, vehicle-steps per second, and the target (issue 5: 1000 x 20 s of
paper-sim-feasible at 1 kHz in <= 60 s on this 2-core machine).
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

from quadsim.sweep import SweepPlan, parse_vary, run_sweep

VARIES = (
    "plant.vehicle.mass*=uniform(0.8, 1.2)",
    "plant.vehicle.inertia[2]*=uniform(0.9, 1.0)",
    "environment.force.terms[2].amplitude=uniform(0.0, 3.5)",
    "environment.wind.mean+=normal(0.0, 0.5)",
)
TARGET_S = 60.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper-sim-feasible")
    ap.add_argument("--runs", type=int, default=1000)
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--json", type=Path)
    a = ap.parse_args()
    plan = SweepPlan(a.scenario, a.runs, tuple(parse_vary(v) for v in VARIES), duration=a.duration)
    walls = []
    result = None
    for _ in range(a.repeat):
        t0 = time.perf_counter()
        result = run_sweep(plan, workers=a.workers)
        walls.append(time.perf_counter() - t0)
    assert result is not None
    med = statistics.median(walls)
    steps = result.vehicle_steps
    failed = sum(bool(r["failed"]) for r in result.rows)
    print(f"{a.runs} runs of {a.scenario}, {a.duration:g} s each at dt = 1 ms, {a.workers} workers")
    print(f"  wall (incl. sampling)  median {med:.2f} s (min {min(walls):.2f}, max {max(walls):.2f})")
    print(f"  flying                  {result.wall_time:.2f} s")
    print(f"  runs per second         {a.runs / med:.1f}")
    print(f"  vehicle-steps per s     {steps / med:.3g}  ({steps} steps)")
    print(f"  failed runs             {failed}")
    if result.unbatched:
        print(f"  not batched             {result.unbatched}")
    scaled = med * (1000 / a.runs) * (20.0 / a.duration)
    print(f"  target                  1000 x 20 s in <= {TARGET_S:g} s: this rate gives {scaled:.1f} s "
          f"({'met' if scaled <= TARGET_S else 'MISSED'})")  # fmt: skip
    if a.json:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps({
            "runs": a.runs, "duration": a.duration, "workers": a.workers, "walls_s": walls,
            "median_s": med, "runs_per_s": a.runs / med, "vehicle_steps_per_s": steps / med,
            "target_s": TARGET_S, "scaled_1000x20s_s": scaled,
        }, indent=1))  # fmt: skip


if __name__ == "__main__":
    main()
