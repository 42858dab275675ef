"""Typed, validated, immutable parameter sets and their loading from plain mappings.

Every tunable number of the project lives in a frozen dataclass of this style::

    @dataclass(frozen=True)
    class MotorParams(Params):
        tau: float = 0.02
        \"\"\"Motor time constant, s.\"\"\"

        def validate(self) -> None:
            check_range(self, "tau", 0.0, 1.0, lo_open=True)

``Params.__post_init__`` calls ``validate`` (after checking that every float field is finite),
so an invalid object can never exist. :func:`from_mapping` builds any such dataclass tree from
a mapping (a YAML document) and rejects unknown keys and wrong types with a
:class:`ParameterError` that names the dotted key.
"""

from __future__ import annotations

import dataclasses
import enum
import functools
import math
import types
import typing
from collections.abc import Mapping
from typing import Any, TypeVar

__all__ = [
    "ParameterError",
    "Params",
    "check_len",
    "check_nonneg",
    "check_positive",
    "check_range",
    "from_mapping",
    "replace_path",
    "to_mapping",
]


class ParameterError(ValueError):
    """A parameter value, key or type is not acceptable.

    ``key`` is the dotted path of the offending entry (``"plant.mass"``), ``reason`` says why.
    """

    def __init__(self, key: str, reason: str) -> None:
        self.key = key
        self.reason = reason
        super().__init__(f"{key}: {reason}" if key else reason)

    def prefixed(self, prefix: str) -> ParameterError:
        """The same error with ``prefix`` put in front of its key."""
        key = f"{prefix}.{self.key}" if self.key else prefix
        return ParameterError(key, self.reason)


T = TypeVar("T", bound="Params")


class Params:
    """Mixin for frozen parameter dataclasses: finite floats, then ``validate()``."""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            value = getattr(self, f.name)
            if isinstance(value, bool):
                continue
            if isinstance(value, (int, float)) and not math.isfinite(value):
                raise ParameterError(f.name, f"must be finite, got {value!r}")
            if isinstance(value, tuple):
                for i, item in enumerate(value):
                    number = isinstance(item, (int, float)) and not isinstance(item, bool)
                    if number and not math.isfinite(item):
                        raise ParameterError(f"{f.name}[{i}]", f"must be finite, got {item!r}")
        self.validate()

    def validate(self) -> None:
        """Check ranges and consistency; raise :class:`ParameterError`. Override."""


def check_range(
    obj: object,
    name: str,
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
) -> None:
    """Raise :class:`ParameterError` unless every number in ``obj.name`` lies in the range."""
    value = getattr(obj, name)
    items = value if isinstance(value, tuple) else (value,)
    for i, v in enumerate(items):
        key = f"{name}[{i}]" if isinstance(value, tuple) else name
        if lo is not None and (v < lo or (lo_open and v == lo)):
            raise ParameterError(key, f"must be {'>' if lo_open else '>='} {lo}, got {v!r}")
        if hi is not None and (v > hi or (hi_open and v == hi)):
            raise ParameterError(key, f"must be {'<' if hi_open else '<='} {hi}, got {v!r}")


def check_positive(obj: object, *names: str) -> None:
    """Every number in each named field is > 0."""
    for name in names:
        check_range(obj, name, 0.0, lo_open=True)


def check_nonneg(obj: object, *names: str) -> None:
    """Every number in each named field is >= 0."""
    for name in names:
        check_range(obj, name, 0.0)


def check_len(obj: object, name: str, n: int) -> None:
    """The tuple field ``name`` has exactly ``n`` entries."""
    value = getattr(obj, name)
    if len(value) != n:
        raise ParameterError(name, f"must have {n} entries, got {len(value)}")


# --------------------------------------------------------------------------------------------
# Loading from mappings
# --------------------------------------------------------------------------------------------

_NONE_TYPE = type(None)


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", None) or str(tp).replace("typing.", "")


