"""Geometry: ``Mesh`` and the implicit prims to triangle meshes, ``Sphere`` to Mitsuba's sphere.

:func:`mesh_arrays` reads a ``UsdGeom.Mesh`` into plain numpy arrays (:class:`MeshArrays`) and
:func:`triangulate` turns those into :class:`TriMesh` parts (the arrays of a
:class:`~.specs.MeshSpec`), one per material
(GeomSubsets of family ``materialBind``). Faces are fan-triangulated; faces with fewer than three
vertices, ``holeIndices`` and zero-area triangles are dropped; ``leftHanded`` orientation and a
mirroring transform flip the winding. Primvars (``primvars:normals`` before ``normals``, ``st``,
``displayColor``) are expanded per face corner in every interpolation, and vertices are split
only when some primvar is per face or per face-vertex. With no normals a ``subdivisionScheme =
"none"`` mesh renders faceted; a subdivision surface renders as its control cage with smooth
vertex normals (one warning).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from pxr import Usd, UsdGeom, UsdShade

from . import skinning
from .stage import Context, uniform_scale

SEGMENTS = 48  # around the axis of tessellated cylinders, cones and capsules


@dataclass
class Primvar:
    values: np.ndarray  # (k, c)
    interpolation: str  # constant, uniform, vertex, varying, faceVarying


@dataclass
class MeshArrays:
    """A polygon mesh as authored (scene units, local space)."""

    points: np.ndarray  # (n, 3)
    counts: np.ndarray  # (faces,)
    indices: np.ndarray  # (sum counts,)
    left_handed: bool = False
    holes: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    normals: Primvar | None = None
    st: Primvar | None = None
    color: Primvar | None = None
    smooth: bool = False  # no normals authored but the surface is smooth (subdivision, tessellation)


@dataclass
class TriMesh:
    """A triangle mesh in world metres (or prototype space)."""

    positions: np.ndarray  # (v, 3) float32
    faces: np.ndarray  # (f, 3) uint32
    normals: np.ndarray | None = None
    texcoords: np.ndarray | None = None  # USD st, origin lower left (textures flip v)
    colors: np.ndarray | None = None  # per vertex displayColor


def _primvar(ctx: Context, api: UsdGeom.PrimvarsAPI, name: str) -> Primvar | None:
    pv = api.GetPrimvar(name)
    if not pv or not pv.HasValue():
        return None
    if pv.GetElementSize() != 1:
        # Exporters write elementSize = 24 and the like on one-value-per-element data, on which pxr's
        # ComputeFlattened fails (a pxr error, no value): read it as elementSize 1.
        ctx.warn(f"primvar:{name}", api.GetPrim(),
                 f"primvar '{name}' has elementSize {pv.GetElementSize()}; read as 1 value per element")
        value = _flattened_by_element(ctx, pv, name)
    else:
        value = pv.ComputeFlattened(ctx.time)
    arr = _array(value)
    if arr is None:
        if value is not None:
            ctx.warn(f"primvar:{name}", api.GetPrim(), f"primvar '{name}' is not an array of numbers; ignored")
        return None
    return Primvar(arr, str(pv.GetInterpolation()))


def _flattened_by_element(ctx: Context, pv: UsdGeom.Primvar, name: str) -> np.ndarray | None:
    """An indexed primvar's values flattened one value per index, whatever its elementSize."""
    value = pv.Get(ctx.time)
    indices = pv.GetIndices(ctx.time) if pv.IsIndexed() else None
    if value is None or indices is None:
        return value
    values, idx = np.asarray(value), np.asarray(indices, dtype=np.int64)
    if len(idx) and (idx.min() < 0 or idx.max() >= len(values)):
        ctx.warn(f"primvar:{name}", pv.GetAttr().GetPrim(),
                 f"primvar '{name}' has indices outside its {len(values)} values; ignored")
        return None
    return values[idx]


def _array(value, width: int | None = None) -> np.ndarray | None:
    """An authored array value as a 2-D float array (``width`` columns), or ``None`` if it is not one."""
    if value is None or not hasattr(value, "__len__") or len(value) == 0:
        return None
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        return None
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2 or (width is not None and arr.shape[1] != width):
        return None
    return arr


