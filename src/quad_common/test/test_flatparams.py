"""flatten / apply / field_docs / params_yaml on the project's parameter dataclasses and on test ones."""

from __future__ import annotations

import dataclasses
import enum
import math
from dataclasses import dataclass, field
from typing import Any, Literal

import pytest
import yaml

from quad_attitude_ctrl.controller import AttitudeCtrlParams
from quad_common import flatparams
from quad_common.adaptive import AdaptiveParams
from quad_common.flatparams import (
    META_RANGE,
    META_READ_ONLY,
    FlatParam,
    Kind,
    apply,
    field_docs,
    flatten,
    meta,
    params_yaml,
)
from quad_common.params import ParameterError, Params, from_mapping
from quad_common.vehicle import VehicleParams
from quad_dynamics.core import EnvironmentParams
from quad_dynamics.plant import InertiaDrift, InitialState, MotorParams, PayloadStep, PlantParams
from quad_dynamics.schedules import StepTerm, schedule_from_mapping
from quad_dynamics.wind import wind_from_mapping
from quad_position_ctrl.controller import PositionCtrlParams
from quad_sensors.sensors import SensorSuiteParams
from quadsim.sim.scenario import Scenario, load_scenario, scenario_from_mapping

# --------------------------------------------------------------------------------------------
# Test dataclasses (module level so that get_type_hints resolves their annotations)
# --------------------------------------------------------------------------------------------


class Mode(enum.Enum):
    FAST = "fast"
    SLOW = "slow"


class Level(enum.Enum):
    LOW = 1
    HIGH = 2


@dataclass(frozen=True)
class Inner(Params):
    gain: float = field(default=2.0, metadata=meta(range=(0.0, 10.0)))
    """Gain, 1/s."""
    weights: tuple[float, float] = field(default=(1.0, 2.0), metadata=meta(range=(0.0, 5.0)))
    """Weights, 1."""
    count: int = field(default=3, metadata=meta(range=(1, None)))
    """Number of things."""


@dataclass(frozen=True)
class Outer(Params):
    scale: float = 1  # an int default in a float field: still a DOUBLE 1.0
    """Scale factor, m.
    Second line of the docstring."""
    flag: bool = False
    """A flag."""
    seed: int = 7
    mode: Mode = Mode.FAST
    """Speed mode."""
    level: Level = Level.LOW
    pick: Literal["a", "b"] = "a"
    tags: tuple[str, ...] = ()
    ids: tuple[int, ...] = (1, 2)
    mask: tuple[bool, bool] = (True, False)
    limit: float | None = None
    """Optional limit, N."""
    inner: Inner = field(default_factory=Inner)
    frozen: Inner = field(default_factory=Inner, metadata=meta(read_only=True))
    items: tuple[Inner, ...] = ()
    """A tuple of dataclasses."""


@dataclass(frozen=True)
class WithDict(Params):
    table: dict[str, float] = field(default_factory=dict)
    pair: tuple[int, float] = (1, 2.0)
    """Mixed tuple."""
    nothing: tuple[()] = ()


OUTER_KINDS = {
    "scale": Kind.DOUBLE,
    "flag": Kind.BOOL,
    "seed": Kind.INTEGER,
    "mode": Kind.STRING,
    "level": Kind.INTEGER,
    "pick": Kind.STRING,
    "tags": Kind.STRING_ARRAY,
    "ids": Kind.INTEGER_ARRAY,
    "mask": Kind.BOOL_ARRAY,
    "limit": Kind.YAML,
    "inner.gain": Kind.DOUBLE,
    "inner.weights": Kind.DOUBLE_ARRAY,
    "inner.count": Kind.INTEGER,
    "frozen.gain": Kind.DOUBLE,
    "frozen.weights": Kind.DOUBLE_ARRAY,
    "frozen.count": Kind.INTEGER,
    "items": Kind.YAML,
}

