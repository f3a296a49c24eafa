"""Registration of the plugins with Mitsuba, once per variant."""

from __future__ import annotations

import mitsuba as mi

from . import backend
from .errors import UnsupportedVariant

INTEGRATOR_NAME = "whitted"
BSDF_NAME = "whitted_bsdf"

_registered: dict[str, dict[str, type]] = {}


def check_variant(variant: str) -> None:
    """Raise :class:`UnsupportedVariant` (one line, naming it) unless the plugins can run in ``variant``.

    The plugins are vectorised (Dr.Jit's LLVM or CUDA backend, not ``scalar_*``) and work on RGB
    or monochrome colour; the integrator is RGB only and says so when it is loaded.
    """
    if not variant.startswith(("llvm_", "cuda_")):
        why = "a scalar variant" if variant.startswith("scalar_") else "not a vectorised (llvm or cuda) variant"
    elif "spectral" in variant or "polarized" in variant:
        why = "spectral and polarized variants are not supported"
    else:
        return
    raise UnsupportedVariant(f"whitted_plugin cannot run in the Mitsuba variant '{variant}' ({why}); "
                             "use llvm_ad_rgb or cuda_ad_rgb")


def register() -> dict[str, type]:
    """Define and register the plugins for the active variant.

    The integrator is ``whitted`` and the surface model ``whitted_bsdf``: Mitsuba's plugin manager
    keys plugins by name alone, whatever their kind, so the two cannot share a name. Mitsuba binds
    a Python plugin class to the variant active when it was defined, so call this again after
    ``mi.set_variant``. An unsupported variant raises :class:`UnsupportedVariant`, and an LLVM
    variant on a libLLVM older than 16 (whose first kernel would abort the process) raises
    :class:`~whitted_plugin.backend.BackendError`. Returns the classes, keyed by plugin kind.
    """
    from .bsdfs import whitted as whitted_bsdf
    from .integrators import whitted as whitted_integrator
    from .sensors import equirectangular

    variant = mi.variant()
    if variant is None:
        raise RuntimeError("no Mitsuba variant is set: call mi.set_variant(...) first")
    if variant not in _registered:
        check_variant(variant)
        backend.require(variant)
        bsdf = whitted_bsdf.define()
        integrator = whitted_integrator.define()
        mi.register_bsdf(BSDF_NAME, lambda props: bsdf(props))
        mi.register_integrator(INTEGRATOR_NAME, lambda props: integrator(props))
        sensor = equirectangular.define()
        mi.register_sensor(equirectangular.NAME, lambda props: sensor(props))
        _registered[variant] = {"bsdf": bsdf, "integrator": integrator, "sensor": sensor}
    return _registered[variant]
