"""Which simulator is the plant of a run, and how a scenario maps onto RotorPy's.

``quadsim run SCENARIO --plant rotorpy`` replaces ``dynamics_node`` (this project's plant) by
``rotorpy_plant_node`` (``quad_rotorpy``: RotorPy 3.0.0 behind the same topics). This module is
the one place where a scenario becomes RotorPy's parameters (:func:`rotorpy_mapping`) and where
what RotorPy does not model the way our plant does is named (:attr:`RotorPyMapping.not_modelled`,
:attr:`RotorPyMapping.modelled_differently`): the launcher prints it in one line at the start and
the bag keeps it (custom data ``quadsim.plant_not_modelled``), so nothing is dropped silently.

Mapped exactly: mass, principal inertia, the "+" rotor layout at the arm length, rotor
directions [1, -1, 1, -1] (``quad_common.mixer``: rotors 1, 3 clockwise), k_eta = lift
coefficient, k_m = drag-torque coefficient, gravity, the motor lag (tau_m) or instantaneous
motors, rotor-speed limits, the initial position and yaw, the envelope, the seed; the mean wind
(a RotorPy ``ConstantWind``). Mapped onto RotorPy's own models: ground contact
(``enable_ground``). Not mapped, named: the linear drag, the aerodynamic moment, the rotor
gyroscopic term, the inertia drift and payload step, the disturbance schedules, the gust schedule
and Dryden turbulence (RotorPy 3.0.0 has no external wrench input; its ``DrydenGust`` imports
torch, which is not installed), and the wind when RotorPy's aerodynamics are off. The scenario's ``rotorpy``
section holds RotorPy's aerodynamics (on or off, with its coefficients) and integrator.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

from quad_rotorpy.config import (
    EnvelopeLimits,
    RotorPyPlantConfig,
    RotorPyVehicle,
    RotorPyWind,
    plus_layout,
)
from quadsim.sim.config import graph_config
from quadsim.sim.scenario import Scenario

__all__ = ["PLANTS", "PlantChoice", "RotorPyMapping", "plant_choice", "rotorpy_mapping"]

PLANTS = ("quadsim", "rotorpy")
"""``quadsim``: this project's plant (dynamics_node); ``rotorpy``: RotorPy 3.0.0 (rotorpy_plant_node)."""

_NO_LIMIT = 1.0e9
"""rad/s: the rotor-speed ceiling given to RotorPy when the scenario's limits are off (RotorPy
always clips; nothing reaches this)."""


class RotorPyMapping(NamedTuple):
    """A scenario in RotorPy's terms, and what did not map."""

    config: RotorPyPlantConfig
    not_modelled: tuple[str, ...]
    """Effects of the scenario's plant that RotorPy does not simulate (one short phrase each)."""
    modelled_differently: tuple[str, ...]
    """Effects RotorPy simulates with its own model instead of ours."""

    def line(self) -> str:
        """The one line the launcher prints at the start."""
        from quad_rotorpy.plant import ROTORPY_VERSION

        parts = [
            f"plant: RotorPy {ROTORPY_VERSION} (aerodynamics {'on' if self.config.aero.enabled else 'off'})"
        ]
        parts.append("not modelled: " + ("; ".join(self.not_modelled) or "nothing"))
        if self.modelled_differently:
            parts.append("RotorPy's own model: " + "; ".join(self.modelled_differently))
        return " -- ".join(parts)


def _nonzero(v: tuple[float, ...]) -> bool:
    return any(x != 0.0 for x in v)


