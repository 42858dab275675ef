"""``quadsim info BAG``: what a bag holds, how regular it is, and what was lost or recovered.

Works on any rosbag2 MCAP bag (ours from any mode, or ``ros2 bag record`` of the same topics).
Per topic: type, message count, rate, and the gaps in its stamps. The stamp of a message is its
header stamp (every contract type starts with one; ``/clock`` carries its time) when the bytes
have one, otherwise its log time. A gap is a missing multiple of the topic's period (the median
interval between consecutive stamps); a stamp that goes back or repeats is counted separately.
A bag whose writer did not finish (killed, disk full, file cut short) is read up to its last
complete chunk; the output then says how many messages and seconds were recovered and that the
end is missing. A damaged bag (a chunk that fails its CRC, a broken record, a damaged summary or
metadata.yaml, messages that are not what their schema says) is read around the damage: the
output lists each damaged part (file, byte offset, what is wrong, messages lost there) and how
many of the messages the summary counts were lost.

While a bag is read, :class:`LoadProgress` draws a one-line progress bar on stderr when stderr
is a terminal (nothing otherwise: pipes, files and tests stay clean); ``quadsim analyze`` uses it
too.
"""

from __future__ import annotations

import itertools
import json
import shutil
import statistics
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

import yaml

from quad_common.cdr import CdrDecodeError, leading_stamp_ns
from quadsim.bags.reader import BagReader

__all__ = ["BagInfo", "LoadProgress", "TopicInfo", "bag_info", "format_info"]

PROGRESS_STEPS = 200
"""Redraws of the progress bar over a whole bag at most (every 0.5 %)."""
PROGRESS_MIN_MESSAGES = 20_000
"""Bags with fewer messages are read too fast for a bar to be worth drawing."""


