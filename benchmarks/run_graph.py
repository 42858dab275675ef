"""Node-graph speed: `paper-sim` with recording in processes and single mode, beside the bare
rclpy ceiling (the same graph whose callbacks do no work, benchmarks/bare_graph.py), measured in
the same invocation.

    .venv/bin/python benchmarks/run_graph.py [--scenario paper-sim] [--duration S] [--repeat 3]
                                             [--json out/bench-graph.json]

Real-time factor = simulated seconds / wall seconds from the first to the last step (start-up
and shutdown excluded; they are given apart). Targets (issues 3 and 7): processes >= 1.0,
single >= 2.0. Each figure is the median of --repeat runs, with min and max; real and bare runs
alternate, so both see the same load.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))  # `benchmarks.bare_graph` importable by the node processes

from benchmarks.bare_graph import BARE_MODULES, CLASSES  # noqa: E402
from benchmarks.figures import Figure, emit  # noqa: E402
from benchmarks.run_direct import WIDE_ENVELOPE  # noqa: E402
from quadsim.graph.launch import run_graph  # noqa: E402
from quadsim.sim.record import open_bag  # noqa: E402
from quadsim.sim.scenario import load_scenario  # noqa: E402

TARGETS = {"processes": 1.0, "single": 2.0}
"""Issues 3 and 7's absolute real-time factors: context only (the machine moves 2.5-3x day to day)."""
RATIO_TARGETS = {"processes": 0.85, "single": 0.70}
"""RTF / the bare graph's RTF of the same invocation, at least: what the targets above were
against the bare ceiling measured with them (processes 0.90-0.91, single 0.75-0.79, 2026-12-13)."""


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


def scenario_for(name: str = "paper-sim", duration: float | None = None):
    """The benchmark's scenario: ``paper-sim`` with its envelope widened (the printed study leaves
    it at 8.3 s; the graph benchmark needs the full 20 s of stepping; the work per step is the
    same)."""
    overrides = list(WIDE_ENVELOPE) if name == "paper-sim" else []
    return load_scenario(name, overrides, duration=duration)


TELEMETRY_HZ = 100.0
"""The reduced telemetry rate processes mode is also measured at (``--telemetry-rate``)."""


def measure(*, repeat: int = 3, scenario: str = "paper-sim", duration: float | None = None) -> list[Figure]:
    """RTF of each mode beside its bare ceiling, runs alternating real and bare; processes mode
    both with the telemetry at every step (the default) and at TELEMETRY_HZ."""
    import dataclasses

    sc = scenario_for(scenario, duration)
    reduced = dataclasses.replace(sc, telemetry_rate=TELEMETRY_HZ)
    label = f"{sc.name}, {sc.duration:g} s at {1 / sc.dt:g} Hz, recorded"
    figures = []
    for mode, scen, what in (
        ("processes", sc, ""),
        ("processes", reduced, f", telemetry at {TELEMETRY_HZ:g} Hz"),
        ("single", sc, ""),
    ):
        real, bare, overhead = [], [], []
        for _ in range(repeat):
            rtf, wall, total = _one(scen, mode, False)
            real.append(rtf)
            overhead.append(total - wall)
            bare.append(_one(sc, mode, True)[0])
        figures.append(
            Figure(
                f"graph {mode}: {label}{what}",
                "x real time",
                tuple(real),
                target=TARGETS[mode],
                anchor_name="bare rclpy graph",
                anchor=statistics.median(bare),
                ratio_target=RATIO_TARGETS[mode],
                context_target=True,
                note=f"bare ceiling {min(bare):.2f}-{max(bare):.2f}; start-up and shutdown "
                f"{statistics.median(overhead):.1f} s, not counted",
            )
        )
    return figures


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", default="paper-sim")
    ap.add_argument("--duration", type=float, default=None, help="simulated s (default: the scenario's)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    figures = measure(repeat=args.repeat, scenario=args.scenario, duration=args.duration)
    emit(figures, args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
