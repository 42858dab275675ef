"""Recorder figures (issue 7): zero-loss throughput, bag bytes per simulated second, memory.

    .venv/bin/python benchmarks/run_recorder.py [--quick] [--repeat 3] [--json out/bench-recorder.json]

1. **Throughput**: ``paper-sim-feasible`` is flown direct into a source bag (17 contract topics),
   which is played with the project's player (:func:`quadsim.graph.player.play`, what ``quadsim play``
   runs; the bag's contract QoS: reliable, keep last 1000, transient local) into the standalone
   recorder (``python -m quadsim.graph.recorder``, its own process) at rates 1, 2, 4 ... until one loses a
   message, then bisected. A play loses nothing when every topic of the recorded bag holds exactly
   the source's stamps and the same bytes (CRC-32 sum per topic). The figure is the highest
   zero-loss rate as source messages / wall time of the play (first to last message published).
   When no play of the player made the recorder lose (the player could not publish faster), the
   figure is only a lower bound: then the source bag is also published by :func:`_raw_publish` (all
   messages loaded first, the CDR bytes published raw, paced per 1 ms batch) to find the
   recorder's own limit. Also reported: the recorder's CPU time per message (load-independent) and
   when it finished ("recorder idle at": source messages / wall s from the first publish to its
   last busy 0.2 s). The player's ``--wait-for-subscribers`` sees only the publisher's side of a
   match; a fast start then probably loses messages to a reader that matches a moment later (seen
   at x8: a loss in the first 0.3 s of the bag while the recorder was idle): the raw publisher
   waits 0.5 s more.
   The DDS histories (1000 per topic on each side) absorb a lag of up to 2000 messages per topic:
   10 % of a 1 kHz topic of the 20 s bag, so a zero-loss rate may exceed the sustained one by that.
2. **Bag size**: ``.mcap`` bytes and messages per simulated second of ``paper-sim`` (the printed
   study, 8.3 s flown before it leaves its envelope) and ``paper-sim-feasible`` (20 s), direct.
3. **Memory**: peak resident memory of the recorder process (its VmHWM, sampled and as it exits,
   which also covers closing the bag; VmRSS sampled) recording a 20 s and a 200 s flight,
   played at half the lowest of the best zero-loss speed factors (at least x1; once more at half
   that if the machine's load made it lose); the figure judged is the growth.

Every run of processes uses its own ROS domain (:class:`quadsim.graph.launch.DomainLease`) with
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``; the recorder runs in its own process group and is
always stopped (SIGINT, then SIGKILL).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))  # `benchmarks.figures` importable when run as a script

from benchmarks.figures import Figure, emit  # noqa: E402
from quad_common.memory import status_kib  # noqa: E402
from quad_ros.forkstart import die_with_parent  # noqa: E402
from quadsim.bags.reader import BagReader  # noqa: E402
from quadsim.graph.launch import DomainLease  # noqa: E402
from quadsim.graph.player import PlayOptions, play  # noqa: E402
from quadsim.sim.flight import fly  # noqa: E402
from quadsim.sim.record import BagSink  # noqa: E402
from quadsim.sim.scenario import load_scenario  # noqa: E402

__all__ = ["main", "measure"]


# -- bags -------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class BagDigest:
    """What a bag holds per topic: sorted stamps (ns) and the sum of the messages' CRC-32."""

    stamps: dict[str, np.ndarray]
    crc: dict[str, int]

    @property
    def messages(self) -> int:
        return sum(len(s) for s in self.stamps.values())


def digest(path: Path) -> BagDigest:
    """Read the bag at ``path`` once: per topic its stamps and content checksum."""
    stamps: dict[str, list[int]] = {}
    crc: dict[str, int] = {}
    with BagReader(path) as reader:
        for t in reader.topics():
            stamps[t.name], crc[t.name] = [], 0
        for topic, _type, stamp, data in reader.messages():
            stamps[topic].append(stamp)
            crc[topic] += zlib.crc32(data)
    return BagDigest({k: np.sort(np.asarray(v, dtype=np.int64)) for k, v in stamps.items()}, crc)


