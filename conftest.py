"""Process-wide defaults for every test of the repository (loaded before any test module).

Single-process ROS tests must never see other traffic on this machine, and must find the ROS
installed in the running interpreter's prefix (the project's ``.venv``) through the ament index.
Values already set in the environment (the Makefile exports them) are kept.
"""

from __future__ import annotations

import inspect
import os
import sys
import types
from pathlib import Path

import pytest

# test/graph_helpers.py is shared by the cross-package tests (pytest's importlib mode does not
# put test directories on sys.path).
sys.path.insert(0, str(Path(__file__).resolve().parent / "test"))

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "OFF")
os.environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
if not os.environ.get("AMENT_PREFIX_PATH"):
    os.environ["AMENT_PREFIX_PATH"] = sys.prefix


# -- Tiers ---------------------------------------------------------------------------------------
# Every test is in exactly one tier (docs/conventions.md, "Tests"):
#   unit   in this process only, no DDS participant, quick: the inner loop (`make test-fast`);
#   graph  a DDS participant (rclpy contexts and nodes, the launcher) or another process (the
#          command, a fork, a browser);
#   slow   in this process but long (whole flights, sweeps, fuzzing).
# An explicit marker decides. A test without one is classified by what its code references,
# followed through the module's own helpers, classes and fixtures: rclpy's nodes, contexts and
# executors, the launcher and the graph helpers, subprocess, multiprocessing or a fork make it
# `graph`, anything else `unit`. A test put in `unit` that way and then starting a process fails
# and says to mark it, so no multi-process test lands in the inner loop by mistake. `make test`
# selects no tier: it runs every test, whatever its tier.

TIERS = ("unit", "graph", "slow")

# Modules whose use makes a test a graph test (a name from them, or an import of them).
_GRAPH_MODULES = (
    "rclpy",
    "subprocess",
    "multiprocessing",
    "concurrent.futures.process",
    "graph_helpers",
    "quadsim.graph",
    "quad_ros.forkstart",
    "quad_ros.rosnode",
    "distributed",
)
# ... except these parts of rclpy, which need no participant (messages, serialisation, QoS values).
_LIGHT_MODULES = (
    "rclpy.serialization",
    "rclpy.qos",
    "rclpy.duration",
    "rclpy.time",
    "rclpy.parameter",
    "rclpy.type_support",
    "rclpy.exceptions",
)
_GRAPH_ATTRIBUTES = frozenset(
    ("fork", "forkpty", "posix_spawn", "posix_spawnp", "Popen", "create_node", "destroy_node", "spin_once")
)
# Audit events of a process being started (a test inferred to be `unit` must start none).
_PROCESS_EVENTS = frozenset(
    ("subprocess.Popen", "os.fork", "os.forkpty", "os.posix_spawn", "os.exec", "os.system")
)


def _module_is_graph(name: str | None) -> bool:
    def under(prefixes: tuple[str, ...]) -> bool:
        return any(name == p or name.startswith(p + ".") for p in prefixes)

    if not name:
        return False
    # A package's ROS node module (quad_reference.reference_node, ...) creates participants.
    return (under(_GRAPH_MODULES) and not under(_LIGHT_MODULES)) or ("." in name and name.endswith("_node"))


def _code_objects(code: types.CodeType):
    yield code
    for const in code.co_consts:
        if isinstance(const, types.CodeType):
            yield from _code_objects(const)


def _uses_graph(obj: object, module: types.ModuleType, seen: set[int]) -> str | None:
    """What in ``obj`` (a function or class of ``module``, followed through the module's own
    functions and classes) makes it a graph test, or None."""
    obj = inspect.unwrap(obj) if callable(obj) else obj
    if id(obj) in seen:
        return None
    seen.add(id(obj))
    if isinstance(obj, type):
        for member in vars(obj).values():
            member = member.__func__ if isinstance(member, (staticmethod, classmethod)) else member
            if inspect.isfunction(member) and (why := _uses_graph(member, module, seen)):
                return why
        return None
    code = getattr(obj, "__code__", None)
    if code is None:
        return None
    for c in _code_objects(code):
        for name in c.co_names:
            if name in _GRAPH_ATTRIBUTES:
                return name
            if _module_is_graph(name):  # import inside the function
                return name
            value = module.__dict__.get(name)
            if value is None:
                continue
            if isinstance(value, types.ModuleType):
                if _module_is_graph(value.__name__):
                    return value.__name__
                continue
            origin = getattr(value, "__module__", None)
            if _module_is_graph(origin):
                return f"{origin}.{name}"
            if origin == module.__name__ and (why := _uses_graph(value, module, seen)):
                return why
    return None


