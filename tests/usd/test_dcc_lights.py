"""Lights as DCCs write them, against closed-form irradiance on a white diffuse plane, and the
default light's rule.

An orthographic camera looks straight down at a plane of albedo 1 (``whitted``, physical shading,
grid antialiasing): each sample is E / pi at the plane point below it, so the closed form is
evaluated at the same 4 x 4 cell centres per pixel and the image matches it to float rounding.
"""

from __future__ import annotations

import math

import mitsuba as mi
import numpy as np
import pytest
from white_plane import PLANE, plane_points

from whitted_plugin import usd

N, G = 16, 4  # pixels across the window, grid cells per pixel side



def _points() -> tuple[np.ndarray, np.ndarray]:
    return plane_points(N, G)  # the G x G cell centres of each pixel


def _irradiance(write_usda, light: str) -> np.ndarray:
    scene = usd.load_scene(write_usda("light.usda", PLANE + light), resolution=(N, N),
                           integrator={"type": "whitted", "aa": "grid", "aa_grid": G, "max_depth": 2})
    return mi.render(scene, spp=1).numpy()[..., :3].mean(axis=2) * math.pi


def test_maya_point_light(write_usda):
    """treatAsPoint, radius 0, no normalize: radiant intensity I 2^E, E = I cos / d^2."""
    E = _irradiance(write_usda, """
def SphereLight "pointLight1"
{
    float inputs:intensity = 8
    float inputs:exposure = 1
    float inputs:radius = 0
    bool treatAsPoint = 1
    double3 xformOp:translate = (0.5, 1.5, 0)
    uniform token[] xformOpOrder = ["xformOp:translate"]
}
""")
    x, z = _points()
    d2 = (x - 0.5) ** 2 + z ** 2 + 1.5 ** 2
    expected = (16 * (1.5 / np.sqrt(d2)) / d2).mean(axis=-1)
    assert np.abs(E / expected - 1).max() < 1e-4


def test_maya_spot_light(write_usda):
    """A point spot of intensity I inside its 40 degree cone (no softness), nothing outside."""
    cone = 40.0
    E = _irradiance(write_usda, f"""
def SphereLight "spotLight1" (prepend apiSchemas = ["ShapingAPI"])
{{
    float inputs:intensity = 5
    float inputs:radius = 0
    bool treatAsPoint = 1
    float inputs:shaping:cone:angle = {cone}
    float inputs:shaping:cone:softness = 0
    double3 xformOp:translate = (0, 2, 0)
    float xformOp:rotateX = -90
    uniform token[] xformOpOrder = ["xformOp:translate", "xformOp:rotateX"]
}}
""")
    x, z = _points()
    d2 = x ** 2 + z ** 2 + 2.0 ** 2
    cos = 2.0 / np.sqrt(d2)
    angle = np.degrees(np.arccos(cos))
    expected = (np.where(angle < cone, 5 * cos / d2, 0.0)).mean(axis=-1)
    clear = ((angle < cone - 0.5) | (angle > cone + 0.5)).all(axis=-1)  # no cell centre on the cone's edge
    assert clear.sum() > 0.8 * N * N and (expected[clear] > 0).sum() > 50
    assert np.abs(E[clear] - expected[clear]).max() < 1e-4 * expected.max()


def test_unnormalized_distant_light(write_usda):
    """Intensity 2, normalize off, the default 0.53 degree angle: irradiance 2 facing it (not 1e-4)."""
    E = _irradiance(write_usda, """
def DistantLight "directionalLight1"
{
    float inputs:intensity = 2
    float xformOp:rotateX = -60
    uniform token[] xformOpOrder = ["xformOp:rotateX"]
}
""")
    assert np.allclose(E, 2 * math.cos(math.radians(30)), rtol=1e-4)


def test_blender_3_watts(write_usda):
    """Blender 3.x wrote watts / 100 without normalize: a 1000 W point is Cycles' P / (4 pi) W/sr."""
    light = """
def SphereLight "Light"
{
    float inputs:intensity = 10
    float inputs:radius = 0
    bool treatAsPoint = 1
    double3 xformOp:translate = (0, 2, 0)
    uniform token[] xformOpOrder = ["xformOp:translate"]
}
"""
    spec = usd.read(write_usda("b3.usda", PLANE + light, header='    doc = "Blender v3.6.5"\n'))
    (lamp,) = spec.lights
    assert lamp.params["type"] == "point"
    assert np.allclose(lamp.params["intensity"]["value"], 1000 / (4 * math.pi), rtol=1e-6)
    assert any("Blender 3.x" in n for n in spec.report.notes)


