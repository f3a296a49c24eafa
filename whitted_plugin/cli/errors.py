"""Errors the command line reports in one line."""


class UsageError(Exception):
    """A mistake in how the command was called or in its input; exit status 2, no traceback."""


def use_variant(name: str | None) -> str:
    """Activate the Mitsuba variant ``name`` (default: the best one here) for a command; a variant
    that cannot run becomes a :class:`UsageError` saying why (and what to install)."""
    import whitted_plugin

    try:
        return whitted_plugin.set_variant(name)
    except (ValueError, AttributeError, ImportError, RuntimeError) as e:
        if name is None:
            raise UsageError(str(e)) from None
        raise UsageError(f"cannot use variant {name!r}: {e}") from None
