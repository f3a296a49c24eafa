"""The ``whitted:*`` integrator settings on ``/Render/settings`` (and in customLayerData) reach the integrator."""

from __future__ import annotations

import mitsuba as mi
import numpy as np
import pytest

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
    scene = usd.load_scene(t.spec)
    config = scene.integrator().config
    assert (config.aa, config.aa_grid, config.aa_max_level, config.max_depth) == ("adaptive", 4, 3, 3)
    assert np.allclose(config.aa_threshold, [0.1, 0.15, 0.2])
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
    assert np.allclose(usd.load_scene(t.spec).integrator().config.aa_threshold, [0.3, 0.3, 0.3])


def test_every_setting_of_the_schema_is_read(write_usda):
    """The reader takes its list from whitted_plugin.settings: memory_budget and aovs too."""
    path = write_usda("all.usda", SCENE % """
        float whitted:memory_budget = 512
        string whitted:aovs = "depth"
        int whitted:spp = 2""")
    spec = usd.read(path)
    assert spec.integrator == {"memory_budget": 512.0, "aovs": ("depth",)} and spec.spp == 2
    d = usd.scene_dict(spec)
    assert d["integrator"]["memory_budget"] == 512.0 and d["integrator"]["aovs"] == "depth"
    assert d["sensor"]["sampler"]["sample_count"] == 2
    assert mi.load_dict(d).integrator().config.memory_budget == 512.0


def test_layer_data_settings(write_usda):
    path = write_usda("layer.usda", 'def Sphere "ball" {}\n',
                      header='    customLayerData = { dictionary whitted = { int max_depth = 2\n'
                             '        string shading = "classic" } }\n')
    assert usd.read(path).integrator == {"max_depth": 2, "shading": "classic"}


@pytest.mark.parametrize("attr,where,name", [
    ("int whitted:max_depth = 0", "/Render/settings", "'max_depth'"),
    ('string whitted:shading = "phong"', "/Render/settings", "'shading'"),
    ("int whitted:spp = 0", "/Render/settings", "'spp'"),
])
def test_bad_settings_name_the_file_and_the_prim(write_usda, attr, where, name):
    path = write_usda("bad.usda", SCENE % f"        {attr}")
    with pytest.raises(usd.UsdSceneError) as e:
        usd.read(path)
    text = str(e.value)
    assert str(path) in text and f"prim {where}" in text and name in text and "\n" not in text, text


def test_bad_layer_data_setting(write_usda):
    path = write_usda("bad_layer.usda", 'def Sphere "ball" {}\n',
                      header="    customLayerData = { dictionary whitted = { double min_weight = -1 } }\n")
    with pytest.raises(usd.UsdSceneError, match=r"customLayerData whitted: 'min_weight' must be >= 0"):
        usd.read(path)