CUSTOM_OUTER = Outer(
    scale=2.5,
    flag=True,
    seed=-3,
    mode=Mode.SLOW,
    level=Level.HIGH,
    pick="b",
    tags=("x", "y z"),
    ids=(),
    mask=(False, True),
    limit=4.5,
    inner=Inner(gain=9.0, weights=(0.5, 5.0), count=12),
    frozen=Inner(gain=0.0),
    items=(Inner(gain=1.0), Inner(count=2)),
)


def values(obj: Any) -> dict[str, Any]:
    return {p.name: p.value for p in flatten(obj)}


def round_trip(obj: Any) -> Any:
    """Apply the flat values of ``obj`` to the defaults of its class."""
    return apply(type(obj)(), values(obj))


def error_of(obj: Any, changes: dict[str, Any]) -> ParameterError:
    with pytest.raises(ParameterError) as info:
        apply(obj, changes)
    return info.value


# --------------------------------------------------------------------------------------------
# flatten: names, kinds, values, descriptions, metadata
# --------------------------------------------------------------------------------------------


def test_kinds_and_values_come_from_type_hints():
    flat = {p.name: p for p in flatten(Outer())}
    assert list(flat) == list(OUTER_KINDS)  # depth first, field order
    assert {n: p.kind for n, p in flat.items()} == OUTER_KINDS
    assert flat["scale"].value == 1.0 and type(flat["scale"].value) is float
    assert flat["seed"].value == 7 and type(flat["seed"].value) is int
    assert flat["mode"].value == "fast"
    assert flat["level"].value == 1 and type(flat["level"].value) is int
    assert flat["tags"].value == []
    assert flat["ids"].value == [1, 2] and all(type(v) is int for v in flat["ids"].value)
    assert flat["mask"].value == [True, False]
    assert flat["limit"].value == "null"
    assert flat["inner.weights"].value == [1.0, 2.0]
    assert flat["items"].value == "[]"
    custom = {p.name: p for p in flatten(CUSTOM_OUTER)}
    assert custom["limit"].value == "4.5"
    assert yaml.safe_load(custom["items"].value) == [
        {"gain": 1.0, "weights": [1.0, 2.0], "count": 3},
        {"gain": 2.0, "weights": [1.0, 2.0], "count": 2},
    ]


def test_values_without_a_flat_form_are_yaml():
    flat = {p.name: p for p in flatten(WithDict(table={"a": 1.5}))}
    assert {n: p.kind for n, p in flat.items()} == {
        "table": Kind.YAML,
        "pair": Kind.YAML,
        "nothing": Kind.YAML,
    }
    assert yaml.safe_load(flat["table"].value) == {"a": 1.5}
    assert yaml.safe_load(flat["pair"].value) == [1, 2.0]


def test_descriptions_are_one_line_docstrings():
    flat = {p.name: p for p in flatten(Outer())}
    assert flat["scale"].description == "Scale factor, m. Second line of the docstring."
    assert flat["inner.gain"].description == "Gain, 1/s."
    assert flat["seed"].description == ""
    pos = {p.name: p for p in flatten(PositionCtrlParams())}
    assert pos["kp"].description == "k_p1, 1/s^2."
    assert pos["adaptive.gamma"].description == "Adaptation gain Gamma (the paper: 1)."
    assert "\n" not in pos["mapping_yaw"].description
    assert pos["mapping_yaw"].description.startswith("Yaw used in the arcsin mapping: ``desired`` psi_d")


