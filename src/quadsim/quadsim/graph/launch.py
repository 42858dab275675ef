"""The launcher: the five nodes of one vehicle, as OS processes or in one process, recorded.

``processes`` (the default of ``quadsim run``): each node in its own OS process
(``python -m <pkg>.<node>`` with ``--ros-args --params-file``), the recorder in the launcher's
own process (so that the launcher sees every message counted as it arrives and closes the bag
itself). ``single``: the five nodes and the recorder on one EventsExecutor in this process.

Both modes:

- **Isolated** by default: a free ROS_DOMAIN_ID (held with a lock file for the run, so that
  parallel runs never share one) and ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``. With
  ``domain_id`` given, that domain and the caller's discovery range are used, so another program
  can join the graph.
- **Parameters** come from the scenario through :func:`quadsim.sim.config.graph_config`, written as
  one params file with a section per node, kept with the node logs (``<name>.log``) and
  ``pids.json`` (process ids) in the log directory.
- **Lockstep** by default: the dynamics node starts time when the other nodes and the recorder
  are up; it ends the run. Then the launcher waits until the recorder holds every message due up
  to the final step, stops the other nodes (SIGINT, then SIGKILL after a grace period), and
  closes the bag. A message missing from the bag fails the run.
- **Failures**: a node that fails (exits with a non-zero code or a signal; code 0 is a node that
  computed its last step) before the dynamics node is done stops the run: the others
  are stopped, the bag is closed, and the result names the node (exit code 1). SIGINT/SIGTERM to
  the launcher does the same (exit code 130). Children get SIGTERM if the launcher itself dies
  (PR_SET_PDEATHSIG; one whose launcher died before it could ask ends at once), so nothing
  survives it.
- **The end** is as short as the start: the nodes and the recorder use the Fast DDS
  profile of :mod:`quad_ros.ddsprofile` (unless ``FASTRTPS_DEFAULT_PROFILES_FILE`` is the
  user's), so a node's wait for acknowledgements at exit takes ~50 ms, not up to 3 s; and when
  ``run_graph`` returns, the node server and the resource tracker it started have been stopped
  and reaped (:func:`quad_ros.forkstart.shutdown`): no process of the run is left, not even a
  zombie. :class:`GraphRun` gives the flight (``wall_time``, first step to last) apart from
  start-up and end.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

from quad_common.controllers import ControllerFault
from quad_common.flatparams import flatten, params_yaml
from quad_ros import ddsprofile
from quad_ros.forkstart import die_with_parent
from quad_ros.stopsignal import StopRequest
from quadsim.graph.nodes import FORK_ENV, FORKED_MODULES, MODULES, warm_up
from quadsim.sim.config import NODE_NAMES, graph_config, topic_decimations
from quadsim.sim.scenario import Scenario

__all__ = ["DomainLease", "GraphRun", "LaunchError", "node_parameters", "run_graph", "write_params_file"]

NAMESPACE = "/quad"
RECORDER_WINDOW = 300
"""Steps the plant may run ahead of the recorder's acknowledgement (flow control, < depth 1000)."""
RECORDER_ACK_EVERY = 50
"""Steps between the recorder's acknowledgements."""
JOIN_TIMEOUT = 20.0
"""Seconds the launcher waits for every node to finish its imports before it lets them join the
graph anyway (quad_ros.joinbarrier)."""
EXIT_DIVERGED = 3
"""Exit code of the dynamics node when the plant left its envelope."""


class LaunchError(RuntimeError):
    """The graph could not be started (no free domain, a node refused its parameters...)."""


# -- ROS domain ---------------------------------------------------------------------------------


class DomainLease:
    """A ROS_DOMAIN_ID held for the life of this object (an exclusive lock file per id).

    ``explicit``: use that id without locking. Otherwise the first id in ``1..101`` (domains
    above 101 collide with Linux's ephemeral ports) whose lock is free is taken.
    """

    LOCK_DIR = Path(tempfile.gettempdir()) / "quadsim-domains"

    def __init__(self, explicit: int | None = None) -> None:
        self._fd: int | None = None
        if explicit is not None:
            if not 0 <= explicit <= 232:
                raise LaunchError(f"--domain-id must lie in 0..232, got {explicit}")
            self.domain_id = explicit
            return
        self.LOCK_DIR.mkdir(parents=True, exist_ok=True)
        start = os.getpid() % 101
        for i in range(101):
            candidate = (start + i) % 101 + 1
            fd = os.open(self.LOCK_DIR / f"{candidate}.lock", os.O_CREAT | os.O_RDWR, 0o666)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                os.close(fd)
                continue
            self._fd = fd
            self.domain_id = candidate
            return
        raise LaunchError("no free ROS domain id in 1..101 (every lock in /tmp/quadsim-domains is held)")

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> DomainLease:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


# -- parameters -----------------------------------------------------------------------------------


