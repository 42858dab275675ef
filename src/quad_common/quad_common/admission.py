"""Which input message a node takes: the admission rule of one subscription, pure (no rclpy).

A node of the graph receives each input's messages decoded (wire value and header frame id) and
decides, before its gate or handler sees one, whether to take it. In lockstep
(:func:`admit_lockstep`) the message must be its producer's next one
(:class:`quad_common.lockstep.StampSequence`) and valid (:mod:`quad_common.validate`); an invalid
one whose stamp is the producer's next still says that the producer reached that step
(:meth:`quad_common.lockstep.Gate.offer_unusable`). Free-running (:func:`admit_free`) the stamp
must lie between the newest one taken and the node's clock. The node applies the
:class:`Admission`: it takes the message into the sequence and offers it, or counts the drop by
topic and reason.

The rule decides; it changes nothing (the sequence is advanced by the caller) and asks the graph
whether the contract's producer is a topic's only publisher (``sole_producer``, a query of the
ROS graph) only when the answer matters.
"""

from __future__ import annotations

import enum
from collections.abc import Callable
from typing import Any, NamedTuple

from quad_common.lockstep import Arrival, Gate, StampSequence
from quad_common.validate import Checker, Reason

__all__ = ["Admission", "Verdict", "admit_free", "admit_lockstep", "resumes_after_timeout"]


class Verdict(enum.Enum):
    """What the node does with a message."""

    TAKE = "take"
    """Valid, and (lockstep) its producer's next: the sequence takes it, the gate or handler gets it."""
    UNUSABLE = "unusable"
    """Lockstep: invalid, but at its producer's next stamp: counted as the producer's fault, the
    sequence takes the stamp and the gate holds the previous value for it."""
    DROP = "drop"
    """Not taken: counted by topic and :attr:`Admission.reason`."""
    IGNORE = "ignore"
    """Lockstep: a copy of the message taken last (same stamp, same content read): nothing to do."""


class Admission(NamedTuple):
    """The decision on one message."""

    verdict: Verdict
    reason: Reason | None = None
    """Why it is counted (:attr:`Verdict.DROP`, :attr:`Verdict.UNUSABLE`)."""
    detail: str = ""
    """What the log says of it (the field and the value, or the stamp against the sequence)."""
    producer: bool = False
    """A counted message that may be the producer's own (its content failed at a sound stamp): only
    those make an input *starved* (:func:`quad_common.health.starved`)."""


_TAKE = Admission(Verdict.TAKE)
_IGNORE = Admission(Verdict.IGNORE)
_SAME_STEP = (Arrival.REPEATED, Arrival.CONFLICT)
_ARRIVAL_REASON = {
    Arrival.PAST: Reason.STAMP_PAST,
    Arrival.AHEAD: Reason.STAMP_AHEAD,
    Arrival.CONFLICT: Reason.STAMP_CONFLICT,
}


def resumes_after_timeout(gate: Gate, key: str, stamp_ns: int, ahead_ns: int) -> bool:
    """Whether a stamp ahead of input ``key``'s sequence may resume it because a lockstep timeout
    went on without that input (:meth:`Gate.is_lost`) and the stamp lies within ``ahead_ns`` (ns)
    of the gate's next step: the producer's messages in between will never come."""
    return gate.is_lost(key) and stamp_ns <= gate.next_k * gate.step_ns + ahead_ns


def admit_lockstep(
    value: Any,
    frame_id: str | None,
    stamp_ns: Any,
    used: Any,
    sequence: StampSequence,
    *,
    check: Checker,
    check_whole: Checker,
    sole_producer: Callable[[], bool],
    resumes: Callable[[int], bool],
) -> Admission:
    """The lockstep decision on one decoded message of an input.

    Args:
        value: the wire value; ``frame_id``: its header's frame id (None: no header).
        stamp_ns: its stamp (ns; judged against ``sequence`` only when a whole number >= 0, else
            left to ``check``).
        used: what the node reads of it (a second copy of the last step that differs elsewhere is
            no conflict).
        sequence: the producer's stamp sequence on this topic (not changed here).
        check: the node's check of what it reads; ``check_whole``: the check of the whole message
            (a first message on a shared topic must pass it).
        sole_producer: whether the contract's producer is the topic's only publisher now (asked
            only when the decision depends on it).
        resumes: whether a stamp ahead on the producer's grid resumes the sequence after a lockstep
            timeout (:func:`resumes_after_timeout`).

    A stamp ahead on the grid resumes the sequence when the producer is the only publisher or
    after a timeout that lost this input; any other stamp that is not the next one is dropped
    whatever its content (a copy of the last step is judged by its content first: an invalid
    copy is only that, a valid one that differs is a conflict, an equal one is ignored). While
    the producer is not the only publisher, an input's first message must be valid as a whole
    message: another publisher's stamp-0 messages cannot start the run in its place. An invalid
    message at a sound stamp is the producer's (:attr:`Verdict.UNUSABLE`) once the sequence has
    started, or when the producer is the only publisher.
    """
    if type(stamp_ns) is int and stamp_ns >= 0:
        arrival = sequence.classify(stamp_ns, used)
        if arrival is not Arrival.NEXT and not (
            arrival is Arrival.AHEAD and sequence.on_grid(stamp_ns) and (resumes(stamp_ns) or sole_producer())
        ):
            fault = check(value, frame_id, None, None) if arrival in _SAME_STEP else None
            if fault is None and arrival is Arrival.REPEATED:
                return _IGNORE
            if fault is not None:
                detail = f"{fault.field} in {value!r} (frame {frame_id!r})"
                return Admission(Verdict.DROP, fault.reason, detail)
            detail = f"stamp_ns {stamp_ns} (the producer's next: {sequence.expected})"
            return Admission(Verdict.DROP, _ARRIVAL_REASON[arrival], detail)
    fault = check(value, frame_id, None, None)
    if fault is None and not sequence.started and not sole_producer():
        fault = check_whole(value, frame_id, None, None)
        if fault is not None:  # not the producer's: it does not start the sequence
            return Admission(
                Verdict.DROP, fault.reason, f"{fault.field} in {value!r} (first message, shared topic)"
            )
    if fault is None:
        return _TAKE
    ours = fault.stamp_usable and (sequence.started or sole_producer())
    detail = f"{fault.field} in {value!r} (frame {frame_id!r})"
    return Admission(Verdict.UNUSABLE if ours else Verdict.DROP, fault.reason, detail, producer=ours)


def admit_free(
    value: Any, frame_id: str | None, now_ns: int | None, newest_ns: int | None, check: Checker
) -> Admission:
    """The free-running decision on one decoded message: dropped while the node's time is unknown
    (``now_ns`` None: no ``/clock`` yet on simulated time), or when ``check`` (with the node's
    clock ``now_ns`` and the newest stamp taken ``newest_ns``, ns) fails; taken otherwise. A
    content fault at a sound stamp counts against the producer."""
    if now_ns is None:
        return Admission(Verdict.DROP, Reason.BEFORE_START, f"{value!r} (no /clock yet)")
    fault = check(value, frame_id, now_ns, newest_ns)
    if fault is None:
        return _TAKE
    detail = f"{fault.field} in {value!r} (frame {frame_id!r})"
    return Admission(Verdict.DROP, fault.reason, detail, producer=fault.stamp_usable)
