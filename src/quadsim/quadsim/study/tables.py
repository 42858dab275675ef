"""The metrics as text: one bag's table (:func:`format_metrics`) and the comparison across bags
(:func:`comparison_rows`, :func:`format_comparison`), from :func:`quadsim.study.metrics.metrics`."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from quadsim.study.metrics import ATTITUDE_AXES, POSITION_AXES

__all__ = ["comparison_rows", "format_comparison", "format_metrics"]


def _num(x: Any, fmt: str = "{:9.4f}", width: int = 9) -> str:
    if x is None:
        return f"{'n/a':>{width}}"
    if isinstance(x, bool):
        return f"{'yes' if x else 'no':>{width}}"
    return fmt.format(x)


def format_metrics(m: dict[str, Any]) -> str:
    """The metrics of one bag as an aligned text table."""
    lines = [
        f"bag {m['bag']}",
        f"scenario {m['scenario'] or 'n/a'}  controller {m['controller'] or 'n/a'}  mode {m['mode'] or 'n/a'}"
        f"  namespace {m['namespace'] or 'n/a'}",
    ]
    end = "" if m["complete"] is None else ("  complete" if m["complete"] else "  ENDED EARLY")
    lines.append(
        f"duration {m['duration_s']:.3f} s{end}   transient window {m['transient_s']:.3f} s"
        f"   settling band {m['bands']['position_m'] * 100:g} cm / {m['bands']['attitude_deg']:g} deg"
    )
    for warning in m.get("warnings", ()):
        lines.append(f"WARNING: {warning}")
    for note in m["notes"]:
        lines.append(f"NOTE: {note}")
    axes = m.get("axes", {})
    names = POSITION_AXES + ATTITUDE_AXES
    lines.append(f"{'':26}" + " ".join(f"{a:>9}" for a in names))
    rows = (
        ("RMSE", "whole", "rmse"),
        ("RMSE after transient", "after_transient", "rmse"),
        ("max |e|", "whole", "max_abs"),
        ("max |e| after transient", "after_transient", "max_abs"),
        ("final e", "whole", "final"),
        ("settling time (s)", "whole", "settling_time_s"),
    )
    for label, part, key in rows:
        vals = [axes[a][part][key] if a in axes else None for a in names]
        lines.append(f"{label:26}" + " ".join(_num(v) for v in vals))
    lines.append(f"{'':26}(x, y, z in m; roll, pitch, yaw in rad; n/a: never settled or no data)")
    e = m["effort"] or {}
    u1, torque = e.get("thrust_integral_Ns"), e.get("torque_norm_integral_Nms")
    lines.append(
        f"effort: integral U1 dt {'n/a' if u1 is None else f'{u1:.2f}'} N s   integral |tau| dt "
        f"{'n/a' if torque is None else f'{torque:.3f}'} N m s"
    )
    pk = m["peak_thrust_N"]
    pt = m["peak_tilt_rad"]
    lines.append(
        f"peak thrust {'n/a' if pk is None else f'{pk:.2f} N'}   "
        f"peak tilt {'n/a' if pt is None else f'{math.degrees(pt):.1f} deg'}"
    )
    sat = m["rotor_saturation"]
    if sat:
        c = sat["commanded"]
        text = f"rotor saturation: commanded {c['time_s']:.3f} s ({100 * (c['fraction'] or 0):.1f} %)"
        if sat.get("actual"):
            text += f", actual {sat['actual']['time_s']:.3f} s"
        lines.append(text + f"  (limits {c['limits_rad_s'][0]:g}..{c['limits_rad_s'][1]:g} rad/s)")
    else:
        lines.append("rotor saturation: n/a")
    tc = m["tilt_clamps"]
    lines.append(
        f"tilt clamp: {tc['count']} of {tc['of']} setpoints ({tc['time_s']:.3f} s) at max_tilt "
        f"{tc['max_tilt_rad']:.3f} rad"
        if tc
        else "tilt clamp: n/a"
    )
    for loop, entry in m["adaptation"].items():
        if entry is None:
            lines.append(f"adaptive estimate {loop}: n/a")
            continue
        vals = " ".join(_num(v) for v in entry["final"].values())
        conv = "/".join("yes" if c else "no" for c in entry["converged"].values())
        bound = ""
        if entry.get("at_bound"):
            bound = "  at bound " + "/".join("yes" if c else "no" for c in entry["at_bound"].values())
        lines.append(f"adaptive estimate {loop:9} {vals} {entry['unit']}  converged {conv}{bound}")
    msg = m["messages"]
    lines.append(f"messages {msg['total']} on {msg['topics']} topics, lost {msg['lost_total']}")
    if m["not_available"]:
        lines.append("not available: " + ", ".join(sorted(m["not_available"])))
    return "\n".join(lines)


def comparison_rows(ms: Sequence[dict[str, Any]]) -> list[tuple[str, list[float | str | None]]]:
    """Rows (label with unit, one value per bag) of the comparison table across bags."""

    def get(m: dict[str, Any], *path: str) -> Any:
        node: Any = m
        for p in path:
            if not isinstance(node, dict) or node.get(p) is None:
                return None
            node = node[p]
        return node

    rows: list[tuple[str, list[float | str | None]]] = [
        ("scenario", [m["scenario"] for m in ms]),
        ("controller", [m["controller"] for m in ms]),
        ("duration (s)", [m["duration_s"] for m in ms]),
    ]
    for a in POSITION_AXES:
        rows.append((f"RMSE {a} (m)", [get(m, "position_rmse_m", a) for m in ms]))
    for a in POSITION_AXES:
        rows.append(
            (f"RMSE {a} after transient (m)", [get(m, "position_rmse_after_transient_m", a) for m in ms])
        )
    for a in POSITION_AXES:
        rows.append((f"max |e| {a} (m)", [get(m, "position_max_error_m", a) for m in ms]))
    for a in ATTITUDE_AXES:
        rows.append((f"RMSE {a} (rad)", [get(m, "attitude_rmse_rad", a) for m in ms]))
    rows += [
        ("integral U1 dt (N s)", [get(m, "effort", "thrust_integral_Ns") for m in ms]),
        ("integral |tau| dt (N m s)", [get(m, "effort", "torque_norm_integral_Nms") for m in ms]),
        ("rotor saturation (s)", [get(m, "rotor_saturation", "commanded", "time_s") for m in ms]),
        ("tilt clamps (count)", [get(m, "tilt_clamps", "count") for m in ms]),
        ("messages lost", [m["messages"]["lost_total"] for m in ms]),
        ("recovered (truncated)", ["yes" if m["recovered"] else "no" for m in ms]),
    ]
    return rows


def format_comparison(names: Sequence[str], ms: Sequence[dict[str, Any]]) -> str:
    """The comparison table across bags as text."""
    rows = comparison_rows(ms)
    texts = [len(v) for _, vals in rows for v in vals if isinstance(v, str)]
    width = max(12, *(len(n) for n in names), *texts)
    lines = [f"{'':32}" + " ".join(f"{n:>{width}}" for n in names)]
    for label, vals in rows:
        cells = []
        for v in vals:
            if v is None:
                cells.append(f"{'n/a':>{width}}")
            elif isinstance(v, str):
                cells.append(f"{v:>{width}}")
            elif isinstance(v, int):
                cells.append(f"{v:>{width}d}")
            else:
                cells.append(f"{v:>{width}.4f}")
        lines.append(f"{label:32}" + " ".join(cells))
    return "\n".join(lines)

