"""Ctrl-C reaches a node whose executor is never idle.

The EventsExecutor looks at its timeout only when it runs out of ready events; a node under a steady
flood of messages never does. ``quad_ros.rosnode.init``'s signal handler therefore wakes the spin
loop itself (:func:`quad_ros.rosnode.spin_nodes`) instead of waiting for the executor to return.
Before it did, such a node took about 30 s to notice SIGINT. The flooded node runs in a child
process (its own signal handlers; no discovery: ROS_AUTOMATIC_DISCOVERY_RANGE=OFF).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

FLOODED = r"""
import time, rclpy
from std_msgs.msg import String
from quad_ros import rosnode
rosnode.init()
node = rclpy.create_node("flooded")
pub = node.create_publisher(String, "x", 10)
seen = [0]
def busy(msg):
    seen[0] += 1
    if seen[0] == 200:
        print("flooded", flush=True)
    time.sleep(0.002)  # each message costs 2 ms: a timer at 0.5 ms never lets the executor idle
node.create_subscription(String, "x", busy, 10)
node.create_timer(0.0005, lambda: pub.publish(String(data="x")))
executor = rosnode.make_executor()
executor.add_node(node)
try:
    rosnode.spin_nodes([node], executor, lambda: False)
except KeyboardInterrupt:
    print("stopped", flush=True)
import signal
signal.signal(signal.SIGTERM, signal.SIG_IGN)  # the burst test's later SIGTERMs: not under test
node.destroy_node()
rclpy.try_shutdown()
"""


def test_sigint_stops_a_node_whose_executor_is_never_idle() -> None:
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="OFF", PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(
        [sys.executable, "-c", FLOODED], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env
    )
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "flooded"
        t0 = time.monotonic()
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
        took = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0 and out.strip() == "stopped", (out, err)
    assert took < 5.0, took
    assert "Traceback" not in err and "Failed to publish" not in err, err


def test_a_burst_of_sigterms_stops_the_node_once_without_deadlock() -> None:
    """A node whose parent dies gets SIGTERM from the kernel and may get more while it handles the
    first. A handler that took a lock (threading.Event.set) deadlocked inside itself: a plant in
    a run whose launcher was killed never exited (at least 2 runs in 10). SIGTERMs as fast as
    they go into the flooded node, for as long as it lives (at most 10 s): it stops, once,
    cleanly (it failed 3 runs of 3 with that handler)."""
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="OFF", PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(
        [sys.executable, "-c", FLOODED], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env
    )
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "flooded"
        sent, deadline = 0, time.monotonic() + 10.0
        while proc.poll() is None and time.monotonic() < deadline:
            os.kill(proc.pid, signal.SIGTERM)  # (a zombie still takes a signal: no race)
            sent += 1
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0 and out.strip() == "stopped", (proc.returncode, sent, out, err)
    assert "Traceback" not in err, err
