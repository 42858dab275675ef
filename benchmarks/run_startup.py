"""Start-up: from the command to the first simulation step, beside bare rclpy start-up measured in
the same invocation.

    .venv/bin/python benchmarks/run_startup.py [--scenario paper-sim-feasible] [--repeat 3] [--json F]

Ours: ``quadsim run SCENARIO --mode processes`` (a subprocess, as a user types it; 0.2 s flown)
timed from ``Popen`` to its line ``time started`` (printed when the launcher's recorder holds the
first /clock: every node is up, the graph is complete, the plant published step 0).

Anchor: five bare Python processes started at once, each importing rclpy, creating one node and
spinning until it sees all five nodes in the graph (``get_node_names``), on a leased domain with
localhost discovery like the launcher's; timed from the first ``Popen`` to the last process
reporting that it sees the other four. What ours costs beyond it is our imports (numpy, scipy and
the cores), the launcher's work before it starts the nodes, the parameters and the graph check.

The packages are byte-compiled first (``compileall``, as ``make setup`` does and as pip does for an
installed package): in a shell with ``PYTHONDONTWRITEBYTECODE=1`` nothing else would cache them,
and each start would compile 150 source files again in the launcher and the node server (0.15 s
of CPU each), which is not what the code costs.

Ours is measured twice: as shipped (the nodes forked from the launcher's pre-imported server,
quad_common.forkstart) and with ``QUADSIM_FORK=0`` (each node ``python -m <module>``, joining the
graph at the launcher's barrier, quad_common.joinbarrier): the second is what a launcher without
the server would get, and the figure the target does not judge. Runs alternate the three, so all
see the same load. Target (issue 15): ours within 1.5x of the anchor. This is a shared 2-core
machine: only the ratio means anything.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from benchmarks.figures import Figure, emit  # noqa: E402

RATIO_TARGET = 1.5
"""Ours / anchor, at most (issue 15)."""
N_BARE = 5

_BARE = r"""
import sys
import rclpy
rclpy.init()
node = rclpy.create_node(f"bare_{sys.argv[1]}")
want = {f"bare_{i}" for i in range(int(sys.argv[2]))}
while not want <= set(node.get_node_names()):
    rclpy.spin_once(node, timeout_sec=0.01)
print("ready", flush=True)
sys.stdin.read()  # stay in the graph until the parent closes stdin
node.destroy_node()
rclpy.try_shutdown()
"""


def _env(domain: int) -> dict[str, str]:
    return {
        **os.environ,
        "ROS_DOMAIN_ID": str(domain),
        "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
        "PYTHONUNBUFFERED": "1",
    }


def bare_startup(n: int = N_BARE) -> float:
    """Seconds from starting ``n`` bare rclpy processes to the last one seeing all ``n``."""
    from quadsim.graph.launch import DomainLease

    with DomainLease() as lease:
        env = _env(lease.domain_id)
        t0 = time.monotonic()
        args = [[sys.executable, "-c", _BARE, str(i), str(n)] for i in range(n)]
        pipes = {"stdin": subprocess.PIPE, "stdout": subprocess.PIPE, "text": True}
        procs = [subprocess.Popen(a, env=env, **pipes) for a in args]
        try:
            for p in procs:
                line = p.stdout.readline()  # type: ignore[union-attr]
                if line.strip() != "ready":
                    raise RuntimeError(f"bare rclpy process ended before discovery: {line!r}")
            elapsed = time.monotonic() - t0
        finally:
            for p in procs:
                p.stdin.close()  # type: ignore[union-attr]
            for p in procs:
                try:
                    p.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()
    return elapsed


def our_startup(
    scenario: str = "paper-sim-feasible", extra: tuple[str, ...] = (), *, fork: bool = True
) -> float:
    """Seconds from ``quadsim run SCENARIO --mode processes`` to its ``time started`` line
    (``fork=False``: with ``QUADSIM_FORK=0``)."""
    cmd = [sys.executable, "-m", "quadsim.cli", "run", scenario, "--mode", "processes", "--duration", "0.2",
           "--quiet", *extra]  # fmt: skip
    env = {k: v for k, v in os.environ.items() if k != "QUADSIM_FORK"}
    if not fork:
        env["QUADSIM_FORK"] = "0"
    t0 = time.monotonic()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
    started = None
    lines = []
    for line in proc.stdout:  # type: ignore[union-attr]
        lines.append(line)
        if started is None and line.startswith("time started"):
            started = time.monotonic() - t0
    proc.wait()
    if started is None or proc.returncode != 0:
        raise RuntimeError("quadsim run failed:\n" + "".join(lines[-20:]))
    return started


def byte_compile() -> None:
    """Byte-compile the project's packages (a no-op for those already compiled)."""
    import compileall

    for pkg in sorted((HERE.parent / "src").glob("*/package.xml")):
        compileall.compile_dir(str(pkg.parent / pkg.parent.name), quiet=1)


def measure(*, repeat: int = 3, scenario: str = "paper-sim-feasible") -> list[Figure]:
    """Our start-up (forked nodes, and ``python -m`` nodes) beside the bare anchor, runs
    alternating."""
    byte_compile()
    ours, unforked, bare = [], [], []
    for _ in range(repeat):
        ours.append(our_startup(scenario))
        bare.append(bare_startup())
        unforked.append(our_startup(scenario, fork=False))
    return [
        Figure(
            f"start-up: quadsim run {scenario} --mode processes, command to first step",
            "s",
            tuple(ours),
            higher_is_better=False,
            anchor_name=f"{N_BARE} bare rclpy processes: import, node, discovery",
            anchor=statistics.median(bare),
            ratio_target=RATIO_TARGET,
            note=f"bare anchor {min(bare):.2f}-{max(bare):.2f} s",
        ),
        Figure(
            f"start-up, nodes started with python -m (QUADSIM_FORK=0): quadsim run {scenario}",
            "s",
            tuple(unforked),
            higher_is_better=False,
            anchor_name=f"{N_BARE} bare rclpy processes: import, node, discovery",
            anchor=statistics.median(bare),
            note="context: the launcher without its pre-imported server (not judged)",
        ),
    ]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", default="paper-sim-feasible")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    emit(measure(repeat=args.repeat, scenario=args.scenario), args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
