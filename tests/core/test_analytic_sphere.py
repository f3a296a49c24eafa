"""An orthographic camera on a sphere under a directional light, against the closed forms.

The references are the validation suite's (``whitted_plugin.validation.references``): its camera
rays, ray-sphere quadratic, Lambert and the seed's shading formula, evaluated in float64 at the
pixel centres where the samples are. What remains is float32 rounding, so the tolerances are the
validation's rounding bounds (``cases/analytic.py``), on the same pixels it compares: those not
within |disc|/R^2 < GRAZING of the silhouette.
"""

from __future__ import annotations

import mitsuba as mi
import numpy as np
import pytest

from whitted_plugin.validation import references as ref
from whitted_plugin.validation import render as R
from whitted_plugin.validation.cases.analytic import GRAZING, ROUNDING
from whitted_plugin.validation.metrics import max_relative_error

RES = 64
CAMERA = ref.Camera(origin=(0, 0, -5), target=(0, 0, 0), half_width=1.25)  # views [-1.25, 1.25]^2
LIGHT_TRAVEL = ref.normalize(np.array([-0.4, -0.5, 0.75]))  # direction the light travels
TO_LIGHT = -LIGHT_TRAVEL
E = 2.0  # irradiance of the directional light
FLOOR = 1e-2  # relative errors are taken against max(|reference|, 1 % of the peak), as the validation does


def scene(bsdf: dict, integrator: dict) -> mi.Scene:
    return mi.load_dict({
        "type": "scene",
        "integrator": integrator,
        "sensor": R.sensor(CAMERA, RES, RES, R.centre_sampler()),
        "ball": {"type": "sphere", "center": [0, 0, 0], "radius": 1.0, "bsdf": bsdf},
        "sun": {"type": "directional", "direction": LIGHT_TRAVEL.tolist(), "irradiance": E},
    })


def geometry():
    """The pixel-centre rays, their hits on the unit sphere, and the pixels compared (not grazing)."""
    o, d = CAMERA.rays(RES, RES)
    o, d = o[:, :, 0], d[:, :, 0]
    hit = ref.intersect_sphere(o, d, (0, 0, 0), 1.0)
    return o, d, hit, hit.hit & (np.abs(hit.disc) >= GRAZING)


def render(s) -> np.ndarray:
    return np.array(mi.render(s, spp=1))[..., :3]


def assert_matches(image, expected, compared):
    peak = float(expected.max())
    keep = compared[..., None].repeat(3, axis=2)
    err = max_relative_error(image, expected, keep, FLOOR * peak)
    assert err <= ROUNDING, f"max relative error {err:.2e} (float32 rounding bound {ROUNDING:g})"


# Measured: max relative error 2.2e-5 (both BSDFs), against the validation's 1e-4.
@pytest.mark.parametrize("bsdf", [{"type": "diffuse", "reflectance": 0.7},
                                  {"type": "whitted_bsdf", "diffuse_reflectance": 0.7,
                                   "specular_reflectance": 0.0}], ids=["diffuse", "whitted_bsdf"])
def test_physical_lambert_sphere_matches_rho_over_pi_e_cos(bsdf):
    image = render(scene(bsdf, {"type": "whitted"}))
    _, _, hit, compared = geometry()
    expected = np.where(hit.hit[..., None], ref.lambert(np.full(3, 0.7), np.full(3, E), hit.n, TO_LIGHT), 0.0)
    assert compared.sum() > 2000
    assert_matches(image, expected, compared)
    # Unlit side and background are exactly black.
    assert np.abs(image[compared & (ref.dot(hit.n, TO_LIGHT) <= 0)]).max() == 0
    assert np.abs(image[~hit.hit]).max() == 0


# Measured: max relative error 4.1e-6, against the validation's 1e-4.
def test_classic_sphere_matches_the_seeds_formula_with_ambient_and_highlight():
    c_r = np.array([0.6, 0.3, 0.2])
    c_p, p, c_a = 0.35, 24.0, np.array([0.1, 0.12, 0.15])
    bsdf = {"type": "whitted_bsdf", "diffuse_reflectance": {"type": "rgb", "value": c_r.tolist()},
            "specular_reflectance": c_p, "exponent": p}
    image = render(scene(bsdf, {"type": "whitted", "shading": "classic", "ambient": c_a.tolist()}))
    _, d, hit, compared = geometry()
    l = np.broadcast_to(TO_LIGHT, d.shape)
    lit = ref.dot(hit.n, l) > 0  # convex: the shadow ray of a point facing away enters the sphere
    c_l = np.full(3, E)

    def seed(c_p):
        return np.where(hit.hit[..., None], ref.seed_shading(c_r, c_a, c_l, c_p, p, hit.n, l, d, lit), 0.0)

    expected, base = seed(np.full(3, c_p)), seed(np.zeros(3))
    assert_matches(image, expected, compared)

    # The highlight peaks where n = h = normalize(l - d): at the pixel centre nearest the sphere point h.
    h = ref.normalize(TO_LIGHT - CAMERA.frame[2])
    spec = np.where(compared, (image - base)[..., 0], -1.0)
    row, col = np.unravel_index(np.argmax(spec), spec.shape)
    column, line = CAMERA.pixel_of(h, RES, RES)
    assert np.hypot(col + 0.5 - column, row + 0.5 - line) <= 1.0, "highlight is not at n = h"
    # ... where the rendered Phong term is c_l c_p (h.n)^p, to float32 rounding of the whole colour.
    peak = float(expected.max())
    assert spec[row, col] == pytest.approx(E * c_p * (hit.n[row, col] @ h) ** p, abs=ROUNDING * peak)


def test_sphere_has_no_self_shadowing_acne():
    image = render(scene({"type": "diffuse", "reflectance": 0.5}, {"type": "whitted"}))
    _, _, hit, compared = geometry()
    lit = compared & (ref.dot(hit.n, TO_LIGHT) > 0.01)
    assert (image[lit, 0] > 0).all(), f"{(image[lit, 0] == 0).sum()} lit pixels are black (acne)"


# Measured: depth within 0.005 of the bound (6.6e-8 relative), normals within 2.4e-7.
def test_depth_aov_is_the_ray_sphere_distance():
    s = scene({"type": "diffuse"}, {"type": "whitted", "aovs": "depth,normal"})
    image = np.array(mi.render(s, spp=1))
    o, d, hit, compared = geometry()
    depth = image[..., 3]
    # Orthographic rays start on the near plane; the depth AOV is the distance from the camera's plane.
    expected = ref.dot(hit.p - np.asarray(CAMERA.origin, float), CAMERA.frame[2])
    bound = ref.depth_error_bound(o, d, (0, 0, 0), 1.0) + np.abs(expected) * 2.0 ** -23  # + storing as float32
    assert (np.abs(depth - expected)[compared] <= bound[compared]).all()
    # a unit normal in float32: the validation's rounding bound relative to its length 1
    assert np.abs(image[..., 4:7][compared] - hit.n[compared]).max() <= ROUNDING
    assert (depth[~hit.hit] == 0).all()
