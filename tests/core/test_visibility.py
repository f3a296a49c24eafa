"""Per-ray visibility flags (``hide_camera``, ``hide_reflection``, ``hide_transmission``, ``hide_shadow``,
``holdout``) against Mitsuba's own integrators on scenes where they are deterministic (one sample at
each pixel centre, one point light)."""

from __future__ import annotations

import mitsuba as mi
import numpy as np
import pytest

CENTRES = {"type": "stratified", "sample_count": 1, "jitter": False}  # one sample at each pixel centre
RED = {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.8, 0.2, 0.2]}}


def ball_scene(integrator: dict, *, floor: dict | None = None, ball: dict | None = RED, glass: bool = False,
               extra: dict | None = None):
    """A ball over a floor (diffuse unless given), lit by a point light; ``ball=None`` leaves it out;
    ``glass`` puts a glass sphere between the camera and the ball; ``extra``: more scene entries."""
    scene = {
        "type": "scene",
        "integrator": integrator,
        "sensor": {"type": "perspective", "fov": 40,
                   "to_world": mi.ScalarTransform4f().look_at(origin=[0, 2.5, 6], target=[0, 0.6, 0], up=[0, 1, 0]),
                   "sampler": CENTRES,
                   "film": {"type": "hdrfilm", "width": 40, "height": 30, "rfilter": {"type": "box"},
                            "pixel_format": "rgba"}},
        "light": {"type": "point", "position": [1.5, 5, 3], "intensity": 40.0},
    }
    if floor is not False:
        scene["floor"] = {"type": "rectangle", "to_world": mi.ScalarTransform4f().rotate([1, 0, 0], -90).scale(5),
                          "bsdf": floor or {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.6] * 3}}}
    if ball is not None:
        scene["ball"] = {"type": "sphere", "center": [0, 0.8, 0], "radius": 0.8, "bsdf": ball}
    if glass:
        scene["glass"] = {"type": "sphere", "center": [0.2, 1.0, 2.5], "radius": 0.6,
                          "bsdf": {"type": "dielectric", "int_ior": 1.5}}
    return mi.load_dict({**scene, **(extra or {})})


def render(scene: mi.Scene) -> np.ndarray:
    return np.array(mi.render(scene, spp=1))


def seen(scene_kwargs: dict, shape: str) -> np.ndarray:
    """Where the camera's first hit is ``shape``: the depth of Mitsuba's ``aov`` integrator (an
    independent reference), compared with the same scene without that shape."""
    aov = {"type": "aov", "aovs": "d:depth"}
    full = render(ball_scene(aov, **scene_kwargs))[..., 0]
    kwargs = dict(scene_kwargs, **({"ball": None} if shape == "ball" else {"glass": False}))
    without = render(ball_scene(aov, **kwargs))[..., 0]
    return full != without


def test_a_camera_hidden_shape_casts_its_shadow_as_a_null_surface_does_in_path():
    # Mitsuba's path passes through a null BSDF, while its shadow test (ray_test) still stops there.
    ours = render(ball_scene({"type": "whitted", "hide_camera": "ball"}))
    ref = render(ball_scene({"type": "path", "max_depth": 4}, ball={"type": "null"}))  # 2 null crossings
    noball = render(ball_scene({"type": "direct"}, ball=None))
    assert np.abs(ref - noball)[..., 0].max() > 0.05  # the shadow is in view
    np.testing.assert_allclose(ours[..., :3], ref[..., :3], rtol=2e-5, atol=1e-6)
    np.testing.assert_array_equal(ours[..., 3], ref[..., 3])


@pytest.mark.parametrize("shadows", ["opaque", "transmissive"])
def test_a_shadow_hidden_shape_is_seen_and_casts_no_shadow(shadows):
    ours = render(ball_scene({"type": "whitted", "hide_shadow": "ball", "shadows": shadows}))
    full = render(ball_scene({"type": "direct"}))
    noball = render(ball_scene({"type": "direct"}, ball=None))
    ball = seen({}, "ball")
    assert ball.sum() > 20 and np.abs(full - noball)[~ball][:, 0].max() > 0.05  # ball and shadow in view
    ref = np.where(ball[..., None], full, noball)
    np.testing.assert_allclose(ours, ref, rtol=2e-5, atol=1e-6)


def test_a_reflection_hidden_shape_is_seen_by_the_camera_but_not_in_a_mirror():
    mirror = {"type": "conductor"}
    ours = render(ball_scene({"type": "whitted", "hide_reflection": "ball"}, floor=mirror))
    full = render(ball_scene({"type": "path", "max_depth": 3}, floor=mirror))
    noball = render(ball_scene({"type": "path", "max_depth": 3}, floor=mirror, ball=None))
    ball = seen({"floor": mirror}, "ball")
    assert np.abs(full - noball)[~ball][:, 0].max() > 0.05  # the reflection is in view
    ref = np.where(ball[..., None], full, noball)
    np.testing.assert_allclose(ours, ref, rtol=2e-5, atol=1e-6)


