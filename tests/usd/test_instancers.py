"""Large PointInstancers and native instances: the flattened representation renders what the stage says.

Stages are written with pxr in the tests. Expectations are independent of the reader: the closed-form
footprint of a grid of boxes seen by an orthographic camera, and the same scene with every instance
written out as plain, non-instanced prims.
"""

from __future__ import annotations

import time

import mitsuba as mi
import numpy as np
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom, UsdShade, Vt

import whitted_plugin  # noqa: F401  (sets the variant)
from whitted_plugin import usd
from whitted_plugin.usd import flatten

# One sample at each pixel centre, no secondary rays, one shadow ray per light: cheap and deterministic.
GRID_INTEGRATOR = {"type": "whitted", "aa": "grid", "aa_grid": 1, "max_depth": 1, "area_samples": 1,
                   "aovs": "depth,albedo"}


def _stage(path) -> Usd.Stage:
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, "Y")
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    return stage


def _material(stage, path, color) -> UsdShade.Material:
    mat = UsdShade.Material.Define(stage, path)
    shader = UsdShade.Shader.Define(stage, f"{path}/Surface")
    shader.CreateIdAttr("UsdPreviewSurface")
    shader.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(*color))
    mat.CreateSurfaceOutput().ConnectToSource(shader.ConnectableAPI(), "surface")
    return mat


def _bind(prim, mat) -> None:
    UsdShade.MaterialBindingAPI.Apply(prim).Bind(mat)


def _render(path, res, **kw) -> tuple[np.ndarray, usd.StageSpec]:
    spec = usd.read(path, resolution=res)
    scene = usd.load_scene(spec, integrator=GRID_INTEGRATOR, film={"pixel_format": "rgba"}, **kw)
    return np.asarray(mi.render(scene, spp=1)), spec


# --- 100,000 instances ----------------------------------------------------------------------------

SIDE, PX_PER_CELL, BOX = 317, 3, 0.6  # 317^2 = 100,489 points; a box 0.6 wide on a grid of pitch 1


def test_hundred_thousand_instances_render_their_closed_form_footprint(tmp_path):
    """100,489 instances of two prototypes (a box, a square tile) 0.6 wide on a unit grid, seen from
    above by an orthographic camera at 3 pixels per cell: the pixel at each cell's centre shows its
    instance (in its prototype's colour),
    the other eight the background, and the instances listed in ``invisibleIds``
    leave holes. Pixel centres lie 1/3 from the cell centre, 0.033 outside the box's edge."""
    path = tmp_path / "grid.usdc"  # binary: 100,000 points parse in milliseconds
    stage = _stage(path)
    red, green = _material(stage, "/Looks/Red", (0.8, 0.1, 0.1)), _material(stage, "/Looks/Green", (0.1, 0.8, 0.1))
    pi = UsdGeom.PointInstancer.Define(stage, "/World/Grid")
    protos = []
    for name, mat in (("Red", red), ("Green", green)):  # a box and a square tile (2 triangles)
        if name == "Red":
            tile = UsdGeom.Cube.Define(stage, f"/World/Grid/Protos/{name}")
            tile.GetSizeAttr().Set(BOX)
        else:
            tile = UsdGeom.Plane.Define(stage, f"/World/Grid/Protos/{name}")
            tile.GetAxisAttr().Set(UsdGeom.Tokens.y)
            tile.GetWidthAttr().Set(BOX)
            tile.GetLengthAttr().Set(BOX)
            tile.GetDoubleSidedAttr().Set(True)
        _bind(tile.GetPrim(), mat)
        protos.append(tile.GetPath())
    pi.GetPrototypesRel().SetTargets(protos)
    i = np.arange(SIDE * SIDE)
    col, row = i % SIDE, i // SIDE
    positions = np.stack([col - (SIDE - 1) / 2, np.zeros_like(col), row - (SIDE - 1) / 2], axis=1)
    proto = ((col + 2 * row) % 3 != 0).astype(np.int32)  # green tiles, red boxes on a diagonal pattern
    hidden = i[(i % 97) == 5]  # ids drawn nowhere
    pi.GetPositionsAttr().Set(Vt.Vec3fArray.FromNumpy(positions.astype(np.float32)))
    pi.GetProtoIndicesAttr().Set(Vt.IntArray.FromNumpy(proto))
    pi.GetInvisibleIdsAttr().Set(Vt.Int64Array.FromNumpy(hidden.astype(np.int64)))
    camera = UsdGeom.Camera.Define(stage, "/World/Top")
    camera.GetProjectionAttr().Set(UsdGeom.Tokens.orthographic)
    camera.GetHorizontalApertureAttr().Set(10.0 * SIDE)  # tenths of a scene unit: SIDE units wide
    camera.GetVerticalApertureAttr().Set(10.0 * SIDE)
    camera.GetClippingRangeAttr().Set(Gf.Vec2f(0.1, 100))
    camera.AddTranslateOp().Set(Gf.Vec3d(0, 10, 0))
    camera.AddRotateXOp().Set(-90.0)  # looks down -Y; image right is +X, image up is -Z
    stage.GetRootLayer().Save()

    res = SIDE * PX_PER_CELL
    t0 = time.perf_counter()
    image, spec = _render(path, (res, res))
    seconds = time.perf_counter() - t0
    print(f"\n{SIDE * SIDE:,} instances ({len(hidden)} invisible) read, built and rendered at {res}x{res}: "
          f"{seconds:.2f} s")
    assert len(spec.instancers[0].names) == SIDE * SIDE - len(hidden)

    hit, albedo = image[..., 4] > 0, image[..., 5:8]  # depth is 0 on a miss
    centre = (np.arange(res) % PX_PER_CELL) == PX_PER_CELL // 2
    cell = np.arange(res) // PX_PER_CELL
    expected = np.zeros((res, res), bool)  # rows run down the image, along +Z
    drawn = np.ones(SIDE * SIDE, bool)
    drawn[hidden] = False
    expected[np.ix_(centre, centre)] = drawn.reshape(SIDE, SIDE)
    assert np.array_equal(hit, expected), int(hit.sum() - expected.sum())
    hit_proto = proto.reshape(SIDE, SIDE)[cell[:, None], cell[None, :]]
    red_px, green_px = expected & (hit_proto == 0), expected & (hit_proto == 1)
    # Each prototype keeps its own material: one albedo over all its pixels, red or green dominant.
    for px, channel in ((red_px, 0), (green_px, 1)):
        values = albedo[px]
        assert np.ptp(values, axis=0).max() < 1e-6 and values[0].argmax() == channel, values[0]


