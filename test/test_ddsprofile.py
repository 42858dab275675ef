"""The graph's Fast DDS profile (quad_ros.ddsprofile, issue 24): Fast DDS reads it without a
complaint, the launcher uses it for the graph it starts, and a user's own profile is left as it is."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

from graph_helpers import QUADSIM

from quad_ros import ddsprofile

_PUBLISH = r"""
import rclpy
from rclpy.duration import Duration
from std_msgs.msg import String
rclpy.init()
node = rclpy.create_node("profile_check")
pub = node.create_publisher(String, "profile_check", 10)
sub = node.create_subscription(String, "profile_check", lambda m: None, 10)
pub.publish(String(data="x"))
print("acked", pub.wait_for_all_acked(Duration(seconds=5)), flush=True)
node.destroy_node()
rclpy.try_shutdown()
"""


def _with_profile(path: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, ddsprofile.ENV: str(path), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    return subprocess.run(
        [sys.executable, "-c", _PUBLISH], capture_output=True, text=True, env=env, timeout=60, check=False
    )


def test_fast_dds_reads_the_profile_without_a_complaint(tmp_path: Path) -> None:
    out = _with_profile(ddsprofile.write(tmp_path / "ours.xml"))
    assert out.returncode == 0, out.stderr
    assert "acked True" in out.stdout
    assert "XMLPARSER" not in out.stdout + out.stderr, out.stdout + out.stderr
    # ... where a profile it cannot read is reported (so the check above can fail)
    broken = tmp_path / "broken.xml"
    broken.write_text(ddsprofile.PROFILE_XML.replace("<sec>", "<sec>not a number"))
    bad = _with_profile(broken)
    assert "XMLPARSER Error" in re.sub(r"\x1b\[[0-9;]*m", "", bad.stdout + bad.stderr)


def test_the_profile_sets_the_heartbeat_period_and_nothing_else() -> None:
    xml = ddsprofile.PROFILE_XML
    assert "<sec>0</sec>" in xml and f"<nanosec>{round(ddsprofile.HEARTBEAT_PERIOD * 1e9)}</nanosec>" in xml
    assert xml.count("<data_writer ") == 1 and 'is_default_profile="true"' in xml
    for policy in ("reliability", "durability", "history", "qos"):
        assert f"<{policy}" not in xml
    printed = subprocess.run(
        [sys.executable, "-m", "quad_ros.ddsprofile"], capture_output=True, text=True, check=True
    ).stdout
    assert printed == xml


def test_the_launcher_uses_its_profile_unless_the_user_set_one(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if k != ddsprofile.ENV}
    ours = subprocess.run(
        [*QUADSIM, "run", "hover", "--duration", "0.05", "--quiet", "--log-dir", str(tmp_path / "ours")],
        capture_output=True, text=True, env=env, timeout=120, check=False,
    )  # fmt: skip
    assert ours.returncode == 0, ours.stdout + ours.stderr
    assert (tmp_path / "ours" / "fastdds.xml").read_text() == ddsprofile.PROFILE_XML
    mine = ddsprofile.write(tmp_path / "mine.xml")
    theirs = subprocess.run(
        [*QUADSIM, "run", "hover", "--duration", "0.05", "--quiet", "--log-dir", str(tmp_path / "theirs")],
        capture_output=True, text=True, env={**env, ddsprofile.ENV: str(mine)}, timeout=120, check=False,
    )  # fmt: skip
    assert theirs.returncode == 0, theirs.stdout + theirs.stderr
    assert not (tmp_path / "theirs" / "fastdds.xml").exists()
