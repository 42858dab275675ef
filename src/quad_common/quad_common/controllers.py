"""The controller interface: what a controller is, how one is named, loaded and checked.

A controller is a class. It is built from the *nominal* vehicle (what it believes; the plant's
parameters stay apart, so model error is explicit) and its own parameters as keyword arguments,
``Class(nominal, **params)``, and is called at its loop's rate with the measured state::

    update(stamp_ns, state, reference)            -> command      # level "position" or "full"
    update(stamp_ns, state, attitude, thrust)     -> command      # level "attitude"
    reset()                                                       # optional: back to its start

``stamp_ns`` is the step's simulation time in integer nanoseconds (t = stamp_ns * 1e-9 s, exact
in both the node graph and the direct loop). ``state`` is :class:`quad_common.wire.Odom`, the
measured state the shipped controllers see (the ``odom`` topic: position m and orientation
(w, x, y, z) body to world in world ENU, velocity m/s and body rates rad/s in ``base_link`` FLU).
``reference`` is :class:`quad_common.wire.ReferencePoint`; ``attitude`` and ``thrust`` are the
position loop's setpoints (:class:`~quad_common.wire.AttitudeSetpoint`,
:class:`~quad_common.wire.ThrustSetpoint`).

The class attribute ``level`` says where the controller sits in the graph (:class:`Level`):

- ``position``: state + reference -> :class:`AttitudeThrust` (attitude setpoint and collective
  thrust); the base controller's attitude loop flies below it (``position_ctrl_node``'s place);
- ``attitude``: state + setpoints -> :class:`RotorCommand` or :class:`WrenchCommand`; the base
  controller's position loop flies above it (``attitude_ctrl_node``'s place);
- ``full``: state + reference -> :class:`RotorCommand` or :class:`WrenchCommand` (through the
  nominal mixer), in ``attitude_ctrl_node``'s place with no position loop; or
  :class:`AttitudeThrust`, then in the position loop's place.

A controller string names a class: ``package.module:Class``, ``path/to/file.py:Class``, or a name
registered in the entry-point group ``quadsim.controllers`` by an installed package. Classes that
follow another interface are wrapped by an adapter registered in ``quadsim.controller_adapters``
(RotorPy's controller template: :mod:`quad_rotorpy.template`). The four shipped controllers
(``adaptive``, ``adaptive_integral``, ``pd``, ``se3``) are built from the scenario's typed
parameters and run behind the same per-step harness (``quad_position_ctrl.plugin``,
``quad_attitude_ctrl.plugin``) as any other. Pure: no rclpy.
"""

from __future__ import annotations

import enum
import hashlib
import importlib
import importlib.metadata
import importlib.util
import inspect
import json
import math
import sys
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

from quad_common.frames import Quat, Vec3
from quad_common.params import ParameterError, Params
from quad_common.vehicle import VehicleParams

__all__ = [
    "ADAPTER_GROUP",
    "ENTRY_POINT_GROUP",
    "SHIPPED",
    "AttitudeThrust",
    "ControllerError",
    "ControllerFault",
    "Harness",
    "Level",
    "Loaded",
    "PluginParams",
    "RotorCommand",
    "WrenchCommand",
    "available",
    "build",
    "check_finite",
    "is_shipped",
    "load",
    "parse",
]

ENTRY_POINT_GROUP = "quadsim.controllers"
"""Entry-point group of named controllers (``name = package.module:Class``)."""
ADAPTER_GROUP = "quadsim.controller_adapters"
"""Entry-point group of adapters: ``name = package.module:object`` with ``accepts(cls) -> bool``
and ``adapt(cls, nominal, params, context) -> controller`` (and ``level(cls, context) -> Level``)."""

SHIPPED = ("adaptive", "adaptive_integral", "pd", "se3")
"""The shipped controllers, built from the scenario's typed parameters (``controller.*``)."""


class Level(enum.Enum):
    """Where a controller sits in the loop schedule (see the module docstring)."""

    POSITION = "position"
    ATTITUDE = "attitude"
    FULL = "full"


class AttitudeThrust(NamedTuple):
    """An attitude setpoint and collective thrust (the position loop's output)."""

    angles: Vec3
    """ZYX Euler angles (phi_d, theta_d, psi_d) body to world, rad."""
    thrust: float
    """Collective thrust U1 along body +z, N."""

    @classmethod
    def from_quaternion(cls, q: Quat, thrust: float) -> AttitudeThrust:
        """From a unit quaternion (w, x, y, z) body to world and U1 (N)."""
        from quad_common.frames import euler_from_quat

        return cls(euler_from_quat(q), thrust)


