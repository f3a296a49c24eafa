"""The reader's vectorised mesh path against a face-by-face reference: fan triangles, holes, winding,
vertex compaction and primvar expansion, and the triangle-mesh fast path that keeps the authored
arrays as they are."""

from __future__ import annotations

import numpy as np
from pxr import Sdf, Usd, UsdGeom, Vt

from whitted_plugin import usd
from whitted_plugin.usd.specs import MeshSpec


def _stage(path, meshes: dict[str, dict]) -> None:
    """A Y-up stage in metres with one Mesh per entry (points, counts, indices and optional extras)."""
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    for name, m in meshes.items():
        mesh = UsdGeom.Mesh.Define(stage, f"/{name}")
        mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(m["points"].astype(np.float32)))
        mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(m["counts"].astype(np.int32)))
        mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(m["indices"].astype(np.int32)))
        mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
        if "holes" in m:
            mesh.CreateHoleIndicesAttr(Vt.IntArray.FromNumpy(m["holes"].astype(np.int32)))
        if m.get("left"):
            mesh.CreateOrientationAttr(UsdGeom.Tokens.leftHanded)
        if "normals" in m:
            mesh.CreateNormalsAttr(Vt.Vec3fArray.FromNumpy(m["normals"].astype(np.float32)))
            mesh.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
        if "st" in m:
            pv = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray,
                                                         UsdGeom.Tokens.faceVarying)
            pv.Set(Vt.Vec2fArray.FromNumpy(m["st"].astype(np.float32)))
    stage.GetRootLayer().Save()


def _reference(m: dict, split: bool) -> tuple[np.ndarray, np.ndarray]:
    """Face by face: fan triangles (o, o + k, o + k + 1) of the faces with 3 or more corners that
    are not holes (last two swapped when left-handed), minus those with a repeated point; vertices
    are the used corners (``split``) or used points, in increasing order. Returns (faces, sources)
    with sources the corner or point id of each vertex."""
    holes = set(m.get("holes", np.zeros(0, int)).tolist())
    tris, start = [], 0
    for f, n in enumerate(m["counts"]):
        if n >= 3 and f not in holes:
            for k in range(1, n - 1):
                t = (start, start + k, start + k + 1)
                tris.append((t[0], t[2], t[1]) if m.get("left") else t)
        start += n
    tris = np.array(tris)
    ids = tris if split else m["indices"][tris]
    sources = np.unique(ids)
    faces = np.searchsorted(sources, ids)
    points = m["indices"][tris]
    distinct = (points[:, 0] != points[:, 1]) & (points[:, 1] != points[:, 2]) & (points[:, 0] != points[:, 2])
    return faces[distinct], sources


def _meshes(spec) -> dict[str, MeshSpec]:
    return {item.prim: item for item in spec.items if isinstance(item, MeshSpec)}


def test_polygons_with_holes_and_winding_match_the_face_by_face_reference(tmp_path):
    rng = np.random.default_rng(7)
    counts = rng.choice([1, 2, 3, 4, 5, 6], 300)
    n_points = 500  # more points than used: the vertices must be compacted
    indices = rng.integers(0, 400, counts.sum())
    indices[::37] = indices[1::37][: len(indices[::37])]  # repeated points: zero-area triangles
    points = np.concatenate([rng.standard_normal((n_points, 2)), rng.uniform(1, 2, (n_points, 1))], axis=1)
    normals = rng.standard_normal((n_points, 3))
    st = rng.uniform(0, 1, (counts.sum(), 2))
    holes = np.array([3, 10, 11, 299])
    polys = {"points": points, "counts": counts, "indices": indices, "holes": holes, "normals": normals}
    uv = {"points": points, "counts": counts, "indices": indices, "holes": holes, "left": True, "st": st}
    path = tmp_path / "polygons.usdc"
    _stage(path, {"polys": polys, "uv": uv})
    meshes = _meshes(usd.read(path, resolution=(8, 8)))

    faces, used = _reference(polys, split=False)  # vertex normals: one vertex per point
    got = meshes["/polys"]
    np.testing.assert_array_equal(got.faces, faces)
    np.testing.assert_array_equal(got.positions, points[used].astype(np.float32))
    unit = normals[used].astype(np.float32).astype(np.float64)
    np.testing.assert_allclose(got.normals, unit / np.linalg.norm(unit, axis=1, keepdims=True), atol=1e-6)

    faces, corners = _reference(uv, split=True)  # face-varying st: one vertex per corner
    got = meshes["/uv"]
    np.testing.assert_array_equal(got.faces, faces)
    np.testing.assert_array_equal(got.positions, points[indices[corners]].astype(np.float32))
    np.testing.assert_array_equal(got.texcoords, st[corners].astype(np.float32))


def test_triangle_mesh_with_vertex_normals_keeps_the_authored_arrays(tmp_path):
    # What the Blender add-on writes: triangles only, per-point normals, every point used.
    nx, ny = 40, 30
    xs, ys = np.meshgrid(np.linspace(-2, 2, nx + 1), np.linspace(-1, 1, ny + 1))
    points = np.stack([xs, ys, 0.1 * np.sin(4 * xs)], -1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(nx), np.arange(ny))
    v0 = (j * (nx + 1) + i).ravel()
    tris = np.concatenate([np.stack([v0, v0 + 1, v0 + nx + 2], -1), np.stack([v0, v0 + nx + 2, v0 + nx + 1], -1)])
    normals = np.tile([0.0, 0.0, 2.0], (len(points), 1))
    path = tmp_path / "grid.usdc"
    _stage(path, {"grid": {"points": points, "counts": np.full(len(tris), 3), "indices": tris.ravel(),
                           "normals": normals}})
    got = _meshes(usd.read(path, resolution=(8, 8)))["/grid"]
    np.testing.assert_array_equal(got.faces, tris)
    np.testing.assert_array_equal(got.positions, points.astype(np.float32))
    np.testing.assert_array_equal(got.normals, np.tile(np.float32([0, 0, 1]), (len(points), 1)))
