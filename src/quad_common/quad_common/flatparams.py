"""Flat, ROS-shaped views of the parameter dataclasses: names, kinds, values, descriptions.

A :class:`quad_common.params.Params` tree is flattened into one :class:`FlatParam` per leaf
field, with a dotted name (``adaptive.gamma``), a :class:`Kind` (the ROS parameter type it maps
to), the ROS value, the field's docstring as description, the metadata range and whether it is
read-only. Kinds come from the resolved type hints, never from the value::

    bool -> BOOL          int -> INTEGER         float -> DOUBLE        str -> STRING
    Literal / Enum of str (int, bool) -> STRING (INTEGER, BOOL)
    tuple[X, ...] or tuple[X, X, X] of one of those -> BOOL_ARRAY ... STRING_ARRAY
    anything else -> YAML: a STRING holding a YAML flow document of the value (Optional and
    other unions, fields with a ``loader`` (tagged unions), tuples of dataclasses, dicts, ...)

:func:`apply` goes the other way: flat values in, a new validated object out, built through
:func:`~quad_common.params.to_mapping` / :func:`~quad_common.params.from_mapping` so that every
check of the dataclasses runs and every error names the dotted key. :func:`params_yaml` writes
a ROS 2 params file (``--ros-args --params-file``). Pure: no rclpy, no message packages
(:mod:`quad_ros.rosparams` is the ROS side).

Field metadata read here (build it with :func:`meta`)::

    gain: float = dataclasses.field(default=1.0, metadata=meta(range=(0.0, 10.0)))
"""

from __future__ import annotations

import array
import ast
import dataclasses
import difflib
import enum
import functools
import inspect
import itertools
import json
import math
import re
import sys
import typing
from collections.abc import Collection, Iterable, Mapping
from typing import Any, NamedTuple, TypeVar

import yaml

from quad_common.params import ParameterError, from_mapping, replace_path, to_mapping

__all__ = [
    "META_RANGE",
    "META_READ_ONLY",
    "FlatParam",
    "Kind",
    "apply",
    "field_docs",
    "flatten",
    "meta",
    "params_yaml",
    "prime",
]

META_RANGE = "range"
"""Field metadata key: ``(lo, hi)``, closed bounds of the value (each entry of an array); ``None``
for an open side."""
META_READ_ONLY = "read_only"
"""Field metadata key: ``True`` makes the field (or every leaf below a nested dataclass) read-only."""

T = TypeVar("T")


class Kind(enum.Enum):
    """The ROS parameter type a leaf field maps to (YAML: a STRING holding YAML flow text)."""

    BOOL = "bool"
    INTEGER = "integer"
    DOUBLE = "double"
    STRING = "string"
    BOOL_ARRAY = "bool_array"
    INTEGER_ARRAY = "integer_array"
    DOUBLE_ARRAY = "double_array"
    STRING_ARRAY = "string_array"
    YAML = "yaml"

    @property
    def is_array(self) -> bool:
        """True for the four array kinds."""
        return self in _ELEMENT_KIND

    @property
    def element(self) -> Kind | None:
        """The scalar kind of one entry of an array kind, else None."""
        return _ELEMENT_KIND.get(self)


_ELEMENT_KIND = {
    Kind.BOOL_ARRAY: Kind.BOOL,
    Kind.INTEGER_ARRAY: Kind.INTEGER,
    Kind.DOUBLE_ARRAY: Kind.DOUBLE,
    Kind.STRING_ARRAY: Kind.STRING,
}
_ARRAY_OF = {v: k for k, v in _ELEMENT_KIND.items()}
_SCALAR_TYPES: dict[type, Kind] = {bool: Kind.BOOL, int: Kind.INTEGER, float: Kind.DOUBLE, str: Kind.STRING}
_EXPECTED = {
    Kind.BOOL: "a bool (true or false)",
    Kind.INTEGER: "an integer",
    Kind.DOUBLE: "a number (double)",
    Kind.STRING: "a string",
    Kind.BOOL_ARRAY: "a list of bools",
    Kind.INTEGER_ARRAY: "a list of integers",
    Kind.DOUBLE_ARRAY: "a list of numbers (doubles)",
    Kind.STRING_ARRAY: "a list of strings",
    Kind.YAML: "YAML flow text (a string)",
}


