"""The robustness benchmark's table (a row per controller and scenario) from bench directories.

    .venv/bin/python scripts/bench_table.py out/bench/paper [out/bench/paper-rotorpy ...] \\
        [--write docs/results.md]

Prints the table of ``bench.md`` (quadsim.study.bench_files.bench_tables: per experiment the
failure rate at its intensity with its Wilson 95 % interval and the when-to-fail bracket; the delay
family's column is the delay margin); several directories of one suite (the same experiments,
other controllers) give one table, their rows in order. ``--write FILE`` replaces the table's rows
in FILE (found by its header row, scripts/doctables.py).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from doctables import separator, write_tables

from quadsim.study.bench_files import bench_tables


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("benches", type=Path, nargs="+", help="directories written by quadsim bench")
    ap.add_argument("--write", type=Path, metavar="FILE", help="replace the table's rows in FILE")
    a = ap.parse_args()
    header, lines, notes = None, [], []
    for d in a.benches:
        doc = json.loads((d / "bench.json").read_text(encoding="utf-8"))
        head, rows, _, _ = bench_tables(doc)
        h = "| " + " | ".join(head) + " |"
        if header is not None and h != header:
            raise SystemExit(f"{d}: another suite's table ({h} against {header})")
        header = h
        lines += ["| " + " | ".join(r) + " |" for r in rows]
        speed = d / "speed.json"
        if speed.exists():
            sp = json.loads(speed.read_text(encoding="utf-8"))
            wall = sp.get("total_wall_time_s", sp["wall_time_s"])
            notes.append(
                f"{d}: {doc['spec']['trials']} trials per cell; {sp['batched_runs']} runs batched, "
                f"{sp['single_runs']} on the single loop, {wall:.0f} s"
            )
    assert header is not None
    print(header)
    print(separator(header))
    print("\n".join(lines))
    print()
    print("\n".join(notes), "(wall times of a shared machine, not speed figures)")
    if a.write:
        write_tables(a.write, [(header, lines)])


if __name__ == "__main__":
    main()
