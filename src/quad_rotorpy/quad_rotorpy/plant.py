"""RotorPy's ``Multirotor`` stepped on the graph's schedule (pure: no rclpy).

One :class:`RotorPyPlant` holds a ``rotorpy.vehicles.multirotor.Multirotor`` built from a
:class:`quad_rotorpy.config.RotorPyPlantConfig`, its state dict (RotorPy's: ``x``, ``v`` world,
``q`` = [i, j, k, w] body to world, ``w`` body rates, ``wind``, ``rotor_speeds``) and a wind
profile. Per step k it reports the state (plain floats, REP 103 frames: ENU world, FLU body) and
integrates k -> k+1 with ``Multirotor.step`` (one ``scipy.integrate.solve_ivp`` call, RK45 by
default) and the motor command held over the step, exactly as ``rotorpy.simulate`` does:
the wind profile is sampled at t_k and written into the state before the step.

What the node adds around RotorPy, and nothing more: instantaneous motors when asked
(``vehicle.instant_motors``: the rotor speeds are set to the clipped command before the step, so
RotorPy's rotor ODE has zero derivative), the quaternion in canonical form (w >= 0) and an
envelope check (the run stops there, as ``rotorpy.simulate``'s sanity checks stop it).
"""

from __future__ import annotations

import enum
import math
import os

import numpy as np

from quad_rotorpy.config import RotorPyPlantConfig, RotorPyWind

__all__ = ["ROTORPY_VERSION", "RotorPyPlant", "Status", "quad_params"]

ROTORPY_VERSION = "3.0.0"
"""The RotorPy release this plant is written and tested against."""


class Status(enum.Enum):
    """How a run ended (or that it is still inside the envelope)."""

    RUNNING = "running"
    COMPLETED = "completed"
    NONFINITE = "non-finite state"
    FLYAWAY = "fly-away"
    OVERSPEED = "over-speed"
    OVERSPIN = "over-spin"


def quad_params(cfg: RotorPyPlantConfig) -> dict:
    """RotorPy's ``quad_params`` dictionary of ``cfg`` (aero coefficients zero when aero is off)."""
    v, a = cfg.vehicle, cfg.aero
    on = a.enabled
    pos = v.rotor_pos
    return {
        "mass": v.mass,
        "Ixx": v.Ixx,
        "Iyy": v.Iyy,
        "Izz": v.Izz,
        "Ixy": 0.0,
        "Ixz": 0.0,
        "Iyz": 0.0,
        "num_rotors": 4,
        "rotor_pos": {f"r{i + 1}": np.array(pos[3 * i : 3 * i + 3], dtype=float) for i in range(4)},
        "rotor_directions": np.array(v.rotor_directions, dtype=float),
        "c_Dx": a.c_Dx if on else 0.0,
        "c_Dy": a.c_Dy if on else 0.0,
        "c_Dz": a.c_Dz if on else 0.0,
        "k_eta": v.k_eta,
        "k_m": v.k_m,
        "k_d": a.k_d if on else 0.0,
        "k_z": a.k_z if on else 0.0,
        "k_h": a.k_h if on else 0.0,
        "k_flap": a.k_flap if on else 0.0,
        "tau_m": v.tau_m,
        "rotor_speed_min": v.rotor_speed_min,
        "rotor_speed_max": v.rotor_speed_max,
        "motor_noise_std": 0.0,
    }


def _wind_profile(w: RotorPyWind) -> object:
    from rotorpy.wind.default_winds import ConstantWind, NoWind

    if w.kind == "constant":
        return ConstantWind(*w.mean)
    return NoWind()


