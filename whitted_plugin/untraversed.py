"""Python state of Mitsuba plugins kept out of Dr.Jit's traversal.

A frozen function (the integrator's replayed step, :mod:`.integrators.wavefront`) walks its inputs
on every call, the scene included, and through the scene every plugin written in Python: each
value in such a plugin's ``__dict__`` costs a few to tens of microseconds there (a Python callback
per value, even for a ``bool`` or ``None``), and a scene's BSDFs are walked once per depth of the
tree. So a plugin keeps its Python state in a :class:`Holder` (one value to walk, which Dr.Jit
does not enter) and exposes it through :func:`held` properties; the arrays that its kernels read
stay in the ``__dict__``, where a recording finds them.
"""

from __future__ import annotations

from typing import ClassVar


class Holder:
    """An object whose attributes Dr.Jit does not traverse: a PyTree with no fields (an empty
    ``DRJIT_STRUCT``), which costs nothing to walk (a plain object costs a warning's worth)."""

    DRJIT_STRUCT: ClassVar[dict] = {}


def held(name: str, holder: str = "_held") -> property:
    """A property that keeps the attribute ``name`` in the object's :class:`Holder` ``holder``."""
    return property(lambda self: getattr(getattr(self, holder), name),
                    lambda self, value: setattr(getattr(self, holder), name, value),
                    doc=f"``{name}``, kept out of Dr.Jit's traversal (see :mod:`whitted_plugin.untraversed`).")
