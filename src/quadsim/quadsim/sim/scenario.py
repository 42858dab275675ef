"""Scenario files: one YAML document says everything about a run.

Top-level keys (all optional but ``name``; defaults are the paper's values)::

    name, description, duration (s), dt (s), seed,
    plant:        quad_dynamics.plant.PlantParams
    environment:  quad_dynamics.core.EnvironmentParams (wind, force, torque schedules)
    envelope:     quad_dynamics.core.EnvelopeParams (where a run is stopped as diverged)
    sensors:      quad_sensors.suite.SensorSuiteParams
    reference:    one of quad_reference.trajectories' kinds, selected by ``kind``
    controller:   ControllerParams (type adaptive | pd | se3, nominal model, loops, se3 gains)
    telemetry_rate: Hz of the four per-step telemetry topics (null: every step)
    rotorpy:      quad_rotorpy.config.RotorPyScenario (RotorPy's aerodynamics and integrator,
                  used by ``--plant rotorpy``)

Loading rejects unknown keys, wrong types, NaN and out-of-range values, and rates that are not
integer decimations of ``dt``, with one :class:`ScenarioError` line naming the file and the
dotted key. ``--set KEY=VALUE`` overrides use the same dotted keys; VALUE is parsed as YAML.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Literal

import numpy as np
import yaml

from quad_attitude_ctrl.controller import AttitudeCtrlParams
from quad_attitude_ctrl.se3 import Se3AttitudeParams
from quad_common.adaptive import IntegralTerms
from quad_common.controllers import ControllerError, is_shipped, parse
from quad_common.params import ParameterError, Params, check_range, from_mapping, replace_path
from quad_common.schedule import decimation, dt_ns
from quad_common.vehicle import VehicleParams
from quad_dynamics.core import EnvelopeParams, EnvironmentParams
from quad_dynamics.plant import PlantParams
from quad_position_ctrl.controller import PositionCtrlParams
from quad_position_ctrl.se3 import Se3PositionParams
from quad_reference.trajectories import HoverParams, ReferenceParams, reference_from_mapping
from quad_rotorpy.config import RotorPyScenario
from quad_sensors.sensors import SensorSuite, SensorSuiteParams

__all__ = [
    "ControllerParams",
    "IntegralVariant",
    "Rates",
    "Scenario",
    "ScenarioError",
    "Se3Gains",
    "load_scenario",
    "scenario_from_mapping",
    "scenario_path",
    "shipped_scenarios",
]


class ScenarioError(ValueError):
    """A scenario file or override is not acceptable: ``str()`` is one line naming file and key."""

    def __init__(self, source: str, key: str, reason: str) -> None:
        # One line whatever the input held (a YAML error spans lines; a key may hold a newline).
        reason = " ".join(str(reason).split())
        key = key if key.isprintable() else repr(key)
        self.source = source
        self.key = key
        self.reason = reason
        where = f"{source}: {key}" if key else source
        super().__init__(f"{where}: {reason}")


@dataclass(frozen=True)
class Se3Gains(Params):
    """Gains of the SE(3) baseline (Lee, Leok, McClamroch, CDC 2010), both loops.

    Defaults: the paper's PD gains (kx = kv = 25, kR = kOm = 50), so that the linearised
    error dynamics of each axis have the same poles as the paper's laws (13), (14) with exact
    drag compensation (see docs/paper-departures.md).
    """

    position: Se3PositionParams = field(default_factory=Se3PositionParams)
    """kx (1/s^2), kv (1/s) per world axis, multiplied by the nominal mass."""
    attitude: Se3AttitudeParams = field(default_factory=Se3AttitudeParams)
    """kR (1/s^2), kOm (1/s) per body axis, multiplied by the nominal inertia."""


@dataclass(frozen=True)
class IntegralVariant(Params):
    """What ``type: adaptive_integral`` sets in the robust adaptive terms of both loops: the integral
    sliding term, the dead zone of the adaptation and their boundary layer (docs/paper-departures.md).
    Every other setting of ``position.adaptive`` and ``attitude.adaptive`` is kept."""

    position: IntegralTerms = field(default_factory=IntegralTerms)
    """The position loop's (units of S: m/s-weighted, estimate m/s^2)."""
    attitude: IntegralTerms = field(
        default_factory=lambda: IntegralTerms(
            boundary_layer=0.02,
            integral_gain=(0.0, 0.0, 0.0),
            integral_limit=(0.0, 0.0, 0.0),
            dead_zone=False,
        )
    )
    """The attitude loop's (estimate rad/s^2)."""


