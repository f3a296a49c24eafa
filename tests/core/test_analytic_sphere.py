"""An orthographic camera on a sphere under a directional light, against the closed forms.

The reference is computed here with numpy from the ray-sphere geometry alone: pixel centre ->
point on the unit sphere -> normal -> Lambert (physical) or the seed's formula (classic).
"""

from __future__ import annotations

import mitsuba as mi
import numpy as np
import pytest

RES = 64
HALF = 1.25  # the orthographic view covers [-HALF, HALF]^2
LIGHT_TRAVEL = np.array([-0.4, -0.5, 0.75])  # direction the light travels
E = 2.0  # irradiance of the directional light


def scene(bsdf: dict, integrator: dict) -> mi.Scene:
    return mi.load_dict({
        "type": "scene",
        "integrator": integrator,
        "sensor": {
            "type": "orthographic",
            "to_world": mi.ScalarTransform4f().look_at(origin=[0, 0, -5], target=[0, 0, 0], up=[0, 1, 0])
            @ mi.ScalarTransform4f().scale([HALF, HALF, 1]),
            "sampler": {"type": "stratified", "sample_count": 1, "jitter": False},
            "film": {"type": "hdrfilm", "width": RES, "height": RES, "rfilter": {"type": "box"},
                     "pixel_format": "rgb"},
        },
        "ball": {"type": "sphere", "center": [0, 0, 0], "radius": 1.0, "bsdf": bsdf},
        "sun": {"type": "directional", "direction": LIGHT_TRAVEL.tolist(), "irradiance": E},
    })


def geometry():
    """Normals at pixel centres, and the mask of pixels whose whole footprint is on the sphere."""
    c = (np.arange(RES) + 0.5) / RES
    # A look_at camera's +x points to the image's left (Mitsuba's convention), +y up.
    x = HALF * (1 - 2 * c)[None, :].repeat(RES, 0)
    y = HALF * (1 - 2 * c)[:, None].repeat(RES, 1)
    r2 = x**2 + y**2
    pixel_diag = 2 * HALF / RES * np.sqrt(2)
    interior = np.sqrt(r2) < 1 - pixel_diag
    z = -np.sqrt(np.clip(1 - r2, 0, None))  # the camera looks down +z from z = -5
    return np.stack([x, y, z], -1), interior


def render(s) -> np.ndarray:
    return np.array(mi.render(s, spp=1))[..., :3]


@pytest.mark.parametrize("bsdf", [{"type": "diffuse", "reflectance": 0.7},
                                  {"type": "whitted_bsdf", "diffuse_reflectance": 0.7,
                                   "specular_reflectance": 0.0}], ids=["diffuse", "whitted_bsdf"])
def test_physical_lambert_sphere_matches_rho_over_pi_e_cos(bsdf):
    image = render(scene(bsdf, {"type": "whitted"}))
    n, interior = geometry()
    l = -LIGHT_TRAVEL / np.linalg.norm(LIGHT_TRAVEL)
    expected = 0.7 / np.pi * E * np.clip(n @ l, 0, None)
    lit = interior & (expected > 0.02 * expected.max())
    assert lit.sum() > 1500
    rel = np.abs(image[lit, 0] - expected[lit]) / expected[lit]
    assert rel.max() < 5e-3, f"max relative error {rel.max():.2e}"
    # Unlit side and background are black.
    assert np.abs(image[interior & (expected == 0)]).max() == 0
    assert np.abs(image[~(np.linalg.norm(n[..., :2], axis=-1) < 1)]).max() == 0


def test_classic_sphere_matches_the_seeds_formula_with_ambient_and_highlight():
    c_r = np.array([0.6, 0.3, 0.2])
    c_p, p, c_a = 0.35, 24.0, np.array([0.1, 0.12, 0.15])
    bsdf = {"type": "whitted_bsdf", "diffuse_reflectance": {"type": "rgb", "value": c_r.tolist()},
            "specular_reflectance": c_p, "exponent": p}
    image = render(scene(bsdf, {"type": "whitted", "shading": "classic", "ambient": c_a.tolist()}))
    n, interior = geometry()
    l = -LIGHT_TRAVEL / np.linalg.norm(LIGHT_TRAVEL)
    v = np.array([0, 0, -1.0])  # towards the eye: h = normalize(l - d) with d = +z
    h = (l + v) / np.linalg.norm(l + v)
    ndotl = np.clip(n @ l, 0, None)
    highlight = np.where(ndotl > 0, np.clip(n @ h, 0, None) ** p, 0)
    expected = c_r * c_a + E * (c_r * ndotl[..., None] + c_p * highlight[..., None])
    rel = np.abs(image[interior] - expected[interior]) / expected[interior]
    assert rel.max() < 5e-3, f"max relative error {rel.max():.2e}"

    # The highlight peaks where n = h, at the value E (c_r h.l + c_p) + c_r c_a.
    spec = image - (c_r * c_a + E * c_r * ndotl[..., None])
    peak = np.unravel_index(np.argmax(np.where(interior, spec[..., 0], -1)), spec.shape[:2])
    n_peak = n[peak]
    assert np.degrees(np.arccos(np.clip(n_peak @ h, -1, 1))) < 2.0, "highlight is not at n = h"
    assert spec[peak][0] == pytest.approx(E * c_p * (n_peak @ h) ** p, rel=5e-3)


def test_sphere_has_no_self_shadowing_acne():
    image = render(scene({"type": "diffuse", "reflectance": 0.5}, {"type": "whitted"}))
    n, interior = geometry()
    l = -LIGHT_TRAVEL / np.linalg.norm(LIGHT_TRAVEL)
    lit = interior & ((n @ l) > 0.01)
    assert (image[lit, 0] > 0).all(), f"{(image[lit, 0] == 0).sum()} lit pixels are black (acne)"


def test_depth_aov_is_the_ray_sphere_distance():
    s = scene({"type": "diffuse"}, {"type": "whitted", "aovs": "depth,normal"})
    image = np.array(mi.render(s, spp=1))
    n, interior = geometry()
    depth = image[..., 3]
    # Orthographic rays leave the camera plane z = -5 along +z.
    expected = 5 + n[..., 2]
    np.testing.assert_allclose(depth[interior], expected[interior], rtol=2e-5)
    np.testing.assert_allclose(image[interior, 4:7], n[interior], atol=2e-3)
    assert (depth[np.linalg.norm(n[..., :2], axis=-1) > 1.0] == 0).all()