@dataclass
class Loss:
    """Recorded bag against its source, per topic."""

    missing: dict[str, int] = field(default_factory=dict)
    """Topic -> source messages (by stamp) not in the recording."""
    extra: dict[str, int] = field(default_factory=dict)
    """Topic -> recorded messages not in the source."""
    corrupt: list[str] = field(default_factory=list)
    """Topics with every stamp present but other bytes."""
    where: dict[str, tuple[float, float]] = field(default_factory=dict)
    """Topic -> stamps of the first and the last missing message, s."""

    @property
    def lost(self) -> int:
        return sum(self.missing.values())

    @property
    def none(self) -> bool:
        return not (self.missing or self.extra or self.corrupt)

    def __str__(self) -> str:
        if self.none:
            return "no loss"
        parts = [
            f"{k} -{v} ({self.where[k][0]:.3f}-{self.where[k][1]:.3f} s)" for k, v in self.missing.items()
        ] + [f"{k} +{v}" for k, v in self.extra.items()]
        parts += [f"{k} bytes differ" for k in self.corrupt]
        return ", ".join(parts)


def compare(source: BagDigest, recorded: BagDigest) -> Loss:
    """Per-topic loss of ``recorded`` against ``source`` (by stamp, then by content)."""
    loss = Loss()
    for topic, src in source.stamps.items():
        rec = recorded.stamps.get(topic, np.empty(0, dtype=np.int64))
        found = np.isin(src, rec)
        missing = int(len(src) - found.sum())
        extra = int(len(rec) - (len(src) - missing))
        if missing:
            loss.missing[topic] = missing
            gone = src[~found]
            loss.where[topic] = (float(gone[0]) * 1e-9, float(gone[-1]) * 1e-9)
        if extra > 0:
            loss.extra[topic] = extra
        if not missing and extra == 0 and recorded.crc.get(topic) != source.crc[topic]:
            loss.corrupt.append(topic)
    for topic, rec in recorded.stamps.items():
        if topic not in source.stamps and len(rec):
            loss.extra[topic] = len(rec)
    return loss


def fly_bag(name: str, path: Path, duration: float | None = None) -> tuple[float, int]:
    """Fly ``name`` direct into a bag at ``path``: (simulated s, messages)."""
    sc = load_scenario(name, duration=duration)
    with BagSink(path, sc) as sink:
        r = fly(sc, sink=sink)
    return r.end_time, sum(sink.counts.values())


def mcap_bytes(path: Path) -> int:
    return sum(f.stat().st_size for f in path.glob("*.mcap"))


# -- the recorder process ---------------------------------------------------------------------------