@dataclass(frozen=True)
class ControllerParams(Params):
    """The controller pair and its nominal model (separate from the plant: model error is explicit)."""

    type: str = "adaptive"
    """``adaptive``: the paper's laws (13), (14); ``adaptive_integral``: the same laws with the integral
    sliding term of ``integral`` (not in the paper); ``pd``: the PD-like terms alone (adaptation
    off); ``se3``: the geometric tracking controller of Lee et al. (gains in ``se3``; the loops'
    rates, tilt clamp, command filter and mixer limits are those of ``position`` and ``attitude``).
    Any other controller by its string (``package.module:Class``, ``path/file.py:Class`` or a name
    registered in the entry-point group ``quadsim.controllers``; docs/controllers.md): it flies the
    loop of its level at that loop's rate (``position.rate`` or ``attitude.rate``), ``base``
    the other."""
    base: Literal["adaptive", "adaptive_integral", "pd", "se3"] = "adaptive"
    """The shipped controller whose loop flies beside a controller of another ``type`` (the
    attitude loop under a position-level controller, the position loop over an attitude-level
    one); unused with a shipped ``type``."""
    params: dict[str, Any] = field(default_factory=dict)
    """The own parameters of a controller of another ``type``: its constructor's keyword
    arguments (``--set controller.params.kp=2.0``)."""
    output: Literal["cmd_motor_speeds", "cmd_ctbm", "cmd_ctatt"] = "cmd_motor_speeds"
    """For a RotorPy-template controller (``update(t, state, flat_output)``): which of its outputs
    flies, by RotorPy's ``control_abstraction`` names: rotor speeds; collective thrust and body
    moments through the nominal mixer; collective thrust and attitude into ``base``'s attitude loop."""
    nominal: VehicleParams = field(default_factory=VehicleParams)
    """What the controllers believe the vehicle is."""
    position: PositionCtrlParams = field(default_factory=PositionCtrlParams)
    attitude: AttitudeCtrlParams = field(default_factory=AttitudeCtrlParams)
    se3: Se3Gains = field(default_factory=Se3Gains)
    """Gains of ``type: se3``."""
    integral: IntegralVariant = field(default_factory=IntegralVariant)
    """What ``type: adaptive_integral`` sets in ``position.adaptive`` and ``attitude.adaptive``."""

    def validate(self) -> None:
        if not is_shipped(self.type):
            try:
                parse(self.type)
            except ControllerError as exc:
                raise ParameterError("type", exc.reason) from None
        elif self.params:
            own = "se3" if self.type == "se3" else "position and controller.attitude"
            raise ParameterError(
                "params", f"are for another controller type; {self.type} takes its own in controller.{own}"
            )
        if self.position.ground_idle and not self.attitude.idle_at_zero_thrust:
            raise ParameterError(
                "attitude.idle_at_zero_thrust",
                "must be true when position.ground_idle is (else the landed vehicle's rotors keep "
                "turning at the speeds of the attitude law's torques)",
            )

    @property
    def shipped(self) -> str:
        """The shipped controller whose laws fly the shipped loops: ``type``, or ``base`` when
        ``type`` names another controller."""
        return self.type if is_shipped(self.type) else self.base

    @property
    def law(self) -> Literal["paper", "se3"]:
        """The shipped law the nodes run: ``se3`` for ``se3``, else ``paper`` (of :attr:`shipped`)."""
        return "se3" if self.shipped == "se3" else "paper"

    def effective(self) -> ControllerParams:
        """The loops as the nodes run them: with ``pd`` (or ``se3``, which has none) the adaptive
        terms of both loops switched off; with ``adaptive_integral`` the settings of ``integral`` in
        them (of :attr:`shipped`)."""
        kind = self.shipped
        if kind == "adaptive":
            return self
        if kind == "adaptive_integral":
            v = self.integral
            pos = dataclasses.replace(self.position, adaptive=v.position.apply(self.position.adaptive))
            att = dataclasses.replace(self.attitude, adaptive=v.attitude.apply(self.attitude.adaptive))
            return dataclasses.replace(self, position=pos, attitude=att)
        pos = dataclasses.replace(
            self.position, adaptive=dataclasses.replace(self.position.adaptive, enabled=False)
        )
        att = dataclasses.replace(
            self.attitude, adaptive=dataclasses.replace(self.attitude.adaptive, enabled=False)
        )
        return dataclasses.replace(self, position=pos, attitude=att)


