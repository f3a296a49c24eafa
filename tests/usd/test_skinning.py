"""UsdSkel: skinned and blend-shaped meshes read posed at the frame, against UsdSkel's own baking.

The stages are authored here with pxr; the expected points come from ``UsdSkel.BakeSkinning`` run on
an in-memory copy of the file, read back in world space, never from the reader.
"""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom, UsdSkel, Vt

from whitted_plugin import usd

FRAME = 5.0  # between the animation's samples at 1 and 10


def _tube(stage: Usd.Stage, path: str) -> UsdGeom.Mesh:
    """An open square tube along +Y, 2 long, five rings of four points."""
    mesh = UsdGeom.Mesh.Define(stage, path)
    ys = np.linspace(0, 2, 5)
    pts = np.array([[x, y, z] for y in ys for x, z in ((-.2, -.2), (.2, -.2), (.2, .2), (-.2, .2))], np.float32)
    faces = [i for r in range(4) for k in range(4)
             for i in (r * 4 + k, r * 4 + (k + 1) % 4, r * 4 + (k + 1) % 4 + 4, r * 4 + k + 4)]
    mesh.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(pts))
    mesh.GetFaceVertexCountsAttr().Set([4] * 16)
    mesh.GetFaceVertexIndicesAttr().Set(faces)
    mesh.GetSubdivisionSchemeAttr().Set(UsdGeom.Tokens.none)
    return mesh


def _skinned_stage(path, blend_shapes: bool) -> None:
    """A SkelRoot (moved and in centimetres) with a two-joint skeleton whose second joint bends 40 then
    80 degrees about Z between frames 1 and 10, and a tube skinned to both joints (weights ramping
    along it) with a geomBindTransform; ``blend_shapes`` adds two shapes (one with an inbetween)
    animated by the same animation."""
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, "Y")
    UsdGeom.SetStageMetersPerUnit(stage, 0.01)
    stage.SetStartTimeCode(1)
    stage.SetEndTimeCode(10)
    root = UsdSkel.Root.Define(stage, "/Char")
    UsdGeom.Xformable(root).AddTranslateOp().Set(Gf.Vec3d(1, 0, 0))
    UsdGeom.Xformable(root).AddRotateYOp().Set(30.0)
    skel = UsdSkel.Skeleton.Define(stage, "/Char/Skel")
    skel.GetJointsAttr().Set(["A", "A/B"])
    at_one = Gf.Matrix4d(1).SetTranslate(Gf.Vec3d(0, 1, 0))
    skel.GetBindTransformsAttr().Set(Vt.Matrix4dArray([Gf.Matrix4d(1), at_one]))
    skel.GetRestTransformsAttr().Set(Vt.Matrix4dArray([Gf.Matrix4d(1), at_one]))
    anim = UsdSkel.Animation.Define(stage, "/Char/Skel/Anim")
    anim.GetJointsAttr().Set(["A", "A/B"])
    anim.GetTranslationsAttr().Set(Vt.Vec3fArray([Gf.Vec3f(0, 0, 0), Gf.Vec3f(0, 1, 0)]))
    anim.GetScalesAttr().Set(Vt.Vec3hArray([Gf.Vec3h(1, 1, 1), Gf.Vec3h(1, 1, 1)]))
    for frame, angle in ((1, 40.0), (10, 80.0)):
        bend = Gf.Quatf(Gf.Rotation(Gf.Vec3d(0, 0, 1), angle).GetQuat())
        anim.GetRotationsAttr().Set(Vt.QuatfArray([Gf.Quatf(1, 0, 0, 0), bend]), frame)
    UsdSkel.BindingAPI.Apply(skel.GetPrim()).CreateAnimationSourceRel().SetTargets([anim.GetPath()])

    mesh = _tube(stage, "/Char/Arm")
    mesh.AddTranslateOp().Set(Gf.Vec3d(0, 0, 0.5))
    binding = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
    binding.CreateSkeletonRel().SetTargets([skel.GetPath()])
    w = np.repeat(np.clip(np.linspace(0, 2, 5) / 2, 0, 1), 4)
    binding.CreateJointIndicesPrimvar(False, 2).Set(Vt.IntArray.FromNumpy(np.tile([0, 1], 20).astype(np.int32)))
    binding.CreateJointWeightsPrimvar(False, 2).Set(Vt.FloatArray.FromNumpy(
        np.stack([1 - w, w], axis=1).ravel().astype(np.float32)))
    binding.CreateGeomBindTransformAttr().Set(Gf.Matrix4d(1).SetTranslate(Gf.Vec3d(0, 0, 0.5)))
    if blend_shapes:
        names = []
        for name, offset, points in (("Bulge", (0.15, 0, 0), [8, 9, 10, 11]), ("Flare", (0, 0, 0.3), [16, 17])):
            shape = UsdSkel.BlendShape.Define(stage, f"/Char/Arm/{name}")
            shape.GetOffsetsAttr().Set(Vt.Vec3fArray([Gf.Vec3f(*offset)] * len(points)))
            shape.GetPointIndicesAttr().Set(Vt.IntArray(points))
            names.append(name)
            if name == "Flare":
                half = shape.CreateInbetween("half")
                half.SetWeight(0.5)
                half.SetOffsets(Vt.Vec3fArray([Gf.Vec3f(0.1, 0, 0)] * len(points)))
        binding.CreateBlendShapesAttr().Set(names)
        binding.CreateBlendShapeTargetsRel().SetTargets([f"/Char/Arm/{n}" for n in names])
        anim.GetBlendShapesAttr().Set(names)
        anim.GetBlendShapeWeightsAttr().Set(Vt.FloatArray([0.2, 0.1]), 1)
        anim.GetBlendShapeWeightsAttr().Set(Vt.FloatArray([1.0, 0.9]), 10)
    stage.GetRootLayer().Save()


