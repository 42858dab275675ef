"""The nine ament_python packages: metadata, layout rules, the .venv install and a colcon build.

Metadata tests parse package.xml, setup.py (run with ``setuptools.setup`` replaced by a recorder:
nothing is built or installed) and setup.cfg. The install tests check the project's ``.venv`` as
`make setup` leaves it and only run inside that venv. The colcon test builds ``src/`` into a
temporary directory, never inside the repository.
"""

from __future__ import annotations

import ast
import configparser
import importlib.metadata
import importlib.util
import os
import re
import runpy
import shutil
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import pytest
import setuptools

REPO = Path(__file__).resolve().parents[1]
SRC = REPO / "src"
NODE_PKGS = (
    "quad_dynamics",
    "quad_sensors",
    "quad_reference",
    "quad_position_ctrl",
    "quad_attitude_ctrl",
    "quad_rotorpy",
)
PKGS = ("quad_common", "quad_ros", *NODE_PKGS, "quadsim")
MSG_PKGS = {
    "builtin_interfaces",
    "std_msgs",
    "geometry_msgs",
    "sensor_msgs",
    "nav_msgs",
    "trajectory_msgs",
    "rosgraph_msgs",
    "diagnostic_msgs",
}
MAINTAINER = ("Quadsim developers", "quadsim@example.org")
IN_PROJECT_VENV = Path(sys.prefix).resolve() == (REPO / ".venv").resolve()
needs_project_venv = pytest.mark.skipif(
    not IN_PROJECT_VENV, reason="checks the .venv made by `make setup`; run through `make test`"
)


def _package_xml(pkg: str) -> ET.Element:
    return ET.parse(SRC / pkg / "package.xml").getroot()


def _deps(root: ET.Element, tag: str) -> list[str]:
    return [e.text.strip() for e in root.findall(tag) if e.text]


def _setup_kwargs(pkg: str, monkeypatch: pytest.MonkeyPatch) -> dict[str, Any]:
    """The keyword arguments ``src/<pkg>/setup.py`` passes to ``setup()``, evaluated in its dir."""
    recorded: list[dict[str, Any]] = []
    monkeypatch.setattr(setuptools, "setup", lambda **kw: recorded.append(kw))
    monkeypatch.chdir(SRC / pkg)
    runpy.run_path(str(SRC / pkg / "setup.py"), run_name="__main__")
    assert len(recorded) == 1, "setup.py must call setup() exactly once"
    return recorded[0]


def test_src_holds_exactly_the_nine_packages() -> None:
    found = sorted(p.parent.name for p in SRC.glob("*/package.xml"))
    assert found == sorted(PKGS)


@pytest.mark.parametrize("pkg", PKGS)
def test_package_xml(pkg: str) -> None:
    root = _package_xml(pkg)
    assert root.tag == "package"
    assert root.get("format") == "3"
    assert root.findtext("name") == pkg
    assert root.findtext("version") == "0.1.0"
    description = root.findtext("description") or ""
    assert description.strip() and "\n" not in description.strip()
    maintainer = root.find("maintainer")
    assert maintainer is not None
    assert ((maintainer.text or "").strip(), maintainer.get("email")) == MAINTAINER
    assert _deps(root, "license") == ["Apache-2.0"]
    assert root.findtext("export/build_type") == "ament_python"
    assert _deps(root, "test_depend")[0] == "python3-pytest"
    # hypothesis where the package's tests use it.
    uses_hypothesis = any("hypothesis" in p.read_text() for p in (SRC / pkg / "test").glob("test_*.py"))
    assert ("python3-hypothesis" in _deps(root, "test_depend")) == uses_hypothesis
    # Packages of this workspace that are depended on must exist.
    for dep in _deps(root, "exec_depend"):
        if dep.startswith("quad"):
            assert (SRC / dep / "package.xml").is_file(), dep


