"""Tracking metrics of a recorded flight: :func:`metrics` reduces a :class:`quadsim.study.loader.Flight`
to a JSON-ready dict.

:func:`quadsim.study.analyze.analyze` loads several bags (:mod:`quadsim.study.loader`), takes their
metrics and writes, per bag, ``metrics.json``, the figures (:mod:`quadsim.study.figures`) and
``report.html`` (:mod:`quadsim.study.report`); :mod:`quadsim.study.tables` prints them.

Conventions of the metrics (also written into every metrics dict, key ``rules``):

- Times are the messages' own stamps (header stamp, simulation time), in s. Errors are desired
  minus actual at the position-loop stamps: reference position minus true position (m), attitude
  setpoint minus true ZYX attitude (rad, yaw wrapped to (-pi, pi]); the true state is the latest
  ``ground_truth/odom`` at or before each stamp (the same step in a quadsim bag).
- Settling time: the earliest stamp after which |e| stays within the band (5 cm for position,
  2 deg for attitude) to the end of the window; ``None`` when the last sample is outside.
- Start transient: ``min(5 s, 25 % of the run)`` unless ``transient`` is given; "after transient"
  statistics use the samples stamped at or after ``start + transient``.
- Integrals (effort, time at saturation) hold each sample until the next one (zero-order hold),
  the last one for one median sample interval.
- Messages lost per topic: the period is the median stamp interval; each interval of about
  m periods (rounded) means m - 1 messages missing.
- An adaptive estimate has converged when it changed by at most 1 % of its final magnitude over
  the last 10 % of the run.
- Rotor-speed saturation: a commanded speed at or beyond the min/max limit of the controller's
  nominal vehicle (within 1e-9 rad/s); actual speeds against the plant's limits when the plant
  clips them. Tilt clamp: an attitude setpoint with acos(cos phi_d cos theta_d) >= max_tilt - 1e-9.

Metrics that need a missing topic, or the scenario (a bag from ``ros2 bag record`` carries none),
are ``None`` and listed under ``not_available`` with the reason; nothing is invented.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from quadsim.study.loader import Flight, Series

__all__ = [
    "ATTITUDE_AXES",
    "ATTITUDE_BAND_RAD",
    "POSITION_AXES",
    "POSITION_BAND_M",
    "AnalysisError",
    "TrackingErrors",
    "default_transient",
    "lost_messages",
    "metrics",
    "tracking_errors",
]

POSITION_AXES = ("x", "y", "z")
ATTITUDE_AXES = ("roll", "pitch", "yaw")
POSITION_BAND_M = 0.05
"""Settling band of the position error, m."""
ATTITUDE_BAND_RAD = math.radians(2.0)
"""Settling band of the attitude error, rad (2 deg)."""
TRANSIENT_MAX_S = 5.0
"""Default start transient: at most this long, s ..."""
TRANSIENT_FRACTION = 0.25
"""... and at most this fraction of the run."""
CONVERGENCE_WINDOW = 0.10
"""Fraction of the run (at its end) over which an adaptive estimate must be steady."""
CONVERGENCE_TOLERANCE = 0.01
"""Largest change over that window, as a fraction of the final magnitude."""
LIMIT_TOLERANCE = 1e-9
"""Distance to a rotor-speed limit (rad/s) or to max_tilt (rad) that counts as at the limit."""

_RULES = {
    "error": "desired - actual at the position-loop stamps; attitude: setpoint - true ZYX Euler, "
    "yaw wrapped to (-pi, pi]",
    "settling": "earliest stamp after which |e| stays within the band to the end of the window "
    "(None: outside at the end)",
    "transient": f"first min({TRANSIENT_MAX_S:g} s, {TRANSIENT_FRACTION:.0%} of the run) unless given",
    "integrals": "zero-order hold of each sample to the next; the last held one median interval",
    "lost": "per topic: period = median stamp interval; an interval of m periods = m - 1 lost",
    "converged": f"changed by <= {CONVERGENCE_TOLERANCE:.0%} of the final magnitude over the last "
    f"{CONVERGENCE_WINDOW:.0%} of the run",
    "saturation": "commanded rotor speed at or beyond the controller nominal vehicle's min/max "
    f"(within {LIMIT_TOLERANCE:g} rad/s); actual speed against the plant's limits when it clips",
    "tilt_clamp": f"attitude setpoint with acos(cos phi_d cos theta_d) >= max_tilt - {LIMIT_TOLERANCE:g}",
}


class AnalysisError(ValueError):
    """An analysis argument is not acceptable (e.g. a negative transient)."""


def lost_messages(stamps_ns: np.ndarray) -> dict[str, Any]:
    """Gaps in one topic's stamp grid: ``count``, ``period_s`` (median interval; ``None`` with
    fewer than two distinct stamps), ``lost`` (each interval of m periods, rounded, counts
    m - 1) and ``duplicates`` (repeated stamps)."""
    s = np.unique(stamps_ns)
    out: dict[str, Any] = {"count": int(stamps_ns.size), "duplicates": int(stamps_ns.size - s.size)}
    if s.size < 2:
        return {**out, "period_s": None, "lost": 0}
    d = np.diff(s).astype(float)
    period = float(np.median(d))
    missing = np.rint(d / period).astype(np.int64) - 1
    return {**out, "period_s": period * 1e-9, "lost": int(np.clip(missing, 0, None).sum())}


def _hold_weights(t: np.ndarray) -> np.ndarray:
    """How long each sample is held (s): to the next one, the last for one median interval."""
    if t.size == 0:
        return t.copy()
    if t.size == 1:
        return np.zeros(1)
    d = np.diff(t)
    return np.append(d, np.median(d))


def _wrap(a: np.ndarray) -> np.ndarray:
    """Angles wrapped to (-pi, pi], rad."""
    return math.pi - np.remainder(math.pi - a, 2.0 * math.pi)


def _held_at(src: Series, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(mask of ``t`` with a sample of ``src`` at or before it, the values held there)."""
    idx = np.searchsorted(src.t, t + 1e-12, side="right") - 1
    ok = idx >= 0
    return ok, src.values[idx[ok]]


