"""What the ray tree needs to know about a scene's surfaces, found once per scene."""

from __future__ import annotations

import mitsuba as mi


def scene_lobes(scene: mi.Scene) -> set:
    """Which ray-spawning lobes (delta reflection, delta transmission, null) the scene's surfaces have.

    Children of a kind no surface can produce are not built at all. Instances hide their shapes'
    BSDFs, so a scene with instances is assumed to have every kind.
    """
    kinds = {mi.BSDFFlags.DeltaReflection, mi.BSDFFlags.DeltaTransmission, mi.BSDFFlags.Null}
    found = set()
    for shape in scene.shapes():
        bsdf = shape.bsdf()
        if bsdf is None or shape.class_name() == "Instance":
            return kinds
        found |= {k for k in kinds if mi.has_flag(bsdf.flags(), k)}
    return found