def test_metadata_range_and_read_only():
    flat = {p.name: p for p in flatten(Outer())}
    assert flat["inner.gain"].range == (0.0, 10.0)
    assert flat["inner.weights"].range == (0.0, 5.0)
    assert flat["inner.count"].range == (1, None)
    assert flat["scale"].range is None
    assert {n for n, p in flat.items() if p.read_only} == {"frozen.gain", "frozen.weights", "frozen.count"}
    ro = {p.name for p in flatten(Outer(), read_only=("inner", "seed")) if p.read_only}
    assert ro == {
        "seed",
        "inner.gain",
        "inner.weights",
        "inner.count",
        "frozen.gain",
        "frozen.weights",
        "frozen.count",
    }
    ro = {p.name for p in flatten(Outer(), read_only=("inner.gain",)) if p.read_only}
    assert ro == {"inner.gain", "frozen.gain", "frozen.weights", "frozen.count"}
    # Exact names or dotted prefixes only: "inne" names nothing (a typo) and is an error.
    with pytest.raises(ParameterError) as info:
        flatten(Outer(), read_only=("inne",))
    assert info.value.key == "inne"


def test_meta_helper():
    assert meta() == {}
    assert meta(range=(0, 1), read_only=True, loader=str) == {
        META_RANGE: (0, 1),
        META_READ_ONLY: True,
        "loader": str,
    }
    with pytest.raises(TypeError):
        meta(range=(2.0, 1.0))
    with pytest.raises(TypeError):
        meta(range=(0.0,))


def test_position_ctrl_names_and_kinds():
    flat = flatten(PositionCtrlParams())
    assert [p.name for p in flat] == [
        "rate", "kp", "kd", "k1",
        "adaptive.enabled", "adaptive.gamma", "adaptive.lyapunov_weight", "adaptive.shape",
        "adaptive.boundary_layer", "adaptive.robust_sign", "adaptive.initial", "adaptive.minimum",
        "adaptive.maximum", "adaptive.integral_gain", "adaptive.integral_limit", "adaptive.dead_zone",
        "adaptive.robust_term", "adaptive.hold_when_saturated", "adaptive.ground_hold_height",
        "adaptive.leakage", "max_tilt", "min_vertical_force", "mapping_yaw",
        "ground_idle", "ground_idle_height",
        "failsafe.enabled", "failsafe.state_timeout", "failsafe.setpoint_timeout", "failsafe.land_after",
        "failsafe.descent_rate", "failsafe.open_loop_drop", "failsafe.hover_tau",
    ]  # fmt: skip
    kinds = {p.name: p.kind for p in flat}
    assert kinds["rate"] is Kind.DOUBLE and kinds["kp"] is Kind.DOUBLE_ARRAY
    assert kinds["adaptive.enabled"] is Kind.BOOL and kinds["adaptive.shape"] is Kind.STRING
    assert not any(p.read_only for p in flat)


def test_scenario_yaml_kinds_are_exactly_the_non_flat_fields():
    flat = {p.name: p for p in flatten(Scenario())}
    yaml_names = {n for n, p in flat.items() if p.kind is Kind.YAML}
    assert yaml_names == {
        "environment.wind",
        "environment.force",
        "environment.torque",
        "sensors.measured.rate_hz",
        "sensors.measured.timeout",
        "sensors.faults",
        "reference",
        "telemetry_rate",  # optional (None: every step)
        "controller.params",  # a controller of one's own: its constructor's keyword arguments
    }
    assert flat["seed"].kind is Kind.INTEGER
    assert flat["controller.type"].kind is Kind.STRING
    assert flat["plant.vehicle.mass"].kind is Kind.DOUBLE
    assert flat["controller.position.adaptive.maximum"].kind is Kind.DOUBLE_ARRAY
    assert yaml.safe_load(flat["reference"].value)["kind"] == "hover"


# --------------------------------------------------------------------------------------------
# Round trips
# --------------------------------------------------------------------------------------------


def test_round_trip_test_dataclasses():
    assert round_trip(CUSTOM_OUTER) == CUSTOM_OUTER
    assert round_trip(CUSTOM_OUTER) != Outer()
    assert apply(CUSTOM_OUTER, {}) == CUSTOM_OUTER
    back = apply(Outer(), {"tags": ["a"], "ids": [4, 5, 6], "items": "[{gain: 3}]"})
    assert back.tags == ("a",) and back.ids == (4, 5, 6)  # lists become tuples
    assert back.items == (Inner(gain=3.0),) and type(back.items[0].gain) is float


