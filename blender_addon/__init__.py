"""Whitted Render: a Blender render engine that goes through USD to the ``whitted`` Mitsuba integrator.

Laid out as Cycles' add-on is: :mod:`.engine` (the RenderEngine bridge), :mod:`.properties`,
:mod:`.ui`, :mod:`.operators`, :mod:`.preferences`, and :mod:`.export` (the depsgraph-to-USD
writer). Mitsuba and Dr.Jit load on the first render, not at start-up.
"""

from . import engine, operators, preferences, properties, ui

_modules = (properties, preferences, engine, operators, ui)


def register():
    for module in _modules:
        module.register()


def unregister():
    for module in reversed(_modules):
        module.unregister()
