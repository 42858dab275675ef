"""Figures of a sweep: metric distributions, metric against each varied key, the worst runs.

Matplotlib's object API with the Agg canvas (no pyplot state), as :mod:`quadsim.study.figures`.
The worst runs are flown again on the direct loop (:func:`quadsim.sim.flight.fly`, equal to the
batched path) to draw their error over time; the table does not keep trajectories.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from quadsim.sim.flight import fly

if TYPE_CHECKING:
    from quadsim.study.sweep import SweepResult

__all__ = ["sweep_figures"]

DPI = 110
WORST = 3
"""Runs drawn in ``worst.png``."""
_UNITS = {
    "rmse": "m",
    "rmse_after": "m",
    "max_error_after": "m",
    "attitude_rmse_roll": "rad",
    "attitude_rmse_pitch": "rad",
    "attitude_rmse_yaw": "rad",
    "peak_tilt": "rad",
    "peak_thrust": "N",
    "saturation_fraction": "-",
    "end_time": "s",
}


def _save(fig: Figure, path: Path) -> Path:
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=DPI, format="png")
    return path


def _finite(rows: list[dict], key: str) -> np.ndarray:
    v = np.array([float(r[key]) for r in rows], dtype=float)
    return v[np.isfinite(v)]


def sweep_figures(result: SweepResult, out: Path) -> dict[str, Path]:
    """Write ``distributions.png``, ``sensitivity.png`` (when keys were varied), ``worst.png``."""
    from quadsim.study.sweep import SUMMARY_METRICS, sample_columns, worst_runs

    files: dict[str, Path] = {}
    rows = result.rows
    keys = list(SUMMARY_METRICS)
    ncol = 4
    nrow = math.ceil(len(keys) / ncol)
    fig = Figure(figsize=(3.2 * ncol, 2.4 * nrow))
    fig.subplots_adjust(left=0.06, right=0.98, bottom=0.08, top=0.9, wspace=0.3, hspace=0.6)
    fig.suptitle(f"{len(rows)} runs: distribution of each metric (failed runs included)")
    for n, key in enumerate(keys):
        ax = fig.add_subplot(nrow, ncol, n + 1)
        v = _finite(rows, key)
        if v.size:
            ax.hist(v, bins=min(40, max(5, int(math.sqrt(v.size)))), color="C0")
            ax.axvline(float(np.median(v)), color="k", lw=0.8, ls="--")
        ax.set_title(f"{key} ({_UNITS.get(key, '')})", fontsize=8)
        ax.tick_params(labelsize=7)
    files["distributions"] = _save(fig, out / "distributions.png")

    cols = sample_columns(result.samples)
    values = [_flat(s) for s in result.samples]
    numeric = [
        (j, c)
        for j, c in enumerate(cols)
        if all(isinstance(v[j], (int, float)) for v in values) and c != "seed"
    ]
    if numeric:
        shown = numeric[:8]
        ncol = min(4, len(shown))
        nrow = math.ceil(len(shown) / ncol)
        fig = Figure(figsize=(3.2 * ncol, 2.6 * nrow))
        fig.subplots_adjust(left=0.08, right=0.98, bottom=0.14, top=0.88, wspace=0.35, hspace=0.6)
        fig.suptitle("position RMSE after the transient against each varied key (x: failed)")
        y = np.array([float(r["rmse_after"]) for r in rows])
        bad = np.array([bool(r["failed"]) for r in rows])
        for n, (j, col) in enumerate(shown):
            ax = fig.add_subplot(nrow, ncol, n + 1)
            x = np.array([float(v[j]) for v in values])
            ax.scatter(x[~bad], y[~bad], s=6, color="C0")
            if bad.any():
                ax.scatter(x[bad], np.where(np.isfinite(y[bad]), y[bad], np.nanmax(y, initial=0)), s=12,
                           marker="x", color="C3")  # fmt: skip
            ax.set_xlabel(col, fontsize=7)
            ax.set_ylabel("rmse_after (m)", fontsize=7)
            ax.tick_params(labelsize=7)
        files["sensitivity"] = _save(fig, out / "sensitivity.png")

    worst = worst_runs(rows, WORST)
    scenarios = result.scenarios or result.plan.scenarios(result.samples)
    fig = Figure(figsize=(8.0, 3.2))
    fig.subplots_adjust(left=0.09, right=0.98, bottom=0.16, top=0.88)
    ax = fig.add_subplot(1, 1, 1)
    ax.set_title(
        f"the {len(worst)} worst runs: position error |e| (flown again on the direct loop)", fontsize=9
    )
    for i in worst:
        flight = fly(scenarios[i])
        t = np.asarray(flight.log.t)
        if t.size:
            e = np.asarray(flight.log.reference) - np.asarray(flight.log.position)
            ax.plot(t, np.linalg.norm(e, axis=1), lw=0.9, label=f"run {i} ({rows[i]['status']})")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("|e| (m)")
    ax.legend(fontsize=7)
    files["worst"] = _save(fig, out / "worst.png")
    return files


def _flat(sample: dict) -> list:
    out: list = []
    for v in sample.values():
        out.extend(v) if isinstance(v, list) else out.append(v)
    return out
