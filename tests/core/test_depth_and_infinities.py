"""``max_depth`` as documented (against ``path``, -1 unlimited) and no NaN from infinite emitters."""

from __future__ import annotations

import mitsuba as mi
import numpy as np
import pytest

from whitted_plugin import reference

from .reference_scenes import render_rgb

T = mi.ScalarTransform4f


def mirror_scene(integrator: dict, *, ball: bool, panel: bool, wrap: bool = False) -> mi.Scene:
    """A mirror wall facing the camera; a diffuse ball before it under a point light; an emitting panel
    that the camera sees only in the mirror (it sits behind the camera, facing the mirror)."""
    d = {
        "type": "scene", "integrator": integrator,
        "sensor": {"type": "perspective", "fov": 50, "to_world": T().look_at(origin=[0, 1, -3], target=[0, 1, 0],
                                                                             up=[0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": 24, "height": 24, "rfilter": {"type": "box"},
                            "pixel_format": "rgb"},
                   "sampler": {"type": "independent", "sample_count": 1}},
        "mirror": {"type": "rectangle", "to_world": T().translate([0, 1, 2]).rotate([0, 1, 0], 180).scale(3),
                   "bsdf": {"type": "conductor"}},
        "point": {"type": "point", "position": [0, 3, -1], "intensity": 5.0},
    }
    if ball:
        d["ball"] = {"type": "sphere", "center": [0.6, 0.6, 0.5], "radius": 0.4, "bsdf": {"type": "diffuse"}}
    if panel:
        d["panel"] = {"type": "rectangle", "to_world": T().translate([0, 1, -4]).scale(1.5),
                      "emitter": {"type": "area", "radiance": 2.0}}
    return mi.load_dict(reference.whittedize(d) if wrap else d)


def mean(integrator: dict, spp: int = 64, **scene) -> float:
    wrap = integrator["type"] == "path"
    return float(render_rgb(mirror_scene(integrator, wrap=wrap, **scene), spp=spp).mean())


def whitted(d: int) -> dict:
    return {"type": "whitted", "max_depth": d}


def path(d: int) -> dict:
    return {"type": "path", "max_depth": d, "rr_depth": 100}


def test_max_depth_d_is_path_with_d_plus_1_less_emitters_seen_past_the_last_hit():
    # No emitter is seen along the mirror ray of a last hit: equal.
    lit_ball = {"ball": True, "panel": False}
    assert mean(whitted(1), **lit_ball) == pytest.approx(mean(path(2), **lit_ball), rel=0.01)
    # The panel is seen only along the mirror ray of the first hit: path 2 shows it, whitted 1 does not
    # trace that ray, and whitted 2 does.
    panel = {"ball": False, "panel": True}
    w1, w2 = mean(whitted(1), **panel), mean(whitted(2), **panel)
    p2, p3 = mean(path(2), **panel), mean(path(3), **panel)
    print(f"panel in the mirror: whitted D=1 {w1:.5f}, path 2 {p2:.5f}; whitted D=2 {w2:.5f}, path 3 {p3:.5f}")
    assert w1 == 0.0 and p2 > 0.05
    assert w2 == pytest.approx(p2, rel=0.01) and w2 == pytest.approx(p3, rel=0.01)


def test_unlimited_depth_ends_between_parallel_mirrors_and_equals_a_deep_finite_tree():
    # A box filter: a splatting filter's atomic adds vary in the last bits under load (measured: the same
    # scene rendered twice differed in 2 of 60 pairs with the default gaussian while other processes ran).
    mirrors = {"type": "scene",
               "sensor": {"type": "perspective", "fov": 30, "to_world": T().look_at(origin=[0, 0, 0], target=[0, 0, 1],
                                                                                    up=[0, 1, 0]),
                          "film": {"type": "hdrfilm", "width": 8, "height": 8, "pixel_format": "rgb",
                                   "rfilter": {"type": "box"}}},
               "front": {"type": "rectangle", "to_world": T().translate([0, 0, 1]).rotate([0, 1, 0], 180).scale(5),
                         "bsdf": {"type": "conductor", "specular_reflectance": 0.5}},
               "back": {"type": "rectangle", "to_world": T().translate([0, 0, -1]).scale(5),
                        "bsdf": {"type": "conductor", "specular_reflectance": 0.5}},
               "light": {"type": "constant", "radiance": 1.0}}
    unlimited = mi.load_dict({**mirrors, "integrator": {"type": "whitted", "max_depth": -1}})
    img = render_rgb(unlimited, spp=1)
    deep = render_rgb(mi.load_dict({**mirrors, "integrator": {"type": "whitted", "max_depth": 1024}}), spp=1)
    assert np.isfinite(img).all()
    np.testing.assert_array_equal(img, deep)
    with pytest.raises(RuntimeError, match="'max_depth' must be >= 1 or -1, got 0"):
        mi.load_dict({"type": "whitted", "max_depth": 0})


@pytest.mark.parametrize("shadows", ["opaque", "transmissive"])
def test_an_infinite_emitter_gives_no_nan_in_its_shadow(shadows):
    scene = mi.load_dict({
        "type": "scene", "integrator": {"type": "whitted", "shadows": shadows},
        "sensor": {"type": "orthographic", "to_world": T().look_at(origin=[0, 3, 0], target=[0, 0, 0], up=[0, 0, 1]),
                   # A box filter: a splatting filter spreads inf into neighbours as inf x 0 for path too.
                   "film": {"type": "hdrfilm", "width": 16, "height": 16, "pixel_format": "rgb",
                            "rfilter": {"type": "box"}}},
        "floor": {"type": "rectangle", "to_world": T().rotate([1, 0, 0], -90).scale(2), "bsdf": {"type": "diffuse"}},
        "blocker": {"type": "sphere", "center": [0, 1, 0], "radius": 0.5, "bsdf": {"type": "diffuse"}},
        "point": {"type": "point", "position": [0, 2, 0], "intensity": float("inf")},
    })
    img = render_rgb(scene, spp=1)
    # (Before the fix: 603 NaN values of 768, inf x an unlit shadow ray's 0.)
    assert not np.isnan(img).any(), f"{np.isnan(img).sum()} NaN values"
    assert np.isinf(img).any()  # the lit part is infinite, as path renders it