class FlatParam(NamedTuple):
    """One leaf field as a ROS parameter."""

    name: str
    """Dotted name, e.g. ``adaptive.gamma``."""
    kind: Kind
    """ROS type of the parameter."""
    value: Any
    """The ROS value: bool, int, float, str or a list of one of them (YAML: the text)."""
    description: str
    """The field's docstring on one line (unit included); "" when it has none."""
    range: tuple[Any, Any] | None
    """``(lo, hi)`` from the field metadata (closed; None for an open side), or None."""
    read_only: bool
    """Not to be changed after start-up."""


def meta(*, range: tuple[Any, Any] | None = None, read_only: bool = False, **other: Any) -> dict[str, Any]:
    """Field metadata for ``dataclasses.field(metadata=...)``: range, read-only, and ``other`` keys."""
    out: dict[str, Any] = dict(other)
    if range is not None:
        out[META_RANGE] = _normalise_range(range, "range")
    if read_only:
        out[META_READ_ONLY] = True
    return out


def _normalise_range(rng: Any, where: str) -> tuple[Any, Any]:
    if not isinstance(rng, (tuple, list)) or len(rng) != 2:
        raise TypeError(f"{where}: a range must be (lo, hi), got {rng!r}")
    lo, hi = rng
    for bound in (lo, hi):
        if bound is not None and (isinstance(bound, bool) or not isinstance(bound, (int, float))):
            raise TypeError(f"{where}: range bounds must be numbers or None, got {rng!r}")
    if lo is not None and hi is not None and not lo <= hi:
        raise TypeError(f"{where}: range must have lo <= hi, got {rng!r}")
    return (lo, hi)


# --------------------------------------------------------------------------------------------
# Field docstrings
# --------------------------------------------------------------------------------------------


@functools.cache
def _module_classes(filename: str) -> dict[str, ast.ClassDef]:
    """Qualified name -> class definition, of every class in the source file ``filename`` (one
    parse per file: ``inspect.getsource`` parses the whole module again for each class, which cost
    each node process ~0.1 s of CPU at start-up, issue 15)."""
    try:
        with open(filename, encoding="utf-8") as fh:
            tree = ast.parse(fh.read(), filename)
    except (OSError, SyntaxError, ValueError, UnicodeDecodeError):
        return {}
    out: dict[str, ast.ClassDef] = {}

    def walk(body: list[ast.stmt], prefix: str) -> None:
        for n in body:
            if isinstance(n, ast.ClassDef):
                out.setdefault(prefix + n.name, n)
                walk(n.body, f"{prefix}{n.name}.")
            elif isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef):
                walk(n.body, f"{prefix}{n.name}.<locals>.")

    walk(tree.body, "")
    return out


@functools.cache
def _own_docs(cls: type) -> dict[str, str]:
    """Docstrings of the fields written in the body of ``cls`` itself."""
    filename = getattr(sys.modules.get(cls.__module__), "__file__", None)
    node = _module_classes(filename).get(cls.__qualname__) if filename else None
    if node is None:
        return {}
    docs: dict[str, str] = {}
    body = node.body
    for stmt, nxt in itertools.pairwise(body):
        if (
            isinstance(stmt, ast.AnnAssign)
            and isinstance(stmt.target, ast.Name)
            and isinstance(nxt, ast.Expr)
            and isinstance(nxt.value, ast.Constant)
            and isinstance(nxt.value.value, str)
        ):
            docs[stmt.target.id] = inspect.cleandoc(nxt.value.value)
    return docs


