"""How the failed runs of a paper-sim-feasible Monte Carlo fail: each one re-flown on the direct loop.

    .venv/bin/python scripts/montecarlo_failures.py out/mc-adaptive [out/mc-adaptive_integral ...]

Per sweep, over its failed runs (``failed`` in runs.csv; the sweep's own failure criterion): how many
left the envelope and how many strayed, the time the position error first exceeded the failure
distance (median and range) and the share of the time after the transient it spent farther, the
share of inner-loop updates with the mixer saturated until that time and of position updates with
the tilt clamp acting, and
how many need more tilt than the scenario's limit in steady flight. The steady need is the tilt of
the thrust that holds the reference circle (1 m at 1 rad/s) against the sample's wind drag
L (w - v) and the scenario's force disturbances, m (a_d + g e3) - L (w - v) - d, at its peak over
2-20 s: what no controller can avoid asking for. Passing runs are summarised beside (the steady
need only, from the samples). Printed, not written: the numbers go into docs/results.md by hand.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from quadsim.sim.flight import fly
from quadsim.sim.scenario import Scenario
from quadsim.study.analysis import default_transient
from quadsim.study.sweep_files import load_sweep

_T = np.arange(2.0, 20.0, 0.01)


def steady_tilt_need(scenario: Scenario) -> float:
    """Peak tilt (rad) of the thrust that holds a 1 m, 1 rad/s circle in ``scenario``'s wind and
    sinusoidal force terms (paper-sim-feasible's model: linear drag, constant mean wind)."""
    p = scenario.plant
    m, g = p.vehicle.mass, p.vehicle.gravity
    drag = np.array(p.linear_drag)[:, None]
    wind = np.array(scenario.environment.wind.mean)[:, None]
    t = _T
    v = np.stack([-np.sin(t), np.cos(t), 0.0 * t])
    a = -np.stack([np.cos(t), np.sin(t), 0.0 * t])
    d = np.zeros((3, t.size))
    for term in scenario.environment.force.terms:
        i = "xyz".index(term.axis)
        d[i] += term.offset + term.amplitude * np.sin(2.0 * math.pi * term.frequency_hz * t + term.phase)
    thrust = m * (a + np.array([0.0, 0.0, g])[:, None]) - drag * (wind - v) - d
    return float(np.arctan2(np.hypot(thrust[0], thrust[1]), thrust[2]).max())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sweeps", type=Path, nargs="+")
    a = ap.parse_args()
    for d in a.sweeps:
        plan, samples, table = load_sweep(d)
        scenarios = plan.scenarios(samples)
        limit = scenarios[0].controller.position.max_tilt
        need = np.array([steady_tilt_need(sc) for sc in scenarios])
        failed = np.array([r["failed"] == "True" for r in table])
        dist = plan.fail_distance
        duration = scenarios[0].duration
        transient = default_transient(duration) if plan.transient is None else plan.transient
        t_fail, clamp, sat, away, envelope = [], [], [], [], 0
        for i in np.flatnonzero(failed):
            log = fly(scenarios[i]).log
            t = np.asarray(log.t)
            e = np.linalg.norm(np.asarray(log.reference) - np.asarray(log.position), axis=1)
            over = np.flatnonzero(e > dist)
            envelope += table[i]["status"] != "completed"
            k = over[0] if over.size else t.size - 1
            t_fail.append(t[k])
            s, u = np.asarray(log.saturated), np.asarray(log.updates)
            sat.append(s[k] / max(u[k], 1))
            clamp.append(float(table[i]["tilt_clamp_fraction"]))
            away.append(float(np.mean(e[t >= transient] > dist)))
        n = int(failed.sum())
        print(f"{d}: {n} of {failed.size} failed", end=" ")
        print(f"({envelope} left the envelope, {n - envelope} strayed > {dist} m)")
        if n:
            tf = np.array(t_fail)
            print(
                f"  first |e| > {dist} m at {np.median(tf):.1f} s median ({tf.min():.1f}-{tf.max():.1f}),"
                f" farther in {100 * np.median(away):.0f} % of the time after {transient} s (median);"
                f" mixer saturated in {100 * np.median(sat):.0f} % of the inner-loop updates until then,"
                f" tilt clamp acting in {100 * np.median(clamp):.0f} % of the position updates (medians)"
            )
        print(
            f"  steady tilt need > max_tilt {limit} rad: {int((need[failed] > limit).sum())} of {n} failed,"
            f" {int((need[~failed] > limit).sum())} of {int((~failed).sum())} passing;"
            f" failed with need <= {limit}: {int((need[failed] <= limit).sum())}"
        )


if __name__ == "__main__":
    main()
