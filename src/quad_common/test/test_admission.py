"""quad_common.admission: which input message a node takes, decided without rclpy."""

from __future__ import annotations

from typing import Any

import pytest

from quad_common.admission import Admission, Verdict, admit_free, admit_lockstep, resumes_after_timeout
from quad_common.lockstep import Gate, InputSpec, StampSequence
from quad_common.validate import Reason, Rejection

MS = 1_000_000
"""One base step, ns."""


def _check(value: Any, frame_id: str | None, now_ns: int | None, newest_ns: int | None) -> Rejection | None:
    """A stand-in for quad_common.validate.checker: a value (stamp, x) is valid when x is finite
    and the frame is "world"; a negative stamp is a stamp fault; free-running, a stamp behind the
    newest or ahead of now."""
    stamp, x = value
    if type(stamp) is not int or stamp < 0:
        return Rejection(Reason.OUT_OF_RANGE, "stamp_ns")
    if newest_ns is not None and stamp < newest_ns:
        return Rejection(Reason.STAMP_PAST, "stamp_ns")
    if now_ns is not None and stamp > now_ns:
        return Rejection(Reason.STAMP_FUTURE, "stamp_ns")
    if frame_id != "world":
        return Rejection(Reason.WRONG_FRAME, "frame_id")
    if x != x:
        return Rejection(Reason.NOT_FINITE, "x")
    return None


def _whole(value: Any, frame_id: str | None, now_ns: int | None, newest_ns: int | None) -> Rejection | None:
    """The whole-message check: also x >= 0 (a field the reader does not read)."""
    return _check(value, frame_id, now_ns, newest_ns) or (
        Rejection(Reason.OUT_OF_RANGE, "x") if value[1] < 0 else None
    )


def _never() -> bool:
    raise AssertionError("the graph was asked whether the producer is alone where it does not matter")


def admit(
    value: tuple[int, float],
    seq: StampSequence,
    *,
    frame: str = "world",
    sole: bool | None = True,
    resumes: bool = False,
) -> Admission:
    return admit_lockstep(
        value,
        frame,
        value[0],
        value,
        seq,
        check=_check,
        check_whole=_whole,
        sole_producer=_never if sole is None else (lambda: sole),
        resumes=lambda stamp: resumes,
    )


def started(at_ns: int = 0, value: tuple[int, float] | None = None) -> StampSequence:
    seq = StampSequence(10 * MS)
    seq.take(at_ns, value if value is not None else (at_ns, 1.0))
    return seq


def test_the_next_valid_message_is_taken_without_asking_the_graph() -> None:
    assert admit((10 * MS, 2.0), started(), sole=None) == Admission(Verdict.TAKE)


def test_a_copy_of_the_last_message_is_ignored_a_different_one_is_a_conflict() -> None:
    assert admit((0, 1.0), started(), sole=None).verdict is Verdict.IGNORE
    conflict = admit((0, 3.0), started(), sole=None)
    assert (conflict.verdict, conflict.reason) == (Verdict.DROP, Reason.STAMP_CONFLICT)
    assert not conflict.producer
    # An invalid copy of the last step is only invalid, not a conflict, and not the producer's.
    bad = admit((0, float("nan")), started(), sole=None)
    assert (bad.verdict, bad.reason, bad.producer) == (Verdict.DROP, Reason.NOT_FINITE, False)
    assert bad.detail.startswith("x in (0, nan)")


def test_a_stamp_behind_the_sequence_is_dropped_whatever_its_content() -> None:
    seq = started(20 * MS)
    got = admit((10 * MS, 1.0), seq, sole=None)
    assert (got.verdict, got.reason, got.producer) == (Verdict.DROP, Reason.STAMP_PAST, False)
    assert got.detail == f"stamp_ns {10 * MS} (the producer's next: {30 * MS})"