@functools.cache
def _field_docs(cls: type) -> tuple[tuple[str, str], ...]:
    merged: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if klass is object:
            continue
        merged.update(_own_docs(klass))
    return tuple((f.name, merged.get(f.name, "")) for f in dataclasses.fields(cls))


def field_docs(cls: type) -> dict[str, str]:
    """Field name -> docstring (the string literal right after the field; "" where there is none).

    Parsed with :mod:`ast` from the source files of ``cls`` and of its bases (inherited
    fields included, a subclass's docstring winning); cached per class.
    """
    if not (isinstance(cls, type) and dataclasses.is_dataclass(cls)):
        raise TypeError(f"field_docs needs a dataclass type, got {cls!r}")
    return dict(_field_docs(cls))


def prime(module_suffix: str = ".config") -> int:
    """Work out now what :func:`flatten` needs of every dataclass defined in the modules loaded
    so far whose name ends with ``module_suffix`` (their leaves and field docstrings, cached per
    class); returns how many classes.

    For a process that forks others (:mod:`quad_ros.forkstart`): a forked node inherits the
    result instead of parsing its configuration's source files itself (0.07 s of CPU per node,
    issue 15). The nodes' configurations live in each package's ``config`` module."""
    n = 0
    for name, module in list(sys.modules.items()):
        if module is None or not name.endswith(module_suffix):
            continue
        for value in list(vars(module).values()):
            if _is_nested(value) and getattr(value, "__module__", None) == name:
                for leaf in _leaves(value):
                    _docs_of(leaf.owner)
                n += 1
    return n


def _one_line(text: str) -> str:
    return " ".join(text.split())


# --------------------------------------------------------------------------------------------
# Kinds
# --------------------------------------------------------------------------------------------


def _scalar_kind(tp: Any) -> Kind | None:
    """BOOL/INTEGER/DOUBLE/STRING for a type that maps to one ROS scalar, else None."""
    if isinstance(tp, type):
        if tp in _SCALAR_TYPES:
            return _SCALAR_TYPES[tp]
        if issubclass(tp, enum.Enum):
            return _common_kind(tuple(m.value for m in tp))
        return None
    if typing.get_origin(tp) is typing.Literal:
        return _common_kind(typing.get_args(tp))
    return None


def _common_kind(values: tuple[Any, ...]) -> Kind | None:
    kinds = {_SCALAR_TYPES.get(type(v)) for v in values}
    if len(kinds) != 1 or None in kinds:
        return None
    return kinds.pop()


def _kind_of(tp: Any) -> Kind:
    scalar = _scalar_kind(tp)
    if scalar is not None:
        return scalar
    if typing.get_origin(tp) is tuple:
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            elements: tuple[Any, ...] = (args[0],)
        else:
            elements = args
        if elements and elements != ((),):
            kinds = {_scalar_kind(a) for a in elements}
            if len(kinds) == 1 and None not in kinds:
                return _ARRAY_OF[kinds.pop()]
    return Kind.YAML


def _is_nested(tp: Any) -> bool:
    return isinstance(tp, type) and dataclasses.is_dataclass(tp)


class _Leaf(NamedTuple):
    name: str
    kind: Kind
    hint: Any
    field: dataclasses.Field  # type: ignore[type-arg]
    owner: type
    """The dataclass whose field this is (its docstring is looked up only when asked for)."""
    range: tuple[Any, Any] | None
    read_only: bool
    """From metadata (the field's own or a nested ancestor's)."""

    @property
    def doc(self) -> str:
        return _one_line(_docs_of(self.owner).get(self.field.name, ""))


@functools.cache
def _docs_of(cls: type) -> dict[str, str]:
    return dict(_field_docs(cls))


@functools.cache
def _leaves(cls: type) -> tuple[_Leaf, ...]:
    """Every leaf of the dataclass ``cls``, depth first in field order (type-based, cached)."""
    out: list[_Leaf] = []
    _collect(cls, "", False, out)
    return tuple(out)


