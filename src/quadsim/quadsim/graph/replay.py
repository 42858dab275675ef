"""``quadsim replay-check BAG [--nodes position,attitude]``: the regression check of controller
changes.

The recorded inputs of each chosen controller (position: ``odom``, ``reference``; attitude:
``odom``, ``attitude_setpoint``, ``thrust_setpoint``) are fed, in stamp order, to a fresh node of
that controller built from the scenario stored in the bag (with ``--set`` overrides applied, to try
a change), in lockstep: the inputs of a step are published, then the node's outputs for it are
awaited. What the fresh node publishes is compared with what the bag recorded, message by message:
the largest absolute difference per topic and field is printed, and the check passes when every one
is within the tolerance (default 0: a bag made by the same code must be reproduced exactly).

Each node under test runs in its own namespace (``/replay/position``, ``/replay/attitude``), all in
this process, on a free ROS domain with discovery off, so each sees only its recorded inputs.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from quad_common.topics import by_key, node_topics
from quad_ros import msgs
from quadsim.bags.reader import BagReader
from quadsim.sim.config import plugin_of, same_controller
from quadsim.sim.record import is_free_running
from quadsim.sim.scenario import Scenario, ScenarioError, apply_overrides, scenario_from_mapping

__all__ = ["ReplayResult", "replay_check"]

_NODE_NAME = {"position": "position_ctrl_node", "attitude": "attitude_ctrl_node"}


def _inputs(which: str, full: bool) -> tuple[str, ...]:
    """The contract keys the ``which`` controller node reads (under a full-level controller the
    attitude node reads the reference instead of the setpoints)."""
    return node_topics(_NODE_NAME[which], position_loop=not full)[0]


def _outputs(which: str) -> tuple[str, ...]:
    """What it publishes, the first being the one every step has (the trigger of :func:`_drive`)."""
    return node_topics(_NODE_NAME[which])[1]


class ReplayError(ValueError):
    """The bag cannot be replayed (no scenario stored, a needed topic missing...)."""


@dataclass
class ReplayResult:
    """Differences between the fresh nodes' outputs and the recording."""

    max_diff: dict[str, dict[str, float]] = field(default_factory=dict)
    """Topic -> field -> largest |fresh - recorded|."""
    compared: dict[str, int] = field(default_factory=dict)
    """Topic -> messages compared."""
    missing: dict[str, int] = field(default_factory=dict)
    """Topic -> recorded messages the fresh node did not reproduce (or extra ones it sent)."""
    notes: list[str] = field(default_factory=list)
    """What limited the check: a damaged bag is compared up to its first loss (and why)."""

    def passed(self, tolerance: float) -> bool:
        return not self.missing and all(v <= tolerance for f in self.max_diff.values() for v in f.values())


def _fields(key: str, msg: Any) -> dict[str, float]:
    """The numeric content of an output message, by field name."""
    if key in ("attitude_sp", "pos_adapt", "att_adapt"):
        v = msg.vector
        return {"x": v.x, "y": v.y, "z": v.z}
    if key in ("thrust_sp", "wrench_cmd"):
        f, t = msg.wrench.force, msg.wrench.torque
        return {
            "force.x": f.x,
            "force.y": f.y,
            "force.z": f.z,
            "torque.x": t.x,
            "torque.y": t.y,
            "torque.z": t.z,
        }
    if key == "motor_cmd":
        return {f"velocity[{i}]": v for i, v in enumerate(msg.velocity)}
    raise KeyError(key)


def _find(topics: Iterable[str], rel: str) -> str | None:
    for t in topics:
        if t == "/" + rel or t.endswith("/" + rel):
            return t
    return None


