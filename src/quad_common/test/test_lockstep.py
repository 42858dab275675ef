"""The lockstep rule (quad_common.lockstep.Gate) against the schedule's definition."""

from __future__ import annotations

import random

import pytest

from quad_common.lockstep import Arrival, Gate, InputSpec, StampSequence

STEP = 1_000_000


def _gate(**kw) -> Gate:
    return Gate(STEP, 2, [InputSpec("odom", 3), InputSpec("sp", 10)], **kw)


def test_waits_for_the_latest_message_due_at_or_before_each_step() -> None:
    g = _gate()
    assert not g.ready() and g.waiting_for() == ("odom", "sp")
    g.offer("odom", 0, "o0")
    assert g.waiting_for() == ("sp",)
    g.offer("sp", 0, "s0")
    step = g.take()
    assert (step.k, step.values) == (0, {"odom": "o0", "sp": "s0"})
    # k = 2 needs odom stamped 0 and sp stamped 0, both held: ready at once (run ahead).
    assert g.ready() and g.take().values == {"odom": "o0", "sp": "s0"}
    # k = 4 needs odom stamped 3.
    assert not g.ready() and g.waiting_for() == ("odom",)
    g.offer("odom", 3 * STEP, "o3")
    assert g.take().values == {"odom": "o3", "sp": "s0"}


def test_arrival_order_does_not_change_what_each_step_sees() -> None:
    """Messages of many steps, delivered in random interleavings (each input in stamp order),
    give the same sequence of steps and values as the schedule's definition."""
    rng = random.Random(4)
    end = 200
    expected = [(k, {"odom": f"o{k - k % 3}", "sp": f"s{k - k % 10}"}) for k in range(0, end + 1, 2)]
    for _ in range(20):
        g = _gate(end_k=end)
        streams = {
            "odom": [(k * STEP, f"o{k}") for k in range(0, end + 1, 3)],
            "sp": [(k * STEP, f"s{k}") for k in range(0, end + 1, 10)],
        }
        seen = []
        while any(streams.values()):
            name = rng.choice([n for n, s in streams.items() if s])
            stamp, value = streams[name].pop(0)
            g.offer(name, stamp, value)
            while g.ready():
                st = g.take()
                seen.append((st.k, st.values))
        assert seen == expected
        assert g.finished and not g.ready()


def test_force_goes_on_without_a_missing_input_and_stops_waiting_for_it() -> None:
    g = _gate()
    g.offer("odom", 0, "o0")
    step = g.force()
    assert step.missing == ("sp",) and step.values == {"odom": "o0", "sp": None}
    assert g.missed == {"odom": 0, "sp": 1} and g.forced == 1
    # sp is lost: not waited for until it speaks again.
    assert g.ready()
    g.take()
    g.offer("sp", 0, "s0")  # it speaks again, late
    assert g.waiting_for() == ("odom",)


def test_a_message_older_than_needed_after_a_force_is_counted_late() -> None:
    g = Gate(STEP, 1, [InputSpec("cmd", 1)])
    g.offer("cmd", 0, "c0")
    g.take()
    g.force()  # step 1 forced without cmd 1
    g.offer("cmd", 2 * STEP, "c2")
    g.offer("cmd", STEP, "c1")  # arrives after c2: late
    assert g.late["cmd"] == 1
    assert g.take().values == {"cmd": "c2"}


@pytest.mark.parametrize(
    "kwargs",
    [
        {"step_ns": 0, "decimation": 1, "inputs": []},
        {"step_ns": STEP, "decimation": 0, "inputs": []},
        {"step_ns": STEP, "decimation": 2, "inputs": [], "start_k": 3},
        {"step_ns": STEP, "decimation": 1, "inputs": [InputSpec("a", 1), InputSpec("a", 2)]},
        {"step_ns": STEP, "decimation": 1, "inputs": [InputSpec("a", 0)]},
    ],
)
def test_bad_configuration_is_refused(kwargs) -> None:
    with pytest.raises(ValueError):
        Gate(**kwargs)