def _collect(cls: type, prefix: str, read_only: bool, out: list[_Leaf]) -> None:
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        name = f"{prefix}{f.name}"
        hint = hints[f.name]
        ro = read_only or bool(f.metadata.get(META_READ_ONLY, False))
        if "loader" not in f.metadata and _is_nested(hint):
            _collect(hint, f"{name}.", ro, out)
            continue
        kind = Kind.YAML if "loader" in f.metadata else _kind_of(hint)
        rng = f.metadata.get(META_RANGE)
        if rng is not None:
            rng = _normalise_range(rng, f"{cls.__qualname__}.{f.name}")
        out.append(_Leaf(name, kind, hint, f, cls, rng, ro))


def _index(cls: type) -> dict[str, _Leaf]:
    return {leaf.name: leaf for leaf in _leaves(cls)}


# --------------------------------------------------------------------------------------------
# Values: Python <-> ROS
# --------------------------------------------------------------------------------------------


def _yaml_text(value: Any) -> str:
    """One line of YAML flow text for a plain value (``null``, ``{a: 1.0}``, ``[{kind: step}]``)."""
    text = yaml.safe_dump(
        value, default_flow_style=True, width=2**30, sort_keys=False, allow_unicode=True
    ).strip()
    if text.endswith("\n..."):
        text = text[: -len("\n...")].rstrip()
    return text


def _ros_scalar(kind: Kind, value: Any) -> Any:
    if isinstance(value, enum.Enum):
        value = value.value
    if kind is Kind.BOOL:
        return bool(value)
    if kind is Kind.INTEGER:
        return int(value)
    if kind is Kind.DOUBLE:
        return float(value)
    return str(value)


def _to_ros(kind: Kind, value: Any) -> Any:
    if kind is Kind.YAML:
        return _yaml_text(to_mapping(value))
    element = kind.element
    if element is not None:
        return [_ros_scalar(element, v) for v in value]
    return _ros_scalar(kind, value)


def _describe(value: Any) -> str:
    return f"{type(value).__name__} {value!r}"


def _check_scalar(name: str, kind: Kind, value: Any) -> Any:
    """The plain value of one ROS scalar for ``from_mapping``, or ParameterError."""
    ok = {
        Kind.BOOL: isinstance(value, bool),
        Kind.INTEGER: isinstance(value, int) and not isinstance(value, bool),
        Kind.DOUBLE: isinstance(value, (int, float)) and not isinstance(value, bool),
        Kind.STRING: isinstance(value, str),
    }[kind]
    if not ok:
        raise ParameterError(name, f"expected {_EXPECTED[kind]}, got {_describe(value)}")
    return float(value) if kind is Kind.DOUBLE else value


def _from_ros(leaf: _Leaf, value: Any) -> Any:
    """The plain (from_mapping) form of the ROS value of ``leaf``; ParameterError naming it."""
    name, kind = leaf.name, leaf.kind
    if kind is Kind.YAML:
        if not isinstance(value, str):
            return value  # already a plain value (pure callers)
        try:
            return yaml.safe_load(value)
        except yaml.YAMLError as exc:
            problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
            raise ParameterError(
                name, f"expected {_EXPECTED[kind]}, cannot parse {value!r}: {problem}"
            ) from None
    element = kind.element
    if element is None:
        return _check_scalar(name, kind, value)
    if isinstance(value, array.array):
        value = value.tolist()
    if not isinstance(value, (list, tuple)):
        raise ParameterError(name, f"expected {_EXPECTED[kind]}, got {_describe(value)}")
    return [_check_scalar(f"{name}[{i}]", element, v) for i, v in enumerate(value)]


