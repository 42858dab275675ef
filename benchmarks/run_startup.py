"""Start-up and a whole short run: from the command to the first simulation step and to the
prompt, beside bare rclpy processes measured in the same invocation.

    .venv/bin/python benchmarks/run_startup.py [--scenario paper-sim-feasible] [--repeat 3] [--json F]

Ours: ``quadsim run SCENARIO --mode processes --duration 0.1`` (a subprocess, as a user types it)
timed from ``Popen`` to its line ``time started`` (printed when the launcher's recorder holds the
first /clock: every node is up, the graph is complete, the plant published step 0), and, in the
same run, to its exit (the prompt: nodes stopped, bag checked and closed, summary printed).

Anchor: five bare Python processes started at once, each importing rclpy, creating one node and
spinning until it sees all five nodes in the graph (``get_node_names``), on a leased domain with
localhost discovery like the launcher's; timed from the first ``Popen`` to the last process
reporting that it sees the other four (the start-up anchor) and, once all have, told to leave
(stdin closed: each destroys its node and shuts rclpy down), to the last one's exit (the whole-run
anchor: start, discover each other, exit). What ours costs beyond it is our imports (numpy, scipy
and the cores), the launcher's work before it starts the nodes, the parameters and the graph
check; at the end, the plant's wait for acknowledgements, the drain, stopping the nodes, closing
the bag, the summary (issue 24).

The packages are byte-compiled first (``compileall``, as ``make setup`` does and as pip does for an
installed package): in a shell with ``PYTHONDONTWRITEBYTECODE=1`` nothing else would cache them,
and each start would compile 150 source files again in the launcher and the node server (0.15 s
of CPU each), which is not what the code costs.

Ours is measured twice: as shipped (the nodes forked from the launcher's pre-imported server,
quad_ros.forkstart) and with ``QUADSIM_FORK=0`` (each node ``python -m <module>``, joining the
graph at the launcher's barrier, quad_ros.joinbarrier): the second is what a launcher without
the server would get, and the figure the target does not judge. Runs alternate the three, so all
see the same load. Targets: start-up within 1.5x of its anchor (issue 15), the whole run within
1.5x of its anchor (issue 24). This is a shared 2-core machine: only the ratios mean anything.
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
WHOLE_RATIO_TARGET = 1.5
"""Command to prompt / bare start-discover-exit, at most (issue 24)."""
DURATION = 0.1
"""Simulated s of our run: a short experiment, whose wall time is start-up and end."""
N_BARE = 5
_SCRIPT = Path(sys.executable).with_name("quadsim")
QUADSIM = [str(_SCRIPT)] if _SCRIPT.exists() else [sys.executable, "-m", "quadsim.cli"]
"""The command as a user types it (the venv's console script)."""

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
    return bare_run(n)[0]


def bare_run(n: int = N_BARE) -> tuple[float, float]:
    """Seconds from starting ``n`` bare rclpy processes to the last one seeing all ``n``, and to
    the last one's exit (each leaves once all have seen all)."""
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
            ended = time.monotonic() - t0
        if any(p.returncode != 0 for p in procs):
            raise RuntimeError(f"a bare rclpy process failed: {[p.returncode for p in procs]}")
    return elapsed, ended


def our_startup(
    scenario: str = "paper-sim-feasible", extra: tuple[str, ...] = (), *, fork: bool = True
) -> float:
    """Seconds from ``quadsim run SCENARIO --mode processes`` to its ``time started`` line
    (``fork=False``: with ``QUADSIM_FORK=0``)."""
    return our_run(scenario, extra, fork=fork)[0]


def our_run(
    scenario: str = "paper-sim-feasible", extra: tuple[str, ...] = (), *, fork: bool = True
) -> tuple[float, float]:
    """Seconds from ``quadsim run SCENARIO --mode processes --duration 0.1`` to its ``time
    started`` line and to its exit (``fork=False``: with ``QUADSIM_FORK=0``)."""
    cmd = [*QUADSIM, "run", scenario, "--mode", "processes", "--duration", str(DURATION), "--quiet", *extra]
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
    ended = time.monotonic() - t0
    if started is None or proc.returncode != 0:
        raise RuntimeError("quadsim run failed:\n" + "".join(lines[-20:]))
    return started, ended


def byte_compile() -> None:
    """Byte-compile the project's packages (a no-op for those already compiled)."""
    import compileall

    for pkg in sorted((HERE.parent / "src").glob("*/package.xml")):
        compileall.compile_dir(str(pkg.parent / pkg.parent.name), quiet=1)


def measure(*, repeat: int = 3, scenario: str = "paper-sim-feasible") -> list[Figure]:
    """Our start-up (forked nodes, and ``python -m`` nodes) beside the bare anchor, runs
    alternating."""
    byte_compile()
    ours, unforked, bare, whole, bare_whole = [], [], [], [], []
    for _ in range(repeat):
        first, prompt = our_run(scenario)
        ours.append(first)
        whole.append(prompt)
        ready, ended = bare_run()
        bare.append(ready)
        bare_whole.append(ended)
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
        Figure(
            f"whole run: quadsim run {scenario} --mode processes --duration {DURATION:g}, command to prompt",
            "s",
            tuple(whole),
            higher_is_better=False,
            anchor_name=f"{N_BARE} bare rclpy processes: import, node, discovery, exit",
            anchor=statistics.median(bare_whole),
            ratio_target=WHOLE_RATIO_TARGET,
            note=f"bare anchor {min(bare_whole):.2f}-{max(bare_whole):.2f} s",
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