def node_parameters(
    scenario: Scenario, *, lockstep: bool = True, timeout: float = 10.0, realtime_factor: float = 1.0
) -> dict[str, dict[str, Any]]:
    """Node name -> its ROS parameters (flat name -> value) for ``scenario``."""
    g = graph_config(scenario)
    common = {
        "use_sim_time": True,
        "dt": g.dt,
        "duration": g.duration,
        "lockstep": lockstep,
        "lockstep_timeout": float(timeout),
        # The launcher stops the nodes once the recorder holds everything: a node that exited at
        # its last step could take unacknowledged messages with it.
        "exit_when_done": False,
        # The launcher's recorder reads every topic: no node publishes before it has matched it.
        "wait_for_recorder": True,
        "position_loop": not g.full,
    }
    out: dict[str, dict[str, Any]] = {}
    for name, cfg in g.by_node().items():
        params = {p.name: p.value for p in flatten(cfg, descriptions=False)}
        params.update(common)
        out[name] = params
    out["dynamics_node"].update(
        start="graph",
        wait_for_nodes=[n for n in out if n != "dynamics_node"] + ["recorder"],
        recorder_window=RECORDER_WINDOW,
        realtime_factor=float(realtime_factor),
    )
    # The dynamics node is the clock: it must not wait for a /clock of its own.
    out["dynamics_node"]["use_sim_time"] = False
    out["dynamics_node"]["exit_when_done"] = True  # its exit code says how the run ended
    return out


def write_params_file(path: Path, params: dict[str, dict[str, Any]], namespace: str = NAMESPACE) -> Path:
    """Write one params file with a section per node (``/<ns>/<node>``)."""
    ns = namespace.rstrip("/")
    text = "".join(params_yaml(f"{ns}/{name}", values) for name, values in params.items())
    path.write_text(text)
    return path


# -- the run ------------------------------------------------------------------------------------


@dataclass
class GraphRun:
    """How a node-graph run went."""

    mode: str
    fault: Exception | None = None
    """The controller fault that stopped a single-mode run (its cause is the user's traceback)."""
    exit_code: int = 0
    """0 completed (or the plant left its envelope: see ``status``), 1 failed, 130 interrupted."""
    status: str = "running"
    """``completed``, ``left the envelope``, ``failed``, ``interrupted``."""
    reason: str = ""
    """Why it failed or stopped (names the node)."""
    final_ns: int = -1
    """Stamp of the last step the plant published, ns."""
    wall_time: float = 0.0
    """The flight: from the first step to the last, s of wall clock. Processes mode: by the
    plant's own clock when it says (its line ``completed at t = T s in W s``), else from the first
    step's arrival at the recorder to the last's (a starved recorder thread can take a short
    flight's steps in one burst). Start-up and the end are :attr:`startup_time` and
    :attr:`end_time`."""
    launched_at: float = 0.0
    """time.monotonic() when :func:`run_graph` was called."""
    started_at: float | None = None
    """time.monotonic() of the first step (its arrival at the recorder; None: time never started)."""
    last_step_at: float | None = None
    """time.monotonic() of the last step (its arrival at the recorder in processes mode)."""
    ended_at: float = 0.0
    """time.monotonic() when the run was over: nodes stopped and reaped, bag complete."""
    counts: dict[str, int] = field(default_factory=dict)
    """Topic -> messages recorded."""
    missing: dict[str, int] = field(default_factory=dict)
    """Topic -> messages due but not in the bag."""
    beyond_end: int = 0
    timeouts: int = 0
    """Lockstep timeouts reported by the nodes."""
    modes: list[tuple[float, str, str]] = field(default_factory=list)
    """Failsafe mode changes of the controllers: (t s, ``position`` | ``attitude``, mode), by time."""
    log_dir: Path | None = None
    foreign: dict[str, dict[str, int]] = field(default_factory=dict)
    """Topic -> reason -> messages the recorder left out of the bag as not the flight's (another
    publisher's: quadsim.graph.recorder)."""
    diagnostics: list[str] = field(default_factory=list)
    """Each distinct ERROR the nodes reported on /diagnostics (printed as it came)."""
    peak_rss_mib: float = 0.0
    """This process's peak resident memory when the bag was closed (the recorder's share of it
    included; what the summary reads afterwards is not), MiB."""
    node_cpu: dict[str, float] = field(default_factory=dict)
    """Processes mode: CPU s of each node process, from its line at exit (a node killed before
    it wrote one is missing). Forked nodes are not this process's children, so
    ``getrusage(RUSAGE_CHILDREN)`` does not see them."""

    @property
    def real_time_factor(self) -> float:
        """Simulated time over :attr:`wall_time`: the flight's pace, start-up and end apart."""
        t = max(self.final_ns, 0) * 1e-9
        return t / self.wall_time if self.wall_time > 0 else math.inf

    @property
    def startup_time(self) -> float:
        """From the call of :func:`run_graph` to the first step, s (0 when time never started)."""
        return self.started_at - self.launched_at if self.started_at is not None else 0.0

    @property
    def end_time(self) -> float:
        """From the last step to the end of the run (the nodes stopped and reaped, every message in
        the bag, the launcher's helpers gone), s; from the launch when time never started."""
        last = self.last_step_at if self.last_step_at is not None else self.launched_at
        return max(0.0, self.ended_at - last)


