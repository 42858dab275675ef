"""Every benchmark of the project in one invocation, as one table (``benchmarks/run`` calls this).

    benchmarks/run [--quick] [--repeat N] [--only SECTION ...] [--skip SECTION ...]
                   [--out out/bench] [--figures-dir DIR] [--no-anchor]

Sections, in this order (each a module of this folder with a ``measure`` function):

- ``direct``   (run_direct.py)   the direct loop beside RotorPy 3.0.0 (its own venv);
- ``graph``    (run_graph.py)    the node graph, processes (telemetry every step and at 100 Hz) and
  single, beside the bare rclpy graph;
- ``startup``  (run_startup.py)  from ``quadsim run --mode processes`` to the first step, beside
  five bare rclpy processes starting and discovering each other;
- ``sweep``    (run_sweep.py)    Monte Carlo, 1000 x 20 s of paper-sim-feasible;
- ``recorder`` (run_recorder.py) the recorder's zero-loss message rate, bag bytes per simulated s,
  its memory on a 20 s against a 200 s flight;
- ``codec``    (cdr_codec.py)    the hand-made CDR codec and trim beside rclpy's and rosbags';
- ``bag``      (bag_writer.py)   the bag writer on mcap's record writer beside the hand-made one it
  replaced, on the same messages: alone, in the direct loop, in the recorder process;
- ``memory``   (run_memory.py)   peak resident memory of every node and of the launcher;
- ``scaling``  (scaling.py)      how cost grows with the inner-loop rate, the duration and the
  number of Monte Carlo runs (PNG plots);
- ``live``     (run_live.py)     the live view: processes-mode speed with one Foxglove client
  connected against none (and served with none), and the CPU the view and its client add;
- ``bench``    (run_bench.py)    the robustness benchmark's ``paper`` suite (200 trials per cell):
  its wall time, its vehicle-steps per second beside one direct loop's steps per second.

Prints each section's table when it is done and, at the end, all figures in one table (figure,
our median with min-max, target, the anchor measured in this invocation, the ratio, met: speed
figures are judged by their ratio to the anchor, their absolute targets shown as context); writes
``OUT/bench.json`` (the figures, their samples, the machine, the commit) and ``OUT/bench.md``
(the table in Markdown, for benchmarks/README.md). Exit code 0 when every
section ran and every target was met, 1 otherwise (the table says which). ``--quick`` is a smoke
run (short flights, one repeat, no RotorPy): its figures are not the targets' conditions.
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import time
import traceback
from collections.abc import Callable
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))

from benchmarks.figures import Figure, format_markdown, format_table, to_json  # noqa: E402

SECTIONS = (
    "direct",
    "graph",
    "startup",
    "sweep",
    "recorder",
    "codec",
    "bag",
    "memory",
    "scaling",
    "live",
    "controller",
    "bench",
)


def _section(name: str, args: argparse.Namespace) -> Callable[[], list[Figure]]:
    """The call that measures section ``name`` with this invocation's settings."""
    quick, repeat = args.quick, args.repeat
    if name == "direct":
        from benchmarks import run_direct

        return lambda: run_direct.measure(repeat=repeat, with_anchor=not (quick or args.no_anchor))
    if name == "graph":
        from benchmarks import run_graph

        return lambda: run_graph.measure(repeat=repeat, duration=2.0 if quick else None)
    if name == "startup":
        from benchmarks import run_startup

        return lambda: run_startup.measure(repeat=repeat)
    if name == "sweep":
        from benchmarks import run_sweep

        if quick:
            return lambda: run_sweep.measure(runs=40, duration=2.0, repeat=1)
        return lambda: run_sweep.measure(repeat=repeat)
    if name == "recorder":
        from benchmarks import run_recorder

        return lambda: run_recorder.measure(quick=quick, repeat=repeat, memory_repeat=1)
    if name == "codec":
        from benchmarks import cdr_codec

        return lambda: cdr_codec.measure(quick=quick, repeat=repeat)
    if name == "bag":
        from benchmarks import bag_writer

        return lambda: bag_writer.measure(quick=quick, repeat=repeat)
    if name == "memory":
        from benchmarks import run_memory

        # The recorder's 20 s against 200 s comparison is the recorder section's (run_recorder).
        return lambda: run_memory.measure(duration=2.0 if quick else 20.0, long=None)
    if name == "scaling":
        from benchmarks import scaling

        return lambda: scaling.measure(out_dir=args.figures_dir, quick=quick, repeat=repeat)[0]
    if name == "live":
        from benchmarks import run_live

        return lambda: run_live.measure(repeat=repeat, duration=2.0 if quick else None)
    if name == "controller":
        from benchmarks import run_controller

        return lambda: run_controller.measure(repeat=repeat, calls=20_000 if quick else 200_000)
    if name == "bench":
        from benchmarks import run_bench

        if quick:
            return lambda: run_bench.measure(suite="quick", trials=2, w2f_trials=2, duration=3.0)
        return lambda: run_bench.measure(suite="paper", trials=200)
    raise ValueError(f"unknown section {name!r}; choose from {', '.join(SECTIONS)}")


