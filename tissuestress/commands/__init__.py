"""Sub-commands of the ``tissuestress`` CLI, one module each (see :mod:`tissuestress.cli`)."""
