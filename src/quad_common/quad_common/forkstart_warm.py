"""Imported last by the node server of :mod:`quad_common.forkstart` (its preload list), after the
node modules: loads the C type support of the message and service classes they imported, so that
each forked node finds it loaded (:func:`quad_common.forkstart.import_type_supports`)."""

from quad_common.forkstart import import_type_supports

LOADED = import_type_supports()
"""How many classes the server loaded."""
