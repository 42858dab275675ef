"""The HTML report of ``quadsim analyze``: one self-contained HTML5 page per bag (and one comparing
bags): figures embedded as base64 PNG ``data:`` URIs, CSS inline, no external URL, no JavaScript.

Sections: the scenario (name, controller, mode, bag, namespace; the stored YAML in a
``<details>``), warnings (a truncated bag, an early end), the metrics tables and the figures.
The comparison page: the warnings of every bag, the comparison table and next to it the bags
overlaid on shared axes (:func:`quadsim.study.figures.overlay_figures`), the tracking errors per axis,
then each bag's overview.
"""

from __future__ import annotations

import base64
import html
import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from quadsim.study.loader import Flight

__all__ = ["comparison_report", "flight_report", "png_data_uri"]

_CSS = """
body { font-family: sans-serif; margin: 1.5em auto; max-width: 1250px; color: #222; padding: 0 1em; }
h1 { font-size: 1.5em; } h2 { font-size: 1.2em; border-bottom: 1px solid #ccc; margin-top: 1.6em; }
table { border-collapse: collapse; margin: 0.6em 0; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: right; }
th { background: #f0f0f0; } td.l, th.l { text-align: left; }
.warn { background: #fff3cd; border: 1px solid #e0c36a; padding: 0.5em 0.8em; margin: 0.5em 0; }
.na { color: #999; }
figure { margin: 1em 0; } figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: 0.85em; color: #555; }
pre { background: #f7f7f7; padding: 0.6em; overflow-x: auto; font-size: 0.85em; }
dl { display: grid; grid-template-columns: max-content auto; gap: 0.2em 1em; } dt { font-weight: bold; }
"""

_CAPTIONS = {
    "track_x": "x: desired x_d (red, solid) and actual x (black, dashed), m - as the paper's fig. 3",
    "track_y": "y: desired y_d and actual y, m - fig. 4",
    "track_z": "z: desired z_d and actual z, m - fig. 5",
    "track_phi": "roll φ: desired φ_d and actual φ, rad - fig. 6",
    "track_theta": "pitch θ: desired θ_d and actual θ, rad - fig. 7",
    "track_psi": "yaw ψ: desired ψ_d and actual ψ, rad - fig. 2",
    "overview": "the six tracking plots",
    "path_top": "path seen from above (x, y), m: actual blue, desired black",
    "path_3d": "3-D path (x, y, z), m",
    "path_yxt": "path in the paper's fig. 14 axes (y, x, t)",
    "error": "tracking error per axis with the settling band (green) and the start transient (grey)",
    "rotors": "commanded and actual rotor speeds, rad/s, with the limits",
    "adaptation": "adaptive bound estimates of the position (m/s²) and attitude (rad/s²) loops",
    "disturbance": "disturbance applied: force (N, world) and torque (N m, body)",
    "wrench": "attitude-loop output U1 (N) and U2..U4 (N m), before saturation",
    "overlay_x": "x of every bag, m: the first bag's desired x_d (red, solid), each bag's actual x",
    "overlay_y": "y of every bag, m: desired y_d (red, solid), each bag's actual y",
    "overlay_z": "z of every bag, m: desired z_d (red, solid), each bag's actual z",
    "overlay_phi": "roll φ of every bag, rad: desired φ_d (red, solid), each bag's actual φ",
    "overlay_theta": "pitch θ of every bag, rad: desired θ_d (red, solid), each bag's actual θ",
    "overlay_psi": "yaw ψ of every bag, rad: desired ψ_d (red, solid), each bag's actual ψ",
    "overlay_error_norm": "tracking-error norm of every bag: |p_d - p| (m) and the attitude error norm (rad)",
    "overlay_path_top": "paths of every bag seen from above (x, y), m: desired red",
    "overlay_path_3d": "3-D paths of every bag (x, y, z), m: desired red",
}


def png_data_uri(path: Path) -> str:
    """``data:image/png;base64,...`` of a PNG file."""
    return "data:image/png;base64," + base64.b64encode(Path(path).read_bytes()).decode("ascii")


def _e(text: Any) -> str:
    return html.escape(str(text), quote=True)


def _cell(v: Any, digits: int = 4) -> str:
    if v is None:
        return '<td class="na">n/a</td>'
    if isinstance(v, bool):
        return f"<td>{'yes' if v else 'no'}</td>"
    if isinstance(v, int):
        return f"<td>{v}</td>"
    if isinstance(v, float):
        return f"<td>{v:.{digits}f}</td>" if math.isfinite(v) else '<td class="na">n/a</td>'
    return f'<td class="l">{_e(v)}</td>'


def _page(title: str, body: str) -> str:
    return (
        "<!DOCTYPE html>\n"
        '<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
        f"<title>{_e(title)}</title>\n<style>{_CSS}</style>\n</head>\n<body>\n{body}</body>\n</html>\n"
    )


