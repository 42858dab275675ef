"""A flight of the node graph into a bag, as ``quadsim run`` and ``quadsim rerun`` fly it.

Around the launcher (:func:`quadsim.graph.launch.run_graph`) the bag gets what says how the run
went: the plant that flew, the loops that flew outside (``--external``: replay-check cannot rebuild
them), and after the run the failsafe mode changes, the lockstep timeouts, the messages missing and
those of other publishers left out. The bag is closed whatever happens; a disk that fills while the
last chunk is written fails the run.
"""

from __future__ import annotations

import contextlib
import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from quad_dynamics.core import Status
from quadsim.bags.format import BagError
from quadsim.bags.writer import BagWriter
from quadsim.graph.launch import GraphRun, run_graph
from quadsim.graph.plants import PlantChoice
from quadsim.sim.record import modes_text
from quadsim.sim.scenario import Scenario

__all__ = ["GraphFlight", "fly_graph", "status_of"]


@dataclass
class GraphFlight:
    """How a graph flight went, its bag closed."""

    run: GraphRun
    status: Status
    """How the plant's flight ended (:data:`Status.RUNNING`: the run stopped without saying)."""
    label: str | None
    """The controller as the bag names it when loops flew outside (None: the scenario's)."""


def status_of(run: GraphRun) -> Status:
    """The plant's status at the end of ``run``: completed, or the envelope it left as its reason
    names it (``RUNNING`` when the run stopped for another reason)."""
    if run.status == "completed":
        return Status.COMPLETED
    for st in Status:
        if st is not Status.COMPLETED and st is not Status.RUNNING and st.value in run.reason:
            return st
    return Status.RUNNING


def fly_graph(
    scenario: Scenario,
    writer: BagWriter,
    *,
    plant: PlantChoice,
    external: Sequence[str] = (),
    tap: Callable[[BagWriter], Any] | None = None,
    **launch: Any,
) -> GraphFlight:
    """Fly ``scenario`` through the node graph into ``writer`` (an open bag, closed on return or on
    any exception) with ``plant`` and the ``external`` controller nodes; ``tap`` wraps the writer
    the recorder writes into (a live view's); ``launch``: the rest of
    :func:`quadsim.graph.launch.run_graph`'s options.

    Raises:
        quadsim.graph.launch.LaunchError: the graph could not be launched (the bag closed).
    """
    for key, value in plant.custom_data().items():
        writer.set_custom_data(key, value)
    label = None
    if external:
        label = f"{scenario.controller.type} with {' and '.join(external)} external"
        writer.set_custom_data("quadsim.controller", label)
        writer.set_custom_data("quadsim.external", ",".join(external))
    try:
        run = run_graph(
            scenario,
            writer if tap is None else tap(writer),
            plant=plant.name,
            external=list(external),
            **launch,
        )
    except BaseException:
        with contextlib.suppress(BagError):  # a full disk must not hide what happened
            writer.close()  # whatever happened, the bag is finished and readable
        raise
    if writer.failed is None:
        writer.set_custom_data("quadsim.failsafe_modes", modes_text(run.modes))
        writer.set_custom_data("quadsim.lockstep_timeouts", str(run.timeouts))
        writer.set_custom_data("quadsim.messages_missing", str(sum(run.missing.values())))
        writer.set_custom_data("quadsim.foreign_messages", json.dumps(run.foreign, sort_keys=True))
    try:
        writer.close()
    except BagError as exc:  # the disk filled while the last chunk was written
        run.status, run.exit_code = "failed", 1
        run.reason = f"{exc}: the bag is readable up to its last complete chunk (quadsim info)"
    return GraphFlight(run, status_of(run), label)
