"""The launcher's ear on ``/diagnostics``: every ERROR a node reports is printed once, as it comes.

A node reports ERROR when its plant left the envelope, when an input has delivered only invalid
messages for a second, when an endpoint of another node has QoS incompatible with its own (a
best-effort driver on a reliable input, say), or when two publishers sent one step of a lockstep
input (quad_ros.rosnode). Those are things a user must see while the run goes on, not only in a
node's log afterwards.
"""

from __future__ import annotations

import re
import sys
from collections.abc import Callable
from typing import Any, TextIO

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node
from rclpy.qos import QoSProfile

from quad_ros.rosnode import DIAGNOSTICS_TOPIC, HARDWARE_ID, create_subscription

__all__ = ["DiagnosticsWatch"]

_NUMBER = re.compile(r"\d+(\.\d+)?")


class DiagnosticsWatch(Node):
    """Prints (to ``stream``) each distinct ERROR status of the graph's nodes once.

    Args:
        stream: where the lines go (default: standard error).
        on_error: also called with each new line.
    """

    def __init__(
        self,
        *,
        stream: TextIO | None = None,
        on_error: Callable[[str], None] | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__("diagnostics_watch", **kwargs)
        self._stream = stream
        self._on_error = on_error
        self.errors: list[str] = []
        """Each distinct ERROR line, in the order they came."""
        self._seen: set[tuple[str, str]] = set()
        create_subscription(self, DiagnosticArray, DIAGNOSTICS_TOPIC, self._on_report, QoSProfile(depth=100))

    def _on_report(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            if st.hardware_id != HARDWARE_ID or st.level != DiagnosticStatus.ERROR:
                continue
            for part in st.message.split("; "):
                key = (st.name, _NUMBER.sub("#", part))  # "for 1.1 s", "for 2.1 s": one error
                if key in self._seen:
                    continue
                self._seen.add(key)
                line = f"{st.name}: ERROR: {part}"
                self.errors.append(line)
                print(f"quadsim: {line}", file=self._stream or sys.stderr, flush=True)
                if self._on_error is not None:
                    self._on_error(line)
