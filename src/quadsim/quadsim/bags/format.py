"""What a rosbag2 bag is, shared by :mod:`quadsim.bags.writer` and :mod:`quadsim.bags.reader`:
the errors, the QoS profile a topic's publisher offered, and the YAML rosbag2 writes for them.

The bags are ``ros2 bag record -s mcap`` bags of ROS 2 Jazzy (``metadata.yaml`` version 9); the
layout is described in :mod:`quadsim.bags.writer`.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

from quad_common.params import ParameterError, Params

__all__ = [
    "BEST_EFFORT_KEEP_LAST_1_VOLATILE",
    "BEST_EFFORT_KEEP_LAST_5_VOLATILE",
    "DEFAULT_CHUNK_SIZE",
    "METADATA_VERSION",
    "RELIABLE_KEEP_LAST_1_TRANSIENT_LOCAL",
    "RELIABLE_KEEP_LAST_10_VOLATILE",
    "ROS_DISTRO",
    "U64_MAX",
    "BagClosedError",
    "BagError",
    "BagExistsError",
    "BagFormatError",
    "BagPathError",
    "BagWriteError",
    "MessageTypeError",
    "QosProfile",
    "TopicError",
    "dump_yaml",
    "qos_profiles_yaml",
]

METADATA_VERSION = 9
"""rosbag2 metadata version written by Jazzy."""
ROS_DISTRO = "jazzy"
DEFAULT_CHUNK_SIZE = 256 * 1024
"""Default uncompressed chunk size, bytes."""
U64_MAX = (1 << 64) - 1
"""The largest MCAP timestamp (u64), ns; also the empty time range's start."""

# --------------------------------------------------------------------------------------------
# Errors
# --------------------------------------------------------------------------------------------


class BagError(Exception):
    """Base of this module's errors; each concrete one also derives from a builtin error."""


class BagExistsError(BagError, FileExistsError):
    """The bag directory already exists and ``overwrite`` is false (or it is not a bag)."""


class BagPathError(BagError, OSError):
    """The bag path cannot be created, written or read (``filename`` is the path)."""


class BagFormatError(BagError, ValueError):
    """A file is not a readable rosbag2/MCAP bag (the message names the file)."""


class BagClosedError(BagError, ValueError):
    """The writer is closed."""


class BagWriteError(BagError, OSError):
    """Writing the bag file failed (disk full, file too large, I/O error): the writer has closed
    its file and accepts nothing more; the bag is readable up to its last complete chunk."""


class TopicError(BagError, ValueError):
    """Unknown topic on write, invalid topic name, or a topic re-added with another type or QoS."""


class MessageTypeError(BagError, TypeError):
    """The message written is neither an instance of the topic's class nor bytes."""


# --------------------------------------------------------------------------------------------
# QoS
# --------------------------------------------------------------------------------------------

_INFINITE = {"sec": 9223372036, "nsec": 854775807}  # RMW_DURATION_INFINITE, as Jazzy records it
_RELIABILITY = ("reliable", "best_effort", "system_default", "best_available")
_DURABILITY = ("volatile", "transient_local", "system_default", "best_available")
_HISTORY = ("keep_last", "keep_all", "system_default")
# rmw enum values, for version <= 8 metadata that stores them as integers.
_HISTORY_INT = {0: "system_default", 1: "keep_last", 2: "keep_all"}
_RELIABILITY_INT = {0: "system_default", 1: "reliable", 2: "best_effort", 4: "best_available"}
_DURABILITY_INT = {0: "system_default", 1: "transient_local", 2: "volatile", 4: "best_available"}


@dataclass(frozen=True)
class QosProfile(Params):
    """The QoS a topic's publisher offered, as rosbag2 records it (``offered_qos_profiles``).

    Deadline, lifespan and liveliness lease are recorded as infinite, liveliness as
    ``automatic`` -- what an rclpy publisher with default settings reports in Jazzy.
    """

    reliability: Literal["reliable", "best_effort", "system_default", "best_available"] = "reliable"
    """Reliability policy name (rmw string form)."""
    durability: Literal["volatile", "transient_local", "system_default", "best_available"] = "volatile"
    """Durability policy name."""
    history: Literal["keep_last", "keep_all", "system_default"] = "keep_last"
    """History policy name."""
    depth: int = 10
    """History depth, messages (>= 1 for keep_last; recorded as given otherwise)."""

    def validate(self) -> None:
        for name, allowed in (
            ("reliability", _RELIABILITY),
            ("durability", _DURABILITY),
            ("history", _HISTORY),
        ):
            if getattr(self, name) not in allowed:
                raise ParameterError(name, f"must be one of {list(allowed)}, got {getattr(self, name)!r}")
        if isinstance(self.depth, bool) or not isinstance(self.depth, int) or self.depth < 0:
            raise ParameterError("depth", f"must be an integer >= 0, got {self.depth!r}")
        if self.history == "keep_last" and self.depth < 1:
            raise ParameterError("depth", "must be >= 1 for keep_last")

    def rosbag2_mapping(self) -> dict[str, Any]:
        """The profile as rosbag2 (metadata version 9) serialises it, keys in Jazzy's order."""
        return {
            "history": self.history,
            "depth": self.depth,
            "reliability": self.reliability,
            "durability": self.durability,
            "deadline": dict(_INFINITE),
            "lifespan": dict(_INFINITE),
            "liveliness": "automatic",
            "liveliness_lease_duration": dict(_INFINITE),
            "avoid_ros_namespace_conventions": False,
        }

    @classmethod
    def from_rosbag2(cls, data: Mapping[str, Any]) -> QosProfile:
        """Parse one profile of ``offered_qos_profiles`` (version 9 names or version <= 8 ints).

        Raises:
            ParameterError: a policy is missing or not one :class:`QosProfile` represents.
        """

        def policy(key: str, ints: Mapping[int, str]) -> str:
            value = data.get(key)
            if isinstance(value, int) and not isinstance(value, bool):
                if value not in ints:
                    raise ParameterError(key, f"unknown policy value {value}")
                return ints[value]
            if not isinstance(value, str):
                raise ParameterError(key, f"missing or not a string: {value!r}")
            return value

        depth = data.get("depth", 0)
        if isinstance(depth, bool) or not isinstance(depth, int):
            raise ParameterError("depth", f"must be an integer, got {depth!r}")
        return cls(
            reliability=policy("reliability", _RELIABILITY_INT),  # type: ignore[arg-type]
            durability=policy("durability", _DURABILITY_INT),  # type: ignore[arg-type]
            history=policy("history", _HISTORY_INT),  # type: ignore[arg-type]
            depth=depth,
        )