def test_dependency_structure() -> None:
    deps = {pkg: set(_deps(_package_xml(pkg), "exec_depend")) for pkg in PKGS}
    # The shared math and contract: no ROS at all, only what its modules import.
    assert deps["quad_common"] == {"python3-numpy", "python3-yaml"}
    # The node runtime: rclpy, its parameter messages, the message packages of quad_ros.msgs and
    # the diagnostics, and the shared code.
    node_runtime = {"rclpy", "rcl_interfaces"}
    assert {"quad_common", *node_runtime} <= deps["quad_ros"]
    assert deps["quad_ros"] - {"quad_common"} <= MSG_PKGS | node_runtime
    for pkg in NODE_PKGS:
        assert {"quad_common", "quad_ros", "rclpy"} <= deps[pkg], pkg
        assert deps[pkg] & MSG_PKGS, f"{pkg} depends on no message package"
        # RotorPy's controller template takes jerk and snap from the reference core (test_layers).
        allowed = {"quad_common", "quad_ros"} | ({"quad_reference"} if pkg == "quad_rotorpy" else set())
        assert not deps[pkg] & set(PKGS) - allowed, f"{pkg} depends on another node package"
    assert {*PKGS} - {"quadsim"} <= deps["quadsim"]
    assert {"rclpy", "python3-matplotlib", "mcap"} <= deps["quadsim"]
    # quadsim runs every node in one process: it has whatever their messages need.
    for pkg in PKGS[:-1]:
        assert deps[pkg] & MSG_PKGS <= deps["quadsim"], pkg


@pytest.mark.parametrize("pkg", PKGS)
def test_layout(pkg: str) -> None:
    marker = SRC / pkg / "resource" / pkg
    assert marker.is_file()
    assert (SRC / pkg / pkg / "__init__.py").is_file()
    assert (SRC / pkg / "test").is_dir()


@pytest.mark.parametrize("pkg", PKGS)
def test_setup_py(pkg: str, monkeypatch: pytest.MonkeyPatch) -> None:
    kw = _setup_kwargs(pkg, monkeypatch)
    root = _package_xml(pkg)
    assert kw["name"] == pkg
    assert kw["version"] == root.findtext("version")
    assert kw["license"] == "Apache-2.0"
    assert kw["zip_safe"] is True
    assert (kw["maintainer"], kw["maintainer_email"]) == MAINTAINER
    assert kw["description"] == (root.findtext("description") or "").strip()
    # quadsim sweep --address (Dask); the live view (--foxglove) and its tests' own client.
    optional = {"quadsim": {"distributed": ["distributed"], "live": ["foxglove-sdk"]}}
    tests = {"quadsim": ["pytest", "websockets", "protobuf"]}.get(pkg, ["pytest"])
    assert kw["extras_require"] == {"test": tests, **optional.get(pkg, {})}
    # The package and its subpackages, never the test directory.
    packages = kw["packages"]
    assert pkg in packages
    assert all(p == pkg or p.startswith(pkg + ".") for p in packages), packages
    data = {dest: list(files) for dest, files in kw["data_files"]}
    assert data["share/ament_index/resource_index/packages"] == ["resource/" + pkg]
    assert data["share/" + pkg] == ["package.xml"]
    expected_dests = {"share/ament_index/resource_index/packages", "share/" + pkg}
    if pkg == "quadsim":
        expected_dests.add("share/quadsim/scenarios")
        scenarios = sorted(
            p.relative_to(SRC / pkg).as_posix() for p in (SRC / pkg).glob("quadsim/scenarios/*.yaml")
        )
        assert scenarios, "quadsim ships scenario files"
        assert sorted(data["share/quadsim/scenarios"]) == scenarios
    assert set(data) == expected_dests
    scripts = kw["entry_points"]["console_scripts"]
    assert scripts == [f"{exe} = {target}" for exe, target in EXECUTABLES[pkg].items()]


@pytest.mark.parametrize("pkg", PKGS)
def test_setup_cfg(pkg: str) -> None:
    cfg = configparser.ConfigParser(interpolation=None)
    assert cfg.read(SRC / pkg / "setup.cfg")
    assert cfg["develop"]["script_dir"] == f"$base/lib/{pkg}"
    assert cfg["install"]["install_scripts"] == f"$base/lib/{pkg}"


