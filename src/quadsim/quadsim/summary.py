"""The one-screen summary of a flight (the same for every mode)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from quad_dynamics.core import Status
from quadsim.flight import FlightResult

__all__ = ["Summary", "format_summary", "summarize"]


@dataclass(frozen=True)
class Summary:
    """Tracking and effort figures of one run (position-loop samples)."""

    scenario: str
    controller: str
    status: str
    end_time: float
    """s."""
    position_rmse: tuple[float, float, float]
    """m, reference minus true position, whole run."""
    position_max: tuple[float, float, float]
    """m."""
    position_final: tuple[float, float, float]
    """m, at the last sample."""
    attitude_rmse: tuple[float, float, float]
    """rad, attitude setpoint minus true attitude (yaw wrapped)."""
    peak_thrust: float
    """N, largest U1 setpoint."""
    peak_tilt: float
    """rad, largest true tilt from vertical."""
    tilt_clamps: int
    mixer_saturations: int
    attitude_updates: int
    position_estimate: tuple[float, float, float]
    attitude_estimate: tuple[float, float, float]
    wall_time: float
    """s."""
    real_time_factor: float


def summarize(result: FlightResult) -> Summary:
    """Reduce a flight's log to its summary."""
    log = result.log
    sc = result.scenario
    if log.t:
        p = np.asarray(log.position)
        r = np.asarray(log.reference)
        e = np.asarray(log.euler)
        s = np.asarray(log.setpoint)
        err = r - p
        aerr = s - e
        aerr[:, 2] = np.remainder(aerr[:, 2] + math.pi, 2 * math.pi) - math.pi
        tilt = np.arccos(np.clip(np.cos(e[:, 0]) * np.cos(e[:, 1]), -1.0, 1.0))
        pos_rmse = tuple(float(v) for v in np.sqrt(np.mean(err**2, axis=0)))
        pos_max = tuple(float(v) for v in np.max(np.abs(err), axis=0))
        pos_final = tuple(float(v) for v in err[-1])
        att_rmse = tuple(float(v) for v in np.sqrt(np.mean(aerr**2, axis=0)))
        peak_thrust = float(np.max(log.thrust))
        peak_tilt = float(np.max(tilt))
    else:
        nan3 = (math.nan, math.nan, math.nan)
        pos_rmse = pos_max = pos_final = att_rmse = nan3
        peak_thrust = peak_tilt = math.nan
    return Summary(
        scenario=sc.name,
        controller=sc.controller.type,
        status=result.status.value,
        end_time=result.end_time,
        position_rmse=pos_rmse,  # type: ignore[arg-type]
        position_max=pos_max,  # type: ignore[arg-type]
        position_final=pos_final,  # type: ignore[arg-type]
        attitude_rmse=att_rmse,  # type: ignore[arg-type]
        peak_thrust=peak_thrust,
        peak_tilt=peak_tilt,
        tilt_clamps=log.tilt_clamps,
        mixer_saturations=log.mixer_saturations,
        attitude_updates=log.attitude_updates,
        position_estimate=tuple(log.pos_estimate),  # type: ignore[arg-type]
        attitude_estimate=tuple(log.att_estimate),  # type: ignore[arg-type]
        wall_time=result.wall_time,
        real_time_factor=result.real_time_factor,
    )


def _v(values: tuple[float, ...], fmt: str = "{:9.4f}") -> str:
    return " ".join(fmt.format(v) for v in values)


def format_summary(s: Summary, duration: float) -> str:
    """The summary as a few aligned lines of text."""
    ended = (
        "completed"
        if s.status == Status.COMPLETED.value
        else f"STOPPED: {s.status} at t = {s.end_time:.3f} s"
    )
    lines = [
        f"scenario {s.scenario}  controller {s.controller}  {ended}  ({s.end_time:.3f} of {duration:g} s)",
        f"{'':24}{'x':>9} {'y':>9} {'z':>9}",
        f"{'position RMSE (m)':24}{_v(s.position_rmse)}",
        f"{'position max |e| (m)':24}{_v(s.position_max)}",
        f"{'position final e (m)':24}{_v(s.position_final)}",
        f"{'':24}{'roll':>9} {'pitch':>9} {'yaw':>9}",
        f"{'attitude RMSE (rad)':24}{_v(s.attitude_rmse)}",
        f"{'adaptive est. position':24}{_v(s.position_estimate)}",
        f"{'adaptive est. attitude':24}{_v(s.attitude_estimate)}",
        f"peak thrust setpoint {s.peak_thrust:.2f} N   peak tilt {math.degrees(s.peak_tilt):.1f} deg",
        f"tilt clamp acted {s.tilt_clamps} times   mixer saturated {s.mixer_saturations} of "
        f"{s.attitude_updates} inner-loop updates",
        f"wall time {s.wall_time:.2f} s   real-time factor {s.real_time_factor:.1f}",
    ]
    return "\n".join(lines)
