"""reference_node: the desired trajectory, one point per position-loop step.

Subscribes ``/clock`` (published every ``clock_decimation`` steps in lockstep, every step when
free-running); at each step k that is due
at its decimation (the position loop's) it publishes ``reference``
(trajectory_msgs/MultiDOFJointTrajectory, one point) sampled at k dt from
:func:`quad_reference.trajectories.make_reference`."""

from __future__ import annotations

import sys

from quad_common.lockstep import InputSpec, Step
from quad_reference.config import ReferenceConfig
from quad_reference.trajectories import make_reference, to_wire
from quad_ros.rosnode import GraphNode, all_fields, main_for
from quad_ros.rosparams import ParamBinding

__all__ = ["ReferenceNode", "main"]


class ReferenceNode(GraphNode):
    """The reference generator of one vehicle as a node (see the module docstring)."""

    def __init__(self, **kwargs: object) -> None:
        super().__init__("reference_node", **kwargs)
        self.binding = ParamBinding(self, ReferenceConfig(), read_only=all_fields(ReferenceConfig))
        cfg = self.binding.value
        self.trajectory = make_reference(cfg.reference)
        self.publisher("reference")
        # Free-running, the plant publishes /clock at every step (quad_dynamics.dynamics_node).
        clock_n = cfg.clock_decimation if self.lockstep else 1
        self.setup_inputs(cfg.decimation, [InputSpec("clock", clock_n)], always_lockstep=True)

    def compute(self, step: Step) -> None:
        self.publish("reference", to_wire(self.trajectory.sample(step.k * self.dt), step.stamp_ns))


def main(args: list[str] | None = None) -> int:
    """``ros2 run quad_reference reference_node``."""
    return main_for(ReferenceNode, args)


if __name__ == "__main__":
    sys.exit(main())
