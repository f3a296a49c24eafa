"""A deterministic Whitted ray tracer as Mitsuba 3 plugins.

``import whitted_plugin`` registers the ``whitted`` integrator and the ``whitted_bsdf`` BSDF for
the active Mitsuba variant, and does nothing else. When no variant is set it asks Dr.Jit which
backend it has (:mod:`whitted_plugin.backend`) and sets ``cuda_ad_rgb`` on a CUDA device, else
``llvm_ad_rgb``; where neither can run (no libLLVM >= 16, no GPU) it sets none and keeps the
reason in :data:`backend_problem`, and :func:`set_variant` raises
:class:`~whitted_plugin.backend.BackendError` with what to install. After ``mi.set_variant(...)``
call :func:`register` again, or use :func:`set_variant`.
"""

from __future__ import annotations

import mitsuba as mi

from . import backend
from .errors import RenderCancelled
from .registry import check_variant, register

__version__ = "0.1.0"


def set_variant(variant: str | None = None) -> str:
    """Activate ``variant`` (default: the best one Dr.Jit has here) and register the plugins.

    The variant is checked before Mitsuba switches to it, so a refused one leaves the active
    variant as it was.
    """
    variant = variant or backend.default_variant()
    check_variant(variant)
    backend.require(variant)
    if mi.variant() != variant:
        mi.set_variant(variant)
    register()
    return variant


#: Why no variant could be chosen at import (``None`` when one was). Importing never fails because of
#: the machine, so that ``whitted info`` (which needs no variant) runs anywhere and ``whitted render``
#: reports the problem in one line; :func:`set_variant` and :func:`register` raise it as
#: :class:`~whitted_plugin.backend.BackendError`.
backend_problem: str | None = None

if mi.variant() is None:
    try:
        set_variant()
    except backend.BackendError as e:
        backend_problem = str(e)
else:
    register()

__all__ = ["RenderCancelled", "__version__", "register", "set_variant"]
