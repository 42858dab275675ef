"""The README's results table: every shipped scenario against every controller, on the direct loop.

    .venv/bin/python scripts/results_table.py [--figures docs/figures] [--json out/results.json]

Per scenario and controller (pd, adaptive, se3): how far it flew, the position RMSE and largest
|e| after the start transient (analysis' rule: min(5 s, 25 % of the run)), the attitude RMSE
(largest axis), the peak tilt and the share of inner-loop updates with the mixer saturated
(`quadsim.sweep.run_metrics`, the metrics a sweep tabulates). Prints a Markdown table.
``--figures DIR`` also flies each scenario with its own controller into a bag, runs
`quadsim analyze` on it and copies its overview figure to DIR/<scenario>.png.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import math
import shutil
import tempfile
from pathlib import Path

from quadsim.flight import fly
from quadsim.scenario import load_scenario, shipped_scenarios
from quadsim.sweep import run_metrics

CONTROLLERS = ("pd", "adaptive", "se3")


def _row(name: str, controller: str) -> dict:
    sc = load_scenario(name, controller=controller)
    m = run_metrics(fly(sc))
    m["duration"] = sc.duration
    return m


def _fmt(name: str, controller: str, m: dict) -> str:
    flew = "all" if m["completed"] else f"stops at {m['end_time']:.1f} s ({m['status']})"
    att = max(m["attitude_rmse_roll"], m["attitude_rmse_pitch"], m["attitude_rmse_yaw"])
    cells = [
        f"`{name}`",
        controller,
        f"{flew} of {m['duration']:g} s",
        f"{m['rmse_after']:.3f}",
        f"{m['max_error_after']:.3f}",
        f"{att:.3f}",
        f"{math.degrees(m['peak_tilt']):.1f}",
        f"{100 * m['saturation_fraction']:.0f}",
    ]
    return "| " + " | ".join(cells) + " |"


def _figure(name: str, out: Path) -> None:
    from quadsim.analysis import analyze
    from quadsim.record import BagSink

    sc = load_scenario(name)
    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(tmp) / name
        with BagSink(bag, sc) as sink:
            fly(sc, sink=sink)
        with contextlib.redirect_stdout(io.StringIO()):
            analyze([bag], Path(tmp) / "analysis", False, None)
        out.mkdir(parents=True, exist_ok=True)
        shutil.copy(Path(tmp) / "analysis" / "overview.png", out / f"{name}.png")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--figures", type=Path, metavar="DIR")
    ap.add_argument("--json", type=Path)
    a = ap.parse_args()
    print(
        "| scenario | controller | flew | position RMSE after transient (m) | max \\|e\\| after (m) "
        "| attitude RMSE, worst axis (rad) | peak tilt (deg) | mixer saturated (%) |"
    )
    print("|---|---|---|---|---|---|---|---|")
    table = {}
    for name in shipped_scenarios():
        for controller in CONTROLLERS:
            m = _row(name, controller)
            table[f"{name}/{controller}"] = m
            print(_fmt(name, controller, m), flush=True)
        if a.figures:
            _figure(name, a.figures)
    if a.json:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps(table, indent=1))


if __name__ == "__main__":
    main()
