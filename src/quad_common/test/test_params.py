"""Tests of the parameter machinery: from_mapping's rejections name the dotted key, replace_path
builds nested copies, and schedule.decimation accepts only integer decimations."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import pytest

from quad_common.adaptive import AdaptiveParams
from quad_common.frames import Vec3
from quad_common.params import (
    ParameterError,
    Params,
    check_len,
    check_nonneg,
    check_positive,
    from_mapping,
    replace_path,
    to_mapping,
)
from quad_common.schedule import decimation, dt_ns, due, stamp_ns
from quad_common.vehicle import VehicleParams


# A parameter tree shaped like the project's (package-local: quad_common cannot import the
# plant or the controllers).
@dataclass(frozen=True)
class MotorParams(Params):
    time_constant: float = 0.02
    """s."""
    lag_enabled: bool = False

    def validate(self) -> None:
        check_positive(self, "time_constant")


@dataclass(frozen=True)
class InitialState(Params):
    position: Vec3 = (0.0, 0.0, 0.0)
    """m."""

    def validate(self) -> None:
        check_len(self, "position", 3)


@dataclass(frozen=True)
class PlantParams(Params):
    vehicle: VehicleParams = field(default_factory=VehicleParams)
    linear_drag: Vec3 = (2.0, 5.0, 6.0)
    """N s/m."""
    angular_drag: Vec3 = (3.0, 5.0, 3.0)
    """N m s/rad."""
    motor: MotorParams = field(default_factory=MotorParams)
    initial: InitialState = field(default_factory=InitialState)
    ground: bool = True

    def validate(self) -> None:
        check_len(self, "linear_drag", 3)
        check_len(self, "angular_drag", 3)
        check_nonneg(self, "linear_drag", "angular_drag")


@dataclass(frozen=True)
class ControllerParams(Params):
    kp: Vec3 = (25.0, 25.0, 25.0)
    """1/s^2."""
    adaptive: AdaptiveParams = field(default_factory=AdaptiveParams)

    def validate(self) -> None:
        check_len(self, "kp", 3)
        check_positive(self, "kp")


@dataclass(frozen=True)
class Scenario(Params):
    plant: PlantParams = field(default_factory=PlantParams)
    controller: ControllerParams = field(default_factory=ControllerParams)
    name: str = "hover"
    steps: int = 100


def key_of(cls: type, data: dict) -> str:
    with pytest.raises(ParameterError) as exc:
        from_mapping(cls, data)
    assert isinstance(exc.value, ValueError)
    return exc.value.key


# --------------------------------------------------------------------------------------------
# from_mapping
# --------------------------------------------------------------------------------------------


def test_builds_nested_values_and_converts_ints() -> None:
    p = from_mapping(PlantParams, {"vehicle": {"mass": 2, "inertia": [1, 1.5, 2]}, "linear_drag": [0, 1, 2]})
    assert p.vehicle.mass == 2.0 and isinstance(p.vehicle.mass, float)
    assert p.vehicle.inertia == (1.0, 1.5, 2.0) and isinstance(p.vehicle.inertia, tuple)
    assert p.linear_drag == (0.0, 1.0, 2.0)
    assert p.vehicle.arm_length == VehicleParams().arm_length  # missing keys keep defaults
    assert from_mapping(PlantParams, to_mapping(p)) == p


def test_unknown_keys_are_named() -> None:
    assert key_of(PlantParams, {"mas": 5.0}) == "mas"
    assert key_of(PlantParams, {"vehicle": {"mass": 5.0, "masss": 1.0}}) == "vehicle.masss"
    assert key_of(PlantParams, {"motor": {"tau": 0.1}}) == "motor.tau"
    assert key_of(ControllerParams, {"adaptive": {"gama": 1.0}}) == "adaptive.gama"
    with pytest.raises(ParameterError, match="unknown key"):
        from_mapping(PlantParams, {"vehicle": {"masss": 1.0}})


def test_wrong_types_are_named() -> None:
    assert key_of(PlantParams, {"vehicle": {"mass": "heavy"}}) == "vehicle.mass"
    assert key_of(PlantParams, {"vehicle": {"mass": True}}) == "vehicle.mass"  # a bool is not a number
    assert key_of(PlantParams, {"ground": 1}) == "ground"
    assert key_of(PlantParams, {"vehicle": 5.0}) == "vehicle"
    assert key_of(PlantParams, {"linear_drag": 2.0}) == "linear_drag"
    assert key_of(PlantParams, {"vehicle": {"inertia": [1.0, 1.0, "x"]}}) == "vehicle.inertia[2]"
    assert key_of(ControllerParams, {"adaptive": {"shape": "vector"}}) == "adaptive.shape"
    assert key_of(ControllerParams, {"adaptive": {"enabled": "yes"}}) == "adaptive.enabled"


def test_non_finite_values_are_named() -> None:
    assert key_of(PlantParams, {"vehicle": {"mass": math.nan}}) == "vehicle.mass"
    assert key_of(PlantParams, {"vehicle": {"mass": math.inf}}) == "vehicle.mass"
    assert key_of(PlantParams, {"angular_drag": [1.0, math.nan, 1.0]}) == "angular_drag[1]"
    # Constructing directly is checked too.
    with pytest.raises(ParameterError) as exc:
        VehicleParams(gravity=math.nan)
    assert exc.value.key == "gravity"
    with pytest.raises(ParameterError) as exc:
        PlantParams(linear_drag=(1.0, 2.0, math.inf))
    assert exc.value.key == "linear_drag[2]"


def test_wrong_lengths_are_named() -> None:
    assert key_of(PlantParams, {"linear_drag": [1.0, 2.0]}) == "linear_drag"
    assert key_of(PlantParams, {"vehicle": {"inertia": [1.0, 2.0, 3.0, 4.0]}}) == "vehicle.inertia"
    assert key_of(PlantParams, {"initial": {"position": [0.0]}}) == "initial.position"


def test_validation_failures_are_named() -> None:
    assert key_of(PlantParams, {"vehicle": {"mass": -1.0}}) == "vehicle.mass"
    assert key_of(PlantParams, {"vehicle": {"inertia": [1.0, 1.0, 3.0]}}) == "vehicle.inertia"
    assert key_of(PlantParams, {"motor": {"time_constant": 0.0}}) == "motor.time_constant"
    assert key_of(ControllerParams, {"adaptive": {"initial": [0.0, 50.0, 0.0]}}) == "adaptive.initial[1]"
    assert key_of(ControllerParams, {"kp": [25.0, 0.0, 25.0]}) == "kp[1]"


def test_keys_are_dotted_paths_two_levels_down() -> None:
    assert key_of(Scenario, {"plant": {"vehicle": {"mass": -1.0}}}) == "plant.vehicle.mass"
    assert key_of(Scenario, {"plant": {"vehicle": {"mas": 1.0}}}) == "plant.vehicle.mas"
    assert key_of(Scenario, {"plant": {"vehicle": {"inertia": [1, 2]}}}) == "plant.vehicle.inertia"
    assert key_of(Scenario, {"controller": {"adaptive": {"shape": 1}}}) == "controller.adaptive.shape"
    assert key_of(Scenario, {"steps": 1.5}) == "steps"
    assert key_of(Scenario, {"name": 3}) == "name"
    s = from_mapping(
        Scenario, {"plant": {"vehicle": {"mass": 1.25}}, "controller": {"adaptive": {"shape": "scalar"}}}
    )
    assert s.plant.vehicle.mass == 1.25 and s.controller.adaptive.shape == "scalar"


def test_not_a_mapping() -> None:
    with pytest.raises(ParameterError):
        from_mapping(PlantParams, [1, 2])  # type: ignore[arg-type]


def test_frozen() -> None:
    p = AdaptiveParams()
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.gamma = 2.0  # type: ignore[misc]


# --------------------------------------------------------------------------------------------
# replace_path
# --------------------------------------------------------------------------------------------


def test_replace_path_builds_nested_copies() -> None:
    data = {"plant": {"vehicle": {"mass": 5.0, "arm_length": 0.2}, "ground": True}, "dt": 0.001}
    out = replace_path(data, "plant.vehicle.mass", 1.25)
    assert out == {"plant": {"vehicle": {"mass": 1.25, "arm_length": 0.2}, "ground": True}, "dt": 0.001}
    assert data["plant"]["vehicle"]["mass"] == 5.0  # the input is untouched
    assert out["plant"] is not data["plant"] and out["plant"]["vehicle"] is not data["plant"]["vehicle"]
    new = replace_path({}, "a.b.c", 3)
    assert new == {"a": {"b": {"c": 3}}}
    assert replace_path(data, "dt", 0.002)["dt"] == 0.002
    # The result loads: the dotted override reaches the nested dataclass.
    p = from_mapping(PlantParams, replace_path({}, "vehicle.mass", 2.0))
    assert p.vehicle.mass == 2.0


def test_replace_path_rejects_bad_paths() -> None:
    with pytest.raises(ParameterError) as exc:
        replace_path({"a": 1.0}, "a.b", 2.0)
    assert exc.value.key == "a"
    with pytest.raises(ParameterError):
        replace_path({}, "a..b", 1.0)


# --------------------------------------------------------------------------------------------
# schedule
# --------------------------------------------------------------------------------------------


def test_decimation_accepts_integer_rates() -> None:
    assert decimation(1000.0, 1e-3) == 1
    assert decimation(100.0, 1e-3) == 10
    assert decimation(1000.0 / 3.0, 1e-3) == 3
    assert decimation(333.3333333333, 1e-3) == 3


def test_decimation_rejects_300_hz_naming_the_key() -> None:
    with pytest.raises(ParameterError) as exc:
        decimation(300.0, 1e-3, key="sensors.imu.rate")
    assert exc.value.key == "sensors.imu.rate"
    assert "333.333" in exc.value.reason  # suggests the nearest rate that works
    for bad in (0.0, -100.0, 2000.0):
        with pytest.raises(ParameterError):
            decimation(bad, 1e-3)


def test_stamps_are_integer_nanoseconds() -> None:
    assert dt_ns(1e-3) == 1_000_000
    assert stamp_ns(12345, dt_ns(1e-3)) == 12_345_000_000
    assert [k for k in range(25) if due(k, 10)] == [0, 10, 20]
    with pytest.raises(ParameterError):
        dt_ns(1e-10)
