"""The ``whitted:*`` integrator settings on ``/Render/settings`` (and in customLayerData) reach the integrator."""

from __future__ import annotations

import mitsuba as mi
import numpy as np

from whitted_plugin import usd

SCENE = """
def Sphere "ball" {
    double radius = 1
}
def Camera "cam" {
    double3 xformOp:translate = (0, 0, 5)
    uniform token[] xformOpOrder = ["xformOp:translate"]
}
def "Render" {
    def RenderSettings "settings" {
        rel camera = </cam>
        int2 resolution = (16, 12)
%s
    }
}
"""


def test_antialiasing_settings_are_read(write_usda):
    path = write_usda("aa.usda", SCENE % """
        string whitted:aa = "adaptive"
        int whitted:aa_grid = 4
        color3f whitted:aa_threshold = (0.1, 0.15, 0.2)
        int whitted:aa_max_level = 3
        int whitted:max_depth = 3""")
    t = usd.translate(str(path))
    integ = t.scene["integrator"]
    assert integ["aa"] == "adaptive" and integ["aa_grid"] == 4 and integ["aa_max_level"] == 3
    assert np.allclose(integ["aa_threshold"]["value"], [0.1, 0.15, 0.2])
    scene = usd.build(t)
    aa = scene.integrator().aa
    assert (aa.mode, aa.grid, aa.max_level) == ("adaptive", 4, 3)
    assert np.allclose(aa.threshold, [0.1, 0.15, 0.2])
    image = mi.render(scene)
    assert np.isfinite(np.array(image)).all()


def test_scalar_threshold_and_caller_override(write_usda):
    path = write_usda("aa_scalar.usda", SCENE % """
        string whitted:aa = "grid"
        float whitted:aa_threshold = 0.3""")
    t = usd.translate(str(path), integrator={"type": "whitted", "aa": "jitter"})
    integ = t.scene["integrator"]
    assert integ["aa"] == "jitter"  # the caller's settings win over the stage's
    assert np.allclose(integ["aa_threshold"]["value"], [0.3, 0.3, 0.3])
    assert np.allclose(usd.build(t).integrator().aa.threshold, [0.3, 0.3, 0.3])