def _check_range(leaf: _Leaf, value: Any) -> None:
    if leaf.range is None:
        return
    lo, hi = leaf.range
    items = list(enumerate(value)) if isinstance(value, (list, tuple)) else [(None, value)]
    for i, v in items:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            continue
        if (lo is not None and v < lo) or (hi is not None and v > hi):
            key = leaf.name if i is None else f"{leaf.name}[{i}]"
            lo_text = "-inf" if lo is None else lo
            hi_text = "inf" if hi is None else hi
            raise ParameterError(key, f"must be in [{lo_text}, {hi_text}], got {v!r}")


# --------------------------------------------------------------------------------------------
# flatten / apply
# --------------------------------------------------------------------------------------------


def _check_dataclass(obj: Any) -> type:
    if not dataclasses.is_dataclass(obj) or isinstance(obj, type):
        raise TypeError(f"expected a parameter dataclass instance, got {obj!r}")
    return type(obj)


def _get_path(obj: Any, name: str) -> Any:
    for part in name.split("."):
        obj = getattr(obj, part)
    return obj


def flatten(obj: Any, *, read_only: Collection[str] = (), descriptions: bool = True) -> tuple[FlatParam, ...]:
    """One :class:`FlatParam` per leaf field of the dataclass tree ``obj``, depth first.

    Nested dataclass fields (without a ``loader``) are recursed into with dotted names. A leaf
    is read-only when its name is in ``read_only`` (exactly, or below a prefix: ``"rates"``
    covers ``"rates.*"``) or its field (or a nested ancestor field) has ``{"read_only": True}``
    metadata. A ``read_only`` entry that names no leaf raises ParameterError (a typo).
    ``descriptions=False`` leaves every description "" and so does not parse the source files
    for the field docstrings (a params file needs only the values; 0.06 s of CPU, issue 15).
    """
    cls = _check_dataclass(obj)
    leaves = _leaves(cls)
    marks = tuple(read_only)
    for mark in marks:
        if not any(leaf.name == mark or leaf.name.startswith(mark + ".") for leaf in leaves):
            raise ParameterError(mark, "cannot be read-only: no parameter of that name or below it")
    out = []
    for leaf in leaves:
        ro = leaf.read_only or any(leaf.name == m or leaf.name.startswith(m + ".") for m in marks)
        value = _to_ros(leaf.kind, _get_path(obj, leaf.name))
        doc = leaf.doc if descriptions else ""
        out.append(FlatParam(leaf.name, leaf.kind, value, doc, leaf.range, ro))
    return tuple(out)


def apply(obj: T, changes: Mapping[str, Any]) -> T:
    """A new validated object: ``obj`` with the flat (ROS) values ``changes`` applied.

    YAML kinds are parsed with ``yaml.safe_load`` (a non-string is taken as the plain value);
    lists become tuples, ints become floats where the field is a float; the result is built by
    ``from_mapping(type(obj), ...)`` so every check of the dataclasses runs. Raises
    :class:`ParameterError` naming the dotted key: an unknown name, a wrong type (what was
    expected and what was given), a value outside the metadata range, a non-finite float, any
    failed ``validate``. Read-only marks are not enforced here (the ROS descriptor does that).
    """
    cls = _check_dataclass(obj)
    index = _index(cls)
    data = to_mapping(obj)
    for name, value in changes.items():
        leaf = index.get(name)
        if leaf is None:
            raise ParameterError(
                str(name), f"unknown parameter of {cls.__name__}{_suggest(str(name), index)}"
            )
        plain = _from_ros(leaf, value)
        _check_range(leaf, plain)
        data = replace_path(data, name, plain)
    return from_mapping(cls, data)


def _suggest(name: str, index: Mapping[str, _Leaf]) -> str:
    close = difflib.get_close_matches(name, list(index), n=3)
    return f" (did you mean {', '.join(close)}?)" if close else ""


# --------------------------------------------------------------------------------------------
# Params files
# --------------------------------------------------------------------------------------------

_PLAIN_KEY = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_NODE_FQN = re.compile(r"^(/[A-Za-z0-9_*]+)+$")


def _key_text(key: str) -> str:
    if _PLAIN_KEY.match(key) and isinstance(yaml.safe_load(key), str):
        return key
    return json.dumps(key, ensure_ascii=False)


