"""Live view cost: processes-mode speed with one Foxglove client connected against none, measured
in the same invocation.

    .venv/bin/python benchmarks/run_live.py [--scenario paper-sim] [--duration S] [--repeat 3]
                                            [--rate HZ] [--json out/bench-live.json]

Three configurations alternate, run after run, so that all three see the same load: ``plain``
(no live view), ``served`` (``--foxglove``, nobody connected) and ``client`` (``--foxglove`` with
one client, in its own process, subscribed to every topic the shipped layout reads,
docs/foxglove-layout.json: the scene, the transforms, the attitude and six contract topics). The
client is the tests' own protocol client (test/foxglove_client.py): it receives every frame and
decodes nothing, the least any viewer does; a Foxglove app drawing on the same machine costs more
and is not ours to measure. Real-time factor = simulated s / wall s from the first to the last
step (the graph's own measure, quadsim.graph.launch.GraphRun). Target (issue 16): ``client`` and
``served`` within 5 % of ``plain`` (ratio >= 0.95).

Wall time on this shared 2-core machine moves more than 5 % from run to run, so a third figure
gives what the live view costs in CPU, which load moves much less: the recorder thread's time in
the feed (measured around each call), the SDK's own threads (``tokio-*``, from /proc) and the
client process, as a share of the plain run's CPU (launcher and five nodes); target <= 5 %.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from benchmarks.figures import Figure, emit  # noqa: E402
from benchmarks.run_graph import scenario_for  # noqa: E402
from quadsim.graph.launch import run_graph  # noqa: E402
from quadsim.live import DEFAULT_MAX_RATE_HZ, open_live, scene_for  # noqa: E402
from quadsim.live.feed import TappedWriter  # noqa: E402
from quadsim.live.layout import layout_topics  # noqa: E402
from quadsim.sim.record import open_bag  # noqa: E402

RATIO_TARGET = 0.95
CONFIGS = ("plain", "served", "client")

_CLIENT = """
import json, sys
sys.path.insert(0, sys.argv[1])
from foxglove_client import FoxgloveClient
with FoxgloveClient(sys.argv[2]) as c:
    c.subscribe(sys.argv[3:])
    n = size = 0
    for _topic, _t, data in c.messages(timeout=120):
        n += 1
        size += len(data)
