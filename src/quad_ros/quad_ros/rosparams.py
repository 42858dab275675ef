"""ROS 2 parameters bound to a frozen parameter dataclass (the only module here importing rclpy).

:class:`ParamBinding` declares one ROS parameter per leaf of the dataclass (names, kinds and
descriptions from :func:`quad_common.flatparams.flatten`), so that a params file given with
``--ros-args --params-file`` overrides the defaults, builds the validated object from the
declared values, and keeps it current: every later change is validated as a whole (the current
object plus all parameters of the request) with :func:`quad_common.flatparams.apply` and
rejected with a reason naming the key, or swapped in and handed to ``on_change``::

    binding = ParamBinding(node, PositionCtrlParams(), read_only=("rate",), on_change=ctrl.retune)
    ctrl = PositionController(binding.value, nominal)

Parameters that are not the binding's own (``use_sim_time``, other bindings) are ignored.
"""

from __future__ import annotations

import array
from collections.abc import Callable, Collection, Mapping
from typing import Any, Generic, TypeVar

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node
from rclpy.parameter import Parameter

from quad_common.flatparams import FlatParam, Kind, apply, flatten
from quad_common.params import ParameterError

__all__ = ["ROS_TYPES", "ParamBinding", "descriptor"]

T = TypeVar("T")

ROS_TYPES: dict[Kind, Parameter.Type] = {
    Kind.BOOL: Parameter.Type.BOOL,
    Kind.INTEGER: Parameter.Type.INTEGER,
    Kind.DOUBLE: Parameter.Type.DOUBLE,
    Kind.STRING: Parameter.Type.STRING,
    Kind.BOOL_ARRAY: Parameter.Type.BOOL_ARRAY,
    Kind.INTEGER_ARRAY: Parameter.Type.INTEGER_ARRAY,
    Kind.DOUBLE_ARRAY: Parameter.Type.DOUBLE_ARRAY,
    Kind.STRING_ARRAY: Parameter.Type.STRING_ARRAY,
    Kind.YAML: Parameter.Type.STRING,
}
"""The ROS parameter type of each kind (YAML travels as a STRING)."""

_KIND_TEXT = {
    Kind.BOOL: "a bool",
    Kind.INTEGER: "an integer",
    Kind.DOUBLE: "a double (write 1.0, not 1)",
    Kind.STRING: "a string",
    Kind.BOOL_ARRAY: "a list of bools",
    Kind.INTEGER_ARRAY: "a list of integers",
    Kind.DOUBLE_ARRAY: "a list of doubles (write 1.0, not 1)",
    Kind.STRING_ARRAY: "a list of strings",
    Kind.YAML: "a string of YAML flow text",
}


def descriptor(param: FlatParam, name: str | None = None) -> ParameterDescriptor:
    """The ROS descriptor of ``param`` (under the ROS name ``name``, default its own name).

    Description, type and read-only from the flat parameter; a metadata range with both bounds
    becomes ``floating_point_range`` (DOUBLE) or ``integer_range`` (INTEGER), step 0. Ranges of
    arrays or with an open side, and the YAML kind, are stated in ``additional_constraints``.
    """
    d = ParameterDescriptor()
    d.name = param.name if name is None else name
    d.type = ROS_TYPES[param.kind].value
    d.description = param.description
    d.read_only = bool(param.read_only)
    constraints = []
    if param.kind is Kind.YAML:
        constraints.append("YAML flow text")
    if param.range is not None:
        lo, hi = param.range
        bounded = lo is not None and hi is not None
        if bounded and param.kind is Kind.DOUBLE:
            d.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]
        elif bounded and param.kind is Kind.INTEGER and float(lo).is_integer() and float(hi).is_integer():
            d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=0)]
        lo_text = "-inf" if lo is None else lo
        hi_text = "inf" if hi is None else hi
        each = "each entry " if param.kind.is_array else ""
        constraints.append(f"{each}in [{lo_text}, {hi_text}]")
    d.additional_constraints = "; ".join(constraints)
    return d


def _plain(value: Any) -> Any:
    """A ROS parameter value as plain Python (array.array -> list)."""
    if isinstance(value, array.array):
        return value.tolist()
    return value


