"""quad_common.cdr and quadsim.bags.schemas' CDR trim beside the libraries' codecs, per contract key.

    .venv/bin/python benchmarks/cdr_codec.py [--number 20000] [--repeat 5] [--json F]

Issue 17: where a library's codec comes within 2x of the hand-made one, the project uses the
library. The libraries are rclpy (``serialize_message``/``deserialize_message``, the C type
support of the message packages) and rosbags 0.11.9 (``serialize_cdr``/``deserialize_cdr`` of its
Jazzy typestore, generated Python). Columns, in us per operation (each the best of --repeat runs of
--number calls, divided by --number), all on the bytes our encoder writes for the same values:

- ``encode``: ``cdr.ENCODE[key](w)`` (wire tuple -> CDR bytes, what every node publishes);
- ``fill+ser``: ``serialize_message(msgs.FILL[key](msg, w))`` into a reused message object (the
  publisher's message path), ``ser``: ``serialize_message(msg)`` alone;
- ``rb ser``: rosbags' ``serialize_cdr(obj)`` of an object built beforehand (a lower bound of its
  path: building the object from the wire tuple is not counted);
- ``decode``: ``cdr.DECODE[key](b)`` (fast path), ``general``: the general reader alone (what
  another publisher's message costs);
- ``deser+from``: ``msgs.FROM_MSG[key](deserialize_message(b, cls))`` (the subscriber's message
  path), ``rb deser+from``: ``msgs.FROM_MSG[key](deserialize_cdr(b))`` (rosbags' objects carry the
  same field names, so the same conversion serves);
- ``trim``: ``schemas.cdr_fixer(type)(b)`` (what the bag writer does to every message the recorder
  hands it: find the true end, zero the padding), ``rb trip``: the library way to the same bytes,
  rosbags' ``serialize_cdr(deserialize_cdr(b))`` (which, besides, refuses the bytes of
  ``serialize_message`` with its length bug, see quadsim.bags.schemas).

``measure()`` (benchmarks/run, section ``codec``) gives each library path as a figure anchored on
the hand-made one, over the graph's message mix (each key weighted by its messages per simulated
second in paper-sim-feasible); its ratio target 2 says "the hand-made code is still worth
keeping": when a ratio falls below 2 the table says so, and the library should take over.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import timeit
from collections.abc import Callable
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

from benchmarks.figures import Figure, emit  # noqa: E402
from quad_common import cdr  # noqa: E402
from quad_common.topics import by_key  # noqa: E402
from quad_common.wire import (  # noqa: E402
    Accel,
    Adaptation,
    AttitudeSetpoint,
    BaroSample,
    Disturbance,
    GpsSample,
    ImuSample,
    MocapSample,
    Odom,
    ReferencePoint,
    RotorSpeeds,
    ThrustSetpoint,
    WrenchCmd,
)
from quad_ros import msgs  # noqa: E402
from quadsim.bags import schemas  # noqa: E402

STAMP = 12_345_678_901_234
Q = (0.9238795325112867, 0.0, 0.0, 0.3826834323650898)
V1, V2, V3 = (0.1, -0.2, 0.3), (1.5, 2.5, -3.5), (-0.01, 0.02, 9.81)

VALUES: dict[str, object] = {
    "clock": STAMP,
    "gt_odom": Odom(STAMP, V1, Q, V2, V3),
    "odom": Odom(STAMP, V1, Q, V2, V3),
    "gt_rotors": RotorSpeeds(STAMP, (600.0, -610.0, 620.0, -630.0)),
    "motor_cmd": RotorSpeeds(STAMP, (600.0, -610.0, 620.0, -630.0)),
    "gt_disturbance": Disturbance(STAMP, V1, V2),
    "gt_accel": Accel(STAMP, V3),
    "imu": ImuSample(STAMP, Q, V1, V3),
    "baro": BaroSample(STAMP, 101_325.0, 4.0),
    "gps": GpsSample(STAMP, 47.397742, 8.545594, 488.0, (0.25, 0.25, 1.0)),
    "mocap": MocapSample(STAMP, V1, Q),
    "reference": ReferencePoint(STAMP, V1, Q, V2, V3, 0.1, -0.05),
    "attitude_sp": AttitudeSetpoint(STAMP, V1),
    "thrust_sp": ThrustSetpoint(STAMP, 14.7),
    "wrench_cmd": WrenchCmd(STAMP, 14.7, V1),
    "pos_adapt": Adaptation(STAMP, V2),
    "att_adapt": Adaptation(STAMP, V3),
}


TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
COLUMNS = (
    "encode", "fill+ser", "ser", "rb ser", "decode", "general", "deser+from", "rb deser+from", "trim",
    "rb trip",
)  # fmt: skip


def per_call_us(fn: Callable[[], object], number: int, repeat: int) -> float:
    """Best of ``repeat`` runs of ``number`` calls, us per call."""
    return min(timeit.repeat(fn, number=number, repeat=repeat)) / number * 1e6


def time_key(key: str, number: int, repeat: int) -> dict[str, float]:
    """The columns of the module docstring for contract key ``key`` (decode columns only for the
    keys nodes read), us per operation."""
    w = VALUES[key]
    type_name = by_key(key).type_name
    msg = msgs.new_message(key)
    fill = msgs.fill_clock if key == "clock" else msgs.FILL[key]
    encode = cdr.ENCODE[key]
    b = encode(w)
    fill(msg, w)
    obj = TYPESTORE.deserialize_cdr(b, type_name)
    ser_rb, deser_rb = TYPESTORE.serialize_cdr, TYPESTORE.deserialize_cdr
    fix = schemas.cdr_fixer(type_name)
    assert bytes(ser_rb(obj, type_name)) == b == bytes(fix(b)), key  # the same bytes, every way
    t = {
        "encode": per_call_us(lambda: encode(w), number, repeat),
        "fill+ser": per_call_us(lambda: serialize_message(fill(msg, w)), number, repeat),
        "ser": per_call_us(lambda: serialize_message(msg), number, repeat),
        "rb ser": per_call_us(lambda: ser_rb(obj, type_name), number, repeat),
        "trim": per_call_us(lambda: fix(b), number, repeat),
        "rb trip": per_call_us(lambda: ser_rb(deser_rb(b, type_name), type_name), number, repeat),
    }
    if key in cdr.DECODE:
        decode, general, from_msg, cls = cdr.DECODE[key], cdr._GENERAL[key], msgs.FROM_MSG[key], type(msg)
        assert (
            decode(b)
            == from_msg(deserialize_message(b, cls))
            == general(b)[0]
            == from_msg(deser_rb(b, type_name))
        )
        t["decode"] = per_call_us(lambda: decode(b), number, repeat)
        t["general"] = per_call_us(lambda: general(b), number, repeat)
        t["deser+from"] = per_call_us(lambda: from_msg(deserialize_message(b, cls)), number, repeat)
        t["rb deser+from"] = per_call_us(lambda: from_msg(deser_rb(b, type_name)), number, repeat)
    return t


def graph_mix(seconds: float = 1.0) -> dict[str, int]:
    """Messages per key in ``seconds`` of paper-sim-feasible (what the graph publishes)."""
    from quadsim.sim.flight import fly
    from quadsim.sim.scenario import load_scenario

    counts: dict[str, int] = {}

    class Count:
        def write(self, key: str, stamp_ns: int, value: object) -> None:
            counts[key] = counts.get(key, 0) + 1

        def close(self) -> None:
            pass

    fly(load_scenario("paper-sim-feasible", [], duration=seconds), sink=Count())
    return counts


def table(rows: dict[str, dict[str, float]]) -> str:
    """The per-key table of the module docstring, with the ratios library / hand-made."""
    head = f"{'key':<15}" + "".join(f"{c:>11}" for c in COLUMNS)
    lines = [head, "-" * len(head)]
    for key, t in rows.items():
        lines.append(f"{key:<15}" + "".join(f"{t[c]:11.2f}" if c in t else " " * 11 for c in COLUMNS))
    return "\n".join(lines)


PATHS = (
    # (figure, library column, hand-made column, only the keys nodes decode, judged)
    ("CDR encode: rclpy fill + serialize_message", "fill+ser", "encode", False, True),
    ("CDR encode: rosbags serialize_cdr, object pre-built", "rb ser", "encode", False, True),
    ("CDR decode: rclpy deserialize_message + FROM_MSG", "deser+from", "decode", True, True),
    ("CDR decode: rosbags deserialize_cdr + FROM_MSG", "rb deser+from", "decode", True, True),
    (
        "CDR decode, general reader: rosbags deserialize_cdr + FROM_MSG",
        "rb deser+from",
        "general",
        True,
        False,
    ),
    ("CDR trim in the bag writer: rosbags round trip", "rb trip", "trim", False, True),
)
"""The general reader reads only what the fast path refuses (another publisher's layout): it is
reported, not judged; why it stays is in quad_common/cdr.py's docstring."""


def measure(*, quick: bool = False, repeat: int = 3) -> list[Figure]:
    """Each library path over the graph's message mix, anchored on the hand-made one (us/msg)."""
    number = 1_000 if quick else 5_000
    mix = graph_mix()
    samples: dict[str, list[dict[str, float]]] = {}
    for _ in range(repeat):  # each repeat times every key once more: samples of the mix
        for key in VALUES:
            samples.setdefault(key, []).append(time_key(key, number, 3))
    figures = []
    for name, lib, hand, decoded, judged in PATHS:
        keys = [k for k in VALUES if (k in cdr.DECODE) or not decoded]
        weight = {k: mix.get(k, 0) for k in keys}
        total = sum(weight.values())

        def mean(
            col: str, i: int, keys: list[str] = keys, weight: dict = weight, total: int = total
        ) -> float:
            return sum(weight[k] * samples[k][i][col] for k in keys) / total

        ours = [mean(hand, i) for i in range(repeat)]
        theirs = [mean(lib, i) for i in range(repeat)]
        figures.append(
            Figure(
                name, "us/msg", tuple(theirs), higher_is_better=False, anchor_name=f"hand-made {hand}",
                anchor=statistics.median(ours), ratio_target=2.0 if judged else None,
                note=f"mean over the {'decoded ' if decoded else ''}contract keys weighted by the graph's "
                f"{total} msg/sim s; "
                + ("ratio >= 2: the hand-made code stays (issue 17)" if judged else "reported, not judged"),
            )
        )  # fmt: skip
    return figures


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--number", type=int, default=20_000, help="calls per timing run")
    parser.add_argument("--repeat", type=int, default=5, help="timing runs (the best is kept)")
    parser.add_argument("--json", type=Path, help="also the suite's figures (3 repeats) as JSON")
    args = parser.parse_args()
    print(f"us/op (best of {args.repeat} x {args.number} calls)")
    print(table({key: time_key(key, args.number, args.repeat) for key in VALUES}))
    if args.json is not None:
        emit(measure(), args.json, benchmark="cdr_codec")


if __name__ == "__main__":
    main()
