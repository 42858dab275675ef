"""The one-screen summary of a flight (the same for every mode)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from quad_dynamics.core import Status
from quadsim.sim.flight import FlightLog, FlightResult
from quadsim.sim.scenario import Scenario

__all__ = ["Summary", "format_summary", "result_from_bag", "summarize"]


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


def format_summary(s: Summary, duration: float, phases: tuple[float, float] | None = None) -> str:
    """The summary as a few aligned lines of text. ``phases``: (start-up, end) s of a node-graph
    run, printed beside the flight's wall time and real-time factor (first step to last)."""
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
        f"wall time {s.wall_time:.2f} s   real-time factor {s.real_time_factor:.1f}"
        + (
            f"   (the flight, first step to last; start-up {phases[0]:.2f} s, end {phases[1]:.2f} s)"
            if phases is not None
            else ""
        ),
    ]
    return "\n".join(lines)


def result_from_bag(
    path: str | Path, scenario: Scenario, status: Status, wall_time: float, *, highband: bool = True
) -> FlightResult:
    """The :class:`FlightResult` of a recorded run, rebuilt from its bag (any mode).

    ``highband=False`` leaves ``log.rotor_hf`` empty: the summary does not print it, and filtering
    it imports scipy.signal (0.5-1 s here), which a short ``quadsim run`` would spend at its end
    (issue 24); the metrics (quadsim.study.sweep.run_metrics) need it.

    Tracking samples are taken at the position-loop stamps (as the direct loop logs them).
    Mixer saturations are recounted by mixing each recorded ``wrench_cmd`` again with the
    controller's nominal model (the mixer is a pure function); tilt-clamp activations are the
    attitude setpoints whose tilt ``acos(cos phi_d cos theta_d)`` is at ``max_tilt``; the rotor
    speeds' high-band energy is filtered again from ``ground_truth/rotor_speeds`` (quadsim.sim.highband).
    """
    from quad_common.cdr import DECODE_ALL
    from quad_common.frames import euler_from_quat
    from quad_common.mixer import Mixer
    from quadsim.bags.reader import BagReader
    from quadsim.sim.config import graph_config
    from quadsim.sim.highband import BLOCK, HighBand

    g = graph_config(scenario, plugins=False)
    ns = "/quad"
    names = {
        key: f"{ns}/{rel}"
        for key, rel in (
            ("gt_odom", "ground_truth/odom"),
            ("reference", "reference"),
            ("attitude_sp", "attitude_setpoint"),
            ("thrust_sp", "thrust_setpoint"),
            ("pos_adapt", "position_ctrl/adaptation"),
            ("att_adapt", "attitude_ctrl/adaptation"),
            ("wrench_cmd", "wrench_cmd"),
            ("gt_rotors", "ground_truth/rotor_speeds"),
        )
    }
    key_of = {v: k for k, v in names.items()}
    ctl = g.attitude.controller
    mixer = Mixer(g.attitude.nominal, ctl.mixer_limits, ctl.mixer_priority)
    max_tilt = g.position.controller.max_tilt
    truth: dict[int, tuple] = {}
    rotors: dict[int, tuple] = {}
    saturated: dict[int, bool] = {}
    per_stamp: dict[int, dict[str, Any]] = {}
    log = FlightLog()
    last_clock = -1
    last_att_adapt = None  # bytes: only the last one is used, decoded once at the end
    wanted = set(names.values()) | {"/clock"}
    if not highband:
        wanted.discard(names["gt_rotors"])  # only the high-band figure reads them
    with BagReader(path) as bag:
        for topic, _type, stamp, data in bag.messages(wanted):
            if topic == "/clock":
                last_clock = max(last_clock, stamp)
                continue
            key = key_of[topic]
            if key == "att_adapt":
                last_att_adapt = data
                continue
            w = DECODE_ALL[key](data)
            if key == "gt_odom":
                truth[stamp] = (w.position, euler_from_quat(w.orientation))
            elif key == "wrench_cmd":
                saturated[stamp] = mixer.mix(w.thrust, *w.torque).saturated
            elif key == "gt_rotors":
                rotors[stamp] = w.speeds
            else:
                per_stamp.setdefault(stamp, {})[key] = w
    if last_att_adapt is not None:
        log.att_estimate = DECODE_ALL["att_adapt"](last_att_adapt).estimate
    updates = sorted(saturated)
    u = 0  # inner-loop updates before the current stamp
    for stamp in sorted(per_stamp):
        item = per_stamp[stamp]
        if stamp not in truth or not {"reference", "attitude_sp", "thrust_sp"} <= item.keys():
            continue
        while u < len(updates) and updates[u] < stamp:
            log.mixer_saturations += saturated[updates[u]]
            u += 1
        log.saturated.append(log.mixer_saturations)
        log.updates.append(u)
        ref = item["reference"].position
        sp = item["attitude_sp"].angles
        log.t.append(stamp * 1e-9)
        log.position.append(truth[stamp][0])
        log.euler.append(truth[stamp][1])
        log.reference.append(ref)
        log.setpoint.append(sp)
        log.thrust.append(item["thrust_sp"].thrust)
        if math.acos(max(-1.0, min(1.0, math.cos(sp[0]) * math.cos(sp[1])))) >= max_tilt - 1e-9:
            log.tilt_clamps += 1
        if "pos_adapt" in item:
            log.pos_estimate = item["pos_adapt"].estimate
    log.mixer_saturations = sum(saturated.values())
    log.attitude_updates = len(saturated)
    if highband:
        hb = HighBand(scenario.dt)
        marks = set(round(t / scenario.dt) for t in log.t)
        for n, stamp in enumerate(sorted(rotors)):
            hb.buf.extend(rotors[stamp])
            if round(stamp * 1e-9 / scenario.dt) in marks:
                hb.mark()
            if n % BLOCK == BLOCK - 1:
                hb.flush()
        hb.flush()
        log.rotor_hf = hb.energy if len(hb.energy) == len(log.t) else []
    # The plant's last step: its ground truth is published every step (/clock only at a decimation).
    last_step = max(truth) if truth else last_clock
    steps = (last_step // round(scenario.dt * 1e9)) + 1 if last_step >= 0 else 0
    return FlightResult(scenario, status, steps, steps * scenario.dt, wall_time, log)
