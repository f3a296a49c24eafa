"""UsdSkel: skinned and blend-shaped meshes posed at the frame read, with usd-core's own UsdSkel.

A mesh bound to a skeleton (``UsdSkel.BindingAPI``) under a ``SkelRoot`` is posed as UsdSkel
defines it, by UsdSkel itself: blend shapes first (``UsdSkel.BlendShapeQuery`` with the weights of
the skeleton's animation at the time, through the binding's blend-shape order), then skinning
(``UsdSkel.SkinningQuery.ComputeSkinnedPoints`` with the skeleton's skinning transforms, linear or
dual-quaternion as authored), which gives points in the skeleton's space; a rigidly bound mesh (joint
influences of constant interpolation) takes ``ComputeSkinnedTransform`` instead. The result is
returned in the mesh's own space (skeleton to world, then world to the mesh), which is what
``UsdSkel.BakeSkinning`` writes into the mesh's points, so the rest of the reader (transforms,
units, instancing) treats a posed mesh as any other.

Authored normals of a non-rigidly skinned mesh no longer fit the posed points: they are dropped and
smooth vertex normals are computed from the posed surface. Normal offsets of blend shapes are not
applied.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pxr import Usd, UsdSkel, Vt

from .stage import Context, gf_to_np


@dataclass
class Pose:
    """A mesh's points posed at the frame, in the mesh's space (scene units)."""

    points: np.ndarray  # (n, 3)
    linear: np.ndarray | None  # 3x3 (column vectors) that took a rigid mesh to its pose: normals follow it
    skinned: bool  # deformed per point: authored normals no longer apply


def is_skinned(prim: Usd.Prim) -> bool:
    """Whether ``prim`` has UsdSkel's binding API applied (it may still bind nothing that deforms it)."""
    return prim.HasAPI(UsdSkel.BindingAPI)


def pose(ctx: Context, prim: Usd.Prim, points: np.ndarray) -> Pose | None:
    """The posed points of ``prim`` (its authored ``points`` at the frame), or ``None`` when it is not
    deformed by UsdSkel; a binding UsdSkel cannot evaluate warns and leaves the rest pose."""
    if not is_skinned(prim):
        return None
    binding = UsdSkel.BindingAPI(prim)
    influences = binding.GetJointIndicesAttr().HasAuthoredValue()
    if not influences and not binding.GetBlendShapesAttr().HasAuthoredValue():
        return None  # the API applied (as exporters do under a SkelRoot) but nothing deforms the mesh
    root = UsdSkel.Root.Find(prim)
    skeleton = binding.GetInheritedSkeleton()
    if not root or not skeleton:
        ctx.warn("skinning", prim, "UsdSkel binding without a SkelRoot ancestor or a skeleton: the rest pose renders")
        return None
    cache = UsdSkel.Cache()
    cache.Populate(root, Usd.TraverseInstanceProxies(Usd.PrimDefaultPredicate))
    skinning = cache.GetSkinningQuery(prim)
    skel = cache.GetSkelQuery(skeleton)
    if not skinning or not skel:
        ctx.warn("skinning", prim, "UsdSkel cannot evaluate this binding (invalid skeleton or influences): "
                                   "the rest pose renders")
        return None
    posed = Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(points, dtype=np.float32))
    shaped = skinning.HasBlendShapes() and _blend(ctx, prim, skinning, skel, posed)
    if not skinning.HasJointInfluences():
        return Pose(np.asarray(posed, np.float64), None, False) if shaped else None
    xforms = skel.ComputeSkinningTransforms(ctx.time)
    if xforms is None:
        ctx.warn("skinning", prim, "the skeleton's skinning transforms cannot be computed: the rest pose renders")
        return None
    # Skinned points are in the skeleton's space: to world with the skeleton's transform, then to the mesh's.
    to_mesh = np.linalg.solve(gf_to_np(ctx.xforms.GetLocalToWorldTransform(prim)),
                              gf_to_np(ctx.xforms.GetLocalToWorldTransform(skeleton.GetPrim())))
    if skinning.IsRigidlyDeformed():
        rigid = to_mesh @ gf_to_np(skinning.ComputeSkinnedTransform(xforms, ctx.time))
        p = np.asarray(posed, np.float64)
        return Pose(p @ rigid[:3, :3].T + rigid[:3, 3], rigid[:3, :3], False)
    if not skinning.ComputeSkinnedPoints(xforms, posed, ctx.time):
        ctx.warn("skinning", prim, "UsdSkel could not skin the points (influences do not match them): "
                                   "the rest pose renders")
        return None
    p = np.asarray(posed, np.float64)
    return Pose(p @ to_mesh[:3, :3].T + to_mesh[:3, 3], None, True)


def _blend(ctx: Context, prim: Usd.Prim, skinning, skel, points: Vt.Vec3fArray) -> bool:
    """Apply the blend shapes of ``prim`` to ``points`` in place with the animation's weights."""
    anim = skel.GetAnimQuery()
    if not anim:
        return False
    weights = anim.ComputeBlendShapeWeights(ctx.time)
    mapper = skinning.GetBlendShapeMapper()
    if weights is None or len(weights) == 0:
        return False
    if mapper is not None and not mapper.IsNull():
        weights = mapper.Remap(weights)
    query = UsdSkel.BlendShapeQuery(UsdSkel.BindingAPI(prim))
    sub_weights, shape_indices, sub_indices = query.ComputeSubShapeWeights(weights)
    ok = query.ComputeDeformedPoints(sub_weights, shape_indices, sub_indices, query.ComputeBlendShapePointIndices(),
                                     query.ComputeSubShapePointOffsets(), points)
    if not ok:
        ctx.warn("skinning", prim, "UsdSkel could not apply the blend shapes: they are left out")
    return bool(ok)
