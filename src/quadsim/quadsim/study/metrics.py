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

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from quadsim.study.loader import Flight, Series

__all__ = [
    "ATTITUDE_AXES",
    "ATTITUDE_BAND_RAD",
    "POSITION_AXES",
    "POSITION_BAND_M",
    "AdaptationLoop",
    "AnalysisError",
    "AxisMetrics",
    "AxisStats",
    "Bands",
    "Effort",
    "Messages",
    "Metrics",
    "RotorSaturation",
    "Saturation",
    "TiltClamps",
    "TopicMessages",
    "TrackingErrors",
    "default_transient",
    "flight_metrics",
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


def _topic_messages(stamps_ns: np.ndarray) -> TopicMessages:
    s = np.unique(stamps_ns)
    count, duplicates = int(stamps_ns.size), int(stamps_ns.size - s.size)
    if s.size < 2:
        return TopicMessages(count, duplicates, None, 0)
    d = np.diff(s).astype(float)
    period = float(np.median(d))
    missing = np.rint(d / period).astype(np.int64) - 1
    return TopicMessages(count, duplicates, period * 1e-9, int(np.clip(missing, 0, None).sum()))


def lost_messages(stamps_ns: np.ndarray) -> dict[str, Any]:
    """Gaps in one topic's stamp grid: ``count``, ``period_s`` (median interval; ``None`` with
    fewer than two distinct stamps), ``lost`` (each interval of m periods, rounded, counts
    m - 1) and ``duplicates`` (repeated stamps)."""
    return _topic_messages(stamps_ns).to_dict()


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


# --------------------------------------------------------------------------------------------
# The metrics value
# --------------------------------------------------------------------------------------------

_OMIT_NONE = {"omit_none": True}
"""Field metadata: the key is left out of :meth:`Metrics.to_dict` when the value is None."""


def _plain(value: Any) -> Any:
    """The JSON form of a metrics value: dataclasses as dicts in field order, recursively."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {
            f.name: _plain(getattr(value, f.name))
            for f in dataclasses.fields(value)
            if not (f.metadata.get("omit_none") and getattr(value, f.name) is None)
        }
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_plain(v) for v in value]
    return value


class _Plain:
    """:meth:`to_dict`: the JSON-ready dict of the value (what ``metrics.json`` holds)."""

    def to_dict(self) -> dict[str, Any]:
        return _plain(self)


@dataclass(frozen=True)
class AxisStats(_Plain):
    """One axis over a window: RMSE, max |e|, final e (the axis' unit), settling time (s)."""

    rmse: float | None
    max_abs: float | None
    final: float | None
    settling_time_s: float | None
    """None: outside the band at the end (or no samples)."""
    samples: int


@dataclass(frozen=True)
class AxisMetrics(_Plain):
    """One axis' statistics over the whole run and after the transient."""

    unit: str
    """``"m"`` (x, y, z) or ``"rad"`` (roll, pitch, yaw)."""
    band: float
    """Settling band, in ``unit``."""
    whole: AxisStats
    after_transient: AxisStats


@dataclass(frozen=True)
class Bands(_Plain):
    """The settling bands."""

    position_m: float
    attitude_rad: float
    attitude_deg: float


@dataclass(frozen=True)
class Effort(_Plain):
    """Control effort: integrals of the zero-order-held samples."""

    thrust_integral_Ns: float | None
    thrust_topic: str
    """The topic U1 was taken from (``wrench_cmd``, else ``thrust_setpoint``)."""
    torque_norm_integral_Nms: float | None
    """None without ``wrench_cmd``."""
    torque_abs_integral_Nms: dict[str, float | None] | None = field(default=None, metadata=_OMIT_NONE)
    """Per attitude axis (absent without ``wrench_cmd``)."""


@dataclass(frozen=True)
class Saturation(_Plain):
    """Time rotor speeds spend at or beyond their limits (rad/s), s."""

    limits_rad_s: list[float]
    time_s: float
    """Any rotor at a limit."""
    fraction: float | None
    """Of the run (None: a run of no duration)."""
    time_at_max_s: float
    time_at_min_s: float
    per_rotor_s: list[float]
    samples: int
    topic: str


@dataclass(frozen=True)
class RotorSaturation(_Plain):
    """Commanded speeds against the controller's nominal limits, actual ones against the plant's."""

    mixer_limits: Any
    """The attitude controller's ``mixer_limits`` setting."""
    commanded: Saturation
    actual: Saturation | None
    """None when the plant does not clip rotor speeds or ``ground_truth/rotor_speeds`` lacks."""


@dataclass(frozen=True)
class TiltClamps(_Plain):
    """Attitude setpoints at the position controller's tilt limit."""

    max_tilt_rad: float
    count: int
    of: int
    time_s: float


@dataclass(frozen=True)
class AdaptationLoop(_Plain):
    """One loop's adaptive bound estimates at the end of the run."""

    unit: str
    final: dict[str, float | None]
    converged: dict[str, bool]
    enabled: bool | None
    """None without the scenario."""
    at_bound: dict[str, bool] | None
    bounds: list[list[float]] | None = field(default=None, metadata=_OMIT_NONE)
    """``[minimum, maximum]`` per axis (absent without the scenario)."""


@dataclass(frozen=True)
class TopicMessages(_Plain):
    """One topic's stamp grid (see :func:`lost_messages`)."""

    count: int
    duplicates: int
    period_s: float | None
    lost: int


@dataclass(frozen=True)
class Messages(_Plain):
    """Message counts and losses over every topic of the bag."""

    total: int
    topics: int
    lost_total: int
    per_topic: dict[str, TopicMessages]


@dataclass(frozen=True)
class Metrics(_Plain):
    """The metrics of one flight (see the module docstring for the rules); :meth:`to_dict` is its
    JSON form, the keys in this order. Errors per axis are dicts ``{x, y, z}`` (m) or ``{roll,
    pitch, yaw}`` (rad), None when the topics lack."""

    bag: str
    scenario: str | None
    controller: str | None
    mode: str | None
    namespace: str | None
    recovered: bool
    damage: list[str]
    lost: int | None
    duration_s: float
    start_s: float
    end_s: float
    scenario_duration_s: float | None
    complete: bool | None
    transient_s: float
    transient_rule: str
    bands: Bands
    position_rmse_m: dict[str, float | None] | None
    position_rmse_after_transient_m: dict[str, float | None] | None
    position_max_error_m: dict[str, float | None] | None
    position_max_error_after_transient_m: dict[str, float | None] | None
    position_final_error_m: dict[str, float | None] | None
    position_final_error_after_transient_m: dict[str, float | None] | None
    attitude_rmse_rad: dict[str, float | None] | None
    attitude_rmse_after_transient_rad: dict[str, float | None] | None
    attitude_max_error_rad: dict[str, float | None] | None
    attitude_max_error_after_transient_rad: dict[str, float | None] | None
    attitude_final_error_rad: dict[str, float | None] | None
    attitude_final_error_after_transient_rad: dict[str, float | None] | None
    axes: dict[str, AxisMetrics]
    peak_thrust_N: float | None
    peak_tilt_rad: float | None
    effort: Effort | None
    rotor_saturation: RotorSaturation | None
    tilt_clamps: TiltClamps | None
    adaptation: dict[str, AdaptationLoop | None]
    """``position`` (m/s^2) and ``attitude`` (rad/s^2); None when the topic lacks."""
    messages: Messages
    lockstep_timeouts: int | None
    not_available: dict[str, str]
    """Metric -> why it is None."""
    warnings: list[str]
    """What makes the metrics cover less than the run (truncated, damaged, ended early)."""
    notes: list[str]
    rules: dict[str, str]


def _axis_stats(t: np.ndarray, e: np.ndarray, band: float, t_from: float) -> AxisStats:
    """RMSE, max |e|, final e, settling time (s) of one axis over the samples at t >= t_from."""
    mask = t >= t_from - 1e-12
    if not mask.any():
        return AxisStats(None, None, None, None, 0)
    tt, ee = t[mask], e[mask]
    outside = np.abs(ee) > band
    if not outside.any():
        settle: float | None = float(tt[0])
    elif outside[-1]:
        settle = None
    else:
        settle = float(tt[np.flatnonzero(outside)[-1] + 1])
    return AxisStats(
        _f(np.sqrt(np.mean(ee**2))), _f(np.max(np.abs(ee))), _f(ee[-1]), settle, int(tt.size)
    )


def _converged(t: np.ndarray, v: np.ndarray, window_start: float) -> list[bool]:
    mask = t >= window_start
    if not mask.any():
        mask[-1] = True
    w = v[mask]
    spread = w.max(axis=0) - w.min(axis=0)
    return [bool(s <= CONVERGENCE_TOLERANCE * abs(f)) for s, f in zip(spread, w[-1], strict=True)]


def _saturation(s: Series, lo: float, hi: float, run: float) -> Saturation:
    """Time (s) any rotor (and each rotor) is at or beyond [lo, hi] (rad/s)."""
    w = _hold_weights(s.t)
    at_hi = s.values >= hi - LIMIT_TOLERANCE
    at_lo = s.values <= lo + LIMIT_TOLERANCE
    any_sat = (at_hi | at_lo).any(axis=1)
    time = float(np.sum(w[any_sat]))
    return Saturation(
        limits_rad_s=[lo, hi],
        time_s=time,
        fraction=_f(time / run) if run > 0 else None,
        time_at_max_s=float(np.sum(w[at_hi.any(axis=1)])),
        time_at_min_s=float(np.sum(w[at_lo.any(axis=1)])),
        per_rotor_s=[float(np.sum(w[at_hi[:, i] | at_lo[:, i]])) for i in range(s.values.shape[1])],
        samples=int(np.count_nonzero(any_sat)),
        topic=s.topic,
    )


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


_STATS = (("rmse", "rmse"), ("max_error", "max_abs"), ("final_error", "final"))
_PARTS = (("", "whole"), ("_after_transient", "after_transient"))


def _tracking(
    flight: Flight, t_from: float, na: dict[str, str]
) -> tuple[dict[str, dict[str, float | None] | None], dict[str, AxisMetrics]]:
    """(the per-group error dicts ``position_rmse_m``..., the statistics per axis)."""
    err = tracking_errors(flight)
    groups = (
        ("position", POSITION_AXES, err.t_pos, err.position, POSITION_BAND_M, "m",
         "reference, ground_truth/odom"),
        ("attitude", ATTITUDE_AXES, err.t_att, err.attitude, ATTITUDE_BAND_RAD, "rad",
         "attitude_setpoint, ground_truth/odom"),
    )  # fmt: skip
    out: dict[str, dict[str, float | None] | None] = {}
    axes: dict[str, AxisMetrics] = {}
    for group, names, t, e, band, unit, needs in groups:
        if t is None or e is None or t.size == 0:
            for stat, _ in _STATS:
                for suffix, _ in _PARTS:
                    out[f"{group}_{stat}{suffix}_{unit}"] = None
            na[f"{group}_errors"] = f"{group}_*_{unit} need the topics {needs}"
            continue
        for i, axis in enumerate(names):
            axes[axis] = AxisMetrics(
                unit, band, _axis_stats(t, e[:, i], band, -math.inf), _axis_stats(t, e[:, i], band, t_from)
            )
        for stat, attr in _STATS:
            for suffix, part in _PARTS:
                values = {a: getattr(getattr(axes[a], part), attr) for a in names}
                out[f"{group}_{stat}{suffix}_{unit}"] = values
    return out, axes


def _effort(flight: Flight, na: dict[str, str]) -> Effort | None:
    u1 = flight.wrench if flight.wrench is not None else flight.thrust
    if u1 is None:
        na["effort"] = "needs wrench_cmd or thrust_setpoint"
        return None
    thrust = _f(np.sum(_hold_weights(u1.t) * u1.values[:, 0]))
    if flight.wrench is None:
        na["effort.torque_norm_integral_Nms"] = "needs wrench_cmd"
        return Effort(thrust, u1.topic, None)
    w = _hold_weights(flight.wrench.t)
    tau = flight.wrench.values[:, 1:4]
    return Effort(
        thrust,
        u1.topic,
        _f(np.sum(w * np.linalg.norm(tau, axis=1))),
        {a: _f(np.sum(w * np.abs(tau[:, i]))) for i, a in enumerate(ATTITUDE_AXES)},
    )


def _limits(
    flight: Flight, g: Any, duration: float, na: dict[str, str]
) -> tuple[RotorSaturation | None, TiltClamps | None]:
    """Rotor saturation and tilt clamps, against the scenario's limits (``g``: its graph config)."""
    if g is None:
        na["rotor_saturation"] = "no scenario in the bag (the limits are the scenario's)"
        na["tilt_clamps"] = "no scenario in the bag (max_tilt is the scenario's)"
        return None, None
    sc = flight.scenario
    assert sc is not None
    sat = tilt = None
    if flight.motor_cmd is not None:
        nom = g.attitude.nominal
        commanded = _saturation(flight.motor_cmd, nom.min_rotor_speed, nom.max_rotor_speed, duration)
        actual = None
        if sc.plant.motor.limits_enabled and flight.rotor_speeds is not None:
            v = sc.plant.vehicle
            actual = _saturation(flight.rotor_speeds, v.min_rotor_speed, v.max_rotor_speed, duration)
        else:
            na["rotor_saturation.actual"] = (
                "the plant does not clip rotor speeds"
                if not sc.plant.motor.limits_enabled
                else "needs ground_truth/rotor_speeds"
            )
        sat = RotorSaturation(g.attitude.controller.mixer_limits, commanded, actual)
    else:
        na["rotor_saturation"] = "needs motor_cmd"
    if flight.setpoint is not None:
        max_tilt = g.position.controller.max_tilt
        sp = flight.setpoint.values
        at = np.arccos(np.clip(np.cos(sp[:, 0]) * np.cos(sp[:, 1]), -1, 1)) >= max_tilt - LIMIT_TOLERANCE
        held = float(np.sum(_hold_weights(flight.setpoint.t)[at]))
        tilt = TiltClamps(max_tilt, int(np.count_nonzero(at)), len(flight.setpoint), held)
    else:
        na["tilt_clamps"] = "needs attitude_setpoint"
    return sat, tilt


def _adaptation(
    flight: Flight, g: Any, duration: float, na: dict[str, str]
) -> dict[str, AdaptationLoop | None]:
    out: dict[str, AdaptationLoop | None] = {}
    window_start = flight.end_s - CONVERGENCE_WINDOW * duration
    for loop, s, unit, names in (
        ("position", flight.pos_estimate, "m/s^2", POSITION_AXES),
        ("attitude", flight.att_estimate, "rad/s^2", ATTITUDE_AXES),
    ):
        if s is None:
            out[loop] = None
            na[f"adaptation.{loop}"] = (
                f"needs {'position_ctrl' if loop == 'position' else 'attitude_ctrl'}/adaptation"
            )
            continue
        final = s.values[-1]
        enabled = at_bound = bounds = None
        if g is not None:
            ap = (g.position if loop == "position" else g.attitude).controller.adaptive
            enabled = ap.enabled
            bounds = [list(ap.minimum), list(ap.maximum)]
            at_bound = {
                a: bool(
                    final[i] >= ap.maximum[i] - LIMIT_TOLERANCE or final[i] <= ap.minimum[i] + LIMIT_TOLERANCE
                )
                for i, a in enumerate(names)
            }
        out[loop] = AdaptationLoop(
            unit,
            {a: _f(final[i]) for i, a in enumerate(names)},
            dict(zip(names, _converged(s.t, s.values, window_start), strict=True)),
            enabled,
            at_bound,
            bounds,
        )
    return out


def flight_metrics(flight: Flight, *, transient: float | None = None) -> Metrics:
    """The metrics of one flight (see the module docstring for the rules).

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
    complete = None
    if sc is not None:
        complete = bool(duration >= sc.duration - 0.5 * max(flight.step_s, sc.dt))
    else:
        na["complete"] = "no scenario in the bag"
    errors, axes = _tracking(flight, start + tr, na)
    peak_thrust = peak_tilt = None
    src = flight.thrust if flight.thrust is not None else flight.wrench
    if src is not None:
        peak_thrust = _f(np.max(src.values[:, 0]))
    else:
        na["peak_thrust_N"] = "needs thrust_setpoint or wrench_cmd"
    if flight.attitude is not None:
        a = flight.attitude.values
        peak_tilt = _f(np.max(np.arccos(np.clip(np.cos(a[:, 0]) * np.cos(a[:, 1]), -1, 1))))
    else:
        na["peak_tilt_rad"] = "needs ground_truth/odom"
    effort = _effort(flight, na)
    g = None
    if sc is not None:
        from quadsim.sim.config import graph_config

        g = graph_config(sc, plugins=False)
    sat, tilt = _limits(flight, g, duration, na)
    adaptation = _adaptation(flight, g, duration, na)
    per_topic = {name: _topic_messages(st) for name, st in flight.stamps.items()}
    messages = Messages(
        int(sum(v.count for v in per_topic.values())),
        len(per_topic),
        int(sum(v.lost for v in per_topic.values())),
        per_topic,
    )
    if flight.lockstep_timeouts is None:
        na["lockstep_timeouts"] = "not in the bag (direct mode has no lockstep; not a quadsim graph run)"
    return Metrics(
        bag=str(flight.path),
        scenario=flight.scenario_name,
        controller=flight.controller,
        mode=flight.mode,
        namespace=None if flight.namespace is None else (flight.namespace or "/"),
        recovered=flight.recovered,
        damage=list(flight.damage),
        lost=flight.lost,
        duration_s=duration,
        start_s=start,
        end_s=flight.end_s,
        scenario_duration_s=sc.duration if sc else None,
        complete=complete,
        transient_s=tr,
        transient_rule="given" if transient is not None else _RULES["transient"],
        bands=Bands(POSITION_BAND_M, ATTITUDE_BAND_RAD, 2.0),
        **errors,  # type: ignore[arg-type]
        axes=axes,
        peak_thrust_N=peak_thrust,
        peak_tilt_rad=peak_tilt,
        effort=effort,
        rotor_saturation=sat,
        tilt_clamps=tilt,
        adaptation=adaptation,
        messages=messages,
        lockstep_timeouts=flight.lockstep_timeouts,
        not_available=na,
        warnings=_warnings(flight, complete, duration),
        notes=list(flight.notes),
        rules=dict(_RULES),
    )


def metrics(flight: Flight, *, transient: float | None = None) -> dict[str, Any]:
    """:func:`flight_metrics` as its JSON-ready dict (:meth:`Metrics.to_dict`: what ``metrics.json``
    holds, what the report, the figures and :mod:`quadsim.study.tables` read).

    Raises:
        AnalysisError: ``transient`` negative or not finite.
    """
    return flight_metrics(flight, transient=transient).to_dict()