def _index_array(value) -> np.ndarray | None:
    """An authored array of integers as a 1-D int64 array (other numbers are truncated, as
    ``_array`` then ``astype`` would), or ``None`` if it is not an array of numbers."""
    if value is None or not hasattr(value, "__len__") or len(value) == 0:
        return None
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError):
        return None
    if arr.ndim == 1 and arr.dtype.kind in "iub":  # VtIntArray: one conversion, no float round trip
        return arr.astype(np.int64)
    arr = _array(value, 1)
    return None if arr is None else arr[:, 0].astype(np.int64)


def st_primvar(ctx: Context, prim: Usd.Prim, name: str = "st") -> Primvar | None:
    """The texture coordinates ``name``, else the first ``texCoord2f`` primvar."""
    api = UsdGeom.PrimvarsAPI(prim)
    pv = _primvar(ctx, api, name)
    if pv is None and name == "st":
        for cand in api.GetPrimvarsWithValues():
            if str(cand.GetTypeName().role) == "TextureCoordinate":
                pv = _primvar(ctx, api, cand.GetPrimvarName())
                break
    return pv


def color_primvar(ctx: Context, prim: Usd.Prim) -> Primvar | None:
    return _primvar(ctx, UsdGeom.PrimvarsAPI(prim), "displayColor")


def mesh_arrays(ctx: Context, prim: Usd.Prim, st_name: str = "st") -> MeshArrays | None:
    """Read a ``UsdGeom.Mesh``; ``None`` (with a warning) when it has nothing to render."""
    mesh = UsdGeom.Mesh(prim)
    points = mesh.GetPointsAttr().Get(ctx.time)
    counts = mesh.GetFaceVertexCountsAttr().Get(ctx.time)
    indices = mesh.GetFaceVertexIndicesAttr().Get(ctx.time)
    points, counts, indices = _array(points, 3), _index_array(counts), _index_array(indices)
    if points is None or counts is None or indices is None:
        ctx.warn("mesh", prim, "empty mesh (no points or no faces, or values of the wrong type); skipped")
        return None
    if not np.isfinite(points).all():
        bad = int((~np.isfinite(points).all(axis=1)).sum())
        ctx.warn("mesh", prim, f"{bad} of {len(points)} points are NaN or infinite; mesh skipped")
        return None
    if counts.sum() != len(indices) or (counts < 0).any():
        ctx.warn("mesh", prim, f"faceVertexCounts sum to {counts.sum()} but there are {len(indices)} "
                               "faceVertexIndices; mesh skipped")
        return None
    if len(indices) and (indices.min() < 0 or indices.max() >= len(points)):
        ctx.warn("mesh", prim, f"faceVertexIndices reach point {indices.max()} of {len(points)}; mesh skipped")
        return None
    api = UsdGeom.PrimvarsAPI(prim)
    normals = _primvar(ctx, api, "normals")
    if normals is None:
        attr = mesh.GetNormalsAttr()
        value = _array(attr.Get(ctx.time) if attr.HasValue() else None, 3)
        if value is not None:
            normals = Primvar(value, str(mesh.GetNormalsInterpolation()))
    scheme = mesh.GetSubdivisionSchemeAttr().Get()
    smooth = False
    if scheme != UsdGeom.Tokens.none:
        ctx.warn("subdivision", prim, f"subdivisionScheme '{scheme}' is not subdivided: the control cage renders")
        smooth = normals is None
    posed = skinning.pose(ctx, prim, points)
    if posed is not None:  # UsdSkel: the points at the frame, in the mesh's space
        points = posed.points
        if normals is not None and posed.linear is not None and normals.values.shape[1] == 3:
            normals = Primvar(normals.values @ np.linalg.inv(posed.linear), normals.interpolation)
        elif normals is not None and posed.skinned:
            normals, smooth = None, True
    displacement_warning(ctx, prim)
    holes = mesh.GetHoleIndicesAttr().Get(ctx.time)
    return MeshArrays(
        points=points, counts=counts, indices=indices,
        left_handed=mesh.GetOrientationAttr().Get() == UsdGeom.Tokens.leftHanded,
        holes=np.asarray(holes if holes else [], dtype=np.int64),
        normals=normals, st=st_primvar(ctx, prim, st_name), color=color_primvar(ctx, prim), smooth=smooth,
    )


