"""How far apart two bags of the same scenario are, number for number.

Two runs of one scenario on two plants (``--plant quadsim`` and ``--plant rotorpy``) publish the
same topics at the same stamps; :func:`bag_difference` pairs their messages by topic and stamp and
gives, per topic, the largest absolute difference over every numeric field of the message (every
float and integer of the rclpy message, recursively: pose, twist, covariances, velocities...;
strings such as frame ids must be equal). A message present in one bag and not in the other is
counted, never skipped silently.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Iterator
from typing import Any, NamedTuple

from quadsim.bags.reader import BagReader
from quadsim.bags.rosmsg import deserialize

__all__ = ["TopicDifference", "bag_difference", "numeric_fields"]


class TopicDifference(NamedTuple):
    """One topic of two bags, compared."""

    compared: int
    """Messages present in both (paired by header stamp)."""
    only_a: int
    """Messages (stamps) only in the first bag."""
    only_b: int
    """Messages (stamps) only in the second bag."""
    max_abs: float
    """Largest |a - b| over every numeric field of the paired messages (0 when none)."""
    field: str
    """Where that largest difference is (field path of the message)."""
    stamp_ns: int
    """Its stamp, ns (-1 when nothing was compared)."""
    text_differs: int
    """Paired messages whose string fields differ."""


def numeric_fields(msg: Any, prefix: str = "") -> Iterator[tuple[str, Any]]:
    """``(field path, value)`` of every leaf of an rclpy message (numbers, and strings as such)."""
    if hasattr(msg, "get_fields_and_field_types"):
        for name in msg.get_fields_and_field_types():
            yield from numeric_fields(getattr(msg, name), f"{prefix}{name}.")
        return
    if isinstance(msg, (str, bytes)):
        yield prefix.rstrip("."), msg
        return
    if isinstance(msg, (int, float, bool)):
        yield prefix.rstrip("."), msg
        return
    if isinstance(msg, Iterable):
        for i, item in enumerate(msg):
            yield from numeric_fields(item, f"{prefix}{i}.")


def _stamp(msg: Any, log_ns: int) -> int:
    header = getattr(msg, "header", None)
    st = header.stamp if header is not None else getattr(msg, "clock", None)
    return st.sec * 1_000_000_000 + st.nanosec if st is not None else log_ns


def _by_stamp(reader: BagReader, topics: set[str] | None) -> dict[str, dict[int, Any]]:
    out: dict[str, dict[int, Any]] = {}
    for topic, type_name, log_ns, data in reader.messages(topics):
        msg = deserialize(type_name, data)
        out.setdefault(topic, {})[_stamp(msg, log_ns)] = msg
    return out


def bag_difference(
    a: str | os.PathLike[str], b: str | os.PathLike[str], topics: Iterable[str] | None = None
) -> dict[str, TopicDifference]:
    """Per topic of either bag (or of ``topics``), how the two bags differ (see the module)."""
    wanted = set(topics) if topics is not None else None
    with BagReader(a) as ra, BagReader(b) as rb:
        ma, mb = _by_stamp(ra, wanted), _by_stamp(rb, wanted)
    out: dict[str, TopicDifference] = {}
    for topic in sorted(set(ma) | set(mb)):
        xa, xb = ma.get(topic, {}), mb.get(topic, {})
        both = sorted(set(xa) & set(xb))
        worst, where, at, texts = 0.0, "", -1, 0
        for stamp in both:
            text_bad = False
            for (name, va), (_, vb) in zip(numeric_fields(xa[stamp]), numeric_fields(xb[stamp]), strict=True):
                if isinstance(va, (str, bytes)):
                    text_bad |= va != vb
                    continue
                d = abs(float(va) - float(vb))
                if math.isnan(d):
                    d = 0.0 if math.isnan(float(va)) and math.isnan(float(vb)) else math.inf
                if d > worst or at < 0:
                    worst, where, at = d, name, stamp
            texts += text_bad
        out[topic] = TopicDifference(
            len(both), len(set(xa) - set(xb)), len(set(xb) - set(xa)), worst, where, at, texts
        )
    return out