RELIABLE_KEEP_LAST_10_VOLATILE = QosProfile()
"""rclpy's default publisher QoS (``QoSProfile(depth=10)``)."""
RELIABLE_KEEP_LAST_1_TRANSIENT_LOCAL = QosProfile(durability="transient_local", depth=1)
"""Latched topics (static transforms, descriptions)."""
BEST_EFFORT_KEEP_LAST_5_VOLATILE = QosProfile(reliability="best_effort", depth=5)
"""rclpy's ``qos_profile_sensor_data``."""
BEST_EFFORT_KEEP_LAST_1_VOLATILE = QosProfile(reliability="best_effort", depth=1)
"""The ``/clock`` publisher QoS (``rclcpp::ClockQoS``)."""


# --------------------------------------------------------------------------------------------
# YAML in yaml-cpp's block layout (what rosbag2 writes)
# --------------------------------------------------------------------------------------------

_PLAIN_RE = re.compile(r"^[A-Za-z_/][A-Za-z0-9_./:+\-]*$")
_RESERVED = frozenset(("true", "false", "yes", "no", "on", "off", "null", "y", "n"))
_ESCAPES = {'"': '\\"', "\\": "\\\\", "\n": "\\n", "\t": "\\t", "\r": "\\r", "\0": "\\0"}


def _yaml_scalar(value: Any) -> str:
    if value is None:
        return "~"
    if value is True:
        return "true"
    if value is False:
        return "false"
    if isinstance(value, int):
        return str(value)
    if not isinstance(value, str):
        raise TypeError(f"cannot write {type(value).__name__} {value!r} to bag metadata")
    if value == "":
        return '""'
    if _PLAIN_RE.match(value) and value.lower() not in _RESERVED and not value.endswith(":"):
        return value
    out = []
    for ch in value:
        code = ord(ch)
        if ch in _ESCAPES:
            out.append(_ESCAPES[ch])
        elif (
            code < 0x20 or 0x7F <= code <= 0x9F or code in (0x2028, 0x2029, 0xFEFF) or 0xD800 <= code < 0xE000
        ):
            out.append(f"\\x{code:02x}" if code < 0x100 else f"\\u{code:04x}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _yaml_lines(node: Any, indent: int) -> list[str]:
    pad = " " * indent
    if isinstance(node, Mapping):
        lines = []
        for key, value in node.items():
            head = f"{pad}{_yaml_scalar(key)}:"
            if (isinstance(value, Mapping) and value) or (isinstance(value, (list, tuple)) and value):
                lines.append(head)
                lines.extend(_yaml_lines(value, indent + 2))
            elif isinstance(value, Mapping):
                lines.append(f"{head} {{}}")
            elif isinstance(value, (list, tuple)):
                lines.append(f"{head} []")
            else:
                lines.append(f"{head} {_yaml_scalar(value)}")
        return lines
    if isinstance(node, (list, tuple)):
        lines = []
        for item in node:
            if isinstance(item, (Mapping, list, tuple)) and item:
                sub = _yaml_lines(item, indent + 2)
                sub[0] = f"{pad}- {sub[0][indent + 2 :]}"
                lines.extend(sub)
            elif isinstance(item, Mapping):
                lines.append(f"{pad}- {{}}")
            elif isinstance(item, (list, tuple)):
                lines.append(f"{pad}- []")
            else:
                lines.append(f"{pad}- {_yaml_scalar(item)}")
        return lines
    return [pad + _yaml_scalar(node)]


def dump_yaml(node: Any) -> str:
    """``YAML::Dump`` of ``node`` (no trailing newline), in yaml-cpp's block layout."""
    if isinstance(node, (Mapping, list, tuple)) and not node:
        return "{}" if isinstance(node, Mapping) else "[]"
    return "\n".join(_yaml_lines(node, 0))


def qos_profiles_yaml(profiles: Sequence[QosProfile]) -> str:
    """The ``offered_qos_profiles`` channel-metadata string (``YAML::Dump`` of the list)."""
    return dump_yaml([p.rosbag2_mapping() for p in profiles])