def displacement_warning(ctx: Context, prim: Usd.Prim) -> None:
    """Warn (grouped per stage) when the material bound to ``prim`` displaces its surface: the
    reader renders the undisplaced surface."""
    mat = UsdShade.MaterialBindingAPI(prim).ComputeBoundMaterial()[0]
    if not mat:
        return
    output = mat.GetDisplacementOutput()
    source = output.GetConnectedSources()[0] if output else []
    displaced = bool(source)
    shader = mat.ComputeSurfaceSource()[0]
    if not displaced and shader:
        value = shader.GetInput("displacement")
        displaced = bool(value) and (value.HasConnectedSource() or bool(value.Get()))
    if displaced:
        ctx.warn("displacement", prim, "displacement is not supported: the undisplaced surface renders")


def material_subsets(prim: Usd.Prim) -> list[tuple[np.ndarray, Usd.Prim]]:
    """(face indices, subset prim) for each GeomSubset of family ``materialBind``."""
    out = []
    for subset in UsdShade.MaterialBindingAPI(prim).GetMaterialBindSubsets():
        faces = subset.GetIndicesAttr().Get()
        if faces:
            out.append((np.asarray(faces, dtype=np.int64), subset.GetPrim()))
    return out


def _checked(ctx: Context, prim, pv: Primvar | None, what: str, n_faces: int, n_points: int,
             n_corners: int) -> Primvar | None:
    """``pv`` if it has enough values of the right width for its interpolation, else ``None`` (with a warning)."""
    if pv is None:
        return None
    v, interp = pv.values, pv.interpolation
    need = {"constant": 1, "uniform": n_faces, "vertex": n_points, "varying": n_points,
            "faceVarying": n_corners}.get(interp)
    if need is None or len(v) < need or (what in ("normals", "displayColor") and v.shape[1] != 3) or \
            (what == "st" and v.shape[1] < 2):
        ctx.warn(f"primvar:{what}", prim, f"{what} has {len(v)} values for interpolation '{interp}' "
                                          f"(needs {need}); ignored")
        return None
    return pv


def _fan(counts: np.ndarray, valid: np.ndarray, n_corners: int, flip: bool) -> tuple[np.ndarray | None, np.ndarray]:
    """The fan triangles of the valid faces as corner ids (t, 3), and the face of each triangle.

    Face f gives triangles (o, o + k, o + k + 1), k = 1 .. n - 2, o its first corner; ``flip``
    swaps the last two corners. ``None`` stands for corners 0, 1, 2, ... taken in threes: a mesh
    of triangles only (what the add-on's writer writes) needs no arithmetic and no copy."""
    n_faces = len(counts)
    if valid.all() and (counts == 3).all():
        tri_face = np.arange(n_faces)
        return (np.arange(n_corners).reshape(-1, 3)[:, [0, 2, 1]] if flip else None), tri_face
    ntri = np.where(valid, counts - 2, 0)
    tri_face = np.repeat(np.arange(n_faces), ntri)
    c0 = (np.cumsum(counts) - counts)[tri_face]
    c1 = c0 + np.arange(len(tri_face)) - (np.cumsum(ntri) - ntri)[tri_face] + 1
    c2 = c1 + 1
    return np.stack([c0, c2, c1] if flip else [c0, c1, c2], axis=1), tri_face


def _compact(ids: np.ndarray, n: int) -> tuple[np.ndarray | None, np.ndarray]:
    """The sorted distinct values of ``ids`` (each in 0 .. n - 1) and ``ids`` numbered by them, as
    ``np.unique(ids, return_inverse=True)`` gives them but in linear time; the first is ``None``
    when every one of 0 .. n - 1 occurs (``ids`` then keep their numbers)."""
    seen = np.zeros(n, dtype=bool)
    seen[ids] = True
    if seen.all():
        return None, ids
    return np.flatnonzero(seen), (np.cumsum(seen) - 1)[ids]


def _take(values: np.ndarray | None, rows: np.ndarray | None) -> np.ndarray | None:
    """``values[rows]``; ``rows = None`` is every row in order."""
    return values if values is None or rows is None else values[rows]


BLOCK = 1 << 14  # rows per block of the row-wise passes below: their temporaries stay small and in cache