def _ros_env(domain_id: int) -> dict[str, str]:
    env = dict(os.environ)
    env.update(ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    env.setdefault("AMENT_PREFIX_PATH", sys.prefix)
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    return env


def _cpu_s(pid: int) -> float | None:
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return None


_LAUNCH = """
import atexit, runpy, sys
out = sys.argv.pop(1)
from quad_common.memory import status_kib
def report():
    hwm = status_kib("VmHWM")
    with open(out, "w") as f:
        f.write("" if hwm is None else str(hwm))
atexit.register(report)
runpy.run_module("quadsim.graph.recorder", run_name="__main__", alter_sys=True)
"""
"""``python -m quadsim.graph.recorder`` as it is, plus its own VmHWM written to ``argv[1]`` at exit (after
the bag is closed). getrusage's ru_maxrss of a child cannot serve: Linux keeps the largest of every
image the child had, the fork of this (bigger) process before exec included."""

_HANDMADE = f"""
import sys
sys.path.insert(0, {str(HERE.parent)!r})
import quadsim.bags.writer
from benchmarks.handmade_bag import HandmadeBagWriter
quadsim.bags.writer.BagWriter = HandmadeBagWriter
"""
"""Prepended to :data:`_LAUNCH` for ``writer="handmade"``: the recorder then writes through
``benchmarks/handmade_bag.py`` (the record writer before mcap's), for ``bag_writer.py``."""


class RecorderProcess:
    """``python -m quadsim.graph.recorder`` (its ``main`` run as ``__main__``, see :data:`_LAUNCH`) writing
    ``bag``, in its own process group, with its resident memory sampled every ``sample_s`` (VmRSS, and
    VmHWM as last seen, from the moment it runs the recorder: not the fork of this process before it)
    and its VmHWM at exit."""

    def __init__(
        self, bag: Path, domain_id: int, log: Path, sample_s: float = 0.05, writer: str = "mcap"
    ) -> None:
        self.bag = bag
        self._log = open(log, "wb")  # noqa: SIM115 (closed in stop())
        self._hwm_file = log.with_suffix(".hwm")
        launch = (_HANDMADE if writer == "handmade" else "") + _LAUNCH
        self.proc = subprocess.Popen(
            [sys.executable, "-c", launch, str(self._hwm_file), "--ros-args", "-p", f"bag:={bag}"],
            env=_ros_env(domain_id),
            stdout=self._log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            preexec_fn=partial(die_with_parent, os.getpid()),  # SIGTERM when this process dies
        )
        self.rss_kib: list[tuple[float, int]] = []
        """(monotonic s, VmRSS KiB) samples."""
        self.hwm_kib = 0
        self.cpu_s: list[tuple[float, float]] = []
        """(monotonic s, user + system CPU s) samples."""
        self.exit_hwm_kib = 0
        """VmHWM of the recorder as it exited (KiB): its peak, closing the bag included."""
        self.returncode: int | None = None
        self._done = threading.Event()
        self._sample_s = sample_s
        self._sampler = threading.Thread(target=self._sample, daemon=True)
        self._sampler.start()

    def _sample(self) -> None:
        pid = self.proc.pid
        while not self._done.is_set():  # until the child runs the recorder (exec'd)
            try:
                if b"quadsim.graph.recorder" in Path(f"/proc/{pid}/cmdline").read_bytes():
                    break
            except OSError:
                return
            self._done.wait(0.002)
        while not self._done.is_set():
            now = time.monotonic()
            rss = status_kib("VmRSS", pid)
            hwm = status_kib("VmHWM", pid)
            cpu = _cpu_s(pid)
            if rss is not None:
                self.rss_kib.append((now, rss))
            if hwm is not None:
                self.hwm_kib = max(self.hwm_kib, hwm)
            if cpu is not None:
                self.cpu_s.append((now, cpu))
            self._done.wait(self._sample_s)

    def alive(self) -> bool:
        return self.returncode is None and self.proc.poll() is None

    def _busy(self, i: int, window_s: float, idle_cpu: float) -> bool | None:
        """Whether the recorder used more than ``idle_cpu`` of a core in the ``window_s`` before
        CPU sample ``i`` (None: too early to say)."""
        t, c = self.cpu_s[i]
        j = i
        while j > 0 and t - self.cpu_s[j][0] < window_s:
            j -= 1
        dt = t - self.cpu_s[j][0]
        if dt < 0.8 * window_s:
            return None
        return (c - self.cpu_s[j][1]) / dt > idle_cpu

    def wait_idle(self, idle_cpu: float = 0.1, window_s: float = 0.5, timeout_s: float = 120.0) -> None:
        """Wait until the recorder used less than ``idle_cpu`` of a core over ``window_s`` (it has
        written all it received)."""
        start = time.monotonic()
        while time.monotonic() < start + timeout_s and self.alive():
            time.sleep(0.1)  # polling the sampled CPU time: no event to wait on
            fresh = self.cpu_s and self.cpu_s[-1][0] > start + window_s
            if fresh and self._busy(len(self.cpu_s) - 1, window_s, idle_cpu) is False:
                return

    def cpu_at(self, t: float) -> float:
        """CPU s of the newest sample taken at or before monotonic ``t`` (0 before the first)."""
        before = [c for ts, c in self.cpu_s if ts <= t]
        return before[-1] if before else 0.0

    def busy_until(self, idle_cpu: float = 0.2, window_s: float = 0.2) -> float:
        """Monotonic s of the last CPU sample that ends a busy window (the recorder's last work)."""
        for i in range(len(self.cpu_s) - 1, 0, -1):
            if self._busy(i, window_s, idle_cpu):
                return self.cpu_s[i][0]
        return self.cpu_s[-1][0] if self.cpu_s else time.monotonic()

    def stop(self, grace_s: float = 30.0) -> int:
        """SIGINT (the recorder closes its bag), SIGKILL after ``grace_s``; reap, read its exit VmHWM."""
        try:
            if self.returncode is None:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(self.proc.pid, signal.SIGINT)
                try:
                    self.returncode = self.proc.wait(grace_s)
                except subprocess.TimeoutExpired:
                    with contextlib.suppress(ProcessLookupError):
                        os.killpg(self.proc.pid, signal.SIGKILL)
                    self.returncode = self.proc.wait()
                with contextlib.suppress(OSError, ValueError):
                    self.exit_hwm_kib = int(self._hwm_file.read_text())
        finally:
            self._done.set()
            self._sampler.join()
            self._log.close()
        return self.returncode

    def kill(self) -> None:
        """SIGKILL the whole group (cleanup after an error)."""
        if self.returncode is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.proc.pid, signal.SIGKILL)
            with contextlib.suppress(ChildProcessError, subprocess.TimeoutExpired):
                self.proc.wait(10)
            self.returncode = self.proc.returncode
        self._done.set()
        if not self._log.closed:
            self._log.close()

    @property
    def peak_mib(self) -> float:
        return max(self.hwm_kib, self.exit_hwm_kib) / 1024.0


