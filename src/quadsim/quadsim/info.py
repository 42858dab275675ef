"""``quadsim info BAG``: what a bag holds, how regular it is, and what was lost or recovered.

Works on any rosbag2 MCAP bag (ours from any mode, or ``ros2 bag record`` of the same topics).
Per topic: type, message count, rate, and the gaps in its stamps. The stamp of a message is its
header stamp (every contract type starts with one; ``/clock`` carries its time) when the bytes
have one, otherwise its log time. A gap is a missing multiple of the topic's period (the median
interval between consecutive stamps); a stamp that goes back or repeats is counted separately.
A bag whose writer did not finish (killed, disk full, file cut short) is read up to its last
complete chunk; the output then says how many messages and seconds were recovered and that the
end is missing.
"""

from __future__ import annotations

import itertools
import statistics
from dataclasses import dataclass
from pathlib import Path

import yaml

from quadsim.bag import BagReader

__all__ = ["BagInfo", "TopicInfo", "bag_info", "format_info"]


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

    @property
    def duration_s(self) -> float:
        return self.end_s - self.start_s


def _stamp(data: bytes, fallback: int) -> int:
    if len(data) >= 12 and data[0] == 0 and data[1] in (1, 3):
        sec = int.from_bytes(data[4:8], "little", signed=True)
        nsec = int.from_bytes(data[8:12], "little")
        if sec >= 0 and nsec < 1_000_000_000:
            return sec * 1_000_000_000 + nsec
    return fallback


def bag_info(path: str | Path) -> BagInfo:
    """Read ``path`` (a bag directory or an .mcap file) and describe it.

    Raises:
        quadsim.bag.BagError: the path is missing or not a bag.
    """
    with BagReader(path) as reader:
        stamps: dict[str, list[int]] = {}
        types: dict[str, str] = {t.name: t.type for t in reader.topics()}
        count = 0
        for topic, type_name, log_time, data in reader.messages():
            stamps.setdefault(topic, []).append(_stamp(bytes(data[:12]), log_time))
            types.setdefault(topic, type_name)
            count += 1
        custom = reader.custom_data
        recovered = reader.recovered
        start, end = reader.start_ns, reader.end_ns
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
    )


def format_info(info: BagInfo) -> str:
    """The report as text."""
    lines = [f"bag       {info.path}"]
    if info.scenario is not None:
        lines.append(f"scenario  {info.scenario}  controller {info.controller}  mode {info.mode}")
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
