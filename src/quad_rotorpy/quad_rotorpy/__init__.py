"""RotorPy 3.0.0 as the plant of the node graph: a peer simulator behind the topic contract."""
