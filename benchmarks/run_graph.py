"""Node-graph speed: `paper-sim` with recording in processes and single mode, beside the bare
rclpy ceiling (the same graph whose callbacks do no work, benchmarks/bare_graph.py), measured in
the same invocation.

    .venv/bin/python benchmarks/run_graph.py [--scenario paper-sim] [--duration S] [--repeat 3]
                                             [--json out/bench-graph.json]

Real-time factor = simulated seconds / wall seconds from the first to the last step (start-up
and shutdown excluded; they are printed apart). Targets (issue 3): processes >= 1.0, single >= 2.0.
Each figure is the median of --repeat runs, with min and max.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))  # `benchmarks.bare_graph` importable by the node processes

from benchmarks.bare_graph import BARE_MODULES, CLASSES  # noqa: E402
from quadsim.launch import run_graph  # noqa: E402
from quadsim.record import open_bag  # noqa: E402
from quadsim.scenario import load_scenario  # noqa: E402

TARGETS = {"processes": 1.0, "single": 2.0}


def _one(scenario, mode: str, bare: bool) -> tuple[float, float, float]:
    """(real-time factor, wall s of the run, total wall s incl. start-up and shutdown)."""
    import os

    if bare:
        os.environ["PYTHONPATH"] = os.pathsep.join([str(HERE.parent), os.environ.get("PYTHONPATH", "")])
    with tempfile.TemporaryDirectory() as tmp:
        writer = open_bag(Path(tmp) / "bag", scenario, mode=mode)
        t0 = time.monotonic()
        try:
            run = run_graph(
                scenario,
                writer,
                mode=mode,
                modules=BARE_MODULES if bare else None,
                classes=CLASSES if bare else None,
            )
        finally:
            writer.close()
        total = time.monotonic() - t0
    if run.exit_code != 0:
        raise RuntimeError(f"{mode}{' bare' if bare else ''}: {run.status} {run.reason}")
    return run.real_time_factor, run.wall_time, total


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", default="paper-sim")
    ap.add_argument("--duration", type=float, default=None, help="simulated s (default: the scenario's)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    overrides = []
    if args.scenario == "paper-sim":
        # The printed study leaves its envelope at 8.3 s; the graph benchmark needs the full 20 s of
        # stepping, so its envelope check is widened (the work per step is the same).
        overrides = [
            "envelope.max_speed=1.0e+6",
            "envelope.max_body_rate=1.0e+6",
            "envelope.max_distance=1.0e+9",
        ]
    scenario = load_scenario(args.scenario, overrides, duration=args.duration)
    rows = []
    for mode in ("processes", "single"):
        for bare in (False, True):
            figs = [_one(scenario, mode, bare) for _ in range(args.repeat)]
            rtf = [f[0] for f in figs]
            rows.append(
                {
                    "figure": f"{mode}{' bare ceiling' if bare else ''}",
                    "rtf_median": statistics.median(rtf),
                    "rtf_min": min(rtf),
                    "rtf_max": max(rtf),
                    "overhead_s": statistics.median(f[2] - f[1] for f in figs),
                }
            )
    rate = 1 / scenario.dt
    print(f"{scenario.name}, {scenario.duration:g} s at {rate:g} Hz, recorded, {args.repeat} runs each")
    head = f"{'figure':26} {'RTF median':>10} {'min':>6} {'max':>6} {'target':>7} {'of ceiling':>10}"
    print(f"{head} {'start+stop s':>12}")
    for mode in ("processes", "single"):
        real = next(r for r in rows if r["figure"] == mode)
        bare = next(r for r in rows if r["figure"] == f"{mode} bare ceiling")
        real["ratio_to_ceiling"] = real["rtf_median"] / bare["rtf_median"]
        for r in (real, bare):
            target = f"{TARGETS[mode]:.1f}" if r is real else "-"
            ratio = f"{r['ratio_to_ceiling']:.2f}" if r is real else "-"
            figs = f"{r['rtf_median']:10.2f} {r['rtf_min']:6.2f} {r['rtf_max']:6.2f}"
            print(f"{r['figure']:26} {figs} {target:>7} {ratio:>10} {r['overhead_s']:12.1f}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
