"""The Monte Carlo table of docs/results.md from sweep directories (one per controller).

    .venv/bin/python scripts/montecarlo_table.py out/mc-adaptive out/mc-adaptive_integral out/mc-pd \\
        'out/mc-old-adaptive=adaptive, before' ... [--write docs/results.md]

Per sweep (``DIR`` or ``DIR=LABEL``; the label defaults to the sweep's controller): the failure rate
with its Wilson 95 % interval, the position RMSE after the transient (median and 95th percentile),
failures among the lighter (< 4.5 kg) and heavier (> 5.5 kg) plants and in a strong mean updraft
(z wind > 2.5 m/s, one standard deviation above the scenario's 2 m/s), the median steady altitude
error and mixer-saturated share after the transient. The sweeps' wall
times follow the table, apart: on a shared machine they are not speed figures (benchmarks/ has
the Monte Carlo one). ``--write FILE`` replaces the table's rows in FILE (scripts/doctables.py).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from doctables import separator, write_tables

from quadsim.study.sweep import failure_rate
from quadsim.study.sweep_files import load_sweep

HEADER = (
    "| controller | failed (95 % CI) | position RMSE after 5 s, p50 / p95 (m) | lighter plant (< 4.5 kg) "
    "failed | heavier (> 5.5 kg) failed | updraft > 2.5 m/s failed | steady e_z p50 (m) "
    "| mixer saturated after 5 s, p50 (%) |"
)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sweeps", nargs="+", metavar="DIR[=LABEL]")
    ap.add_argument("--write", type=Path, metavar="FILE", help="replace the table's rows in FILE")
    a = ap.parse_args()
    print(HEADER)
    print(separator(HEADER))
    rows, walls = [], []
    for arg in a.sweeps:
        path, _, label = arg.partition("=")
        d = Path(path)
        _, samples, table = load_sweep(d)
        summary = json.loads((d / "summary.json").read_text())
        failed = np.array([r["failed"] == "True" for r in table])
        mass = np.array([float(s["plant.vehicle.mass"]) for s in samples])
        updraft = np.array([float(s["environment.wind.mean"][2]) for s in samples]) > 2.5
        rmse = np.array([float(r["rmse_after"]) for r in table])
        ez = np.array([float(r["steady_error_z"]) for r in table])
        sat = np.array([float(r["saturation_after"]) for r in table])
        fr = failure_rate(int(failed.sum()), failed.size)
        light, heavy = mass < 4.5, mass > 5.5
        p50, p95 = np.nanpercentile(rmse, [50, 95])
        rows.append(
            f"| {label or summary['controller']} | {100 * fr['rate']:.1f} % "
            f"({100 * fr['low']:.1f}-{100 * fr['high']:.1f}) "
            f"| {p50:.2f} / {p95:.2f} | {int(failed[light].sum())} of {int(light.sum())} "
            f"| {int(failed[heavy].sum())} of {int(heavy.sum())} "
            f"| {int(failed[updraft].sum())} of {int(updraft.sum())} | {np.nanmedian(ez):+.3f} "
            f"| {100 * np.nanmedian(sat):.1f} |"
        )
        walls.append(f"{label or summary['controller']} {summary['wall_time_s']:.1f} s")
        print(rows[-1], flush=True)
    print()
    print("flying time (wall, not a speed figure):", ", ".join(walls))
    if a.write:
        write_tables(a.write, [(HEADER, rows)])


if __name__ == "__main__":
    main()
