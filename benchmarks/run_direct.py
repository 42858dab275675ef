"""Direct-loop speed against RotorPy 3.0.0, in one invocation.

    .venv/bin/python benchmarks/run_direct.py [--repeat 3] [--no-anchor] [--no-bag] [--json out/bench.json]

Times `paper-sim` 20 s at 1 kHz (its envelope widened so that it steps all 20 s: as printed the
vehicle leaves the envelope at 8.3 s and the run stops there; the work per step is the same),
`paper-sim` as printed (per simulated second of the 8.3 s it flew), `paper-sim-feasible` (20 s)
and `hover` (10 s), each without a bag and, for paper-sim, with a bag written; then runs the
RotorPy anchor (SE3 controller, 1 m circle, 20 s at 1 ms) in its own venv
(benchmarks/setup_rotorpy.sh) and gives the ratio. Each figure is the median of --repeat runs,
with min and max, by wall clock; the note gives the median per CPU second of the timing thread
(no waiting for a core). Targets (issue 7): >= 30x real time and >= 75x RotorPy.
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

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from benchmarks.figures import Figure, emit  # noqa: E402
from quadsim.sim.flight import fly  # noqa: E402
from quadsim.sim.record import BagSink  # noqa: E402
from quadsim.sim.scenario import load_scenario  # noqa: E402

TARGET_RTF = 30.0
TARGET_X_ROTORPY = 75.0
WIDE_ENVELOPE = (
    "envelope.max_speed=1.0e+6",
    "envelope.max_body_rate=1.0e+6",
    "envelope.max_distance=1.0e+9",
)
"""Overrides that let the printed paper-sim step all 20 s (it leaves its envelope at 8.3 s)."""

CASES = (
    # (figure name, scenario, overrides, duration or None, with-bag case too, judged)
    ("direct paper-sim, 20 s at 1 kHz (envelope widened)", "paper-sim", WIDE_ENVELOPE, None, True, True),
    ("direct paper-sim as printed (8.3 s flown)", "paper-sim", (), None, False, False),
    ("direct paper-sim-feasible, 20 s at 1 kHz", "paper-sim-feasible", (), None, False, True),
    ("direct hover, 10 s at 1 kHz", "hover", (), None, False, False),
)


def time_run(name: str, overrides: tuple[str, ...] = (), duration: float | None = None, bag: bool = False):
    """(simulated s, wall s, CPU s of this thread) of one direct run."""
    sc = load_scenario(name, list(overrides), duration=duration)
    if not bag:
        t0, c0 = time.perf_counter(), time.thread_time()
        r = fly(sc)
        return r.end_time, time.perf_counter() - t0, time.thread_time() - c0
    with tempfile.TemporaryDirectory() as tmp:
        t0, c0 = time.perf_counter(), time.thread_time()
        with BagSink(Path(tmp) / "bag", sc) as sink:
            r = fly(sc, sink=sink)
        return r.end_time, time.perf_counter() - t0, time.thread_time() - c0


def anchor(repeat: int) -> dict | None:
    """RotorPy's figures (rotorpy_anchor.py's JSON line), or None (reason on stderr)."""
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
    if not lines:
        print(f"RotorPy anchor gave no result: {out.stderr.strip()[-300:]}", file=sys.stderr)
        return None
    return json.loads(lines[-1])


def measure(*, repeat: int = 3, with_anchor: bool = True, with_bag: bool = True) -> list[Figure]:
    """The direct-loop figures; each judged one carries the RotorPy anchor of this invocation."""
    rows = []
    for label, name, overrides, duration, bag_too, judged in CASES:
        for bag in (False, True) if (bag_too and with_bag) else (False,):
            rtfs, cpu_rtfs = [], []
            for _ in range(repeat):
                sim, wall, cpu = time_run(name, overrides, duration, bag)
                rtfs.append(sim / wall)
                cpu_rtfs.append(sim / cpu)
            rows.append((label + (", bag written" if bag else ""), rtfs, cpu_rtfs, judged and not bag))
    rp = anchor(repeat) if with_anchor else None
    rp_rtf = rp["rtf"] if rp else None
    figures = []
    for label, rtfs, cpu_rtfs, judged in rows:
        note = f"per CPU second of the loop thread: {statistics.median(cpu_rtfs):.1f}x"
        figures.append(
            Figure(
                label,
                "x real time",
                tuple(rtfs),
                target=TARGET_RTF if judged else None,
                anchor_name="RotorPy 3.0.0" if rp_rtf else None,
                anchor=rp_rtf,
                ratio_target=TARGET_X_ROTORPY if judged and rp_rtf else None,
                note=note,
                context_target=True,
            )
        )
    if rp:
        figures.append(
            Figure(
                "RotorPy 3.0.0 anchor (SE3, 1 m circle, 20 s at 1 ms)",
                "x real time",
                tuple(20.0 / w for w in rp["wall_s"]),
                note=f"CPU: {rp.get('rtf_cpu', float('nan')):.3f}x; its own venv (setup_rotorpy.sh)",
            )
        )
    return figures


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-anchor", action="store_true")
    ap.add_argument("--no-bag", action="store_true", help="skip the runs that write a bag")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    figures = measure(repeat=args.repeat, with_anchor=not args.no_anchor, with_bag=not args.no_bag)
    emit(figures, args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
