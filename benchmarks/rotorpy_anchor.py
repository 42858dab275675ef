"""RotorPy speed anchor for the direct-simulation benchmark.

Runs IN the RotorPy venv made by ``benchmarks/setup_rotorpy.sh`` (``benchmarks/.venv-rotorpy``) and imports
nothing from this project. It times RotorPy 3.0.0's own documented entry point,
``rotorpy.environments.Environment(...).run(...)``, on a standard set-up:

- vehicle: ``rotorpy.vehicles.multirotor.Multirotor`` with the Crazyflie parameters that ship with RotorPy
  (``rotorpy.vehicles.crazyflie_params.quad_params``), its defaults otherwise (control abstraction
  ``cmd_motor_speeds``, aero on, ground off, one ``scipy.integrate.solve_ivp`` RK45 call per step);
- controller: ``rotorpy.controllers.quadrotor_control.SE3Control`` on the true state (``use_mocap=False``);
- trajectory: ``rotorpy.trajectories.circular_traj.ThreeDCircularTraj`` (RotorPy 3.0.0 has no class named
  ``CircularTraj``; this is its circle), a horizontal circle of radius 1 m about the origin at z = 0 m,
  0.2 Hz (RotorPy's default frequency: period 5 s, speed 2*pi*0.2 = 1.257 m/s), yaw held at 0;
- no wind (``Environment`` defaults to ``NoWind``), default IMU, default motion capture and the default
  ``NullEstimator`` (these run every step inside ``simulate`` whether used or not), default empty world;
- ``sim_rate`` 1000 Hz (dt 1 ms), 20 s, ``terminate=False`` (run to the time limit), no plots, no animation.

The vehicle starts on the circle at its t = 0 point, (1, 0, 0) m, with the circle's velocity
(0, 1.257, 0) m/s, level, rotors at hover speed, so the timed flight is a tracking flight from the first step.

Only ``env.run`` is inside the timer (object construction is outside it). ``env.run`` also builds RotorPy's
``Plotter`` from the result (array unpacking only; no figure is drawn). Each repeat builds fresh objects
and seeds numpy's global generator (RotorPy's sensor noise draws from it) with ``--seed`` + run index.

Output: ONE JSON line on stdout, e.g.
``{"anchor": "rotorpy", "version": "3.0.0", "sim_seconds": 20, "dt": 0.001, "steps": 20000,
"wall_s": [...], "median_wall_s": ..., "steps_per_s": ..., "rtf": ..., "final_pos_err_m": ..., ...}``
where ``steps_per_s = steps / median_wall_s`` and ``rtf = sim_seconds / median_wall_s`` (real-time factor;
> 1 is faster than real time). ``cpu_s`` is the process CPU time of each run and ``rtf_cpu`` the
real-time factor on the median CPU time: on a shared 2-core machine the wall time also counts time spent
waiting for a core, so compare ``cpu_s`` with ``wall_s`` (and ``loadavg_1m``, before and after) to see
whether a run was slowed by other load. ``final_pos_err_m`` is |x(T) - x_des(T)| in m for the median run,
the distance between the vehicle and the reference point on the circle at the last step.

Exit status 0 when every run reached the time limit and the flight is sane (final and worst tracking error
over the last circle period below ``--max-err``), 1 otherwise (the JSON line is still printed).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from importlib import metadata

os.environ.setdefault("MPLBACKEND", "Agg")  # RotorPy imports matplotlib.pyplot; never open a window.

import numpy as np

EXPECTED_VERSION = "3.0.0"
SIM_RATE_HZ = 1000  # Hz
RADIUS_M = 1.0  # m
FREQ_HZ = 0.2  # Hz, RotorPy's default circle frequency


def _check_version() -> str:
    version = metadata.version("rotorpy")
    if version != EXPECTED_VERSION:
        raise SystemExit(
            f"rotorpy {EXPECTED_VERSION} required, found {version}: run benchmarks/setup_rotorpy.sh"
        )
    return version


def _one_run(sim_seconds: float, seed: int) -> dict:
    """Build a fresh RotorPy set-up, time ``Environment.run`` and measure the tracking error.

    Returns a dict with ``wall_s`` (s), ``cpu_s`` (s, process CPU time), ``steps``, ``t_end`` (s),
    ``exit`` (RotorPy exit status text), ``timeout_reached``, ``final_pos_err_m`` (m),
    ``max_err_last_period_m`` (m) and ``final_radial_err_m`` (m, distance of the final position from the
    circle itself, in radius and height).
    """
    from rotorpy.controllers.quadrotor_control import SE3Control
    from rotorpy.environments import Environment
    from rotorpy.trajectories.circular_traj import ThreeDCircularTraj
    from rotorpy.vehicles.crazyflie_params import quad_params
    from rotorpy.vehicles.multirotor import Multirotor
    from rotorpy.wind.default_winds import NoWind

    np.random.seed(seed)
    omega = 2.0 * np.pi * FREQ_HZ  # rad/s
    n_rotors = quad_params["num_rotors"]
    hover_speed = float(np.sqrt(quad_params["mass"] * 9.81 / (n_rotors * quad_params["k_eta"])))  # rad/s
    initial_state = {
        "x": np.array([RADIUS_M, 0.0, 0.0]),
        "v": np.array([0.0, RADIUS_M * omega, 0.0]),
        "q": np.array([0.0, 0.0, 0.0, 1.0]),  # [i, j, k, w]
        "w": np.zeros(3),
        "wind": np.zeros(3),
        "rotor_speeds": np.full(n_rotors, hover_speed),
    }
    vehicle = Multirotor(quad_params, initial_state=initial_state)
    controller = SE3Control(quad_params)
    trajectory = ThreeDCircularTraj(
        center=np.array([0.0, 0.0, 0.0]),
        radius=np.array([RADIUS_M, RADIUS_M, 0.0]),
        freq=np.array([FREQ_HZ, FREQ_HZ, 0.0]),
    )
    env = Environment(
        vehicle=vehicle,
        controller=controller,
        trajectory=trajectory,
        wind_profile=NoWind(),
        sim_rate=SIM_RATE_HZ,
    )

    c0 = time.process_time()
    t0 = time.perf_counter()
    result = env.run(
        t_final=sim_seconds, use_mocap=False, terminate=False, plot=False, animate_bool=False, verbose=False
    )
    wall = time.perf_counter() - t0
    cpu = time.process_time() - c0

    t = result["time"]
    x = result["state"]["x"]
    x_des = result["flat"]["x"]
    err = np.linalg.norm(x - x_des, axis=1)
    last_period = t >= t[-1] - 1.0 / FREQ_HZ
    final = x[-1]
    radial = float(np.hypot(np.hypot(final[0], final[1]) - RADIUS_M, final[2]))
    return {
        "wall_s": wall,
        "cpu_s": cpu,
        "steps": int(len(t) - 1),
        "t_end": float(t[-1]),
        "exit": result["exit"].value,
        "timeout_reached": result["exit"].name == "TIMEOUT",
        "final_pos_err_m": float(err[-1]),
        "max_err_last_period_m": float(err[last_period].max()),
        "final_radial_err_m": radial,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="number of timed runs (default 3)")
    parser.add_argument("--seed", type=int, default=0, help="numpy global seed of run 0 (run i uses seed+i)")
    parser.add_argument(
        "--sim-seconds", type=float, default=20.0, help="simulated time per run, s (default 20)"
    )
    parser.add_argument(
        "--max-err",
        type=float,
        default=0.1,
        help="sanity bound on the tracking error over the last period, m (default 0.1)",
    )
    args = parser.parse_args(argv)
    if args.repeat < 1:
        parser.error("--repeat must be >= 1")

    version = _check_version()
    load_before = os.getloadavg()[0]
    runs = [_one_run(args.sim_seconds, args.seed + i) for i in range(args.repeat)]

    walls = [r["wall_s"] for r in runs]
    median_wall = statistics.median(walls)
    median_run = min(runs, key=lambda r: abs(r["wall_s"] - median_wall))
    steps = median_run["steps"]
    sane = all(r["timeout_reached"] and r["max_err_last_period_m"] < args.max_err for r in runs)
    sim_seconds = int(args.sim_seconds) if float(args.sim_seconds).is_integer() else args.sim_seconds
    out = {
        "anchor": "rotorpy",
        "version": version,
        "sim_seconds": sim_seconds,
        "dt": 1.0 / SIM_RATE_HZ,
        "steps": steps,
        "t_end_s": round(median_run["t_end"], 9),
        "wall_s": [round(w, 4) for w in walls],
        "median_wall_s": round(median_wall, 4),
        "steps_per_s": round(steps / median_wall, 1),
        "rtf": round(args.sim_seconds / median_wall, 4),
        "cpu_s": [round(r["cpu_s"], 4) for r in runs],
        "rtf_cpu": round(args.sim_seconds / statistics.median(r["cpu_s"] for r in runs), 4),
        "final_pos_err_m": round(median_run["final_pos_err_m"], 6),
        "final_pos_err_m_per_run": [round(r["final_pos_err_m"], 6) for r in runs],
        "max_err_last_period_m": round(max(r["max_err_last_period_m"] for r in runs), 6),
        "final_radial_err_m": round(median_run["final_radial_err_m"], 6),
        "exit": median_run["exit"],
        "sane": sane,
        "setup": {
            "vehicle": "Multirotor(crazyflie_params)",
            "controller": "SE3Control",
            "trajectory": "ThreeDCircularTraj",
            "radius_m": RADIUS_M,
            "freq_hz": FREQ_HZ,
            "wind": "NoWind",
            "integrator": "solve_ivp RK45 (Multirotor default)",
        },
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": metadata.version("scipy"),
        "machine": platform.machine(),
        "cpus": os.cpu_count(),
        "loadavg_1m": [round(load_before, 2), round(os.getloadavg()[0], 2)],
    }
    print(json.dumps(out), flush=True)
    return 0 if sane else 1


if __name__ == "__main__":
    sys.exit(main())
