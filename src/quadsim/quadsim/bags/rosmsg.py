"""CDR bytes -> the rclpy message of any installed type: the bag side's one import of rclpy.

The ROS-free readers (:class:`quadsim.bags.reader.BagReader`, the analysis) hand over bytes and
decode the contract's types with :mod:`quad_common.cdr`; a tool that needs a whole message of
any type (``quadsim.bags.diff``, the tests' oracles) takes it from here.
"""

from __future__ import annotations

from typing import Any

from rclpy.serialization import deserialize_message

from quadsim.bags import schemas

__all__ = ["deserialize"]


def deserialize(type_name: str, data: bytes | bytearray | memoryview) -> Any:
    """The rclpy message of ``type_name`` decoded from CDR ``data``.

    Raises:
        UnknownMessageTypeError: the type's class is not installed.
    """
    return deserialize_message(bytes(data), schemas.message_class(type_name))
