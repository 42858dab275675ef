"""Node processes forked from a server that has already imported them (the launcher's "zygote").

Each node process spends most of its start-up importing: rclpy, numpy, the message packages and the
cores, five times over (figures: benchmarks/README.md, "Start-up"). Here one server process
(multiprocessing's ``forkserver``, started early by :func:`warm_up` so that its imports overlap the
launcher's own work) imports the node modules once, and the C type support of their messages and
services (:func:`import_type_supports`); each node is then a ``fork`` of it that only builds its
node. The server imports, but never initialises, rclpy: no context and no DDS participant exist
before the fork (numpy's OpenBLAS is held to one thread, :data:`_SERVER_ENV`; the only other
threads are LTTng-UST's listeners, which ros_tracetools' library starts when rclpy loads and which
idle without a tracing session daemon: a forked child has none, so to trace the nodes with
ros2_tracing, start them with ``QUADSIM_FORK=0``), so each child creates its own context afresh,
exactly as ``python -m <module>`` does. The node modules are unchanged: each stays a standalone
executable (``ros2 run``); this is only how the launcher starts them.

:func:`start` returns a :class:`ForkedNode`, which the launcher handles like a
``subprocess.Popen`` (``pid``, ``poll``, ``wait``, ``send_signal``, ``kill``, ``returncode``; the
exit status is relayed by the server, negative for a signal). Each child: its own session, its
output in its log file, the given environment, SIGTERM when its parent dies (the server exits
when the launcher does, so a launcher killed outright takes its nodes with it).
"""

from __future__ import annotations

import contextlib
import ctypes
import importlib
import multiprocessing
import os
import signal
import subprocess
import sys
from collections.abc import Mapping, Sequence
from multiprocessing import forkserver

__all__ = ["ORPHANED_EXIT", "ForkedNode", "available", "die_with_parent", "shutdown", "start", "warm_up"]

_SERVER_ENV = {"OPENBLAS_NUM_THREADS": "1"}
"""Set while the server starts (it keeps the environment it started with)."""
_ctx: multiprocessing.context.BaseContext | None = None
_own_tracker = False
"""Whether :func:`warm_up` started multiprocessing's resource tracker (the server needs one):
then :func:`shutdown` stops it too; one that was running before is someone else's."""
STOP_TIMEOUT = 5.0
"""s :func:`shutdown` waits for each helper to exit before it kills it."""


def available() -> bool:
    """Whether nodes can be forked here (POSIX with ``fork``; Linux for the parent-death signal)."""
    return sys.platform.startswith("linux") and "forkserver" in multiprocessing.get_all_start_methods()


def import_type_supports() -> int:
    """Load the C type support of every ROS message and service class imported so far (the
    rosidl classes of each ``<package>.msg`` / ``<package>.srv`` module in ``sys.modules``); a
    node otherwise loads them while it creates its endpoints and services (0.08 s of CPU per
    node). Returns how many classes were loaded; one that fails is left to load in the child."""
    n = 0
    for name, module in list(sys.modules.items()):
        if module is None or not name.endswith((".msg", ".srv")):
            continue
        for value in list(vars(module).values()):
            load = getattr(type(value), "__import_type_support__", None) if isinstance(value, type) else None
            if load is not None:
                with contextlib.suppress(Exception):
                    load()
                    n += 1
    return n


def warm_up(modules: Sequence[str]) -> None:
    """Start the server now, importing ``modules`` (it imports them while the caller goes on;
    the first :func:`start` waits for it). Later calls reuse the running server; a server whose
    preload differs is not restarted (a module it lacks is imported by the child itself)."""
    global _ctx, _own_tracker
    if _ctx is not None:
        return
    from multiprocessing import resource_tracker

    _own_tracker = getattr(resource_tracker._resource_tracker, "_pid", None) is None
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload([*modules, "quad_ros.forkstart_warm"])
    saved = {k: os.environ.get(k) for k in _SERVER_ENV}
    os.environ.update(_SERVER_ENV)
    try:
        forkserver.ensure_running()
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
    _ctx = ctx


def shutdown(timeout: float = STOP_TIMEOUT) -> list[int]:
    """Stop the server and, if :func:`warm_up` started it, multiprocessing's resource tracker,
    and reap both: the caller leaves no process behind, not even a zombie (under an init that
    does not reap orphans, a helper that outlives its parent stays a zombie for ever). Call it
    once every node forked from the server has ended (the server reaps its own children, the
    nodes; one still alive gets SIGTERM from the server's death). A helper that has not exited
    ``timeout`` s after being asked is killed. Returns the pids reaped. A later :func:`warm_up`
    starts a fresh server. Nothing to do when none was started."""
    global _ctx, _own_tracker
    from multiprocessing import resource_tracker, util

    reaped = []
    server = forkserver._forkserver
    pid, alive = server._forkserver_pid, server._forkserver_alive_fd
    if pid is not None:
        if alive is not None:
            with contextlib.suppress(OSError):
                os.close(alive)  # EOF on its "alive" pipe: the server leaves its loop
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGTERM)  # and at once if it is still importing its preload
        _reap(pid, timeout)
        reaped.append(pid)
        address = server._forkserver_address
        if address and not util.is_abstract_socket_namespace(address):
            with contextlib.suppress(OSError):
                os.unlink(address)
        server._forkserver_pid = server._forkserver_alive_fd = server._forkserver_address = None
    tracker = resource_tracker._resource_tracker
    if _own_tracker and getattr(tracker, "_pid", None) is not None:
        # It exits at EOF on its pipe, once every holder (this process, the server, the nodes
        # forked from it) has closed it.
        with contextlib.suppress(OSError):
            os.close(tracker._fd)
        _reap(tracker._pid, timeout)
        reaped.append(tracker._pid)
        tracker._fd = tracker._pid = None
    _ctx, _own_tracker = None, False
    return reaped