# -- playing into the recorder ----------------------------------------------------------------------


@dataclass
class Trial:
    """One play of a source bag into a fresh recorder."""

    rate: float
    """Speed factor asked for."""
    offered: float
    """Source messages / (simulated span / rate): the message rate asked for, msg/s."""
    achieved: float
    """Source messages / wall s from the first to the last message published, msg/s."""
    drained: float
    """Source messages / wall s from the first message published to the recorder idle, msg/s."""
    cpu_us: float
    """Recorder CPU time (user + system) from the first publish to its last busy moment, per
    source message, us."""
    loss: Loss
    peak_mib: float
    rss_mib: list[tuple[float, float]]
    """(fraction of the play, VmRSS MiB) samples."""
    publisher: str

    @property
    def player_limited(self) -> bool:
        return self.achieved < 0.95 * self.offered


class _Ros:
    """One rclpy context on the leased domain (discovery on localhost), for the player."""

    def __init__(self, domain_id: int) -> None:
        import rclpy
        from rclpy.signals import SignalHandlerOptions

        saved = os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE")
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        self.ctx = rclpy.Context()
        try:
            rclpy.init(context=self.ctx, domain_id=domain_id, signal_handler_options=SignalHandlerOptions.NO)
        finally:
            if saved is None:
                os.environ.pop("ROS_AUTOMATIC_DISCOVERY_RANGE", None)
            else:
                os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = saved

    def node(self, name: str) -> Any:
        import rclpy

        return rclpy.create_node(name, context=self.ctx)

    def close(self) -> None:
        self.ctx.try_shutdown()


def _wait_subscribed(node: Any, topics: list[str], rec: RecorderProcess, timeout_s: float = 60.0) -> None:
    deadline = time.monotonic() + timeout_s
    while any(node.count_subscribers(t) == 0 for t in topics):
        if not rec.alive():
            raise RuntimeError(f"the recorder exited ({rec.proc.returncode}) before subscribing")
        if time.monotonic() > deadline:
            raise RuntimeError(f"the recorder did not subscribe every topic within {timeout_s:g} s")
        time.sleep(0.05)  # discovery has no event to wait on from here


def _player_publish(bag: Path, rate: float, node: Any) -> tuple[float, float]:
    """The project's player; (monotonic s of the first, of the last message published)."""
    marks: list[float] = []
    append, now = marks.append, time.monotonic

    def tick() -> bool:  # called once before each message is published
        append(now())
        return False

    play(bag, PlayOptions(rate=rate, wait_for_subscribers=10.0), node, should_stop=tick)
    return marks[0], marks[-1]