@contextlib.contextmanager
def _stop_signals() -> Iterator[StopRequest]:
    """SIGINT/SIGTERM to the launcher, for the length of a run: remembered, acted on by the
    monitor loop (:mod:`quad_ros.stopsignal`: the handler takes no lock, so a second Ctrl-C
    inside the first cannot hang it). Handled only on the main thread, where Python allows it."""
    request = StopRequest()
    if threading.current_thread() is threading.main_thread():
        request.install()
    try:
        yield request
    finally:
        request.restore()


def run_graph(
    scenario: Scenario,
    writer: Any,
    *,
    mode: str = "processes",
    domain_id: int | None = None,
    lockstep: bool = True,
    timeout: float = 10.0,
    realtime_factor: float = 1.0,
    progress: Callable[[dict[str, Any]], None] | None = None,
    log_dir: Path | None = None,
    drain_timeout: float = 10.0,
    on_start: Callable[[GraphRun], None] | None = None,
    modules: dict[str, list[str]] | None = None,
    classes: dict[str, Any] | None = None,
    plant: str = "quadsim",
    stall_timeout: float | None = None,
    external: Sequence[str] = (),
    on_params: Callable[[Path, int], None] | None = None,
) -> GraphRun:
    """Fly ``scenario`` through the node graph, recording into ``writer`` (an open BagWriter;
    the caller closes it). ``on_start`` is called once when simulated time has started (the
    recorder saw the first /clock). ``modules`` (processes: node name -> ``python -m`` arguments)
    and ``classes`` (single: node name -> node class) replace the nodes, e.g. by the bare twins of
    benchmarks/bare_graph.py. ``plant`` (quadsim.graph.plants.PLANTS) is the simulator behind the
    ground-truth topics. ``stall_timeout`` (s; default ``max(60, 6 * timeout)``): a graph whose
    simulated time has not moved for that long (not started, or stood still) is stopped and the
    run failed, naming it: a graph never waits for ever. ``external`` names controller nodes
    (``position_ctrl_node``, ``attitude_ctrl_node``) the launcher does not start: nodes of one's own,
    in any language, serve their topics by the lockstep rule (docs/controllers.md), with the
    sections of the params file, whose path and the run's ROS domain go to ``on_params`` once
    written; time starts when
    they have matched. See the module docstring."""
    from quadsim.graph.plants import plant_choice, with_plant

    launched_at = time.monotonic()
    if mode not in ("processes", "single"):
        raise ValueError(f"mode must be processes or single, got {mode!r}")
    if mode == "processes" and modules is None and plant == "quadsim":
        warm_up()  # the node server imports while the parameters and the bag are prepared
    params = node_parameters(scenario, lockstep=lockstep, timeout=timeout, realtime_factor=realtime_factor)
    params = with_plant(params, plant_choice(plant, scenario))
    unknown = [n for n in external if n not in EXTERNAL_NODES or n not in params]
    if unknown:
        raise LaunchError(
            f"--external: {unknown[0]} is not a controller node of this graph "
            f"(choose from {', '.join(n for n in EXTERNAL_NODES if n in params)})"
        )
    for name in params:  # the plant waits for the nodes it starts, and for the topics of the rest
        if "wait_for_nodes" in params[name]:
            params[name]["wait_for_nodes"] = [n for n in params[name]["wait_for_nodes"] if n not in external]
    argv = {n: [MODULES[n]] for n in params if n not in external} | (modules or {})
    decimations = topic_decimations(scenario)
    if not lockstep:
        decimations["clock"] = 1  # free-running, the plant publishes /clock at every step
    step_ns = round(scenario.dt * 1e9)
    final_expected = (scenario.steps - 1) * step_ns
    own_logs = log_dir is None
    logs = Path(log_dir) if log_dir is not None else Path(tempfile.mkdtemp(prefix="quadsim-run-"))
    logs.mkdir(parents=True, exist_ok=True)
    params_file = write_params_file(logs / "params.yaml", params)
    run = GraphRun(mode=mode, log_dir=logs, launched_at=launched_at)
    lease = DomainLease(domain_id)
    saved_env = {
        k: os.environ.get(k) for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", ddsprofile.ENV)
    }
    os.environ["ROS_DOMAIN_ID"] = str(lease.domain_id)
    if domain_id is None:
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    if ddsprofile.applies():  # a user's own profile is theirs to keep
        os.environ[ddsprofile.ENV] = str(ddsprofile.write(logs / "fastdds.xml"))
    if on_params is not None:
        on_params(params_file, lease.domain_id)
    try:
        with _stop_signals() as stop:
            plan = _Plan(
                writer, params_file, decimations, step_ns, final_expected, stop, progress, drain_timeout,
                on_start, lockstep, stall_timeout if stall_timeout is not None else max(60.0, 6.0 * timeout),
            )  # fmt: skip
            plan.position_loop = "position_ctrl_node" in params
            plan.external = tuple(external)
            if mode == "processes":
                _run_processes(run, plan, argv)
            else:
                _run_single(run, plan, classes, plant=next(iter(params)))
    finally:
        if mode == "processes":
            # The node server and the resource tracker (quad_ros.forkstart): stopped and
            # reaped, so that nothing this run started outlives it, not even as a zombie.
            from quad_ros import forkstart

            forkstart.shutdown()
        for key, value in saved_env.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
        lease.release()
        run.ended_at = time.monotonic()
    if own_logs and run.exit_code == 0:
        shutil.rmtree(logs, ignore_errors=True)
        run.log_dir = None
    return run


