"""``quadsim bench``: its options (:func:`add_parser`) and the command (:func:`command`).

Bad input (spec, key, controller, intensity range, option) is one line naming the spec file and
key, exit 2, nothing written. Progress goes to stderr (runs done of the round's total, the plan
flying). Each plan's runs are appended to ``OUT/.partial/plans.jsonl`` as they complete; Ctrl-C
keeps them, and the same command resumes from them (the file goes once the bench is written).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import shutil
import sys
import time
from pathlib import Path
from typing import Any

__all__ = ["add_parser", "command"]

EXIT_OK, EXIT_USAGE, EXIT_INTERRUPTED = 0, 2, 130


def add_parser(sub: Any) -> None:
    """Add ``bench`` to the subcommands ``sub`` of the ``quadsim`` parser."""
    b = sub.add_parser(
        "bench",
        help="robustness benchmark: failure rates, when-to-fail and delay margin of controllers, one table",
    )
    b.add_argument(
        "controllers", nargs="*", metavar="CONTROLLER", help="controller strings (default: the suite's)"
    )
    g = b.add_mutually_exclusive_group()
    g.add_argument(
        "--suite", metavar="NAME", help="a shipped suite, studies/bench-NAME.yaml (default: quick)"
    )
    g.add_argument("--spec", metavar="FILE", help="a bench spec file (YAML; quadsim.study.bench)")
    b.add_argument("--out", metavar="DIR", help="output directory (default: out/bench/SUITE)")
    b.add_argument("--trials", type=int, metavar="N", help="trials per cell (default: the suite's)")
    b.add_argument(
        "--w2f-trials", type=int, metavar="N", help="trials per when-to-fail point (default: the suite's)"
    )
    b.add_argument("--w2f-steps", type=int, metavar="N", help="bisection steps (default: the suite's)")
    b.add_argument("--duration", type=float, metavar="S", help="override every scenario's duration")
    b.add_argument("--workers", type=int, metavar="W", help="local worker processes (default: the CPUs)")
    b.add_argument("--address", metavar="ADDR", help="Dask distributed scheduler, e.g. tcp://host:8786")
    b.add_argument("--no-figures", action="store_true", help="tables only")
    b.add_argument("--quiet", action="store_true", help="no progress line")


def _spec(args: argparse.Namespace):  # -> BenchSpec
    from quadsim.study.bench import BenchError, load_bench_spec, suite_path, validate_spec

    path = Path(args.spec) if args.spec else suite_path(args.suite or "quick")
    if not args.spec and not path.exists():
        raise BenchError(f"--suite {args.suite}: no such suite ({path} does not exist)")
    spec = load_bench_spec(path, validate=False)
    given: dict[str, Any] = {
        "controllers": tuple(args.controllers) or None,
        "trials": args.trials,
        "w2f_trials": args.w2f_trials,
        "w2f_steps": args.w2f_steps,
        "duration": args.duration,
    }
    for key in ("trials", "w2f_trials"):
        if given[key] is not None and given[key] < 1:
            raise BenchError(f"--{key.replace('_', '-')}: must be >= 1, got {given[key]}")
    if args.w2f_steps is not None and args.w2f_steps < 0:
        raise BenchError(f"--w2f-steps: must be >= 0, got {args.w2f_steps}")
    if args.duration is not None and not args.duration > 0:
        raise BenchError(f"--duration: must be > 0 s, got {args.duration}")
    spec = dataclasses.replace(spec, **{k: v for k, v in given.items() if v is not None})
    validate_spec(spec)
    return spec


def command(args: argparse.Namespace) -> int:
    """Run ``quadsim bench``."""
    from quadsim.sim.scenario import ScenarioError
    from quadsim.study.bench import BenchError, run_bench
    from quadsim.study.bench_files import bench_tables, write_bench
    from quadsim.study.sweep import SweepError, cpu_workers

    try:
        spec = _spec(args)
    except (BenchError, SweepError, ScenarioError) as exc:
        print(f"quadsim: {exc}", file=sys.stderr)
        return EXIT_USAGE
    if args.workers is not None and args.workers < 1:
        print(f"quadsim: --workers: must be >= 1, got {args.workers}", file=sys.stderr)
        return EXIT_USAGE
    out = Path(args.out or f"out/bench/{spec.suite}")
    partial = out / ".partial" / "plans.jsonl"
    cache: dict[str, list] = {}
    if partial.exists():
        for line in partial.read_text(encoding="utf-8").splitlines():
            try:
                item = json.loads(line)
                cache[item["key"]] = item["rows"]
            except (json.JSONDecodeError, KeyError, TypeError):
                continue  # a line cut by the interruption
        print(f"resuming: {len(cache)} plans already flown ({partial})", file=sys.stderr)
    show = not args.quiet and sys.stderr.isatty()

    def progress(info: dict) -> None:
        if show:
            line = f"\r [{info['round']}] {info['done']} of {info['total']} runs: {info['current']}"
            print(f"{line[:150]:150}", end="", file=sys.stderr, flush=True)

    def keep(key: str, rows: list) -> None:
        partial.parent.mkdir(parents=True, exist_ok=True)
        with partial.open("a", encoding="utf-8") as fh:
            fh.write(json.dumps({"key": key, "rows": rows}, allow_nan=True) + "\n")

    workers = args.workers if args.workers is not None else cpu_workers()
    t0 = time.perf_counter()
    try:
        doc = run_bench(
            spec, workers=workers, address=args.address, progress=progress, cache=cache, on_evaluation=keep
        )
    except KeyboardInterrupt:
        kept = sum(1 for _ in partial.open(encoding="utf-8")) if partial.exists() else 0
        print(
            f"\nquadsim: interrupted; {kept} plans kept in {partial}: the same command resumes from them",
            file=sys.stderr,
        )
        return EXIT_INTERRUPTED
    except SweepError as exc:
        print(f"\nquadsim: {exc}", file=sys.stderr)
        return EXIT_USAGE
    if show:
        print(file=sys.stderr)
    wall = time.perf_counter() - t0
    doc["_speed"].update(total_wall_time_s=wall, workers=workers, engine=args.address or "local")
    files = write_bench(doc, out, figures=not args.no_figures)
    shutil.rmtree(out / ".partial", ignore_errors=True)
    head, rows, _, _ = bench_tables(doc)
    print(f"bench {spec.suite} (version {spec.version}), {len(spec.controllers)} controllers:")
    for h, *cols in zip(head, *rows, strict=True):
        print(f"  {h}: " + " | ".join(cols))
    sp = doc["_speed"]
    rate = sp["vehicle_steps"] / sp["wall_time_s"] if sp["wall_time_s"] > 0 else float("inf")
    runs = sp["batched_runs"] + sp["single_runs"]
    print(
        f"{runs} runs ({sp['batched_runs']} batched, {sp['single_runs']} on the single loop) in "
        f"{wall:.1f} s: {rate:.3g} vehicle-steps/s"
    )
    print("wrote " + ", ".join(str(p) for p in files.values()))
    return EXIT_OK
