"""Evaluated geometry (modifiers applied) to ``UsdGeom.Mesh``, read with numpy ``foreach_get``.

Faces are written as Blender's own loop triangles, the triangles Cycles renders, so a quad that is
not planar splits along the same diagonal in both engines. Normals are Blender's corner normals
(smooth, flat, sharp edges and custom normals alike), face-varying; several material slots become
``materialBind`` GeomSubsets.
"""

from __future__ import annotations

import numpy as np
from pxr import Gf, Sdf, UsdGeom, UsdShade, Vt


def geometry_key(obj) -> tuple:
    """Objects drawn with the same key share one USD prototype."""
    original = obj.original if obj.original is not None else obj
    data = getattr(obj, "data", None)
    return (original.name, data.name if data is not None else "")


def _get(collection, attr: str, n: int, dtype) -> np.ndarray:
    out = np.empty(n, dtype=dtype)
    collection.foreach_get(attr, out)
    return out


def write(stage, path: str, obj, depsgraph, materials, warnings: list[str]) -> bool:
    """Write ``obj``'s evaluated geometry as a Mesh at ``path``; False when it has no faces."""
    try:
        me = obj.to_mesh(preserve_all_data_layers=False, depsgraph=depsgraph)
    except RuntimeError as e:
        warnings.append(f"object '{obj.name}': cannot convert to a mesh ({e})")
        return False
    if me is None:
        return False
    try:
        return _write_mesh(stage, path, obj, me, materials, warnings)
    finally:
        obj.to_mesh_clear()


def _write_mesh(stage, path, obj, me, materials, warnings) -> bool:
    me.calc_loop_triangles()
    n_tri = len(me.loop_triangles)
    if n_tri == 0:
        return False
    points = _get(me.vertices, "co", 3 * len(me.vertices), np.float32).reshape(-1, 3)
    if not np.isfinite(points).all():
        warnings.append(f"object '{obj.name}': skipped, its vertices hold NaN or infinite coordinates")
        return False
    tri_verts = _get(me.loop_triangles, "vertices", 3 * n_tri, np.int32)
    tri_loops = _get(me.loop_triangles, "loops", 3 * n_tri, np.int32)
    mat_index = _get(me.loop_triangles, "material_index", n_tri, np.int32)
    corner_n = _get(me.corner_normals, "vector", 3 * len(me.loops), np.float32).reshape(-1, 3)

    usd_mesh = UsdGeom.Mesh.Define(stage, path)
    usd_mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(points))
    usd_mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(n_tri, 3, dtype=np.int32)))
    usd_mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(tri_verts))
    usd_mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    lo, hi = points.min(axis=0), points.max(axis=0)
    usd_mesh.CreateExtentAttr(Vt.Vec3fArray([Gf.Vec3f(*map(float, lo)), Gf.Vec3f(*map(float, hi))]))
    normals = usd_mesh.CreateNormalsAttr(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(corner_n[tri_loops])))
    normals.SetMetadata("interpolation", UsdGeom.Tokens.faceVarying)
    pv = UsdGeom.PrimvarsAPI(usd_mesh)
    if me.uv_layers.active is not None:
        uv = _get(me.uv_layers.active.uv, "vector", 2 * len(me.loops), np.float32).reshape(-1, 2)
        st = pv.CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.faceVarying)
        st.Set(Vt.Vec2fArray.FromNumpy(np.ascontiguousarray(uv[tri_loops])))

    slots = [slot.material for slot in obj.material_slots] or [None]
    mat_index = np.clip(mat_index, 0, len(slots) - 1)
    used = sorted(set(mat_index.tolist()))
    bound = {i: materials.get(slots[i]) for i in used}
    # Blender shades both sides of a surface; a refracting one needs its inside and outside.
    usd_mesh.CreateDoubleSidedAttr(not any(materials.is_transmissive(slots[i]) for i in used))
    if len({str(m.GetPath()) for m in bound.values()}) == 1:
        UsdShade.MaterialBindingAPI.Apply(usd_mesh.GetPrim()).Bind(bound[used[0]])
    else:
        binding = UsdShade.MaterialBindingAPI.Apply(usd_mesh.GetPrim())
        for i in used:
            faces = Vt.IntArray.FromNumpy(np.flatnonzero(mat_index == i).astype(np.int32))
            subset = binding.CreateMaterialBindSubset(f"material_{i}", faces, UsdGeom.Tokens.face)
            UsdShade.MaterialBindingAPI.Apply(subset.GetPrim()).Bind(bound[i])
        binding.SetMaterialBindSubsetsFamilyType(UsdGeom.Tokens.partition)
    return True
