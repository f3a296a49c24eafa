"""Loading one file of the ``whitted_plugin`` package on its own, without running the package's ``__init__``.

The package's import loads Mitsuba and Dr.Jit and sets a variant; the add-on must register, show its
properties and say what is missing before any of that. ``backend.py`` and ``settings.py`` import only
the standard library, so they are loaded as modules of their own (the same files as the package's).
"""

import importlib.util
import os
import sys


def load(filename: str, module_name: str):
    """``whitted_plugin/<filename>`` as the module ``module_name`` (loaded once, then the same module)."""
    if module_name in sys.modules:
        return sys.modules[module_name]
    spec = importlib.util.find_spec("whitted_plugin")
    if spec is None or not spec.submodule_search_locations:
        raise ImportError("the whitted_plugin package is not installed (reinstall the add-on)")
    path = os.path.join(next(iter(spec.submodule_search_locations)), filename)
    file_spec = importlib.util.spec_from_file_location(module_name, path)
    module = importlib.util.module_from_spec(file_spec)
    sys.modules[module_name] = module  # dataclasses look their module up while the file runs
    try:
        file_spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[module_name]
        raise
    return module