def test_round_trip_position_and_attitude():
    pos = PositionCtrlParams(
        rate=200.0,
        kp=(30.0, 31.0, 32.0),
        kd=(10.0, 11.0, 12.5),
        k1=(0.4, 1.0, 1.2),
        adaptive=AdaptiveParams(
            enabled=False, gamma=2.5, shape="scalar", boundary_layer=0.1, robust_sign="printed",
            initial=(1.0, 2.0, 3.0), minimum=(0.5, 0.5, 0.5), maximum=(10.0, 20.0, 30.0),
        ),
        max_tilt=0.7,
        min_vertical_force=0.2,
        mapping_yaw="measured",
    )  # fmt: skip
    assert round_trip(pos) == pos and pos != PositionCtrlParams()
    att = AttitudeCtrlParams(
        rate=500.0, kp=(60.0, 61.0, 62.0), kd=(5.0, 6.0, 7.0), filter_frequency=0.0,
        filter_damping=0.7, mixer_limits=True, adaptive=AdaptiveParams(lyapunov_weight=3.0),
    )  # fmt: skip
    assert round_trip(att) == att and att != AttitudeCtrlParams()


def test_round_trip_plant_environment_sensors():
    plant = PlantParams(
        vehicle=VehicleParams(mass=1.5, inertia=(0.02, 0.03, 0.04), max_rotor_speed=900.0),
        linear_drag=(0.1, 0.2, 0.3),
        rotor_inertia=2e-5,
        motor=MotorParams(lag_enabled=True, time_constant=0.05, limits_enabled=True),
        ground=False,
        inertia_drift=InertiaDrift(enabled=True, t_start=1.0, t_end=3.0, inertia_end=(0.03, 0.04, 0.05)),
        payload=PayloadStep(enabled=True, time=2.0, mass=-0.5, inertia=(0.001, 0.0, 0.002)),
        initial=InitialState(position=(1.0, -2.0, 0.5), yaw=0.3),
    )
    assert round_trip(plant) == plant
    env = EnvironmentParams(
        wind=wind_from_mapping(
            {
                "mean": [1.0, 0.0, -0.5],
                "gusts": {"terms": [{"kind": "step", "axis": "x", "t0": 2.0, "value": 3.0}]},
            }
        ),
        force=schedule_from_mapping(
            {
                "terms": [
                    {"kind": "sine", "axis": "z", "amplitude": 2.0, "frequency_hz": 0.5},
                    {"kind": "random", "axis": 1, "low": -1.0, "high": 1.0, "period": 0.5, "seed_offset": 3},
                    {"kind": "impulse", "t0": 4.0, "width": 0.05, "value": 10.0},
                ]
            }
        ),
        torque=schedule_from_mapping(
            {"terms": [{"kind": "ramp", "t0": 1.0, "t1": 2.0, "v0": 0.0, "v1": 0.3}]}
        ),
    )
    assert round_trip(env) == env and len(env.force.terms) == 3
    sensors = from_mapping(
        SensorSuiteParams,
        {
            "imu": {"rate_hz": 500.0, "gyro_bias_initial": [0.01, -0.02, 0.0]},
            "mocap": {"enabled": False},
            "measured": {"source": "gps_baro", "rate_hz": 100.0, "velocity_source": "differentiated"},
        },
    )
    flat = {p.name: p for p in flatten(sensors)}
    assert flat["measured.rate_hz"].kind is Kind.YAML and flat["measured.rate_hz"].value == "100.0"
    assert round_trip(sensors) == sensors


