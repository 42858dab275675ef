"""The Fast DDS profile of the graph: reliable writers that learn of acknowledgements quickly.

A reliable DDS writer learns that its readers hold a message only when they answer one of its
heartbeats, and Fast DDS (2.14, what rmw_fastrtps_cpp of Jazzy links) sends them every 3 s by
default. A node that waits for its subscribers' acknowledgements before it exits
(:meth:`quad_ros.rosnode.GraphNode.flush`, rclpy's ``wait_for_all_acked``) therefore waits up to
3 s after its last message, however short the flight. This profile sets the heartbeat period of every
data writer to :data:`HEARTBEAT_PERIOD` and changes nothing else (the QoS policies still come from
ROS: rmw_fastrtps overrides the profile's with each endpoint's, and the heartbeat period is not a
QoS policy).

The launcher (quadsim.graph.launch) writes it into the run's log directory and points
``FASTRTPS_DEFAULT_PROFILES_FILE`` at it, for its nodes and its own recorder, unless that variable
is already set: a user's own profile is used as it is. For a graph started by hand::

    python -m quad_ros.ddsprofile > quadsim-dds.xml
    export FASTRTPS_DEFAULT_PROFILES_FILE=$PWD/quadsim-dds.xml     # before every ros2 run

Pure (no rclpy): importable by the launcher before anything heavy.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

__all__ = ["ENV", "HEARTBEAT_PERIOD", "PROFILE_XML", "applies", "write"]

ENV = "FASTRTPS_DEFAULT_PROFILES_FILE"
"""The variable Fast DDS 2.x reads its XML profiles from (once per process, when the first
participant is created)."""

HEARTBEAT_PERIOD = 0.05
"""s between a reliable writer's heartbeats while it has unacknowledged messages (Fast DDS's
default: 3 s). A node's wait for acknowledgements at exit is then about one period. Its cost in
flight is a few small messages per writer and reader a second beside the graph's ~13 000
deliveries (benchmarks/README.md, "Start-up and the end")."""


def _xml(period: float) -> str:
    sec = int(period)
    nanosec = round((period - sec) * 1e9)
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<!-- quadsim's Fast DDS profile (quad_ros/ddsprofile.py): every data writer sends its
     heartbeats every {period:g} s instead of 3 s, so that waiting for acknowledgements at
     exit takes about that long. QoS policies still come from ROS. -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <data_writer profile_name="quadsim_writer" is_default_profile="true">
      <times>
        <heartbeatPeriod>
          <sec>{sec}</sec>
          <nanosec>{nanosec}</nanosec>
        </heartbeatPeriod>
      </times>
    </data_writer>
  </profiles>
</dds>
"""


PROFILE_XML = _xml(HEARTBEAT_PERIOD)
"""The profile, as Fast DDS reads it."""


def applies(env: os._Environ[str] | dict[str, str] | None = None) -> bool:
    """Whether the launcher should set its profile: the user has not set one of their own."""
    env = os.environ if env is None else env
    return not env.get(ENV)


def write(path: str | Path) -> Path:
    """Write :data:`PROFILE_XML` to ``path``; returns the path."""
    path = Path(path)
    path.write_text(PROFILE_XML, encoding="utf-8")
    return path


if __name__ == "__main__":  # python -m quad_ros.ddsprofile > quadsim-dds.xml
    sys.stdout.write(PROFILE_XML)
