"""CDR bytes -> the rclpy message of any installed type: the bag side's one import of rclpy.

The ROS-free readers (:class:`quadsim.bags.reader.BagReader`, the analysis) hand over bytes and
decode the contract's types with :mod:`quad_common.cdr`; a tool that needs a whole message of
any type (``quadsim.bags.diff``, the tests' oracles) takes it from here.
"""

from __future__ import annotations

import math
from typing import Any

from rclpy.serialization import deserialize_message

from quad_common.frames import euler_from_quat
from quadsim.bags import schemas

__all__ = ["contract_values", "deserialize"]


def deserialize(type_name: str, data: bytes | bytearray | memoryview) -> Any:
    """The rclpy message of ``type_name`` decoded from CDR ``data``.

    Raises:
        UnknownMessageTypeError: the type's class is not installed.
    """
    return deserialize_message(bytes(data), schemas.message_class(type_name))


def contract_values(key: str, type_name: str, data: bytes | memoryview) -> tuple[int, tuple[float, ...]]:
    """:func:`quadsim.study.loader.decode` through the rclpy message, field by field: the reference
    the ROS-free loader is tested against (``load_flight(..., reference=contract_values)``)."""
    msg = deserialize(type_name, data)
    st = msg.header.stamp
    stamp = st.sec * 1_000_000_000 + st.nanosec
    if key == "gt_odom":
        p, o = msg.pose.pose.position, msg.pose.pose.orientation
        return stamp, (p.x, p.y, p.z, *euler_from_quat((o.w, o.x, o.y, o.z)))
    if key == "reference":
        tf = msg.points[0].transforms[0]
        r, q = tf.translation, tf.rotation
        return stamp, (r.x, r.y, r.z, euler_from_quat((q.w, q.x, q.y, q.z))[2])
    if key in ("attitude_sp", "pos_adapt", "att_adapt"):
        v = msg.vector
        return stamp, (v.x, v.y, v.z)
    if key == "thrust_sp":
        return stamp, (msg.wrench.force.z,)
    if key == "wrench_cmd":
        f, t = msg.wrench.force, msg.wrench.torque
        return stamp, (f.z, t.x, t.y, t.z)
    if key in ("motor_cmd", "gt_rotors"):
        v = list(msg.velocity)
        return stamp, tuple(v[:4]) + (math.nan,) * (4 - len(v[:4]))
    if key == "gt_disturbance":
        f, t = msg.wrench.force, msg.wrench.torque
        return stamp, (f.x, f.y, f.z, t.x, t.y, t.z)
    raise KeyError(key)
