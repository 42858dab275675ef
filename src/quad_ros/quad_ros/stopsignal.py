"""SIGINT and SIGTERM as a stop request, with a handler that a second signal cannot deadlock.

A Python signal handler runs on the main thread between two bytecodes, wherever that thread is,
including inside the handler itself when a second signal comes before the first is handled (a
user presses Ctrl-C twice; a forked node whose fork server dies can get the parent-death signal
more than once). A handler that takes a lock (``threading.Event.set`` takes its condition's
non-reentrant lock) then waits for ever on the lock its own interrupted frame holds, and the
process never exits.

So the handler here takes no lock: it stores the signal number and writes one byte to a
non-blocking pipe (both safe anywhere). A daemon thread reads the pipe and does the rest: it sets
:attr:`StopRequest.event` and calls the callbacks given to :meth:`StopRequest.on_stop`, off the
main thread, where taking a lock only waits for the main thread to let go of it.

Contract: :attr:`StopRequest.signal` is non-zero from the moment the first signal is handled
(read it on any thread); :attr:`StopRequest.event` is set, and the callbacks run once each, very
soon after (the thread's wake-up); further signals change nothing.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
from collections.abc import Callable, Iterable
from typing import Any

__all__ = ["StopRequest"]


class StopRequest:
    """The stop requested by signal, for one process (install once, on the main thread)."""

    def __init__(self) -> None:
        self.signal: int = 0
        """The first stop signal handled (0: none yet)."""
        self.event = threading.Event()
        """Set by the reader thread once a stop signal was handled (``event.wait(t)`` to sleep
        with an early wake-up)."""
        self._callbacks: list[Callable[[], None]] = []
        self._lock = threading.Lock()
        self._write_fd = -1
        self._pid = 0  # the process whose reader thread reads the pipe
        self._woken = -1  # the write end a handler has already written to (-1: none)
        self._old: dict[int, Any] = {}

    @property
    def requested(self) -> bool:
        """True from the first stop signal on (set in the handler itself: no delay)."""
        return self.signal != 0

    def on_stop(self, callback: Callable[[], None]) -> None:
        """Call ``callback()`` on the reader thread once a stop is requested (at once, on this
        thread, if the request has already been passed on)."""
        with self._lock:
            if not self.event.is_set():
                self._callbacks.append(callback)
                return
        callback()

    def install(self, signals: Iterable[int] = (signal.SIGINT, signal.SIGTERM)) -> None:
        """Handle ``signals`` from now on (the main thread only, as for ``signal.signal``); the
        previous handlers are kept for :meth:`restore`. Starts the reader thread (again in a
        child forked after an install: threads do not cross a fork)."""
        if self._write_fd < 0 or self._pid != os.getpid():
            self._pid = os.getpid()
            read_fd, self._write_fd = os.pipe()
            os.set_blocking(self._write_fd, False)
            threading.Thread(target=self._read, args=(read_fd,), name="stop-request", daemon=True).start()
        for sig in signals:
            self._old.setdefault(sig, signal.signal(sig, self._handle))

    def restore(self) -> None:
        """Put back the handlers :meth:`install` replaced and end the reader thread (a process
        that installs and restores many times, the launcher run after run in one test session,
        keeps no thread or pipe from it). A stop already requested stays requested."""
        for sig, old in self._old.items():
            signal.signal(sig, old)
        self._old.clear()
        if self._write_fd >= 0:
            os.close(self._write_fd)  # the reader sees the end of the pipe and returns
            self._write_fd = -1

    def _handle(self, signum: int, frame: object) -> None:
        # No lock and no allocation-heavy work: this may run inside itself. A later signal has
        # nothing to do (the first one's wake-up is on its way) and returns at once, so a burst of
        # signals cannot nest it deep enough to overflow the stack.
        if self._woken == self._write_fd >= 0:
            return
        if self.signal == 0:
            self.signal = signum
        if self._pid != os.getpid():  # a forked child (e.g. before its exec): the pipe's reader
            return  # is the parent's thread, whose stop this is not
        self._woken = self._write_fd  # this pipe's reader is woken by this call: later ones return
        with contextlib.suppress(OSError):  # a full pipe already holds the wake-up; a closed
            os.write(self._write_fd, b"\0")  # one (-1): restored while this was on its way

    def _read(self, read_fd: int) -> None:
        try:
            got = os.read(read_fd, 1)  # a byte: a stop; nothing: restored, the pipe closed
        except OSError:
            got = b""
        finally:
            os.close(read_fd)
        if not got:
            return
        with self._lock:
            self.event.set()
            callbacks, self._callbacks = self._callbacks, []
        for callback in callbacks:
            callback()
