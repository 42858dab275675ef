"""The simulation without ROS: a scenario, the nodes' configuration, and the direct loop.

- :mod:`~quadsim.sim.scenario`: the scenario file (typed, validated) and the shipped ones;
- :mod:`~quadsim.sim.config`: a scenario as each node's configuration (the one place where
  scenario keys become node parameters, used by both the direct loop and the launcher);
- :mod:`~quadsim.sim.flight`: the direct loop, the five cores on the graph's schedule;
- :mod:`~quadsim.sim.batch`: its batched twin (N vehicles in numpy arrays, equal value for value);
- :mod:`~quadsim.sim.highband`: the rotor speeds' power above 20 Hz, filtered as they fly;
- :mod:`~quadsim.sim.record`: a flight written to a bag (:mod:`quadsim.bags`).

May import: the core packages, ``quadsim.bags``; never rclpy or a message package directly, and
nothing of the graph, the study or the live view (``test/test_layers.py``).
"""