class RotorPyPlant:
    """RotorPy's multirotor, one step of ``dt`` at a time (see the module docstring).

    Args:
        cfg: the vehicle, aerodynamics, wind, ground, envelope and integrator.
        dt: step, s.
    """

    def __init__(self, cfg: RotorPyPlantConfig, dt: float) -> None:
        os.environ.setdefault("MPLBACKEND", "Agg")  # rotorpy imports matplotlib.pyplot
        from rotorpy.vehicles.multirotor import Multirotor

        self.cfg = cfg
        self.dt = dt
        self.step_ns = round(dt * 1e9)
        np.random.seed(cfg.seed)  # RotorPy's random models (motor noise, here 0) draw from it
        v = cfg.vehicle
        yaw = cfg.initial_yaw
        self.state = {
            "x": np.array(cfg.initial_position, dtype=float),
            "v": np.zeros(3),
            "q": np.array([0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw)]),
            "w": np.zeros(3),
            "wind": np.zeros(3),
            "rotor_speeds": np.zeros(4),
        }
        self.vehicle = Multirotor(
            quad_params(cfg),
            initial_state=self.state,
            control_abstraction="cmd_motor_speeds",
            aero=cfg.aero.enabled,
            enable_ground=cfg.enable_ground,
            integrator_kwargs={"method": cfg.integrator, "rtol": cfg.rtol, "atol": cfg.atol},
        )
        # RotorPy fixes g = 9.81 m/s^2 in its constructor; a scenario may hold another gravity.
        self.vehicle.g = v.gravity
        self.vehicle.weight = np.array([0.0, 0.0, -v.mass * v.gravity])
        self._lo, self._hi = v.rotor_speed_min, v.rotor_speed_max
        self._instant = v.instant_motors
        self.wind = _wind_profile(cfg.wind)
        e = cfg.envelope
        self._limits = (e.max_distance**2, e.max_speed**2, e.max_body_rate**2)
        self.k = 0
        self._cmd = np.zeros(4)
        self.state["wind"] = np.asarray(self.wind.update(0.0, self.state["x"]), dtype=float)

    # -- the state at step k (plain floats) --------------------------------------------------------

    def position(self) -> tuple[float, float, float]:
        """m, world."""
        x = self.state["x"]
        return (float(x[0]), float(x[1]), float(x[2]))

    def orientation(self) -> tuple[float, float, float, float]:
        """Unit quaternion (w, x, y, z) body to world, w >= 0."""
        qx, qy, qz, qw = (float(c) for c in self.state["q"])
        if qw < 0.0:
            return (-qw, -qx, -qy, -qz)
        return (qw, qx, qy, qz)

    def body_velocity(self) -> tuple[float, float, float]:
        """R^T v, m/s (the twist of nav_msgs/Odometry is in the child frame base_link)."""
        from scipy.spatial.transform import Rotation

        b = Rotation.from_quat(self.state["q"]).as_matrix().T @ self.state["v"]
        return (float(b[0]), float(b[1]), float(b[2]))

    def body_rates(self) -> tuple[float, float, float]:
        """rad/s, body."""
        w = self.state["w"]
        return (float(w[0]), float(w[1]), float(w[2]))

    def rotor_speeds(self) -> tuple[float, float, float, float]:
        """rad/s."""
        r = self.state["rotor_speeds"]
        return (float(r[0]), float(r[1]), float(r[2]), float(r[3]))

    def acceleration(self) -> tuple[float, float, float]:
        """World kinematic acceleration dv/dt at the current state under the last command, m/s^2
        (RotorPy's ``Multirotor.statedot``)."""
        a = self.vehicle.statedot(self.state, {"cmd_motor_speeds": self._cmd}, self.dt)["vdot"]
        return (float(a[0]), float(a[1]), float(a[2]))

    # -- stepping --------------------------------------------------------------------------------

    def step(self, cmd: tuple[float, float, float, float]) -> Status:
        """Integrate from step k to k+1 with rotor speed command ``cmd`` (rad/s); the new status."""
        c = np.array(cmd, dtype=float)
        self._cmd = c
        state = self.state
        if self._instant:
            state["rotor_speeds"] = np.clip(c, self._lo, self._hi)
        self.state = state = self.vehicle.step(state, {"cmd_motor_speeds": c}, self.dt)
        self.k += 1
        state["wind"] = np.asarray(self.wind.update(self.k * self.dt, state["x"]), dtype=float)
        return self.check()

    def check(self) -> Status:
        """Whether the current state is inside the envelope."""
        s = self.state
        x, v, w = s["x"], s["v"], s["w"]
        total = float(np.sum(x) + np.sum(v) + np.sum(w) + np.sum(s["q"]) + np.sum(s["rotor_speeds"]))
        if not math.isfinite(total):
            return Status.NONFINITE
        d2, v2, w2 = self._limits
        if float(x @ x) > d2:
            return Status.FLYAWAY
        if float(v @ v) > v2:
            return Status.OVERSPEED
        if float(w @ w) > w2:
            return Status.OVERSPIN
        return Status.RUNNING
