"""Assets read through USD's asset resolver: a texture packaged inside a ``.usdz``."""

from __future__ import annotations

import shutil

import mitsuba as mi
import numpy as np
import OpenImageIO as oiio
from pxr import Usd, UsdUtils

from whitted_plugin import usd
from whitted_plugin.usd.images import asset_exists, read_rgba

SKY = (200, 30, 60)  # the texture's one colour, 8-bit sRGB

STAGE = """
def Camera "cam"
{
    float focalLength = 50
    float horizontalAperture = 20
    float verticalAperture = 20
}
def DomeLight "sky"
{
    asset inputs:texture:file = @textures/sky.png@
    token inputs:texture:format = "latlong"
}
"""


def _linear(c: int) -> float:
    """IEC 61966-2-1's decoding of an 8-bit sRGB value."""
    v = c / 255.0
    return v / 12.92 if v <= 0.04045 else ((v + 0.055) / 1.055) ** 2.4


# A quad filling the view, its material's colour from a packaged texture, lit by a white dome
# (the helmet of issue 12 rendered black: its textures were inside the usdz).
TEXTURED_QUAD = """
def Camera "cam"
{
    token projection = "orthographic"
    float horizontalAperture = 20
    float verticalAperture = 20
    double3 xformOp:translate = (0, 0, 5)
    uniform token[] xformOpOrder = ["xformOp:translate"]
}
def Mesh "quad" (prepend apiSchemas = ["MaterialBindingAPI"])
{
    int[] faceVertexCounts = [4]
    int[] faceVertexIndices = [0, 1, 2, 3]
    point3f[] points = [(-2, -2, 0), (2, -2, 0), (2, 2, 0), (-2, 2, 0)]
    texCoord2f[] primvars:st = [(0, 0), (1, 0), (1, 1), (0, 1)] (interpolation = "vertex")
    uniform token subdivisionScheme = "none"
    rel material:binding = </mat>
}
def Material "mat"
{
    token outputs:surface.connect = </mat/s.outputs:surface>
    def Shader "s"
    {
        uniform token info:id = "UsdPreviewSurface"
        color3f inputs:diffuseColor.connect = </mat/tex.outputs:rgb>
        int inputs:useSpecularWorkflow = 1
        color3f inputs:specularColor = (0, 0, 0)
        token outputs:surface
    }
    def Shader "tex"
    {
        uniform token info:id = "UsdUVTexture"
        asset inputs:file = @textures/sky.png@
        float3 outputs:rgb
    }
}
def DomeLight "white"
{
    float inputs:intensity = 1
}
"""


def _usdz(tmp_path, write_usda, stage: str = STAGE):
    """A .usdz holding the stage and its texture, moved away from the loose files, which are removed."""
    (tmp_path / "textures").mkdir()
    png = str(tmp_path / "textures" / "sky.png")
    out = oiio.ImageOutput.create(png)
    out.open(png, oiio.ImageSpec(8, 4, 3, "uint8"))
    out.write_image(np.full((4, 8, 3), SKY, dtype=np.uint8))
    out.close()
    src = write_usda("scene.usda", stage)
    packed = tmp_path / "scene.usdz"
    assert UsdUtils.CreateNewUsdzPackage(str(src), str(packed))
    (tmp_path / "away").mkdir()
    moved = tmp_path / "away" / "scene.usdz"
    shutil.move(packed, moved)
    shutil.rmtree(tmp_path / "textures")
    src.unlink()
    return moved


def test_packaged_texture_is_decoded(tmp_path, write_usda):
    path = _usdz(tmp_path, write_usda)
    stage = Usd.Stage.Open(str(path))
    inner = stage.GetPrimAtPath("/sky").GetAttribute("inputs:texture:file").Get().resolvedPath
    assert inner.startswith(f"{path}[") and inner.endswith("sky.png]")  # inside the package: not a file
    assert asset_exists(inner) and not asset_exists(f"{path}[textures/none.png]")
    rgba, encoded = read_rgba(inner, linearize=False)
    assert encoded and rgba.shape == (4, 8, 4)
    assert np.allclose(rgba[..., :3], np.array(SKY) / 255.0, atol=1e-7) and np.all(rgba[..., 3] == 1)


def test_usdz_dome_texture_renders(tmp_path, write_usda):
    """The camera sees the packaged sky: every pixel is the texture's colour (not the white fallback)."""
    spec = usd.read(_usdz(tmp_path, write_usda), resolution=(8, 8))
    assert not [w for w in spec.report.warnings if w.kind == "texture"], spec.report.warnings
    image = mi.render(usd.load_scene(spec), spp=1).numpy()[..., :3]
    assert np.allclose(image, [_linear(c) for c in SKY], rtol=1e-4, atol=1e-6)


def test_usdz_material_texture_renders(tmp_path, write_usda):
    """A material's texture inside the package colours the surface: the quad (no specular), lit by a
    white dome of radiance 1 over its whole upper hemisphere, is its texture's albedo (a Lambertian
    surface under a uniform sky reflects radiance = albedo x 1), not the fallback."""
    spec = usd.read(_usdz(tmp_path, write_usda, TEXTURED_QUAD), resolution=(8, 8))
    assert not [w for w in spec.report.warnings if w.kind == "texture"], spec.report.warnings
    image = mi.render(usd.load_scene(spec, integrator={"type": "whitted", "area_samples": 1024}), spp=4).numpy()
    centre = image[2:6, 2:6, :3].reshape(-1, 3).mean(axis=0)
    assert np.allclose(centre, [_linear(c) for c in SKY], rtol=0.03, atol=2e-3), centre