def _init_context(args: list[str] | None = None) -> Any:
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from quad_ros.rosnode import remember_args

    ctx = rclpy.Context()
    rclpy.init(args=args, context=ctx, signal_handler_options=SignalHandlerOptions.NO)
    remember_args(ctx, args or [])
    return ctx


def _progress_info(recorder: Any, wall0: float | None) -> dict[str, Any]:
    t = max(recorder.clock_ns, 0) * 1e-9
    wall = time.monotonic() - wall0 if wall0 is not None else 0.0
    err = recorder.tracking_error()
    return {"t": t, "rtf": t / wall if wall > 0 else 0.0, "error": err, "max_error": recorder.max_error}


def _finish_recording(run: GraphRun, recorder: Any, final_ns: int) -> None:
    recorder.finish()
    run.final_ns = final_ns
    run.counts = recorder.counts()
    run.missing = recorder.missing(final_ns)
    run.beyond_end = recorder.beyond_end
    run.foreign = {t: dict(by) for t, by in recorder.rejected.items()}


@dataclass
class _Plan:
    """What both modes need to run a graph (built once by :func:`run_graph`)."""

    writer: Any
    params_file: Path
    decimations: dict[str, int]
    step_ns: int
    final_expected: int
    """Stamp of the last step of a completed run, ns."""
    stop: StopRequest
    progress: Callable[[dict[str, Any]], None] | None
    drain_timeout: float
    on_start: Callable[[GraphRun], None] | None
    lockstep: bool
    stall_timeout: float
    """s of wall time without simulated time moving after which the run is failed (stalled)."""
    wall0: float | None = None
    """time.monotonic() when simulated time started."""
    last_progress: float = 0.0
    position_loop: bool = True
    """``position_ctrl_node`` is in the graph (not under a full-level controller)."""
    external: tuple[str, ...] = ()
    """Controller nodes of one's own that the launcher does not start."""
    _clock_seen: int = -1
    _clock_moved: float = field(default_factory=time.monotonic)

    def watch(self, ctx: Any, run: GraphRun) -> Any:
        """The ear on /diagnostics (quadsim.graph.watch): prints the nodes' errors as they come."""
        from quadsim.graph.watch import DiagnosticsWatch

        return DiagnosticsWatch(on_error=run.diagnostics.append, context=ctx)

    def recorder(self, ctx: Any) -> Any:
        from quadsim.graph.recorder import Recorder

        return Recorder(
            self.writer,
            namespace=NAMESPACE,
            decimations=self.decimations,
            step_ns=self.step_ns,
            ack_every=RECORDER_ACK_EVERY,
            free_running=not self.lockstep,
            context=ctx,
        )

    def tick(self, run: GraphRun, recorder: Any) -> None:
        """Once per pass of a monitor loop: note when time started, print progress."""
        if self.wall0 is None and recorder.clock_ns >= 0:
            self.wall0 = recorder.started_at if recorder.started_at is not None else time.monotonic()
            if self.on_start is not None:
                self.on_start(run)
        now = time.monotonic()
        if self.progress is not None and self.wall0 is not None and now - self.last_progress >= 0.5:
            self.last_progress = now
            self.progress(_progress_info(recorder, self.wall0))

    def interrupted(self, run: GraphRun) -> bool:
        """True (and the run marked) when SIGINT/SIGTERM arrived."""
        if not self.stop.event.is_set():
            return False
        run.status, run.exit_code = "interrupted", 130
        run.reason = f"stopped by signal {signal.Signals(self.stop.signal).name}"
        return True

    def bag_failed(self, run: GraphRun, recorder: Any) -> bool:
        """True (and the run marked failed) when the recorder could not write the bag (disk full)."""
        err = getattr(recorder, "write_error", None)
        if err is None:
            return False
        run.status, run.exit_code = "failed", 1
        run.reason = (
            f"{err.strerror} ({err.filename}): the run was stopped; the bag is readable up to its "
            "last complete chunk (quadsim info)"
        )
        return True

    def stalled(self, run: GraphRun, recorder: Any) -> bool:
        """True (and the run marked failed) when simulated time has not moved for
        :attr:`stall_timeout` s: it never started, or it stood still. The nodes' own lockstep
        timeouts act long before; this is the last resort (a node that never received a first
        input has nothing to time out from: a stall otherwise lasts for ever)."""
        now = time.monotonic()
        if recorder.clock_ns != self._clock_seen:
            self._clock_seen, self._clock_moved = recorder.clock_ns, now
            return False
        if now - self._clock_moved < self.stall_timeout:
            return False
        what = (
            "simulated time did not start"
            if recorder.clock_ns < 0
            else f"simulated time stood still at {recorder.clock_ns * 1e-9:.3f} s"
        )
        run.status, run.exit_code = "failed", 1
        run.reason = f"{what} for {self.stall_timeout:g} s: the graph is stalled (see the node logs)"
        if self.external and recorder.clock_ns < 0:
            run.reason = (
                f"no node came to serve {' and '.join(self.external)}'s topics (--external) within "
                f"{self.stall_timeout:g} s: time never started"
            )
        return True

    def drain(self, recorder: Any, final_ns: int, wait: Callable[[], None]) -> None:
        """Wait (calling ``wait`` between looks) until the recorder holds every message due, at
        most ``drain_timeout`` s or until a signal."""
        deadline = time.monotonic() + self.drain_timeout
        while not _drained(recorder, final_ns, self.lockstep) and time.monotonic() < deadline:
            if self.stop.event.is_set():
                break
            wait()

    def verdict(self, run: GraphRun) -> None:
        """Fail a run that ended early or whose bag lacks a message (lockstep only)."""
        if run.exit_code == 0 and run.status == "completed" and run.final_ns != self.final_expected:
            run.status, run.exit_code = "failed", 1
            run.reason = (
                f"the run ended at {run.final_ns * 1e-9:.3f} s, not at {self.final_expected * 1e-9:.3f} s"
            )
        if run.exit_code == 0 and run.missing and self.lockstep:
            run.status, run.exit_code = "failed", 1
            run.reason = f"messages missing from the bag: {run.missing}"


