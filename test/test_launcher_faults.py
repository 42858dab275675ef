"""Process and file faults (issue 6): a full disk, an unwritable bag path, SIGTERM to the launcher,
the launcher (and with it the recorder) killed outright, broken pipes. Nothing crashes with a
traceback, nothing is left running, the bag is readable and says what it holds."""

from __future__ import annotations

import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from graph_helpers import QUADSIM, long_run_stopped_by

from quadsim.bags.reader import BagReader

FILE_LIMIT = 300_000
"""Bytes a run may write per file in the disk-full tests (the first chunks of a 3 s hover)."""


def _small_disk() -> None:
    """In the child: files may not grow past FILE_LIMIT (EFBIG, as a full disk gives ENOSPC)."""
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (FILE_LIMIT, FILE_LIMIT))


@pytest.mark.parametrize("mode", ["direct", "single"])
def test_a_full_disk_stops_the_run_cleanly_with_a_readable_bag(tmp_path: Path, mode: str) -> None:
    bag = tmp_path / "bag"
    out = subprocess.run(
        [*QUADSIM, "run", "hover", "--duration", "3", "--mode", mode, "--bag", str(bag), "--quiet"],
        preexec_fn=_small_disk,
        capture_output=True,
        text=True,
        timeout=240,
        check=False,
    )
    assert out.returncode == 1, out.stdout + out.stderr
    assert "Traceback" not in out.stderr
    assert "cannot write the bag: File too large" in out.stderr and str(bag) in out.stderr
    assert "readable up to its last complete chunk" in out.stderr
    with BagReader(bag) as reader:
        assert reader.recovered
        stamps = [s for _t, _ty, s, _d in reader.messages({"/quad/ground_truth/odom"})]
    assert 100 < len(stamps) < 3000  # the flight up to the last chunk that fitted
    assert stamps == sorted(stamps) and stamps[0] == 0
    info = subprocess.run([*QUADSIM, "info", str(bag)], capture_output=True, text=True, check=False)
    assert info.returncode == 0 and "RECOVERED" in info.stdout and "The end is missing" in info.stdout


