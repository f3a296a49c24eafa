"""Whitted Render: a Blender render engine that goes through USD to the ``whitted`` Mitsuba integrator.

Laid out as Cycles' add-on is: :mod:`.engine` (the RenderEngine bridge, :mod:`.viewport` its Rendered
viewport), :mod:`.properties`, :mod:`.ui`, :mod:`.operators`, :mod:`.preferences`,
:mod:`.version_update` (old files' settings), and :mod:`.export` (the depsgraph-to-USD writer).
Mitsuba and Dr.Jit load on the first render, not at start-up.
"""

from . import engine, farm, operators, preferences, properties, ui, version_update

_modules = (properties, preferences, engine, operators, farm, ui, version_update)


def register():
    for module in _modules:
        module.register()


def unregister():
    for module in reversed(_modules):
        module.unregister()
