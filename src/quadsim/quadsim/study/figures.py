"""The figures of ``quadsim analyze``, in the paper's style, as PNG files.

Matplotlib's object API only (:class:`matplotlib.figure.Figure` drawn by the Agg canvas): no
``pyplot``, no global state touched, safe in threads and in a process that has a GUI backend.

- ``track_x`` ... ``track_psi``: desired (red, solid) against actual (black, dashed) for x, y, z
  (m) and phi, theta, psi (rad), one figure each, as the paper's figs. 3, 4, 5, 6, 7 and 2;
  ``overview``: the six in a 3 x 2 grid.
- ``path_top``, ``path_3d``, ``path_yxt``: the path seen from above, in 3-D, and in the paper's
  fig. 14 axes (y, x, t); actual blue, desired black as in fig. 14.
- ``error``: tracking error per axis with the settling band and the start transient shaded.
- ``rotors``: commanded and actual rotor speeds with the limits drawn.
- ``adaptation``: both loops' adaptive bound estimates (with the projection bounds when known).
- ``disturbance``: the applied force (world) and torque (body).
- ``wrench``: U1 and U2..U4 of the attitude loop.

Several bags (:func:`overlay_figures`, the comparison of ``quadsim analyze A B ...``), each
quantity of every bag on one shared axis: ``overlay_x`` ... ``overlay_psi`` (the first bag's
desired trajectory red, solid; each bag's actual in its own colour and dash pattern, the legend
naming bag and controller), ``overlay_error_norm`` (|p_d - p| in m and the attitude error norm
in rad, per bag), ``overlay_path_top`` and ``overlay_path_3d`` (the paths, desired red).

Long series are thinned for drawing by keeping each bucket's minimum and maximum (chattering
stays visible); the metrics use every sample.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

if TYPE_CHECKING:
    from quadsim.study.loader import Flight

__all__ = [
    "DPI",
    "OVERLAYS",
    "OVERLAY_STYLES",
    "bag_label",
    "comparison_figure",
    "flight_figures",
    "overlay_figure",
    "overlay_figures",
    "thin",
]

DPI = 100
"""Resolution of every PNG, dots per inch."""
MAX_POINTS = 4000
"""Most points drawn per line."""
_DESIRED = {"color": "red", "linestyle": "-", "linewidth": 1.2}
_ACTUAL = {"color": "black", "linestyle": "--", "linewidth": 1.2}
_PATH_ACTUAL = {"color": "tab:blue", "linestyle": "-", "linewidth": 1.2}
_PATH_DESIRED = {"color": "black", "linestyle": "-", "linewidth": 1.0}
OVERLAY_STYLES: tuple[tuple[str, Any], ...] = (
    ("black", "--"),
    ("tab:blue", "-."),
    ("tab:green", ":"),
    ("tab:orange", (0, (6, 2))),
    ("tab:purple", (0, (3, 1, 1, 1, 1, 1))),
    ("tab:brown", (0, (1, 2))),
    ("tab:cyan", (0, (8, 2, 2, 2))),
    ("tab:olive", (0, (4, 4))),
)
"""(colour, dash pattern) of the n-th bag in the overlays (cycled; red is the desired's)."""

# name, symbol, unit, paper figure
_TRACKS = (
    ("x", "x", "m", 3),
    ("y", "y", "m", 4),
    ("z", "z", "m", 5),
    ("phi", "φ", "rad", 6),
    ("theta", "θ", "rad", 7),
    ("psi", "ψ", "rad", 2),
)


def thin(t: np.ndarray, y: np.ndarray, max_points: int = MAX_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """At most about ``max_points`` samples of a 1-D series: every bucket's min and max (in time
    order), the first and the last sample."""
    n = t.size
    if n <= max_points:
        return t, y
    k = math.ceil(n / (max_points // 2))
    m = (n // k) * k
    block = y[:m].reshape(-1, k)
    base = np.arange(0, m, k)
    idx = np.concatenate(
        (base + np.argmin(block, axis=1), base + np.argmax(block, axis=1), np.arange(m, n), [0, n - 1])
    )
    idx = np.unique(idx)
    return t[idx], y[idx]


def _new(
    width: float,
    height: float,
    *,
    left: float = 0.75,
    right: float = 0.2,
    bottom: float = 0.55,
    top: float = 0.4,
    wspace: float = 0.22,
    hspace: float = 0.45,
) -> Figure:
    """A figure of ``width`` x ``height`` inches with fixed margins (inches; constrained layout
    costs a second drawing pass per figure)."""
    fig = Figure(figsize=(width, height))
    fig.subplots_adjust(
        left=left / width,
        right=1.0 - right / width,
        bottom=bottom / height,
        top=1.0 - top / height,
        wspace=wspace,
        hspace=hspace,
    )
    return fig


def _save(fig: Figure, path: Path) -> Path:
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=DPI, format="png")
    return path


def _plot(ax: Any, t: np.ndarray, y: np.ndarray, **style: Any) -> None:
    tt, yy = thin(t, y)
    ax.plot(tt, yy, **style)


def _track_data(flight: Flight, name: str) -> tuple[Any, Any]:
    """(desired (t, y), actual (t, y)) of one axis, each None when the topic lacks."""
    f = flight
    desired = actual = None
    i = "xyz".find(name)
    if i >= 0:
        if f.ref_position is not None:
            desired = (f.ref_position.t, f.ref_position.values[:, i])
        if f.position is not None:
            actual = (f.position.t, f.position.values[:, i])
        return desired, actual
    j = ("phi", "theta", "psi").index(name)
    if f.setpoint is not None:
        desired = (f.setpoint.t, f.setpoint.values[:, j])
    elif j == 2 and f.ref_yaw is not None:
        desired = (f.ref_yaw.t, f.ref_yaw.values[:, 0])
    if f.attitude is not None:
        actual = (f.attitude.t, f.attitude.values[:, j])
    return desired, actual


def _track_axes(ax: Any, flight: Flight, name: str, symbol: str, unit: str, number: int) -> bool:
    desired, actual = _track_data(flight, name)
    if desired is None and actual is None:
        return False
    if desired is not None:
        _plot(ax, *desired, label=f"desired {symbol}_d", **_DESIRED)
    if actual is not None:
        _plot(ax, *actual, label=f"actual {symbol}", **_ACTUAL)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(f"{symbol} ({unit})")
    ax.set_title(f"{symbol}: desired (red, solid), actual (black, dashed) - cf. fig. {number}", fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    return True


def _tracking(flight: Flight, out: Path, files: dict[str, Path]) -> None:
    for name, symbol, unit, number in _TRACKS:
        fig = _new(7.0, 3.6, top=0.3)
        if _track_axes(fig.add_subplot(), flight, name, symbol, unit, number):
            files[f"track_{name}"] = _save(fig, out / f"track_{name}.png")
    fig = _new(12.0, 9.0, top=0.6)
    axes = fig.subplots(3, 2)
    drawn = False
    for k, (name, symbol, unit, number) in enumerate(_TRACKS):
        ax = axes[k % 3, k // 3]
        if not _track_axes(ax, flight, name, symbol, unit, number):
            ax.set_axis_off()
            ax.text(0.5, 0.5, f"{symbol}: not recorded", ha="center", va="center", transform=ax.transAxes)
        else:
            drawn = True
    if drawn:
        fig.suptitle(
            f"{flight.scenario_name or flight.name}: desired (red, solid) and actual (black, dashed)"
        )
        files["overview"] = _save(fig, out / "overview.png")


def _paths(flight: Flight, out: Path, files: dict[str, Path]) -> None:
    act, des = flight.position, flight.ref_position
    if act is None and des is None:
        return
    fig = _new(6.0, 6.0, top=0.3)
    ax = fig.add_subplot()
    if des is not None:
        ax.plot(des.values[:, 0], des.values[:, 1], label="desired", **_PATH_DESIRED)
    if act is not None:
        ax.plot(act.values[::10, 0], act.values[::10, 1], label="actual", **_PATH_ACTUAL)
        ax.plot(act.values[0, 0], act.values[0, 1], "o", color="tab:green", label="start")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title("path seen from above: actual (blue), desired (black)", fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    files["path_top"] = _save(fig, out / "path_top.png")

    fig = _new(7.0, 6.0, left=0.1, right=0.1, bottom=0.1, top=0.3)
    ax = fig.add_subplot(projection="3d")
    if des is not None:
        ax.plot(des.values[:, 0], des.values[:, 1], des.values[:, 2], label="desired", **_PATH_DESIRED)
    if act is not None:
        a = act.values[::10]
        ax.plot(a[:, 0], a[:, 1], a[:, 2], label="actual", **_PATH_ACTUAL)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title("3-D path: actual (blue), desired (black)", fontsize=9)
    ax.legend(fontsize=8)
    files["path_3d"] = _save(fig, out / "path_3d.png")

    fig = _new(7.0, 6.0, left=0.1, right=0.1, bottom=0.1, top=0.3)
    ax = fig.add_subplot(projection="3d")
    if des is not None:
        ax.plot(des.values[:, 1], des.values[:, 0], des.t, label="desired", **_PATH_DESIRED)
    if act is not None:
        ax.plot(act.values[::10, 1], act.values[::10, 0], act.t[::10], label="actual", **_PATH_ACTUAL)
    ax.set_xlabel("y (m)")
    ax.set_ylabel("x (m)")
    ax.set_zlabel("time (s)")
    ax.set_title("(y, x, t) as fig. 14: actual (blue), desired (black)", fontsize=9)
    ax.legend(fontsize=8)
    files["path_yxt"] = _save(fig, out / "path_yxt.png")


def _errors(flight: Flight, m: dict[str, Any], out: Path, files: dict[str, Path]) -> None:
    from quadsim.study.metrics import ATTITUDE_AXES, POSITION_AXES, tracking_errors

    err = tracking_errors(flight)
    if err.t_pos is None and err.t_att is None:
        return
    fig = _new(12.0, 8.0, top=0.5, hspace=0.12)
    axes = fig.subplots(3, 2, sharex=True)
    t0 = m["start_s"]
    t1 = t0 + m["transient_s"]
    for col, (t, e, names, band, unit) in enumerate(
        (
            (err.t_pos, err.position, POSITION_AXES, m["bands"]["position_m"], "m"),
            (err.t_att, err.attitude, ATTITUDE_AXES, m["bands"]["attitude_rad"], "rad"),
        )
    ):
        for row, name in enumerate(names):
            ax = axes[row, col]
            if t is None or e is None:
                ax.text(0.5, 0.5, f"{name}: not recorded", ha="center", va="center", transform=ax.transAxes)
                continue
            _plot(ax, t, e[:, row], color="black", linewidth=1.0, label="desired - actual")
            ax.axhspan(-band, band, color="tab:green", alpha=0.15, label=f"band ±{band:.3g} {unit}")
            ax.axvspan(t0, t1, color="0.85", alpha=0.6, label="start transient")
            ax.set_ylabel(f"e_{name} ({unit})")
            ax.grid(True, alpha=0.3)
            if row == 0:
                ax.legend(fontsize=7, loc="upper right")
            if row == 2:
                ax.set_xlabel("time (s)")
    fig.suptitle("tracking error (desired - actual) at the position-loop stamps")
    files["error"] = _save(fig, out / "error.png")


def _rotors(flight: Flight, out: Path, files: dict[str, Path]) -> None:
    cmd, act = flight.motor_cmd, flight.rotor_speeds
    if cmd is None and act is None:
        return
    limits: list[tuple[str, float, float, str, str]] = []
    sc = flight.scenario
    if sc is not None:
        from quadsim.sim.config import graph_config

        nom = graph_config(sc, plugins=False).attitude.nominal
        v = sc.plant.vehicle
        same = (v.min_rotor_speed, v.max_rotor_speed) == (nom.min_rotor_speed, nom.max_rotor_speed)
        clips = sc.plant.motor.limits_enabled
        label = "limits (controller = plant)" if clips and same else "controller limits"
        limits.append((label, nom.min_rotor_speed, nom.max_rotor_speed, "red", ":"))
        if clips and not same:
            limits.append(("plant limits", v.min_rotor_speed, v.max_rotor_speed, "tab:purple", "-."))
    fig = _new(12.0, 7.0, top=0.5, hspace=0.2)
    axes = fig.subplots(2, 2, sharex=True)
    for i in range(4):
        ax = axes[i // 2, i % 2]
        if cmd is not None:
            _plot(ax, cmd.t, cmd.values[:, i], color="tab:blue", linewidth=0.9, label="commanded")
        if act is not None:
            _plot(ax, act.t, act.values[:, i], label="actual", **_ACTUAL)
        for label, lo, hi, color, style in limits:
            ax.axhline(lo, color=color, linestyle=style, linewidth=1.0, label=label)
            ax.axhline(hi, color=color, linestyle=style, linewidth=1.0)
        ax.set_title(f"rotor {i + 1}", fontsize=9)
        ax.set_ylabel("speed (rad/s)")
        ax.grid(True, alpha=0.3)
        if i >= 2:
            ax.set_xlabel("time (s)")
        if i == 0:
            ax.legend(fontsize=7, loc="best")
    fig.suptitle("rotor speeds" + ("" if limits else " (limits unknown: no scenario in the bag)"))
    files["rotors"] = _save(fig, out / "rotors.png")


def _adaptation(flight: Flight, m: dict[str, Any], out: Path, files: dict[str, Path]) -> None:
    from quadsim.study.metrics import ATTITUDE_AXES, POSITION_AXES

    loops = (
        ("position", flight.pos_estimate, POSITION_AXES, "m/s²"),
        ("attitude", flight.att_estimate, ATTITUDE_AXES, "rad/s²"),
    )
    if all(s is None for _, s, _, _ in loops):
        return
    fig = _new(12.0, 4.5, top=0.5)
    axes = fig.subplots(1, 2)
    for ax, (loop, s, names, unit) in zip(axes, loops, strict=True):
        if s is None:
            ax.text(0.5, 0.5, f"{loop} loop: not recorded", ha="center", va="center", transform=ax.transAxes)
            continue
        entry = (m.get("adaptation") or {}).get(loop) or {}
        for i, (name, color) in enumerate(zip(names, ("tab:red", "tab:green", "tab:blue"), strict=True)):
            _plot(ax, s.t, s.values[:, i], color=color, linewidth=1.0, label=f"θ̂ {name}")
            if entry.get("bounds"):
                ax.axhline(entry["bounds"][1][i], color=color, linestyle=":", linewidth=0.9)
        ax.set_title(
            f"{loop} loop estimates" + (" (dotted: projection bounds)" if entry.get("bounds") else "")
        )
        ax.set_xlabel("time (s)")
        ax.set_ylabel(f"estimate ({unit})")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    files["adaptation"] = _save(fig, out / "adaptation.png")


def _vector_panels(
    out: Path, name: str, title: str, panels: Sequence[tuple[Any, str, Sequence[str]]]
) -> Path | None:
    if all(s is None for s, _, _ in panels):
        return None
    fig = _new(12.0, 4.5, top=0.5)
    axes = fig.subplots(1, len(panels))
    for ax, (s, ylabel, labels) in zip(axes, panels, strict=True):
        if s is None:
            ax.text(0.5, 0.5, "not recorded", ha="center", va="center", transform=ax.transAxes)
            continue
        for i, label in enumerate(labels):
            _plot(ax, s.t, s.values[:, i], linewidth=1.0, label=label)
        ax.set_xlabel("time (s)")
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(title)
    return _save(fig, out / f"{name}.png")


def flight_figures(flight: Flight, m: dict[str, Any], out: Path) -> dict[str, Path]:
    """Draw every figure the flight has data for into ``out``; name -> PNG path, in report order.

    ``m`` is the flight's :func:`quadsim.study.metrics.metrics` (transient, bands, bounds).
    """
    out = Path(out)
    files: dict[str, Path] = {}
    _tracking(flight, out, files)
    _paths(flight, out, files)
    _errors(flight, m, out, files)
    _rotors(flight, out, files)
    _adaptation(flight, m, out, files)
    f = flight
    p = _vector_panels(
        out,
        "disturbance",
        "disturbance applied to the plant",
        (
            (f.dist_force, "force, world (N)", ("F_x", "F_y", "F_z")),
            (f.dist_torque, "torque, body (N m)", ("τ_x", "τ_y", "τ_z")),
        ),
    )
    if p is not None:
        files["disturbance"] = p
    thrust = None
    torque = None
    if f.wrench is not None:
        from quadsim.study.loader import Series

        thrust = Series(f.wrench.t, f.wrench.values[:, :1], f.wrench.topic)
        torque = Series(f.wrench.t, f.wrench.values[:, 1:], f.wrench.topic)
    elif f.thrust is not None:
        thrust = f.thrust
    p = _vector_panels(
        out,
        "wrench",
        "attitude-loop output (before saturation)",
        ((thrust, "thrust U1 (N)", ("U1",)), (torque, "torque (N m)", ("U2 roll", "U3 pitch", "U4 yaw"))),
    )
    if p is not None:
        files["wrench"] = p
    return files


def comparison_figure(flights: Sequence[Flight], names: Sequence[str], path: Path) -> Path | None:
    """Tracking errors of several flights overlaid (3 x 2: x, y, z in m; roll, pitch, yaw in rad)."""
    from quadsim.study.metrics import ATTITUDE_AXES, POSITION_AXES, tracking_errors

    errs = [tracking_errors(f) for f in flights]
    if all(e.t_pos is None and e.t_att is None for e in errs):
        return None
    fig = _new(12.0, 8.0, top=0.5, hspace=0.12)
    axes = fig.subplots(3, 2, sharex=True)
    for err, name in zip(errs, names, strict=True):
        for col, (t, e) in enumerate(((err.t_pos, err.position), (err.t_att, err.attitude))):
            if t is None or e is None:
                continue
            for row in range(3):
                _plot(axes[row, col], t, e[:, row], linewidth=1.0, label=name)
    for col, (names_, unit) in enumerate(((POSITION_AXES, "m"), (ATTITUDE_AXES, "rad"))):
        for row, axis in enumerate(names_):
            ax = axes[row, col]
            ax.set_ylabel(f"e_{axis} ({unit})")
            ax.grid(True, alpha=0.3)
            if row == 2:
                ax.set_xlabel("time (s)")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle("tracking error (desired - actual) of each bag")
    return _save(fig, Path(path))


# --------------------------------------------------------------------------------------------
# Several bags on shared axes
# --------------------------------------------------------------------------------------------


def bag_label(flight: Flight, name: str) -> str:
    """Legend entry of a bag: its name and controller (``name (adaptive)``)."""
    return f"{name} ({flight.controller or 'controller n/a'})"


def _style(k: int) -> dict[str, Any]:
    color, dash = OVERLAY_STYLES[k % len(OVERLAY_STYLES)]
    return {"color": color, "linestyle": dash, "linewidth": 1.2}


def _stride(n: int) -> int:
    """Every how many samples a path keeps (about MAX_POINTS of them)."""
    return max(1, math.ceil(n / MAX_POINTS))


def _first_desired(flights: Sequence[Flight], names: Sequence[str], get: Any) -> tuple[Any, str | None]:
    """(the desired data of the first bag that has it, that bag's name); ``get(flight)`` -> data or None."""
    for flight, name in zip(flights, names, strict=True):
        d = get(flight)
        if d is not None:
            return d, name
    return None, None


def _overlay_track(
    flights: Sequence[Flight], names: Sequence[str], track: tuple[str, str, str, int]
) -> Figure | None:
    name, symbol, unit, number = track
    data = [_track_data(f, name) for f in flights]
    desired, source = _first_desired(flights, names, lambda f: _track_data(f, name)[0])
    if desired is None and all(a is None for _, a in data):
        return None
    fig = _new(9.0, 4.2, top=0.3, right=0.2)
    ax = fig.add_subplot()
    if desired is not None:
        _plot(ax, *desired, label=f"desired {symbol}_d ({source})", **_DESIRED)
    for k, (flight, bag, (_, actual)) in enumerate(zip(flights, names, data, strict=True)):
        if actual is not None:
            _plot(ax, *actual, label=f"{symbol}: {bag_label(flight, bag)}", **_style(k))
    ax.set_xlabel("time (s)")
    ax.set_ylabel(f"{symbol} ({unit})")
    ax.set_title(
        f"{symbol} of every bag: desired (red, solid) and each bag's actual - cf. fig. {number}", fontsize=9
    )
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    return fig


def _overlay_error_norm(flights: Sequence[Flight], names: Sequence[str]) -> Figure | None:
    from quadsim.study.metrics import tracking_errors

    errs = [tracking_errors(f) for f in flights]
    if all(e.t_pos is None and e.t_att is None for e in errs):
        return None
    fig = _new(9.0, 6.5, top=0.5, hspace=0.15)
    axes = fig.subplots(2, 1, sharex=True)
    for k, (flight, bag, err) in enumerate(zip(flights, names, errs, strict=True)):
        label = bag_label(flight, bag)
        if err.t_pos is not None and err.position is not None:
            _plot(axes[0], err.t_pos, np.linalg.norm(err.position, axis=1), label=label, **_style(k))
        if err.t_att is not None and err.attitude is not None:
            _plot(axes[1], err.t_att, np.linalg.norm(err.attitude, axis=1), label=label, **_style(k))
    axes[0].set_ylabel("|p_d - p| (m)")
    axes[1].set_ylabel("|Θ_d - Θ| (rad)")
    axes[1].set_xlabel("time (s)")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        if ax.lines:
            ax.legend(fontsize=8, loc="best")
        else:
            ax.text(0.5, 0.5, "not recorded", ha="center", va="center", transform=ax.transAxes)
    fig.suptitle("tracking-error norm of every bag: position (top), attitude (bottom, yaw wrapped)")
    return fig


def _overlay_path(flights: Sequence[Flight], names: Sequence[str], three_d: bool) -> Figure | None:
    desired, source = _first_desired(flights, names, lambda f: f.ref_position)
    actual = [
        (k, f, n) for k, (f, n) in enumerate(zip(flights, names, strict=True)) if f.position is not None
    ]
    if desired is None and not actual:
        return None
    if three_d:
        fig = _new(7.5, 6.5, left=0.1, right=0.1, bottom=0.1, top=0.3)
        ax = fig.add_subplot(projection="3d")
    else:
        fig = _new(7.0, 6.5, top=0.3)
        ax = fig.add_subplot()
    cols = 3 if three_d else 2
    if desired is not None:
        d = desired.values[:: _stride(len(desired))]
        ax.plot(*(d[:, i] for i in range(cols)), label=f"desired ({source})", **_DESIRED)
    for k, f, n in actual:
        assert f.position is not None
        a = f.position.values[:: _stride(len(f.position))]
        ax.plot(*(a[:, i] for i in range(cols)), label=bag_label(f, n), **_style(k))
        if not three_d:
            ax.plot(a[0, 0], a[0, 1], "o", color=_style(k)["color"], markersize=4)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    if three_d:
        ax.set_zlabel("z (m)")
        ax.set_title("3-D paths: desired (red, solid), each bag's actual", fontsize=9)
    else:
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(
            "paths seen from above: desired (red, solid), each bag's actual (dot: start)", fontsize=9
        )
        ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    return fig


OVERLAYS = (
    *(f"overlay_{t[0]}" for t in _TRACKS),
    "overlay_error_norm",
    "overlay_path_top",
    "overlay_path_3d",
)
"""The overlay figures, in report order."""


def overlay_figure(flights: Sequence[Flight], names: Sequence[str], name: str) -> Figure | None:
    """One overlay figure (``name`` one of :data:`OVERLAYS`) of several bags, not saved; ``None``
    when no bag has its data. The desired trajectory is the first bag's (the first that has one
    when the first lacks it; the legend names the bag); ``names`` label the bags, with their
    controllers (:func:`bag_label`); the n-th bag is drawn in :data:`OVERLAY_STYLES` [n].

    Raises:
        KeyError: ``name`` is not an overlay.
    """
    for track in _TRACKS:
        if name == f"overlay_{track[0]}":
            return _overlay_track(flights, names, track)
    if name == "overlay_error_norm":
        return _overlay_error_norm(flights, names)
    if name in ("overlay_path_top", "overlay_path_3d"):
        return _overlay_path(flights, names, name == "overlay_path_3d")
    raise KeyError(name)


def overlay_figures(flights: Sequence[Flight], names: Sequence[str], out: Path) -> dict[str, Path]:
    """Every overlay figure (:data:`OVERLAYS`, see :func:`overlay_figure`) some bag has data for,
    saved as ``out/<name>.png``; name -> PNG path, in report order."""
    out = Path(out)
    files: dict[str, Path] = {}
    for name in OVERLAYS:
        fig = overlay_figure(flights, names, name)
        if fig is not None:
            files[name] = _save(fig, out / f"{name}.png")
    return files
