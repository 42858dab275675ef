"""Imports point one way: the rooms of ``quadsim`` and the packages under ``src/``.

The declared direction (each room's ``__init__`` docstring says it in words):

- ``quad_common`` imports none of our packages; each node package (``quad_dynamics`` ...
  ``quad_rotorpy``) imports only ``quad_common`` (``quad_rotorpy`` also ``quad_reference``: the
  RotorPy controller template's jerk and snap);
- ``quadsim.bags`` imports only ``quad_common`` of ours; ``quadsim.sim`` adds the core packages
  and ``quadsim.bags``; ``quadsim.graph``, ``quadsim.study`` and ``quadsim.live`` add
  ``quadsim.sim`` and do not import each other; ``quadsim.cli`` imports any of them;
- ``quadsim.sim`` and ``quadsim.study`` import no rclpy and no message package themselves (the
  ROS-free paths); the pure cores of every package neither (``test_packaging.py``);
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

NODE_PKGS = tuple(
    sorted(p.name for p in SRC.iterdir() if p.name.startswith("quad_") and p.name != "quad_common")
)
"""Every node package under ``src/`` (a new one is checked without editing this file)."""
CORE = ("quad_common", *NODE_PKGS)
ROOMS = ("quadsim.bags", "quadsim.sim", "quadsim.graph", "quadsim.study", "quadsim.live", "quadsim.cli")

ALLOWED: dict[str, frozenset[str]] = {
    "quad_common": frozenset(),
    **{pkg: frozenset({"quad_common"}) for pkg in NODE_PKGS},
    # RotorPy's controller template needs jerk and snap, which the reference message does not
    # carry: its adapter (quad_rotorpy.template) samples the reference core for them.
    "quad_rotorpy": frozenset({"quad_common", "quad_reference"}),
    "quadsim": frozenset(),  # the package's __init__
    "quadsim.bags": frozenset({"quad_common"}),
    "quadsim.sim": frozenset({*CORE, "quadsim.bags"}),
    "quadsim.graph": frozenset({*CORE, "quadsim.bags", "quadsim.sim"}),
    "quadsim.study": frozenset({*CORE, "quadsim.bags", "quadsim.sim"}),
    "quadsim.live": frozenset({*CORE, "quadsim.bags", "quadsim.sim"}),
    "quadsim.cli": frozenset({*CORE, *ROOMS}),
}
"""Room -> the other rooms it may import (a room always imports itself)."""

ROS_FREE = ("quadsim.sim", "quadsim.study")


def _is_ros(name: str) -> bool:
    top = name.split(".")[0]
    return top in {"rclpy", "rosidl_runtime_py", "builtin_interfaces"} or top.endswith(("_msgs", "_srvs"))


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
    if top in CORE:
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
