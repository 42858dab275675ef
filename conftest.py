"""Process-wide defaults for every test of the repository (loaded before any test module).

Single-process ROS tests must never see other traffic on this machine, and must find the ROS
installed in the running interpreter's prefix (the project's ``.venv``) through the ament index.
Values already set in the environment (the Makefile exports them) are kept.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

# test/graph_helpers.py is shared by the cross-package tests (pytest's importlib mode does not
# put test directories on sys.path).
sys.path.insert(0, str(Path(__file__).resolve().parent / "test"))

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "OFF")
os.environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
if not os.environ.get("AMENT_PREFIX_PATH"):
    os.environ["AMENT_PREFIX_PATH"] = sys.prefix
