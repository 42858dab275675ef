"""The plant's flow control for the recorder (``recorder_window``), in one process.

The real dynamics node in lockstep, a stand-in attitude controller that answers each ground truth
with a motor command of the same stamp, and a stand-in recorder that acknowledges on
``recorder/progress`` only when told. The plant must stop exactly ``recorder_window`` steps past
the last acknowledgement, go on at the next one, and, once the recorder has said nothing for its
give-up time, go on without it for good (no discovery: ROS_AUTOMATIC_DISCOVERY_RANGE=OFF).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator

import pytest
import rclpy
from nav_msgs.msg import Odometry
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from quad_dynamics import dynamics_node
from quad_dynamics.dynamics_node import DynamicsNode
from quad_ros.rosnode import SUBSCRIPTION_QOS

WINDOW = 5
STEP_NS = 1_000_000  # the default scenario's 1 ms step


@pytest.fixture
def graph(monkeypatch: pytest.MonkeyPatch) -> Iterator[tuple]:
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "OFF")
    monkeypatch.setattr(dynamics_node, "RECORDER_SILENCE_FLOOR", 0.0)  # give up after lockstep_timeout
    ctx = Context()
    rclpy.init(context=ctx)
    plant = DynamicsNode(
        context=ctx,
        parameter_overrides=[
            Parameter("duration", value=10.0),
            Parameter("recorder_window", value=WINDOW),
            Parameter("start", value="now"),
            Parameter("wait_for_readers", value=False),
            Parameter("lockstep_timeout", value=1.5),
        ],
    )
    assert plant.step_ns == STEP_NS
    helper = rclpy.create_node("stand_ins", namespace="quad", context=ctx)
    motors = helper.create_publisher(JointState, "motor_cmd", 100)
    progress = helper.create_publisher(Clock, "recorder/progress", 10)

    def answer(odom: Odometry) -> None:  # the attitude controller's part: a command per step
        m = JointState()
        m.header.stamp = odom.header.stamp
        m.header.frame_id = "base_link"
        m.name = ["rotor_1", "rotor_2", "rotor_3", "rotor_4"]
        m.velocity = [400.0, -400.0, 400.0, -400.0]
        motors.publish(m)

    helper.create_subscription(Odometry, "ground_truth/odom", answer, SUBSCRIPTION_QOS)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(plant)
    executor.add_node(helper)
    try:
        yield plant, progress, executor
    finally:
        executor.shutdown()
        helper.destroy_node()
        plant.destroy_node()
        ctx.try_shutdown()


def spin_until(executor: SingleThreadedExecutor, what: str, cond: Callable[[], bool], limit: float = 20.0):
    deadline = time.monotonic() + limit
    while not cond():
        assert time.monotonic() < deadline, f"not within {limit} s: {what}"
        executor.spin_once(timeout_sec=0.05)


def ack(progress, k: int) -> None:
    msg = Clock()
    msg.clock.sec, msg.clock.nanosec = divmod(k * STEP_NS, 1_000_000_000)
    progress.publish(msg)


def test_the_plant_keeps_within_the_window_goes_on_at_each_ack_and_gives_a_silent_recorder_up(graph) -> None:
    plant, progress, executor = graph
    # Nothing acknowledged (-1): it integrates up to step WINDOW - 1 and waits there.
    spin_until(executor, "held by the window", lambda: plant.window_waits == 1)
    for _ in range(20):  # the stand-in keeps answering: the plant must not move
        executor.spin_once(timeout_sec=0.01)
    assert plant.core.k == -1 + WINDOW + 1 and plant.window_waits == 1
    # An acknowledgement up to step 3 lets it go exactly WINDOW past 3.
    t_ack = time.monotonic()  # (the second hold begins after it)
    ack(progress, 3)
    spin_until(executor, "held again after the acknowledgement", lambda: plant.window_waits == 2)
    for _ in range(20):
        executor.spin_once(timeout_sec=0.01)
    assert plant.core.k == 3 + WINDOW + 1
    # Silence: after lockstep_timeout (1.5 s) it goes on without the recorder, and for good.
    spin_until(executor, "the silent recorder given up", lambda: plant.recorder_window == 0)
    waited = time.monotonic() - t_ack
    spin_until(executor, "steps past the old window", lambda: plant.core.k > 3 + WINDOW + 100)
    assert plant.window_waits == 2
    assert 1.5 <= waited < 1.5 + 1.0 + 1.0, waited  # (it looks again each second)