@dataclass(frozen=True)
class Rates:
    """Decimations (in simulation steps) of every periodic activity."""

    position: int
    """Position loop and reference."""
    attitude: int
    """Attitude loop (motor commands)."""
    imu: int = 0
    """IMU samples and the plant's ground-truth acceleration (0: IMU disabled)."""
    measured: int = 0
    """Measured state ``odom`` (0: disabled)."""
    telemetry: int = 1
    """The telemetry topics ``ground_truth/rotor_speeds``, ``ground_truth/disturbance``,
    ``wrench_cmd`` and ``attitude_ctrl/adaptation`` (a multiple of ``attitude``; 1: every step)."""


@dataclass(frozen=True)
class Scenario(Params):
    """A whole run."""

    name: str = "unnamed"
    description: str = ""
    duration: float = 10.0
    """Simulated time, s."""
    dt: float = 0.001
    """Simulation step, s (RK4)."""
    seed: int = 0
    """Seed of every random stream of the run."""
    plant: PlantParams = field(default_factory=PlantParams)
    environment: EnvironmentParams = field(default_factory=EnvironmentParams)
    envelope: EnvelopeParams = field(default_factory=EnvelopeParams)
    sensors: SensorSuiteParams = field(default_factory=SensorSuiteParams)
    reference: ReferenceParams = field(
        default_factory=HoverParams, metadata={"loader": reference_from_mapping}
    )
    controller: ControllerParams = field(default_factory=ControllerParams)
    telemetry_rate: float | None = None
    """Rate of the four telemetry topics (``ground_truth/rotor_speeds``, ``ground_truth/disturbance``,
    ``wrench_cmd``, ``attitude_ctrl/adaptation``), Hz; None: every step (and every attitude
    update), the full scientific record. An integer decimation of the attitude loop's rate."""
    rotorpy: RotorPyScenario = field(default_factory=RotorPyScenario)
    """How RotorPy simulates this scenario when it is the plant (``--plant rotorpy``)."""

    def validate(self) -> None:
        check_range(self, "duration", 0.0, 1e6, lo_open=True)
        check_range(self, "dt", 1e-6, 0.1)
        dt_ns(self.dt)
        if self.seed < 0:
            raise ParameterError("seed", f"must be >= 0, got {self.seed}")
        self.rates()
        if not self.plant.ground:
            self._check_no_ground_hold()
        try:  # sensor rates and latencies must fit the step: the suite checks them on construction
            SensorSuite(self.sensors, np.random.default_rng(0), self.dt, self.plant.vehicle.gravity)
        except ParameterError as exc:
            raise exc.prefixed("sensors") from None

    def _check_no_ground_hold(self) -> None:
        """Without a ground (``plant.ground: false``) there is nothing to rest on: a ground hold would
        hold the estimates for as long as the vehicle flies below its height (it sags there)."""
        c = self.controller
        eff = c.effective()
        for loop in ("position", "attitude"):
            a = getattr(eff, loop).adaptive
            if a.enabled and a.ground_hold_height > 0.0:
                own = getattr(c, loop).adaptive.ground_hold_height > 0.0
                key = f"controller.{loop}.adaptive" if own else f"controller.integral.{loop}"
                raise ParameterError(
                    f"{key}.ground_hold_height",
                    f"must be 0 without a ground (plant.ground is false), got {a.ground_hold_height}",
                )

    def rates(self) -> Rates:
        """The loop decimations; ParameterError naming the key when a rate does not divide dt."""
        c = self.controller
        s = self.sensors
        imu = decimation(s.imu.rate_hz, self.dt, "sensors.imu.rate_hz") if s.imu.enabled else 0
        meas_rate = s.measured.rate_hz if s.measured.rate_hz is not None else s.imu.rate_hz
        key = "sensors.measured.rate_hz" if s.measured.rate_hz is not None else "sensors.imu.rate_hz"
        measured = decimation(meas_rate, self.dt, key) if s.measured.enabled else 0
        attitude = decimation(c.attitude.rate, self.dt, "controller.attitude.rate")
        telemetry = 1
        if self.telemetry_rate is not None:
            telemetry = decimation(self.telemetry_rate, self.dt, "telemetry_rate")
            if telemetry % attitude:
                raise ParameterError(
                    "telemetry_rate",
                    f"must divide the attitude loop's rate {c.attitude.rate:g} Hz, "
                    f"got {self.telemetry_rate:g} Hz",
                )
        return Rates(
            decimation(c.position.rate, self.dt, "controller.position.rate"),
            attitude,
            imu,
            measured,
            telemetry,
        )

    @property
    def steps(self) -> int:
        """Number of simulation steps."""
        return round(self.duration / self.dt)