def test_round_trip_scenarios():
    data = {
        "name": "flat test",
        "seed": 42,
        "reference": {"kind": "circle", "radius": 2.0},
        "environment": {"force": {"terms": [{"kind": "constant", "axis": "y", "value": 1.5}]}},
        "controller": {"type": "pd", "nominal": {"mass": 4.0}, "position": {"kp": [20.0, 21.0, 22.0]}},
    }
    sc = scenario_from_mapping(data)
    assert round_trip(sc) == sc and sc != Scenario()
    paper = load_scenario("paper-sim")
    assert round_trip(paper) == paper
    # Idempotent: flattening the result gives the same flat values.
    assert values(round_trip(paper)) == values(paper)


# --------------------------------------------------------------------------------------------
# apply: errors name the dotted key, say what was expected and what was given
# --------------------------------------------------------------------------------------------


def test_unknown_name():
    err = error_of(Outer(), {"nope": 1})
    assert err.key == "nope" and "unknown" in err.reason
    err = error_of(Outer(), {"inner.gainn": 1.0})
    assert err.key == "inner.gainn" and "inner.gain" in err.reason


def test_wrong_types():
    err = error_of(Outer(), {"scale": "abc"})
    assert err.key == "scale" and "number" in err.reason and "str 'abc'" in err.reason
    err = error_of(Outer(), {"seed": True})
    assert err.key == "seed" and "integer" in err.reason and "bool True" in err.reason
    err = error_of(Outer(), {"flag": 1})
    assert err.key == "flag" and "bool" in err.reason and "int 1" in err.reason
    err = error_of(Outer(), {"ids": [1, 2.5]})
    assert err.key == "ids[1]" and "float 2.5" in err.reason
    err = error_of(Outer(), {"ids": 3})
    assert err.key == "ids" and "list" in err.reason
    err = error_of(Outer(), {"mask": [True]})
    assert err.key == "mask" and "2 entries" in err.reason
    err = error_of(Outer(), {"mode": "medium"})
    assert err.key == "mode" and "medium" in err.reason
    err = error_of(Outer(), {"pick": "c"})
    assert err.key == "pick"
    err = error_of(Outer(), {"limit": "[1"})
    assert err.key == "limit" and "YAML" in err.reason
    err = error_of(Outer(), {"limit": "abc"})
    assert err.key == "limit"
    err = error_of(PositionCtrlParams(), {"kp": [25.0, 25.0]})
    assert err.key == "kp" and "3 entries" in err.reason
    # An int for a double is a number: accepted and stored as a float.
    assert type(apply(Outer(), {"scale": 3}).scale) is float


def test_non_finite_values():
    assert error_of(Outer(), {"scale": math.nan}).key == "scale"
    assert error_of(Outer(), {"inner.gain": math.nan}).key == "inner.gain"
    assert error_of(PositionCtrlParams(), {"kd": [25.0, math.inf, 25.0]}).key == "kd[1]"
    assert (
        error_of(PositionCtrlParams(), {"adaptive.maximum": [1.0, 1.0, math.nan]}).key
        == "adaptive.maximum[2]"
    )


def test_metadata_range():
    err = error_of(Outer(), {"inner.gain": 10.5})
    assert err.key == "inner.gain" and err.reason == "must be in [0.0, 10.0], got 10.5"
    err = error_of(Outer(), {"inner.weights": [1.0, 5.25]})
    assert err.key == "inner.weights[1]" and "5.25" in err.reason
    err = error_of(Outer(), {"inner.count": 0})
    assert err.key == "inner.count" and err.reason == "must be in [1, inf], got 0"
    # Bounds are closed.
    ok = apply(Outer(), {"inner.gain": 10.0, "inner.weights": [0.0, 5.0], "inner.count": 1})
    assert ok.inner == Inner(gain=10.0, weights=(0.0, 5.0), count=1)


