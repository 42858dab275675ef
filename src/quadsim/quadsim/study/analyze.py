"""``quadsim analyze``: tracking metrics, the paper's figures and an HTML report from recorded bags.

This module is the command; it puts together :mod:`quadsim.study.loader` (a bag read into a
:class:`~quadsim.study.loader.Flight`), :mod:`quadsim.study.metrics` (its metrics),
:mod:`quadsim.study.tables` (as text), :mod:`quadsim.study.figures` and :mod:`quadsim.study.report`,
which import only the loader, the metrics and the tables.
"""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from quadsim.bags.format import BagError
from quadsim.bags.schemas import CdrError, UnknownMessageTypeError
from quadsim.study import figures, report
from quadsim.study.loader import Flight, load_flight
from quadsim.study.metrics import AnalysisError, metrics
from quadsim.study.tables import format_comparison, format_metrics

__all__ = ["analyze", "default_out"]


def _bag_name(bag: Path) -> str:
    return bag.stem if bag.suffix == ".mcap" else bag.name


def default_out(bag: Path) -> Path:
    """``<bag>/../<bagname>-analysis``."""
    bag = Path(os.path.abspath(bag))
    return bag.parent / f"{_bag_name(bag)}-analysis"


def _error_line(bag: Path, exc: Exception) -> str:
    if isinstance(exc, OSError) and exc.strerror:
        return f"{exc.filename or bag}: {exc.strerror}"
    text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    return text if str(bag) in text else f"{bag}: {text}"


def _unique_names(bags: Iterable[Path]) -> list[str]:
    out: list[str] = []
    for bag in bags:
        base = _bag_name(Path(os.path.abspath(bag)))
        name, n = base, 2
        while name in out:
            name, n = f"{base}-{n}", n + 1
        out.append(name)
    return out


def _write_json(path: Path, data: Any) -> None:
    path.write_text(json.dumps(data, indent=2, allow_nan=False) + "\n", encoding="utf-8")


def analyze(
    bags: Sequence[Path | str], out: Path | str | None, as_json: bool, transient: float | None = None
) -> int:
    """``quadsim analyze BAG [BAG ...] [--out DIR] [--json]``.

    One bag: ``metrics.json``, the figures (PNG) and ``report.html`` in ``out`` (default
    ``<bag>/../<bagname>-analysis``). Several bags: the same in ``out/<bagname>/`` for each, plus
    in ``out`` (default ``<first bag>/../comparison-analysis``): the bags overlaid on shared axes
    (``overlay_*.png``, :func:`quadsim.study.figures.overlay_figures`), ``comparison.png`` (errors per
    axis), ``comparison.json`` (``bags``, ``figures``: name -> PNG path, ``metrics``) and
    ``report.html`` with the comparison table and those figures. Prints the metrics table per bag
    (and the comparison) to stdout, or with ``as_json`` only JSON: the metrics dict (one bag) or a
    list of them (several), each with ``outputs`` (the files written).

    Every bag is read before anything is written. Returns 0, or 2 after one line on stderr
    naming the path when a bag is missing or unreadable, or ``transient`` is invalid.
    """
    paths = [Path(b) for b in bags]
    if not paths:
        print("quadsim analyze: error: no bag given", file=sys.stderr)
        return 2
    flights: list[Flight] = []
    for bag in paths:
        try:
            flights.append(load_flight(bag))
        except (BagError, CdrError, UnknownMessageTypeError, OSError) as exc:
            print(f"quadsim analyze: error: {_error_line(bag, exc)}", file=sys.stderr)
            return 2
    try:
        ms = [metrics(f, transient=transient) for f in flights]
    except AnalysisError as exc:
        print(f"quadsim analyze: error: {exc}", file=sys.stderr)
        return 2
    names = _unique_names(paths)
    if len(paths) == 1:
        dirs = [Path(out) if out is not None else default_out(paths[0])]
        root = None
    else:
        root = (
            Path(out) if out is not None else Path(os.path.abspath(paths[0])).parent / "comparison-analysis"
        )
        dirs = [root / n for n in names]
    try:
        for flight, m, d in zip(flights, ms, dirs, strict=True):
            d.mkdir(parents=True, exist_ok=True)
            figs = figures.flight_figures(flight, m, d)
            m["outputs"] = {
                "dir": str(d),
                "metrics": str(d / "metrics.json"),
                "report": str(d / "report.html"),
                "figures": {k: str(v) for k, v in figs.items()},
            }
            _write_json(d / "metrics.json", m)
            (d / "report.html").write_text(report.flight_report(flight, m, figs), encoding="utf-8")
        if root is not None:
            root.mkdir(parents=True, exist_ok=True)
            comp_png = figures.comparison_figure(flights, names, root / "comparison.png")
            overlays = figures.overlay_figures(flights, names, root)
            comp_figs = {k: str(v) for k, v in overlays.items()}
            if comp_png is not None:
                comp_figs["comparison"] = str(comp_png)
            _write_json(root / "comparison.json", {"bags": names, "figures": comp_figs, "metrics": ms})
            links = [os.path.relpath(d / "report.html", root) for d in dirs]
            overview = [Path(m["outputs"]["figures"].get("overview", "")) for m in ms]
            html = report.comparison_report(names, ms, links, overview, comp_png, overlays)
            (root / "report.html").write_text(html, encoding="utf-8")
    except OSError as exc:
        print(f"quadsim analyze: error: {_error_line(Path(exc.filename or '?'), exc)}", file=sys.stderr)
        return 2
    if as_json:
        print(json.dumps(ms[0] if len(ms) == 1 else ms, indent=2, allow_nan=False))
        return 0
    for m in ms:
        print(format_metrics(m))
        print(f"report {m['outputs']['report']}")
        print()
    if root is not None:
        print(format_comparison(names, ms))
        print(f"comparison report {root / 'report.html'}")
    return 0