def _axes_table(m: dict[str, Any]) -> str:
    from quadsim.study.metrics import ATTITUDE_AXES, POSITION_AXES

    axes = m.get("axes") or {}
    names = POSITION_AXES + ATTITUDE_AXES
    head = "".join(f"<th>{a} ({'m' if a in POSITION_AXES else 'rad'})</th>" for a in names)
    rows = []
    for label, part, key in (
        ("RMSE", "whole", "rmse"),
        (f"RMSE after {m['transient_s']:.3g} s", "after_transient", "rmse"),
        ("max |e|", "whole", "max_abs"),
        (f"max |e| after {m['transient_s']:.3g} s", "after_transient", "max_abs"),
        ("final e", "whole", "final"),
        ("settling time (s)", "whole", "settling_time_s"),
        (f"settling time after {m['transient_s']:.3g} s (s)", "after_transient", "settling_time_s"),
    ):
        cells = "".join(_cell(axes[a][part][key] if a in axes else None) for a in names)
        rows.append(f'<tr><th class="l">{_e(label)}</th>{cells}</tr>')
    return f'<table>\n<tr><th class="l">error</th>{head}</tr>\n' + "\n".join(rows) + "\n</table>\n"


def _kv_table(rows: Sequence[tuple[str, Any]]) -> str:
    body = "\n".join(f'<tr><th class="l">{_e(k)}</th>{_cell(v)}</tr>' for k, v in rows)
    return f"<table>\n{body}\n</table>\n"


def _other_rows(m: dict[str, Any]) -> list[tuple[str, Any]]:
    rows: list[tuple[str, Any]] = [
        ("duration (s)", m["duration_s"]),
        ("complete (reached the scenario's duration)", m["complete"]),
        ("peak thrust setpoint (N)", m["peak_thrust_N"]),
        ("peak tilt (deg)", None if m["peak_tilt_rad"] is None else math.degrees(m["peak_tilt_rad"])),
    ]
    e = m["effort"] or {}
    rows += [
        (f"integral U1 dt (N s, {e.get('thrust_topic', '-')})", e.get("thrust_integral_Ns")),
        ("integral |τ| dt (N m s)", e.get("torque_norm_integral_Nms")),
    ]
    sat = m["rotor_saturation"] or {}
    c = sat.get("commanded") or {}
    a = sat.get("actual") or {}
    rows += [
        ("rotor saturation, commanded (s)", c.get("time_s")),
        ("rotor saturation, commanded (fraction of run)", c.get("fraction")),
        ("rotor saturation, actual at plant limits (s)", a.get("time_s")),
    ]
    tc = m["tilt_clamps"] or {}
    rows += [
        ("tilt clamp activations (setpoints)", tc.get("count")),
        ("tilt clamp time (s)", tc.get("time_s")),
    ]
    for loop, entry in (m["adaptation"] or {}).items():
        entry = entry or {}
        final = entry.get("final") or {}
        conv = entry.get("converged") or {}
        bound = entry.get("at_bound") or {}
        for axis, value in final.items():
            rows.append((f"{loop} estimate {axis} at end ({entry['unit']})", value))
        if conv:
            rows.append(
                (f"{loop} estimates converged", " / ".join("yes" if v else "no" for v in conv.values()))
            )
        if bound:
            rows.append(
                (
                    f"{loop} estimates at a projection bound",
                    " / ".join("yes" if v else "no" for v in bound.values()),
                )
            )
    msg = m["messages"]
    rows += [("messages", msg["total"]), ("messages lost", msg["lost_total"])]
    return rows


def _messages_table(m: dict[str, Any]) -> str:
    rows = []
    for topic, s in m["messages"]["per_topic"].items():
        rows.append(
            f'<tr><td class="l">{_e(topic)}</td>{_cell(s["count"])}{_cell(s["period_s"], 6)}'
            f"{_cell(s['lost'])}{_cell(s['duplicates'])}</tr>"
        )
    head = (
        '<tr><th class="l">topic</th><th>messages</th><th>period (s)</th><th>lost</th>'
        "<th>duplicates</th></tr>"
    )
    return "<table>\n" + head + "\n" + "\n".join(rows) + "\n</table>\n"


def _figure(name: str, path: Path) -> str:
    caption = _CAPTIONS.get(name, name)
    return (
        f'<figure id="fig-{_e(name)}"><img src="{png_data_uri(path)}" alt="{_e(caption)}">'
        f"<figcaption>{_e(caption)}</figcaption></figure>\n"
    )