def _convert(tp: Any, value: Any, key: str) -> Any:
    """Convert a plain YAML value to the annotated type ``tp`` or raise ParameterError."""
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        if value is None and _NONE_TYPE in args:
            return None
        errors = []
        for arg in args:
            if arg is _NONE_TYPE:
                continue
            try:
                return _convert(arg, value, key)
            except ParameterError as exc:
                errors.append(exc.reason)
        raise ParameterError(key, "; ".join(errors) or f"cannot be {value!r}")
    if origin is typing.Literal:
        if value in args and type(value) is type(args[args.index(value)]):
            return value
        raise ParameterError(key, f"must be one of {list(args)}, got {value!r}")
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise ParameterError(key, f"must be a list, got {type(value).__name__} {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], v, f"{key}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ParameterError(key, f"must have {len(args)} entries, got {len(value)}")
        return tuple(_convert(a, v, f"{key}[{i}]") for i, (a, v) in enumerate(zip(args, value, strict=False)))
    if origin is dict or tp is dict:
        return _plain_mapping(value, key)
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        try:
            return tp(value)
        except ValueError:
            choices = [m.value for m in tp]
            raise ParameterError(key, f"must be one of {choices}, got {value!r}") from None
    if dataclasses.is_dataclass(tp):
        if isinstance(value, tp):
            return value
        if not isinstance(value, Mapping):
            raise ParameterError(key, f"must be a mapping, got {type(value).__name__}")
        try:
            return from_mapping(tp, value)
        except ParameterError as exc:
            raise exc.prefixed(key) from None
    if tp is bool:
        if isinstance(value, bool):
            return value
        raise ParameterError(key, f"must be true or false, got {value!r}")
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterError(key, f"must be a number, got {type(value).__name__} {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise ParameterError(key, f"must be finite, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ParameterError(key, f"must be an integer, got {type(value).__name__} {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ParameterError(key, f"must be a string, got {type(value).__name__} {value!r}")
        return value
    raise ParameterError(key, f"unsupported parameter type {_type_name(tp)}")


def _plain_mapping(value: Any, key: str) -> dict[str, Any]:
    """A ``dict[str, Any]`` field: a mapping of string keys to plain YAML values (numbers finite,
    strings, booleans, null, lists and mappings of those), copied."""
    if not isinstance(value, Mapping):
        raise ParameterError(key, f"must be a mapping, got {type(value).__name__} {value!r}")

    def plain(v: Any, at: str) -> Any:
        if v is None or isinstance(v, (bool, str, int)):
            return v
        if isinstance(v, float):
            if not math.isfinite(v):
                raise ParameterError(at, f"must be finite, got {v!r}")
            return v
        if isinstance(v, (list, tuple)):
            return [plain(x, f"{at}[{i}]") for i, x in enumerate(v)]
        if isinstance(v, Mapping):
            return {_str_key(k, at): plain(x, f"{at}.{k}") for k, x in v.items()}
        raise ParameterError(at, f"must be a plain YAML value, got {type(v).__name__} {v!r}")

    def _str_key(k: Any, at: str) -> str:
        if not isinstance(k, str):
            raise ParameterError(at, f"keys must be strings, got {k!r}")
        return k

    return {_str_key(k, key): plain(v, f"{key}.{k}") for k, v in value.items()}


def _key_text(key: Any) -> str:
    """A key as it can stand in a one-line message: itself when a plain printable name, else its repr."""
    if isinstance(key, str) and key and key.isprintable() and key.strip() == key:
        return key
    return repr(key)


@functools.cache
def _schema(cls: type) -> tuple[dict[str, Any], dict[str, dataclasses.Field]]:
    """The resolved annotations and init fields of a dataclass (resolving string annotations
    costs ~0.15 ms per class: a sweep builds thousands of scenarios)."""
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}  # type: ignore[arg-type]
    return hints, fields


def from_mapping(cls: type[T], data: Mapping[str, Any]) -> T:
    """Build the parameter dataclass ``cls`` from ``data``.

    Missing keys take the dataclass defaults; unknown keys, wrong types and values that fail
    validation raise :class:`ParameterError` naming the dotted key. A field whose metadata has a
    ``loader`` (``field(metadata={"loader": f})``) is built by ``f(value)`` instead: the hook for
    tagged unions such as reference kinds.
    """
    if not isinstance(data, Mapping):
        raise ParameterError("", f"must be a mapping, got {type(data).__name__}")
    hints, fields = _schema(cls)
    unknown = [k for k in data if k not in fields]
    if unknown:
        raise ParameterError(_key_text(unknown[0]), f"unknown key (known: {', '.join(sorted(fields))})")
    kwargs = {}
    for name, value in data.items():
        loader = fields[name].metadata.get("loader")
        if loader is None:
            kwargs[name] = _convert(hints[name], value, name)
            continue
        try:
            kwargs[name] = loader(value)
        except ParameterError as exc:
            raise exc.prefixed(name) from None
    try:
        return cls(**kwargs)
    except ParameterError:
        raise
    except TypeError as exc:  # a required field with no default
        raise ParameterError("", str(exc)) from None


OMIT_AT_DEFAULT: Mapping[str, Any] = {"omit_at_default": True}
"""Field metadata of a key added after bags were first written: :func:`to_mapping`'s ``compact``
form (the scenario a bag holds) leaves it out while it is at its default, so the bag of a
scenario that does not use it keeps its bytes."""


def _at_default(f: dataclasses.Field, value: Any) -> bool:
    if f.default is not dataclasses.MISSING:
        return bool(value == f.default)
    if f.default_factory is not dataclasses.MISSING:
        return bool(value == f.default_factory())
    return False


def to_mapping(obj: Any, compact: bool = False) -> Any:
    """The plain (YAML-ready) form of a parameter dataclass tree; ``compact``: without the fields
    marked :data:`OMIT_AT_DEFAULT` that are at their default."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {
            f.name: to_mapping(getattr(obj, f.name), compact)
            for f in dataclasses.fields(obj)
            if not (compact and f.metadata.get("omit_at_default") and _at_default(f, getattr(obj, f.name)))
        }
    if isinstance(obj, enum.Enum):
        return obj.value
    if isinstance(obj, tuple):
        return [to_mapping(v, compact) for v in obj]
    return obj


def replace_path(data: dict[str, Any], dotted: str, value: Any) -> dict[str, Any]:
    """A copy of the nested mapping ``data`` with ``dotted`` (``"a.b.c"``) set to ``value``.

    Intermediate mappings are created when absent. ``data`` itself is not modified.
    """
    parts = dotted.split(".")
    if not all(parts):
        raise ParameterError(dotted, "is not a dotted key")
    out = dict(data)
    node = out
    for i, part in enumerate(parts[:-1]):
        child = node.get(part, {})
        if not isinstance(child, Mapping):
            raise ParameterError(".".join(parts[: i + 1]), "is not a mapping, cannot set a key below it")
        child = dict(child)
        node[part] = child
        node = child
    node[parts[-1]] = value
    return out