def _unit_rows(v: np.ndarray) -> np.ndarray:
    """Each row of ``v`` (n, 3) divided by its length, as float32; (0, 0, 1) where the length is 0
    or not finite. Each row is computed on its own (as ``np.linalg.norm`` sums it), so the blocks
    change no bit."""
    out = np.empty(v.shape, dtype=np.float32)
    for s in range(0, len(v), BLOCK):
        n = v[s:s + BLOCK]
        x, y, z = n[:, 0], n[:, 1], n[:, 2]
        length = np.sqrt((x * x + y * y) + z * z)
        ok = (length > 0) & np.isfinite(length)
        block = n / np.where(ok, length, 1.0)[:, None]
        block[~ok] = (0.0, 0.0, 1.0)
        out[s:s + BLOCK] = block
    return out


def _nondegenerate(pos: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Which triangles have an area above 1e-12 times the squared extent (at least 1) of ``pos``:
    |e1 x e2| in float64, one coordinate column at a time, in blocks of triangles."""
    limit = 1e-12 * max(1.0, max(float(pos.max()), -float(pos.min())) ** 2)
    px, py, pz = (np.ascontiguousarray(pos[:, k]) for k in range(3))
    corners = [np.ascontiguousarray(faces[:, k]) for k in range(3)]
    keep = np.empty(len(faces), dtype=bool)
    for s in range(0, len(faces), BLOCK):
        f0, f1, f2 = (c[s:s + BLOCK] for c in corners)
        x0, y0, z0 = px.take(f0), py.take(f0), pz.take(f0)
        ax, ay, az = px.take(f1) - x0, py.take(f1) - y0, pz.take(f1) - z0
        bx, by, bz = px.take(f2) - x0, py.take(f2) - y0, pz.take(f2) - z0
        cx, cy, cz = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
        keep[s:s + BLOCK] = np.sqrt((cx * cx + cy * cy) + cz * cz) > limit
    return keep


def triangulate(ctx: Context, prim: Usd.Prim, a: MeshArrays, matrix: np.ndarray,
                face_groups: list[np.ndarray] | None = None) -> list[TriMesh | None]:
    """Triangles of ``a`` transformed by ``matrix`` (4x4, to metres), one part per face group.

    ``face_groups`` lists face indices per part (default: one part with every face); a part with no
    triangles is ``None``. Vectorised throughout; a mesh of triangles with per-point primvars, as
    the add-on writes them, keeps its arrays as they are.
    """
    n_faces, n_points, n_corners = len(a.counts), len(a.points), len(a.indices)
    valid = a.counts >= 3
    if len(a.holes):
        valid[a.holes[(a.holes >= 0) & (a.holes < n_faces)]] = False
    flip = a.left_handed != (np.linalg.det(matrix[:3, :3]) < 0)
    tris, tri_face = _fan(a.counts, valid, n_corners, flip)  # corner ids (None: 0, 1, 2, ...)
    corner_point = a.indices

    # Each primvar as one row per point (constant, vertex, varying) or per corner (uniform, faceVarying).
    per_point: dict[str, np.ndarray | None] = {}
    per_corner: dict[str, np.ndarray] = {}
    for what, pv in (("normals", a.normals), ("st", a.st), ("displayColor", a.color)):
        pv = _checked(ctx, prim, pv, what, n_faces, n_points, n_corners)
        per_point[what] = None
        if pv is None:
            continue
        v, interp = pv.values, pv.interpolation
        if interp == "constant":
            per_point[what] = np.broadcast_to(v[:1], (n_points, v.shape[1]))
        elif interp in ("vertex", "varying"):
            per_point[what] = v[:n_points]
        elif interp == "uniform":
            per_corner[what] = v[np.repeat(np.arange(n_faces), a.counts)]
        else:
            per_corner[what] = v[:n_corners]
    split = bool(per_corner)  # vertices are split only where some primvar is per face or per corner

    positions = (matrix[:3, :3] @ a.points.T).T + matrix[:3, 3]
    normal_matrix = np.linalg.inv(matrix[:3, :3]).T
    smooth_normals = None
    if a.smooth:
        smooth_normals = _smooth_normals(positions, corner_point.reshape(-1, 3) if tris is None else corner_point[tris])

    parts = []
    for group in face_groups if face_groups is not None else [None]:
        sel = tris  # corner ids of the part's triangles (None: every corner in order)
        if group is not None:
            in_group = np.zeros(n_faces, dtype=bool)
            in_group[group[(group >= 0) & (group < n_faces)]] = True
            sel = (np.arange(n_corners).reshape(-1, 3) if tris is None else tris)[in_group[tri_face]]
            if len(sel) == 0:
                parts.append(None)
                continue
        if split:  # one vertex per used corner
            corners, faces = (None, np.arange(n_corners)) if sel is None else _compact(sel.ravel(), n_corners)
            points = _take(corner_point, corners)
        else:  # one vertex per used point
            corners = None
            points, faces = _compact(corner_point if sel is None else corner_point[sel.ravel()], n_points)
        faces = faces.reshape(-1, 3)
        if len(faces) == 0:
            parts.append(None)
            continue
        pos = _take(positions, points)
        normals, st, col = (_take(per_corner[w], corners) if w in per_corner else _take(per_point[w], points)
                            for w in ("normals", "st", "displayColor"))
        if smooth_normals is not None:
            normals = _take(smooth_normals, points)
        elif normals is not None:
            normals = normals[:, :3] @ normal_matrix.T
        if normals is not None:
            normals = _unit_rows(normals)
        keep = _nondegenerate(pos, faces)  # zero-area triangles have no normal: drop them
        if not keep.all():
            faces = faces[keep]
            if len(faces) == 0:
                parts.append(None)
                continue
        parts.append(TriMesh(
            positions=pos.astype(np.float32), faces=faces.astype(np.uint32),
            normals=normals,
            texcoords=None if st is None else np.asarray(st)[:, :2].astype(np.float32),
            colors=None if col is None else np.asarray(col)[:, :3].astype(np.float32),
        ))
    return parts


def _smooth_normals(positions: np.ndarray, tri_points: np.ndarray) -> np.ndarray:
    """Area-weighted vertex normals (world space) of the triangles ``tri_points`` (t, 3) of point
    ids, for meshes that should look smooth; each point's sum runs over its corners in the order
    corner 0 of every triangle, then corner 1, then corner 2."""
    p = tri_points
    n = np.cross(positions[p[:, 1]] - positions[p[:, 0]], positions[p[:, 2]] - positions[p[:, 0]])
    ids = p.T.ravel()
    acc = np.stack([np.bincount(ids, np.tile(n[:, c], 3), minlength=len(positions)) for c in range(3)], axis=1)
    length = np.linalg.norm(acc, axis=1, keepdims=True)
    return np.where(length > 0, acc / np.where(length > 0, length, 1), [0.0, 0.0, 1.0])


# --- implicit prims --------------------------------------------------------------------------------------


def _axis_matrix(axis: str) -> np.ndarray:
    """A rotation taking local +Z to ``axis`` (the generators below build along Z)."""
    if axis == "X":
        return np.array([[0.0, 0, 1], [1, 0, 0], [0, 1, 0]])
    if axis == "Y":
        return np.array([[0.0, 1, 0], [0, 0, 1], [1, 0, 0]])
    return np.eye(3)


def _get(prim: Usd.Prim, name: str, time, default):
    attr = prim.GetAttribute(name)
    if attr and attr.HasValue():
        v = attr.Get(time)
        if v is not None:
            return v
    return default


def _revolve(profile: list[tuple[float, float]], smooth: bool, bottom: float | None = None,
             top: float | None = None) -> MeshArrays:
    """A surface of revolution about Z through (radius, z) rings (bottom to top), quads between
    rings, closed by triangle fans at the poles (0, 0, ``bottom``) and (0, 0, ``top``) when given.
    Faces wind counter-clockwise seen from outside."""
    n = SEGMENTS
    phi = np.linspace(0, 2 * math.pi, n, endpoint=False)
    rings = [np.stack([r * np.cos(phi), r * np.sin(phi), np.full(n, z)], axis=1) for r, z in profile]
    points = np.concatenate(rings)
    j = np.arange(n)
    jn = (j + 1) % n
    counts, indices = [], []
    for i in range(len(profile) - 1):
        a, b = i * n, (i + 1) * n
        indices.append(np.stack([a + j, a + jn, b + jn, b + j], axis=1).ravel())
        counts.append(np.full(n, 4))
    if bottom is not None:
        pole = len(points)
        points = np.concatenate([points, [[0.0, 0.0, bottom]]])
        indices.append(np.stack([np.full(n, pole), jn, j], axis=1).ravel())
        counts.append(np.full(n, 3))
    if top is not None:
        pole, a = len(points), (len(profile) - 1) * n
        points = np.concatenate([points, [[0.0, 0.0, top]]])
        indices.append(np.stack([np.full(n, pole), a + j, a + jn], axis=1).ravel())
        counts.append(np.full(n, 3))
    return MeshArrays(points, np.concatenate(counts), np.concatenate(indices), smooth=smooth)


def _disk(r: float, z: float, up: bool) -> MeshArrays:
    n = SEGMENTS
    phi = np.linspace(0, 2 * math.pi, n, endpoint=False)
    points = np.concatenate([[[0.0, 0.0, z]], np.stack([r * np.cos(phi), r * np.sin(phi), np.full(n, z)], 1)])
    j = np.arange(n)
    tris = np.stack([np.zeros(n, int), 1 + j, 1 + (j + 1) % n], axis=1)
    if not up:
        tris = tris[:, [0, 2, 1]]
    return MeshArrays(points, np.full(n, 3), tris.ravel())


def implicit_arrays(ctx: Context, prim: Usd.Prim) -> list[MeshArrays]:
    """Tessellations of ``Cube``, ``Cylinder``, ``Cone``, ``Capsule``, ``Plane`` and a ``Sphere``
    that cannot be Mitsuba's analytic sphere, in local space; smooth pieces get smooth normals."""
    displacement_warning(ctx, prim)
    t = ctx.time
    kind = prim.GetTypeName()
    axis = str(_get(prim, "axis", t, "Z"))
    parts: list[MeshArrays] = []
    if kind == "Cube":
        h = float(_get(prim, "size", t, 2.0)) / 2
        c = np.array([[x, y, z] for z in (-h, h) for y in (-h, h) for x in (-h, h)], dtype=np.float64)
        quads = [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]]
        parts.append(MeshArrays(c, np.full(6, 4), np.array(quads).ravel()))
        axis = "Z"
    elif kind == "Sphere":
        r = float(_get(prim, "radius", t, 1.0))
        theta = np.linspace(math.pi, 0, SEGMENTS // 2 + 1)[1:-1]
        parts.append(_revolve([(r * math.sin(a), r * math.cos(a)) for a in theta], True, -r, r))
        axis = "Z"
    elif kind in ("Cylinder", "Cylinder_1", "Cone", "Capsule", "Capsule_1"):
        h = float(_get(prim, "height", t, 2.0)) / 2
        r = float(_get(prim, "radius", t, 1.0))
        r_top = float(_get(prim, "radiusTop", t, r)) if kind.endswith("_1") else r
        r_bot = float(_get(prim, "radiusBottom", t, r)) if kind.endswith("_1") else r
        if kind == "Cone":
            r_top, r_bot = 0.0, r
        if kind.startswith("Capsule"):
            rings = []
            k = SEGMENTS // 4
            for i in range(1, k + 1):  # bottom hemisphere, pole excluded
                a = math.pi / 2 * i / k
                rings.append((r_bot * math.sin(a), -h - r_bot * math.cos(a)))
            for i in range(k, 0, -1):
                a = math.pi / 2 * i / k
                rings.append((r_top * math.sin(a), h + r_top * math.cos(a)))
            parts = [_revolve(rings, True, -h - r_bot, h + r_top)]
        else:
            side = _revolve([(r_bot, -h), (max(r_top, 1e-9 if kind == "Cone" else r_top), h)], smooth=True)
            parts = [side]
            if r_bot > 0:
                parts.append(_disk(r_bot, -h, up=False))
            if r_top > 0 and kind != "Cone":
                parts.append(_disk(r_top, h, up=True))
    elif kind == "Plane":
        w = float(_get(prim, "width", t, 2.0)) / 2
        length = float(_get(prim, "length", t, 2.0)) / 2
        pts = np.array([[-w, -length, 0], [w, -length, 0], [w, length, 0], [-w, length, 0]], dtype=np.float64)
        parts.append(MeshArrays(pts, np.array([4]), np.arange(4)))
    rot = _axis_matrix(axis)
    for p in parts:
        p.points = p.points @ rot.T
    return parts


def sphere_dict(ctx: Context, prim: Usd.Prim, matrix: np.ndarray) -> dict | None:
    """Mitsuba's analytic sphere when ``matrix`` is a similarity; ``None`` otherwise."""
    displacement_warning(ctx, prim)
    scale, similar = uniform_scale(matrix)
    if not similar:
        return None
    r = float(_get(prim, "radius", ctx.time, 1.0))
    center = matrix[:3, 3]
    return {"type": "sphere", "center": center.tolist(), "radius": abs(r) * scale}
