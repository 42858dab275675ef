"""The bag writer on mcap's record writer against the hand-made one it replaced, in one run.

    .venv/bin/python benchmarks/bag_writer.py [--quick] [--repeat 3] [--no-recorder] [--json F]

Issue 17: ``quadsim.bags.writer.BagWriter`` writes its MCAP records with ``mcap.writer.Writer`` (mcap
1.6.0); the hand-made record writer it had before (``handmade_bag.py``, commit 0e5f049) would
come back only if the library could not hold the node graph's message rate (8327 msg/s of
``paper-sim-feasible``) with margin. Both are timed here on the same messages, alternating, in
one invocation (the hand-made one is each figure's anchor):

1. **Writer alone**: every contract message of a ``paper-sim-feasible`` flight (20 s, 166 540
   messages; ``--quick`` 2 s), encoded once by ``quad_common.cdr`` beforehand, written into a
   fresh bag, timed from the first ``write`` to the end of ``close`` (summary, metadata.yaml):
   as the recorder hands them over (CDR bytes the writer cuts and re-pads, ``schemas.cdr_fixer``)
   and as the direct loop does (``exact=True``). Target: 10x the graph's rate (83 270 msg/s,
   12 us per message: a tenth of one core at the graph's rate). Messages per wall second.
2. **Direct loop with a bag**: ``paper-sim-feasible`` 20 s (``--quick`` 2 s) flown by
   ``quadsim.sim.flight.fly`` into ``quadsim.sim.record.BagSink``, with each writer, and without a bag.
3. **Recorder** (skipped with ``--no-recorder``): the source bag played by the project's player
   at x1 (the graph's own rate) into the standalone recorder process (``run_recorder.trial``),
   with each writer: its CPU time per message (load-independent), and whether the play lost
   anything (it must not; the recorder section finds the highest rate that loses nothing).
"""

from __future__ import annotations

import argparse
import contextlib
import statistics
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from benchmarks.figures import Figure, emit  # noqa: E402
from benchmarks.handmade_bag import HandmadeBagWriter  # noqa: E402
from quad_common import cdr  # noqa: E402
from quad_common.topics import CONTRACT, resolve  # noqa: E402
from quadsim.bags.writer import BagWriter  # noqa: E402
from quadsim.sim import record  # noqa: E402
from quadsim.sim.flight import fly  # noqa: E402
from quadsim.sim.scenario import load_scenario  # noqa: E402

__all__ = ["main", "measure"]

GRAPH_RATE = 8327.0
"""Messages per simulated second the node graph publishes and records (paper-sim-feasible)."""
MARGIN = 10.0
WRITERS = {"mcap 1.6.0": BagWriter, "hand-made": HandmadeBagWriter}


class _Collect:
    """A flight sink keeping every message as the bytes a node publishes."""

    def __init__(self) -> None:
        self.items: list[tuple[str, int, bytes]] = []
        self._names = {t.key: resolve(t.name, "/quad") for t in CONTRACT}

    def write(self, key: str, stamp_ns: int, value: object) -> None:
        self.items.append((self._names[key], stamp_ns, cdr.ENCODE[key](value)))

    def close(self) -> None:
        pass


def contract_messages(duration: float) -> list[tuple[str, int, bytes]]:
    """``(topic, stamp ns, CDR bytes)`` of a paper-sim-feasible flight, in publishing order."""
    sink = _Collect()
    fly(load_scenario("paper-sim-feasible", [], duration=duration), sink=sink)
    return sink.items


def time_writer(cls: type[BagWriter], items: list[tuple[str, int, bytes]], path: Path, exact: bool) -> float:
    """Wall s to write ``items`` into a new bag at ``path`` with ``cls`` and close it."""
    writer = cls(path, custom_data={"quadsim.mode": "benchmark"})
    for topic in CONTRACT:
        writer.add_topic(resolve(topic.name, "/quad"), topic.type_name, record.CONTRACT_QOS_PROFILE)
    write = writer.write
    t0 = time.perf_counter()
    for name, stamp, data in items:
        write(name, stamp, data, exact=exact)
    writer.close()
    return time.perf_counter() - t0


@contextlib.contextmanager
def _writer_class(cls: type[BagWriter]) -> Iterator[None]:
    """``quadsim.sim.record`` (BagSink, open_bag) writing through ``cls`` for the duration."""
    saved = record.BagWriter
    record.BagWriter = cls  # type: ignore[misc]
    try:
        yield
    finally:
        record.BagWriter = saved  # type: ignore[misc]


def time_direct(duration: float, cls: type[BagWriter] | None, path: Path) -> float:
    """Real-time factor of one direct paper-sim-feasible flight, into a bag written by ``cls``
    (``None``: no bag)."""
    sc = load_scenario("paper-sim-feasible", [], duration=duration)
    if cls is None:
        t0 = time.perf_counter()
        r = fly(sc)
        return r.end_time / (time.perf_counter() - t0)
    with _writer_class(cls):
        t0 = time.perf_counter()
        with record.BagSink(path, sc) as sink:
            r = fly(sc, sink=sink)
        return r.end_time / (time.perf_counter() - t0)


