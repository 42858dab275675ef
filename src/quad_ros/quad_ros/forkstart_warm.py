"""Imported last by the node server of :mod:`quad_ros.forkstart` (its preload list), after the
node modules: does once, in the server, the start-up work each forked node would otherwise repeat.

- loads the C type support of the message and service classes the node modules imported
  (:func:`quad_ros.forkstart.import_type_supports`);
- works out the parameters of their configuration dataclasses, field docstrings included
  (:func:`quad_common.flatparams.prime`).
"""

from quad_common.flatparams import prime
from quad_ros.forkstart import import_type_supports

LOADED = import_type_supports()
"""How many message and service classes the server loaded."""
PRIMED = prime()
"""How many configuration dataclasses the server worked out."""