# Package -> console script -> entry point: what `ros2 run <pkg> <exe>` starts.
EXECUTABLES = {
    "quad_common": {},
    "quad_ros": {},
    "quad_dynamics": {"dynamics_node": "quad_dynamics.dynamics_node:main"},
    "quad_sensors": {"sensors_node": "quad_sensors.sensors_node:main"},
    "quad_reference": {"reference_node": "quad_reference.reference_node:main"},
    "quad_position_ctrl": {"position_ctrl_node": "quad_position_ctrl.position_ctrl_node:main"},
    "quad_attitude_ctrl": {"attitude_ctrl_node": "quad_attitude_ctrl.attitude_ctrl_node:main"},
    "quad_rotorpy": {"rotorpy_plant_node": "quad_rotorpy.rotorpy_plant_node:main"},
    "quadsim": {
        "quadsim": "quadsim.cli:main",
        "recorder": "quadsim.graph.recorder:main",
        "player": "quadsim.graph.player:main",
    },
}


# Import name -> package.xml key, for the third-party imports the packages are known to make.
IMPORT_KEYS = {
    "numpy": "python3-numpy",
    "scipy": "python3-scipy",
    "yaml": "python3-yaml",
    "matplotlib": "python3-matplotlib",
    "mcap": "mcap",
    "rotorpy": "rotorpy",
    "numba": "python3-numba",
}
OPTIONAL_IMPORTS = {
    # numba compiles the kernels for the batched loop (quadsim, which declares it); the kernels
    # module imports it only when asked to compile, so the cores and nodes run without it.
    "quad_common/quad_common/kernels.py": {"numba"},
}
# docs/conventions.md: pure cores never import rclpy or a message package; node modules
# (``*_node.py``), quadsim and the node runtime quad_ros (the lockstep node base, ROS parameters
# of a dataclass, the one conversion module msgs) do.
ROS_MODULES_ALLOWED = {
    "quad_rotorpy/quad_rotorpy/start.py",  # the RotorPy plant node's start handshake (rclpy services)
}


def _imports(path: Path) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names.update(a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module.split(".")[0])
    return names


def _is_ros(name: str) -> bool:
    return name in {"rclpy", "builtin_interfaces", "ament_index_python"} or name.endswith(("_msgs", "_srvs"))


def _modules(pkg: str) -> list[Path]:
    return sorted((SRC / pkg / pkg).rglob("*.py"))


@pytest.mark.parametrize("pkg", PKGS)
def test_imports_are_declared(pkg: str) -> None:
    """Each package's modules import only what its package.xml declares.

    ROS and workspace packages must be declared directly; a third-party Python library may also
    come through a workspace dependency (quad_common brings numpy and yaml).
    """
    direct = set(_deps(_package_xml(pkg), "exec_depend"))
    closure, todo = set(direct), [d for d in direct if d in PKGS]
    while todo:
        for dep in _deps(_package_xml(todo.pop()), "exec_depend"):
            if dep not in closure:
                closure.add(dep)
                if dep in PKGS:
                    todo.append(dep)
    missing = {}
    for path in _modules(pkg):
        names = _imports(path) - {pkg} - OPTIONAL_IMPORTS.get(str(path.relative_to(SRC)), set())
        undeclared = {n for n in names if (n in PKGS or _is_ros(n)) and n not in direct}
        undeclared |= {IMPORT_KEYS[n] for n in names if n in IMPORT_KEYS and IMPORT_KEYS[n] not in closure}
        if undeclared:
            missing[str(path.relative_to(SRC))] = sorted(undeclared)
    assert missing == {}


@pytest.mark.parametrize("pkg", [p for p in PKGS if p not in ("quad_ros", "quadsim")])
def test_pure_cores_import_no_ros(pkg: str) -> None:
    offenders = {
        rel: sorted(found)
        for path in _modules(pkg)
        if not path.name.endswith("_node.py")
        and (rel := str(path.relative_to(SRC))) not in ROS_MODULES_ALLOWED
        and (found := {n for n in _imports(path) if _is_ros(n)})
    }
    assert offenders == {}


def _requirements() -> dict[str, str]:
    pins: dict[str, str] = {}
    for raw in (REPO / "requirements.txt").read_text().splitlines():
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        m = re.fullmatch(r"([A-Za-z0-9][A-Za-z0-9._-]*)==([0-9][A-Za-z0-9.+!-]*)", line)
        assert m, f"not an exact pin: {raw!r}"
        pins[re.sub(r"[-_.]+", "-", m[1]).lower()] = m[2]
    return pins


