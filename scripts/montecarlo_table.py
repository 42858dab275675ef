"""The README's Monte Carlo table from sweep directories (one per controller).

    .venv/bin/python scripts/montecarlo_table.py out/mc-adaptive out/mc-adaptive_integral out/mc-pd

Per sweep: the failure rate with its Wilson 95 % interval, the position RMSE after the transient
(median and 95th percentile), failures among the lighter (< 4.5 kg) and heavier (> 5.5 kg) plants,
the median steady altitude error and mixer-saturated share after the transient, and the wall time.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from quadsim.study.sweep import failure_rate
from quadsim.study.sweep_files import load_sweep


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sweeps", type=Path, nargs="+")
    a = ap.parse_args()
    print(
        "| controller | failed (95 % CI) | position RMSE after 5 s, p50 / p95 (m) | lighter plant (< 4.5 kg) "
        "failed | heavier (> 5.5 kg) failed | steady e_z p50 (m) | mixer saturated after 5 s, p50 (%) "
        "| flying time |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for d in a.sweeps:
        _, samples, table = load_sweep(d)
        summary = json.loads((d / "summary.json").read_text())
        failed = np.array([r["failed"] == "True" for r in table])
        mass = np.array([float(s["plant.vehicle.mass"]) for s in samples])
        rmse = np.array([float(r["rmse_after"]) for r in table])
        ez = np.array([float(r["steady_error_z"]) for r in table])
        sat = np.array([float(r["saturation_after"]) for r in table])
        fr = failure_rate(int(failed.sum()), failed.size)
        light, heavy = mass < 4.5, mass > 5.5
        p50, p95 = np.nanpercentile(rmse, [50, 95])
        print(
            f"| {summary['controller']} | {100 * fr['rate']:.1f} % "
            f"({100 * fr['low']:.1f}-{100 * fr['high']:.1f}) "
            f"| {p50:.2f} / {p95:.2f} | {int(failed[light].sum())} of {int(light.sum())} "
            f"| {int(failed[heavy].sum())} of {int(heavy.sum())} | {np.nanmedian(ez):+.3f} "
            f"| {100 * np.nanmedian(sat):.1f} | {summary['wall_time_s']:.1f} s |"
        )


if __name__ == "__main__":
    main()
