"""The node executables the launcher starts, and the server it forks them from.

Kept apart from :mod:`quadsim.graph.launch` and light to import (no numpy, no rclpy, no cores):
``quadsim run`` starts the fork server (:func:`warm_up`) before it imports anything heavy, so that
the server's imports overlap the launcher's own.
"""

from __future__ import annotations

import os

__all__ = ["FORKED_MODULES", "FORK_ENV", "MODULES", "warm_up"]

MODULES = {
    "dynamics_node": "quad_dynamics.dynamics_node",
    "sensors_node": "quad_sensors.sensors_node",
    "reference_node": "quad_reference.reference_node",
    "position_ctrl_node": "quad_position_ctrl.position_ctrl_node",
    "attitude_ctrl_node": "quad_attitude_ctrl.attitude_ctrl_node",
    "rotorpy_plant_node": "quad_rotorpy.rotorpy_plant_node",
}
"""Node name -> the module whose ``main`` runs it (the console_scripts of each package)."""

FORK_ENV = "QUADSIM_FORK"
"""``0``: start every node with ``python -m`` (and the join barrier) instead of forking it from
the pre-imported server (quad_ros.forkstart)."""
FORKED_MODULES = tuple(m for n, m in MODULES.items() if n != "rotorpy_plant_node")
"""The modules the server imports: those of our own five nodes (RotorPy's starts with
``python -m``: it imports RotorPy, which our nodes do not need)."""


def warm_up() -> None:
    """Start the server that forks the node processes (quad_ros.forkstart) now, so that its
    imports overlap the caller's work; nothing when forking is off or unavailable."""
    from quad_ros import forkstart

    if os.environ.get(FORK_ENV, "1") != "0" and forkstart.available():
        # quadsim.cli too: a forked child re-runs the parent's main module (multiprocessing's
        # preparation), whose imports are then already there.
        forkstart.warm_up((*FORKED_MODULES, "quadsim.cli"))