def test_a_transmission_hidden_shape_vanishes_behind_glass_only():
    # No floor: behind the glass there is only the ball, so with the ball hidden from refracted rays the
    # glass shows nothing (path's dielectric has no light to find there either); the rest is direct's image.
    kw = {"floor": False, "glass": True}
    ours = render(ball_scene({"type": "whitted", "hide_transmission": "ball"}, **kw))
    full = render(ball_scene({"type": "whitted"}, **kw))
    glass = seen(kw, "glass")
    assert full[glass][:, 0].max() > 0.05  # the ball is seen through the glass without the flag
    np.testing.assert_array_equal(ours[glass][:, :3], 0.0)
    direct = render(ball_scene({"type": "direct"}, **kw))
    np.testing.assert_allclose(ours[~glass], direct[~glass], rtol=2e-5, atol=1e-6)


def test_a_holdout_is_a_black_hole_with_alpha_0_and_still_casts_its_shadow():
    ours = render(ball_scene({"type": "whitted", "holdout": "ball"}))
    full = render(ball_scene({"type": "direct"}))
    ball = seen({}, "ball")
    np.testing.assert_array_equal(ours[ball], 0.0)
    np.testing.assert_allclose(ours[~ball], full[~ball], rtol=2e-5, atol=1e-6)


def test_a_holdout_seen_in_a_mirror_renders_with_its_material_as_in_cycles():
    mirror = {"type": "conductor"}
    ours = render(ball_scene({"type": "whitted", "holdout": "ball"}, floor=mirror))
    full = render(ball_scene({"type": "path", "max_depth": 3}, floor=mirror))
    ball = seen({"floor": mirror}, "ball")
    np.testing.assert_array_equal(ours[ball], 0.0)
    assert full[~ball][:, 0].max() > 0.05  # the ball's reflection is in view
    np.testing.assert_allclose(ours[~ball], full[~ball], rtol=2e-5, atol=1e-6)


def test_without_flags_the_ray_tree_has_no_kinds_and_the_image_is_unchanged(caplog):
    plain = render(ball_scene({"type": "whitted"}, glass=True))
    named = render(ball_scene({"type": "whitted", "hide_camera": "nothing_by_this_id"}, glass=True))
    np.testing.assert_array_equal(plain, named)
    assert "hide_camera 'nothing_by_this_id'" in caplog.text



def test_a_holdout_behind_a_cut_out_keeps_the_cut_out_opacity_as_alpha_as_in_cycles():
    # A mask of opacity 0.4 half over the held-out ball: Cycles' alpha there is 1 - (1 - 0.4) (the share
    # of the sample the cut-out lets through to the hole adds to its transparency); the first hit alone
    # gave 1. The hole adds no light, so the colour is the cut-out's over a black ball.
    opacity = 0.4
    veil = {"veil": {"type": "rectangle", "to_world": mi.ScalarTransform4f().translate([0.8, 0.8, 2.0]).scale(0.7),
                     "bsdf": {"type": "mask", "opacity": opacity, "material": RED}}}
    ours = render(ball_scene({"type": "whitted", "holdout": "ball"}, extra=veil))
    black = render(ball_scene({"type": "whitted"}, ball={"type": "diffuse", "reflectance": 0.0}, extra=veil))
    aov = {"type": "aov", "aovs": "d:depth"}
    no_veil = render(ball_scene(aov))[..., 0]
    only_veil = render(ball_scene(aov, ball=None, extra=veil))[..., 0]
    floor_only = render(ball_scene(aov, ball=None))[..., 0]
    ball = no_veil != floor_only  # the camera sees the ball there without the veil
    veiled = only_veil != floor_only  # the veil is in front there
    assert (ball & veiled).sum() > 20 and (ball & ~veiled).sum() > 20 and (veiled & ~ball).sum() > 20
    np.testing.assert_allclose(ours[ball & veiled][:, 3], opacity, rtol=1e-6)
    np.testing.assert_array_equal(ours[ball & ~veiled][:, 3], 0.0)
    np.testing.assert_array_equal(ours[~ball & (floor_only > 0)][:, 3], 1.0)  # over the floor: opaque
    np.testing.assert_allclose(ours[..., :3], black[..., :3], rtol=2e-5, atol=1e-6)


def test_an_index_matched_transmission_over_a_holdout_is_a_cut_out_for_alpha():
    # Blender's Alpha is written as whitted_bsdf transmission with eta 1 (k_t = 1 - alpha): the ray goes
    # on straight, keeps the camera kind (Cycles' transparent bounce) and so meets the holdout as a hole.
    alpha = 0.4
    veil = {"veil": {"type": "rectangle", "to_world": mi.ScalarTransform4f().translate([0.8, 0.8, 2.0]).scale(0.7),
                     "bsdf": {"type": "whitted_bsdf", "diffuse_reflectance": {"type": "rgb", "value": [0.3, 0.1, 0.1]},
                              "transmittance": 1 - alpha, "eta": 1.0}}}
    ours = render(ball_scene({"type": "whitted", "holdout": "ball"}, extra=veil))
    black = render(ball_scene({"type": "whitted"}, ball={"type": "diffuse", "reflectance": 0.0}, extra=veil))
    aov = {"type": "aov", "aovs": "d:depth"}
    floor_only = render(ball_scene(aov, ball=None))[..., 0]
    ball = render(ball_scene(aov))[..., 0] != floor_only
    veiled = render(ball_scene(aov, ball=None, extra=veil))[..., 0] != floor_only
    assert (ball & veiled).sum() > 20
    np.testing.assert_allclose(ours[ball & veiled][:, 3], alpha, rtol=1e-6)
    np.testing.assert_allclose(ours[..., :3], black[..., :3], rtol=2e-5, atol=1e-6)
