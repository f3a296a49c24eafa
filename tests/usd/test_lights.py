"""Light units: irradiance on a white diffuse plane against the UsdLux proposal's closed forms.

An orthographic camera looks straight down at a plane of albedo 1 (``whitted`` integrator,
physical shading), so each pixel is E / pi at the plane point below it.
"""

from __future__ import annotations

import math

import mitsuba as mi
import numpy as np
import pytest
from white_plane import PLANE, plane_points

from whitted_plugin import usd

N = 32  # pixels across the window



SS = 8  # closed forms are averaged over SS x SS points per pixel, as the renderer averages its samples


def _plane_points():
    return plane_points(N, SS)


def _pixel_mean(values: np.ndarray) -> np.ndarray:
    return values.mean(axis=-1)


def _irradiance(write_usda, light: str, area_samples: int = 64, spp: int = 64) -> np.ndarray:
    path = write_usda("light.usda", PLANE + light)
    scene = usd.load_scene(path, resolution=(N, N),
                           integrator={"type": "whitted", "area_samples": area_samples, "max_depth": 2})
    image = mi.render(scene, spp=spp).numpy()
    return image[..., :3].mean(axis=2) * math.pi


def test_point_sphere_light(write_usda):
    """treatAsPoint, normalized: radiant intensity I / 4, so E = I cos(theta) / (4 d^2)."""
    light = """
def SphereLight "lamp"
{
    float inputs:intensity = 8
    float inputs:exposure = 1
    bool inputs:normalize = 1
    bool treatAsPoint = 1
    double3 xformOp:translate = (0.5, 1.5, 0)
    uniform token[] xformOpOrder = ["xformOp:translate"]
}
"""
    E = _irradiance(write_usda, light)
    x, z = _plane_points()
    d2 = (x - 0.5) ** 2 + z ** 2 + 1.5 ** 2
    expected = _pixel_mean(8 * 2 / 4 * 1.5 / np.sqrt(d2) / d2)
    assert abs(E.mean() / expected.mean() - 1) < 0.002
    assert np.abs(E / expected - 1).max() < 0.02


def test_normalized_sphere_light(write_usda):
    """A sphere of radiance I / (4 pi r^2): E = pi L r^2 cos(theta) / d^2 = I cos(theta) / (4 d^2)."""
    light = """
def SphereLight "bulb"
{
    float inputs:intensity = 6
    float inputs:radius = 0.1
    bool inputs:normalize = 1
    double3 xformOp:translate = (0, 1, 0)
    uniform token[] xformOpOrder = ["xformOp:translate"]
}
"""
    E = _irradiance(write_usda, light)
    x, z = _plane_points()
    d2 = x ** 2 + z ** 2 + 1.0
    expected = _pixel_mean(6 / 4 * 1.0 / np.sqrt(d2) / d2)
    visible = (x ** 2 + z ** 2 > 0.2 ** 2).all(axis=-1)  # the bulb hides the plane right below it
    assert abs(E[visible].mean() / expected[visible].mean() - 1) < 0.01
    assert np.abs(E[visible] / expected[visible] - 1).max() < 0.03


def test_distant_light(write_usda):
    """A normalized DistantLight's intensity is the illuminance of a surface facing it."""
    light = """
def DistantLight "sun"
{
    float inputs:intensity = 2.5
    color3f inputs:color = (1, 1, 1)
    bool inputs:normalize = 1
    float inputs:angle = 0
    float xformOp:rotateX = -60
    uniform token[] xformOpOrder = ["xformOp:rotateX"]
}
"""
    E = _irradiance(write_usda, light)
    # rotateX(-60) turns the light's -Z into (0, -sin 60, -cos 60): 30 degrees from the zenith.
    direction = np.array([0.0, -math.sin(math.radians(60)), -math.cos(math.radians(60))])
    cos_theta = -direction[1]
    assert np.allclose(E, 2.5 * cos_theta, rtol=1e-4)  # exact: a delta light, a constant on the plane


def _rect_corner(a, b, c):
    """Irradiance / L below a corner of an a x b rectangle at height c, odd in a and in b."""
    sa, sb = np.sign(a), np.sign(b)
    a, b = np.abs(a) / c, np.abs(b) / c
    qa, qb = np.sqrt(1 + a * a), np.sqrt(1 + b * b)
    return sa * sb * 0.5 * (a / qa * np.arctan(b / qa) + b / qb * np.arctan(a / qb))


def test_normalized_rect_light(write_usda):
    """A RectLight of radiance I / (w h) facing down at height c: the parallel-rectangle form factor."""
    w, h, c, intensity = 0.6, 0.4, 1.0, 3.0
    light = f"""
def RectLight "panel"
{{
    float inputs:width = {w}
    float inputs:height = {h}
    float inputs:intensity = {intensity}
    bool inputs:normalize = 1
    double3 xformOp:translate = (0, {c}, 0)
    float xformOp:rotateX = -90
    uniform token[] xformOpOrder = ["xformOp:translate", "xformOp:rotateX"]
}}
"""
    E = _irradiance(write_usda, light)
    x, z = _plane_points()
    L = intensity / (w * h)
    x0, x1, z0, z1 = -w / 2 - x, w / 2 - x, -h / 2 - z, h / 2 - z
    expected = _pixel_mean(L * (_rect_corner(x1, z1, c) - _rect_corner(x0, z1, c) - _rect_corner(x1, z0, c)
                                + _rect_corner(x0, z0, c)))
    outside = ((np.abs(x) > w / 2 + 0.05) | (np.abs(z) > h / 2 + 0.05)).all(axis=-1)  # the panel hides the rest
    assert abs(E[outside].mean() / expected[outside].mean() - 1) < 0.01
    near = outside & (np.hypot(x, z) < 1.0).all(axis=-1)
    assert np.abs(E[near] / expected[near] - 1).max() < 0.05  # per pixel: 64 x 64 stratified samples


@pytest.mark.parametrize("attr", ["inputs:intensity", "intensity"])
def test_legacy_light_attribute_names(write_usda, attr):
    light = f"""
def SphereLight "lamp"
{{
    float {attr} = 8
    bool normalize = 1
    bool treatAsPoint = 1
    double3 xformOp:translate = (0, 2, 0)
    uniform token[] xformOpOrder = ["xformOp:translate"]
}}
"""
    d = usd.scene_dict(write_usda("legacy.usda", PLANE + light))
    assert d["lamp"]["type"] == "point"
    assert np.allclose(d["lamp"]["intensity"]["value"], [2.0, 2.0, 2.0])