# --- invalid messages (quad_common.validate rejected them; their stamps are sound) -------------


def test_a_step_whose_only_message_was_invalid_proceeds_at_once_with_the_previous_value() -> None:
    g = _gate()
    g.offer("odom", 0, "o0")
    g.offer("sp", 0, "s0")
    assert g.take().k == 0 and g.take().k == 2
    # k = 4 needs odom stamped 3: its only message was invalid. The step is ready without a
    # force (no timeout), with odom held at o0; nothing is counted missed.
    assert not g.ready()
    g.offer_unusable("odom", 3 * STEP)
    assert g.ready() and g.waiting_for() == ()
    step = g.take()
    assert (step.k, step.values, step.missing) == (4, {"odom": "o0", "sp": "s0"}, ())
    assert g.missed == {"odom": 0, "sp": 0} and g.forced == 0 and g.unusable == {"odom": 1, "sp": 0}
    # k = 6 needs odom 6: a valid one arrives and is used.
    g.offer("odom", 6 * STEP, "o6")
    assert g.take().values == {"odom": "o6", "sp": "s0"}


def test_an_invalid_first_message_gives_none_until_a_valid_one_arrives() -> None:
    g = Gate(STEP, 1, [InputSpec("cmd", 1)])
    g.offer_unusable("cmd", 0)
    assert g.ready() and g.take().values == {"cmd": None}
    g.offer_unusable("cmd", STEP)
    assert g.take().values == {"cmd": None}
    g.offer("cmd", 2 * STEP, "c2")
    g.offer_unusable("cmd", 3 * STEP)
    assert [g.take().values["cmd"] for _ in range(2)] == ["c2", "c2"]


def test_an_invalid_copy_of_a_held_step_changes_nothing() -> None:
    """A valid message of stamp s, then an invalid one of the same stamp (or an older one): the
    step sees the valid one, nothing is counted late, the buffer does not grow."""
    g = Gate(STEP, 1, [InputSpec("cmd", 1)])
    g.offer("cmd", 0, "c0")
    g.offer("cmd", STEP, "c1")
    g.offer_unusable("cmd", STEP)
    g.offer_unusable("cmd", 0)
    assert g.held() == {"cmd": STEP}
    assert [g.take().values["cmd"] for _ in range(2)] == ["c0", "c1"]
    assert g.late == {"cmd": 0} and g.unusable == {"cmd": 2}
    assert not g.ready()


def test_an_invalid_message_clears_the_lost_mark() -> None:
    """A producer that was forced without (lost) and then speaks, even invalidly, is waited for
    again: its next step waits for its next message."""
    g = Gate(STEP, 1, [InputSpec("a", 1), InputSpec("b", 1)])
    g.offer("a", 0, "a0")
    g.force()  # b lost
    g.offer("a", STEP, "a1")
    g.offer_unusable("b", STEP)
    assert g.take().values == {"a": "a1", "b": None}
    g.offer("a", 2 * STEP, "a2")
    assert g.waiting_for() == ("b",)  # no longer lost: waited for


def test_random_interleavings_with_invalid_messages_hold_the_latest_valid_value() -> None:
    """Each message replaced, at random, by an invalid one of the same stamp: every step sees the
    latest *valid* message stamped at or before its required stamp (None before the first), in
    every arrival interleaving, and no step waits for a timeout."""
    rng = random.Random(11)
    end = 300
    for _ in range(20):
        valid = {
            "odom": {k: rng.random() > 0.3 for k in range(0, end + 1, 3)},
            "sp": {k: rng.random() > 0.3 for k in range(0, end + 1, 10)},
        }

        def latest(name: str, req: int, valid=valid) -> str | None:
            ok = [k for k, v in valid[name].items() if v and k <= req]
            return f"{name[0]}{max(ok)}" if ok else None

        expected = [
            (k, {"odom": latest("odom", k - k % 3), "sp": latest("sp", k - k % 10)})
            for k in range(0, end + 1, 2)
        ]
        g = _gate(end_k=end)
        streams = {name: sorted(v) for name, v in valid.items()}
        seen = []
        while any(streams.values()):
            name = rng.choice([n for n, s in streams.items() if s])
            k = streams[name].pop(0)
            if valid[name][k]:
                g.offer(name, k * STEP, f"{name[0]}{k}")
            else:
                g.offer_unusable(name, k * STEP)
            while g.ready():
                st = g.take()
                seen.append((st.k, st.values))
        assert seen == expected
        assert g.finished and g.forced == 0
        assert sum(g.unusable.values()) == sum(not v for s in valid.values() for v in s.values())