class RotorCommand(NamedTuple):
    """Rotor speed commands of rotors 1-4, rad/s (``quad_common.mixer``'s numbering and signs)."""

    speeds: tuple[float, float, float, float]


class WrenchCommand(NamedTuple):
    """Collective thrust and body torques, turned into rotor speeds by the nominal mixer."""

    thrust: float
    """U1 along body +z, N."""
    torque: Vec3
    """(U2, U3, U4) about body x, y, z (FLU), N m."""


class ControllerError(ValueError):
    """A controller string that cannot be loaded or built; ``str()`` is one line naming it."""

    def __init__(self, spec: str, reason: str) -> None:
        super().__init__(f"controller {spec}: {reason}")
        self.spec = spec
        self.reason = reason


class ControllerFault(RuntimeError):
    """A controller that failed in flight: raised, or returned a command of the wrong form or
    not finite. ``str()`` names the controller, the step and the simulated time."""

    def __init__(self, spec: str, stamp_ns: int, step_ns: int, reason: str) -> None:
        k = stamp_ns // step_ns if step_ns > 0 else 0
        super().__init__(f"controller {spec} failed at step {k} (t = {stamp_ns * 1e-9:.3f} s): {reason}")
        self.spec = spec
        self.stamp_ns = stamp_ns
        self.reason = reason


def check_finite(values: tuple[float, ...]) -> bool:
    """True when every value is a finite number: their sum is NaN or infinite exactly when one of
    them is (or when it overflows, which is as bad); a value that is not a number is False."""
    total = 0.0
    try:
        for v in values:
            total += v
    except TypeError:
        return False
    return math.isfinite(total)


class Harness:
    """What both loops' harnesses share (``quad_position_ctrl.plugin``, ``quad_attitude_ctrl.plugin``):
    the controller, its string and the step, its ``reset``, and the fault naming step and time."""

    __slots__ = ("_update", "law", "spec", "step_ns")

    def __init__(self, law: Any, spec: str, step_ns: int) -> None:
        self.law = law
        """The controller object itself."""
        self._update = law.update  # bound once: called at every step of the loop
        self.spec = spec
        """Its controller string (named in faults)."""
        self.step_ns = step_ns
        """The simulation step, ns (to name the step of a fault)."""

    def reset(self) -> None:
        """The controller's ``reset()``, when it has one."""
        reset = getattr(self.law, "reset", None)
        if reset is not None:
            reset()

    def _fault(self, stamp_ns: int, reason: str) -> ControllerFault:
        return ControllerFault(self.spec, stamp_ns, self.step_ns, reason)


def is_shipped(spec: str) -> bool:
    """True for the four shipped controller names."""
    return spec in SHIPPED


class _Parsed(NamedTuple):
    kind: str
    """``module``, ``file`` or ``name``."""
    target: str
    attr: str


def parse(spec: str) -> _Parsed:
    """The form of a controller string; ControllerError when it has none of the three forms."""
    if not isinstance(spec, str) or not spec.strip() or spec != spec.strip():
        raise ControllerError(repr(spec), "must be a non-empty string without surrounding spaces")
    if ":" in spec:
        target, _, attr = spec.rpartition(":")
        if not target or not attr.isidentifier():
            raise ControllerError(spec, "must be package.module:Class or path/to/file.py:Class")
        if target.endswith(".py"):
            return _Parsed("file", target, attr)
        if all(part.isidentifier() for part in target.split(".")):
            return _Parsed("module", target, attr)
        raise ControllerError(spec, f"{target!r} is neither a module name nor a .py file")
    if spec.isidentifier() or all(p.isidentifier() for p in spec.replace("-", "_").split(".")):
        return _Parsed("name", spec, "")
    raise ControllerError(
        spec, "must be a shipped name, a registered name, package.module:Class or file.py:Class"
    )


def _entry_points(group: str) -> dict[str, importlib.metadata.EntryPoint]:
    return {ep.name: ep for ep in importlib.metadata.entry_points(group=group)}


