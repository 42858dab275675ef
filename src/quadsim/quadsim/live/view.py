"""``quadsim view``: serve whatever vehicle graph runs on a ROS domain to Foxglove, until Ctrl-C.

    quadsim view [--domain-id N] [--namespace /quad] [--scenario NAME] [--foxglove HOST:PORT]
                 [--foxglove-rate HZ]

A node (``quadsim_view``) subscribes to every contract topic under the namespace, raw (the CDR
bytes, nothing deserialised), and hands each message to the live feed (:mod:`quadsim.live.feed`):
the graph may be the launcher's, nodes started by hand with ``ros2 run``, or a bag played with
``quadsim play``. The subscriptions are best effort, volatile, depth 100: they match the
contract's reliable transient-local publishers, and a viewer that falls behind loses messages
instead of holding a publisher (a lockstep graph never waits for it). Every delivery to this
process still costs the publishing processes some CPU; ``quadsim run --foxglove`` taps the
launcher's own recorder instead and adds no subscriber.

Without ``--scenario`` the vehicle is drawn with the default parameters and the reference path
as it is received.
"""

from __future__ import annotations

import argparse
import sys

from quad_common.topics import CONTRACT, resolve

__all__ = ["VIEW_QOS", "run_view"]

VIEW_DEPTH = 100


def _qos():
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=VIEW_DEPTH,
        reliability=ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.VOLATILE,
    )


VIEW_QOS = "best effort, volatile, keep last 100"


def run_view(args: argparse.Namespace) -> int:
    """The ``quadsim view`` command (arguments as its parser gives them); exit code."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from quad_ros import msgs
    from quad_ros.rosnode import make_executor, spin_nodes
    from quad_ros.stopsignal import StopRequest
    from quadsim.live import LiveError, open_live, scene_for
    from quadsim.sim.scenario import ScenarioError, load_scenario

    if args.domain_id is not None and not 0 <= args.domain_id <= 232:
        print(f"quadsim: --domain-id: must lie in 0..232, got {args.domain_id}", file=sys.stderr)
        return 2
    ns = args.namespace if args.namespace.startswith("/") else "/" + args.namespace
    try:
        scenario = load_scenario(args.scenario) if args.scenario else None
    except ScenarioError as exc:
        print(f"quadsim: {exc}", file=sys.stderr)
        return 2
    try:
        live = open_live(args.foxglove, scene_for(scenario), namespace=ns, max_rate_hz=args.foxglove_rate)
    except LiveError as exc:
        print(f"quadsim: {exc}", file=sys.stderr)
        return 2
    stop = StopRequest()  # its handler takes no lock: a second Ctrl-C cannot hang the view
    stop.install()
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=args.domain_id, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("quadsim_view", context=ctx)
    executor = make_executor(context=ctx)
    try:
        feed = live.feed
        qos = _qos()
        for topic in CONTRACT:
            name = resolve(topic.name, ns)
            node.create_subscription(msgs.message_class(topic.key), name, _handler(feed, name), qos, raw=True)
        executor.add_node(node)
        print(
            f"foxglove: serving {live.server.url}: the topics under {ns} on ROS domain "
            f"{ctx.get_domain_id()} (Ctrl-C to stop)",
            flush=True,
        )
        spin_nodes([node], executor, lambda: stop.requested, period=0.1)
    finally:
        if hasattr(executor, "shutdown"):
            executor.shutdown()
        node.destroy_node()
        ctx.try_shutdown()
        live.close()
        stop.restore()
    if feed.rejected:
        print(f"foxglove: messages not drawn (do not decode): {feed.rejected}")
    return 0


def _handler(feed, name: str):
    from quad_common.cdr import CdrDecodeError, leading_stamp_ns

    rejected = feed.rejected

    def on_message(data: bytes) -> None:
        try:
            stamp = leading_stamp_ns(data)
        except CdrDecodeError:
            rejected[name] = rejected.get(name, 0) + 1
            return
        feed(name, stamp, data)

    return on_message
