"""Instancing: instanceable prims and ``PointInstancer`` to shape groups and instance transforms.

Each prototype becomes one :class:`~.specs.ShapeGroupSpec`, in the prototype's own space, with
the world transform of every copy beside it (an :class:`~.specs.InstanceSpec` per native instance,
one (n, 4, 4) array per PointInstancer); the builder then flattens the copies into world-space
shapes or keeps Mitsuba ``instance`` shapes, whichever :mod:`.flatten` measured faster. A native
instance's group is built from the first instance's proxies (so material bindings resolve as
composed) and shared by every instance of the same prototype with the same bound material. A
PointInstancer prototype's group excludes the prototype root's own transform, which
``ComputeInstanceTransformsAtTime`` already includes. Emitters cannot live in Mitsuba shape groups:
emission inside a prototype is dropped with a warning (UsdLux lights inside native instances are
translated per instance by the driver).
"""

from __future__ import annotations

import numpy as np
from pxr import Usd, UsdGeom, UsdShade


def instance_key(prim: Usd.Prim) -> tuple[str, str]:
    """Instances of one prototype share a group when the material they inherit is the same."""
    mat = UsdShade.MaterialBindingAPI(prim).ComputeBoundMaterial()[0]
    return str(prim.GetPrototype().GetPath()), str(mat.GetPath()) if mat else ""


def point_instances(ctx, prim: Usd.Prim) -> tuple[list[Usd.Prim], np.ndarray, np.ndarray]:
    """Prototypes of a PointInstancer, and per instance drawn (mask, ``invisibleIds``, valid
    prototype index and finite transform, in ``protoIndices`` order) its prototype index (n,) and
    world matrix in metres (n, 4, 4). Vectorised: an instancer may hold millions of points."""
    pi = UsdGeom.PointInstancer(prim)
    stage = prim.GetStage()
    protos = [stage.GetPrimAtPath(p) for p in pi.GetPrototypesRel().GetForwardedTargets()]
    none = np.zeros(0, np.int64), np.zeros((0, 4, 4))
    indices = pi.GetProtoIndicesAttr().Get(ctx.time)
    if not protos or indices is None or len(indices) == 0:
        ctx.warn("instancer", prim, "PointInstancer has no prototypes or no protoIndices; skipped")
        return protos, *none
    xforms = pi.ComputeInstanceTransformsAtTime(ctx.time, ctx.time, UsdGeom.PointInstancer.IncludeProtoXform,
                                                UsdGeom.PointInstancer.IgnoreMask)
    if xforms is None or len(xforms) != len(indices):
        ctx.warn("instancer", prim, "PointInstancer transforms do not match protoIndices; skipped")
        return protos, *none
    indices = np.asarray(indices, dtype=np.int64)
    keep = np.ones(len(indices), bool)
    mask = pi.ComputeMaskAtTime(ctx.time)
    if mask is not None and len(mask):
        keep &= np.asarray(mask, bool)
    invisible = pi.GetInvisibleIdsAttr().Get(ctx.time)
    if invisible is not None and len(invisible):
        ids = pi.GetIdsAttr().Get(ctx.time)
        ids = np.asarray(ids, np.int64) if ids is not None and len(ids) == len(indices) else np.arange(len(indices))
        keep &= ~np.isin(ids, np.asarray(invisible, np.int64))
    valid = (indices >= 0) & (indices < len(protos))
    valid[valid] = np.array([bool(p) for p in protos])[indices[valid]]  # a target that is no prim
    if (keep & ~valid).any():
        bad = int(indices[keep & ~valid][0])
        ctx.warn("instancer", prim, f"protoIndices refer to prototype {bad} of {len(protos)}; those are skipped")
    # Gf matrices are row-major for row vectors: transpose each, then apply the instancer's world transform.
    matrices = ctx.world(prim)[None] @ np.asarray(xforms, dtype=np.float64).transpose(0, 2, 1)
    finite = np.isfinite(matrices).all(axis=(1, 2))
    if (keep & valid & ~finite).any():
        ctx.warn("instancer", prim, "some instance transforms are not finite; those are skipped")
    keep &= valid & finite
    if UsdGeom.PrimvarsAPI(prim).GetPrimvarsWithValues():
        ctx.warn("instancer", prim, "primvars on a PointInstancer (per-instance colours and the like) are not "
                                    "supported; the prototypes' own values render")
    return protos, indices[keep], matrices[keep]