def _import_file(spec: str, path: Path) -> Any:
    resolved = path.resolve()
    if not resolved.is_file():
        raise ControllerError(spec, f"no such file {str(path)!r}")
    name = "quadsim_user_" + hashlib.sha256(str(resolved).encode()).hexdigest()[:16]
    if name in sys.modules:
        return sys.modules[name]
    mspec = importlib.util.spec_from_file_location(name, resolved)
    if mspec is None or mspec.loader is None:
        raise ControllerError(spec, f"cannot import {str(path)!r}")
    module = importlib.util.module_from_spec(mspec)
    sys.modules[name] = module
    try:
        mspec.loader.exec_module(module)
    except Exception as exc:
        del sys.modules[name]
        raise ControllerError(spec, f"importing {str(path)!r} raised {type(exc).__name__}: {exc}") from exc
    return module


def _resolve_class(spec: str) -> type:
    form = parse(spec)
    if form.kind == "name":
        if is_shipped(spec):
            raise ControllerError(spec, "is a shipped controller, built from the scenario's parameters")
        eps = _entry_points(ENTRY_POINT_GROUP)
        if spec not in eps:
            known = ", ".join([*SHIPPED, *sorted(eps)])
            raise ControllerError(
                spec, f"no such controller (known: {known}; or package.module:Class, file.py:Class)"
            )
        try:
            obj = eps[spec].load()
        except Exception as exc:
            raise ControllerError(spec, f"loading entry point {eps[spec].value} raised {exc!r}") from exc
    else:
        if form.kind == "file":
            module = _import_file(spec, Path(form.target))
        else:
            try:
                module = importlib.import_module(form.target)
            except ImportError as exc:
                raise ControllerError(spec, f"cannot import module {form.target!r}: {exc}") from exc
            except Exception as exc:
                raise ControllerError(
                    spec, f"importing {form.target!r} raised {type(exc).__name__}: {exc}"
                ) from exc
        obj = getattr(module, form.attr, None)
        if obj is None:
            raise ControllerError(spec, f"{form.target!r} has no attribute {form.attr!r}")
    if not inspect.isclass(obj):
        raise ControllerError(spec, f"is a {type(obj).__name__}, not a class")
    if not callable(getattr(obj, "update", None)):
        raise ControllerError(spec, "has no update method")
    return obj


def source_of(cls: type) -> tuple[str, str]:
    """(path, sha256 hex) of the file defining ``cls``; ("", "") when it has no source file."""
    try:
        path = inspect.getsourcefile(cls) or ""
    except TypeError:
        return "", ""
    if not path:
        return "", ""
    try:
        data = Path(path).read_bytes()
    except OSError:
        return path, ""
    return path, hashlib.sha256(data).hexdigest()


@dataclass(frozen=True)
class Loaded:
    """A controller class resolved from its string, and what the harness needs to know of it."""

    spec: str
    """The controller string as given."""
    cls: type
    level: Level
    adapter: str
    """Name of the adapter that wraps it (``""``: the native interface)."""
    source: str
    """Path of the file that defines it."""
    source_hash: str
    """sha256 of that file (hex), so a bag says which code flew."""

    @property
    def parameters(self) -> dict[str, Any]:
        """The constructor's keyword parameters and their defaults (``inspect.Parameter.empty``
        for none); the adapter's own description for wrapped classes."""
        adapter = _adapters().get(self.adapter)
        if adapter is not None and hasattr(adapter, "parameters"):
            return dict(adapter.parameters(self.cls))
        out: dict[str, Any] = {}
        try:
            sig = inspect.signature(self.cls)
        except (TypeError, ValueError):
            return out
        for i, (name, p) in enumerate(sig.parameters.items()):
            if i == 0 or p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD):
                continue
            out[name] = p.default
        return out


_ADAPTER_ERRORS: dict[str, str] = {}
"""Adapter name -> why it could not be loaded (named when a class no adapter took is refused)."""


def _adapters() -> dict[str, Any]:
    out = {}
    for name, ep in _entry_points(ADAPTER_GROUP).items():
        try:
            out[name] = ep.load()
        except Exception as exc:  # an adapter that cannot load adapts nothing; load() names it
            _ADAPTER_ERRORS[name] = f"{type(exc).__name__}: {exc}"
    return out


def _native_level(spec: str, cls: type) -> Level:
    raw = getattr(cls, "level", None)
    if raw is None:
        raise ControllerError(spec, "has no class attribute level ('position', 'attitude' or 'full')")
    try:
        return Level(raw.value if isinstance(raw, Level) else raw)
    except ValueError:
        raise ControllerError(spec, f"level must be 'position', 'attitude' or 'full', got {raw!r}") from None