def rotorpy_mapping(scenario: Scenario) -> RotorPyMapping:
    """The RotorPy plant of ``scenario`` (see the module docstring)."""
    sc = scenario
    p = sc.plant
    v = p.vehicle
    env = sc.environment
    rp = sc.rotorpy
    aero = rp.aero
    g = graph_config(sc)
    missing: list[str] = []
    differently: list[str] = []
    lag = p.motor.lag_enabled
    limits = p.motor.limits_enabled
    vehicle = RotorPyVehicle(
        mass=v.mass,
        Ixx=v.inertia[0],
        Iyy=v.inertia[1],
        Izz=v.inertia[2],
        rotor_pos=plus_layout(v.arm_length),
        rotor_directions=(1, -1, 1, -1),
        k_eta=v.lift_coefficient,
        k_m=v.drag_torque_coefficient,
        tau_m=p.motor.time_constant,
        instant_motors=not lag,
        rotor_speed_min=v.min_rotor_speed if limits else 0.0,
        rotor_speed_max=v.max_rotor_speed if limits else _NO_LIMIT,
        gravity=v.gravity,
    )
    if not limits:
        missing.append("signed rotor speeds with the limits off (RotorPy clips commands at 0 rad/s)")
    elif lag and v.min_rotor_speed > 0.0:
        differently.append(
            f"spin-up from rest: RotorPy clips actual rotor speeds to [{v.min_rotor_speed:g}, "
            f"{v.max_rotor_speed:g}] rad/s every step, so idle is reached in the first step"
        )
    if _nonzero(p.linear_drag):
        missing.append(
            f"linear drag L = {list(p.linear_drag)} N s/m"
            + (" (RotorPy's aerodynamics instead)" if aero.enabled else "")
        )
    if _nonzero(p.angular_drag):
        missing.append(f"aerodynamic moment M = {list(p.angular_drag)} N m s/rad")
    if _nonzero(p.air_angular_velocity):
        missing.append("rotational air velocity")
    if p.rotor_inertia > 0.0:
        missing.append(f"rotor gyroscopic term (I_r = {p.rotor_inertia:g} kg m^2)")
    if p.inertia_drift.enabled:
        missing.append("inertia drift")
    if p.payload.enabled:
        missing.append("payload step")
    if p.rotor_efficiency.enabled:
        missing.append("rotor efficiency loss")
    if env.force.terms:
        missing.append("force disturbance schedule F_a")
    if env.torque.terms:
        missing.append("torque disturbance schedule F_b")
    w = env.wind
    turb = w.turbulence
    if turb.enabled:
        # RotorPy 3.0.0's DrydenGust (rotorpy.wind.dryden_utils) imports torch, which the project
        # does not install: the turbulence is named, the mean wind still maps.
        missing.append("Dryden turbulence (RotorPy 3.0.0's DrydenGust needs torch)")
    wind = RotorPyWind(kind="constant", mean=tuple(w.mean)) if _nonzero(tuple(w.mean)) else RotorPyWind()
    if w.gusts.terms:
        missing.append("gust schedule")
    if (turb.enabled or _nonzero(tuple(w.mean))) and not aero.enabled:
        missing.append("wind (it acts only through RotorPy's aerodynamics, which are off)")
    if p.ground:
        differently.append("ground contact (RotorPy's: a 1 mm contact band, horizontal friction)")
    cfg = RotorPyPlantConfig(
        vehicle=vehicle,
        aero=aero,
        wind=wind,
        envelope=EnvelopeLimits(sc.envelope.max_distance, sc.envelope.max_speed, sc.envelope.max_body_rate),
        enable_ground=p.ground,
        initial_position=tuple(p.initial.position),
        initial_yaw=p.initial.yaw,
        integrator=rp.integrator,
        rtol=rp.rtol,
        atol=rp.atol,
        seed=sc.seed % 2**32,
        motor_cmd_decimation=g.dynamics.motor_cmd_decimation,
        accel_decimation=g.dynamics.accel_decimation,
        clock_decimation=g.dynamics.clock_decimation,
        telemetry_decimation=g.dynamics.telemetry_decimation,
    )
    return RotorPyMapping(cfg, tuple(missing), tuple(differently))


@dataclass(frozen=True)
class PlantChoice:
    """The plant node of a run: its ROS name, its module and its parameters' section."""

    name: str
    """``quadsim`` or ``rotorpy``."""
    node: str
    """ROS node name."""
    module: str
    """``python -m`` module of the node."""
    mapping: RotorPyMapping | None
    """RotorPy's parameters and what did not map (None for our plant)."""

    def custom_data(self) -> dict[str, str]:
        """What the bag records about the plant (``quadsim.plant``, ``quadsim.plant_not_modelled``)."""
        import json

        if self.mapping is None:
            return {"quadsim.plant": "quadsim", "quadsim.plant_not_modelled": "[]"}
        from quad_rotorpy.plant import ROTORPY_VERSION

        m = self.mapping
        return {
            "quadsim.plant": f"rotorpy {ROTORPY_VERSION}",
            "quadsim.plant_aerodynamics": "on" if m.config.aero.enabled else "off",
            "quadsim.plant_not_modelled": json.dumps(list(m.not_modelled)),
            "quadsim.plant_modelled_differently": json.dumps(list(m.modelled_differently)),
        }


def plant_choice(name: str, scenario: Scenario) -> PlantChoice:
    """The plant ``name`` (one of :data:`PLANTS`) for ``scenario``; ValueError naming it otherwise."""
    if name == "quadsim":
        return PlantChoice("quadsim", "dynamics_node", "quad_dynamics.dynamics_node", None)
    if name == "rotorpy":
        return PlantChoice("rotorpy", "rotorpy_plant_node", "quad_rotorpy.rotorpy_plant_node",
                           rotorpy_mapping(scenario))  # fmt: skip
    raise ValueError(f"--plant: must be one of {', '.join(PLANTS)}, got {name!r}")


def rotorpy_parameters(mapping: RotorPyMapping) -> dict[str, Any]:
    """The flat ROS parameters of ``rotorpy_plant_node`` for ``mapping``."""
    from quad_common.flatparams import flatten

    return {p.name: p.value for p in flatten(mapping.config, descriptions=False)}


_LAUNCH_KEYS = (
    "use_sim_time",
    "dt",
    "duration",
    "lockstep",
    "lockstep_timeout",
    "exit_when_done",
    "start",
    "wait_for_nodes",
    "recorder_window",
    "realtime_factor",
    "wait_for_readers",
    "wait_for_recorder",
    "position_loop",
)
"""The parameters of the plant's section that come from the launcher, not from the scenario."""


def with_plant(params: dict[str, dict[str, Any]], choice: PlantChoice) -> dict[str, dict[str, Any]]:
    """The node parameters ``params`` (node name -> flat parameters, ``dynamics_node`` first) with
    the plant node of ``choice`` in place of ``dynamics_node`` (the same launch settings)."""
    if choice.mapping is None:
        return params
    ours = params["dynamics_node"]
    section = {k: ours[k] for k in _LAUNCH_KEYS if k in ours}
    section.update(rotorpy_parameters(choice.mapping))
    return {choice.node: section, **{n: p for n, p in params.items() if n != "dynamics_node"}}
