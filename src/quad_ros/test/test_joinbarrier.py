"""The launcher's join barrier across processes (quad_ros.joinbarrier).

Children are real processes started as the launcher starts its nodes (``pass_fds``, the variable
in the environment). No sleeps: each child reports what it did on its stdout, and the order is
forced by the pipes themselves (a child cannot print "released" before the parent released it).
"""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from quad_ros.joinbarrier import ENV, JoinBarrier, wait_for_release

CHILD = r"""
import os, sys
from quad_ros.joinbarrier import ENV, wait_for_release
print("arrived", flush=True)
took_part = wait_for_release()
print("released" if took_part else "no barrier", ENV in os.environ, flush=True)
sys.stdin.read()  # stay until the parent closes stdin
"""


def _start(barrier: JoinBarrier | None, code: str = CHILD) -> subprocess.Popen:
    env = dict(os.environ)
    env.pop(ENV, None)
    kw = {}
    if barrier is not None:
        env.update(barrier.env)
        kw["pass_fds"] = barrier.pass_fds
    return subprocess.Popen(
        [sys.executable, "-c", code], env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, **kw
    )


def _finish(procs: list[subprocess.Popen]) -> None:
    for p in procs:
        if p.stdin is not None:
            p.stdin.close()
        p.wait(timeout=30)


def test_without_the_variable_a_node_goes_on_at_once(monkeypatch):
    monkeypatch.delenv(ENV, raising=False)
    assert wait_for_release() is False


def test_a_malformed_variable_is_named(monkeypatch):
    monkeypatch.setenv(ENV, "seven")
    with pytest.raises(ValueError, match=ENV):
        wait_for_release()


def test_children_wait_for_each_other_and_are_released_together():
    with JoinBarrier() as barrier:
        procs = [_start(barrier) for _ in range(3)]
        barrier.started()
        try:
            for p in procs:
                assert p.stdout.readline().strip() == "arrived"
            assert barrier.wait(3, timeout=60)
            assert barrier.arrived == 3
            # Every child has arrived and none can pass before the release: each blocks in read().
            barrier.release()
            for p in procs:
                # released, and the variable is gone (a process the node starts takes no part)
                assert p.stdout.readline().split() == ["released", "False"]
        finally:
            barrier.close()
            _finish(procs)


def test_a_child_that_dies_before_arriving_ends_the_wait():
    with JoinBarrier() as barrier:
        ok = _start(barrier)
        dead = _start(barrier, "import sys; sys.exit(1)")
        barrier.started()
        try:
            assert ok.stdout.readline().strip() == "arrived"
            assert dead.wait(timeout=30) == 1
            # The wait is given up as soon as the launcher's check says a child died...
            assert not barrier.wait(2, timeout=60, keep_waiting=lambda: dead.poll() is None)
            assert barrier.arrived <= 1
            barrier.release()
            assert ok.stdout.readline().split() == ["released", "False"]
        finally:
            barrier.close()
            _finish([ok, dead])


def test_all_ends_closed_without_arrival_ends_the_wait():
    with JoinBarrier() as barrier:
        dead = _start(barrier, "import sys; sys.exit(3)")
        barrier.started()
        assert dead.wait(timeout=30) == 3
        # ...and without any check, when every child's end is closed (EOF): nobody else can come.
        assert not barrier.wait(1, timeout=60)


def test_a_timeout_ends_the_wait():
    with JoinBarrier() as barrier:
        barrier.started()  # no child at all: the children's ends are closed, so EOF at once
        assert not barrier.wait(1, timeout=0.0)


def test_a_launcher_that_dies_releases_its_children():
    barrier = JoinBarrier()
    child = _start(barrier)
    barrier.started()
    try:
        assert child.stdout.readline().strip() == "arrived"
        barrier.close()  # what the kernel does to the launcher's descriptors when it dies
        assert child.stdout.readline().split() == ["released", "False"]
    finally:
        _finish([child])
