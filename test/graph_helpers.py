"""Helpers shared by the tests that run the `quadsim` command: the CLI in a subprocess, a bag's
messages by topic, and a long launcher run stopped from outside (importable from every test
module: the root conftest puts this directory on sys.path)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path

from quadsim.bags.reader import BagReader

QUADSIM = [sys.executable, "-m", "quadsim.cli"]


def run_cli(*args: str, timeout: float = 240.0) -> subprocess.CompletedProcess:
    return subprocess.run([*QUADSIM, *args], capture_output=True, text=True, timeout=timeout, check=False)


def payloads(bag: Path) -> dict[str, list[tuple[int, bytes]]]:
    out: dict[str, list[tuple[int, bytes]]] = defaultdict(list)
    with BagReader(bag) as reader:
        for topic, _type, stamp, data in reader.messages():
            out[topic].append((stamp, bytes(data)))
    return {t: sorted(v) for t, v in out.items()}


def wait_until_started(proc: subprocess.Popen) -> list[str]:
    """Read the launcher's output until it says simulated time has started (blocking reads: the
    event itself, no polling); returns the lines read."""
    lines = []
    for line in proc.stdout:  # type: ignore[union-attr]
        lines.append(line)
        if line.startswith("time started"):
            return lines
    raise AssertionError("the launcher ended before time started:\n" + "".join(lines))


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def _holders(target: str | None) -> list[str]:
    """The processes that have ``target`` (a ``/proc/<pid>/fd`` link text, e.g. ``pipe:[123]``)
    open, each as ``pid: command line``: who keeps a launcher's output open after it is gone."""
    out = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            links = {os.readlink(f"/proc/{pid}/fd/{fd}") for fd in os.listdir(f"/proc/{pid}/fd")}
            if target in links and int(pid) != os.getpid():
                cmd = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
                out.append(f"{pid}: {cmd[:200]}")
        except OSError:
            continue
    return out


def long_run_stopped_by(tmp_path: Path, stop: Callable[[subprocess.Popen, dict], None], grace: float = 0.0):
    """Start a 60 s hover through the launcher, call ``stop(proc, pids)`` once time has started,
    and return (exit code, output, s from the stop to the launcher's exit, bag path), after checking
    that no node outlived the launcher by more than ``grace`` s (a launcher killed outright cannot
    wait for its nodes: they get the parent-death signal). Survivors and the launcher are killed."""
    bag, logs = tmp_path / "bag", tmp_path / "logs"
    proc = subprocess.Popen(
        [*QUADSIM, "run", "hover", "--duration", "60", "--quiet", "--bag", str(bag), "--log-dir", str(logs)],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        wait_until_started(proc)
        pids = json.loads((logs / "pids.json").read_text())
        pipe = os.readlink(f"/proc/{proc.pid}/fd/1")  # its output, to name who holds it open
        t_stop = time.monotonic()
        stop(proc, pids)
        try:
            out, _ = proc.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            living = [n for n, p in pids.items() if n != "launcher" and alive(p)]
            raise AssertionError(
                f"the launcher's output stayed open 60 s, held by {_holders(pipe)}; nodes alive: {living}"
            ) from None
        elapsed = time.monotonic() - t_stop
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    nodes = {n: p for n, p in pids.items() if n != "launcher"}
    deadline = time.monotonic() + grace
    while any(alive(p) for p in nodes.values()) and time.monotonic() < deadline:
        time.sleep(0.05)  # polling for the processes' exit, not synchronising with them
    survivors = [n for n, p in nodes.items() if alive(p)]
    for n in survivors:
        os.kill(nodes[n], 9)
    assert not survivors, f"outlived the launcher: {survivors}"
    return proc.returncode, out, elapsed, bag
