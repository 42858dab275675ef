"""What the RotorPy plant node is configured with, in RotorPy's own terms (its ROS parameters).

The vehicle is RotorPy's ``quad_params`` dictionary as a typed, validated value
(:class:`RotorPyVehicle`; the keys keep RotorPy's names), the aerodynamics its ``aero`` flag with
the coefficients it reads (:class:`RotorPyAero`), the wind one of RotorPy's wind profiles
(:class:`RotorPyWind`). Nothing here knows this project's plant: ``quadsim.graph.plants`` maps a
scenario onto these values and names what does not map. Pure: no rclpy, no rotorpy import.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from quad_common.frames import Vec3
from quad_common.params import ParameterError, Params, check_len, check_nonneg, check_positive, check_range

__all__ = [
    "EnvelopeLimits",
    "RotorPyAero",
    "RotorPyPlantConfig",
    "RotorPyScenario",
    "RotorPyVehicle",
    "RotorPyWind",
    "plus_layout",
]


def plus_layout(arm_length: float) -> tuple[float, ...]:
    """Rotor hub positions (x, y, z per rotor, body FLU, m) of a "+" quadrotor: rotor 1 front (+x),
    2 right (-y), 3 rear (-x), 4 left (+y), as ``quad_common.mixer`` numbers them."""
    d = float(arm_length)
    return (d, 0.0, 0.0, 0.0, -d, 0.0, -d, 0.0, 0.0, 0.0, d, 0.0)


@dataclass(frozen=True)
class RotorPyAero(Params):
    """RotorPy's aerodynamics (``Multirotor(aero=...)``) and the coefficients it reads.

    Defaults are RotorPy's AscTec Hummingbird (``rotorpy.vehicles.hummingbird_params``).
    """

    enabled: bool = True
    """RotorPy's ``aero``: parasitic drag, rotor drag (H force), induced inflow, translational
    lift and flapping moments (off: thrust and yaw moment only)."""
    c_Dx: float = 0.5e-2
    """Parasitic drag, body x, N/(m/s)^2."""
    c_Dy: float = 0.5e-2
    """Parasitic drag, body y, N/(m/s)^2."""
    c_Dz: float = 1.0e-2
    """Parasitic drag, body z, N/(m/s)^2."""
    k_d: float = 1.19e-4
    """Rotor drag coefficient (in-plane H force = -k_d w v_hub), kg/rad."""
    k_z: float = 2.32e-4
    """Induced inflow coefficient (along the rotor axis: -k_z w v_hub,z), kg/rad."""
    k_h: float = 3.39e-3
    """Translational lift coefficient (extra thrust k_h |v_hub,xy|^2), kg/m."""
    k_flap: float = 0.0
    """Flapping moment coefficient, kg m/rad."""

    def validate(self) -> None:
        check_nonneg(self, "c_Dx", "c_Dy", "c_Dz", "k_d", "k_z", "k_h", "k_flap")


@dataclass(frozen=True)
class RotorPyScenario(Params):
    """A scenario's ``rotorpy`` section: how RotorPy simulates it when it is the plant
    (``quadsim run SCENARIO --plant rotorpy``); our plant ignores it."""

    aero: RotorPyAero = field(default_factory=RotorPyAero)
    """RotorPy's aerodynamics, on or off, and their coefficients for the scenario's vehicle."""
    integrator: Literal["RK45", "DOP853", "RK23"] = "RK45"
    """``scipy.integrate.solve_ivp`` method of each step (RotorPy's default RK45)."""
    rtol: float = 1e-3
    """solve_ivp relative tolerance (scipy's default, RotorPy's)."""
    atol: float = 1e-6
    """solve_ivp absolute tolerance (scipy's default, RotorPy's)."""

    def validate(self) -> None:
        check_positive(self, "rtol", "atol")


@dataclass(frozen=True)
class RotorPyVehicle(Params):
    """RotorPy's ``quad_params`` of a quadrotor (products of inertia zero, no motor noise)."""

    mass: float = 0.5
    """kg."""
    Ixx: float = 3.65e-3
    """kg m^2."""
    Iyy: float = 3.68e-3
    """kg m^2."""
    Izz: float = 7.03e-3
    """kg m^2."""
    rotor_pos: tuple[float, ...] = plus_layout(0.17)
    """Rotor hub positions, x, y, z of rotors 1-4 in a row (12 values), body frame, m."""
    rotor_directions: tuple[int, ...] = (1, -1, 1, -1)
    """Sign of each rotor's yaw moment k_m w^2 about body z."""
    k_eta: float = 5.57e-6
    """Thrust coefficient, N/(rad/s)^2."""
    k_m: float = 1.36e-7
    """Yaw moment coefficient, N m/(rad/s)^2."""
    tau_m: float = 0.005
    """Motor time constant, s."""
    instant_motors: bool = False
    """Rotors take the (clipped) command at once: the node sets RotorPy's rotor speeds to the
    command at the start of each step (RotorPy's own motor model always lags by tau_m)."""
    rotor_speed_min: float = 0.0
    """rad/s."""
    rotor_speed_max: float = 1500.0
    """rad/s."""
    gravity: float = 9.81
    """m/s^2 (RotorPy's ``g``)."""

    def validate(self) -> None:
        check_positive(self, "mass", "Ixx", "Iyy", "Izz", "k_eta", "tau_m", "gravity")
        check_nonneg(self, "k_m", "rotor_speed_min")
        check_len(self, "rotor_pos", 12)
        check_len(self, "rotor_directions", 4)
        if any(d not in (-1, 1) for d in self.rotor_directions):
            raise ParameterError("rotor_directions", f"must be +1 or -1 each, got {self.rotor_directions}")
        if not self.rotor_speed_max > self.rotor_speed_min:
            raise ParameterError(
                "rotor_speed_max", f"must exceed rotor_speed_min, got {self.rotor_speed_max}"
            )


@dataclass(frozen=True)
class RotorPyWind(Params):
    """One of RotorPy's wind profiles (``rotorpy.wind``), world frame."""

    kind: Literal["none", "constant"] = "none"
    """``none`` (NoWind) or ``constant`` (ConstantWind(mean)). (RotorPy 3.0.0's DrydenGust
    imports torch, which this project does not install.)"""
    mean: Vec3 = (0.0, 0.0, 0.0)
    """m/s."""

    def validate(self) -> None:
        check_len(self, "mean", 3)


@dataclass(frozen=True)
class EnvelopeLimits(Params):
    """Where the run stops because the vehicle has left the physical envelope (exit code 3)."""

    max_distance: float = 100.0
    """m from the origin."""
    max_speed: float = 50.0
    """m/s."""
    max_body_rate: float = 50.0
    """rad/s."""

    def validate(self) -> None:
        check_positive(self, "max_distance", "max_speed", "max_body_rate")


@dataclass(frozen=True)
class RotorPyPlantConfig(Params):
    """Everything the RotorPy plant node simulates, and the schedule it follows."""

    vehicle: RotorPyVehicle = field(default_factory=RotorPyVehicle)
    aero: RotorPyAero = field(default_factory=RotorPyAero)
    wind: RotorPyWind = field(default_factory=RotorPyWind)
    envelope: EnvelopeLimits = field(default_factory=EnvelopeLimits)
    enable_ground: bool = True
    """RotorPy's ground plane z = 0 (``Multirotor(enable_ground=...)``)."""
    initial_position: Vec3 = (0.0, 0.0, 0.0)
    """m, world ENU (at rest, rotors stopped)."""
    initial_yaw: float = 0.0
    """rad."""
    integrator: Literal["RK45", "DOP853", "RK23"] = "RK45"
    """``scipy.integrate.solve_ivp`` method of each step (RotorPy's default RK45)."""
    rtol: float = 1e-3
    """solve_ivp relative tolerance (scipy's default)."""
    atol: float = 1e-6
    """solve_ivp absolute tolerance (scipy's default)."""
    seed: int = 0
    """Seed of numpy's global generator (RotorPy's random models draw from it)."""
    motor_cmd_decimation: int = 1
    """Decimation of the motor command's producer (the attitude loop), steps."""
    accel_decimation: int = 3
    """Steps between ground-truth accelerations (the IMU decimation); 0: not published."""
    clock_decimation: int = 1
    """Steps between /clock messages in lockstep (free-running: every step)."""
    telemetry_decimation: int = 1
    """Steps between ground_truth/rotor_speeds and ground_truth/disturbance messages."""

    def validate(self) -> None:
        check_len(self, "initial_position", 3)
        check_positive(self, "rtol", "atol")
        check_range(self, "seed", 0, 2**32 - 1)
        check_range(self, "motor_cmd_decimation", 1, 1_000_000)
        check_range(self, "accel_decimation", 0, 1_000_000)
        check_range(self, "clock_decimation", 1, 1_000_000)
        check_range(self, "telemetry_decimation", 1, 1_000_000)
