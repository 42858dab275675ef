"""Peak resident memory of each node and of the launcher during a recorded run.

    .venv/bin/python benchmarks/run_memory.py [--scenario paper-sim] [--duration 20] [--repeat 1]
                                              [--long 200] [--json out/bench-memory.json]

Runs ``quadsim run SCENARIO --mode processes`` (paper-sim with its envelope widened so that it
steps all 20 s) as a child process and reads:

- the launcher's peak resident set when it closed the bag (it holds the recorder, whose bag
  writer keeps one chunk and the per-chunk indexes in memory), from the line it writes in
  ``launcher.log``, and at its exit (after the summary, which reads the whole bag back) from
  ``/proc/self/status`` (``VmHWM``);
- each node's peak resident set from the line it logs at exit (``peak RSS ... MiB``, its own
  ``VmHWM``).

With ``--long S`` the same run is repeated S simulated seconds long, and the launcher's growth
from the short to the long run is a figure of its own (target: < 10 % of the short run's peak).
The single-process graph and the direct loop are measured the same way, for comparison.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from benchmarks.figures import Figure, emit  # noqa: E402
from benchmarks.run_direct import WIDE_ENVELOPE  # noqa: E402
from quadsim.sim.config import NODE_NAMES  # noqa: E402

_PEAK_RE = re.compile(r"peak RSS ([0-9.]+) MiB")
_CLOSED_RE = re.compile(r"bag closed: peak RSS ([0-9.]+) MiB")
GROWTH_TARGET = 0.10
"""Largest allowed growth of the launcher's peak from the short to the long run (fraction)."""


_WRAPPER = """
import atexit, sys
from quad_common.memory import peak_rss_mib
def _peak(path=sys.argv[1]):
    open(path, "w").write(str(peak_rss_mib()))
atexit.register(_peak)
from quadsim.cli import main
sys.exit(main(sys.argv[2:]))
"""
"""Runs ``quadsim`` and writes its peak resident memory (``VmHWM``, MiB) to argv[1] at exit.
(Not ``os.wait4``'s ``ru_maxrss``: Linux carries it across ``exec``, so a child forked from this
benchmark process would report at least this process's size.)"""


class MemoryRunError(RuntimeError):
    """A measured run did not complete."""


def run_once(scenario: str, duration: float, mode: str) -> dict[str, float]:
    """One run as a child process: {"launcher": MiB, "<node>": MiB, ...} (``direct``/``single``:
    just "launcher", the one process)."""
    overrides = WIDE_ENVELOPE if scenario == "paper-sim" else ()
    with tempfile.TemporaryDirectory(prefix="quadsim-mem-") as tmp:
        log_dir = Path(tmp) / "logs"
        peak_file = Path(tmp) / "peak"
        cmd = [sys.executable, "-c", _WRAPPER, str(peak_file), "run", scenario, "--mode", mode,
               "--duration", f"{duration:g}", "--bag", str(Path(tmp) / "bag"), "--quiet",
               *(a for o in overrides for a in ("--set", o))]  # fmt: skip
        if mode != "direct":
            cmd += ["--log-dir", str(log_dir)]
        with open(Path(tmp) / "out.txt", "wb") as out:
            code = subprocess.run(cmd, stdout=out, stderr=subprocess.STDOUT, check=False).returncode
        if code != 0 or not peak_file.exists():
            tail = (Path(tmp) / "out.txt").read_text(errors="replace")[-800:]
            raise MemoryRunError(f"{' '.join(cmd[3:])} exited with {code}:\n{tail}")
        peaks = {"launcher": float(peak_file.read_text())}
        if mode == "processes":
            found = _CLOSED_RE.findall((log_dir / "launcher.log").read_text(errors="replace"))
            if not found:
                raise MemoryRunError("launcher.log: no 'bag closed: peak RSS' line")
            peaks["recording"] = float(found[-1])
            for node in NODE_NAMES:
                text = (log_dir / f"{node}.log").read_text(errors="replace")
                found = _PEAK_RE.findall(text)
                if not found:
                    raise MemoryRunError(f"{node}: no 'peak RSS' line in its log")
                peaks[node] = float(found[-1])
    return peaks


def measure(
    *, scenario: str = "paper-sim", duration: float = 20.0, repeat: int = 1, long: float | None = 200.0
) -> list[Figure]:
    """Peak memory figures (MiB) of a ``duration`` s run; with ``long``, the launcher's growth."""
    runs = [run_once(scenario, duration, "processes") for _ in range(repeat)]
    label = f"{scenario} {duration:g} s"
    figures = [
        Figure(
            f"peak RSS, processes, launcher with recorder: {label}",
            "MiB",
            tuple(r["recording"] for r in runs),
            note="when the bag was closed; with the summary it then reads from the bag: "
            + ", ".join(f"{r['launcher']:.1f}" for r in runs)
            + " MiB",
        )
    ]
    figures += [
        Figure(f"peak RSS, processes, {who}: {label}", "MiB", tuple(r[who] for r in runs))
        for who in NODE_NAMES
    ]
    for mode in ("single", "direct"):
        figures.append(
            Figure(
                f"peak RSS, {mode} (one process): {label}",
                "MiB",
                tuple(run_once(scenario, duration, mode)["launcher"] for _ in range(repeat)),
                note="direct: the flight log grows with the run (one record per step)"
                if mode == "direct"
                else "",
            )
        )
    if long:
        big = [run_once(scenario, long, "processes")["recording"] for _ in range(repeat)]
        short = figures[0].median
        figures.append(
            Figure(
                f"launcher peak RSS growth, {long:g} s against {duration:g} s",
                "% of short run",
                tuple(100.0 * (b - short) / short for b in big),
                target=100.0 * GROWTH_TARGET,
                higher_is_better=False,
                note=f"launcher peak {short:.1f} MiB at {duration:g} s, "
                f"{', '.join(f'{b:.1f}' for b in big)} MiB at {long:g} s",
            )
        )
    return figures


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper-sim")
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--long", type=float, default=200.0, help="simulated s of the long run (0: none)")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    figures = measure(
        scenario=args.scenario, duration=args.duration, repeat=args.repeat, long=args.long or None
    )
    emit(figures, args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
