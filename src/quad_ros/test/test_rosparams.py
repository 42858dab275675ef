"""ParamBinding on real rclpy nodes (one process, no discovery): declaration, params files, sets."""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
import rclpy
from rcl_interfaces.msg import ParameterType
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter

from quad_common.adaptive import AdaptiveParams
from quad_common.flatparams import Kind, flatten, meta, params_yaml
from quad_common.params import ParameterError, Params
from quad_common.vehicle import VehicleParams
from quad_position_ctrl.controller import PositionCtrlParams
from quad_ros.rosparams import ROS_TYPES, ParamBinding, descriptor


@dataclass(frozen=True)
class Tuned(Params):
    gain: float = field(default=2.0, metadata=meta(range=(0.0, 10.0)))
    """Gain, 1/s."""
    count: int = field(default=3, metadata=meta(range=(1, 5)))
    """Number of things."""
    weights: tuple[float, float] = field(default=(1.0, 2.0), metadata=meta(range=(0.0, 5.0)))
    """Weights, 1."""
    limit: float | None = None
    """Optional limit, N."""
    tags: tuple[str, ...] = ()
    """Free tags."""
    ids: tuple[int, ...] = field(default=(), metadata=meta(read_only=True))
    """Fixed ids."""


class Recorder:
    def __init__(self) -> None:
        self.calls: list[Any] = []

    def __call__(self, value: Any) -> None:
        self.calls.append(value)