def test_requirements_are_exact_pins_of_what_the_project_needs() -> None:
    pins = _requirements()
    needed = {
        "ros-jazzy-rclpy",
        "ros-jazzy-common-interfaces",
        "ros-jazzy-rmw-fastrtps-cpp",
        "numpy",
        "scipy",
        "mcap",
        "zstandard",
        "pyyaml",
        "matplotlib",
        "rosbags",
        "pytest",
        "hypothesis",
        "ruff",
        "colcon-core",
        "colcon-ros",
        "colcon-python-setup-py",
        "setuptools",
        "rotorpy",
        "numba",
    }
    assert needed <= set(pins), needed - set(pins)
    # colcon-core 0.21 declares setuptools<80.
    assert int(pins["setuptools"].split(".")[0]) < 80


@needs_project_venv
def test_venv_matches_the_pins() -> None:
    mismatched = {
        name: (pin, importlib.metadata.version(name))
        for name, pin in _requirements().items()
        if importlib.metadata.version(name) != pin
    }
    assert mismatched == {}


@needs_project_venv
def test_venv_ament_index_finds_every_package() -> None:
    from ament_index_python.packages import get_package_share_directory, get_packages_with_prefixes

    prefixes = get_packages_with_prefixes()
    venv = (REPO / ".venv").resolve()
    for pkg in PKGS:
        assert Path(prefixes[pkg]).resolve() == venv, pkg
        share = Path(get_package_share_directory(pkg))
        assert ET.parse(share / "package.xml").getroot().findtext("name") == pkg
    # ROS itself is found through the same prefix.
    assert Path(prefixes["rclpy"]).resolve() == venv
    scenarios = Path(get_package_share_directory("quadsim")) / "scenarios"
    assert sorted(p.name for p in scenarios.glob("*.yaml")) == sorted(
        p.name for p in (SRC / "quadsim" / "quadsim" / "scenarios").glob("*.yaml")
    )
    # Editable installs: the importable code is the source tree itself.
    for pkg in PKGS:
        spec = importlib.util.find_spec(pkg)
        assert spec is not None and spec.origin is not None, pkg
        assert Path(spec.origin).resolve() == (SRC / pkg / pkg / "__init__.py").resolve(), pkg
    assert (venv / "bin" / "quadsim").is_file()


COLCON_GENERATED = re.compile(r"(hook/.*|package\.(dsv|sh|bash|zsh|ps1)|local_setup\..*)$")


def _build_artifacts() -> set[Path]:
    """Build outputs in the repository: its build/install/log dirs and src/<pkg>/ egg-info, build."""
    found = {p for p in REPO.glob("*") if p.name in ("build", "install", "log")}
    found |= {p for p in SRC.glob("*/*") if p.name in ("build", "dist") or p.name.endswith(".egg-info")}
    return found


def _colcon() -> str:
    exe = Path(sys.executable).parent / "colcon"
    found = str(exe) if exe.is_file() else shutil.which("colcon")
    try:
        importlib.metadata.version("colcon-ros")
    except importlib.metadata.PackageNotFoundError:
        found = None
    if found is None:
        if IN_PROJECT_VENV:
            pytest.fail("colcon with colcon-ros must be installed in .venv (requirements.txt)")
        pytest.skip("colcon-core with colcon-ros is not installed in this interpreter")
    return found


