"""quadsim: the quadrotor stack's command line, its simulations, bags and studies, in rooms that
follow the data. Each room may import only the rooms before it (``test/test_layers.py``):

1. :mod:`quadsim.bags` -- rosbag2 MCAP bags: format, schemas, writer, reader, info;
2. :mod:`quadsim.sim` -- scenario, the nodes' configuration, the direct loop and its batched twin;
3. :mod:`quadsim.graph` -- the node graph: launcher, plants, recorder, player, replay-check;
   :mod:`quadsim.study` -- analysis, figures, report, summary, Monte Carlo;
   :mod:`quadsim.live` -- the live view (Foxglove); these three do not import each other;
4. :mod:`quadsim.cli` -- the ``quadsim`` command, which puts them together.

The laws themselves live in the core packages (``quad_common``, ``quad_dynamics``, ...), which
import nothing of ``quadsim``.
"""

import os as _os

# One BLAS thread: the cores do 3x3 and 4x4 linear algebra at set-up (the command filter's
# matrix exponential), where an OpenBLAS worker thread only spins on the second core (~0.1 s of
# CPU per run, stolen from the other nodes and the recorder on a 2-core machine).
_os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
