"""Controller nodes' parameters in flight (one process, no discovery: conftest sets OFF).

The position controller node is fed hand-made inputs; a gain change between two of its steps
must act at the next step exactly as the core's ``reconfigure`` says, and bad values must be
refused with the old ones kept.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Iterator

import pytest
import rclpy
from rclpy.context import Context
from rclpy.parameter import Parameter

from quad_common.vehicle import VehicleParams
from quad_common.wire import Odom, ReferencePoint
from quad_position_ctrl.controller import PositionController, PositionCtrlParams
from quad_position_ctrl.position_ctrl_node import PositionCtrlNode
from quad_ros import msgs
from quad_ros.rosnode import CONTRACT_QOS, make_executor


@pytest.fixture()
def graph() -> Iterator[tuple[Context, PositionCtrlNode, object, dict]]:
    ctx = Context()
    rclpy.init(context=ctx, domain_id=77)
    node = PositionCtrlNode(
        context=ctx,
        parameter_overrides=[
            Parameter("odom_decimation", value=10),
            Parameter("lockstep_timeout", value=60.0),
            Parameter("wait_for_readers", value=False),  # the driver reads only the thrust
        ],
    )
    driver = rclpy.create_node("driver", namespace="quad", context=ctx)
    pubs = {k: driver.create_publisher(msgs.message_class(k), by, CONTRACT_QOS) for k, by in
            (("odom", "odom"), ("reference", "reference"))}  # fmt: skip
    got: dict[int, object] = {}
    driver.create_subscription(
        msgs.message_class("thrust_sp"),
        "thrust_setpoint",
        lambda m: got.__setitem__(msgs.stamp_ns(m.header.stamp), msgs.thrust_from_msg(m)),
        CONTRACT_QOS,
    )
    executor = make_executor(context=ctx)
    executor.add_node(node)
    executor.add_node(driver)
    # The node's subscriptions are volatile: publish only once they have matched the driver.
    _spin_until(executor, lambda: all(p.get_subscription_count() for p in pubs.values()))
    state = {"executor": executor, "pubs": pubs, "got": got}
    yield ctx, node, driver, state
    node.destroy_node()
    driver.destroy_node()
    ctx.try_shutdown()


def _spin_until(executor: object, done: Callable[[], bool], timeout: float = 20.0) -> None:
    deadline = time.monotonic() + timeout
    while not done():
        assert time.monotonic() < deadline, "timed out"
        executor.spin_once(timeout_sec=0.05)  # type: ignore[attr-defined]


def _inputs(k: int) -> tuple[Odom, ReferencePoint]:
    stamp = k * 1_000_000
    odom = Odom(stamp, (0.1 * k / 10, -0.2, 0.9), (1.0, 0.0, 0.0, 0.0), (0.05, 0.0, -0.1), (0.0, 0.0, 0.0))
    ref = ReferencePoint(
        stamp, (0.0, 0.0, 1.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, 0.0
    )
    return odom, ref


def _step(state: dict, k: int) -> None:
    odom, ref = _inputs(k)
    for key, value in (("odom", odom), ("reference", ref)):
        msg = msgs.new_message(key)
        msgs.FILL[key](msg, value)
        state["pubs"][key].publish(msg)
    _spin_until(state["executor"], lambda: k * 1_000_000 in state["got"])


def test_a_gain_change_in_flight_acts_at_the_next_step(graph) -> None:
    _ctx, node, _driver, state = graph
    core = PositionController(PositionCtrlParams(), VehicleParams())
    _step(state, 0)
    assert state["got"][0] == core.update(0, *_inputs(0)).thrust
    new_kp = (40.0, 40.0, 60.0)
    result = node.set_parameters([Parameter("controller.kp", value=list(new_kp))])[0]
    assert result.successful, result.reason
    core.reconfigure(dataclasses.replace(core.params, kp=new_kp))
    _step(state, 10)
    expected = core.update(10_000_000, *_inputs(10)).thrust
    assert state["got"][10_000_000] == expected
    # ... and differs from what the old gain gives (the change did act).
    old = PositionController(PositionCtrlParams(), VehicleParams())
    old.update(0, *_inputs(0))
    assert old.update(10_000_000, *_inputs(10)).thrust != expected


@pytest.mark.parametrize(
    ("name", "value", "needle"),
    [
        ("controller.kp", [math.nan, 1.0, 1.0], "controller.kp"),
        ("controller.kp", [-1.0, 1.0, 1.0], "controller.kp[0]"),
        ("controller.max_tilt", 3.0, "controller.max_tilt"),
        ("nominal.mass", -5.0, "nominal.mass"),
        ("controller.kp", "fast", "type"),
        ("controller.rate", 50.0, "read-only"),
    ],
)
def test_bad_values_are_refused_with_the_reason_and_the_old_value_kept(graph, name, value, needle) -> None:
    _ctx, node, _driver, _state = graph
    before = node.get_parameter(name).value
    before_cfg = node.binding.value
    result = node.set_parameters([Parameter(name, value=value)])[0]
    assert not result.successful
    assert needle in result.reason
    assert node.get_parameter(name).value == before or (isinstance(before, float) and math.isnan(before))
    assert node.binding.value == before_cfg