def _raw_publish(bag: Path, rate: float, node: Any, settle_s: float = 0.5) -> tuple[float, float]:
    """Every message of ``bag`` loaded first, then its CDR bytes published raw on publishers with the
    bag's QoS at their log times / ``rate``, paced per 1 ms of wall time (no per-message sleep);
    then waits for the acknowledgements like the player."""
    from rclpy.duration import Duration

    from quadsim.bags import schemas
    from quadsim.graph.player import _qos

    with BagReader(bag) as reader:
        infos = {t.name: t for t in reader.topics()}
        pubs = {
            n: node.create_publisher(schemas.message_class(i.type), n, _qos(i.qos)) for n, i in infos.items()
        }
        t0 = reader.start_ns
        items = [(pubs[t].publish, (s - t0) * 1e-9 / rate, bytes(d)) for t, _ty, s, d in reader.messages()]
    deadline = time.monotonic() + 10.0
    while any(p.get_subscription_count() == 0 for p in pubs.values()) and time.monotonic() < deadline:
        time.sleep(0.01)  # discovery has no event to wait on from here
    time.sleep(settle_s)  # let the recorder's side of each match settle too (see the module docstring)
    now = time.monotonic
    wall0 = now()
    due_until = -1.0
    for publish, due, data in items:
        if due > due_until:
            lag = due - (now() - wall0)
            if lag > 0:
                time.sleep(lag)  # pacing is this publisher's job
            due_until = due + 1e-3
        publish(data)
    last = now()
    for p in pubs.values():
        with contextlib.suppress(Exception):
            p.wait_for_all_acked(Duration(seconds=5.0))
    return wall0, last


PUBLISHERS: dict[str, Callable[[Path, float, Any], tuple[float, float]]] = {
    "player": _player_publish,
    "raw": _raw_publish,
}


def trial(
    source: Path,
    src: BagDigest,
    rate: float,
    ros: _Ros,
    domain_id: int,
    work: Path,
    publisher: str = "player",
    writer: str = "mcap",
) -> Trial:
    """Play ``source`` at ``rate`` into a fresh recorder process; compare what it recorded.
    ``writer``: ``"mcap"`` (the product's) or ``"handmade"`` (see :data:`_HANDMADE`)."""
    out = work / f"rec-{publisher}-{rate:g}-{time.monotonic_ns()}"
    rec = RecorderProcess(out, domain_id, work / f"{out.name}.log", writer=writer)
    node = None
    try:
        node = ros.node("bench_player")
        _wait_subscribed(node, sorted(src.stamps), rec)
        first, last = PUBLISHERS[publisher](source, rate, node)
        rec.wait_idle()
        idle = rec.busy_until()
        cpu = rec.cpu_at(idle) - rec.cpu_at(first)
        code = rec.stop()
        if code != 0:
            log = (work / f"{out.name}.log").read_text(errors="replace")[-400:]
            raise RuntimeError(f"recorder exited with {code}: {log}")
    finally:
        if node is not None:
            node.destroy_node()
        rec.kill()
    loss = compare(src, digest(out))
    span = max(float(s[-1]) for s in src.stamps.values() if len(s)) - min(
        float(s[0]) for s in src.stamps.values() if len(s)
    )
    n = src.messages
    rss = [((t - first) / max(last - first, 1e-9), kib / 1024.0) for t, kib in rec.rss_kib]
    shutil.rmtree(out, ignore_errors=True)
    return Trial(
        rate=rate,
        offered=n / (span * 1e-9 / rate),
        achieved=n / max(last - first, 1e-9),
        drained=n / max(max(idle, last) - first, 1e-9),
        cpu_us=cpu / n * 1e6,
        loss=loss,
        peak_mib=rec.peak_mib,
        rss_mib=rss,
        publisher=publisher,
    )