def replay_check(
    bag: str | Path,
    nodes: Iterable[str] = ("position", "attitude"),
    overrides: Iterable[str] = (),
    *,
    step_timeout: float = 10.0,
    progress: Callable[[str, int, int], None] | None = None,
) -> ReplayResult:
    """Replay ``bag``'s controller inputs into fresh controller nodes; see the module docstring.

    Raises:
        quadsim.bags.format.BagError: the bag is missing or unreadable.
        ReplayError: no scenario in the bag, a free-running bag, an unknown node name, a needed
            topic missing, or a fresh node that stops answering.
        ScenarioError: an override is invalid.
    """
    nodes = list(dict.fromkeys(nodes))
    for n in nodes:
        if n not in _NODE_NAME:
            raise ReplayError(f"--nodes: unknown node {n!r} (choose from position, attitude)")
    with BagReader(bag) as reader:
        custom = reader.custom_data
        if "quadsim.scenario" not in custom:
            raise ReplayError(f"{bag}: no scenario stored in the bag (not recorded by quadsim)")
        pace = custom.get("quadsim.pace")
        if is_free_running(pace):
            raise ReplayError(
                f"{bag}: flown {pace}, so its controllers' inputs and outputs are not paired step by "
                "step and no replay can reproduce them; replay-check needs a lockstep bag (quadsim run "
                "without --rtf)"
            )
        data = yaml.safe_load(custom["quadsim.scenario"])
        scenario = scenario_from_mapping(apply_overrides(data, overrides), f"{bag} (stored scenario)")
        outside = custom.get("quadsim.external")
        if outside:
            raise ReplayError(f"{bag}: flown with {outside} external (one's own nodes): nothing to rebuild")
        why = same_controller(scenario, custom.get("quadsim.controller_source"))
        if why is not None:
            raise ReplayError(f"{bag}: {why}")
        plugin = plugin_of(scenario)
        full = plugin is not None and plugin.full
        if full and "position" in nodes:
            nodes = [n for n in nodes if n != "position"]
            if not nodes:
                raise ReplayError(
                    f"{bag}: flown by a full-level controller ({scenario.controller.type}): there is no "
                    "position loop to replay (--nodes attitude)"
                )
        names = [t.name for t in reader.topics()]
        wanted: dict[str, str] = {}
        for n in nodes:
            for key in (*_inputs(n, full), *_outputs(n)):
                topic = _find(names, by_key(key).name)
                if topic is None:
                    raise ReplayError(f"{bag}: topic {by_key(key).name} is not in the bag")
                wanted[key] = topic
        by_topic: dict[str, list[tuple[int, bytes]]] = {t: [] for t in wanted.values()}
        for topic, _type, stamp, raw in reader.messages(set(wanted.values()), check=True):
            by_topic[topic].append((stamp, bytes(raw)))
        damage = reader.damage
    notes = _cut_at_damage(bag, damage, by_topic)
    recorded = {key: by_topic[topic] for key, topic in wanted.items()}
    result = ReplayResult(notes=notes)
    for n in nodes:
        _replay_one(n, scenario, recorded, result, step_timeout, progress, full)
    return result


def _cut_at_damage(
    bag: str | Path, damage: list[Any], by_topic: dict[str, list[tuple[int, bytes]]]
) -> list[str]:
    """Keep the recorded messages before the first loss (a controller's state after a gap cannot
    be reproduced); the notes say where and why.

    Raises:
        ReplayError: a loss whose time is not known, or nothing recorded before the first loss.
    """
    lossy = [d for d in damage if d.lost != 0 and (d.topic is None or d.topic in by_topic)]
    notes = [f"damaged: {d}" for d in damage]
    if not lossy:
        return notes
    unknown = [d for d in lossy if d.log_time is None]
    if unknown:
        raise ReplayError(f"cannot tell up to when the bag is sound: {unknown[0]}")
    cut = min(d.log_time for d in lossy)
    for items in by_topic.values():
        items[:] = [m for m in items if m[0] < cut]
    if not any(by_topic.values()):
        raise ReplayError(f"no message readable before the damage: {lossy[0]}")
    return [f"compared up to t = {cut * 1e-9:.3f} s: the bag lost messages from there", *notes]


def _replay_one(
    which: str,
    scenario: Scenario,
    recorded: dict[str, list[tuple[int, bytes]]],
    result: ReplayResult,
    step_timeout: float,
    progress: Callable[[str, int, int], None] | None,
    full: bool = False,
) -> None:
    import rclpy
    from rclpy.serialization import deserialize_message
    from rclpy.signals import SignalHandlerOptions

    from quad_ros.rosnode import CONTRACT_QOS, SUBSCRIPTION_QOS, make_executor
    from quadsim.graph.launch import DomainLease, node_parameters, write_params_file

    params = node_parameters(scenario)
    params[_NODE_NAME[which]]["wait_for_recorder"] = False  # the driver is its only reader
    ns = f"/replay/{which}"
    node_name = _NODE_NAME[which]
    with DomainLease() as lease:
        import tempfile

        with tempfile.TemporaryDirectory(prefix="quadsim-replay-") as tmp:
            pfile = write_params_file(Path(tmp) / "params.yaml", {node_name: params[node_name]}, ns)
            saved = os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE")
            os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "OFF"
            ctx = rclpy.Context()
            try:
                rclpy.init(
                    args=["--ros-args", "--params-file", str(pfile)],
                    context=ctx,
                    domain_id=lease.domain_id,
                    signal_handler_options=SignalHandlerOptions.NO,
                )
            finally:
                if saved is None:
                    os.environ.pop("ROS_AUTOMATIC_DISCOVERY_RANGE", None)
                else:
                    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = saved
            try:
                if which == "position":
                    from quad_position_ctrl.position_ctrl_node import PositionCtrlNode as Cls
                else:
                    from quad_attitude_ctrl.attitude_ctrl_node import AttitudeCtrlNode as Cls
                node = Cls(context=ctx, namespace=ns.lstrip("/"))
                node.reject_unknown_parameters()
                driver = rclpy.create_node("replay_driver", namespace=ns.lstrip("/"), context=ctx)
                pubs = {
                    key: driver.create_publisher(msgs.message_class(key), by_key(key).name, CONTRACT_QOS)
                    for key in _inputs(which, full)
                }
                got: dict[str, dict[int, bytes]] = {key: {} for key in _outputs(which)}
                for key in _outputs(which):
                    driver.create_subscription(
                        msgs.message_class(key),
                        by_key(key).name,
                        _collector(got[key]),
                        SUBSCRIPTION_QOS,
                        raw=True,
                    )
                executor = make_executor(context=ctx)
                executor.add_node(node)
                executor.add_node(driver)
                _wait_matched(node, pubs, executor, step_timeout)
                _drive(which, node, pubs, recorded, got, executor, step_timeout, progress)
            finally:
                for n in (locals().get("node"), locals().get("driver")):
                    if n is not None:
                        n.destroy_node()
                ctx.try_shutdown()
    for key in _outputs(which):
        name = by_key(key).name
        cls = msgs.message_class(key)
        fresh = got[key]
        rec = dict(recorded[key])
        diffs: dict[str, float] = {}
        n = 0
        for stamp, raw in rec.items():
            if stamp not in fresh:
                continue
            a = _fields(key, deserialize_message(fresh[stamp], cls))
            b = _fields(key, deserialize_message(raw, cls))
            for f in set(a) | set(b):
                d = abs(a.get(f, math.nan) - b.get(f, math.nan))
                d = math.inf if math.isnan(d) else d
                diffs[f] = max(diffs.get(f, 0.0), d)
            n += 1
        lacking = len(set(rec) ^ set(fresh))
        result.max_diff[name] = diffs
        result.compared[name] = n
        if lacking:
            result.missing[name] = lacking