class LoadProgress:
    """A one-line progress bar of a bag being read, on ``stream`` (default: ``sys.stderr`` at the
    time of the call), drawn only when the stream is a terminal and the bag holds at least
    :data:`PROGRESS_MIN_MESSAGES` messages::

        loading run [###################.................]  52%   86601/166534 messages    0.7 s

    The line is rewritten in place (``\\r``) every ``total / PROGRESS_STEPS`` messages; :meth:`close`
    draws the final count and ends the line, as does leaving the context (also on an error, so that
    its message starts a line).
    The reading loop calls :meth:`update` only when its count reaches :attr:`next_at` (-1 when
    nothing is drawn): one integer comparison per message::

        with LoadProgress("run", reader.message_count) as progress:
            at = progress.next_at
            for n, message in enumerate(reader.messages(), 1):
                if n == at:
                    at = progress.update(n)
                ...
            progress.close(n)

    Args:
        label: what is read (the bag's name).
        total: messages in the bag (from its summary, or counted by the recovery scan).
    """

    def __init__(self, label: str, total: int, stream: TextIO | None = None) -> None:
        self.label = label
        self.total = int(total)
        self.stream = sys.stderr if stream is None else stream
        try:
            tty = bool(self.stream.isatty())
        except (AttributeError, ValueError, OSError):  # no isatty, or a closed stream
            tty = False
        self.enabled = tty and self.total >= PROGRESS_MIN_MESSAGES
        self.every = max(1, self.total // PROGRESS_STEPS)
        self.next_at = self.every if self.enabled else -1
        """Message count at which :meth:`update` is to be called next (-1: never)."""
        self.drawn = False
        self._t0 = time.monotonic()

    def line(self, done: int, width: int = 80) -> str:
        """The bar after ``done`` messages, at most ``width - 1`` characters (no ``\\r``)."""
        done = min(max(done, 0), self.total)
        total = max(self.total, 1)
        percent = 100 * done // total  # integers: 1450 of 5000 is 29 %, not int(100 * 0.29) = 28
        digits = len(str(self.total))
        tail = (
            f" {percent:3d}%  {done:>{digits}d}/{self.total} messages  {time.monotonic() - self._t0:5.1f} s"
        )
        head = f"loading {self.label} "
        room = width - 1 - len(head) - len(tail) - 2
        bar = ""
        if room >= 10:
            n = min(40, room)
            filled = n * done // total
            bar = "[" + "#" * filled + "." * (n - filled) + "]"
        return (head + bar + tail)[: width - 1]

    def update(self, done: int) -> int:
        """Redraw the bar after ``done`` messages; returns the next count to call at."""
        if not self.enabled:
            return -1
        width = shutil.get_terminal_size((80, 24)).columns
        self.stream.write("\r" + self.line(done, width))
        self.stream.flush()
        self.drawn = True
        self.next_at = done + self.every if done < self.total else -1
        return self.next_at

    def close(self, done: int | None = None) -> None:
        """Draw the final state (``done`` messages, default all) and end the line."""
        if not self.enabled:
            return
        self.update(self.total if done is None else done)
        self.stream.write("\n")
        self.stream.flush()
        self.enabled = False
        self.next_at = -1

    def __enter__(self) -> LoadProgress:
        return self

    def __exit__(self, *exc: object) -> None:
        if exc[0] is not None and self.enabled:  # an error: end the line where it stopped
            if self.drawn:
                self.stream.write("\n")
                self.stream.flush()
            self.enabled = False
            return
        self.close()


@dataclass(frozen=True)
class TopicInfo:
    """One topic of a bag."""

    name: str
    type_name: str
    count: int
    rate_hz: float
    """Messages per second over the topic's own span (0 for fewer than two)."""
    period_s: float
    """Median stamp interval, s (0 if unknown)."""
    gaps: int
    """Missing messages by the stamp grid."""
    disorder: int
    """Stamps that repeat or go back."""
    first_s: float
    last_s: float


@dataclass(frozen=True)
class BagInfo:
    """A bag as ``quadsim info`` reports it."""

    path: Path
    recovered: bool
    """The writer did not finish: read up to the last complete chunk."""
    messages: int
    start_s: float
    end_s: float
    topics: tuple[TopicInfo, ...]
    scenario: str | None
    """Scenario name from the bag's metadata (None: not a quadsim bag)."""
    controller: str | None
    mode: str | None
    scenario_duration_s: float | None
    """Duration the scenario asked for, s (to say how much of the run is in the bag)."""
    failsafe_modes: tuple[tuple[float, str, str], ...] = ()
    """Failsafe mode changes stored by quadsim (t s, loop, mode)."""
    damage: tuple[str, ...] = ()
    """One line per damaged part (:class:`quadsim.bags.reader.Damage`)."""
    lost: int | None = None
    """Messages the summary counts that could not be read (None: not known, no summary)."""
    plant: str | None = None
    """The plant that flew (``quadsim.plant``: ``quadsim``, ``rotorpy 3.0.0``; None: not stored)."""
    pace: str | None = None
    """``quadsim.pace``: ``lockstep`` or ``free-running at Rx real time`` (None: not stored)."""

    @property
    def duration_s(self) -> float:
        return self.end_s - self.start_s


def _label(path: Path) -> str:
    """A bag's name for the progress bar: the directory's name, or a file's stem."""
    return path.stem if path.suffix == ".mcap" else path.name


def _stamp(data: bytes | memoryview, fallback: int) -> int:
    """The message's leading stamp, ns, or ``fallback`` (its log time) when it has none."""
    try:
        return leading_stamp_ns(data)
    except CdrDecodeError:
        return fallback


def bag_info(path: str | Path) -> BagInfo:
    """Read ``path`` (a bag directory or an .mcap file) and describe it.

    Raises:
        quadsim.bags.format.BagError: the path is missing or not a bag.
    """
    with BagReader(path) as reader:
        types: dict[str, str] = {t.name: t.type for t in reader.topics()}
        stamps: dict[str, list[int]] = {name: [] for name in types}
        count = 0
        with LoadProgress(_label(reader.path), reader.message_count) as progress:
            at = progress.next_at
            for count, (topic, type_name, log_time, data) in enumerate(reader.messages(check=True), 1):
                if count == at:
                    at = progress.update(count)
                s = stamps.get(topic)
                if s is None:
                    s = stamps[topic] = []
                    types.setdefault(topic, type_name)
                s.append(_stamp(data[:12], log_time))
            progress.close(count)
        custom = reader.custom_data
        recovered = reader.recovered
        start, end = reader.start_ns, reader.end_ns
        damage = tuple(str(d) for d in reader.damage)
        lost = reader.lost
    topics = []
    for name, type_name in types.items():
        s = stamps.get(name, [])
        period = 0
        gaps = disorder = 0
        if len(s) >= 2:
            diffs = [b - a for a, b in itertools.pairwise(s)]
            positive = [d for d in diffs if d > 0]
            period = int(statistics.median(positive)) if positive else 0
            for d in diffs:
                if d <= 0:
                    disorder += 1
                elif period and d > period * 1.5:
                    gaps += round(d / period) - 1
        span = (s[-1] - s[0]) * 1e-9 if len(s) >= 2 else 0.0
        topics.append(
            TopicInfo(
                name,
                type_name,
                len(s),
                (len(s) - 1) / span if span > 0 else 0.0,
                period * 1e-9,
                gaps,
                disorder,
                s[0] * 1e-9 if s else 0.0,
                s[-1] * 1e-9 if s else 0.0,
            )
        )
    duration = None
    if "quadsim.scenario" in custom:
        try:
            duration = float(yaml.safe_load(custom["quadsim.scenario"]).get("duration"))
        except (yaml.YAMLError, AttributeError, TypeError, ValueError):
            duration = None
    return BagInfo(
        Path(path),
        recovered,
        count,
        start * 1e-9,
        end * 1e-9,
        tuple(topics),
        custom.get("quadsim.scenario_name"),
        custom.get("quadsim.controller"),
        custom.get("quadsim.mode"),
        duration,
        _modes(custom.get("quadsim.failsafe_modes")),
        damage,
        lost,
        custom.get("quadsim.plant"),
        custom.get("quadsim.pace"),
    )


def _modes(text: str | None) -> tuple[tuple[float, str, str], ...]:
    try:
        return tuple((float(t), str(loop), str(mode)) for t, loop, mode in json.loads(text or "[]"))
    except (ValueError, TypeError):
        return ()


def format_info(info: BagInfo) -> str:
    """The report as text."""
    lines = [f"bag       {info.path}"]
    if info.scenario is not None:
        line = f"scenario  {info.scenario}  controller {info.controller}  mode {info.mode}"
        for key, value in (("plant", info.plant), ("pace", info.pace)):
            line += f"  {key} {value}" if value is not None else ""
        lines.append(line)
    else:
        lines.append("scenario  (none stored: not recorded by quadsim)")
    lines.append(
        f"messages  {info.messages}   from {info.start_s:.3f} s to {info.end_s:.3f} s "
        f"({info.duration_s:.3f} s)"
    )
    if info.recovered:
        lines.append(
            f"RECOVERED: the bag was not closed (writer killed or file cut short); read up to its last "
            f"complete chunk: {info.messages} messages, {info.duration_s:.3f} s. The end is missing."
        )
        if info.scenario_duration_s:
            lines.append(f"           the scenario asked for {info.scenario_duration_s:g} s")
    if info.damage:
        lost = "" if not info.lost else f"; {info.lost} of the messages its summary counts are lost"
        lines.append(f"DAMAGED: {len(info.damage)} part{'s' if len(info.damage) != 1 else ''} of the bag "
                     f"cannot be used; what is readable is reported{lost}:")  # fmt: skip
        lines.extend(f"  {d}" for d in info.damage)
    if info.failsafe_modes:
        changes = ", ".join(f"{loop} {mode} at {t:.3f} s" for t, loop, mode in info.failsafe_modes)
        lines.append(f"failsafe  {changes}")
    lines.append(f"{'topic':42} {'type':42} {'count':>7} {'rate Hz':>9} {'gaps':>5} {'disorder':>8}")
    for t in info.topics:
        lines.append(
            f"{t.name:42} {t.type_name:42} {t.count:7d} {t.rate_hz:9.2f} {t.gaps:5d} {t.disorder:8d}"
        )
    lost = sum(t.gaps for t in info.topics)
    lines.append(
        "no gaps in any topic's stamps" if lost == 0 else f"{lost} messages missing by the stamp grids"
    )
    return "\n".join(lines)