def _say(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def search(
    source: Path,
    src: BagDigest,
    ros: _Ros,
    domain_id: int,
    work: Path,
    *,
    publisher: str = "player",
    rates: tuple[float, ...] = (1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0),
    bisect: int = 2,
) -> tuple[Trial | None, Trial | None]:
    """Play at each of ``rates`` in turn until one loses a message or the publisher cannot reach the
    rate asked for, then bisect (geometrically) ``bisect`` times between the last zero-loss and the
    first lossy rate: (best zero-loss trial, first lossy trial) by published msg/s."""
    good: Trial | None = None
    bad: Trial | None = None

    def run(rate: float) -> Trial:
        t = trial(source, src, rate, ros, domain_id, work, publisher)
        _say(
            f"  {publisher} x{rate:.3g}: asked {t.offered:6.0f} msg/s, published {t.achieved:6.0f}, "
            f"recorder idle at {t.drained:6.0f}, {t.cpu_us:5.1f} us CPU/msg; {t.loss}"
        )
        return t

    lo = None
    for rate in rates:
        t = run(rate)
        if not t.loss.none:
            bad = t
            break
        lo = rate
        if good is None or t.achieved > good.achieved:
            good = t
        if t.player_limited:  # a higher rate would not be published any faster
            break
    if bad is not None and lo is not None:
        hi = bad.rate
        for _ in range(bisect):
            mid = (lo * hi) ** 0.5
            t = run(mid)
            if t.loss.none:
                lo = mid
                if t.achieved > good.achieved:
                    good = t
            else:
                hi = mid
                if t.achieved < bad.achieved:
                    bad = t
    return good, bad


# -- the figures ------------------------------------------------------------------------------------


def _bag_figures(work: Path, repeat: int) -> list[Figure]:
    figs = []
    for name, label in (("paper-sim", "8.3 s flown"), ("paper-sim-feasible", "20 s")):
        size, rate = [], []
        sim = n = nbytes = 0
        for i in range(repeat):
            path = work / f"size-{name}-{i}"
            sim, n = fly_bag(name, path)
            nbytes = mcap_bytes(path)
            size.append(nbytes / sim / 1000.0)
            rate.append(n / sim)
            shutil.rmtree(path, ignore_errors=True)
        note = (
            f"direct, {sim:g} simulated s: {nbytes} B of .mcap (metadata.yaml not counted), {n} messages on "
            "17 topics, uncompressed 256 KiB chunks (BagWriter defaults)"
        )
        figs.append(Figure(f"bag bytes, {name} ({label})", "kB/sim s", tuple(size), note=note))
        figs.append(Figure(f"bag messages, {name} ({label})", "msg/sim s", tuple(rate), note=note))
    return figs


def _load() -> str:
    with contextlib.suppress(OSError):
        return Path("/proc/loadavg").read_text().split()[0]
    return "?"


def measure(*, quick: bool = False, repeat: int = 3, memory_repeat: int | None = None) -> list[Figure]:
    """The recorder figures (see the module docstring); ``memory_repeat``: repeats of the 20 s
    against 200 s memory runs (default ``repeat``; the 200 s flight plays for minutes).

    ``quick``: a 2 s source bag played at x4 and x16 without bisecting, memory of a 2 s against a
    6 s flight, repeat 1 (a smoke run; its throughput is inflated by the DDS buffers, 2 x 1000
    messages per topic against 2000 in the bag's 1 kHz topics).
    """
    repeat = 1 if quick else max(1, repeat)
    short, long = (2.0, 6.0) if quick else (20.0, 200.0)
    rates = (4.0, 16.0) if quick else (1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0)
    bisect = 0 if quick else 2
    loads = [_load()]
    figures: list[Figure] = []
    with tempfile.TemporaryDirectory(prefix="quadsim-bench-recorder-") as tmp, DomainLease() as lease:
        work = Path(tmp)
        figures += _bag_figures(work, repeat)
        source = work / "source"
        fly_bag("paper-sim-feasible", source, duration=short)
        src = digest(source)
        ros = _Ros(lease.domain_id)
        try:
            best: list[Trial] = []
            first_bad: list[Trial] = []
            raw_best: list[Trial] = []
            raw_per_repeat: list[Trial | None] = []
            raw_bad: list[Trial] = []
            for i in range(repeat):
                _say(f"throughput, repeat {i + 1}/{repeat} (load {_load()})")
                good, bad = search(source, src, ros, lease.domain_id, work, rates=rates, bisect=bisect)
                if good is None:
                    raise RuntimeError(
                        f"the recorder lost messages at the lowest rate, x{bad.rate:g}: {bad.loss}"
                    )
                best.append(good)
                g2 = None
                if bad is not None:
                    first_bad.append(bad)
                else:  # the player never made the recorder lose: find the recorder's own limit
                    faster = tuple(r for r in (good.rate * 2.0**k for k in range(1, 8)) if r <= 512.0)
                    g2, b2 = search(
                        source, src, ros, lease.domain_id, work, publisher="raw",
                        rates=faster[:1] if quick else faster, bisect=bisect,
                    )  # fmt: skip
                    if g2 is not None:
                        raw_best.append(g2)
                    if b2 is not None:
                        raw_bad.append(b2)
                raw_per_repeat.append(g2)
                loads.append(_load())
            figures += _throughput_figures(
                src, short, best, first_bad, raw_best, raw_per_repeat, raw_bad, loads
            )
            mem_repeat = repeat if memory_repeat is None or quick else max(1, memory_repeat)
            figures += _memory(work, src, source, short, long, best, ros, lease.domain_id, mem_repeat, quick)
        finally:
            ros.close()
    return figures


def _memory(
    work: Path,
    src: BagDigest,
    source: Path,
    short: float,
    long: float,
    best: list[Trial],
    ros: _Ros,
    domain_id: int,
    repeat: int,
    quick: bool,
) -> list[Figure]:
    """Peak RSS of the recorder recording a ``short`` and a ``long`` flight at one zero-loss rate."""
    rate = 4.0 if quick else max(1.0, min(t.rate for t in best) / 2.0)
    long_bag = work / "source-long"
    fly_bag("paper-sim-feasible", long_bag, duration=long)
    long_src = digest(long_bag)
    runs: dict[float, list[Trial]] = {short: [], long: []}
    for i in range(repeat):
        for dur, bag, d in ((short, source, src), (long, long_bag, long_src)):
            r = rate
            _say(f"memory, repeat {i + 1}/{repeat}: {dur:g} s flight at x{r:.3g} (load {_load()})")
            t = trial(bag, d, r, ros, domain_id, work)
            if not t.loss.none:  # a busy machine: once more, slower
                r = max(0.5, r / 2.0)
                _say(f"  lost ({t.loss}): again at x{r:.3g}")
                t = trial(bag, d, r, ros, domain_id, work)
                if not t.loss.none:
                    raise RuntimeError(f"memory run of {dur:g} s at x{r:.3g} lost messages: {t.loss}")
            runs[dur].append(t)
            _say(
                f"  peak {t.peak_mib:.1f} MiB; VmRSS at 25/50/75/100 % of the play "
                + "/".join(f"{v:.1f}" for v in _rss_at(t, (0.25, 0.5, 0.75, 1.0)))
            )
    p_short = [t.peak_mib for t in runs[short]]
    p_long = [t.peak_mib for t in runs[long]]
    growth = [b - a for a, b in zip(p_short, p_long, strict=True)]
    rss_long = [
        statistics.median(v) for v in zip(*(_rss_at(t, (0.25, 0.5, 1.0)) for t in runs[long]), strict=True)
    ]
    played = "/".join(f"{statistics.median(t.achieved for t in runs[d]):.0f}" for d in (short, long))
    note = (
        f"{src.messages} / {long_src.messages} msg played at x{rate:.3g} ({played} msg/s), zero loss; "
        "peak = the recorder's VmHWM (sampled, and at exit, bag closed)"
    )
    rss = "/".join(f"{v:.1f}" for v in rss_long)
    return [
        Figure(f"recorder peak RSS, {short:g} s flight", "MiB", tuple(p_short), note=note),
        Figure(f"recorder peak RSS, {long:g} s flight", "MiB", tuple(p_long), note=note),
        Figure(
            f"recorder peak RSS growth, {long:g} s vs {short:g} s flight",
            "MiB",
            tuple(growth),
            target=0.1 * statistics.median(p_short),
            higher_is_better=False,
            note=f"target < 10 % of the {short:g} s peak; VmRSS at 25/50/100 % of the long play {rss} MiB",
        ),
    ]


def _throughput_figures(
    src: BagDigest,
    short: float,
    best: list[Trial],
    first_bad: list[Trial],
    raw_best: list[Trial],
    raw_per_repeat: list[Trial | None],
    raw_bad: list[Trial],
    loads: list[str],
) -> list[Figure]:
    def rates(ts: list[Trial]) -> str:
        return "/".join(f"x{t.rate:.3g}" for t in ts)

    def msgs(ts: list[Trial], attr: str) -> str:
        return "/".join(f"{getattr(t, attr):.0f}" for t in ts)

    if len(first_bad) < len(best):
        verdict = "the player never made the recorder lose: a lower bound"
        if raw_bad:
            verdict += (
                f"; raw, the recorder first lost at {rates(raw_bad)} ({msgs(raw_bad, 'achieved')} msg/s)"
            )
    else:
        verdict = f"recorder-limited: first lossy plays published {msgs(first_bad, 'achieved')} msg/s"
        limited = sum(t.player_limited for t in best)
        if limited:
            verdict += f" (best play player-limited in {limited}/{len(best)})"
    hidden = 2000 / len(src.stamps["/quad/odom"])
    figs = [
        Figure(
            "recorder zero-loss throughput, paper-sim-feasible mix",
            "msg/s",
            tuple(t.achieved for t in best),
            note=(
                f"{short:g} s bag ({src.messages} msg) by quadsim.graph.player; best {rates(best)}, "
                "recorder idle "
                f"at {msgs(best, 'drained')} msg/s; first lossy {rates(first_bad) or '-'}; {verdict}; DDS "
                f"buffers hide <= {hidden:.0%}; load {'/'.join(loads)}"
            ),
        )
    ]
    top = [
        max((t for t in (g, r) if t is not None), key=lambda t: t.achieved)
        for g, r in zip(best, raw_per_repeat, strict=True)
    ]
    cpu = [t.cpu_us for t in top]
    figs.append(
        Figure(
            "recorder CPU per message, zero-loss plays",
            "us/msg",
            tuple(cpu),
            higher_is_better=False,
            note=f"fastest zero-loss play per repeat ({'/'.join(f'{t.achieved:.0f}' for t in top)} msg/s); "
            f"recorder user + system CPU, first publish to its last busy 0.2 s, per message; "
            f"{1e6 / statistics.median(cpu):.0f} msg per CPU s",
        )
    )
    if raw_best:
        figs.append(
            Figure(
                "recorder zero-loss throughput, raw publisher",
                "msg/s",
                tuple(t.achieved for t in raw_best),
                note=f"the same bag's CDR bytes pre-loaded, published raw; best {rates(raw_best)}, recorder "
                f"idle at {msgs(raw_best, 'drained')} msg/s",
            )
        )
    return figs


def _rss_at(t: Trial, fractions: tuple[float, ...]) -> list[float]:
    """VmRSS (MiB) of the sample nearest each fraction of the play (0 without samples)."""
    if not t.rss_mib:
        return [0.0 for _ in fractions]
    return [min(t.rss_mib, key=lambda s, f=f: abs(s[0] - f))[1] for f in fractions]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="short flights, few rates, repeat 1 (smoke run)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)

    def terminate(signum: int, frame: object) -> None:  # unwind: stop the recorder, remove the bags
        raise SystemExit(128 + signum)

    signal.signal(signal.SIGTERM, terminate)
    figures = measure(quick=args.quick, repeat=args.repeat)
    emit(figures, args.json, benchmark="run_recorder", quick=args.quick, repeat=args.repeat)
    return 0


if __name__ == "__main__":
    sys.exit(main())