def _run_processes(run: GraphRun, plan: _Plan, argv: dict[str, list[str]]) -> None:
    from quad_common.memory import peak_rss_mib
    from quad_ros.joinbarrier import ENV as JOIN_BARRIER_ENV
    from quad_ros.joinbarrier import JoinBarrier

    recorder = watch = executor = ctx = spinner = None
    stopping: set[str] = set()  # nodes already sent SIGINT
    spinning = threading.Event()
    spinning.set()
    from rclpy.task import Future

    stop_spinning = Future()  # wakes the spin loop even while messages never stop coming
    env = dict(os.environ)
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    env["PYTHONUNBUFFERED"] = "1"
    env.setdefault("OPENBLAS_NUM_THREADS", "1")
    children: dict[str, subprocess.Popen] = {}
    log_files = []
    assert run.log_dir is not None
    plant = next(iter(argv))  # the plant node comes first (quadsim.graph.plants.with_plant)
    barrier = JoinBarrier()  # the nodes and the recorder join the graph together (issue 15)
    env.update(barrier.env)
    ros_args = ["--ros-args", "--params-file", str(plan.params_file), "-r", f"__ns:={NAMESPACE}"]
    fork = _forkable(argv)
    try:
        if fork:
            # Forked together from the pre-imported server, as soon as it has finished importing
            # (a thread waits for it); meanwhile this thread prepares the recorder.
            env.pop(JOIN_BARRIER_ENV, None)  # forked together: no barrier to wait at
            forking = _ForkAll(argv, ros_args, env, run.log_dir, children)
            try:
                _prepare_recorder(plan.writer)
            finally:
                forking.join()  # (raises what the forking raised)
        for name in argv if not fork else ():
            log = open(run.log_dir / f"{name}.log", "wb")  # noqa: SIM115 - closed below
            log_files.append(log)
            children[name] = subprocess.Popen(
                [sys.executable, "-m", *argv[name], *ros_args],
                stdout=log,
                stderr=subprocess.STDOUT,
                env=env,
                start_new_session=True,
                preexec_fn=partial(die_with_parent, os.getpid()),  # (between fork and exec)
                pass_fds=barrier.pass_fds,
            )
        barrier.started()
        (run.log_dir / "pids.json").write_text(
            json.dumps({"launcher": os.getpid(), **{n: p.pid for n, p in children.items()}})
        )
        # The recorder (the launcher's own rclpy context) is made once the nodes are starting: its
        # imports overlap theirs instead of delaying them (issue 15). Every node waits after its
        # imports until all have arrived; then all, and the recorder's context, join the graph at
        # once (Fast DDS discovers a late joiner seconds later: quad_ros.joinbarrier). The
        # plant waits for the recorder (wait_for_nodes) before time starts.
        from quad_ros.rosnode import make_executor, spin_nodes

        if not fork:
            _prepare_recorder(plan.writer)  # (a Popen node is importing its modules meanwhile)

        def all_alive() -> bool:
            return not plan.stop.event.is_set() and all(p.poll() is None for p in children.values())

        if not fork and not barrier.wait(len(children), timeout=JOIN_TIMEOUT, keep_waiting=all_alive):
            _event(run.log_dir, f"join barrier: released with {barrier.arrived} of {len(children)} nodes")
        barrier.release()
        ctx = _init_context()
        recorder = plan.recorder(ctx)
        watch = plan.watch(ctx, run)
        executor = make_executor(context=ctx)
        executor.add_node(recorder)
        executor.add_node(watch)

        def spin() -> None:
            spin_nodes([recorder], executor, lambda: not spinning.is_set(), wake=stop_spinning, period=0.05)

        spinner = threading.Thread(target=spin, name="recorder", daemon=True)
        spinner.start()
        dyn = children[plant]
        while (
            not plan.interrupted(run)
            and not plan.bag_failed(run, recorder)
            and not plan.stalled(run, recorder)
        ):
            if not stopping and plan.lockstep and recorder.complete(plan.final_expected):
                # Every message of the run is in the bag: the other nodes have nothing left to
                # send, so they stop now, while the plant waits for its acknowledgements and
                # exits (its readers leaving end that wait too), not after (issue 24).
                stopping = _interrupt({n: p for n, p in children.items() if n != plant})
                _event(run.log_dir, "every message in the bag: stopping the other nodes")
            code = dyn.poll()
            if code is not None:
                if code == 0:
                    run.status = "completed"
                elif code == EXIT_DIVERGED:
                    run.status = "left the envelope"
                    run.reason = _last_line(run.log_dir / f"{plant}.log", "left the envelope")
                else:
                    run.status, run.exit_code = "failed", 1
                    last = _last_line(run.log_dir / f"{plant}.log")
                    run.reason = f"{plant} exited with code {code}: {last}"
                break
            dead = [
                (n, p.returncode) for n, p in children.items() if n != plant and p.poll() not in (None, 0)
            ]
            if dead:
                name, code = dead[0]
                _event(run.log_dir, f"{name} exited with code {code}: stopping the other nodes")
                run.status, run.exit_code = "failed", 1
                run.reason = (
                    f"{name} exited with code {code} mid-run: "
                    f"{_last_line(run.log_dir / f'{name}.log', containing='error: ')}"
                )
                break
            plan.tick(run, recorder)
            if plan.wall0 is None:  # wake as time starts, for on_start (the "time started" line)
                recorder.time_started.wait(0.05)
            else:
                plan.stop.event.wait(0.05)
        if plan.wall0 is None and recorder.clock_ns >= 0:
            plan.tick(run, recorder)  # a flight so short that the plant ended before the last look
        if run.status in ("completed", "left the envelope"):
            # Up to the plant's last step, not to what the recorder holds when the plant exits:
            # the plant's wait for acknowledgements says the recorder's reader has every
            # message, not that the recorder has taken them yet (it may lag by up to its window).
            last = (
                plan.final_expected
                if run.status == "completed"
                else _last_step(run.log_dir / f"{plant}.log", plan.step_ns)
            )
            plan.drain(recorder, max(last, recorder.clock_ns), lambda: plan.stop.event.wait(0.02))
        # The flight: from the first step's arrival to the last's (not the plant's exit, which
        # follows its wait for acknowledgements).
        run.started_at = plan.wall0
        if plan.wall0 is not None:
            run.last_step_at = recorder.clock_at or plan.wall0
            own = _FLIGHT_RE.findall(_read(run.log_dir / f"{plant}.log"))
            run.wall_time = float(own[-1]) if own else max(0.0, run.last_step_at - plan.wall0)
    finally:
        barrier.close()
        _event(run.log_dir, f"stopping the nodes ({run.status})")
        _stop_children(children, signalled=stopping)
        _event(run.log_dir, "nodes stopped")
        spinning.clear()
        stop_spinning.set_result(True)
        if spinner is not None:
            spinner.join(timeout=5.0)
        for log in log_files:
            log.close()
        run.timeouts = sum(_count_in(run.log_dir / f"{n}.log", "lockstep timeout at step") for n in argv)
        for n in argv:
            cpu = _CPU_RE.findall(_read(run.log_dir / f"{n}.log"))
            if cpu:
                run.node_cpu[n] = float(cpu[-1])
        run.modes = sorted(
            (float(t), loop, mode)
            for node, loop in _LOOP_OF.items()
            for mode, t in _MODE_RE.findall(_read(run.log_dir / f"{node}.log"))
        )
        if recorder is not None:
            _finish_recording(run, recorder, recorder.clock_ns)
        run.peak_rss_mib = peak_rss_mib()
        _event(run.log_dir, f"bag closed: peak RSS {run.peak_rss_mib:.1f} MiB")
        if executor is not None and hasattr(executor, "shutdown"):
            executor.shutdown()
        if recorder is not None:
            recorder.destroy_node()
        if watch is not None:
            watch.destroy_node()
        if ctx is not None:
            ctx.try_shutdown()
    plan.verdict(run)


