"""The robustness benchmark's table (a row per controller and scenario) from a bench directory.

    .venv/bin/python scripts/bench_table.py out/bench/paper [--write docs/results.md]

Prints the table of ``bench.md`` (quadsim.study.bench_files.bench_tables: per experiment the
failure rate at its intensity with its Wilson 95 % interval and the when-to-fail bracket; the delay
family's column is the delay margin), then its notes. ``--write FILE`` replaces the table's rows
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
    ap.add_argument("bench", type=Path, help="directory written by quadsim bench")
    ap.add_argument("--write", type=Path, metavar="FILE", help="replace the table's rows in FILE")
    a = ap.parse_args()
    doc = json.loads((a.bench / "bench.json").read_text(encoding="utf-8"))
    head, rows, _, _ = bench_tables(doc)
    header = "| " + " | ".join(head) + " |"
    lines = ["| " + " | ".join(r) + " |" for r in rows]
    print(header)
    print(separator(header))
    print("\n".join(lines))
    speed = a.bench / "speed.json"
    if speed.exists():
        sp = json.loads(speed.read_text(encoding="utf-8"))
        print(
            f"\n{sp['batched_runs']} runs batched, {sp['single_runs']} on the single loop, "
            f"{sp.get('total_wall_time_s', sp['wall_time_s']):.0f} s (wall, not a speed figure)"
        )
    if a.write:
        write_tables(a.write, [(header, lines)])


if __name__ == "__main__":
    main()
