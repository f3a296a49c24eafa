"""Direct calls over a scene's few BSDFs (:mod:`whitted_plugin.integrators.direct_calls`) give the
image that Dr.Jit's virtual calls give, in classic and physical shading and with Mitsuba's composite
BSDFs."""

from __future__ import annotations

from pathlib import Path

import mitsuba as mi
import numpy as np
import pytest

from whitted_plugin.bench.common import classic_scene
from whitted_plugin.integrators import direct_calls
from whitted_plugin.scene_io import LoadOptions, load_scene

SCENES = Path(__file__).resolve().parents[2] / "usd_scenes"


def glass_sphere() -> mi.Scene:
    return load_scene(SCENES / "analytic_glass_sphere.usda", LoadOptions(resolution=(32, 24)))


def composites() -> mi.Scene:
    """Three of Mitsuba's composite BSDFs (a blend, a cut-out over glass, a two-sided metal), one light."""
    look = mi.ScalarTransform4f().look_at(origin=[0, 1.2, -4], target=[0, 0.5, 0], up=[0, 1, 0])
    return mi.load_dict({
        "type": "scene", "integrator": {"type": "whitted", "max_depth": 5},
        "sensor": {"type": "perspective", "fov": 45, "to_world": look,
                   "film": {"type": "hdrfilm", "width": 24, "height": 24, "rfilter": {"type": "box"}}},
        "floor": {"type": "rectangle", "to_world": mi.ScalarTransform4f().rotate([1, 0, 0], -90).scale(3),
                  "bsdf": {"type": "blendbsdf", "weight": 0.3, "a": {"type": "diffuse"}, "b": {"type": "conductor"}}},
        "veil": {"type": "sphere", "center": [-0.6, 0.6, 0], "radius": 0.6,
                 "bsdf": {"type": "mask", "opacity": 0.6, "material": {"type": "dielectric"}}},
        "metal": {"type": "sphere", "center": [0.7, 0.5, 0.6], "radius": 0.5,
                  "bsdf": {"type": "twosided", "material": {"type": "conductor", "material": "Au"}}},
        "light": {"type": "point", "position": [1, 3, -1], "intensity": 15.0},
    })


@pytest.mark.parametrize("make", [lambda: classic_scene((32, 32)), glass_sphere, composites],
                         ids=["classic", "physical", "composites"])
def test_direct_calls_render_the_virtual_calls_image(make, monkeypatch):
    direct = make()
    assert 1 < len(direct.integrator().scene_lobes(direct).bsdfs) <= direct_calls.MAX_DIRECT
    a = np.array(mi.render(direct, spp=2, seed=4))
    monkeypatch.setattr(direct_calls, "MAX_DIRECT", 0)
    virtual = make()  # a scene of its own: its recordings are made anew
    b = np.array(mi.render(virtual, spp=2, seed=4))
    assert a.max() > 0.1
    np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6)