def _forkable(argv: dict[str, list[str]]) -> bool:
    """Fork the nodes when every one is one of ours without extra arguments (not RotorPy's, not
    a benchmark's twin: those start with ``python -m`` and the join barrier)."""
    if os.environ.get(FORK_ENV, "1") == "0":
        return False
    if not all(len(a) == 1 and a[0] in FORKED_MODULES for a in argv.values()):
        return False
    warm_up()
    from quad_ros import forkstart

    return forkstart.available()


class _ForkAll(threading.Thread):
    """Forks every node from the server (quad_ros.forkstart) in a thread of its own, into
    ``children`` in order; :meth:`join` re-raises what the forking raised."""

    def __init__(
        self, argv: dict[str, list[str]], ros_args: list[str], env: dict[str, str], log_dir: Path,
        children: dict[str, Any],
    ) -> None:  # fmt: skip
        super().__init__(name="fork nodes", daemon=True)
        self._jobs = [(name, a[0], str(log_dir / f"{name}.log")) for name, a in argv.items()]
        self._ros_args, self._env, self._children = ros_args, env, children
        self._error: BaseException | None = None
        self.start()

    def run(self) -> None:
        from quad_ros import forkstart

        try:
            for name, module, log_path in self._jobs:
                self._children[name] = forkstart.start(module, self._ros_args, self._env, log_path)
        except BaseException as exc:  # re-raised in the launcher's thread by join()
            self._error = exc

    def join(self, timeout: float | None = None) -> None:
        super().join(timeout)
        if self._error is not None:
            raise self._error