def _inferred_tier(item: pytest.Function) -> tuple[str, str | None]:
    """(tier, why) of a test without a tier marker: ``graph`` and the name that makes it one, or
    ``unit``."""
    module = item.module
    seen: set[int] = set()
    why = _uses_graph(item.function, module, seen)
    if why is None:
        for defs in item._fixtureinfo.name2fixturedefs.values():
            for fixturedef in defs:
                func = fixturedef.func
                if getattr(func, "__module__", "").startswith(("_pytest", "pytest")) or func is _kept:
                    continue
                home = sys.modules.get(func.__module__, module)
                if why := _uses_graph(func, home, seen):
                    break
            if why:
                break
    return ("graph", why) if why else ("unit", None)


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "unit: in this process, no DDS participant, quick (make test-fast)")
    config.addinivalue_line("markers", "graph: DDS participants (rclpy, the launcher) or other processes")
    config.addinivalue_line("markers", "slow: in this process but long (whole flights, sweeps, fuzzing)")
    config.addinivalue_line(
        "markers", "serial: timing-sensitive; `make test` runs it alone, after the parallel phase"
    )


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        # One tier each: `-m` selects on every marker of a test, its module's and class's included.
        explicit = {m.name for m in item.iter_markers() if m.name in TIERS}
        if len(explicit) > 1:
            raise pytest.UsageError(f"{item.nodeid} is marked with more than one tier: {sorted(explicit)}")
        if explicit:
            item.stash[_TIER] = (explicit.pop(), False)
            continue
        tier, why = _inferred_tier(item) if isinstance(item, pytest.Function) else ("unit", None)
        item.add_marker(getattr(pytest.mark, tier))
        item.stash[_TIER] = (tier, True)
        if why:
            item.user_properties.append(("tier_reason", why))
    if os.environ.get("PYTEST_XDIST_WORKER"):
        # In parallel: the long tiers first, so that no long test starts last and runs alone.
        rank = {"graph": 0, "slow": 1, "unit": 2}
        items.sort(key=lambda item: rank[item.stash[_TIER][0]])


_TIER = pytest.StashKey[tuple[str, bool]]()
_current: list[pytest.Item] = []


def _audit(event: str, args: tuple) -> None:
    if event in _PROCESS_EVENTS and _current:
        item = _current[-1]
        tier, inferred = item.stash.get(_TIER, ("unit", False))
        if tier == "unit" and inferred:
            del _current[:]  # once: the test fails, what it cleans up afterwards may start processes
            raise RuntimeError(
                f"{item.nodeid} starts a process ({event}), but nothing it references showed it, so "
                "its tier was taken to be 'unit' (the inner loop, no process): mark it "
                "@pytest.mark.graph; conftest.py explains the tiers"
            )


sys.addaudithook(_audit)


@pytest.hookimpl(wrapper=True)
def pytest_runtest_call(item: pytest.Item):
    _current.append(item)
    try:
        return (yield)
    finally:
        if _current and _current[-1] is item:
            _current.pop()


# -- Isolation, checked ----------------------------------------------------------------------------
# Tests run in parallel on the strength of the ROS environment above: a test that changes it for the
# tests after it (on its worker) would let their participants discover other processes.
_ROS_ENV = ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_DOMAIN_ID", "ROS_LOCALHOST_ONLY", "RMW_IMPLEMENTATION")


def _kept():
    before = {k: os.environ.get(k) for k in _ROS_ENV}
    yield
    changed = {k: (v, os.environ.get(k)) for k, v in before.items() if os.environ.get(k) != v}
    for key, (value, _now) in changed.items():
        if value is None:
            os.environ.pop(key, None)
        else:
            os.environ[key] = value
    if changed:
        pytest.fail(f"the test left the ROS environment changed (before, after): {changed}", pytrace=False)


_ros_environment_kept = pytest.fixture(autouse=True, name="_ros_environment_kept")(_kept)
