"""Composite BSDFs around delta lobes (mask, blendbsdf, twosided, normalmap), expanded exactly into the
ray tree, against Mitsuba's ``path`` computing Whitted's transport (:mod:`whitted_plugin.reference`).

Before the expansion (issue 10), measured against the same reference: mask(opacity 1, conductor) 0.12x,
mask(0.5, dielectric) 1.44x, mask(0.5, plastic) 1.19x, blendbsdf with a mirror or glass component
0.29x to 1.77x, and a mask under transmissive shadows amplified light 1.69x.
"""

from __future__ import annotations

import mitsuba as mi
import numpy as np
import pytest

from whitted_plugin import reference

from .reference_scenes import moment_render, render_rgb, sidak_z_test, to_xyz

T = mi.ScalarTransform4f
DIFFUSE = {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.2, 0.5, 0.8]}}
CONDUCTOR = {"type": "conductor"}
GLASS = {"type": "dielectric", "int_ior": 1.5}

CASES = {
    "mask_opaque_conductor": {"type": "mask", "opacity": 1.0, "bsdf": CONDUCTOR},
    "mask_half_dielectric": {"type": "mask", "opacity": 0.5, "bsdf": GLASS},
    "mask_half_plastic": {"type": "mask", "opacity": 0.5, "bsdf": {"type": "plastic"}},
    "mask_textured_conductor": {"type": "mask", "bsdf": CONDUCTOR,
                                "opacity": {"type": "checkerboard", "color0": 0.2, "color1": 0.9,
                                            "to_uv": T().scale(4)}},
    "blend_conductor_diffuse": {"type": "blendbsdf", "weight": 0.3, "bsdf_0": CONDUCTOR, "bsdf_1": DIFFUSE},
    "blend_diffuse_dielectric": {"type": "blendbsdf", "weight": 0.6, "bsdf_0": DIFFUSE, "bsdf_1": GLASS},
    "blend_of_mask": {"type": "blendbsdf", "weight": 0.5, "bsdf_0": DIFFUSE,
                      "bsdf_1": {"type": "mask", "opacity": 0.7, "bsdf": CONDUCTOR}},
    "twosided_blend_conductor": {"type": "twosided", "bsdf": {"type": "blendbsdf", "weight": 0.4,
                                                              "bsdf_0": CONDUCTOR, "bsdf_1": DIFFUSE}},
    "mask_of_blend": {"type": "mask", "opacity": 0.8,
                      "bsdf": {"type": "blendbsdf", "weight": 0.5, "bsdf_0": GLASS, "bsdf_1": CONDUCTOR}},
    "normalmap_dielectric": {"type": "normalmap", "bsdf": GLASS,
                             "normalmap": {"type": "bitmap", "raw": True,
                                           "bitmap": mi.Bitmap(np.full((4, 4, 3), [0.6, 0.5, 0.9], np.float32))}},
}


def scene(integrator: dict, bsdf: dict, *, reference_bsdfs: bool, res: int = 32) -> mi.Scene:
    """A sphere of ``bsdf`` over a checkered floor, before a coloured wall, lit by a point and a sun."""
    floor = {"type": "diffuse", "reflectance": {"type": "checkerboard",
                                                "color0": {"type": "rgb", "value": [0.8, 0.2, 0.1]},
                                                "color1": {"type": "rgb", "value": [0.8, 0.8, 0.2]},
                                                "to_uv": T().scale(6)}}
    wall = {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.3, 0.7, 0.3]}}
    d = {
        "type": "scene", "integrator": integrator,
        "sensor": {"type": "perspective", "fov": 45,
                   "to_world": T().look_at(origin=[0, 1.5, -4.5], target=[0, 0.7, 0], up=[0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": res, "height": res, "rfilter": {"type": "box"},
                            "pixel_format": "rgb"}},
        "floor": {"type": "rectangle", "to_world": T().rotate([1, 0, 0], -90).scale(4), "bsdf": floor},
        "wall": {"type": "rectangle", "to_world": T().translate([0, 2, 3]).rotate([0, 1, 0], 180).scale(4),
                 "bsdf": wall},
        "ball": {"type": "sphere", "center": [0, 0.9, 0], "radius": 0.9, "bsdf": bsdf},
        "point": {"type": "point", "position": [1.5, 3.5, -1.5], "intensity": 12.0},
        "sun": {"type": "directional", "direction": [-0.4, -1, 0.5], "irradiance": 0.7},
    }
    return mi.load_dict(reference.whittedize(d) if reference_bsdfs else d)


@pytest.mark.parametrize("name", list(CASES))
def test_composite_matches_path_with_whitted_transport(name):
    D, spp = 5, 256
    bsdf = CASES[name]
    ours = to_xyz(render_rgb(scene({"type": "whitted", "max_depth": D}, bsdf, reference_bsdfs=False), spp=spp))
    path = {"type": "path", "max_depth": D + 1, "rr_depth": 100}
    mean, var = moment_render(scene(path, bsdf, reference_bsdfs=True), path, spp=spp)
    ratio = ours.mean() / mean.mean()
    print(f"{name}: whitted / path-with-Whitted-transport = {ratio:.4f}")
    assert abs(ratio - 1) < 0.01, f"{name}: mean ratio {ratio:.4f}"
    passed, p, n, _ = sidak_z_test(mean, var, ours, spp)
    assert passed, f"{name}: per-pixel Z-test failed, Sidak-corrected p = {p:.3g} over {n} pixel-channels"


SENSOR = {"type": "orthographic", "to_world": T().look_at(origin=[0, 1.5, 0], target=[0, 0, 0], up=[0, 0, 1]),
          "film": {"type": "hdrfilm", "width": 8, "height": 8, "rfilter": {"type": "box"}, "pixel_format": "rgb"}}
FLOOR = {"type": "rectangle", "to_world": T().rotate([1, 0, 0], -90).scale(4), "bsdf": {"type": "diffuse"}}


def test_transmissive_shadows_through_a_mask_have_its_weight():
    """A half-opaque mask around glass lets (1 - opacity) + opacity * (glass transmittance) through a shadow ray."""
    def shadow_scene(bsdf):
        return mi.load_dict({
            "type": "scene", "integrator": {"type": "whitted", "shadows": "transmissive"},
            "sensor": SENSOR,
            "floor": FLOOR,
            # A glass sheet between the sun and the floor, above the camera: it only casts the shadow.
            "slab": {"type": "rectangle", "to_world": T().translate([0, 2, 0]).rotate([1, 0, 0], 90).scale(10),
                     "bsdf": bsdf},
            "sun": {"type": "directional", "direction": [0, -1, 0], "irradiance": 1.0},
        })

    open_floor = mi.load_dict({"type": "scene", "integrator": {"type": "whitted"}, "sensor": SENSOR, "floor": FLOOR,
                               "sun": {"type": "directional", "direction": [0, -1, 0], "irradiance": 1.0}})
    lit = render_rgb(open_floor, spp=1).mean()
    glass = render_rgb(shadow_scene(GLASS), spp=1).mean() / lit
    masked = render_rgb(shadow_scene({"type": "mask", "opacity": 0.5, "bsdf": GLASS}), spp=1).mean() / lit
    print(f"shadow transmittance: glass {glass:.4f}, mask(0.5, glass) {masked:.4f}")
    assert glass == pytest.approx(0.96, rel=1e-4)  # one crossing at normal incidence: 1 - F, F = (0.5/2.5)^2
    assert masked == pytest.approx(0.5 + 0.5 * glass, rel=1e-4)