def test_colcon_build(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    colcon = _colcon()
    build, install, log = tmp_path / "build", tmp_path / "install", tmp_path / "log"
    env = {**os.environ, "COLCON_HOME": str(tmp_path / "colcon_home"), "PYTHONDONTWRITEBYTECODE": "1"}
    before = _build_artifacts()
    t0 = time.monotonic()
    proc = subprocess.run(
        [colcon, "--log-base", str(log), "build", "--base-paths", str(SRC),
         "--build-base", str(build), "--install-base", str(install)],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600, check=False,
    )  # fmt: skip
    elapsed = time.monotonic() - t0
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-4000:]
    finished = sorted(re.findall(r"^Finished <<< (\S+)", proc.stdout, re.MULTILINE))
    assert finished == sorted(PKGS), proc.stdout[-2000:]
    print(f"colcon build of {len(PKGS)} packages: {elapsed:.1f} s")

    site = f"lib/python{sys.version_info[0]}.{sys.version_info[1]}/site-packages"
    for pkg in PKGS:
        prefix = install / pkg
        assert (prefix / "share/ament_index/resource_index/packages" / pkg).is_file(), pkg
        assert ET.parse(prefix / "share" / pkg / "package.xml").getroot().findtext("name") == pkg
        assert (prefix / site / pkg / "__init__.py").is_file(), pkg
    # Each executable goes where `ros2 run <pkg> <exe>` looks, and runs its entry point.
    for pkg, scripts in EXECUTABLES.items():
        for exe in scripts:
            script = install / pkg / "lib" / pkg / exe
            assert script.is_file() and os.access(script, os.X_OK), script
            assert script.read_text().startswith("#!")
        if scripts:
            (entry_points,) = (install / pkg / site).glob(f"{pkg}-0.1.0*-info/entry_points.txt")
            cfg = configparser.ConfigParser()
            cfg.read_string(entry_points.read_text())
            assert dict(cfg["console_scripts"]) == scripts
    _installed_nodes_start_and_stop(install, site, monkeypatch)
    installed = sorted(p.name for p in (install / "quadsim/share/quadsim/scenarios").glob("*"))
    assert installed == sorted(p.name for p in (SRC / "quadsim/quadsim/scenarios").glob("*.yaml"))

    # The build wrote nothing into the repository.
    assert _build_artifacts() == before

    # The .venv layout `make setup` links by hand holds every data file colcon installs.
    if IN_PROJECT_VENV:
        venv_share = REPO / ".venv" / "share"
        for pkg in PKGS:
            share = install / pkg / "share"
            for f in share.rglob("*"):
                rel = f.relative_to(share).as_posix()
                if f.is_file() and not COLCON_GENERATED.search(rel) and not rel.startswith("colcon-core/"):
                    assert (venv_share / rel).is_file(), f"{pkg}: {rel} missing from .venv/share"


def _installed_nodes_start_and_stop(install: Path, site: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """Each installed node executable starts (it shows up in the ROS graph) and ends cleanly on
    SIGINT (exit code 0, no traceback), run from the colcon install as `ros2 run` would."""
    import signal

    import rclpy
    import rclpy.executors

    from quadsim.graph.launch import DomainLease

    paths = os.pathsep.join(str(install / pkg / site) for pkg in PKGS)
    with DomainLease() as lease:
        env = {
            **os.environ,
            "PYTHONPATH": paths,
            "ROS_DOMAIN_ID": str(lease.domain_id),
            "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
        }
        # Multi-process: this probe must discover the nodes (on its own domain, localhost only).
        monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        ctx = rclpy.Context()
        rclpy.init(context=ctx, domain_id=lease.domain_id)
        probe = rclpy.create_node("packaging_probe", context=ctx)
        executor = rclpy.executors.SingleThreadedExecutor(context=ctx)
        executor.add_node(probe)
        try:
            for pkg, scripts in EXECUTABLES.items():
                for exe in scripts:
                    if not exe.endswith("_node"):
                        continue
                    args = [str(install / pkg / "lib" / pkg / exe), "--ros-args", "-p", "duration:=1.0"]
                    proc = subprocess.Popen(args, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
                    try:
                        deadline = time.monotonic() + 30.0
                        while ("/quad", exe) not in {
                            (ns, n) for n, ns in probe.get_node_names_and_namespaces()
                        }:
                            assert proc.poll() is None, (exe, proc.stdout.read().decode())
                            assert time.monotonic() < deadline, f"{exe} never joined the graph"
                            executor.spin_once(timeout_sec=0.1)
                        proc.send_signal(signal.SIGINT)
                        out, _ = proc.communicate(timeout=20)
                    finally:
                        if proc.poll() is None:
                            proc.kill()
                            proc.wait()
                    text = out.decode(errors="replace")
                    assert proc.returncode == 0, (exe, text)
                    assert "Traceback" not in text, (exe, text)
        finally:
            probe.destroy_node()
            ctx.try_shutdown()
