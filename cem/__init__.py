"""``python -m cem`` runs the ``cem`` command line; the library itself is :mod:`cem_core`."""
