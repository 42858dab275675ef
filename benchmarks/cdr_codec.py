"""quad_common.cdr against rclpy's message path, per contract key, in us per operation.

    .venv/bin/python benchmarks/cdr_codec.py [--number 20000] [--repeat 5]

Columns (each the best of --repeat runs of --number calls, divided by --number):

- ``encode``: ``cdr.ENCODE[key](w)`` (wire tuple -> CDR bytes);
- ``fill+ser``: ``serialize_message(msgs.FILL[key](msg, w))`` into a reused message object (the
  publisher's message path), ``ser``: ``serialize_message(msg)`` alone;
- ``decode``: ``cdr.DECODE[key](b)`` of the bytes our encoder writes (fast path),
  ``general``: the general reader alone on the same bytes (what another publisher's message costs);
- ``deser+from``: ``msgs.FROM_MSG[key](deserialize_message(b, cls))`` (the subscriber's message
  path), ``deser``: ``deserialize_message`` alone;
- the ratios ``fill+ser / encode`` and ``deser+from / decode``.
"""

from __future__ import annotations

import argparse
import timeit
from collections.abc import Callable

from rclpy.serialization import deserialize_message, serialize_message

from quad_common import cdr, msgs
from quad_common.wire import (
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


def per_call_us(fn: Callable[[], object], number: int, repeat: int) -> float:
    """Best of ``repeat`` runs of ``number`` calls, us per call."""
    return min(timeit.repeat(fn, number=number, repeat=repeat)) / number * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--number", type=int, default=20_000, help="calls per timing run")
    parser.add_argument("--repeat", type=int, default=5, help="timing runs (the best is kept)")
    args = parser.parse_args()
    n, r = args.number, args.repeat

    head = (
        f"{'key':<15}{'encode':>8}{'fill+ser':>10}{'ser':>7}{'ratio':>7}"
        f"{'decode':>9}{'general':>9}{'deser+from':>12}{'deser':>7}{'ratio':>7}"
    )
    print(f"us/op (best of {r} x {n} calls)")
    print(head)
    print("-" * len(head))
    for key, w in VALUES.items():
        msg = msgs.new_message(key)
        fill = msgs.fill_clock if key == "clock" else msgs.FILL[key]
        encode = cdr.ENCODE[key]
        b = encode(w)
        fill(msg, w)
        t_enc = per_call_us(lambda encode=encode, w=w: encode(w), n, r)
        t_fill = per_call_us(lambda fill=fill, msg=msg, w=w: serialize_message(fill(msg, w)), n, r)
        t_ser = per_call_us(lambda msg=msg: serialize_message(msg), n, r)
        line = f"{key:<15}{t_enc:8.2f}{t_fill:10.2f}{t_ser:7.2f}{t_fill / t_enc:6.1f}x"
        if key in cdr.DECODE:
            decode, general, from_msg, cls = cdr.DECODE[key], cdr._GENERAL[key], msgs.FROM_MSG[key], type(msg)
            assert decode(b) == from_msg(deserialize_message(b, cls)) == general(b)[0]
            t_dec = per_call_us(lambda decode=decode, b=b: decode(b), n, r)
            t_gen = per_call_us(lambda general=general, b=b: general(b), n, r)
            t_des = per_call_us(lambda f=from_msg, b=b, c=cls: f(deserialize_message(b, c)), n, r)
            t_raw = per_call_us(lambda b=b, c=cls: deserialize_message(b, c), n, r)
            line += f"{t_dec:9.2f}{t_gen:9.2f}{t_des:12.2f}{t_raw:7.2f}{t_des / t_dec:6.1f}x"
        print(line)


if __name__ == "__main__":
    main()