# --- the producer's stamp sequence ---------------------------------------------------------


def test_a_sequence_takes_only_the_producer_s_next_stamp() -> None:
    seq = StampSequence(3 * STEP)
    assert not seq.started and seq.expected == 0
    assert seq.classify(3 * STEP, b"a") is Arrival.AHEAD  # nothing before 0 was taken
    assert seq.classify(0, b"a") is Arrival.NEXT
    seq.take(0, b"a")
    assert seq.started and (seq.expected, seq.last_ns) == (3 * STEP, 0)
    assert seq.classify(0, b"a") is Arrival.REPEATED
    assert seq.classify(0, b"b") is Arrival.CONFLICT
    assert seq.classify(3 * STEP, b"c") is Arrival.NEXT
    assert seq.classify(3 * STEP + 1, b"c") is Arrival.AHEAD  # off the grid, ahead
    assert seq.classify(6 * STEP, b"c") is Arrival.AHEAD
    seq.take(3 * STEP, b"c")
    assert seq.classify(0, b"a") is Arrival.PAST  # behind, and not the last taken
    assert seq.classify(3 * STEP - 1, b"a") is Arrival.PAST


def test_taking_a_stamp_ahead_on_the_grid_resynchronises() -> None:
    seq = StampSequence(2 * STEP)
    seq.take(0, None)
    assert seq.on_grid(8 * STEP) and not seq.on_grid(7 * STEP)
    seq.take(8 * STEP, None)
    assert seq.expected == 10 * STEP and seq.classify(2 * STEP, None) is Arrival.PAST


def test_another_publisher_cannot_move_a_sequence_fed_in_order() -> None:
    """Whatever an outside publisher interleaves (zero, behind, ahead, on the grid or off it, copies),
    a sequence fed the producer's stamps in order takes exactly them, once each; the only foreign
    message it can take is one stamped exactly the producer's next stamp, and then the producer's
    own message of the last such step arrives as a conflict: it is never silent."""
    rng = random.Random(7)
    period = 5 * STEP
    real = [(k * period, ("real", k)) for k in range(200)]
    for _ in range(50):
        foreign = []
        for _ in range(300):
            s = rng.choice([0, rng.randrange(0, 1000 * STEP), rng.randrange(0, 200) * period])
            foreign.append((s, ("foreign", s)))
        arrivals = sorted(
            [(i, x) for i, x in enumerate(real)] + [(rng.uniform(0, 200), x) for x in foreign],
            key=lambda item: item[0],
        )
        seq = StampSequence(period)
        taken, conflicts = [], 0
        for _, (stamp, data) in arrivals:
            a = seq.classify(stamp, data)
            if a is Arrival.NEXT:
                seq.take(stamp, data)
                taken.append((stamp, data))
            conflicts += a is Arrival.CONFLICT and data[0] == "real"
        assert [s for s, _ in taken] == [s for s, _ in real]
        stolen = sum(d[0] == "foreign" for _, d in taken)
        assert (stolen == 0) == (conflicts == 0)


def test_a_sequence_refuses_a_bad_period_or_first_stamp() -> None:
    with pytest.raises(ValueError, match="period_ns"):
        StampSequence(0)
    with pytest.raises(ValueError, match="first_ns"):
        StampSequence(STEP, -1)
