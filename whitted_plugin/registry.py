"""Registration of the plugins with Mitsuba, once per variant."""

from __future__ import annotations

import mitsuba as mi

INTEGRATOR_NAME = "whitted"
BSDF_NAME = "whitted_bsdf"

_registered: dict[str, dict[str, type]] = {}


def register() -> dict[str, type]:
    """Define and register the plugins for the active variant.

    The integrator is ``whitted`` and the surface model ``whitted_bsdf``: Mitsuba's plugin manager
    keys plugins by name alone, whatever their kind, so the two cannot share a name. Mitsuba binds
    a Python plugin class to the variant active when it was defined, so call this again after
    ``mi.set_variant``. Returns the classes, keyed by plugin kind.
    """
    from .bsdfs import whitted as whitted_bsdf
    from .integrators import whitted as whitted_integrator

    variant = mi.variant()
    if variant is None:
        raise RuntimeError("no Mitsuba variant is set: call mi.set_variant(...) first")
    if variant not in _registered:
        bsdf = whitted_bsdf.define()
        integrator = whitted_integrator.define()
        mi.register_bsdf(BSDF_NAME, lambda props: bsdf(props))
        mi.register_integrator(INTEGRATOR_NAME, lambda props: integrator(props))
        _registered[variant] = {"bsdf": bsdf, "integrator": integrator}
    return _registered[variant]
