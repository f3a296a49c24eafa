"""A deterministic Whitted ray tracer as Mitsuba 3 plugins.

``import whitted_plugin`` registers the ``whitted`` integrator and BSDF for the active Mitsuba
variant. When no variant is set it picks ``cuda_ad_rgb`` on a usable NVIDIA GPU, else
``llvm_ad_rgb`` (after pointing Dr.Jit at a libLLVM >= 16). After ``mi.set_variant(...)`` call
:func:`register` again.
"""

from __future__ import annotations

from . import backend
from .errors import RenderCancelled

__version__ = "0.1.0"

_report = backend.probe()
backend.configure_llvm(_report)

import mitsuba as mi  # noqa: E402  (Dr.Jit must see DRJIT_LIBLLVM_PATH before it loads)

from .registry import register  # noqa: E402


def set_variant(variant: str | None = None) -> str:
    """Activate ``variant`` (default: the best one for this machine) and register the plugins."""
    variant = variant or backend.default_variant(_report)
    if variant.startswith("llvm") and not _report.llvm:
        raise backend.BackendError(backend.no_backend_message(_report))
    if mi.variant() != variant:
        mi.set_variant(variant)
    register()
    return variant


if mi.variant() is None:
    set_variant()
else:
    register()

__all__ = ["RenderCancelled", "__version__", "register", "set_variant"]