def _float_text(name: str, x: float) -> str:
    if not math.isfinite(x):
        raise ParameterError(name, f"must be finite to be written to a params file, got {x!r}")
    text = repr(float(x))
    mantissa, e, exponent = text.partition("e")
    if "." not in mantissa:
        mantissa += ".0"
    return mantissa + (e + exponent if e else "")


def _scalar_text(name: str, value: Any, kind: Kind | None) -> str:
    if isinstance(value, enum.Enum):
        value = value.value
    if kind is Kind.DOUBLE and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return _float_text(name, value)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    raise ParameterError(name, f"has no ROS parameter form: {_describe(value)}")


def _value_text(name: str, value: Any, kind: Kind | None) -> str:
    if isinstance(value, array.array):
        value = value.tolist()
    if isinstance(value, (list, tuple)):
        element = kind.element if kind is not None else None
        items = [_scalar_text(f"{name}[{i}]", v, element) for i, v in enumerate(value)]
        return "[" + ", ".join(items) + "]"
    return _scalar_text(name, value, kind)


def _tree(items: Iterable[tuple[str, Any, Kind | None]]) -> dict[str, Any]:
    root: dict[str, Any] = {}
    for name, value, kind in items:
        parts = name.split(".")
        if not all(parts):
            raise ParameterError(name, "is not a dotted parameter name")
        node = root
        for i, part in enumerate(parts[:-1]):
            child = node.setdefault(part, {})
            if not isinstance(child, dict):
                raise ParameterError(".".join(parts[: i + 1]), "is both a parameter and a prefix")
            node = child
        if parts[-1] in node:
            raise ParameterError(name, "is given twice (or is both a parameter and a prefix)")
        node[parts[-1]] = (value, kind)
    return root


def _mapping_items(data: Mapping[str, Any], prefix: str = "") -> Iterable[tuple[str, Any, Kind | None]]:
    for key, value in data.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            yield from _mapping_items(value, f"{name}.")
        else:
            yield name, value, None


def _emit(node: dict[str, Any], indent: int, lines: list[str], prefix: str) -> None:
    pad = " " * indent
    for key, entry in node.items():
        name = f"{prefix}{key}"
        if isinstance(entry, dict):
            lines.append(f"{pad}{_key_text(key)}:")
            _emit(entry, indent + 2, lines, f"{name}.")
        else:
            value, kind = entry
            lines.append(f"{pad}{_key_text(key)}: {_value_text(name, value, kind)}")


def params_yaml(node_fqn: str, params: Iterable[FlatParam] | Mapping[str, Any]) -> str:
    """The text of a ROS 2 params file giving ``params`` to the node ``node_fqn`` (``/ns/name``).

    ``params`` is flattened output (kinds are honoured: a DOUBLE holding an int is written as a
    double) or a mapping of dotted names (or nested mappings) to ROS values. Dotted names are
    written as nested mappings; floats always carry a ``.`` (``1.0``, ``1.0e+16``) so that rcl
    and PyYAML both read doubles; strings are double-quoted so that YAML text stays a string.
    """
    fqn = node_fqn.strip()
    if not fqn:
        raise ParameterError("node_fqn", "must name a node, e.g. /quad/position_ctrl")
    if not fqn.startswith("/"):
        fqn = "/" + fqn
    if not _NODE_FQN.match(fqn):
        raise ParameterError("node_fqn", f"must be /<namespace>/<name> (or a /** wildcard), got {node_fqn!r}")
    if isinstance(params, Mapping):
        items = list(_mapping_items(params))
    else:
        items = [(p.name, p.value, p.kind) for p in params]
    tree = _tree(items)
    lines = [f"{fqn}:", "  ros__parameters:"]
    if not tree:
        lines[-1] += " {}"
    _emit(tree, 4, lines, "")
    return "\n".join(lines) + "\n"
