"""Recording a flight: the sink that turns wire tuples into contract messages in a bag.

The direct loop and (later) the recorder node write through the same :class:`BagWriter`, so a
direct-mode bag and a node-graph bag hold the same topics, types, frames and stamps.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import yaml

from quad_common import cdr
from quad_common.params import to_mapping
from quad_common.topics import CONTRACT, QOS_DEPTH, resolve
from quadsim.bags.format import DEFAULT_CHUNK_SIZE, QosProfile
from quadsim.bags.writer import BagWriter
from quadsim.sim.config import plugin_of
from quadsim.sim.flight import FlightResult, Sink, fly
from quadsim.sim.scenario import Scenario

__all__ = [
    "CONTRACT_QOS_PROFILE",
    "LOCKSTEP",
    "BagSink",
    "fly_recorded",
    "free_running",
    "is_free_running",
    "modes_text",
    "open_bag",
]

CONTRACT_QOS_PROFILE = QosProfile(durability="transient_local", depth=QOS_DEPTH)
"""The QoS every contract publisher offers (quad_ros.rosnode.CONTRACT_QOS), as a bag records it."""


LOCKSTEP = "lockstep"
"""The pace (custom data ``quadsim.pace``) of a deterministic run: the graph in lockstep, or the
direct loop, which keeps the same schedule."""
_FREE = "free-running"


def free_running(realtime_factor: float) -> str:
    """The pace of a free-running graph run: ``free-running at 2x real time``."""
    return f"{_FREE} at {realtime_factor:g}x real time"


def is_free_running(pace: str | None) -> bool:
    """Whether a bag's ``quadsim.pace`` says the run was free-running (None, a bag written before
    the key existed: not known to be)."""
    return pace is not None and pace.startswith(_FREE)


def open_bag(
    path: Path | str,
    scenario: Scenario,
    *,
    mode: str,
    pace: str = LOCKSTEP,
    overwrite: bool = False,
    chunk_size: int = DEFAULT_CHUNK_SIZE,
) -> BagWriter:
    """A bag writer for a run of ``scenario``: the scenario (fully resolved, as YAML) in the bag's
    custom metadata under ``quadsim.scenario``, with its name, ``quadsim.controller``,
    ``quadsim.mode`` and ``quadsim.pace`` (:data:`LOCKSTEP` or :func:`free_running`: only a
    lockstep bag can be replayed step for step). Refuses an existing bag unless ``overwrite``.
    ``chunk_size``: see :class:`quadsim.bags.writer.BagWriter`."""
    custom = {
        "quadsim.scenario": yaml.safe_dump(to_mapping(scenario, compact=True), sort_keys=False),
        "quadsim.scenario_name": scenario.name,
        "quadsim.controller": scenario.controller.type,
        "quadsim.mode": mode,
        "quadsim.pace": pace,
        "quadsim.plant": "quadsim",  # the plant that flew (quadsim.graph.plants; --plant rotorpy replaces it)
    }
    plugin = plugin_of(scenario)
    if plugin is not None:  # which code flew: replay-check and rerun refuse another
        custom["quadsim.controller_source"] = plugin.source
    return BagWriter(path, overwrite=overwrite, custom_data=custom, chunk_size=chunk_size)


class BagSink:
    """A :class:`quadsim.sim.flight.Sink` writing every contract topic into a rosbag2 MCAP bag.

    The scenario (fully resolved, as YAML) is kept in the bag's custom metadata under
    ``quadsim.scenario``, with ``quadsim.controller`` and ``quadsim.mode``.
    """

    def __init__(
        self,
        path: Path | str,
        scenario: Scenario,
        *,
        namespace: str = "/quad",
        mode: str = "direct",
        overwrite: bool = False,
    ) -> None:
        self.writer = open_bag(path, scenario, mode=mode, overwrite=overwrite)
        self.path = Path(path)
        self._names: dict[str, str] = {}
        self._encode = dict(cdr.ENCODE)
        self.counts: dict[str, int] = {}
        for topic in CONTRACT:
            name = resolve(topic.name, namespace)
            self.writer.add_topic(name, topic.type_name, CONTRACT_QOS_PROFILE)
            self._names[topic.key] = name
            self.counts[name] = 0

    def write(self, key: str, stamp_ns: int, value: object) -> None:
        """Encode (quad_common.cdr, the bytes a node publishes) and write one published value."""
        name = self._names[key]
        self.writer.write(name, stamp_ns, self._encode[key](value), exact=True)
        self.counts[name] += 1

    def close(self) -> None:
        """Finish the bag (summary, metadata.yaml)."""
        self.writer.close()

    def __enter__(self) -> BagSink:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def modes_text(modes: Iterable[tuple[float, str, str]]) -> str:
    """The failsafe mode changes as bag custom data ``quadsim.failsafe_modes``: JSON
    ``[[t s, loop, mode], ...]``, the same in every mode of running."""
    return json.dumps([[t, loop, mode] for t, loop, mode in modes])


def fly_recorded(
    scenario: Scenario,
    bag: BagSink | None,
    *,
    sink: Sink | None = None,
    progress: Callable[[int, Any], None] | None = None,
) -> FlightResult:
    """Fly ``scenario`` with the direct loop into ``bag`` (or, without one, into ``sink``: a live
    view), store the failsafe mode changes in the bag and close it whatever happens.

    Raises what :func:`quadsim.sim.flight.fly` raises (a controller's fault) and the bag's
    :class:`quadsim.bags.format.BagWriteError` (the disk filled: the bag is readable up to its
    last complete chunk).
    """
    try:
        result = fly(scenario, sink=bag if bag is not None else sink, progress=progress)
        if bag is not None:
            modes = sorted((round(t, 3), loop, mode) for t, loop, mode in result.log.modes)
            bag.writer.set_custom_data("quadsim.failsafe_modes", modes_text(modes))
    finally:
        if bag is not None:
            bag.close()
    return result