def flight_report(flight: Flight, m: dict[str, Any], figures: dict[str, Path]) -> str:
    """The report page of one bag (``m``: its metrics; ``figures``: name -> PNG path)."""
    title = f"quadsim analysis: {flight.scenario_name or flight.name}"
    parts = [f"<h1>{_e(title)}</h1>\n"]
    for warning in m.get("warnings", ()):
        parts.append(f'<p class="warn"><b>Warning:</b> {_e(warning)}</p>\n')
    for note in m["notes"]:
        parts.append(f'<p class="warn">{_e(note)}</p>\n')
    parts.append("<h2>Scenario</h2>\n<dl>\n")
    for k, v in (
        ("bag", m["bag"]),
        ("scenario", m["scenario"]),
        ("controller", m["controller"]),
        ("mode", m["mode"]),
        ("namespace", m["namespace"]),
        ("recovered (truncated bag)", "yes" if m["recovered"] else "no"),
    ):
        parts.append(f"<dt>{_e(k)}</dt><dd>{_e('n/a' if v is None else v)}</dd>\n")
    parts.append("</dl>\n")
    if flight.scenario is not None and flight.scenario.description:
        parts.append(f"<p>{_e(flight.scenario.description)}</p>\n")
    if flight.scenario_yaml:
        parts.append(
            "<details><summary>scenario YAML (as stored in the bag)</summary>\n"
            f"<pre>{_e(flight.scenario_yaml)}</pre>\n</details>\n"
        )
    else:
        parts.append("<p>The bag holds no scenario (limits, max tilt and bounds are not known).</p>\n")
    parts.append("<h2>Tracking</h2>\n")
    parts.append(
        f"<p>Errors are desired - actual at the position-loop stamps. Start transient: the first "
        f"{m['transient_s']:.3g} s ({_e(m['transient_rule'])}). Settling band: "
        f"{m['bands']['position_m'] * 100:g} cm for position, {m['bands']['attitude_deg']:g} deg for "
        "attitude; "
        "settling time is the simulation time after which the error stays inside (n/a: outside at the end "
        "or no data).</p>\n"
    )
    parts.append(_axes_table(m))
    parts.append("<h2>Effort, limits, adaptation</h2>\n")
    parts.append(_kv_table(_other_rows(m)))
    if m["not_available"]:
        parts.append("<p>Not available:</p>\n<ul>\n")
        parts += [f"<li>{_e(k)}: {_e(v)}</li>\n" for k, v in sorted(m["not_available"].items())]
        parts.append("</ul>\n")
    parts.append("<details><summary>rules of the metrics</summary>\n<ul>\n")
    parts += [f"<li><b>{_e(k)}</b>: {_e(v)}</li>\n" for k, v in m["rules"].items()]
    parts.append("</ul>\n</details>\n")
    parts.append("<h2>Messages</h2>\n")
    parts.append(_messages_table(m))
    parts.append("<h2>Figures</h2>\n")
    if not figures:
        parts.append("<p>No figure: the bag holds none of the topics they need.</p>\n")
    for name, path in figures.items():
        parts.append(_figure(name, path))
    return _page(title, "".join(parts))


def comparison_report(
    names: Sequence[str],
    ms: Sequence[dict[str, Any]],
    links: Sequence[str],
    overviews: Sequence[Path],
    comparison_png: Path | None,
    overlays: dict[str, Path] | None = None,
) -> str:
    """The page comparing several bags: the warnings, the table, next to it the bags overlaid on
    shared axes (``overlays``: name -> PNG path, from :func:`quadsim.study.figures.overlay_figures`),
    the overlaid errors per axis and each bag's overview, with a relative link to each bag's own
    report."""
    from quadsim.study.tables import comparison_rows

    parts = ["<h1>quadsim analysis: comparison</h1>\n"]
    for name, m in zip(names, ms, strict=True):
        for warning in m.get("warnings", ()):
            parts.append(f'<p class="warn"><b>Warning:</b> {_e(name)}: {_e(warning)}</p>\n')
        for note in m["notes"]:
            parts.append(f'<p class="warn">{_e(name)}: {_e(note)}</p>\n')
    scenarios = list(dict.fromkeys(m["scenario"] for m in ms))
    if overlays and len(scenarios) > 1:
        parts.append(
            f'<p class="warn">The bags fly different scenarios ({_e(", ".join(str(s) for s in scenarios))}): '
            f"the desired trajectory drawn is the first bag's ({_e(names[0])}).</p>\n"
        )
    head = "".join(f'<th><a href="{_e(link)}">{_e(n)}</a></th>' for n, link in zip(names, links, strict=True))
    rows = [f'<tr><th class="l">metric</th>{head}</tr>']
    for label, vals in comparison_rows(ms):
        rows.append(f'<tr><th class="l">{_e(label)}</th>' + "".join(_cell(v) for v in vals) + "</tr>")
    parts.append("<table>\n" + "\n".join(rows) + "\n</table>\n")
    if overlays:
        parts.append("<h2>The bags overlaid</h2>\n")
        for name, path in overlays.items():
            parts.append(_figure(name, path))
    if comparison_png is not None:
        parts.append(
            f'<figure id="fig-comparison"><img src="{png_data_uri(comparison_png)}" '
            'alt="tracking errors of every bag"><figcaption>tracking errors (desired - actual) of every bag'
            "</figcaption></figure>\n"
        )
    for name, path in zip(names, overviews, strict=True):
        if path and Path(path).is_file():
            parts.append(f"<h2>{_e(name)}</h2>\n")
            parts.append(
                f'<figure><img src="{png_data_uri(path)}" alt="{_e(name)} overview">'
                f"<figcaption>{_e(name)}: desired (red, solid) and actual (black, dashed)"
                "</figcaption></figure>\n"
            )
    return _page("quadsim analysis: comparison", "".join(parts))