def test_nested_validation_errors_carry_the_full_key():
    err = error_of(PositionCtrlParams(), {"kp": [25.0, -1.0, 25.0]})
    assert err.key == "kp[1]" and "> 0.0" in err.reason
    assert error_of(PositionCtrlParams(), {"adaptive.gamma": -1.0}).key == "adaptive.gamma"
    assert error_of(PositionCtrlParams(), {"adaptive.initial": [40.0, 0.0, 0.0]}).key == "adaptive.initial[0]"
    assert error_of(Scenario(), {"controller.attitude.adaptive.gamma": -1.0}).key == (
        "controller.attitude.adaptive.gamma"
    )
    assert error_of(Scenario(), {"plant.vehicle.mass": 0.0}).key == "plant.vehicle.mass"
    err = error_of(Scenario(), {"environment.force": "{terms: [{kind: impulse, width: -1.0}]}"})
    assert err.key == "environment.force.terms[0].width"
    err = error_of(Scenario(), {"environment.torque": "{terms: [{kind: step, width: 1.0}]}"})
    assert err.key == "environment.torque.terms[0].width" and "unknown key" in err.reason
    assert error_of(Scenario(), {"reference": "{kind: spiral}"}).key == "reference.kind"
    err = error_of(Scenario(), {"sensors.gps.enabled": False, "sensors.measured.source": "gps_baro"})
    assert err.key == "sensors.measured.source"
    assert error_of(Scenario(), {"controller.position.rate": 333.0}).key == "controller.position.rate"


def test_the_whole_candidate_is_validated():
    """initial <= maximum: each change alone is invalid, both together are valid."""
    both = {"adaptive.initial": [40.0, 0.0, 0.0], "adaptive.maximum": [50.0, 35.0, 35.0]}
    new = apply(PositionCtrlParams(), both)
    assert new.adaptive.initial == (40.0, 0.0, 0.0) and new.adaptive.maximum == (50.0, 35.0, 35.0)
    assert error_of(PositionCtrlParams(), {"adaptive.initial": [40.0, 0.0, 0.0]}).key == "adaptive.initial[0]"
    # Fields not named keep their values.
    assert dataclasses.replace(new, adaptive=AdaptiveParams()) == PositionCtrlParams()


# --------------------------------------------------------------------------------------------
# field_docs
# --------------------------------------------------------------------------------------------


def test_field_docs():
    docs = field_docs(PositionCtrlParams)
    assert list(docs) == [f.name for f in dataclasses.fields(PositionCtrlParams)]
    assert docs["kp"] == "k_p1, 1/s^2."
    assert docs["adaptive"] == ""
    assert field_docs(Outer)["scale"] == "Scale factor, m.\nSecond line of the docstring."
    assert field_docs(Outer)["seed"] == ""
    # Inherited fields: StepTerm's axis is documented on its base class.
    assert field_docs(StepTerm)["axis"].startswith("Axis the term is added to")
    assert field_docs(VehicleParams)["mass"] == "Total mass, kg."
    # A class without source: every field, each "".
    made = dataclasses.make_dataclass("Made", [("x", float, 1.0)], frozen=True)
    assert field_docs(made) == {"x": ""}
    assert field_docs(Outer) is not field_docs(Outer)  # a copy: callers cannot spoil the cache
    with pytest.raises(TypeError):
        field_docs(Outer())  # type: ignore[arg-type]


# --------------------------------------------------------------------------------------------
# params_yaml
# --------------------------------------------------------------------------------------------