def test_blender_sun_and_colour_temperature(write_usda):
    """Blender 4+ writes a sun of strength 3 as intensity 0.75 with normalize on and 6500 K enabled
    (docs/blender.md): read back as Blender does, irradiance 3 and white."""
    light = """
def DistantLight "Sun"
{
    float inputs:intensity = 0.75
    bool inputs:normalize = 1
    bool inputs:enableColorTemperature = 1
    color3f inputs:color = (1, 1, 1)
}
"""
    spec = usd.read(write_usda("b5.usda", PLANE + light, header='    doc = "Blender v5.0.1"\n'))
    (sun,) = spec.lights
    assert np.allclose(sun.params["irradiance"]["value"], 3.0, rtol=1e-6)
    plain = usd.read(write_usda("other.usda", PLANE + light)).lights[0]  # not Blender's: the proposal's reading
    assert plain.params["irradiance"]["value"][1] < 0.75 < plain.params["irradiance"]["value"][0]


@pytest.mark.parametrize("attrs", ["float inputs:intensity = 0",
                                   "float inputs:intensity = 3\n    color3f inputs:color = (0, 0, 0)"])
def test_zero_power_light_is_not_built(write_usda, attrs):
    light = f'def SphereLight "dark"\n{{\n    {attrs}\n    bool treatAsPoint = 1\n}}\n'
    spec = usd.read(write_usda("dark.usda", PLANE + light))
    assert not spec.lights
    (w,) = [w for w in spec.report.warnings if w.kind == "light"]
    assert w.prim == "/dark" and "no power" in w.message


EMISSIVE = """
def Sphere "ball" (prepend apiSchemas = ["MaterialBindingAPI"])
{
    double radius = 0.5
    rel material:binding = </grey>
}
def Material "grey"
{
    token outputs:surface.connect = </grey/s.outputs:surface>
    color3f whitted:diffuse = (0.5, 0.5, 0.5)
    color3f whitted:specular = (0, 0, 0)
    def Shader "s"
    {
        uniform token info:id = "UsdPreviewSurface"
        color3f inputs:diffuseColor = (0.5, 0.5, 0.5)
        token outputs:surface
    }
}
def Sphere "led" (prepend apiSchemas = ["MaterialBindingAPI"])
{
    double radius = 0.05
    double3 xformOp:translate = (3, 0, 0)
    uniform token[] xformOpOrder = ["xformOp:translate"]
    rel material:binding = </glow>
}
def Material "glow"
{
    token outputs:surface.connect = </glow/s.outputs:surface>
    def Shader "s"
    {
        uniform token info:id = "UsdPreviewSurface"
        color3f inputs:emissiveColor = (4, 4, 4)
        token outputs:surface
    }
}
def Camera "cam"
{
    float focalLength = 50
    float horizontalAperture = 20
    float verticalAperture = 20
    double3 xformOp:translate = (0, 0, 5)
    uniform token[] xformOpOrder = ["xformOp:translate"]
}
"""


def test_emissive_material_keeps_the_default_light(write_usda):
    """No UsdLux light, one small emissive part: the white dome of radiance 1 still lights the grey
    ball, whose diffuse albedo 0.5 then reflects 0.5 (a convex body under a uniform sky)."""
    spec = usd.read(write_usda("glow.usda", EMISSIVE), resolution=(24, 24))
    assert any("no UsdLux light" in n and "emissive" in n for n in spec.report.notes)
    scene = usd.load_scene(spec, integrator={"type": "whitted", "area_samples": 64, "max_depth": 2})
    image = mi.render(scene, spp=4).numpy()[..., :3]
    centre = image[8:16, 8:16].mean()  # the ball fills the middle of the frame
    assert abs(centre / 0.5 - 1) < 0.05


def test_default_light_off_in_render_settings(write_usda):
    body = EMISSIVE + 'def RenderSettings "settings"\n{\n    bool whitted:defaultLight = 0\n}\n'
    spec = usd.read(write_usda("black.usda", body))
    assert not [item for item in spec.lights if item.prim is None]
    assert any("whitted:defaultLight = false" in n for n in spec.report.notes)
    bad = write_usda("bad.usda", EMISSIVE + 'def RenderSettings "settings"\n{\n    int whitted:defaultLight = 0\n}\n')
    with pytest.raises(usd.UsdSceneError, match=r"settings.*defaultLight must be a bool"):
        usd.read(bad)
