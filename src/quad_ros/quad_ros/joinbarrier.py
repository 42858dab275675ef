"""The launcher's join barrier: its node processes join the ROS graph together, not one by one.

Fast DDS (rmw_fastrtps_cpp, Jazzy) discovers participants that are created together within about
0.1 s, but a participant created after the others have finished their initial announcements
waits seconds until every endpoint of the graph is matched (figures: benchmarks/README.md,
"Start-up"). Node processes that import numpy and the cores finish their imports up to a second
apart, so the launcher
(``quadsim.graph.launch``) holds each one after its imports and before ``rclpy.init`` until all have
arrived, then releases them at once and creates its own context (the recorder's) at that moment.

The protocol is two pipes whose ends the launcher passes to its children and names in the
environment variable :data:`ENV` as ``READY_FD:GO_FD``: a child writes one byte to ``READY_FD``
and then blocks reading ``GO_FD`` until the launcher closes the pipe's write end (EOF wakes every
child at once, and a launcher that dies releases them too). Without the variable (a node started
by hand or by ``ros2 run``) :func:`wait_for_release` returns at once: every node stays a
standalone executable. Pure OS code: no rclpy.
"""

from __future__ import annotations

import os
import select
import time
from collections.abc import Callable

__all__ = ["ENV", "JoinBarrier", "wait_for_release"]

ENV = "QUADSIM_JOIN_BARRIER"
"""``READY_FD:GO_FD``, set by the launcher for its node processes."""


def wait_for_release() -> bool:
    """Report arrival and block until the launcher releases the barrier. Returns False at once
    when no barrier was set (:data:`ENV` absent); True after the release. The variable is removed
    so that a process this one starts does not take part. A malformed value is a ValueError
    naming it (the launcher sets it, a user does not)."""
    value = os.environ.pop(ENV, None)
    if value is None:
        return False
    try:
        ready_fd, go_fd = (int(part) for part in value.split(":"))
    except ValueError:
        raise ValueError(f"{ENV}: expected READY_FD:GO_FD, got {value!r}") from None
    try:
        os.write(ready_fd, b"r")
    except OSError:  # the launcher is gone: nothing to wait for
        return True
    finally:
        os.close(ready_fd)
    try:
        while os.read(go_fd, 1):  # EOF (the launcher closed its end) is the release
            pass
    except OSError:
        pass
    finally:
        os.close(go_fd)
    return True


class JoinBarrier:
    """The launcher's side: make it, pass :attr:`env` and :attr:`pass_fds` to each child it
    starts, call :meth:`started` once they are started, :meth:`wait` for their arrival, then
    :meth:`release` (also on every error path: :meth:`close`, or use it as a context manager)."""

    def __init__(self) -> None:
        self._ready_r, self._ready_w = os.pipe()
        self._go_r, self._go_w = os.pipe()
        self.arrived = 0
        """Children that reported arrival so far."""

    @property
    def env(self) -> dict[str, str]:
        """The environment entry for a child."""
        return {ENV: f"{self._ready_w}:{self._go_r}"}

    @property
    def pass_fds(self) -> tuple[int, int]:
        """The descriptors a child must inherit (``subprocess.Popen(pass_fds=...)``)."""
        return (self._ready_w, self._go_r)

    def started(self) -> None:
        """Close the children's ends in this process (so that EOF can tell their exit)."""
        for fd in (self._ready_w, self._go_r):
            if fd >= 0:
                os.close(fd)
        self._ready_w = self._go_r = -1

    def wait(self, n: int, timeout: float, keep_waiting: Callable[[], bool] = lambda: True) -> bool:
        """Wait until ``n`` children arrived (True), or ``timeout`` s passed, or ``keep_waiting()``
        (asked every 50 ms: a child died, a signal came) is False, or every child has closed its
        end without arriving (False)."""
        deadline = time.monotonic() + timeout
        while self.arrived < n:
            left = deadline - time.monotonic()
            if left <= 0 or not keep_waiting():
                return False
            readable, _, _ = select.select([self._ready_r], [], [], min(left, 0.05))
            if readable:
                data = os.read(self._ready_r, 64)
                if not data:  # every child closed its end: no one else will arrive
                    return False
                self.arrived += len(data)
        return True

    def release(self) -> None:
        """Let every waiting child go (and any that arrives later go at once)."""
        if self._go_w >= 0:
            os.close(self._go_w)
            self._go_w = -1

    def close(self) -> None:
        self.started()
        self.release()
        if self._ready_r >= 0:
            os.close(self._ready_r)
            self._ready_r = -1

    def __enter__(self) -> JoinBarrier:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
