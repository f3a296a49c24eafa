"""The integrator's settings, as ``whitted_plugin.settings`` describes them, without importing Mitsuba.

The add-on builds its property group from :data:`whitted_plugin.settings.SETTINGS` when it registers,
long before the first render. ``import whitted_plugin.settings`` would run the package's
``__init__``, which loads Dr.Jit and Mitsuba (and raises where no backend works, where the add-on must
still register and say what to install). The module imports nothing heavy, so its file is loaded on
its own, as :mod:`.backend` loads ``backend.py`` (the same file as the package's, so the same
settings; the integrator and the USD reader use the package's copy).
"""

import importlib.util
import os
import sys

_NAME = "_whitted_render_settings"
_module = None


def settings():
    """The ``whitted_plugin.settings`` module (``SETTINGS``, ``BY_NAME``, ``make_config`` ...): the
    package's own where it was imported before the add-on first asked, else the file loaded on its
    own; the same module from then on (so that ``SettingError`` is one class)."""
    global _module
    if _module is None:
        _module = sys.modules.get("whitted_plugin.settings") or _load()
    return _module


def _load():
    spec = importlib.util.find_spec("whitted_plugin")
    if spec is None or not spec.submodule_search_locations:
        raise ImportError("the whitted_plugin package is not installed (reinstall the add-on)")
    path = os.path.join(next(iter(spec.submodule_search_locations)), "settings.py")
    file_spec = importlib.util.spec_from_file_location(_NAME, path)
    module = importlib.util.module_from_spec(file_spec)
    sys.modules[_NAME] = module  # dataclasses look their module up while the file runs
    try:
        file_spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[_NAME]
        raise
    return module


def default(name: str):
    """A setting's default (``memory_budget``: 1024 MB)."""
    return settings().BY_NAME[name].default


def blender_settings():
    """The settings that are properties of ``scene.whitted``, each under the setting's name (those
    with a Blender label; ``aa``, ``aa_grid`` and ``aovs`` the add-on derives from its own settings)."""
    return [s for s in settings().SETTINGS if s.blender]