def _machine() -> dict[str, object]:
    cpu = ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        git = ["git", "-C", str(ROOT)]
        commit = subprocess.run(
            [*git, "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=False
        ).stdout.strip()
        dirty = bool(
            subprocess.run(
                [*git, "status", "--porcelain", "--untracked-files=no"],
                capture_output=True,
                text=True,
                check=False,
            ).stdout.strip()
        )
    except OSError:
        commit, dirty = "", False
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "commit": commit + ("+changes" if dirty else ""),
        "date": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="benchmarks/run", description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smoke run: short flights, one repeat, no RotorPy")
    ap.add_argument("--repeat", type=int, default=None, help="runs per figure (default 3; --quick: 1)")
    ap.add_argument("--only", nargs="+", choices=SECTIONS, metavar="SECTION", help=", ".join(SECTIONS))
    ap.add_argument("--skip", nargs="+", choices=SECTIONS, metavar="SECTION", default=[])
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "bench", help="where bench.json goes")
    ap.add_argument("--figures-dir", type=Path, default=None, help="where the PNG plots go (default: --out)")
    ap.add_argument("--no-anchor", action="store_true", help="skip RotorPy (its figure and ratio)")
    args = ap.parse_args(argv)
    if args.repeat is None:
        args.repeat = 1 if args.quick else 3
    if args.repeat < 1:
        ap.error(f"--repeat must be >= 1, got {args.repeat}")
    if args.figures_dir is None:
        args.figures_dir = args.out
    chosen = [s for s in (args.only or SECTIONS) if s not in args.skip]
    machine = _machine()
    load0 = os.getloadavg()[0]
    print(
        f"benchmarks: {', '.join(chosen)}{' (quick)' if args.quick else ''}, "
        f"{args.repeat} run(s) per figure; {machine['cpu']}, {machine['cores']} cores, load {load0:.2f}",
        flush=True,
    )
    figures: list[Figure] = []
    failed: dict[str, str] = {}
    timings: dict[str, float] = {}
    for name in chosen:
        print(f"\n== {name}", flush=True)
        t0 = time.monotonic()
        try:
            got = _section(name, args)()
        except Exception as exc:  # a broken section is reported; the others still run
            traceback.print_exc()
            failed[name] = f"{type(exc).__name__}: {exc}"
            continue
        finally:
            timings[name] = time.monotonic() - t0
        print(format_table(got), flush=True)
        print(f"({name}: {timings[name]:.0f} s)", flush=True)
        figures.extend(got)
    load1 = os.getloadavg()[0]
    print("\n== all figures\n" + format_table(figures))
    for name, why in failed.items():
        print(f"section {name} FAILED: {why}")
    missed = [f.name for f in figures if f.met is False]
    print(
        f"\n{len(figures)} figures, {sum(f.met is True for f in figures)} targets met, {len(missed)} missed"
        f"{', ' + str(len(failed)) + ' sections failed' if failed else ''}; load {load0:.2f} -> {load1:.2f}; "
        f"{sum(timings.values()) / 60:.1f} min"
    )
    out = args.out / "bench.json"
    to_json(
        figures,
        out,
        machine=machine,
        quick=args.quick,
        repeat=args.repeat,
        sections=chosen,
        failed=failed,
        seconds=timings,
        loadavg=[load0, load1],
    )
    (args.out / "bench.md").write_text(format_markdown(figures) + "\n")
    print(f"written: {out}, {args.out / 'bench.md'}")
    return 1 if failed or missed else 0


if __name__ == "__main__":
    sys.exit(main())