print(json.dumps({"messages": n, "bytes": size}))
"""


def _cpu(who: int) -> float:
    r = resource.getrusage(who)
    return r.ru_utime + r.ru_stime


def _sdk_threads_cpu() -> float:
    """CPU s of this process's threads that are not Python's (the Foxglove SDK's runtime)."""
    total, tick = 0.0, os.sysconf("SC_CLK_TCK")
    for tid in os.listdir("/proc/self/task"):
        try:
            name = Path(f"/proc/self/task/{tid}/comm").read_text().strip()
            fields = Path(f"/proc/self/task/{tid}/stat").read_text().rsplit(")", 1)[1].split()
        except OSError:  # the thread ended
            continue
        if name.startswith("tokio"):
            total += (int(fields[11]) + int(fields[12])) / tick
    return total


class _TimedTap:
    """The live feed, with the CPU time the recorder thread spends in it added up.

    The thread's CPU clock is read around each call. That read is a system call on this machine
    (``thread_time_ns``), so the timing itself adds 0.8-1.4 us to every call: up to 11 ms per
    simulated second at ~8300 messages, a third of what a feed served to nobody was reported to
    cost (the feed itself takes 0.3 us a message, a bag replayed through it). :attr:`ns` has that
    cost taken off: :func:`timing_cost_ns`, an empty call timed the same way, in the same
    invocation, times the calls made. (Wall time around the call, tried instead, read twice the
    CPU figure: the thread also waits inside the feed, for the GIL as far as I can tell.)"""

    def __init__(self, feed, cost_ns: float) -> None:
        self.feed = feed
        self.cost_ns = cost_ns
        self.calls = 0
        self.timed_ns = 0

    def __call__(self, topic: str, stamp_ns: int, data: bytes) -> None:
        t = time.thread_time_ns()
        self.feed(topic, stamp_ns, data)
        self.timed_ns += time.thread_time_ns() - t
        self.calls += 1

    @property
    def ns(self) -> float:
        return max(0.0, self.timed_ns - self.calls * self.cost_ns)


def timing_cost_ns(n: int = 200_000) -> float:
    """What :class:`_TimedTap`'s timing adds to one call, ns: an empty call timed the same way
    (the median of five batches of ``n // 5``)."""

    def empty(_topic: str, _stamp_ns: int, _data: bytes) -> None:
        return None

    batches = []
    for _ in range(5):
        tap = _TimedTap(empty, 0.0)
        for _ in range(n // 5):
            tap("t", 0, b"")
        batches.append(tap.timed_ns / tap.calls)
    return statistics.median(batches)


def _one(scenario, config: str, rate: float) -> tuple[float, dict]:
    """(real-time factor, facts) of one run: CPU s of this process (the launcher: recorder,
    live feed, the SDK's server threads), of the five node processes and of the client, and what
    the client received."""
    live = client = None
    self0 = _cpu(resource.RUSAGE_SELF)
    with tempfile.TemporaryDirectory() as tmp:
        writer = open_bag(Path(tmp) / "bag", scenario, mode="processes")
        try:
            if config != "plain":
                live = open_live("127.0.0.1:0", scene_for(scenario), max_rate_hz=rate)
            if config == "client":
                client = subprocess.Popen(
                    [sys.executable, "-c", _CLIENT, str(HERE.parent / "test"), live.server.url,
                     *sorted(layout_topics())],
                    stdout=subprocess.PIPE,
                    text=True,
                )  # fmt: skip
                if not live.wait_for_subscriber(60.0):
                    raise RuntimeError("the benchmark client did not subscribe within 60 s")
            tap = sdk0 = None
            if live is not None:
                tap = _TimedTap(live.feed, timing_cost_ns())  # (its cost measured just before)
                sdk0 = _sdk_threads_cpu()
            run = run_graph(scenario, writer if tap is None else TappedWriter(writer, tap), mode="processes")
            if tap is not None:
                sdk_cpu = _sdk_threads_cpu() - sdk0
                live_cpu = tap.ns * 1e-9 + sdk_cpu
                live_cpu_timed = tap.timed_ns * 1e-9 + sdk_cpu  # (the timing's cost left in)
        finally:
            writer.close()
            if live is not None:
                live.close()
        got = {"launcher_cpu": _cpu(resource.RUSAGE_SELF) - self0, "live_cpu": live_cpu if live else 0.0}
        if tap is not None:
            got["timing_cost_ns"] = tap.cost_ns
            got["live_cpu_timed"] = live_cpu_timed
        children1 = _cpu(resource.RUSAGE_CHILDREN)
        # The nodes are forked from the launcher's server, not this process's children: their CPU
        # comes from their own lines at exit (GraphRun.node_cpu), not from RUSAGE_CHILDREN.
        got["nodes_cpu"] = sum(run.node_cpu.values())
        if len(run.node_cpu) != 5:
            raise RuntimeError(f"{config}: CPU known for {sorted(run.node_cpu)} only")
        if client is not None:
            out, _ = client.communicate(timeout=60)
            got |= json.loads(out.strip().splitlines()[-1])
            got["client_cpu"] = _cpu(resource.RUSAGE_CHILDREN) - children1
    if run.exit_code != 0:
        raise RuntimeError(f"{config}: {run.status} {run.reason}")
    return run.real_time_factor, got


def measure(
    *,
    repeat: int = 3,
    scenario: str = "paper-sim",
    duration: float | None = None,
    rate: float = DEFAULT_MAX_RATE_HZ,
) -> list[Figure]:
    """RTF of the three configurations, alternating; two figures against ``plain``."""
    sc = scenario_for(scenario, duration)
    rtf: dict[str, list[float]] = {c: [] for c in CONFIGS}
    facts: dict[str, list[dict]] = {c: [] for c in CONFIGS}
    for _ in range(repeat):
        for config in CONFIGS:
            value, got = _one(sc, config, rate)
            rtf[config].append(value)
            facts[config].append(got)
    plain = statistics.median(rtf["plain"])
    received = [f["messages"] / sc.duration for f in facts["client"]]

    def cpu(config: str, *keys: str) -> list[float]:
        return [sum(f.get(k, 0.0) for k in keys) for f in facts[config]]

    graph_cpu = statistics.median(cpu("plain", "launcher_cpu", "nodes_cpu"))
    extra = [100.0 * x / graph_cpu for x in cpu("client", "live_cpu", "client_cpu")]
    live_share = statistics.median(100.0 * x / graph_cpu for x in cpu("client", "live_cpu"))
    timed_share = statistics.median(100.0 * x / graph_cpu for x in cpu("client", "live_cpu_timed"))
    client_share = statistics.median(100.0 * x / graph_cpu for x in cpu("client", "client_cpu"))
    served_share = statistics.median(100.0 * x / graph_cpu for x in cpu("served", "live_cpu"))
    label = f"{sc.name}, {sc.duration:g} s, processes"
    note = f"plain {min(rtf['plain']):.2f}-{max(rtf['plain']):.2f}x real time"
    return [
        Figure(
            f"live view, one Foxglove client (layout topics, <= {rate:g} Hz each): {label}",
            "x real time",
            tuple(rtf["client"]),
            anchor_name="same run, no live view",
            anchor=plain,
            ratio_target=RATIO_TARGET,
            note=f"{note}; the client received {statistics.median(received):.0f} msg per simulated s",
        ),
        Figure(
            f"live view served, no client: {label}",
            "x real time",
            tuple(rtf["served"]),
            anchor_name="same run, no live view",
            anchor=plain,
            ratio_target=RATIO_TARGET,
            note=note,
        ),
        Figure(
            f"live view CPU, one client (the feed, the SDK's threads, the client): {label}",
            "% of the run's CPU",
            tuple(extra),
            target=5.0,
            higher_is_better=False,
            note=f"feed and SDK {live_share:.1f} % ({timed_share:.1f} % with the timing's own cost), "
            f"client {client_share:.1f} %, of the plain run's "
            f"{graph_cpu:.1f} s of CPU (launcher and five nodes); served without a client: "
            f"{served_share:.2f} %; the timing's own cost taken off, "
            f"{statistics.median(f['timing_cost_ns'] for f in facts['client']) / 1e3:.2f} us a message",
        ),
    ]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", default="paper-sim")
    ap.add_argument("--duration", type=float, default=None, help="simulated s (default: the scenario's)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument(
        "--rate", type=float, default=DEFAULT_MAX_RATE_HZ, help="--foxglove-rate (0: every message)"
    )
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    emit(
        measure(repeat=args.repeat, scenario=args.scenario, duration=args.duration, rate=args.rate), args.json
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
