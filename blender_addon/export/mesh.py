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
    """Objects drawn with the same key share one USD prototype: the evaluated geometry itself (as
    Cycles keys it: objects and instances that share a datablock share its evaluated copy, while
    each geometry-nodes instance of different geometry has its own, all named "Mesh") and the
    materials in its slots (object-linked slots differ per object)."""
    slots = tuple(s.material.name_full if s.material is not None else "" for s in obj.material_slots)
    return (obj.data.as_pointer(), slots)


def render_uv_layer(me):
    """The UV map Cycles renders with (the one marked for render), else the active one."""
    render = next((layer for layer in me.uv_layers if layer.active_render), None)
    return render if render is not None else me.uv_layers.active


def _get(collection, attr: str, n: int, dtype) -> np.ndarray:
    out = np.empty(n, dtype=dtype)
    collection.foreach_get(attr, out)
    return out


def _attribute(me, name: str, n: int, dtype) -> np.ndarray | None:
    """A generic attribute's values (a plain array copy, far faster than the per-item RNA
    properties such as ``loop_triangles.vertices``), or None when the mesh has none."""
    attr = me.attributes.get(name)
    if attr is None or len(attr.data) != n:
        return None
    return _get(attr.data, "value", n, dtype)


def loop_triangles(me, points: np.ndarray, corner_vert: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Blender's loop triangles as (corner indices (n, 3), face of each triangle).

    Reading ``loop_triangles.loops`` costs about 1 s per million triangles (a Python-level getter
    per item); ``loop_triangle_polygons`` is a plain array. So a mesh of triangles and quads is
    triangulated here as Blender's ``mesh_calc_tessellation`` does it: a face's triangles are
    consecutive, a triangle is its corners, a quad splits into (0 1 2)(0 2 3), or (0 1 3)(1 2 3)
    where ``is_quad_flip_v3_first_third_fast`` holds (its corners 1 and 3 on one side of the
    diagonal 0-2: a concave quad). Meshes with n-gons (Blender's polyfill) are read back as they are."""
    n_tri = len(me.loop_triangles)
    tri_face = _get(me.loop_triangle_polygons, "value", n_tri, np.int32)
    per_face = np.bincount(tri_face, minlength=len(me.polygons))
    if per_face.max(initial=0) > 2:
        return _get(me.loop_triangles, "loops", 3 * n_tri, np.int32).reshape(-1, 3), tri_face
    sizes = (per_face + 2).astype(np.int32)
    start = (np.cumsum(sizes, dtype=np.int32) - sizes)[tri_face]  # each triangle's face's first corner
    second = np.empty(n_tri, bool)  # a quad's second triangle follows its first
    second[0] = False
    np.equal(tri_face[1:], tri_face[:-1], out=second[1:])
    tris = np.empty((n_tri, 3), np.int32)
    tris[:, 0] = start
    np.add(start, 1 + second, out=tris[:, 1])
    np.add(start, 2 + second, out=tris[:, 2])
    first = np.flatnonzero(second) - 1  # the first triangle of each quad
    if len(first):
        q = start[first]
        flip = _quad_flip(*(points[corner_vert[q + i]] for i in range(4)))
        rows, q = first[flip], q[flip, None]
        tris[rows] = q + np.array([0, 1, 3], np.int32)
        tris[rows + 1] = q + np.array([1, 2, 3], np.int32)
    return tris, tri_face


def _quad_flip(v1, v2, v3, v4) -> np.ndarray:
    """Blender's ``is_quad_flip_v3_first_third_fast``, in its float32 operations and order:
    ``(d12 x d13) . (d14 x d13) > 0``."""
    d12, d13, d14 = v2 - v1, v3 - v1, v4 - v1
    (ax, ay, az), (bx, by, bz), (cx, cy, cz) = d12.T, d13.T, d14.T
    a = (ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx)
    b = (cy * bz - cz * by, cz * bx - cx * bz, cx * by - cy * bx)
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2] > 0


def _read_normals(me) -> tuple[str, np.ndarray | None]:
    """Blender's normals in the cheapest exact form: per vertex for a smooth mesh
    (``normals_domain`` POINT), none for a flat one (FACE: the reader's faceted triangles, whose
    normals Cycles uses too), per corner otherwise (sharp edges, custom normals)."""
    domain = getattr(me, "normals_domain", "CORNER")
    if domain == "FACE":
        return domain, None
    if domain == "POINT":
        return domain, _get(me.vertex_normals, "vector", 3 * len(me.vertices), np.float32).reshape(-1, 3)
    return domain, _get(me.corner_normals, "vector", 3 * len(me.loops), np.float32).reshape(-1, 3)


def _write_normals(usd_mesh: UsdGeom.Mesh, domain: str, values: np.ndarray | None, tri_loops: np.ndarray) -> None:
    """The normals of :func:`_read_normals` on ``usd_mesh``."""
    if values is None:
        return
    interpolation = UsdGeom.Tokens.vertex
    if domain != "POINT":
        values, interpolation = np.ascontiguousarray(values[tri_loops]), UsdGeom.Tokens.faceVarying
    normals = usd_mesh.CreateNormalsAttr(Vt.Vec3fArray.FromNumpy(values))
    normals.SetMetadata("interpolation", interpolation)


def _write_corner_primvar(usd_mesh, name, type_name, vt_type, values, corner_vert, tri_loops, n_points) -> None:
    """A per-corner value as a primvar: per vertex where every corner of a vertex agrees (no seams:
    the reader need not split vertices), else face-varying over the triangles' corners."""
    per_vertex = np.zeros((n_points, values.shape[1]), values.dtype)
    per_vertex[corner_vert] = values
    pv = UsdGeom.PrimvarsAPI(usd_mesh)
    if np.array_equal(per_vertex[corner_vert], values):
        pv.CreatePrimvar(name, type_name, UsdGeom.Tokens.vertex).Set(vt_type.FromNumpy(per_vertex))
    else:
        primvar = pv.CreatePrimvar(name, type_name, UsdGeom.Tokens.faceVarying)
        primvar.Set(vt_type.FromNumpy(np.ascontiguousarray(values[tri_loops.ravel()])))


def write(stage, path: str, obj, depsgraph, materials, warnings: list[str], pending: list | None = None) -> bool:
    """Write ``obj``'s evaluated geometry as a Mesh at ``path``; False when it has no faces. With a
    ``pending`` list, only what needs Blender is done now (the depsgraph's arrays, the materials), and
    the USD authoring of the mesh is appended to it as a callable that needs no ``bpy`` (the viewport
    runs it on its worker thread)."""
    try:
        me = obj.to_mesh(preserve_all_data_layers=False, depsgraph=depsgraph)
    except RuntimeError as e:
        warnings.append(f"object '{obj.name}': cannot convert to a mesh ({e})")
        return False
    if me is None:
        return False
    try:
        author = _read_mesh(stage, path, obj, me, materials, warnings)
    finally:
        obj.to_mesh_clear()
    if author is None:
        return False
    if pending is None:
        author()
    else:
        pending.append(author)
    return True


def _read_mesh(stage, path, obj, me, materials, warnings):
    """Read what the Mesh at ``path`` needs from ``me`` and the materials (written now); returns the
    callable that authors it (no ``bpy`` inside), or None when there is nothing to write."""
    me.calc_loop_triangles()
    n_tri = len(me.loop_triangles)
    if n_tri == 0:
        return None
    points = _get(me.vertices, "co", 3 * len(me.vertices), np.float32).reshape(-1, 3)
    if not np.isfinite(points).all():
        warnings.append(f"object '{obj.name}': skipped, its vertices hold NaN or infinite coordinates")
        return None
    corner_vert = _attribute(me, ".corner_vert", len(me.loops), np.int32)
    if corner_vert is None:
        corner_vert = _get(me.loops, "vertex_index", len(me.loops), np.int32)
    tri_loops, tri_face = loop_triangles(me, points, corner_vert)
    face_mat = _attribute(me, "material_index", len(me.polygons), np.int32)
    mat_index = face_mat[tri_face] if face_mat is not None else np.zeros(n_tri, np.int32)
    normals = _read_normals(me)
    uv_layer = render_uv_layer(me)
    uv = None if uv_layer is None else _get(uv_layer.uv, "vector", 2 * len(me.loops), np.float32).reshape(-1, 2)
    slots = [slot.material for slot in obj.material_slots] or [None]
    mat_index = np.clip(mat_index, 0, len(slots) - 1)
    used = sorted(set(mat_index.tolist()))
    bound = {i: materials.get(slots[i]) for i in used}
    # Blender shades both sides of a surface; a refracting one needs its inside and outside.
    double_sided = not any(materials.is_transmissive(slots[i]) for i in used)

    def author() -> None:
        _author_mesh(stage, path, points, corner_vert, tri_loops, n_tri, normals, uv, mat_index, used, bound,
                     double_sided)

    return author


def _author_mesh(stage, path, points, corner_vert, tri_loops, n_tri, normals, uv, mat_index, used, bound,
                 double_sided) -> None:
    """The Mesh at ``path`` from the arrays :func:`_read_mesh` read."""
    usd_mesh = UsdGeom.Mesh.Define(stage, path)
    usd_mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(points))
    usd_mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(n_tri, 3, dtype=np.int32)))
    usd_mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(np.ascontiguousarray(corner_vert[tri_loops])))
    usd_mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    lo, hi = points.min(axis=0), points.max(axis=0)
    usd_mesh.CreateExtentAttr(Vt.Vec3fArray([Gf.Vec3f(*map(float, lo)), Gf.Vec3f(*map(float, hi))]))
    _write_normals(usd_mesh, *normals, tri_loops)
    if uv is not None:
        _write_corner_primvar(usd_mesh, "st", Sdf.ValueTypeNames.TexCoord2fArray, Vt.Vec2fArray, uv,
                              corner_vert, tri_loops, len(points))
    usd_mesh.CreateDoubleSidedAttr(double_sided)
    if len({str(m.GetPath()) for m in bound.values()}) == 1:
        UsdShade.MaterialBindingAPI.Apply(usd_mesh.GetPrim()).Bind(bound[used[0]])
    else:
        binding = UsdShade.MaterialBindingAPI.Apply(usd_mesh.GetPrim())
        for i in used:
            faces = Vt.IntArray.FromNumpy(np.flatnonzero(mat_index == i).astype(np.int32))
            subset = binding.CreateMaterialBindSubset(f"material_{i}", faces, UsdGeom.Tokens.face)
            UsdShade.MaterialBindingAPI.Apply(subset.GetPrim()).Bind(bound[i])
        binding.SetMaterialBindSubsetsFamilyType(UsdGeom.Tokens.partition)
