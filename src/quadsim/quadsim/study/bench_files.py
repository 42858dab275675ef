"""A benchmark's files (:func:`write_bench`): ``bench.json`` (everything measured, the same for the
same spec whatever ran it), ``bench.md`` (the table, a row per controller, and the details),
``bench.html`` (the same in the report's style, with the figures), ``figures/*.png`` (failure
rate against intensity), ``cells/<cell>/`` (each cell as a sweep directory, for ``quadsim rerun``)
and ``speed.json`` (wall time, vehicle-steps per second, the paths flown: not deterministic).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from quadsim.study.report import _e, _page, png_data_uri
from quadsim.study.sweep import SweepResult
from quadsim.study.sweep_files import write_sweep

__all__ = ["bench_tables", "write_bench"]


def _intensity(x: float | None, unit: str) -> str:
    if x is None:
        return "-"
    if unit == "s":
        return f"{x * 1e3:.4g} ms"
    return f"{x:.4g}{' ' + unit if unit else ''}"


def _pct(x: float) -> str:
    return "-" if not math.isfinite(x) else f"{100.0 * x:.0f}"


def _num(x: float | None, digits: int = 3) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


def _rate(fr: Mapping[str, float]) -> str:
    return f"{_pct(fr['rate'])} % ({_pct(fr['low'])}-{_pct(fr['high'])})"


def _w2f(w: Mapping[str, Any], unit: str) -> str:
    a, b = w["bracket"]
    if w["state"] == "crossed":
        return f"{_intensity(a, unit)} - {_intensity(b, unit)}"
    if w["state"] == "fails at the lower end":
        return f"<= {_intensity(b, unit)}"
    return f"> {_intensity(a, unit)}"


def _margin(w: Mapping[str, Any], unit: str) -> str:
    """The largest intensity seen to fly, and the smallest seen to fail."""
    a, b = w["bracket"]
    if w["state"] == "crossed":
        return f"{_intensity(a, unit)} (fails at {_intensity(b, unit)})"
    return _w2f(w, unit)


def bench_tables(doc: Mapping[str, Any]) -> tuple[list[str], list[list[str]], list[str], list[list[str]]]:
    """(header, rows) of the main table (a row per controller and scenario: each experiment's failure
    rate at its intensity and its when-to-fail; the delay family's column is the delay margin) and of
    the details table (a row per cell)."""
    exps = doc["experiments"]
    multi = len(doc["scenarios"]) > 1
    head = ["controller", *(["scenario"] if multi else []), "nominal: failed (95 % CI)"]
    for name, e in exps.items():
        if e["family"] == "delay":
            head.append(f"{name}: delay margin")
        else:
            head.append(f"{name} at {_intensity(e['intensity'], e['unit'])}: failed (95 % CI); 50 % at")
    cells = {(c["controller"], c["scenario"], c["experiment"]): c for c in doc["cells"]}
    rows = []
    for ctl in doc["controllers"]:
        row = [
            ctl["controller"],
            *([ctl["scenario"]] if multi else []),
            _rate(ctl["nominal"]["failure_rate"]),
        ]
        for name, e in exps.items():
            c = cells.get((ctl["controller"], ctl["scenario"], name))
            if c is None:
                row.append("cannot fly the nominal scenario" if not ctl["flies_nominal"] else "-")
            elif e["family"] == "delay":
                row.append(_margin(c["when_to_fail"], e["unit"]))
            else:
                row.append(f"{_rate(c['failure_rate'])}; {_w2f(c['when_to_fail'], e['unit'])}")
        rows.append(row)
    dhead = [
        "controller", "scenario", "experiment", "intensity", "failed (95 % CI)",
        "RMSE after transient p50 / p95 (m)", "CVaR 10 % (m)", "mixer saturated p50 (%)",
        "when-to-fail bracket", "path", "worst run",
    ]  # fmt: skip
    drows = []
    for c in doc["cells"]:
        drows.append(
            [
                c["controller"],
                c["scenario"],
                c["experiment"],
                _intensity(c["intensity"], c["unit"]),
                _rate(c["failure_rate"]),
                f"{_num(c['rmse_after_p50'])} / {_num(c['rmse_after_p95'])}",
                _num(c["rmse_after_cvar10"]),
                _num(100.0 * c["saturation_after_p50"], 1)
                if math.isfinite(c["saturation_after_p50"])
                else "-",
                _w2f(c["when_to_fail"], c["unit"]),
                c["path"] if c["path"] == "batchable" else "single loop",
                f"cells/{c['name']} {c['worst_run']}",
            ]
        )
    return head, rows, dhead, drows


def _md_table(head: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def _notes(doc: Mapping[str, Any]) -> list[str]:
    out = [f"Failure criterion, {s['scenario']}: {s['failure_criterion']}." for s in doc["scenarios"]]
    for name, e in doc["experiments"].items():
        opts = f" ({json.dumps(e['options'])})" if e["options"] else ""
        rng = f"[{_intensity(e['range'][0], e['unit'])}, {_intensity(e['range'][1], e['unit'])}]"
        out.append(f"`{name}`{opts}: {e['what']}; when-to-fail searched in {rng}.")
    out.append(f"Statistics: {doc['statistics']}.")
    return out


def bench_markdown(doc: Mapping[str, Any]) -> str:
    """``bench.md``."""
    head, rows, dhead, drows = bench_tables(doc)
    parts = [
        f"# Robustness benchmark: suite `{doc['suite']}` (version {doc['version']})",
        "",
        _md_table(head, rows),
        "",
        *(f"- {n}" for n in _notes(doc)),
        "",
        "Per cell:",
        "",
        _md_table(dhead, drows),
        "",
        "Any run flies again through the node graph: `quadsim rerun DIR/cells/<cell> INDEX --bag PATH`.",
        "",
    ]
    return "\n".join(parts)


def _html_table(head: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    th = "".join(f'<th class="l">{_e(h)}</th>' for h in head)
    body = "".join("<tr>" + "".join(f'<td class="l">{_e(v)}</td>' for v in r) + "</tr>\n" for r in rows)
    return f"<table>\n<tr>{th}</tr>\n{body}</table>\n"


def bench_html(doc: Mapping[str, Any], figures: Mapping[str, Path]) -> str:
    """``bench.html``: the tables and the figures, one self-contained page."""
    head, rows, dhead, drows = bench_tables(doc)
    title = f"Robustness benchmark: suite {doc['suite']} (version {doc['version']})"
    body = [f"<h1>{_e(title)}</h1>", _html_table(head, rows), "<ul>"]
    body += [f"<li>{_e(n)}</li>" for n in _notes(doc)]
    body += [
        "</ul>",
        "<h2>Per cell</h2>",
        _html_table(dhead, drows),
        "<h2>Failure rate against intensity</h2>",
    ]
    for name, path in figures.items():
        body.append(
            f'<figure><img alt="{_e(name)}" src="{png_data_uri(path)}">'
            f"<figcaption>{_e(name)}: failure rate at each intensity flown (the cell's and the "
            "bisection's points), 50 % dashed</figcaption></figure>"
        )
    return _page(title, "\n".join(body) + "\n")


def bench_figures(doc: Mapping[str, Any], out: Path) -> dict[str, Path]:
    """Per scenario, failure rate against intensity for each experiment and controller."""
    out.mkdir(parents=True, exist_ok=True)
    files: dict[str, Path] = {}
    exps = list(doc["experiments"].items())
    for s in doc["scenarios"]:
        cells = [c for c in doc["cells"] if c["scenario"] == s["scenario"]]
        if not cells:
            continue
        ncol = min(3, len(exps))
        nrow = math.ceil(len(exps) / ncol)
        fig = Figure(figsize=(4.2 * ncol, 3.2 * nrow))
        for j, (name, e) in enumerate(exps):
            ax = fig.add_subplot(nrow, ncol, j + 1)
            scale = 1e3 if e["unit"] == "s" else 1.0
            for c in cells:
                if c["experiment"] != name:
                    continue
                pts = sorted({(x, r) for x, r in c["when_to_fail"]["points"]})
                pts.append((c["intensity"], c["failure_rate"]["rate"]))
                pts.sort()
                ax.plot(
                    [x * scale for x, _ in pts],
                    [100.0 * r for _, r in pts],
                    marker="o",
                    label=c["controller"],
                )
            ax.axhline(50.0, color="k", ls="--", lw=0.8)
            unit = "ms" if e["unit"] == "s" else e["unit"]
            ax.set_xlabel(f"{name} intensity{' (' + unit + ')' if unit else ''}")
            ax.set_ylabel("failed (%)")
            ax.set_ylim(-5, 105)
            ax.grid(True, alpha=0.3)
            if j == 0:
                ax.legend(fontsize=7)
        fig.suptitle(f"{s['scenario']}: failure rate against intensity")
        fig.tight_layout()
        FigureCanvasAgg(fig)
        path = out / f"{Path(s['scenario']).stem}-failure-rate.png"
        fig.savefig(path, dpi=110, format="png")
        files[s["scenario"]] = path
    return files


def _json(path: Path, data: Any) -> Path:
    path.write_text(json.dumps(data, indent=1, allow_nan=True) + "\n", encoding="utf-8")
    return path


def write_bench(doc: Mapping[str, Any], out: Path, *, figures: bool = True) -> dict[str, Path]:
    """Write every file of the benchmark into ``out`` (see the module docstring)."""
    out.mkdir(parents=True, exist_ok=True)
    files: dict[str, Path] = {}
    public = {k: v for k, v in doc.items() if not k.startswith("_")}
    files["bench.json"] = _json(out / "bench.json", public)
    files["bench.md"] = out / "bench.md"
    files["bench.md"].write_text(bench_markdown(public), encoding="utf-8")
    figs = bench_figures(public, out / "figures") if figures else {}
    files["bench.html"] = out / "bench.html"
    files["bench.html"].write_text(bench_html(public, figs), encoding="utf-8")
    for name, ev in doc.get("_cells", {}).items():
        plan = ev.plan
        scenarios = plan.scenarios()
        steps = sum(round(r["end_time"] / sc.dt) for r, sc in zip(ev.rows, scenarios, strict=True))
        result = SweepResult(plan, plan.samples(), list(ev.rows), 0.0, steps, {}, "bench", scenarios, 0)
        write_sweep(result, out / "cells" / name, figures=False)
    files["cells"] = out / "cells"
    if "_speed" in doc:
        files["speed.json"] = _json(out / "speed.json", doc["_speed"])
    return files
