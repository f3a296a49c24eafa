"""Errors the command line reports in one line."""


class UsageError(Exception):
    """A mistake in how the command was called or in its input; exit status 2, no traceback."""
