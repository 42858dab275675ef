"""A node's health as it reports it on ``/diagnostics``: the level and the message, pure (no rclpy).

Every node of the graph reports periodically what went wrong since its last report. The level:

- ERROR while something is wrong now: a failure the node reports (the plant left its envelope),
  an input that has delivered only invalid messages for more than :data:`STARVED_AFTER` s, an
  endpoint of another node with incompatible QoS, or a conflicting message on a lockstep input
  since the last report (two publishers sent one step: the step may have used the other's);
- WARN when input messages were rejected or lockstep steps timed out since the last report, while
  a lockstep input has more than one publisher, and while a ready node has had no input at all;
- OK otherwise.

The node gathers the facts (counts, its inputs, the graph) and publishes the result as a
``diagnostic_msgs/DiagnosticStatus`` (``quad_ros.rosnode``).
"""

from __future__ import annotations

import enum
from collections.abc import Iterable, Mapping, Sequence
from typing import NamedTuple

from quad_common.validate import Reason

__all__ = ["STARVED_AFTER", "Counts", "Level", "assess", "starved", "status_values", "tally"]

STARVED_AFTER = 1.0
"""Wall time after which an input that has delivered only invalid messages (since its last valid
one, or since the start) makes the node's diagnostics level ERROR, s."""


class Level(enum.IntEnum):
    """The level of a report (``diagnostic_msgs/DiagnosticStatus``'s OK, WARN, ERROR)."""

    OK = 0
    WARN = 1
    ERROR = 2


class Counts(NamedTuple):
    """What a node counts for its reports, since the start."""

    rejected: int
    """Input messages dropped."""
    timeouts: int
    """Steps computed after a lockstep timeout."""
    conflicts: int
    """Lockstep input messages that conflicted with the one taken for their step."""

    def since(self, last: Counts) -> Counts:
        """The counts added since ``last``."""
        return Counts(
            self.rejected - last.rejected, self.timeouts - last.timeouts, self.conflicts - last.conflicts
        )


def tally(rejected: Mapping[str, Mapping[Reason, int]], timeouts: int) -> Counts:
    """:class:`Counts` from the dropped messages (topic -> reason -> count) and the timeouts."""
    return Counts(
        sum(n for by_reason in rejected.values() for n in by_reason.values()),
        timeouts,
        sum(by.get(Reason.STAMP_CONFLICT, 0) for by in rejected.values()),
    )


def starved(invalid_since: Mapping[str, float], now: float, after: float = STARVED_AFTER) -> list[str]:
    """One line per input that has delivered only invalid messages for more than ``after`` s:
    ``invalid_since`` maps a topic to the time (s, any monotonic clock, as ``now``) of its first
    invalid message since its last valid one."""
    return [
        f"{topic}: only invalid messages for {now - since:.1f} s"
        for topic, since in sorted(invalid_since.items())
        if now - since > after
    ]


def assess(
    errors: Iterable[str],
    new: Counts,
    shared: Sequence[tuple[str, int]] = (),
    no_input: Sequence[str] = (),
) -> tuple[Level, str]:
    """The level and message of a report.

    Args:
        errors: what is wrong now, in the order the message names them (the node's failure, the
            starved inputs, the incompatible endpoints).
        new: the counts since the last report (:meth:`Counts.since`).
        shared: (topic, publishers) of each lockstep input that more than one publisher feeds.
        no_input: a ready lockstep node that has had no input yet: each input, with its publishers.
    """
    errors = list(errors)
    if new.conflicts:
        errors.append(
            f"{new.conflicts} conflicting messages (a second publisher sent a step of a lockstep input)"
        )
    if errors:
        return Level.ERROR, "; ".join(errors)
    if not (new.rejected or new.timeouts or shared or no_input):
        return Level.OK, "ok"
    parts = [f"{topic}: {n} publishers on a lockstep input" for topic, n in shared]
    if no_input:
        parts.append(f"no input yet: {', '.join(no_input)}")
    if new.rejected or new.timeouts:
        counted = f"{new.rejected} input messages rejected, {new.timeouts} lockstep timeouts"
        parts.insert(0, counted + " since the last report")
    return Level.WARN, "; ".join(parts)


def status_values(
    *,
    steps: int,
    last_step_ns: int,
    counts: Counts,
    rejected: Mapping[str, Mapping[Reason, int]],
    publishers: Mapping[str, int],
    incompatible: Mapping[tuple[str, str], str],
) -> list[tuple[str, str]]:
    """The (key, value) pairs every node's report carries: steps computed, the last step's time
    (s; 0 before the first), the timeouts and rejected messages (in all, then by topic and
    reason), each input's publishers now and each incompatible endpoint's QoS policy."""
    values = [
        ("steps computed", str(steps)),
        ("last step time", f"{max(last_step_ns, 0) * 1e-9:.9f}"),
        ("lockstep timeouts", str(counts.timeouts)),
        ("rejected messages", str(counts.rejected)),
    ]
    for topic in sorted(rejected):
        for reason, n in sorted(rejected[topic].items(), key=lambda item: item[0].value):
            values.append((f"rejected {topic}: {reason.value}", str(n)))
    for topic, n in sorted(publishers.items()):
        values.append((f"publishers {topic}", str(n)))
    for (topic, side), policy in sorted(incompatible.items()):
        values.append((f"incompatible QoS {topic} ({side})", policy))
    return values
