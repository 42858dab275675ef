"""The lockstep rule (quad_common.lockstep.Gate) against the schedule's definition."""

from __future__ import annotations

import random

import pytest

from quad_common.lockstep import Gate, InputSpec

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