class ParamBinding(Generic[T]):
    """The ROS parameters of one parameter dataclass on ``node``, kept validated.

    ``initial`` gives the defaults (usually the dataclass defaults, or a scenario's values);
    values from the node's parameter overrides (params file, ``-p``) replace them at
    declaration, and the object built from them is checked at once: an invalid value raises
    :class:`ParameterError` naming the ROS parameter (the node must refuse to start). A wrong
    ROS type in the file (``1`` for a double) raises ParameterError too.

    ``read_only`` names leaves (or prefixes) that cannot change after declaration (see
    :func:`~quad_common.flatparams.flatten`); ``prefix`` (default none) puts every parameter
    below ``prefix.`` so that several bindings can share a node. ``on_change(new)`` is called
    after each accepted change, from the thread that set the parameters.
    """

    def __init__(
        self,
        node: Node,
        initial: T,
        *,
        read_only: Collection[str] = (),
        on_change: Callable[[T], None] | None = None,
        prefix: str = "",
    ) -> None:
        self._node = node
        self._on_change = on_change
        self._prefix = f"{prefix.strip('.')}." if prefix.strip(".") else ""
        flat = flatten(initial, read_only=read_only)
        self._params = {self._prefix + p.name: p for p in flat}
        declared = {p.name: self._declare(p) for p in flat}
        try:
            self._value: T = apply(initial, declared)
        except ParameterError as exc:
            raise self._ros_error(exc) from None
        node.add_on_set_parameters_callback(self._on_set)
        node.add_post_set_parameters_callback(self._post_set)

    @property
    def value(self) -> T:
        """The current validated object."""
        return self._value

    @property
    def names(self) -> tuple[str, ...]:
        """The ROS names of the bound parameters, in declaration order."""
        return tuple(self._params)

    @property
    def node(self) -> Node:
        """The node the parameters are declared on."""
        return self._node

    def flat(self) -> tuple[FlatParam, ...]:
        """The current object flattened (names without the prefix)."""
        marks = tuple(p.name for p in self._params.values() if p.read_only)
        return flatten(self._value, read_only=marks)

    # ----------------------------------------------------------------------------------------

    def _ros_error(self, exc: ParameterError) -> ParameterError:
        return exc.prefixed(self._prefix[:-1]) if self._prefix else exc

    def _declare(self, p: FlatParam) -> Any:
        """Declare ``p`` and return its effective (overridden) value as plain Python."""
        node = self._node
        name = self._prefix + p.name
        ros_type = ROS_TYPES[p.kind]
        final = descriptor(p, name)
        try:
            if p.kind.is_array:
                # An empty list has no ROS type (rclpy calls it a BYTE_ARRAY) and an empty list in
                # a params file arrives unset: declare by type, writable, then set an empty
                # typed list where needed, then apply the final (maybe read-only) descriptor.
                writable = descriptor(p, name)
                writable.read_only = False
                param = node.declare_parameter(name, p.value if p.value else ros_type, writable)
                if param.type_ == Parameter.Type.NOT_SET:
                    result = node.set_parameters([Parameter(name, ros_type, [])])[0]
                    if not result.successful:
                        raise ParameterError(name, f"cannot be set to an empty list: {result.reason}")
                if final.read_only:
                    node.set_descriptor(name, final)
            else:
                param = node.declare_parameter(name, p.value, final)
        except InvalidParameterTypeException:
            raise ParameterError(name, f"expected {_KIND_TEXT[p.kind]}, {self._given(name)}") from None
        except InvalidParameterValueException as exc:
            raise ParameterError(name, str(exc)) from None
        param = node.get_parameter_or(name)
        if param.type_ == Parameter.Type.NOT_SET:
            raise ParameterError(name, f"expected {_KIND_TEXT[p.kind]}, the parameter override has no value")
        return _plain(param.value)

    def _given(self, name: str) -> str:
        """What the parameter overrides hold for ``name`` (for an error message)."""
        overrides: Mapping[str, Parameter] = getattr(self._node, "_parameter_overrides", {})
        given = overrides.get(name)
        if given is None:
            return "got a value of another type"
        return f"the parameter override gives {given.type_.name} {_plain(given.value)!r}"

    def _changes(self, parameters: list[Parameter]) -> dict[str, Any]:
        n = len(self._prefix)
        return {p.name[n:]: _plain(p.value) for p in parameters if p.name in self._params}

    def _on_set(self, parameters: list[Parameter]) -> SetParametersResult:
        changes = self._changes(parameters)
        if not changes:
            return SetParametersResult(successful=True)
        try:
            apply(self._value, changes)
        except ParameterError as exc:
            return SetParametersResult(successful=False, reason=str(self._ros_error(exc)))
        except (ValueError, TypeError) as exc:  # a validate() that raised something else
            key = self._prefix + next(iter(changes))
            return SetParametersResult(successful=False, reason=f"{key}: {exc}")
        return SetParametersResult(successful=True)

    def _post_set(self, parameters: list[Parameter]) -> None:
        changes = self._changes(parameters)
        if not changes:
            return
        self._value = apply(self._value, changes)
        if self._on_change is not None:
            self._on_change(self._value)
