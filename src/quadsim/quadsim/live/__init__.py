"""The live view: a flight served to Foxglove over its WebSocket protocol, while it flies or on replay.

- :mod:`quadsim.live.scene` -- the 3D scene as plain values (pure; no socket, no Foxglove);
- :mod:`quadsim.live.feed` -- messages in, scene updates and raw messages out, decimated, with the
  tap on the bag writer (:class:`~quadsim.live.feed.TappedWriter`) and on the direct loop's sink;
- :mod:`quadsim.live.server` -- the foxglove-sdk server, its channels, the scene as SDK messages;
- :mod:`quadsim.live.view` -- ``quadsim view``: whatever graph runs on a ROS domain;
- :mod:`quadsim.live.layout` -- the Foxglove layout shipped as ``docs/foxglove-layout.json``.

:func:`open_live` is what the commands call (``quadsim run --foxglove``, ``quadsim play --foxglove``,
``quadsim view``).

May import: ``quadsim.sim``, ``quadsim.bags``, rclpy (``view``), foxglove-sdk; not the graph or the
study: the commands hand it what it shows (``test/test_layers.py``).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any

from quad_common.vehicle import VehicleParams
from quadsim.live.feed import DEFAULT_MAX_RATE_HZ, LiveFeed, TappedWriter
from quadsim.live.scene import Scene, VehicleShape, planned_path
from quadsim.live.server import (
    DEFAULT_ADDRESS,
    ChannelSpec,
    LiveError,
    LiveServer,
    contract_channels,
    contract_fixers,
    parse_address,
)

__all__ = [
    "DEFAULT_ADDRESS",
    "DEFAULT_MAX_RATE_HZ",
    "LiveError",
    "LiveSession",
    "bag_live",
    "open_live",
    "scene_for",
]


def scene_for(scenario: Any | None) -> Scene:
    """A fresh scene for a run of ``scenario`` (its plant's vehicle, its reference as the planned
    path); for ``None`` (a graph whose scenario is not known) the default vehicle and the
    reference drawn as it is received."""
    if scenario is None:
        return Scene(VehicleShape(VehicleParams()))
    from quad_reference.trajectories import make_reference

    ref = make_reference(scenario.reference)
    path = planned_path(lambda t: ref.sample(t).position, scenario.duration)
    return Scene(VehicleShape(scenario.plant.vehicle), path)


_GT_ODOM = "/ground_truth/odom"


def bag_live(reader: Any, topics: Iterable[str] | None = None) -> tuple[Scene, list[ChannelSpec], str, str]:
    """What ``quadsim play --foxglove`` serves of an open :class:`quadsim.bags.reader.BagReader`: the
    scene (the vehicle and planned path of the scenario the bag holds, if it holds one this
    version loads), a channel per topic (``topics``: only those) with the bag's own schema text,
    the vehicle namespace (of its ``.../ground_truth/odom``; ``/quad`` if none) and a note
    (empty, or why the scenario was not used)."""
    import yaml

    from quadsim.sim.scenario import scenario_from_mapping

    scenario, note = None, ""
    text = reader.custom_data.get("quadsim.scenario")
    if text:
        try:
            data = yaml.safe_load(text)
            if not isinstance(data, dict):
                raise ValueError("not a YAML mapping")
            scenario = scenario_from_mapping(data, "quadsim.scenario")
        except (yaml.YAMLError, ValueError, TypeError) as exc:
            note = f"the bag's scenario cannot be loaded ({exc}): drawing the default vehicle"
    else:
        note = "the bag holds no scenario: drawing the default vehicle"
    definitions = reader.definitions()
    wanted = None if topics is None else set(topics)
    channels = [
        ChannelSpec(t.name, t.type, *definitions[t.type])
        for t in reader.topics()
        if (wanted is None or t.name in wanted) and t.type in definitions
    ]
    odoms = [c.topic for c in channels if c.topic.endswith(_GT_ODOM)]
    namespace = odoms[0][: -len(_GT_ODOM)] if odoms else "/quad"
    return scene_for(scenario), channels, namespace or "/", note


@dataclass
class LiveSession:
    """A running live view: the server and the feed that fills it."""

    server: LiveServer
    feed: LiveFeed

    @property
    def tap(self) -> Callable[[str, int, bytes], None]:
        """Give it every message: ``tap(topic, stamp_ns, cdr_bytes)``."""
        return self.feed

    def tapped(self, writer: Any) -> TappedWriter:
        """``writer`` (a BagWriter) handing every message it wrote to the feed as well."""
        return TappedWriter(writer, self.feed)

    def wait_for_subscriber(self, timeout: float) -> bool:
        return self.server.wait_for_subscriber(timeout)

    def close(self) -> None:
        self.server.stop()

    def __enter__(self) -> LiveSession:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def open_live(
    address: str,
    scene: Scene,
    *,
    namespace: str = "/quad",
    channels: Iterable[ChannelSpec] | None = None,
    fixers: Mapping[str, Callable[[bytes], bytes]] | None = None,
    max_rate_hz: float = DEFAULT_MAX_RATE_HZ,
) -> LiveSession:
    """Start serving on ``address`` (``[HOST:]PORT``): the contract topics under ``namespace``
    (or ``channels``, e.g. a bag's) and the scene. ``fixers`` default to the bag writer's for
    the contract topics (pass ``{}`` for bytes already as a bag holds them).

    Raises:
        LiveError: a malformed address, a port in use, an unknown host, a bad ``max_rate_hz``.
    """
    if not max_rate_hz >= 0.0:
        raise LiveError(f"--foxglove-rate: must be >= 0 Hz (0: every message), got {max_rate_hz}")
    host, port = parse_address(address)
    specs = list(channels) if channels is not None else contract_channels(namespace)
    server = LiveServer(host, port, specs)
    feed = LiveFeed(
        scene,
        server,
        namespace=namespace,
        fixers=contract_fixers(namespace) if fixers is None else fixers,
        max_rate_hz=max_rate_hz,
    )
    return LiveSession(server, feed)
