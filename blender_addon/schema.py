"""The integrator's settings, as ``whitted_plugin.settings`` describes them, without importing Mitsuba.

The add-on builds its property group from :data:`whitted_plugin.settings.SETTINGS` when it registers,
long before the first render. ``import whitted_plugin.settings`` would run the package's
``__init__``, which loads Dr.Jit and Mitsuba (and raises where no backend works, where the add-on must
still register and say what to install). The module imports nothing heavy, so its file is loaded on
its own, as :mod:`.backend` loads ``backend.py`` (the same file as the package's, so the same
settings; the integrator and the USD reader use the package's copy).
"""

import sys

from . import package_files

_module = None


def settings():
    """The ``whitted_plugin.settings`` module (``SETTINGS``, ``BY_NAME``, ``make_config`` ...): the
    package's own where it was imported before the add-on first asked, else the file loaded on its
    own; the same module from then on (so that ``SettingError`` is one class)."""
    global _module
    if _module is None:
        _module = sys.modules.get("whitted_plugin.settings") or package_files.load("settings.py",
                                                                                    "_whitted_render_settings")
    return _module


def default(name: str):
    """A setting's default (``memory_budget``: 1024 MB)."""
    return settings().BY_NAME[name].default


def blender_settings():
    """The settings that are properties of ``scene.whitted``, each under the setting's name (those
    with a Blender label; ``aa``, ``aa_grid`` and ``aovs`` the add-on derives from its own settings)."""
    return [s for s in settings().SETTINGS if s.blender]