@dataclass(frozen=True, eq=False)
class TrackingErrors:
    """Errors at the position-loop stamps: ``t_pos`` (s) with ``position`` (n, 3) (m) and
    ``t_att`` (s) with ``attitude`` (n, 3) (rad, yaw wrapped). ``None`` when the topics lack."""

    t_pos: np.ndarray | None
    position: np.ndarray | None
    t_att: np.ndarray | None
    attitude: np.ndarray | None


def tracking_errors(flight: Flight) -> TrackingErrors:
    """Desired minus actual, at the reference stamps (position) and setpoint stamps (attitude)."""
    t_pos = e_pos = t_att = e_att = None
    if flight.ref_position is not None and flight.position is not None:
        ok, held = _held_at(flight.position, flight.ref_position.t)
        t_pos = flight.ref_position.t[ok]
        e_pos = flight.ref_position.values[ok] - held
    if flight.setpoint is not None and flight.attitude is not None:
        ok, held = _held_at(flight.attitude, flight.setpoint.t)
        t_att = flight.setpoint.t[ok]
        e_att = flight.setpoint.values[ok] - held
        e_att[:, 2] = _wrap(e_att[:, 2])
    return TrackingErrors(t_pos, e_pos, t_att, e_att)


def _f(x: float | np.floating | None) -> float | None:
    """A JSON-ready float (``None`` for a missing or non-finite value)."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def _axis_stats(t: np.ndarray, e: np.ndarray, band: float, t_from: float) -> dict[str, Any]:
    """RMSE, max |e|, final e, settling time (s) of one axis over the samples at t >= t_from."""
    mask = t >= t_from - 1e-12
    if not mask.any():
        return {"rmse": None, "max_abs": None, "final": None, "settling_time_s": None, "samples": 0}
    tt, ee = t[mask], e[mask]
    outside = np.abs(ee) > band
    if not outside.any():
        settle: float | None = float(tt[0])
    elif outside[-1]:
        settle = None
    else:
        settle = float(tt[np.flatnonzero(outside)[-1] + 1])
    return {
        "rmse": _f(np.sqrt(np.mean(ee**2))),
        "max_abs": _f(np.max(np.abs(ee))),
        "final": _f(ee[-1]),
        "settling_time_s": settle,
        "samples": int(tt.size),
    }


def _converged(t: np.ndarray, v: np.ndarray, window_start: float) -> list[bool]:
    mask = t >= window_start
    if not mask.any():
        mask[-1] = True
    w = v[mask]
    spread = w.max(axis=0) - w.min(axis=0)
    return [bool(s <= CONVERGENCE_TOLERANCE * abs(f)) for s, f in zip(spread, w[-1], strict=True)]


def _saturation(s: Series, lo: float, hi: float, run: float) -> dict[str, Any]:
    """Time (s) any rotor (and each rotor) is at or beyond [lo, hi] (rad/s)."""
    w = _hold_weights(s.t)
    at_hi = s.values >= hi - LIMIT_TOLERANCE
    at_lo = s.values <= lo + LIMIT_TOLERANCE
    any_sat = (at_hi | at_lo).any(axis=1)
    time = float(np.sum(w[any_sat]))
    return {
        "limits_rad_s": [lo, hi],
        "time_s": time,
        "fraction": _f(time / run) if run > 0 else None,
        "time_at_max_s": float(np.sum(w[at_hi.any(axis=1)])),
        "time_at_min_s": float(np.sum(w[at_lo.any(axis=1)])),
        "per_rotor_s": [float(np.sum(w[at_hi[:, i] | at_lo[:, i]])) for i in range(s.values.shape[1])],
        "samples": int(np.count_nonzero(any_sat)),
        "topic": s.topic,
    }


def default_transient(duration: float) -> float:
    """The start transient (s) excluded from "after transient" statistics: min(5 s, 25 % of the run)."""
    return min(TRANSIENT_MAX_S, TRANSIENT_FRACTION * duration)


def _warnings(flight: Flight, complete: bool | None, duration: float) -> list[str]:
    """What makes the metrics cover less than the run: a truncated (recovered) bag, a damaged one,
    an early end."""
    sc = flight.scenario
    asked = f" of the scenario's {sc.duration:g} s" if sc is not None else ""
    out = []
    if flight.recovered:
        head = (
            "the bag is truncated (recovered): its writer did not close it (killed, or the file cut "
            f"short) and it was read up to its last complete chunk, t = {flight.end_s:.3f} s"
        )
        if complete is True:
            out.append(head + f"; that covers the whole run{asked}")
        else:
            out.append(
                head + f". The bag ends early: the metrics cover only the recovered {duration:.3f} s{asked}"
            )
    if flight.damage:
        lost = f"; {flight.lost} of the messages its summary counts are lost" if flight.lost else ""
        out.append(f"the bag is damaged: {len(flight.damage)} part(s) could not be used{lost}; the metrics "
                   "cover what is readable")  # fmt: skip
        out += [f"damaged: {d}" for d in flight.damage]
    if complete is False and not flight.recovered:
        out.append(f"the run ended early, at {duration:.3f} s{asked}: the metrics cover that part only")
    return out


def metrics(flight: Flight, *, transient: float | None = None) -> dict[str, Any]:
    """The metrics of one flight as a JSON-ready dict (see the module docstring for the rules).

    Top level: ``bag``, ``scenario``, ``controller``, ``mode``, ``namespace``, ``recovered``,
    ``damage`` (one line per damaged part), ``lost``,
    ``duration_s``, ``start_s``, ``end_s``, ``complete``, ``transient_s``, ``bands``,
    ``position_rmse_m``/``position_max_error_m``/``position_final_error_m`` ({x, y, z}, m, whole
    run), ``attitude_rmse_rad``/``attitude_max_error_rad``/``attitude_final_error_rad`` ({roll,
    pitch, yaw}, rad), the same after the transient (``*_after_transient``), ``axes`` (every
    statistic per axis, ``whole`` and ``after_transient``), ``peak_thrust_N``, ``peak_tilt_rad``,
    ``effort``, ``rotor_saturation``, ``tilt_clamps``, ``adaptation``, ``messages``,
    ``not_available`` (metric -> reason), ``warnings`` (the bag is truncated / the run ended
    before the scenario's duration: the metrics cover less than the run), ``notes`` (what the
    reader noticed), ``rules``.

    Args:
        transient: start transient, s (>= 0); default ``min(5 s, 25 % of the run)``.

    Raises:
        AnalysisError: ``transient`` negative or not finite.
    """
    if transient is not None and not (math.isfinite(transient) and transient >= 0.0):
        raise AnalysisError(f"transient must be a finite number of seconds >= 0, got {transient!r}")
    na: dict[str, str] = {}
    duration = flight.duration_s
    start = flight.start_s
    tr = default_transient(duration) if transient is None else float(transient)
    sc = flight.scenario
    out: dict[str, Any] = {
        "bag": str(flight.path),
        "scenario": flight.scenario_name,
        "controller": flight.controller,
        "mode": flight.mode,
        "namespace": None if flight.namespace is None else (flight.namespace or "/"),
        "recovered": flight.recovered,
        "damage": list(flight.damage),
        "lost": flight.lost,
        "duration_s": duration,
        "start_s": start,
        "end_s": flight.end_s,
        "scenario_duration_s": sc.duration if sc else None,
        "complete": None,
        "transient_s": tr,
        "transient_rule": "given" if transient is not None else _RULES["transient"],
        "bands": {"position_m": POSITION_BAND_M, "attitude_rad": ATTITUDE_BAND_RAD, "attitude_deg": 2.0},
    }
    if sc is not None:
        out["complete"] = bool(duration >= sc.duration - 0.5 * max(flight.step_s, sc.dt))
    else:
        na["complete"] = "no scenario in the bag"

    # -- tracking ---------------------------------------------------------------------------
    err = tracking_errors(flight)
    axes: dict[str, Any] = {}
    groups = (
        (
            "position",
            POSITION_AXES,
            err.t_pos,
            err.position,
            POSITION_BAND_M,
            "m",
            "reference, ground_truth/odom",
        ),
        (
            "attitude",
            ATTITUDE_AXES,
            err.t_att,
            err.attitude,
            ATTITUDE_BAND_RAD,
            "rad",
            "attitude_setpoint, ground_truth/odom",
        ),
    )
    for group, names, t, e, band, unit, needs in groups:
        if t is None or e is None or t.size == 0:
            for stat in ("rmse", "max_error", "final_error"):
                for suffix in ("", "_after_transient"):
                    out[f"{group}_{stat}{suffix}_{unit}"] = None
            na[f"{group}_errors"] = f"{group}_*_{unit} need the topics {needs}"
            continue
        for i, axis in enumerate(names):
            axes[axis] = {
                "unit": unit,
                "band": band,
                "whole": _axis_stats(t, e[:, i], band, -math.inf),
                "after_transient": _axis_stats(t, e[:, i], band, start + tr),
            }
        for stat, key in (("rmse", "rmse"), ("max_error", "max_abs"), ("final_error", "final")):
            for suffix, part in (("", "whole"), ("_after_transient", "after_transient")):
                out[f"{group}_{stat}{suffix}_{unit}"] = {a: axes[a][part][key] for a in names}
    out["axes"] = axes

    out["peak_thrust_N"] = None
    src = flight.thrust if flight.thrust is not None else flight.wrench
    if src is not None:
        out["peak_thrust_N"] = _f(np.max(src.values[:, 0]))
    else:
        na["peak_thrust_N"] = "needs thrust_setpoint or wrench_cmd"
    out["peak_tilt_rad"] = None
    if flight.attitude is not None:
        a = flight.attitude.values
        out["peak_tilt_rad"] = _f(np.max(np.arccos(np.clip(np.cos(a[:, 0]) * np.cos(a[:, 1]), -1, 1))))
    else:
        na["peak_tilt_rad"] = "needs ground_truth/odom"

    # -- effort -------------------------------------------------------------------------------
    effort: dict[str, Any] | None = None
    if flight.wrench is not None or flight.thrust is not None:
        effort = {}
        u1 = flight.wrench if flight.wrench is not None else flight.thrust
        assert u1 is not None
        effort["thrust_integral_Ns"] = _f(np.sum(_hold_weights(u1.t) * u1.values[:, 0]))
        effort["thrust_topic"] = u1.topic
        if flight.wrench is not None:
            w = _hold_weights(flight.wrench.t)
            tau = flight.wrench.values[:, 1:4]
            effort["torque_norm_integral_Nms"] = _f(np.sum(w * np.linalg.norm(tau, axis=1)))
            effort["torque_abs_integral_Nms"] = {
                a: _f(np.sum(w * np.abs(tau[:, i]))) for i, a in enumerate(ATTITUDE_AXES)
            }
        else:
            effort["torque_norm_integral_Nms"] = None
            na["effort.torque_norm_integral_Nms"] = "needs wrench_cmd"
    else:
        na["effort"] = "needs wrench_cmd or thrust_setpoint"
    out["effort"] = effort

    # -- limits (need the scenario) -------------------------------------------------------------
    sat: dict[str, Any] | None = None
    tilt: dict[str, Any] | None = None
    g = None
    if sc is not None:
        from quadsim.sim.config import graph_config

        g = graph_config(sc, plugins=False)
    if g is None:
        na["rotor_saturation"] = "no scenario in the bag (the limits are the scenario's)"
        na["tilt_clamps"] = "no scenario in the bag (max_tilt is the scenario's)"
    else:
        assert sc is not None
        if flight.motor_cmd is not None:
            nom = g.attitude.nominal
            sat = {
                "mixer_limits": g.attitude.controller.mixer_limits,
                "commanded": _saturation(
                    flight.motor_cmd, nom.min_rotor_speed, nom.max_rotor_speed, duration
                ),
            }
            if sc.plant.motor.limits_enabled and flight.rotor_speeds is not None:
                v = sc.plant.vehicle
                sat["actual"] = _saturation(
                    flight.rotor_speeds, v.min_rotor_speed, v.max_rotor_speed, duration
                )
            else:
                sat["actual"] = None
                na["rotor_saturation.actual"] = (
                    "the plant does not clip rotor speeds"
                    if not sc.plant.motor.limits_enabled
                    else "needs ground_truth/rotor_speeds"
                )
        else:
            na["rotor_saturation"] = "needs motor_cmd"
        if flight.setpoint is not None:
            max_tilt = g.position.controller.max_tilt
            sp = flight.setpoint.values
            at = np.arccos(np.clip(np.cos(sp[:, 0]) * np.cos(sp[:, 1]), -1, 1)) >= max_tilt - LIMIT_TOLERANCE
            tilt = {
                "max_tilt_rad": max_tilt,
                "count": int(np.count_nonzero(at)),
                "of": len(flight.setpoint),
                "time_s": float(np.sum(_hold_weights(flight.setpoint.t)[at])),
            }
        else:
            na["tilt_clamps"] = "needs attitude_setpoint"
    out["rotor_saturation"] = sat
    out["tilt_clamps"] = tilt

    # -- adaptation ---------------------------------------------------------------------------
    adaptation: dict[str, Any] = {}
    window_start = flight.end_s - CONVERGENCE_WINDOW * duration
    for loop, s, unit, names in (
        ("position", flight.pos_estimate, "m/s^2", POSITION_AXES),
        ("attitude", flight.att_estimate, "rad/s^2", ATTITUDE_AXES),
    ):
        if s is None:
            adaptation[loop] = None
            na[f"adaptation.{loop}"] = (
                f"needs {'position_ctrl' if loop == 'position' else 'attitude_ctrl'}/adaptation"
            )
            continue
        final = s.values[-1]
        entry: dict[str, Any] = {
            "unit": unit,
            "final": {a: _f(final[i]) for i, a in enumerate(names)},
            "converged": dict(zip(names, _converged(s.t, s.values, window_start), strict=True)),
            "enabled": None,
            "at_bound": None,
        }
        if g is not None:
            ap = (g.position if loop == "position" else g.attitude).controller.adaptive
            entry["enabled"] = ap.enabled
            entry["bounds"] = [list(ap.minimum), list(ap.maximum)]
            entry["at_bound"] = {
                a: bool(
                    final[i] >= ap.maximum[i] - LIMIT_TOLERANCE or final[i] <= ap.minimum[i] + LIMIT_TOLERANCE
                )
                for i, a in enumerate(names)
            }
        adaptation[loop] = entry
    out["adaptation"] = adaptation

    # -- messages -----------------------------------------------------------------------------
    per_topic = {name: lost_messages(st) for name, st in flight.stamps.items()}
    out["messages"] = {
        "total": int(sum(v["count"] for v in per_topic.values())),
        "topics": len(per_topic),
        "lost_total": int(sum(v["lost"] for v in per_topic.values())),
        "per_topic": per_topic,
    }
    out["lockstep_timeouts"] = flight.lockstep_timeouts
    if flight.lockstep_timeouts is None:
        na["lockstep_timeouts"] = "not in the bag (direct mode has no lockstep; not a quadsim graph run)"
    out["not_available"] = na
    out["warnings"] = _warnings(flight, out["complete"], duration)
    out["notes"] = list(flight.notes)
    out["rules"] = dict(_RULES)
    return out