# --- flattened copies against plain prims ---------------------------------------------------------

def _scene(path, instanced: bool) -> None:
    """Two prototypes (a box mesh with authored normals, a sphere of another material) placed by 12
    transforms with rotations, non-uniform and mirroring scales for the box and similarities for the
    sphere, plus three native instances of a two-part prototype. ``instanced``: a PointInstancer and
    instanceable prims; else every copy written out as a plain prim with its matrix."""
    stage = _stage(path)
    blue, gold, grey = (_material(stage, f"/Looks/{n}", c) for n, c in
                        (("Blue", (0.2, 0.3, 0.9)), ("Gold", (0.9, 0.7, 0.2)), ("Grey", (0.5, 0.5, 0.5))))
    stage.CreateClassPrim("/Protos")
    box = UsdGeom.Mesh.Define(stage, "/Protos/Box")
    corners = np.array([[x, y, z] for z in (-0.3, 0.3) for y in (-0.2, 0.2) for x in (-0.4, 0.4)], np.float32)
    quads = [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]]
    box.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(corners))
    box.GetFaceVertexCountsAttr().Set([4] * 6)
    box.GetFaceVertexIndicesAttr().Set(np.ravel(quads).tolist())
    box.GetSubdivisionSchemeAttr().Set(UsdGeom.Tokens.none)
    face_normals = [(0, 0, -1), (0, 0, 1), (0, -1, 0), (0, 1, 0), (-1, 0, 0), (1, 0, 0)]
    box.GetNormalsAttr().Set([Gf.Vec3f(*n) for n in face_normals for _ in range(4)])
    box.SetNormalsInterpolation(UsdGeom.Tokens.faceVarying)
    _bind(box.GetPrim(), blue)
    ball = UsdGeom.Sphere.Define(stage, "/Protos/Ball")
    ball.GetRadiusAttr().Set(0.35)
    _bind(ball.GetPrim(), gold)
    pair = UsdGeom.Xform.Define(stage, "/Protos/Pair")
    for name, x in (("A", -0.3), ("B", 0.3)):
        part = UsdGeom.Sphere.Define(stage, f"/Protos/Pair/{name}")
        part.GetRadiusAttr().Set(0.25)
        part.AddTranslateOp().Set(Gf.Vec3d(x, 0.25, 0))
    _bind(pair.GetPrim(), grey)

    rng = np.random.default_rng(7)
    n = 12
    positions = np.stack([(np.arange(n) % 6) * 1.2 - 3, np.zeros(n), (np.arange(n) // 6) * 1.2 - 2], 1)
    axes = rng.normal(size=(n, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = rng.uniform(0, 360, n)
    quats = [Gf.Quatf(Gf.Rotation(Gf.Vec3d(*a), float(t)).GetQuat()) for a, t in zip(axes, angles, strict=True)]
    proto = (np.arange(n) % 2).astype(np.int32)  # 0 box, 1 ball
    scales = np.where(proto[:, None] == 0, rng.uniform(0.6, 1.4, (n, 3)), rng.uniform(0.6, 1.4, (n, 1)))
    scales[::5] *= -1  # mirrored copies
    inst = UsdGeom.PointInstancer.Define(stage, "/World/Scatter")
    offset = Gf.Vec3d(0.2, 0.4, -0.1)
    inst.AddTranslateOp().Set(offset)
    inst.GetPositionsAttr().Set(Vt.Vec3fArray.FromNumpy(positions.astype(np.float32)))
    inst.CreateOrientationsfAttr().Set(Vt.QuatfArray(quats))
    inst.GetScalesAttr().Set(Vt.Vec3fArray.FromNumpy(scales.astype(np.float32)))
    inst.GetProtoIndicesAttr().Set(Vt.IntArray.FromNumpy(proto))
    targets = []
    for name in ("Box", "Ball"):
        p = stage.DefinePrim(f"/World/Scatter/Protos/{name}")
        p.GetReferences().AddInternalReference(f"/Protos/{name}")
        targets.append(p.GetPath())
    inst.GetPrototypesRel().SetTargets(targets)
    towers = []
    for k, x in enumerate((-2.5, 0.0, 2.5)):
        t = stage.DefinePrim(f"/World/Pairs/P{k}", "Xform")
        t.GetReferences().AddInternalReference("/Protos/Pair")
        UsdGeom.Xformable(t).AddTranslateOp().Set(Gf.Vec3d(x, 0, 3.0))
        t.SetInstanceable(True)
        towers.append(t)
    if not instanced:  # the same copies as plain prims, placed by the instancer's own matrices
        matrices = inst.ComputeInstanceTransformsAtTime(Usd.TimeCode.Default(), Usd.TimeCode.Default())
        UsdGeom.Xform.Define(stage, "/World/Copies").AddTranslateOp().Set(offset)  # the instancer's own
        for i, (m, j) in enumerate(zip(matrices, proto, strict=True)):
            copy = stage.DefinePrim(f"/World/Copies/C{i}")  # typeless: the reference gives the type
            copy.GetReferences().AddInternalReference(f"/Protos/{('Box', 'Ball')[j]}")
            UsdGeom.Xformable(copy).AddTransformOp().Set(m)
        stage.RemovePrim("/World/Scatter/Protos")
        inst.GetPrim().SetActive(False)
        for t in towers:
            t.SetInstanceable(False)
    camera = UsdGeom.Camera.Define(stage, "/World/Camera")
    camera.AddTranslateOp().Set(Gf.Vec3d(0, 7, 6))
    camera.AddRotateXOp().Set(-45.0)
    camera.GetFocalLengthAttr().Set(24)
    stage.GetRootLayer().Save()


@pytest.mark.parametrize("representation", ["flattened", "instances"])
def test_instanced_copies_render_as_the_same_prims_written_out(tmp_path, monkeypatch, representation):
    """Point instances (rotated, scaled non-uniformly, mirrored) and native instances render as the
    same copies written as plain prims, materials per prototype included, whether the builder
    flattens them or (budgets at zero) keeps Mitsuba instances."""
    if representation == "instances":
        monkeypatch.setattr(flatten, "SMALL_PROTOTYPE", 0)
        monkeypatch.setattr(flatten, "SMALL_TOTAL", 0)
    a, b = tmp_path / "instanced.usda", tmp_path / "plain.usda"
    _scene(a, instanced=True)
    _scene(b, instanced=False)
    image, spec = _render(a, (96, 64))
    plain, plain_spec = _render(b, (96, 64))
    assert not spec.report.warnings and not plain_spec.report.warnings
    assert len(spec.instancers) == 1 and len(spec.instances) == 3 and not plain_spec.instancers
    d = usd.scene_dict(spec)
    kinds = {v["type"] if isinstance(v, dict) else type(v).__name__ for v in d.values()}
    assert ("instance" in kinds) == (representation == "instances"), kinds
    assert (image[..., 4] > 0).sum() > 400  # the copies fill a good part of the picture
    diff = np.abs(image - plain).max(axis=-1)
    # Float rounding of the composed matrices moves a silhouette pixel at most now and then.
    assert (diff > 1e-3).sum() <= 3, np.argwhere(diff > 1e-3)