def _reap(pid: int, timeout: float) -> None:
    """Wait (at most ``timeout`` s, on a pidfd: no polling) for child ``pid`` to exit, SIGKILL it
    if it has not, and reap it."""
    import select

    try:
        fd = os.pidfd_open(pid)
    except (OSError, AttributeError):  # already reaped, or no pidfd here: waitpid below
        fd = None
    if fd is not None:
        try:
            if not select.select([fd], [], [], timeout)[0]:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(pid, signal.SIGKILL)
        finally:
            os.close(fd)
    with contextlib.suppress(ChildProcessError):
        os.waitpid(pid, 0)


ORPHANED_EXIT = 128 + signal.SIGTERM
"""The exit status of a child whose parent had died before it could ask for the signal (what a
shell reports for a process ended by SIGTERM)."""


def die_with_parent(parent: int) -> None:
    """Have the kernel send this process SIGTERM when its parent dies (``PR_SET_PDEATHSIG``; Linux).

    Called in a child just after the fork; ``parent`` is the pid that forked it, read before the
    fork. A parent that died before the request was made sends nothing, and the child would live
    on as an orphan (a node with no first input waits for ever): so, once the request is made, a
    child that is no longer ``parent``'s (it has been re-parented) ends at once with
    :data:`ORPHANED_EXIT`, before it has built anything. (``os._exit``: this also runs as a
    ``preexec_fn``, between fork and exec, where the parent's Python signal handlers still stand.)
    """
    with contextlib.suppress(Exception):
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    if os.getppid() != parent:
        os._exit(ORPHANED_EXIT)


def _child(module: str, args: list[str], env: dict[str, str], log_path: str, server: int | None) -> None:
    """The forked child: become what ``python -m module args`` would be, and run its main().
    ``server``: the server's pid (the child's parent), when known."""
    os.setsid()
    die_with_parent(server if server is not None else os.getppid())
    # multiprocessing hands each child the write end of the pipe whose EOF tells the server that
    # its client (the launcher) is gone, so the server outlives the launcher while any child
    # lives; and the child dies only with the server (the parent-death signal). Close it: the
    # launcher is then the only holder, and its death ends the server and so the nodes.
    alive = getattr(forkserver._forkserver, "_forkserver_alive_fd", None)
    if isinstance(alive, int):
        with contextlib.suppress(OSError):
            os.close(alive)
        forkserver._forkserver._forkserver_alive_fd = None
    fd = os.open(log_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    os.dup2(fd, 1)
    os.dup2(fd, 2)
    os.close(fd)
    sys.stdout = open(1, "w", buffering=1, closefd=False)  # noqa: SIM115 - the process's own
    sys.stderr = open(2, "w", buffering=1, closefd=False)  # noqa: SIM115
    os.environ.clear()
    os.environ.update(env)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.default_int_handler if sig == signal.SIGINT else signal.SIG_DFL)
    sys.argv = [module, *args]
    main = importlib.import_module(module).main
    code = main(sys.argv)
    sys.stdout.flush()
    sys.stderr.flush()
    sys.exit(code if isinstance(code, int) else 0)


class ForkedNode:
    """A node forked by the server, with the part of ``subprocess.Popen``'s interface the
    launcher uses."""

    def __init__(self, module: str, args: Sequence[str], env: Mapping[str, str], log_path: str) -> None:
        assert _ctx is not None, "warm_up() first"
        self.args = [module, *args]
        server = getattr(forkserver._forkserver, "_forkserver_pid", None)  # the children's parent
        self._proc = _ctx.Process(
            target=_child,
            args=(module, list(args), dict(env), str(log_path), server if isinstance(server, int) else None),
            name=module,
            daemon=True,
        )
        self._proc.start()
        self.pid: int = self._proc.pid  # type: ignore[assignment]
        self.returncode: int | None = None

    def poll(self) -> int | None:
        if self.returncode is None and not self._proc.is_alive():
            self.returncode = self._proc.exitcode
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        self._proc.join(timeout)
        if self.poll() is None:
            raise subprocess.TimeoutExpired(self.args, timeout or 0.0)
        return self.returncode  # type: ignore[return-value]

    def send_signal(self, sig: int) -> None:
        if self.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.kill(self.pid, sig)

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)


def start(module: str, args: Sequence[str], env: Mapping[str, str], log_path: str) -> ForkedNode:
    """Fork ``module``'s node (its ``main(argv)``) with ``args``, ``env``, output to ``log_path``."""
    return ForkedNode(module, args, env, log_path)
