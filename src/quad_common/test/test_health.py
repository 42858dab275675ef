"""quad_common.health: the level and message of a node's /diagnostics report, without rclpy."""

from __future__ import annotations

from quad_common.health import STARVED_AFTER, Counts, Level, assess, starved, status_values, tally
from quad_common.validate import Reason

NONE = Counts(0, 0, 0)


def test_levels_match_diagnostic_status() -> None:
    # diagnostic_msgs/DiagnosticStatus: OK 0, WARN 1, ERROR 2 (quad_ros.rosnode maps them).
    assert (Level.OK, Level.WARN, Level.ERROR) == (0, 1, 2)


def test_nothing_new_is_ok() -> None:
    assert assess([], NONE) == (Level.OK, "ok")


def test_new_rejections_or_timeouts_warn_with_their_counts() -> None:
    assert assess([], Counts(3, 0, 0)) == (
        Level.WARN,
        "3 input messages rejected, 0 lockstep timeouts since the last report",
    )
    assert assess([], Counts(0, 2, 0))[0] is Level.WARN


def test_shared_inputs_and_no_input_warn_the_counts_first() -> None:
    level, message = assess([], Counts(1, 1, 0), [("/quad/odom", 2)], ["/quad/reference (0 publishers)"])
    assert level is Level.WARN
    assert message == (
        "1 input messages rejected, 1 lockstep timeouts since the last report; "
        "/quad/odom: 2 publishers on a lockstep input; no input yet: /quad/reference (0 publishers)"
    )
    shared = assess([], NONE, [("/quad/odom", 2)])
    assert shared == (Level.WARN, "/quad/odom: 2 publishers on a lockstep input")


def test_errors_and_new_conflicts_are_errors_whatever_else() -> None:
    assert assess(["plant left its envelope"], Counts(5, 5, 0), [("/quad/odom", 2)]) == (
        Level.ERROR,
        "plant left its envelope",
    )
    assert assess(["a", "b"], Counts(0, 0, 2)) == (
        Level.ERROR,
        "a; b; 2 conflicting messages (a second publisher sent a step of a lockstep input)",
    )


def test_counts_since_the_last_report() -> None:
    rejected = {
        "/quad/odom": {Reason.NOT_FINITE: 2, Reason.STAMP_CONFLICT: 1},
        "/quad/reference": {Reason.MALFORMED: 4},
    }
    counts = tally(rejected, timeouts=3)
    assert counts == Counts(rejected=7, timeouts=3, conflicts=1)
    assert counts.since(Counts(5, 3, 0)) == Counts(2, 0, 1)


def test_an_input_is_starved_after_only_invalid_messages_for_longer_than_the_limit() -> None:
    since = {"/quad/odom": 10.0, "/quad/reference": 10.0 + STARVED_AFTER / 2}
    assert starved(since, 10.0 + STARVED_AFTER) == []  # exactly the limit: not yet
    assert starved(since, 11.25) == ["/quad/odom: only invalid messages for 1.2 s"]
    assert starved(since, 11.25, after=0.5) == [
        "/quad/odom: only invalid messages for 1.2 s",
        "/quad/reference: only invalid messages for 0.8 s",
    ]


def test_status_values_in_order() -> None:
    values = status_values(
        steps=42,
        last_step_ns=-1,
        counts=Counts(3, 1, 0),
        rejected={"/quad/odom": {Reason.WRONG_FRAME: 1, Reason.NOT_FINITE: 2}},
        publishers={"odom": 1, "attitude_setpoint": 2},
        incompatible={("/quad/odom", "subscription"): "RELIABILITY"},
    )
    assert values == [
        ("steps computed", "42"),
        ("last step time", "0.000000000"),
        ("lockstep timeouts", "1"),
        ("rejected messages", "3"),
        ("rejected /quad/odom: not finite", "2"),
        ("rejected /quad/odom: wrong frame", "1"),
        ("publishers attitude_setpoint", "2"),
        ("publishers odom", "1"),
        ("incompatible QoS /quad/odom (subscription)", "RELIABILITY"),
    ]
    assert status_values(
        steps=1, last_step_ns=1_500_000, counts=NONE, rejected={}, publishers={}, incompatible={}
    )[1] == ("last step time", "0.001500000")
