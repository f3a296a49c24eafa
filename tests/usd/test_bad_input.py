"""Bad input: one clear message naming the file and the prim, never a crash."""

from __future__ import annotations

import mitsuba as mi
import numpy as np
import pytest

from whitted_plugin import usd
from whitted_plugin.scene_io import SceneError

LAMP = """
def SphereLight "lamp"
{
    bool treatAsPoint = 1
    bool inputs:normalize = 1
    float inputs:intensity = 10
    double3 xformOp:translate = (0, 3, 3)
    uniform token[] xformOpOrder = ["xformOp:translate"]
}
def Sphere "ball" {}
"""


def _warnings(path, kind=None):
    spec = usd.read(path, resolution=(16, 12))
    mi.render(usd.load_scene(spec), spp=1)  # and it still renders
    return [w for w in spec.report.warnings if kind is None or w.kind == kind]


def test_not_usd(tmp_path):
    path = tmp_path / "junk.usda"
    path.write_text("this is not a USD file\n")
    with pytest.raises(usd.UsdSceneError) as e:
        usd.load_scene(path)
    assert isinstance(e.value, SceneError)
    assert str(path) in str(e.value) and "\n" not in str(e.value)


def test_missing_file_and_unknown_extension(tmp_path):
    with pytest.raises(usd.UsdSceneError, match="no such file"):
        usd.load_scene(tmp_path / "nothing.usda")
    other = tmp_path / "scene.abc"
    other.write_text("x")
    with pytest.raises(usd.UsdSceneError, match="not a USD file"):
        usd.load_scene(other)


def test_broken_reference(write_usda):
    path = write_usda("ref.usda", LAMP + 'def Xform "part" (references = @missing_asset.usda@) {}\n')
    ws = _warnings(path, "composition")
    assert ws and "missing_asset.usda" in ws[0].message


def test_missing_texture_falls_back(write_usda):
    body = LAMP.replace('def Sphere "ball" {}', """
def Sphere "ball" (prepend apiSchemas = ["MaterialBindingAPI"])
{
    rel material:binding = </m>
}
def Material "m"
{
    token outputs:surface.connect = </m/s.outputs:surface>
    def Shader "s"
    {
        uniform token info:id = "UsdPreviewSurface"
        color3f inputs:diffuseColor.connect = </m/tex.outputs:rgb>
        token outputs:surface
    }
    def Shader "tex"
    {
        uniform token info:id = "UsdUVTexture"
        asset inputs:file = @no_such_texture.png@
        float4 inputs:fallback = (0.1, 0.7, 0.2, 1)
        float3 outputs:rgb
    }
}
""")
    path = write_usda("tex.usda", body)
    ws = _warnings(path, "texture")
    assert ws[0].prim == "/m/tex" and "no_such_texture.png" in ws[0].message
    from whitted_plugin.usd.specs import TextureSpec

    texture = usd.read(path).materials["/m"].textures()[0]
    assert isinstance(texture, TextureSpec) and texture.image.source[1] is None  # no file: the fallback
    assert np.allclose(texture.image.pixels.reshape(-1), [0.1, 0.7, 0.2])  # the fallback colour


@pytest.mark.parametrize("points,what", [
    ("[(0, 0, 0), (1, 0, 0), (nan, 0, 0)]", "NaN or infinite"),
    ("[(0, 0, 0), (1, 0, 0), (inf, 1, 0)]", "NaN or infinite"),
    ("[]", "empty mesh"),
])
def test_bad_points(write_usda, points, what):
    body = LAMP + f"""
def Mesh "tri"
{{
    int[] faceVertexCounts = [3]
    int[] faceVertexIndices = [0, 1, 2]
    point3f[] points = {points}
}}
"""
    ws = _warnings(write_usda("pts.usda", body), "mesh")
    assert ws[0].prim == "/tri" and what in ws[0].message


def test_zero_area_light(write_usda):
    body = LAMP + 'def RectLight "flat"\n{\n    float inputs:width = 0\n    float inputs:height = 1\n}\n'
    ws = _warnings(write_usda("zero.usda", body), "light")
    assert ws[0].prim == "/flat" and "zero area" in ws[0].message


@pytest.mark.parametrize("axis", ["X", "sideways"])
def test_invalid_up_axis(write_usda, axis):
    ws = _warnings(write_usda("up.usda", LAMP, up=axis), "stage")
    assert f"upAxis '{axis}'" in ws[0].message and "treated as 'Y'" in ws[0].message


def test_unknown_camera(write_usda):
    with pytest.raises(usd.UsdSceneError, match="no camera prim at /nope"):
        usd.load_scene(write_usda("c.usda", LAMP), camera="/nope")


def test_unsupported_prims_warn_once_and_the_rest_renders(write_usda):
    body = LAMP + """
def NurbsCurves "hair"
{
    int[] curveVertexCounts = [2]
    point3f[] points = [(0, 0, 0), (0, 1, 0)]
}
def Points "dust"
{
    point3f[] points = [(0, 0, 0)]
}
def Material "mx"
{
    token outputs:mtlx:surface
}
def Cube "box" (prepend apiSchemas = ["MaterialBindingAPI"])
{
    rel material:binding = </mx>
}
"""
    spec = usd.read(write_usda("u.usda", body))
    kinds = sorted((w.kind, w.prim) for w in spec.report.warnings)
    assert ("unsupported", "/hair") in kinds
    assert "/dust (points as spheres: 1)" in spec.report.meshes  # Points render as spheres (usd/curves.py)
    assert ("material", "/mx") in kinds
    assert len(kinds) == len(set(kinds))
    assert any(m.startswith("/box") for m in spec.report.meshes)