def test_an_unwritable_bag_path_is_refused_before_flying(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    for mode in ("direct", "single"):
        out = subprocess.run(
            [*QUADSIM, "run", "hover", "--mode", mode, "--bag", str(blocker / "bag"), "--quiet"],
            capture_output=True,
            text=True,
            timeout=120,
            check=False,
        )
        assert out.returncode == 2, out.stdout + out.stderr
        assert "cannot write bag" in out.stderr and str(blocker / "bag") in out.stderr
        assert "time started" not in out.stdout and "Traceback" not in out.stderr
    assert blocker.read_text() == "not a directory"


def test_sigterm_to_the_launcher_stops_everything_and_closes_the_bag(tmp_path: Path) -> None:
    code, out, _elapsed, bag = long_run_stopped_by(
        tmp_path, lambda proc, _pids: proc.send_signal(signal.SIGTERM)
    )
    assert code == 130, out
    assert "stopped by signal SIGTERM" in out
    with BagReader(bag) as reader:
        assert not reader.recovered
        assert reader.message_count > 0


def test_the_launcher_killed_outright_takes_its_nodes_and_leaves_a_recoverable_bag(tmp_path: Path) -> None:
    """SIGKILL to the launcher (the recorder lives in it): every node dies with it (parent-death
    signal, within 10 s), the bag is readable up to its last chunk and `quadsim info` says so."""

    def kill_once_chunks_are_on_disk(proc: subprocess.Popen, _pids: dict) -> None:
        mcap = tmp_path / "bag" / "bag_0.mcap"
        deadline = time.monotonic() + 60.0
        while mcap.stat().st_size < 100_000 and time.monotonic() < deadline:
            time.sleep(0.05)  # polling for the first chunks on disk (the event under test is the kill)
        proc.kill()

    code, _out, _elapsed, bag = long_run_stopped_by(tmp_path, kill_once_chunks_are_on_disk, grace=10.0)
    assert code == -signal.SIGKILL
    with BagReader(bag) as reader:
        assert reader.recovered
        assert reader.message_count > 0
    info = subprocess.run([*QUADSIM, "info", str(bag)], capture_output=True, text=True, check=False)
    assert info.returncode == 0 and "RECOVERED" in info.stdout


def test_a_closed_pipe_on_stdout_is_not_an_error(tmp_path: Path) -> None:
    reader = subprocess.Popen([*QUADSIM, "scenarios"], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert reader.stdout is not None
    reader.stdout.close()  # the reader of `quadsim scenarios | head -0` went away
    _, err = reader.communicate(timeout=60)
    assert reader.returncode == 0 and b"Traceback" not in err


def test_cli_usage_errors_exit_2_and_name_what_is_wrong(tmp_path: Path) -> None:
    def run(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run([*QUADSIM, *args], capture_output=True, text=True, timeout=60, check=False)

    r = run("run")
    assert r.returncode == 2 and "usage:" in r.stderr
    r = run("run", "hover", "--mode", "warp")
    assert r.returncode == 2 and "invalid choice: 'warp'" in r.stderr
    r = run("run", str(tmp_path / "nope.yaml"), "--mode", "direct")
    assert r.returncode == 2 and str(tmp_path / "nope.yaml") in r.stderr
    r = run("info", str(tmp_path / "nobag"))
    assert r.returncode == 2 and str(tmp_path / "nobag") in r.stderr
    r = run("run", "hover", "--mode", "direct", "--set", "dt=0.0007")
    assert r.returncode == 2 and "rate_hz" in r.stderr and "is not an integer decimation" in r.stderr


def test_a_graph_that_stands_still_is_stopped_and_the_run_failed_naming_it(tmp_path: Path) -> None:
    """A sensors node that never publishes: nothing downstream ever gets a first input, so no node
    has a lockstep timeout to count from and, without the launcher's stall watchdog, the graph
    would wait for ever (issue 15's benchmark graph once sat 17 min). One process, the bare
    twins of benchmarks/bare_graph.py with a mute sensors node."""
    from benchmarks.bare_graph import CLASSES, BareSensors
    from quadsim.graph.launch import run_graph
    from quadsim.sim.record import open_bag
    from quadsim.sim.scenario import load_scenario

    class MuteSensors(BareSensors):
        def compute(self, step) -> None:
            return

    scenario = load_scenario("hover", duration=1.0)
    writer = open_bag(tmp_path / "bag", scenario, mode="single")
    t0 = time.monotonic()
    try:
        run = run_graph(
            scenario,
            writer,
            mode="single",
            classes={**CLASSES, "sensors_node": MuteSensors},
            stall_timeout=2.0,
        )
    finally:
        writer.close()
    assert run.exit_code == 1 and run.status == "failed"
    assert "simulated time stood still at 0.000 s for 2 s: the graph is stalled" in run.reason, run.reason
    assert time.monotonic() - t0 < 25.0  # the watchdog, not a node's 30 s start-up wait
    assert BagReader(tmp_path / "bag").topics()  # the bag is closed and readable


def test_a_script_without_a_main_guard_fails_naming_where_the_error_went(tmp_path: Path) -> None:
    """A researcher's script that calls run_graph at module level: the fork server re-runs it as
    ``__mp_main__`` in each forked node (multiprocessing's rule), which dies before it has a log.
    The run fails, its reason points at stderr, and there the node's traceback shows the script
    re-run (here it stops at the bag the first run made; past that, multiprocessing's own message
    names the ``if __name__ == '__main__':`` rule)."""
    script = tmp_path / "flight.py"
    script.write_text(
        "from pathlib import Path\n"
        "from quadsim.graph.launch import run_graph\n"
        "from quadsim.sim.record import open_bag\n"
        "from quadsim.sim.scenario import load_scenario\n"
        "sc = load_scenario('hover')\n"
        f"writer = open_bag(Path({str(tmp_path / 'bag')!r}), sc, mode='processes')\n"
        "run = run_graph(sc, writer, mode='processes')\n"
        "writer.close()\n"
        "print('RESULT', run.status, '|', run.reason)\n"
    )
    cmd = [sys.executable, str(script)]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=180, check=False)
    result = [ln for ln in r.stdout.splitlines() if ln.startswith("RESULT")]
    assert result, (r.stdout, r.stderr[-2000:])
    assert result[0].startswith("RESULT failed |") and "exited with code 1" in result[0], result
    assert ".log: it ended before opening it" in result[0] and "stderr" in result[0], result
    assert "_fixup_main_from_path" in r.stderr and str(script) in r.stderr, r.stderr[-2000:]