@pytest.fixture(scope="module", autouse=True)
def isolated_ros_env() -> Iterator[None]:
    """No discovery beyond this process, and a domain of its own (read by each rclpy.init)."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "OFF")
        mp.setenv("ROS_DOMAIN_ID", str(10 + os.getpid() % 90))
        if "RMW_IMPLEMENTATION" not in os.environ:
            mp.setenv("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
        yield


@pytest.fixture
def ros() -> Iterator[Any]:
    """A factory of nodes on fresh contexts (args go to rclpy.init); all shut down afterwards."""
    made: list[tuple[Context, list[Node]]] = []

    def make(name: str, args: list[str] | None = None, **kwargs: Any) -> Node:
        ctx = Context()
        rclpy.init(args=args, context=ctx)
        node = Node(name, context=ctx, **kwargs)
        made.append((ctx, [node]))
        return node

    yield make
    for ctx, nodes in made:
        for node in nodes:
            node.destroy_node()
        rclpy.shutdown(context=ctx)


def write_params(tmp_path: Path, fqn: str, params: Any) -> str:
    path = tmp_path / "params.yaml"
    path.write_text(params_yaml(fqn, params))
    return str(path)


def ros_value(node: Node, name: str) -> Any:
    value = node.get_parameter(name).value
    return list(value) if not isinstance(value, (bool, int, float, str)) else value


def set_one(node: Node, name: str, value: Any) -> Any:
    return node.set_parameters([Parameter(name, value=value)])[0]


# --------------------------------------------------------------------------------------------


def test_every_field_declared_with_its_descriptor(ros):
    node = ros("decl")
    binding = ParamBinding(node, PositionCtrlParams(), read_only=("rate",))
    flat = flatten(PositionCtrlParams(), read_only=("rate",))
    assert binding.names == tuple(p.name for p in flat)
    assert binding.value == PositionCtrlParams()
    for p in flat:
        d = node.describe_parameter(p.name)
        assert d.description == p.description and d.description
        assert d.type == ROS_TYPES[p.kind].value
        assert d.read_only == (p.name == "rate")
        assert ros_value(node, p.name) == p.value
    assert node.describe_parameter("kp").type == ParameterType.PARAMETER_DOUBLE_ARRAY
    assert node.describe_parameter("adaptive.shape").type == ParameterType.PARAMETER_STRING


def test_nan_is_rejected_naming_the_key_and_the_old_value_stays(ros):
    node = ros("nan")
    changed = Recorder()
    binding = ParamBinding(node, PositionCtrlParams(), on_change=changed)
    result = set_one(node, "kd", [25.0, math.nan, 25.0])
    assert not result.successful and result.reason.startswith("kd[1]: must be finite")
    result = set_one(node, "max_tilt", math.nan)
    assert not result.successful and result.reason.startswith("max_tilt: must be finite")
    assert binding.value == PositionCtrlParams()
    assert ros_value(node, "kd") == [25.0, 25.0, 25.0] and ros_value(node, "max_tilt") == 1.2
    assert changed.calls == []


def test_invalid_values_and_types_are_rejected(ros):
    node = ros("bad")
    changed = Recorder()
    binding = ParamBinding(node, PositionCtrlParams(), read_only=("rate",), on_change=changed)
    result = set_one(node, "kp", [25.0, -1.0, 25.0])
    assert not result.successful and result.reason == "kp[1]: must be > 0.0, got -1.0"
    result = set_one(node, "adaptive.gamma", -0.5)
    assert not result.successful and result.reason.startswith("adaptive.gamma: ")
    result = set_one(node, "mapping_yaw", "sideways")
    assert not result.successful and result.reason.startswith("mapping_yaw: ")
    result = set_one(node, "max_tilt", "abc")  # rclpy checks the static type
    assert not result.successful and "type" in result.reason
    result = set_one(node, "kp", [25.0, 25.0])
    assert not result.successful and result.reason.startswith("kp: must have 3 entries")
    result = set_one(node, "rate", 50.0)
    assert not result.successful and "read-only" in result.reason
    assert binding.value == PositionCtrlParams() and changed.calls == []
    assert ros_value(node, "rate") == 100.0 and ros_value(node, "kp") == [25.0, 25.0, 25.0]


def test_a_good_gain_is_accepted_and_delivered_once(ros):
    node = ros("good")
    changed = Recorder()
    binding = ParamBinding(node, PositionCtrlParams(), on_change=changed)
    result = set_one(node, "kp", [30.0, 31.0, 32.0])
    assert result.successful
    expected = dataclasses.replace(PositionCtrlParams(), kp=(30.0, 31.0, 32.0))
    assert changed.calls == [expected] and binding.value == expected
    assert ros_value(node, "kp") == [30.0, 31.0, 32.0]
    # Parameters that are not the binding's own are left alone.
    assert set_one(node, "use_sim_time", True).successful
    assert len(changed.calls) == 1


def test_the_whole_request_is_validated_together(ros):
    node = ros("atomic")
    changed = Recorder()
    binding = ParamBinding(node, PositionCtrlParams(), on_change=changed)
    alone = set_one(node, "adaptive.initial", [40.0, 0.0, 0.0])  # above maximum 35
    assert not alone.successful and alone.reason.startswith("adaptive.initial[0]")
    result = node.set_parameters_atomically(
        [
            Parameter("adaptive.initial", value=[40.0, 0.0, 0.0]),
            Parameter("adaptive.maximum", value=[50.0, 35.0, 35.0]),
        ]
    )
    assert result.successful
    adaptive = AdaptiveParams(initial=(40.0, 0.0, 0.0), maximum=(50.0, 35.0, 35.0))
    assert changed.calls == [dataclasses.replace(PositionCtrlParams(), adaptive=adaptive)]
    assert binding.value.adaptive == adaptive
    # Validation starts from the current object: lowering the maximum below initial fails now.
    result = set_one(node, "adaptive.maximum", [35.0, 35.0, 35.0])
    assert not result.successful and result.reason.startswith("adaptive.initial[0]")


def test_metadata_ranges_yaml_and_empty_arrays(ros):
    node = ros("tuned")
    changed = Recorder()
    binding = ParamBinding(node, Tuned(), on_change=changed)
    d = node.describe_parameter("gain")
    assert d.description == "Gain, 1/s." and len(d.floating_point_range) == 1
    fr = d.floating_point_range[0]
    assert (fr.from_value, fr.to_value, fr.step) == (0.0, 10.0, 0.0)
    ir = node.describe_parameter("count").integer_range[0]
    assert (ir.from_value, ir.to_value, ir.step) == (1, 5, 0)
    assert node.describe_parameter("weights").additional_constraints == "each entry in [0.0, 5.0]"
    assert node.describe_parameter("limit").type == ParameterType.PARAMETER_STRING
    # Empty arrays are declared with their element type, and the metadata read-only holds.
    assert node.describe_parameter("tags").type == ParameterType.PARAMETER_STRING_ARRAY
    assert ros_value(node, "tags") == [] and ros_value(node, "ids") == []
    assert node.describe_parameter("ids").read_only
    assert not set_one(node, "ids", [1, 2]).successful

    result = set_one(node, "gain", 10.5)  # rclpy applies the descriptor range
    assert not result.successful and "gain" in result.reason
    result = set_one(node, "weights", [1.0, 6.0])  # arrays: the binding applies it per entry
    assert not result.successful and result.reason == "weights[1]: must be in [0.0, 5.0], got 6.0"
    result = set_one(node, "limit", "[1")
    assert not result.successful and result.reason.startswith("limit: expected YAML")
    assert changed.calls == []

    assert set_one(node, "limit", "2.5").successful
    assert set_one(node, "tags", ["a", "b c"]).successful
    assert set_one(node, "gain", 10.0).successful
    assert binding.value == Tuned(gain=10.0, limit=2.5, tags=("a", "b c"))
    assert [c.limit for c in changed.calls] == [2.5, 2.5, 2.5] and len(changed.calls) == 3


def test_params_file_is_applied_at_declaration(ros, tmp_path):
    custom = PositionCtrlParams(
        kp=(20.0, 21.0, 22.0),
        max_tilt=0.8,
        mapping_yaw="measured",
        adaptive=AdaptiveParams(gamma=2.0, shape="scalar", maximum=(1e6, 35.0, 1e-7)),
    )
    path = write_params(tmp_path, "/quad/file_node", flatten(custom))
    node = ros("file_node", args=["--ros-args", "--params-file", path], namespace="quad")
    changed = Recorder()
    binding = ParamBinding(node, PositionCtrlParams(), read_only=("rate",), on_change=changed)
    assert binding.value == custom
    assert ros_value(node, "kp") == [20.0, 21.0, 22.0] and ros_value(node, "adaptive.shape") == "scalar"
    assert changed.calls == []  # declaration is not a change


def test_params_file_for_yaml_kinds_and_empty_arrays(ros, tmp_path):
    custom = Tuned(gain=0.5, count=5, limit=3.25, tags=("x",), ids=(7, 8))
    path = write_params(tmp_path, "/tuned_file", flatten(custom))
    node = ros("tuned_file", cli_args=["--ros-args", "--params-file", path])
    assert ParamBinding(node, Tuned()).value == custom
    # An empty list in the file makes a non-empty default empty.
    path = write_params(tmp_path, "/tuned_empty", {"tags": [], "limit": "null"})
    node = ros("tuned_empty", cli_args=["--ros-args", "--params-file", path])
    assert ParamBinding(node, Tuned(tags=("a",), limit=1.0)).value == Tuned()


@pytest.mark.parametrize(
    ("params", "key", "reason"),
    [
        ({"kp": [-1.0, 25.0, 25.0]}, "kp[0]", "must be > 0.0"),
        ({"adaptive": {"initial": [36.0, 0.0, 0.0]}}, "adaptive.initial[0]", "must lie in"),
        ({"max_tilt": "steep"}, "max_tilt", "expected a double"),
        ({"rate": 100}, "rate", "expected a double"),  # an integer where a double is declared
        ({"mapping_yaw": "sideways"}, "mapping_yaw", "must be one of"),
    ],
)
def test_invalid_params_file_refuses_to_start(ros, tmp_path, params, key, reason):
    path = write_params(tmp_path, "/bad_file", params)
    node = ros("bad_file", cli_args=["--ros-args", "--params-file", path])
    with pytest.raises(ParameterError) as info:
        ParamBinding(node, PositionCtrlParams())
    assert info.value.key == key and reason in info.value.reason


def test_params_file_outside_the_descriptor_range_refuses_to_start(ros, tmp_path):
    path = write_params(tmp_path, "/range_file", {"gain": 11.0})
    node = ros("range_file", cli_args=["--ros-args", "--params-file", path])
    with pytest.raises(ParameterError) as info:
        ParamBinding(node, Tuned())
    assert info.value.key == "gain"


def test_two_prefixed_bindings_share_a_node(ros, tmp_path):
    path = write_params(tmp_path, "/shared", {"nominal": {"mass": 1.25}})
    node = ros("shared", cli_args=["--ros-args", "--params-file", path])
    pos_calls, nom_calls = Recorder(), Recorder()
    pos = ParamBinding(node, PositionCtrlParams(), prefix="position", on_change=pos_calls)
    nom = ParamBinding(node, VehicleParams(), prefix="nominal", on_change=nom_calls)
    assert nom.value == VehicleParams(mass=1.25) and pos.value == PositionCtrlParams()
    assert "position.adaptive.gamma" in pos.names and "nominal.inertia" in nom.names
    assert set_one(node, "nominal.mass", 2.0).successful
    assert nom_calls.calls == [VehicleParams(mass=2.0)] and pos_calls.calls == []
    result = set_one(node, "position.kp", [0.0, 1.0, 1.0])
    assert not result.successful and result.reason.startswith("position.kp[0]: ")
    result = set_one(node, "nominal.inertia", [1.0, 1.0, 3.0])
    assert not result.successful and result.reason.startswith("nominal.inertia: violates")


def test_descriptor_of_open_ranges_and_yaml():
    p = flatten(Tuned())[0]._replace(range=(0.0, None))
    d = descriptor(p, "ns.gain")
    assert d.name == "ns.gain" and list(d.floating_point_range) == []
    assert d.additional_constraints == "in [0.0, inf]"
    y = next(q for q in flatten(Tuned()) if q.kind is Kind.YAML)
    assert descriptor(y).additional_constraints == "YAML flow text"
