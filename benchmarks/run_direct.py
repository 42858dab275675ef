"""Direct-loop speed against RotorPy 3.0.0, in one invocation.

    .venv/bin/python benchmarks/run_direct.py [--repeat 3] [--no-anchor] [--no-bag] [--json out/bench.json]

Times `paper-sim` (the printed study: it stops early, where the vehicle leaves the envelope, so
its figure is per simulated second of what it flew), `paper-sim-feasible` (20 s at 1 kHz, the
full-length figure) and `hover`, each without a bag and with a bag written; then runs the RotorPy
anchor (SE3 controller, 1 m circle, 20 s at 1 ms) in its own venv (benchmarks/setup_rotorpy.sh)
and prints the ratio. Each figure is the median of --repeat runs, with min and max, by wall clock;
"CPU RTF" is the median per CPU second of the timing thread (no waiting for a core, no other threads).
Targets (issue 2): >= 30x real time, >= 75x RotorPy.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from quadsim.flight import fly
from quadsim.record import BagSink
from quadsim.scenario import load_scenario

HERE = Path(__file__).resolve().parent


def _time_run(name: str, bag: bool) -> tuple[float, float, float]:
    """(simulated s, wall s, CPU s of this thread) of one direct run."""
    sc = load_scenario(name)
    if not bag:
        t0, c0 = time.perf_counter(), time.thread_time()
        r = fly(sc)
        return r.end_time, time.perf_counter() - t0, time.thread_time() - c0
    with tempfile.TemporaryDirectory() as tmp:
        t0, c0 = time.perf_counter(), time.thread_time()
        with BagSink(Path(tmp) / "bag", sc) as sink:
            r = fly(sc, sink=sink)
        return r.end_time, time.perf_counter() - t0, time.thread_time() - c0


def _anchor(repeat: int) -> dict | None:
    setup = HERE / "setup_rotorpy.sh"
    proc = subprocess.run(["bash", str(setup)], capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        print(f"RotorPy anchor unavailable: {proc.stderr.strip()[-300:]}", file=sys.stderr)
        return None
    py = proc.stdout.strip().splitlines()[-1]
    out = subprocess.run(
        [py, str(HERE / "rotorpy_anchor.py"), "--repeat", str(repeat)],
        capture_output=True,
        text=True,
        check=False,
    )
    lines = [ln for ln in out.stdout.splitlines() if ln.startswith("{")]
    return json.loads(lines[-1]) if lines else None


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-anchor", action="store_true")
    ap.add_argument("--no-bag", action="store_true", help="skip the runs that write a bag")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    rows = []
    for name in ("paper-sim", "paper-sim-feasible", "hover"):
        for bag in (False,) if args.no_bag else (False, True):
            rtfs, cpu_rtfs, sim = [], [], 0.0
            for _ in range(args.repeat):
                sim, wall, cpu = _time_run(name, bag)
                rtfs.append(sim / wall)
                cpu_rtfs.append(sim / cpu)
            rows.append(
                {
                    "figure": f"{name} {'with bag' if bag else 'no bag'}",
                    "sim_s": sim,
                    "rtf_median": statistics.median(rtfs),
                    "rtf_min": min(rtfs),
                    "rtf_max": max(rtfs),
                    "rtf_cpu_median": statistics.median(cpu_rtfs),
                }
            )
    anchor = None if args.no_anchor else _anchor(args.repeat)
    print(
        f"{'figure':32} {'sim s':>7} {'RTF med':>8} {'min':>7} {'max':>7} {'CPU RTF':>8} {'target':>7} "
        f"{'x RotorPy':>10}"
    )
    for row in rows:
        ratio = row["rtf_median"] / anchor["rtf"] if anchor else float("nan")
        row["x_rotorpy"] = ratio
        target = "30" if "no bag" in row["figure"] else "-"
        print(
            f"{row['figure']:32} {row['sim_s']:7.2f} {row['rtf_median']:8.2f} {row['rtf_min']:7.2f} "
            f"{row['rtf_max']:7.2f} {row['rtf_cpu_median']:8.2f} {target:>7} {ratio:10.1f}"
        )
    if anchor:
        print(
            f"RotorPy 3.0.0 anchor: RTF {anchor['rtf']:.3f} "
            f"(median wall {anchor['median_wall_s']:.1f} s for 20 s)"
        )
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"rows": rows, "anchor": anchor}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
