"""Instancing: instanceable prims and ``PointInstancer`` to Mitsuba ``shapegroup`` + ``instance``.

Each prototype becomes one shape group, in the prototype's own space, and every copy is an
``instance`` with its world transform, so memory does not grow per copy. A native instance's
group is built from the first instance's proxies (so material bindings resolve as composed) and
shared by every instance of the same prototype with the same bound material. A PointInstancer
prototype's group excludes the prototype root's own transform, which
``ComputeInstanceTransformsAtTime`` already includes. Emitters cannot live in Mitsuba shape groups:
emission inside a prototype is dropped with a warning (UsdLux lights inside native instances are
translated per instance by the driver).
"""

from __future__ import annotations

import numpy as np
from pxr import Usd, UsdGeom, UsdShade

from .stage import gf_to_np


def instance_key(prim: Usd.Prim) -> tuple[str, str]:
    """Instances of one prototype share a group when the material they inherit is the same."""
    mat = UsdShade.MaterialBindingAPI(prim).ComputeBoundMaterial()[0]
    return str(prim.GetPrototype().GetPath()), str(mat.GetPath()) if mat else ""


def prototype_prims(root: Usd.Prim):
    """(prim, iterator) pairs over ``root`` and its descendants through instance proxies."""
    rng = Usd.PrimRange(root, Usd.TraverseInstanceProxies(Usd.PrimDefaultPredicate))
    return rng


def point_instances(ctx, prim: Usd.Prim) -> tuple[list[Usd.Prim], list[tuple[int, np.ndarray]]]:
    """Prototypes of a PointInstancer and (prototype index, world matrix in metres) per instance."""
    pi = UsdGeom.PointInstancer(prim)
    stage = prim.GetStage()
    protos = [stage.GetPrimAtPath(p) for p in pi.GetPrototypesRel().GetForwardedTargets()]
    indices = pi.GetProtoIndicesAttr().Get(ctx.time)
    if not protos or indices is None or len(indices) == 0:
        ctx.warn("instancer", prim, "PointInstancer has no prototypes or no protoIndices; skipped")
        return protos, []
    xforms = pi.ComputeInstanceTransformsAtTime(ctx.time, ctx.time, UsdGeom.PointInstancer.IncludeProtoXform,
                                                UsdGeom.PointInstancer.IgnoreMask)
    if xforms is None or len(xforms) != len(indices):
        ctx.warn("instancer", prim, "PointInstancer transforms do not match protoIndices; skipped")
        return protos, []
    mask = pi.ComputeMaskAtTime(ctx.time)
    invisible = set(pi.GetInvisibleIdsAttr().Get(ctx.time) or [])
    ids = pi.GetIdsAttr().Get(ctx.time)
    world = ctx.world(prim)
    out = []
    for i, (j, x) in enumerate(zip(indices, xforms, strict=True)):
        if mask and not mask[i]:
            continue
        if invisible and (ids[i] if ids is not None and i < len(ids) else i) in invisible:
            continue
        if not 0 <= j < len(protos) or not protos[j]:
            ctx.warn("instancer", prim, f"protoIndices refer to prototype {j} of {len(protos)}; those are skipped")
            continue
        m = world @ gf_to_np(x)
        if not np.isfinite(m).all():
            ctx.warn("instancer", prim, "some instance transforms are not finite; those are skipped")
            continue
        out.append((int(j), m))
    return protos, out
