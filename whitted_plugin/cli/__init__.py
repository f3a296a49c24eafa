"""The ``whitted`` command line."""