def load(spec: str, context: Mapping[str, Any] | None = None) -> Loaded:
    """Resolve ``spec`` to its class and level (imports it); ControllerError saying what is wrong.

    ``context`` is what an adapter may need to decide the level (e.g. RotorPy's output level,
    ``output``)."""
    cls = _resolve_class(spec)
    path, digest = source_of(cls)
    if hasattr(cls, "level"):
        return Loaded(spec, cls, _native_level(spec, cls), "", path, digest)
    adapters = _adapters()
    for name, adapter in adapters.items():
        if adapter.accepts(cls):
            try:
                level = adapter.level(cls, dict(context or {}))
            except ValueError as exc:
                raise ControllerError(spec, str(exc)) from None
            return Loaded(spec, cls, level, name, path, digest)
    broken = {n: why for n, why in _ADAPTER_ERRORS.items() if n not in adapters}
    if broken:
        why = "; ".join(f"adapter {n} did not load ({e})" for n, e in broken.items())
        raise ControllerError(spec, f"has no class attribute level, and {why}")
    return Loaded(spec, cls, _native_level(spec, cls), "", path, digest)


def build(
    loaded: Loaded,
    nominal: VehicleParams,
    params: Mapping[str, Any],
    context: Mapping[str, Any] | None = None,
) -> Any:
    """An instance of ``loaded``'s class: ``Class(nominal, **params)``, or its adapter's wrapper.
    ControllerError when the constructor refuses the parameters or raises."""
    try:
        if loaded.adapter:
            adapter = _adapters().get(loaded.adapter)
            if adapter is None:
                raise ControllerError(loaded.spec, f"its adapter {loaded.adapter!r} cannot be loaded")
            return adapter.adapt(loaded.cls, nominal, dict(params), dict(context or {}))
        return loaded.cls(nominal, **dict(params))
    except ControllerError:
        raise
    except TypeError as exc:
        raise ControllerError(
            loaded.spec, f"constructor refused its parameters {dict(params)}: {exc}"
        ) from exc
    except Exception as exc:
        raise ControllerError(loaded.spec, f"constructor raised {type(exc).__name__}: {exc}") from exc


@dataclass(frozen=True)
class PluginParams(Params):
    """A controller of one's own as a controller node's parameters (``plugin.*``): what the
    node and the direct loop build it from, and the hash of the code that may fly."""

    type: str = ""
    """Its controller string (a file path absolute). Empty: the node's shipped law flies."""
    params: str = "{}"
    """Its own parameters, a JSON object (its constructor's keyword arguments)."""
    context: str = "{}"
    """What its adapter needs (JSON object; e.g. RotorPy's output level), if any."""
    source: str = ""
    """sha256 (hex) of its source file as the run was set up; another file is refused (empty: not
    checked)."""

    def validate(self) -> None:
        for key in ("params", "context"):
            try:
                loads(getattr(self, key))
            except ValueError as exc:
                raise ParameterError(key, f"must be a JSON object: {exc}") from None

    def build(self, nominal: VehicleParams, level: Level) -> Any:
        """The controller object, loaded, checked against :attr:`source` and ``level``, and built
        from ``nominal`` and :attr:`params`; ControllerError saying what is wrong."""
        context = loads(self.context)
        loaded = load(self.type, context)
        if self.source and loaded.source_hash != self.source:
            raise ControllerError(
                self.type,
                f"its source {loaded.source} changed since the run was set up (sha256 "
                f"{loaded.source_hash[:12]}, expected {self.source[:12]})",
            )
        if loaded.level is not level:
            raise ControllerError(
                self.type, f"is a {loaded.level.value}-level controller, configured as {level.value}"
            )
        return build(loaded, nominal, loads(self.params), context)


def available() -> dict[str, str]:
    """Name -> entry point value of every registered controller (shipped ones not included)."""
    return {name: ep.value for name, ep in sorted(_entry_points(ENTRY_POINT_GROUP).items())}


def dumps(value: Mapping[str, Any]) -> str:
    """A mapping as canonical JSON (what a node's string parameter carries; floats round-trip
    exactly)."""
    return json.dumps(value, sort_keys=True, allow_nan=False)


def loads(text: str) -> dict[str, Any]:
    """The inverse of :func:`dumps` (lists stay lists)."""
    value = json.loads(text) if text else {}
    if not isinstance(value, dict):
        raise ValueError(f"must be a JSON object, got {type(value).__name__}")
    return value
