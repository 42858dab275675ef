"""Node processes forked from the pre-imported server (quad_ros.forkstart), across processes.

Real node modules are forked: one refusing a parameter (its exit code and error line come back
through the server), one left waiting for a graph that never completes and stopped by SIGINT
(it exits 0 and logs its last line, as under ``python -m``), and one killed (the signal comes
back as a negative code). No sleeps: each wait is for an exit or for a line in a log, polled.
The server holds no DDS participant when it forks (no rclpy context exists there).
"""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import pytest

from quad_ros import forkstart

pytestmark = pytest.mark.skipif(not forkstart.available(), reason="needs Linux and fork")

MODULE = "quad_reference.reference_node"


@pytest.fixture(scope="module")
def server() -> None:
    forkstart.warm_up([MODULE])


def _env(**extra: str) -> dict[str, str]:
    env = dict(os.environ)
    env.update(ROS_AUTOMATIC_DISCOVERY_RANGE="OFF", PYTHONUNBUFFERED="1", **extra)
    return env


def _udp_inodes() -> set[str]:
    inodes = set()
    for table in ("/proc/net/udp", "/proc/net/udp6"):
        with open(table) as fh:
            inodes |= {line.split()[9] for line in list(fh)[1:]}
    return inodes


def test_the_server_has_no_dds_participant(server: None, tmp_path: Path) -> None:
    from multiprocessing import forkserver

    # A first child: the server has then finished importing (it forks only after its preload).
    node = forkstart.start(MODULE, ["--ros-args", "-p", "nonexistent:=1"], _env(), str(tmp_path / "n.log"))
    node.wait(timeout=60)
    pid = forkserver._forkserver._forkserver_pid  # the server warm_up started
    fds = [os.readlink(f"/proc/{pid}/fd/{fd}") for fd in os.listdir(f"/proc/{pid}/fd")]
    sockets = {f[len("socket:[") : -1] for f in fds if f.startswith("socket:[")}
    assert not sockets & _udp_inodes()  # a participant opens its UDP locators: none here
    assert "/dev/shm/fastrtps" not in Path(f"/proc/{pid}/maps").read_text()  # nor shared-memory ports
    # Its only threads besides the main one are LTTng-UST's listeners (ros_tracetools' library,
    # loaded with rclpy; idle without a session daemon): none of DDS or rclpy.
    comms = [Path(f"/proc/{pid}/task/{t}/comm").read_text().strip() for t in os.listdir(f"/proc/{pid}/task")]
    assert len(comms) <= 3, comms


def test_a_refused_parameter_comes_back_as_exit_code_2_with_its_line(server: None, tmp_path: Path) -> None:
    log = tmp_path / "node.log"
    args = ["--ros-args", "-p", "duration:=1.0", "-p", "no_such_parameter:=3"]
    node = forkstart.start(MODULE, args, _env(), str(log))
    assert node.wait(timeout=60) == 2
    assert node.poll() == 2 and node.returncode == 2
    assert "no_such_parameter" in log.read_text()


@pytest.mark.serial
def test_sigint_stops_a_waiting_node_cleanly(server: None, tmp_path: Path) -> None:
    log = tmp_path / "node.log"
    # Lockstep, and the /clock it waits for never comes (no plant, discovery off).
    node = forkstart.start(MODULE, ["--ros-args", "-p", "duration:=1.0"], _env(), str(log))
    assert node.pid > 0 and node.pid != os.getpid()
    # Its DDS participant's threads exist once its context and node do (the server had none):
    # from then on SIGINT is the node's clean stop. (Polling /proc, not synchronising.)
    deadline = time.monotonic() + 60
    while node.poll() is None and len(os.listdir(f"/proc/{node.pid}/task")) < 2:
        assert time.monotonic() < deadline, "the forked node never created its context"
        time.sleep(0.02)
    assert os.getsid(node.pid) == node.pid  # its own session, as start_new_session gives
    node.send_signal(signal.SIGINT)
    assert node.wait(timeout=60) == 0
    assert "steps computed" in log.read_text()  # the last line, as a Ctrl-C'd ros2 run prints


def test_a_killed_node_reports_the_signal(server: None, tmp_path: Path) -> None:
    node = forkstart.start(MODULE, ["--ros-args", "-p", "duration:=1.0"], _env(), str(tmp_path / "n.log"))
    node.kill()
    assert node.wait(timeout=60) == -signal.SIGKILL
    node.send_signal(signal.SIGINT)  # already gone: nothing happens


def test_type_supports_are_loaded_for_every_imported_message_class() -> None:
    from geometry_msgs.msg import WrenchStamped
    from std_srvs.srv import Trigger

    forkstart.import_type_supports()
    assert type(WrenchStamped)._TYPE_SUPPORT is not None
    assert type(Trigger)._TYPE_SUPPORT is not None


_ORPHAN_SCRIPT = r"""
import ctypes, os, signal, sys
from quad_ros.forkstart import die_with_parent

libc = ctypes.CDLL("libc.so.6", use_errno=True)
libc.prctl(36, 1)  # PR_SET_CHILD_SUBREAPER: an orphan below this process comes back to it
recorded_r, recorded_w = os.pipe()
go_r, go_w = os.pipe()
a = os.fork()
if a == 0:  # A: forks B, waits for B to have read its parent's pid, then dies
    b = os.fork()
    if b == 0:  # B: the node whose parent dies before it asks for the signal
        os.close(go_w)
        parent = os.getppid()
        os.write(recorded_w, b"x")
        os.read(go_r, 1)  # until this harness has reaped A: B has been re-parented by then
        die_with_parent(parent)
        os._exit(0)  # (not reached if the orphan is caught)
    os.read(recorded_r, 1)
    os._exit(0)
os.close(recorded_w)
_, status = os.waitpid(a, 0)
assert os.waitstatus_to_exitcode(status) == 0
os.write(go_w, b"x")
pid, status = os.waitpid(-1, 0)  # B, re-parented to this subreaper
orphan = os.waitstatus_to_exitcode(status)

c = os.fork()
if c == 0:  # C: its parent (this process) is alive: it lives on, with the signal asked for
    die_with_parent(os.getppid())
    os._exit(100 + libc.prctl(2, ctypes.byref(sig := ctypes.c_int())) + sig.value)  # PR_GET_PDEATHSIG
_, status = os.waitpid(c, 0)
print(orphan, os.waitstatus_to_exitcode(status))
"""


def test_a_child_whose_parent_died_before_it_asked_for_the_signal_ends_at_once() -> None:
    """The race PR_SET_PDEATHSIG leaves open: a parent that dies between the fork and the child's
    request sends nothing, and the child would live on as an orphan. Across processes: A forks B and
    dies before B asks; B (re-parented) ends with ORPHANED_EXIT instead of starting. C, whose parent
    lives, goes on with SIGTERM set as its parent-death signal (read back with PR_GET_PDEATHSIG)."""
    import subprocess
    import sys

    out = subprocess.run(
        [sys.executable, "-c", _ORPHAN_SCRIPT], capture_output=True, text=True, timeout=60, check=True
    ).stdout.split()
    assert out == [str(forkstart.ORPHANED_EXIT), str(100 + 0 + signal.SIGTERM)]