def _prepare_recorder(writer: Any) -> None:
    """The recorder's imports and what it can do before its context exists
    (quadsim.graph.recorder.prepare)."""
    from quadsim.graph.recorder import prepare
    from quadsim.graph.watch import DiagnosticsWatch  # noqa: F401 - imported before the graph starts

    prepare(writer, NAMESPACE)


def _drained(recorder: Any, final_ns: int, lockstep: bool) -> bool:
    """Lockstep: every message due up to the last step is in. Free-running (where steps may be
    skipped by design): nothing has arrived for 0.5 s."""
    if lockstep:
        return recorder.complete(final_ns)
    return time.monotonic() - recorder.last_arrival > 0.5


def _interrupt(children: dict[str, subprocess.Popen]) -> set[str]:
    """SIGINT every child still running; returns the names of all of ``children``."""
    for p in children.values():
        if p.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                p.send_signal(signal.SIGINT)
    return set(children)


def _stop_children(
    children: dict[str, subprocess.Popen], grace: float = 5.0, signalled: set[str] = frozenset()
) -> None:
    """SIGINT every child still running (but those ``signalled`` already: a second signal could
    reach a node after its own handler is gone); SIGKILL what is left after ``grace`` seconds."""
    _interrupt({n: p for n, p in children.items() if n not in signalled})
    deadline = time.monotonic() + grace
    for p in children.values():
        try:
            p.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                p.kill()
            p.wait()


def _last_line(path: Path, containing: str = "") -> str:
    """The last non-empty line of a log (the last one containing ``containing`` when given and
    found), without the logger's prefix. A forked node opens its own log: one that ended before
    that (e.g. multiprocessing re-running an unguarded ``__main__`` script in it) has none, and
    what it printed went to the fork server's stderr, which is the launcher's."""
    try:
        lines = [ln for ln in path.read_text(errors="replace").splitlines() if ln.strip()]
    except FileNotFoundError:
        return f"(no {path.name}: it ended before opening it; its error, if any, is on this command's stderr)"
    except OSError as exc:
        return f"({path.name} unreadable: {exc.strerror})"
    if containing:
        lines = [ln for ln in lines if containing in ln] or lines
    if not lines:
        return "(no output)"
    line = lines[-1].strip()
    return line.split("]: ", 1)[1] if line.startswith("[") and "]: " in line else line


def _event(log_dir: Path, text: str) -> None:
    """One line in ``launcher.log`` of the run's log directory, with the CLOCK_MONOTONIC time (s,
    the clock every process of the machine shares: a test can compare it with its own)."""
    with (log_dir / "launcher.log").open("a", encoding="utf-8") as fh:
        fh.write(f"{time.monotonic():.6f} {text}\n")


_LOOP_OF = {"position_ctrl_node": "position", "attitude_ctrl_node": "attitude"}
EXTERNAL_NODES = ("position_ctrl_node", "attitude_ctrl_node")
"""The nodes ``--external`` may leave to nodes of one's own."""
_CPU_RE = re.compile(r"steps computed, \d+ lockstep timeouts, ([0-9.]+) s CPU")
"""What GraphNode.report writes at exit."""
_END_RE = re.compile(r"(?:completed|left the envelope) at t = ([0-9.]+) s")
"""The plant's last line of a run (dynamics_node, rotorpy_plant_node): t = the step it had
reached, whose state it did not publish (the last published is one step before)."""


