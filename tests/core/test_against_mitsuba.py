"""``whitted`` against Mitsuba's own integrators: ``direct`` on diffuse scenes, ``path`` on Whitted transport."""

from __future__ import annotations

import mitsuba as mi
import numpy as np
import pytest

from .reference_scenes import glass_mirror_scene, moment_render, render_rgb, sidak_z_test, to_xyz

CENTRES = {"type": "stratified", "sample_count": 1, "jitter": False}  # one sample at each pixel centre


LIGHTS = {
    "point": {"type": "point", "position": [1, 3, -1], "intensity": 10.0},
    "sun": {"type": "directional", "direction": [-0.5, -1, 0.3], "irradiance": 0.8},
    "spot": {"type": "spot", "to_world": mi.ScalarTransform4f().look_at(origin=[-2, 3, -2], target=[0, 0, 0],
                                                                         up=[0, 1, 0]),
             "intensity": 20.0, "cutoff_angle": 25.0},
}


def diffuse_scene(integrator: dict, sampler: dict | None = None, lights=tuple(LIGHTS)) -> mi.Scene:
    return mi.load_dict({
        "type": "scene",
        "integrator": integrator,
        "sensor": {"type": "perspective", "fov": 50,
                   "to_world": mi.ScalarTransform4f().look_at(origin=[0, 2, -4], target=[0, 0.5, 0], up=[0, 1, 0]),
                   "sampler": sampler or {"type": "independent"},
                   "film": {"type": "hdrfilm", "width": 40, "height": 32, "rfilter": {"type": "box"},
                            "pixel_format": "rgb"}},
        "floor": {"type": "rectangle", "to_world": mi.ScalarTransform4f().rotate([1, 0, 0], -90).scale(3),
                  "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.7, 0.6, 0.5]}}},
        "ball": {"type": "sphere", "center": [0.3, 0.7, 0.2], "radius": 0.7,
                 "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.2, 0.5, 0.8]}}},
        "cube": {"type": "cube", "to_world": mi.ScalarTransform4f().translate([-1.2, 0.4, 0.5]).scale(0.4),
                 "bsdf": {"type": "diffuse"}},
        **{name: LIGHTS[name] for name in lights},
    })


@pytest.mark.parametrize("light", list(LIGHTS))
def test_whitted_equals_direct_on_a_diffuse_scene_lit_by_one_delta_light(light):
    # With one delta light, `direct` is deterministic: its light choice has probability one.
    ours = render_rgb(diffuse_scene({"type": "whitted"}, CENTRES, [light]), spp=1)
    ref = render_rgb(diffuse_scene({"type": "direct"}, CENTRES, [light]), spp=1)
    assert ref.mean() > 0.01
    np.testing.assert_allclose(ours, ref, rtol=2e-5, atol=1e-6)


def test_whitted_sums_every_light_where_direct_picks_one_at_random():
    ours = render_rgb(diffuse_scene({"type": "whitted"}, CENTRES), spp=1)
    each = sum(render_rgb(diffuse_scene({"type": "direct"}, CENTRES, [light]), spp=1) for light in LIGHTS)
    np.testing.assert_allclose(ours, each, rtol=2e-5, atol=1e-6)


def test_whitted_matches_path_with_whitted_transport_on_glass_and_mirror():
    """Same pixel positions (same seed and sampler, one pass), so the only noise left is path's light transport."""
    D, spp = 6, 2048
    whitted = {"type": "whitted", "max_depth": D, "memory_budget": 4096.0}
    ours = to_xyz(render_rgb(glass_mirror_scene(whitted, wrap_floor=False), spp=spp))
    path = {"type": "path", "max_depth": D + 1, "rr_depth": 100}
    mean, var = moment_render(glass_mirror_scene(path, wrap_floor=True), path, spp=spp)
    rel_mean = abs(ours.mean() - mean.mean()) / mean.mean()
    assert rel_mean < 5e-3, f"mean differs by {rel_mean:.3%}"
    passed, p, n, unresolved = sidak_z_test(mean, var, ours, spp)
    assert n > 0.5 * mean.size
    assert passed, f"per-pixel Z-test failed: Sidak-corrected p = {p:.3g} over {n} pixel-channels"
    # Where path saw (almost) nothing, the difference must stay tiny next to the image.
    residue = np.abs(ours - mean)[unresolved].max()
    assert residue < 1e-2 * mean.mean(), f"unresolved pixels differ by up to {residue:.3g}"


def test_plain_path_is_brighter_than_whitted_by_the_interreflection_whitted_omits():
    D, spp = 6, 256
    ours = render_rgb(glass_mirror_scene({"type": "whitted", "max_depth": D}, wrap_floor=False), spp=spp)
    plain = render_rgb(glass_mirror_scene({"type": "path", "max_depth": D + 1, "rr_depth": 100}, wrap_floor=False),
                       spp=spp)
    diff = (plain.mean() - ours.mean()) / ours.mean()
    print(f"plain path is {diff:.2%} brighter than whitted on the glass-mirror scene")
    assert 0 < diff < 0.2
