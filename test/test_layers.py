"""Imports point one way: the rooms of ``quadsim`` and the packages under ``src/``.

The declared direction (each room's ``__init__`` docstring says it in words):

- ``quad_common`` (the math and the contract as data) imports none of our packages;
  ``quad_ros`` (the node runtime) imports only ``quad_common``; each node package
  (``quad_dynamics`` ... ``quad_rotorpy``) imports only those two (``quad_rotorpy`` also
  ``quad_reference``: the RotorPy controller template's jerk and snap);
- ``quadsim.bags`` imports only ``quad_common`` of ours; ``quadsim.sim`` adds the core packages
  (not ``quad_ros``) and ``quadsim.bags``; ``quadsim.graph``, ``quadsim.study`` and
  ``quadsim.live`` add ``quadsim.sim`` (the graph and the live view ``quad_ros`` too) and do not
  import each other; ``quadsim.cli`` imports any of them;
- ``quadsim.sim`` and ``quadsim.study`` import no rclpy and no message package themselves (the
  ROS-free paths); the pure cores of every package neither (``test_packaging.py``);
- ROS-free is transitive: no module of a ROS-free room (``quadsim.sim``, ``quadsim.study``, the
  pure cores: every module of ``quad_common`` and of the node packages but their nodes and the
  modules named in ``ROS_RUNTIME``) reaches rclpy or a message package through any chain of our modules, lazy
  imports and the packages' ``__init__`` included, except through an edge of ``KNOWN_ROS_EDGES``,
  each of which must still be there (strict: a fixed one fails until its entry goes);
- no module imports itself back through others (no circle), lazy imports inside functions
  included: a circle through a function-level import is still a circle of the design.

Every import is read from the source (``ast``), so a lazy import is checked as well.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from collections.abc import Iterable, Mapping
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"

RUNTIME = "quad_ros"
"""The ROS node runtime: the node base, ROS parameters, message conversion, process start and stop."""
NODE_PKGS = tuple(
    sorted(
        p.name
        for p in SRC.iterdir()
        if p.name.startswith("quad_") and p.name not in ("quad_common", RUNTIME)
    )
)
"""Every node package under ``src/`` (a new one is checked without editing this file)."""
CORE = ("quad_common", *NODE_PKGS)
"""The packages of the pure cores (their nodes aside): ROS-free."""
ROOMS = ("quadsim.bags", "quadsim.sim", "quadsim.graph", "quadsim.study", "quadsim.live", "quadsim.cli")

ALLOWED: dict[str, frozenset[str]] = {
    "quad_common": frozenset(),
    RUNTIME: frozenset({"quad_common"}),
    **{pkg: frozenset({"quad_common", RUNTIME}) for pkg in NODE_PKGS},
    # RotorPy's controller template needs jerk and snap, which the reference message does not
    # carry: its adapter (quad_rotorpy.template) samples the reference core for them.
    "quad_rotorpy": frozenset({"quad_common", RUNTIME, "quad_reference"}),
    "quadsim": frozenset(),  # the package's __init__
    "quadsim.bags": frozenset({"quad_common"}),
    "quadsim.sim": frozenset({*CORE, "quadsim.bags"}),
    "quadsim.graph": frozenset({*CORE, RUNTIME, "quadsim.bags", "quadsim.sim"}),
    "quadsim.study": frozenset({*CORE, "quadsim.bags", "quadsim.sim"}),
    "quadsim.live": frozenset({*CORE, RUNTIME, "quadsim.bags", "quadsim.sim"}),
    "quadsim.cli": frozenset({*CORE, RUNTIME, *ROOMS}),
}
"""Room -> the other rooms it may import (a room always imports itself)."""

ROS_FREE = ("quadsim.sim", "quadsim.study")


ROS_RUNTIME = frozenset(
    {
        "quad_rotorpy.start",  # the RotorPy plant node's start handshake (rclpy services)
    }
)
"""Modules outside ``*_node`` that are ROS by design: the node runtime, not a pure core."""

KNOWN_ROS_EDGES: dict[tuple[str, str], str] = {
    ("quadsim.bags.writer", "rclpy.serialization"): (
        "the bag writer serialises rclpy message objects (BagWriter.write), so quadsim.sim.record "
        "needs rclpy even for the direct loop's CDR bytes"
    ),
}
"""(our module, ROS module) -> why: the import edges through which a ROS-free room still reaches
ROS today. Each must still be found (the check fails when one is gone and its entry stays)."""


def _is_ros(name: str) -> bool:
    top = name.split(".")[0]
    return top in {
        "rclpy",
        "rosidl_runtime_py",
        "builtin_interfaces",
        "rcl_interfaces",
        "ament_index_python",
        "rosbag2_py",
    } or top.endswith(("_msgs", "_srvs"))


def module_sources(src: Path) -> dict[str, Path]:
    """Dotted module name -> file, for every package ``src/<pkg>/<pkg>/``."""
    out: dict[str, Path] = {}
    for pkg_dir in sorted(p for p in src.iterdir() if (p / p.name / "__init__.py").is_file()):
        for path in sorted((pkg_dir / pkg_dir.name).rglob("*.py")):
            parts = path.relative_to(pkg_dir).with_suffix("").parts
            out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return out


def imports_of(path: Path, module: str, known: Iterable[str]) -> set[str]:
    """Every module ``path`` imports, at any depth of its code (dotted names; ``from a import b``
    gives ``a.b`` when that is a module of ours, else ``a``)."""
    known = set(known)
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*up, base] if base else up)
            for a in node.names:
                found.add(f"{base}.{a.name}" if f"{base}.{a.name}" in known else base)
    return found


def room_of(module: str) -> str | None:
    """The room of one of our modules, or None for a library."""
    top = module.split(".")[0]
    if top in CORE or top == RUNTIME:
        return top
    if top != "quadsim":
        return None
    parts = module.split(".")
    if len(parts) == 1:
        return "quadsim"
    room = f"quadsim.{parts[1]}"
    return room if room in ALLOWED else None


def violations(modules: Mapping[str, Path]) -> list[str]:
    """One line per import against the declared direction, per ROS import in a ROS-free room."""
    bad = []
    for module, path in modules.items():
        room = room_of(module)
        if room is None:
            bad.append(f"{module}: not in any declared room ({path})")
            continue
        for target in sorted(imports_of(path, module, modules)):
            to = room_of(target)
            if to is not None and to != room and to not in ALLOWED[room]:
                bad.append(f"{module} imports {target} ({room} may not import {to})")
            if room in ROS_FREE and _is_ros(target):
                bad.append(f"{module} imports {target} ({room} is a ROS-free room)")
    return bad


def ros_free(modules: Iterable[str]) -> list[str]:
    """The modules that must reach no ROS, transitively: ``quadsim.sim``, ``quadsim.study`` and
    the pure cores (the core packages' modules but their ``*_node`` and :data:`ROS_RUNTIME`)."""
    return sorted(
        m
        for m in modules
        if room_of(m) in {"quadsim.sim", "quadsim.study"}
        or (room_of(m) in CORE and not m.endswith("_node") and m not in ROS_RUNTIME)
    )


def _containing_packages(module: str) -> list[str]:
    """``a.b.c`` -> ``a``, ``a.b``: the packages whose ``__init__`` importing ``a.b.c`` runs."""
    parts = module.split(".")
    return [".".join(parts[:i]) for i in range(1, len(parts))]


def ros_paths(modules: Mapping[str, Path], start: str) -> dict[tuple[str, str], list[str]]:
    """(our module, ROS module) -> the shortest chain of imports from ``start`` through that edge,
    for every ROS module ``start`` reaches: every import followed (module level and inside
    functions alike), each with the ``__init__`` of the packages around it."""
    edges = {m: sorted(imports_of(p, m, modules)) for m, p in modules.items()}
    came_from: dict[str, str | None] = {start: None}
    queue = [start]
    found: dict[tuple[str, str], list[str]] = {}
    for here in queue:  # breadth first: the first chain found to a module is a shortest one
        for target in edges[here]:
            if _is_ros(target):
                if (here, target) not in found:
                    chain = [here]
                    while (back := came_from[chain[-1]]) is not None:
                        chain.append(back)
                    found[here, target] = [*reversed(chain), target]
                continue
            for mod in (*_containing_packages(target), target):
                if mod in modules and mod not in came_from:
                    came_from[mod] = here
                    queue.append(mod)
    return found


def transitive_ros(
    modules: Mapping[str, Path], known: Mapping[tuple[str, str], str] = KNOWN_ROS_EDGES
) -> tuple[list[str], set[tuple[str, str]]]:
    """One line per ROS-free module reaching ROS through an edge not in ``known`` (its chain),
    and the edges of ``known`` that were found."""
    bad: list[str] = []
    seen: set[tuple[str, str]] = set()
    for start in ros_free(modules):
        for edge, chain in sorted(ros_paths(modules, start).items()):
            if edge in known:
                seen.add(edge)
            else:
                bad.append(" -> ".join(chain))
    return bad, seen


def circles(modules: Mapping[str, Path]) -> list[list[str]]:
    """The import circles among ``modules`` (strongly connected components of more than one
    module, or a module importing itself), each as a sorted list of names."""
    edges = {m: sorted(t for t in imports_of(p, m, modules) if t in modules) for m, p in modules.items()}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:  # Tarjan; the graph is small enough for recursion
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in edges[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1 or v in edges[v]:
                found.append(sorted(comp))

    for v in modules:
        if v not in index:
            visit(v)
    return found


MODULES = module_sources(SRC)


def test_every_module_is_in_a_room() -> None:
    assert {room_of(m) for m in MODULES} <= set(ALLOWED)
    assert {r for r in ROOMS} <= {room_of(m) for m in MODULES}, "a declared room has no module"


def test_imports_follow_the_declared_direction() -> None:
    assert violations(MODULES) == []


def test_no_import_circles() -> None:
    assert circles(MODULES) == []


def test_the_sweep_and_the_analysis_import_no_ros_at_any_depth() -> None:
    """What a sweep worker or an analysis imports, transitively: no rclpy, no message package
    (the AST check above sees only each module's own imports)."""
    code = (
        "import sys\n"
        "import quadsim.study.sweep, quadsim.study.loader, quadsim.study.metrics, quadsim.study.tables\n"
        "import quadsim.bags.reader\n"
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('rclpy', 'rosidl_parser', 'rpyutils') "
        "or m.endswith(('.msg', '_msgs')))\n"
        "assert not bad, bad\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_ros_free_rooms_reach_no_ros_transitively() -> None:
    bad, seen = transitive_ros(MODULES)
    assert bad == []
    # Strict: a known edge that is gone must leave KNOWN_ROS_EDGES too.
    assert seen == set(KNOWN_ROS_EDGES), f"fixed, remove from KNOWN_ROS_EDGES: {set(KNOWN_ROS_EDGES) - seen}"




# The checks themselves, on a made-up tree: each must find what it is there to find.


def _tree(tmp_path: Path, files: Mapping[str, str]) -> dict[str, Path]:
    for rel, text in files.items():
        path = tmp_path / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
    return module_sources(tmp_path)


@pytest.fixture
def tree(tmp_path: Path):
    base = {
        "quadsim/quadsim/__init__.py": "",
        "quadsim/quadsim/bags/__init__.py": "",
        "quadsim/quadsim/study/__init__.py": "",
        "quadsim/quadsim/sim/__init__.py": "",
        "quad_common/quad_common/__init__.py": "",
    }
    return lambda files: _tree(tmp_path, {**base, **files})


def test_check_finds_a_room_importing_against_the_direction(tree) -> None:
    modules = tree(
        {
            "quadsim/quadsim/bags/reader.py": "def f():\n    from quadsim.study import analysis\n",
            "quadsim/quadsim/study/analysis.py": "from quadsim.bags import reader\n",
            "quad_common/quad_common/frames.py": "import quadsim.sim\n",
        }
    )
    assert violations(modules) == [
        "quad_common.frames imports quadsim.sim (quad_common may not import quadsim.sim)",
        "quadsim.bags.reader imports quadsim.study.analysis (quadsim.bags may not import quadsim.study)",
    ]
    assert circles(modules) == [["quadsim.bags.reader", "quadsim.study.analysis"]]


def test_check_finds_rclpy_in_a_ros_free_room_and_a_circle_inside_a_room(tree) -> None:
    modules = tree(
        {
            "quadsim/quadsim/sim/flight.py": "from rclpy.node import Node\nfrom quadsim.sim import batch\n",
            "quadsim/quadsim/sim/batch.py": "def f():\n    from . import highband\n",
            "quadsim/quadsim/sim/highband.py": "from quadsim.sim.flight import fly\n",
        }
    )
    assert violations(modules) == ["quadsim.sim.flight imports rclpy.node (quadsim.sim is a ROS-free room)"]
    assert circles(modules) == [["quadsim.sim.batch", "quadsim.sim.flight", "quadsim.sim.highband"]]


def test_check_follows_imports_transitively_lazy_ones_and_package_inits_included(tree) -> None:
    modules = tree(
        {
            "quadsim/quadsim/study/sweep.py": "from quadsim.study import analysis\n",
            "quadsim/quadsim/study/analysis.py": "def load():\n    from quadsim.bags.reader import read\n",
            "quadsim/quadsim/bags/reader.py": "from rclpy.serialization import deserialize_message\n",
            "quadsim/quadsim/sim/flight.py": "import quad_common.frames\n",
            "quad_common/quad_common/__init__.py": "from quad_common import msgs\n",
            "quad_common/quad_common/frames.py": "import math\n",
            "quad_common/quad_common/msgs.py": "def f():\n    import geometry_msgs.msg\n",
        }
    )
    assert ros_paths(modules, "quadsim.study.sweep") == {
        ("quadsim.bags.reader", "rclpy.serialization"): [
            "quadsim.study.sweep",
            "quadsim.study.analysis",
            "quadsim.bags.reader",
            "rclpy.serialization",
        ]
    }
    # quad_common.frames runs quad_common/__init__, which imports msgs.
    assert ros_paths(modules, "quadsim.sim.flight")[("quad_common.msgs", "geometry_msgs.msg")] == [
        "quadsim.sim.flight",
        "quad_common",
        "quad_common.msgs",
        "geometry_msgs.msg",
    ]
    bad, seen = transitive_ros(modules, known={("quadsim.bags.reader", "rclpy.serialization"): "known"})
    assert seen == {("quadsim.bags.reader", "rclpy.serialization")}
    assert "quadsim.sim.flight -> quad_common -> quad_common.msgs -> geometry_msgs.msg" in bad
    assert not any("rclpy.serialization" in line for line in bad)
    # Unknown edges are reported whole, the known one excused.
    bad, _ = transitive_ros(modules, known={})
    sweep = "quadsim.study.sweep -> quadsim.study.analysis -> quadsim.bags.reader -> rclpy.serialization"
    assert sweep in bad
