"""The RotorPy plant node takes ROS 2's standard QoS override parameters on its endpoints, as the
contract's other nodes do (docs/topics.md, "QoS"): a best-effort controller is met with one
parameter, and an override of a topic the node does not have is refused, naming it. One process,
discovery off."""

from __future__ import annotations

import os

import pytest
import rclpy
from rclpy.context import Context
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

from quad_rotorpy.rotorpy_plant_node import RotorPyPlantNode


@pytest.fixture
def context():
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "OFF"
    ctx = Context()
    rclpy.init(context=ctx, domain_id=81)
    yield ctx
    ctx.try_shutdown()


def _node(ctx: Context, **overrides: str | float) -> RotorPyPlantNode:
    given = {"duration": 1.0, **overrides}
    return RotorPyPlantNode(
        context=ctx, parameter_overrides=[Parameter(k, value=v) for k, v in given.items()]
    )


def test_defaults_are_the_contracts_qos(context: Context) -> None:
    node = _node(context)
    try:
        assert node._cmd_sub.qos_profile.reliability == ReliabilityPolicy.RELIABLE
        assert node._cmd_sub.qos_profile.durability == DurabilityPolicy.VOLATILE
        odom = node._pubs["odom"].qos_profile
        assert (odom.reliability, odom.durability, odom.depth) == (
            ReliabilityPolicy.RELIABLE,
            DurabilityPolicy.TRANSIENT_LOCAL,
            1000,
        )
        node.reject_unknown_parameters()  # nothing given, nothing refused
    finally:
        node.destroy_node()


def test_an_override_reaches_its_endpoint_and_a_misspelt_topic_is_refused(context: Context) -> None:
    node = _node(
        context,
        **{
            "qos_overrides./quad/motor_cmd.subscription.reliability": "best_effort",
            "qos_overrides./quad/ground_truth/odom.publisher.durability": "volatile",
        },
    )
    try:
        assert node._cmd_sub.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT
        assert node._pubs["odom"].qos_profile.durability == DurabilityPolicy.VOLATILE
        assert node._pubs["clock"].qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
        node.reject_unknown_parameters()
    finally:
        node.destroy_node()
    node = _node(context, **{"qos_overrides./quad/motor_cmds.subscription.reliability": "best_effort"})
    try:
        with pytest.raises(ValueError, match=r"unknown parameter\(s\) qos_overrides\./quad/motor_cmds\."):
            node.reject_unknown_parameters()
    finally:
        node.destroy_node()