def _pair(name: str, unit: str, samples: dict[str, list[float]], **kw: object) -> list[Figure]:
    """The library's figure (anchored on the hand-made one of the same run) and the hand-made one."""
    lib, hand = samples["mcap 1.6.0"], samples["hand-made"]
    anchor = statistics.median(hand)
    return [
        Figure(f"{name}, mcap writer", unit, tuple(lib), anchor_name="hand-made", anchor=anchor, **kw),
        Figure(f"{name}, hand-made writer (before)", unit, tuple(hand)),
    ]


def _recorder(source: Path, repeat: int, work: Path) -> list[Figure]:
    from benchmarks import run_recorder
    from quadsim.graph.launch import DomainLease

    src = run_recorder.digest(source)
    cpu: dict[str, list[float]] = {"mcap 1.6.0": [], "hand-made": []}
    losses: list[str] = []
    with DomainLease() as lease:
        ros = run_recorder._Ros(lease.domain_id)
        try:
            for _ in range(repeat):
                for label, writer in (("mcap 1.6.0", "mcap"), ("hand-made", "handmade")):
                    t = run_recorder.trial(source, src, 1.0, ros, lease.domain_id, work, writer=writer)
                    cpu[label].append(t.cpu_us)
                    if not t.loss.none:
                        losses.append(f"{label}: {t.loss}")
        finally:
            ros.close()
    note = f"player x1 of {src.messages} msg into python -m quadsim.graph.recorder; " + (
        "LOST: " + "; ".join(losses) if losses else "no play lost a message"
    )
    return _pair("recorder CPU per message, x1 play", "us/msg", cpu, higher_is_better=False, note=note)


def measure(*, quick: bool = False, repeat: int = 3, recorder: bool = True) -> list[Figure]:
    """The writer figures (see the module docstring), the library anchored on the hand-made one."""
    repeat = 1 if quick else max(1, repeat)
    duration = 2.0 if quick else 20.0
    items = contract_messages(duration)
    alone: dict[bool, dict[str, list[float]]] = {exact: {k: [] for k in WRITERS} for exact in (False, True)}
    direct: dict[str, list[float]] = {k: [] for k in (*WRITERS, "no bag")}
    with tempfile.TemporaryDirectory(prefix="quadsim-bench-bag-") as tmp:
        work = Path(tmp)
        for i in range(repeat):
            for label, cls in WRITERS.items():  # alternating: the same load for both
                for exact in (False, True):
                    path = work / f"alone-{i}-{exact}-{cls.__name__}"
                    alone[exact][label].append(len(items) / time_writer(cls, items, path, exact))
                direct[label].append(time_direct(duration, cls, work / f"direct-{i}-{cls.__name__}"))
            direct["no bag"].append(time_direct(duration, None, work / "unused"))
        figures = []
        target = MARGIN * GRAPH_RATE
        n = len(items)
        for exact, what in (
            (False, "bytes cut and re-padded, as the recorder"),
            (True, "exact, as the direct loop"),
        ):
            figures += _pair(
                f"bag writer alone, {what}",
                "msg/s",
                alone[exact],
                target=target,
                note=f"{n} messages of paper-sim-feasible {duration:g} s; target {MARGIN:g}x the graph's "
                f"{GRAPH_RATE:g} msg/s",
            )
        no_bag = statistics.median(direct["no bag"])
        for f in _pair(f"direct paper-sim-feasible {duration:g} s with a bag", "x real time", direct):
            cost = (1.0 / f.median - 1.0 / no_bag) * 1e6 / 1000.0  # us per 1 ms step
            figures.append(Figure(f.name, f.unit, f.samples, anchor_name=f.anchor_name, anchor=f.anchor,
                                  note=f"the bag costs {cost:.1f} us per step (8.3 messages)"))  # fmt: skip
        figures.append(Figure(f"direct paper-sim-feasible {duration:g} s, no bag", "x real time",
                              tuple(direct["no bag"])))  # fmt: skip
        if recorder:
            from benchmarks.run_recorder import fly_bag

            fly_bag("paper-sim-feasible", work / "source", duration=duration)
            figures += _recorder(work / "source", repeat, work)
    return figures


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="2 s flights, one repeat")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-recorder", action="store_true", help="skip the recorder-process figures")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    figures = measure(quick=args.quick, repeat=args.repeat, recorder=not args.no_recorder)
    emit(figures, args.json, benchmark="bag_writer", quick=args.quick, repeat=args.repeat)
    return 0


if __name__ == "__main__":
    sys.exit(main())