@pytest.mark.parametrize(
    ("stamp", "sole", "resumes", "verdict"),
    [
        (30 * MS, True, False, Verdict.TAKE),  # on the grid, the producer alone: resumes
        (30 * MS, False, True, Verdict.TAKE),  # on the grid, after a timeout lost the input
        (30 * MS, False, False, Verdict.DROP),  # another publisher's, ahead
        (35 * MS, True, True, Verdict.DROP),  # off the producer's grid: never its own
    ],
)
def test_a_stamp_ahead_resumes_only_on_the_grid_alone_or_after_a_timeout(
    stamp: int, sole: bool, resumes: bool, verdict: Verdict
) -> None:
    got = admit((stamp, 1.0), started(), sole=sole, resumes=resumes)
    assert got.verdict is verdict
    if verdict is Verdict.DROP:
        assert got.reason is Reason.STAMP_AHEAD


def test_a_first_message_on_a_shared_topic_must_be_valid_as_a_whole() -> None:
    fresh = StampSequence(10 * MS)
    got = admit((0, -1.0), fresh, sole=False)  # valid for the reader, not as a whole message
    assert (got.verdict, got.reason, got.producer) == (Verdict.DROP, Reason.OUT_OF_RANGE, False)
    assert got.detail == "x in (0, -1.0) (first message, shared topic)"
    assert admit((0, -1.0), fresh, sole=True).verdict is Verdict.TAKE  # the producer alone
    assert admit((10 * MS, -1.0), started(), sole=None).verdict is Verdict.TAKE  # once started


def test_an_invalid_message_at_the_next_stamp_is_the_producers_once_it_can_be() -> None:
    got = admit((10 * MS, float("nan")), started(), sole=None)
    assert (got.verdict, got.reason, got.producer) == (Verdict.UNUSABLE, Reason.NOT_FINITE, True)
    assert got.detail == f"x in ({10 * MS}, nan) (frame 'world')"
    # The first message: the producer's only when it is the topic's only publisher.
    assert admit((0, float("nan")), StampSequence(10 * MS), sole=True).verdict is Verdict.UNUSABLE
    first = admit((0, float("nan")), StampSequence(10 * MS), sole=False)
    assert (first.verdict, first.producer) == (Verdict.DROP, False)
    # A wrong frame is a content fault too; a bad stamp says nothing about the producer.
    assert admit((10 * MS, 1.0), started(), frame="map").verdict is Verdict.UNUSABLE
    stamp = admit((-5, 1.0), started(), sole=True)
    assert (stamp.verdict, stamp.reason, stamp.producer) == (Verdict.DROP, Reason.OUT_OF_RANGE, False)


def test_the_decision_changes_nothing() -> None:
    seq = started()
    admit((10 * MS, 2.0), seq)
    admit((10 * MS, float("nan")), seq)
    assert (seq.last_ns, seq.expected) == (0, 10 * MS)


def test_a_stamp_ahead_resumes_after_a_timeout_only_near_the_gates_next_step() -> None:
    gate = Gate(MS, 10, [InputSpec("odom", 10)])
    assert not resumes_after_timeout(gate, "odom", 10 * MS, 5 * MS)  # not lost
    gate.force()  # step 0 without odom: lost; the next step is 10
    assert gate.is_lost("odom")
    assert resumes_after_timeout(gate, "odom", 15 * MS, 5 * MS)
    assert not resumes_after_timeout(gate, "odom", 15 * MS + 1, 5 * MS)


def test_free_running_needs_the_nodes_time_and_a_stamp_within_it() -> None:
    assert admit_free((5, 1.0), "world", 10, None, _check) == Admission(Verdict.TAKE)
    before = admit_free((5, 1.0), "world", None, None, _check)
    assert (before.verdict, before.reason, before.producer) == (Verdict.DROP, Reason.BEFORE_START, False)
    assert before.detail == "(5, 1.0) (no /clock yet)"
    future = admit_free((50, 1.0), "world", 10, None, _check)
    assert (future.reason, future.producer) == (Reason.STAMP_FUTURE, False)
    past = admit_free((5, 1.0), "world", 10, 8, _check)
    assert (past.reason, past.producer) == (Reason.STAMP_PAST, False)
    content = admit_free((5, float("nan")), "world", 10, None, _check)
    assert (content.verdict, content.reason, content.producer) == (Verdict.DROP, Reason.NOT_FINITE, True)
