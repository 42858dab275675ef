"""quad_ros.stopsignal: the stop request's handler takes no lock, so a signal that arrives
while the main thread holds a lock the handler would need (the case of a second signal inside
the first handler's ``Event.set``) cannot deadlock it. Each case runs in a child process, so its
signal handlers are its own and a deadlock shows as a timeout, not a hung test run."""

from __future__ import annotations

import subprocess
import sys

import pytest


def _run(code: str) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-c", code]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=30, check=False)


def test_a_signal_while_the_main_thread_holds_the_events_lock_is_noted_at_once() -> None:
    # The main thread holds the event's condition lock, as the first handler's Event.set does
    # when a second signal interrupts it. A handler calling Event.set would wait on it for ever.
    r = _run(
        """
import os, signal
from quad_ros.stopsignal import StopRequest
req = StopRequest()
req.install()
with req.event._cond:
    os.kill(os.getpid(), signal.SIGTERM)
    os.kill(os.getpid(), signal.SIGINT)
    assert req.requested and req.signal == signal.SIGTERM, req.signal
    assert not req.event.is_set()  # the reader thread waits for the lock, not the handler
assert req.event.wait(10)
print("ok")
"""
    )
    assert r.returncode == 0 and r.stdout.strip() == "ok", (r.returncode, r.stdout, r.stderr)


def test_callbacks_run_once_off_the_main_thread_and_late_ones_at_once() -> None:
    r = _run(
        """
import os, signal, threading
from quad_ros.stopsignal import StopRequest
req = StopRequest()
calls = []
req.on_stop(lambda: calls.append(threading.current_thread().name))
req.install()
for _ in range(50):
    os.kill(os.getpid(), signal.SIGINT)
assert req.event.wait(10)
late = []
req.on_stop(lambda: late.append(threading.current_thread().name))
assert calls == ["stop-request"], calls
assert late == ["MainThread"], late
req.restore()
assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
print("ok")
"""
    )
    assert r.returncode == 0 and r.stdout.strip() == "ok", (r.returncode, r.stdout, r.stderr)


def test_no_signal_no_request() -> None:
    from quad_ros.stopsignal import StopRequest

    req = StopRequest()
    assert not req.requested and req.signal == 0 and not req.event.is_set()


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_the_first_signal_is_the_one_named(sig: str) -> None:
    r = _run(
        f"""
import os, signal
from quad_ros.stopsignal import StopRequest
req = StopRequest()
req.install()
os.kill(os.getpid(), signal.{sig})
os.kill(os.getpid(), signal.SIGTERM if signal.{sig} == signal.SIGINT else signal.SIGINT)
assert req.event.wait(10)
print(signal.Signals(req.signal).name)
"""
    )
    assert r.returncode == 0 and r.stdout.strip() == sig, (r.returncode, r.stdout, r.stderr)


def test_restore_ends_the_reader_and_keeps_nothing_open() -> None:
    # The launcher installs and restores once per run; a test session runs it hundreds of times.
    r = _run(
        """
import os, signal, threading
from quad_ros.stopsignal import StopRequest
def fds():
    return len(os.listdir("/proc/self/fd"))
before = fds()
for _ in range(200):
    req = StopRequest()
    req.install()
    req.restore()
for t in threading.enumerate():
    if t.name == "stop-request":
        t.join(10)
assert [t.name for t in threading.enumerate()] == ["MainThread"], threading.enumerate()
assert fds() == before, (before, fds())
assert not req.event.is_set() and not req.requested  # an end of pipe is not a stop
assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL
print("ok")
"""
    )
    assert r.returncode == 0 and r.stdout.strip() == "ok", (r.returncode, r.stdout, r.stderr)


def test_a_signal_to_a_forked_child_is_not_the_parents_stop() -> None:
    # A child forked after the install (a Popen child before its exec, os.fork) inherits the
    # handler and the pipe, but not the reader thread: its signal must not wake the parent's.
    r = _run(
        """
import os, signal
from quad_ros.stopsignal import StopRequest
req = StopRequest()
req.install()
pid = os.fork()
if pid == 0:
    os.kill(os.getpid(), signal.SIGTERM)
    ok = req.requested and not req.event.wait(1.0)  # noted here; no reader in this process
    req.install()  # a child that installs again gets a reader of its own
    os.kill(os.getpid(), signal.SIGINT)
    os._exit(0 if ok and req.event.wait(10) else 1)
_, status = os.waitpid(pid, 0)
assert os.waitstatus_to_exitcode(status) == 0, status
assert not req.event.wait(1.0) and not req.requested
print("ok")
"""
    )
    assert r.returncode == 0 and r.stdout.strip() == "ok", (r.returncode, r.stdout, r.stderr)