def unnest(data: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in data.items():
        if isinstance(value, dict):
            out.update(unnest(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def test_params_yaml_types_survive_yaml():
    given = {
        "a": 1.0,
        "b": 1e6,
        "c": 1e16,
        "d": 1e-5,
        "e": 3,
        "f": True,
        "g": "null",
        "h": "{x: 1, y: [1.0, 2.0]}",
        "i": [1.0, 2e16],
        "j": "true",
        "k.l": 2.0,
        "k.m": -1.5e-7,
        "on": "x",
        "s": ['a "quoted" b', "c: d", "é"],
        "empty": [],
    }
    text = params_yaml("/ns/node", given)
    doc = yaml.safe_load(text)
    assert list(doc) == ["/ns/node"] and list(doc["/ns/node"]) == ["ros__parameters"]
    got = doc["/ns/node"]["ros__parameters"]
    assert got["k"] == {"l": 2.0, "m": -1.5e-7}
    flat = unnest(got)
    assert flat == given
    for key, value in given.items():
        assert type(flat[key]) is type(value), key
    assert [type(v) for v in flat["i"]] == [float, float]
    lines = text.splitlines()
    assert lines[:2] == ["/ns/node:", "  ros__parameters:"]
    assert "    c: 1.0e+16" in lines and "    b: 1000000.0" in lines and "    d: 1.0e-05" in lines
    assert '    g: "null"' in lines and "    k:" in lines and "      l: 2.0" in lines


def test_params_yaml_honours_kinds_and_round_trips():
    p = FlatParam("x", Kind.DOUBLE, 1, "", None, False)
    q = FlatParam("v", Kind.DOUBLE_ARRAY, [1, 2], "", None, False)
    assert params_yaml("n", [p, q]) == "/n:\n  ros__parameters:\n    x: 1.0\n    v: [1.0, 2.0]\n"
    assert params_yaml("/quad/pos", []) == "/quad/pos:\n  ros__parameters: {}\n"
    for obj in (CUSTOM_OUTER, load_scenario("paper-sim"), PositionCtrlParams(kp=(1e-7, 1e6, 3.0))):
        doc = yaml.safe_load(params_yaml("/quad/node", flatten(obj)))
        flat = unnest(doc["/quad/node"]["ros__parameters"])
        assert flat == values(obj)
        assert apply(type(obj)(), flat) == obj


def test_params_yaml_rejects_what_ros_cannot_read():
    with pytest.raises(ParameterError) as info:
        params_yaml("/n", {"a.b": math.inf})
    assert info.value.key == "a.b"
    with pytest.raises(ParameterError) as info:
        params_yaml("/n", {"a": None})
    assert info.value.key == "a"
    with pytest.raises(ParameterError):
        params_yaml("/n", {"a": 1.0, "a.b": 2.0})
    with pytest.raises(ParameterError):
        params_yaml("bad name", {"a": 1.0})


def _clear_doc_caches() -> None:
    for cache in (
        flatparams._module_classes,
        flatparams._own_docs,
        flatparams._field_docs,
        flatparams._docs_of,
    ):
        cache.cache_clear()


def test_a_params_file_needs_no_docstrings_and_none_are_parsed_for_it():
    """``descriptions=False``: the same names, kinds and values, every description "", and no
    source file parsed (the launcher writes the params file; issue 15)."""
    _clear_doc_caches()
    bare = flatten(PositionCtrlParams(), descriptions=False)
    assert flatparams._module_classes.cache_info().currsize == 0
    full = flatten(PositionCtrlParams())
    assert flatparams._module_classes.cache_info().currsize > 0
    assert [(p.name, p.kind, p.value, p.range, p.read_only) for p in bare] == [
        (p.name, p.kind, p.value, p.range, p.read_only) for p in full
    ]
    assert all(p.description == "" for p in bare)
    assert {p.name: p.description for p in full}["kp"] == "k_p1, 1/s^2."


def test_prime_parses_ahead_what_flattening_a_node_configuration_needs():
    """After :func:`prime` (the fork server calls it), flattening a node's configuration parses
    no source file: a forked node inherits the work."""
    from quad_position_ctrl.config import PositionCtrlConfig

    _clear_doc_caches()
    assert flatparams.prime() >= 1
    parsed = flatparams._module_classes.cache_info()
    assert parsed.currsize > 0
    flat = {p.name: p.description for p in flatten(PositionCtrlConfig())}
    assert flatparams._module_classes.cache_info().misses == parsed.misses
    assert any(flat.values())