def _baked_world_points(path, prim_path: str, frame: float) -> np.ndarray:
    """UsdSkel.BakeSkinning on an in-memory copy of the file, over the stage's frames (it writes a
    sample per frame; an interval of one frame writes none): the mesh's points at ``frame`` in world
    metres."""
    layer = Sdf.Layer.CreateAnonymous(".usda")
    layer.TransferContent(Sdf.Layer.FindOrOpen(str(path)))
    stage = Usd.Stage.Open(layer)
    assert UsdSkel.BakeSkinning(stage.Traverse(), Gf.Interval(stage.GetStartTimeCode(), stage.GetEndTimeCode()))
    assert frame in UsdGeom.Mesh(stage.GetPrimAtPath(prim_path)).GetPointsAttr().GetTimeSamples()
    prim = stage.GetPrimAtPath(prim_path)
    points = np.asarray(UsdGeom.Mesh(prim).GetPointsAttr().Get(frame), np.float64)
    world = np.array(UsdGeom.XformCache(frame).GetLocalToWorldTransform(prim), np.float64)  # row vectors
    return (points @ world[:3, :3] + world[3, :3]) * UsdGeom.GetStageMetersPerUnit(stage)


@pytest.mark.parametrize("blend_shapes", [False, True], ids=["skinning", "skinning+blend_shapes"])
def test_skinned_mesh_is_read_as_usdskel_bakes_it(tmp_path, blend_shapes):
    path = tmp_path / "skinned.usda"
    _skinned_stage(path, blend_shapes)
    spec = usd.read(path, frame=FRAME)
    assert not spec.report.warnings, [str(w) for w in spec.report.warnings]
    (mesh,) = spec.meshes
    expected = _baked_world_points(path, "/Char/Arm", FRAME)
    # The pose differs from the rest pose by much more than the tolerance (the bent tip moves ~1 cm).
    assert np.abs(expected - _rest_world_points(path)).max() > 0.005
    np.testing.assert_allclose(mesh.positions, expected, atol=1e-6)


def _rest_world_points(path) -> np.ndarray:
    stage = Usd.Stage.Open(str(path))
    prim = stage.GetPrimAtPath("/Char/Arm")
    points = np.asarray(UsdGeom.Mesh(prim).GetPointsAttr().Get(FRAME), np.float64)
    world = np.array(UsdGeom.XformCache(FRAME).GetLocalToWorldTransform(prim), np.float64)
    return (points @ world[:3, :3] + world[3, :3]) * 0.01


def test_blend_shapes_alone_follow_their_weights(tmp_path):
    """A mesh with blend shapes and no joint influences: the shapes' offsets at the animated weights,
    the mesh's own transform unchanged (BakeSkinning's points)."""
    path = tmp_path / "shapes.usda"
    _skinned_stage(path, blend_shapes=True)
    stage = Usd.Stage.Open(str(path))
    binding = UsdSkel.BindingAPI(stage.GetPrimAtPath("/Char/Arm"))
    for primvar in (binding.GetJointIndicesPrimvar(), binding.GetJointWeightsPrimvar()):
        primvar.GetAttr().GetPrim().RemoveProperty(primvar.GetAttr().GetName())
    stage.GetRootLayer().Save()
    spec = usd.read(path, frame=FRAME)
    assert not spec.report.warnings, [str(w) for w in spec.report.warnings]
    expected = _baked_world_points(path, "/Char/Arm", FRAME)
    assert np.abs(expected - _rest_world_points(path)).max() > 0.0005  # offsets of a few millimetres
    np.testing.assert_allclose(spec.meshes[0].positions, expected, atol=1e-6)


def test_unsupported_geometry_is_one_warning_per_kind_with_a_count(write_usda):
    """Five subdivision surfaces with a displaced material: one grouped line per kind naming the count."""
    meshes = "\n".join(f'''
    def Mesh "Ball{i}" (prepend apiSchemas = ["MaterialBindingAPI"])
    {{
        int[] faceVertexCounts = [3]
        int[] faceVertexIndices = [0, 1, 2]
        point3f[] points = [({i}, 0, 0), ({i + 1}, 0, 0), ({i}, 1, 0)]
        rel material:binding = </Looks/Bumpy>
    }}''' for i in range(5))
    path = write_usda("displaced.usda", f'''
def Scope "Looks"
{{
    def Material "Bumpy"
    {{
        token outputs:surface.connect = </Looks/Bumpy/Surface.outputs:surface>
        token outputs:displacement.connect = </Looks/Bumpy/Surface.outputs:displacement>
        def Shader "Surface"
        {{
            uniform token info:id = "UsdPreviewSurface"
            float inputs:displacement = 0.1
            token outputs:surface
            token outputs:displacement
        }}
    }}
}}
def Xform "World"
{{{meshes}
}}''')
    spec = usd.read(path)
    groups = {g.kind: g for g in spec.report.grouped()}
    assert set(groups) == {"subdivision", "displacement"}, [str(g) for g in spec.report.grouped()]
    for g in groups.values():
        assert len(g.prims) == 5 and "5 prims" in str(g), str(g)
    assert len(spec.meshes) == 5  # rendered undisplaced, as their cages