def _wait_matched(node: Any, pubs: dict[str, Any], executor: Any, timeout: float) -> None:
    """Spin until the node's subscriptions (volatile) have matched the driver's publishers and the
    node has matched its readers: a message published before would not reach it."""
    deadline = time.monotonic() + timeout
    while not (all(p.get_subscription_count() for p in pubs.values()) and node.endpoints_matched()):
        if time.monotonic() > deadline:
            raise ReplayError(f"the fresh controller did not match the replay's topics within {timeout:g} s")
        executor.spin_once(timeout_sec=0.01)


def _collector(store: dict[int, bytes]) -> Callable[[bytes], None]:
    from quad_common.cdr import leading_stamp_ns

    def on(raw: bytes) -> None:
        store[leading_stamp_ns(raw)] = raw

    return on


def _drive(
    which: str,
    node: Any,
    pubs: dict[str, Any],
    recorded: dict[str, list[tuple[int, bytes]]],
    got: dict[str, dict[int, bytes]],
    executor: Any,
    step_timeout: float,
    progress: Callable[[str, int, int], None] | None,
) -> None:
    """Publish each due step's inputs, then wait for the node's answer to that step."""
    trigger = _outputs(which)[0]
    out_stamps = sorted(s for s, _ in recorded[trigger])
    queues = {key: list(recorded[key]) for key in pubs}
    heads = dict.fromkeys(pubs, 0)
    answers = got[trigger]
    for i, stamp in enumerate(out_stamps):
        for key, pub in pubs.items():
            q = queues[key]
            while heads[key] < len(q) and q[heads[key]][0] <= stamp:
                pub.publish(q[heads[key]][1])
                heads[key] += 1
        deadline = time.monotonic() + step_timeout
        while stamp not in answers:
            if time.monotonic() > deadline:
                raise ReplayError(
                    f"the fresh {which} controller gave no output for t = {stamp * 1e-9:.3f} s "
                    f"within {step_timeout:g} s (waiting for {node.gate.waiting_for() if node.gate else '?'})"
                )
            executor.spin_once(timeout_sec=0.05)
        if progress is not None and i % 1000 == 0:
            progress(which, i, len(out_stamps))
    # Let the last step's other outputs arrive.
    deadline = time.monotonic() + step_timeout
    last = out_stamps[-1] if out_stamps else -1
    while any(last not in got[k] for k in got if any(s == last for s, _ in recorded[k])):
        if time.monotonic() > deadline:
            break
        executor.spin_once(timeout_sec=0.05)


def format_result(result: ReplayResult, tolerance: float) -> str:
    """The per-topic, per-field table."""
    lines = [*result.notes, f"{'topic':36} {'field':12} {'max |diff|':>12}   messages"]
    for topic, fields in result.max_diff.items():
        for f in sorted(fields):
            lines.append(f"{topic:36} {f:12} {fields[f]:12.3e}   {result.compared[topic]}")
        if not fields:
            lines.append(f"{topic:36} {'-':12} {'-':>12}   {result.compared[topic]}")
    for topic, n in result.missing.items():
        lines.append(f"{topic}: {n} messages recorded but not reproduced, or reproduced but not recorded")
    verdict = "PASS" if result.passed(tolerance) else "FAIL"
    lines.append(f"{verdict} (tolerance {tolerance:g})")
    return "\n".join(lines)


__all__ += ["ReplayError", "format_result"]
_ = ScenarioError  # re-exported for the CLI's error handling