def scenario_from_mapping(data: Mapping[str, Any], source: str = "<scenario>") -> Scenario:
    """Build a scenario from a mapping; ScenarioError naming ``source`` and the key."""
    try:
        return from_mapping(Scenario, data)
    except ParameterError as exc:
        raise ScenarioError(source, exc.key, exc.reason) from None


def _parse_override(item: str) -> tuple[str, Any]:
    key, sep, raw = item.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ScenarioError("--set", item, "must be KEY=VALUE with a dotted KEY")
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError as exc:
        raise ScenarioError("--set", key, f"VALUE is not valid YAML: {exc}") from None
    return key, value


def shipped_scenarios() -> dict[str, Path]:
    """Name -> path of the scenario files that ship with quadsim."""
    base = resources.files("quadsim") / "scenarios"
    out = {}
    for entry in sorted(base.iterdir(), key=lambda p: p.name.rsplit(".", 1)[0]):
        if entry.name.endswith(".yaml"):
            out[entry.name[: -len(".yaml")]] = Path(str(entry))
    return out


def scenario_path(name_or_path: str) -> Path:
    """A shipped scenario by name, or a file path; ScenarioError naming it when neither exists."""
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") or "/" in name_or_path:
        if not p.is_file():
            raise ScenarioError(str(p), "", "no such scenario file")
        return p
    shipped = shipped_scenarios()
    if name_or_path in shipped:
        return shipped[name_or_path]
    raise ScenarioError(name_or_path, "", f"no such scenario (shipped: {', '.join(shipped)})")


def load_raw(name_or_path: str) -> tuple[dict[str, Any], str]:
    """The YAML mapping of a scenario and its source path."""
    path = scenario_path(name_or_path)
    source = str(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ScenarioError(source, "", f"cannot read: {exc.strerror}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise ScenarioError(source, "", f"invalid YAML{where}: {getattr(exc, 'problem', exc)}") from None
    if not isinstance(data, dict):
        raise ScenarioError(source, "", "must be a YAML mapping")
    return data, source


def apply_overrides(data: dict[str, Any], overrides: Iterable[str]) -> dict[str, Any]:
    """``data`` with each KEY=VALUE applied."""
    for item in overrides:
        key, value = _parse_override(item)
        try:
            data = replace_path(data, key, value)
        except ParameterError as exc:
            raise ScenarioError("--set", exc.key, exc.reason) from None
    return data


def load_scenario(
    name_or_path: str,
    overrides: Iterable[str] = (),
    *,
    duration: float | None = None,
    seed: int | None = None,
    controller: str | None = None,
) -> Scenario:
    """Load a scenario by shipped name or path, with ``--set`` overrides and CLI shortcuts."""
    data, source = load_raw(name_or_path)
    data = apply_overrides(data, overrides)
    if duration is not None:
        data = replace_path(data, "duration", duration)
    if seed is not None:
        data = replace_path(data, "seed", seed)
    if controller is not None:
        data = replace_path(data, "controller.type", controller)
    return scenario_from_mapping(data, source)
