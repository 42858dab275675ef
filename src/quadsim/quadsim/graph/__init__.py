"""The node graph: the five nodes launched and recorded, bags played into a graph, replays checked.

- :mod:`~quadsim.graph.launch`: ``quadsim run --mode processes|single`` (domains, parameters,
  the start handshake, the in-process recorder, the stop);
- :mod:`~quadsim.graph.fly`: a flight of the graph into a bag and what the bag says of the run;
- :mod:`~quadsim.graph.plants`: which plant node flies (ours or RotorPy) and its parameters;
- :mod:`~quadsim.graph.recorder`: the recorder node (console script ``recorder``);
- :mod:`~quadsim.graph.player`: the player node (``quadsim play``, console script ``player``);
- :mod:`~quadsim.graph.replay`: ``quadsim replay-check``;
- :mod:`~quadsim.graph.watch`: the launcher's ear on ``/diagnostics``.

May import: rclpy, ``quad_common``, ``quad_ros``, ``quadsim.sim``, ``quadsim.bags``; not the study or
the live view (``test/test_layers.py``).
"""
