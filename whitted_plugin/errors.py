"""Exceptions a caller of the renderer may want to catch (importable without a Mitsuba variant)."""


class RenderCancelled(Exception):
    """The progress callback asked to stop; raised after the pass that was running."""

    def __init__(self, done: int, total: int):
        super().__init__(f"render cancelled after pass {done} of {total}")
        self.done, self.total = done, total


class SceneError(ValueError):
    """A scene cannot be loaded; the message names the file (and the element, where known)."""


class UnsupportedVariant(ValueError):
    """The active Mitsuba variant is one the plugins cannot run in (scalar, spectral, polarized)."""