def _last_step(log: Path, step_ns: int) -> int:
    """Stamp of the last step the plant published, ns, from its log; -1 when it does not say."""
    found = _END_RE.findall(_read(log))
    return round(float(found[-1]) * 1e9 / step_ns) * step_ns - step_ns if found else -1


_FLIGHT_RE = re.compile(r"completed at t = [0-9.]+ s in ([0-9.]+) s")
"""What the plant writes at its last step (dynamics_node, rotorpy_plant_node): its flight's wall time."""
_MODE_RE = re.compile(r"failsafe: (\w+) at t = ([0-9.]+) s")
"""What GraphNode.log_mode writes."""


def _read(path: Path) -> str:
    try:
        return path.read_text(errors="replace")
    except OSError:
        return ""


def _count_in(path: Path, needle: str) -> int:
    return _read(path).count(needle)


def _run_single(
    run: GraphRun, plan: _Plan, classes: dict[str, Any] | None, plant: str = "dynamics_node"
) -> None:
    from quad_attitude_ctrl.attitude_ctrl_node import AttitudeCtrlNode
    from quad_common.memory import peak_rss_mib
    from quad_dynamics.dynamics_node import DynamicsNode
    from quad_position_ctrl.position_ctrl_node import PositionCtrlNode
    from quad_reference.reference_node import ReferenceNode
    from quad_ros.rosnode import make_executor
    from quad_sensors.sensors_node import SensorsNode

    ctx = _init_context(["--ros-args", "--params-file", str(plan.params_file)])
    nodes: list[Any] = []
    executor = None
    try:
        recorder = plan.recorder(ctx)
        nodes.append(recorder)
        nodes.append(plan.watch(ctx, run))
        order = (SensorsNode, ReferenceNode, PositionCtrlNode, AttitudeCtrlNode, DynamicsNode)
        if plant == "rotorpy_plant_node":
            from quad_rotorpy.rotorpy_plant_node import RotorPyPlantNode

            order = (*order[:-1], RotorPyPlantNode)
        if classes is not None:
            order = tuple(classes[n] for n in NODE_NAMES[1:] + NODE_NAMES[:1])
        by_name = dict(zip(NODE_NAMES[1:] + NODE_NAMES[:1], order, strict=True))
        if not plan.position_loop:  # a full-level controller flies in the attitude loop's place
            by_name.pop("position_ctrl_node")
        for name in plan.external:  # nodes of one's own, started by the user
            by_name.pop(name, None)
        order = tuple(by_name.values())
        try:
            for cls in order:
                nodes.append(cls(context=ctx))
                nodes[-1].reject_unknown_parameters()
        except ValueError as exc:
            raise LaunchError(f"a node refused its parameters: {exc}") from None
        dyn = nodes[-1]
        executor = make_executor(context=ctx)
        for node in nodes:
            executor.add_node(node)
        try:
            while (
                not dyn.done
                and ctx.ok()
                and not plan.interrupted(run)
                and not plan.bag_failed(run, recorder)
                and not plan.stalled(run, recorder)
            ):
                executor.spin_once(timeout_sec=0.05)
                plan.tick(run, recorder)
        except ControllerFault as exc:  # the run stops; the bag keeps what was recorded
            run.status, run.exit_code, run.reason = "failed", 1, str(exc)
            run.fault = exc
        run.started_at = plan.wall0
        if plan.wall0 is not None:
            run.last_step_at = time.monotonic()
            run.wall_time = run.last_step_at - plan.wall0
        # The plant's last published step, not the recorder's newest: in one executor the
        # recorder may not have been served the last messages yet when the plant finishes.
        final_ns = max(recorder.clock_ns, dyn.last_published_ns)
        if dyn.done:
            run.status = "completed" if dyn.exit_code == 0 else "left the envelope"
            if dyn.exit_code:
                k = dyn.core.k if hasattr(dyn, "core") else dyn.plant.k
                run.reason = f"{dyn.status.value} at t = {k * dyn.dt:.3f} s"
            plan.drain(recorder, final_ns, lambda: executor.spin_once(timeout_sec=0.02))
        run.timeouts = sum(getattr(n, "timeouts", 0) for n in nodes)
        run.modes = sorted(
            (round(ns * 1e-9, 3), _LOOP_OF[n.get_name()], mode)
            for n in nodes
            if n.get_name() in _LOOP_OF
            for ns, mode in getattr(n, "mode_changes", ())
        )
        _finish_recording(run, recorder, final_ns)
        run.peak_rss_mib = peak_rss_mib()
    finally:
        for node in nodes:
            node.destroy_node()
        if executor is not None and hasattr(executor, "shutdown"):
            executor.shutdown()
        ctx.try_shutdown()
    plan.verdict(run)
