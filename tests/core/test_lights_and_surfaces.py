"""Every light type and every supported Mitsuba BSDF, each against an independent reference."""

from __future__ import annotations

import math

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

from whitted_plugin.validation.cases.analytic import ROUNDING
from whitted_plugin.validation.references import Camera, lambert, normalize

from .reference_scenes import render_rgb

T = mi.ScalarTransform4f
CENTRES = {"type": "stratified", "sample_count": 1, "jitter": False}


def ortho_plane_scene(integrator, plane_bsdf, emitters: dict, extra: dict | None = None, res=24):
    """An orthographic camera at y = 0.5 looking straight down at a 2x2 plane at y = 0 (facing +y).

    Lights and occluders placed above y = 0.5 are behind the camera, so eye rays never meet them.
    """
    return mi.load_dict({
        "type": "scene", "integrator": integrator,
        "sensor": {"type": "orthographic",
                   "to_world": T().look_at(origin=[0, 0.5, 0], target=[0, 0, 0], up=[0, 0, 1]),
                   "sampler": CENTRES,
                   "film": {"type": "hdrfilm", "width": res, "height": res, "rfilter": {"type": "box"},
                            "pixel_format": "rgb"}},
        "plane": {"type": "rectangle", "to_world": T().rotate([1, 0, 0], -90), "bsdf": plane_bsdf},
        **emitters, **(extra or {}),
    })


# The sensor of ortho_plane_scene as the validation's reference camera: its rays leave from above the plane points.
PLANE_CAMERA = Camera(origin=(0, 0.5, 0), target=(0, 0, 0), up=(0, 0, 1), half_width=1.0)


def plane_points(res=24):
    """World x and z of the plane point seen at each pixel centre."""
    o, _ = PLANE_CAMERA.rays(res, res)
    return o[:, :, 0, 0], o[:, :, 0, 2]


def test_point_light_irradiance_on_a_plane_is_inverse_square_cosine():
    rho, intensity, light = 0.6, 7.0, np.array([0.3, 1.5, -0.2])
    s = ortho_plane_scene({"type": "whitted"}, {"type": "diffuse", "reflectance": rho},
                          {"light": {"type": "point", "position": light.tolist(), "intensity": intensity}})
    img = render_rgb(s, 1)[..., 0]
    x, z = plane_points()
    to_light = light - np.stack([x, np.zeros_like(x), z], -1)
    d2 = np.sum(to_light**2, -1)
    expected = lambert(rho, intensity / d2[..., None], np.array([0.0, 1.0, 0.0]), normalize(to_light))[..., 0]
    # float32 rounding (measured 4.5e-7 relative), the bound of the validation's analytic cases
    np.testing.assert_allclose(img, expected, rtol=ROUNDING)


def test_rectangle_area_light_irradiance_matches_the_form_factor():
    """A small square light of radiance L right above the plane centre: E = L * (solid-angle integral)."""
    rho, L, a, h = 0.5, 3.0, 0.25, 1.0
    light = {"type": "rectangle", "to_world": T().translate([0, h, 0]) @ T().rotate([1, 0, 0], 90) @ T().scale(a),
             "emitter": {"type": "area", "radiance": L}}
    s = ortho_plane_scene({"type": "whitted", "area_samples": 64}, {"type": "diffuse", "reflectance": rho},
                          {"light": light}, res=8)
    img = render_rgb(s, 1)[..., 0]
    x, z = plane_points(8)
    # Reference by brute-force quadrature over the light's area: E = L int cos_p cos_l / r^2 dA.
    u = (np.arange(400) + 0.5) / 400 * 2 * a - a
    lx, lz = np.meshgrid(u, u)
    dA = (2 * a / 400) ** 2
    expected = np.empty_like(x)
    for idx in np.ndindex(x.shape):
        r2 = (lx - x[idx]) ** 2 + h**2 + (lz - z[idx]) ** 2
        expected[idx] = rho / math.pi * L * np.sum(h * h / r2**2) * dA
    # 64 jittered strata per pixel: a few percent per pixel, far less on average.
    np.testing.assert_allclose(img, expected, rtol=2.5e-2)
    assert abs(img.mean() - expected.mean()) / expected.mean() < 3e-3


def test_constant_environment_lights_an_open_plane_with_rho_times_radiance():
    rho, L = 0.8, 0.5
    s = ortho_plane_scene({"type": "whitted", "area_samples": 64}, {"type": "diffuse", "reflectance": rho},
                          {"sky": {"type": "constant", "radiance": L}}, res=32)
    img = render_rgb(s, 1)[..., 0]
    assert img.mean() == pytest.approx(rho * L, rel=1e-2)


def test_classic_shading_uses_the_environment_only_as_background():
    s = ortho_plane_scene({"type": "whitted", "shading": "classic"}, {"type": "diffuse", "reflectance": 0.8},
                          {"sky": {"type": "constant", "radiance": 0.5}})
    assert render_rgb(s, 1).max() == 0.0


def test_transmissive_shadows_are_attenuated_by_the_occluders_transmittance():
    rho, intensity = 0.6, 7.0
    plate = {"type": "rectangle", "to_world": T().translate([0, 1.0, 0]) @ T().rotate([1, 0, 0], 90) @ T().scale(3),
             "bsdf": {"type": "whitted_bsdf", "diffuse_reflectance": 0.0, "specular_reflectance": 0.0,
                      "transmittance": {"type": "rgb", "value": [0.6, 0.3, 0.1]}}}
    light = {"light": {"type": "point", "position": [0.0, 2.0, 0.0], "intensity": intensity}}
    open_ = render_rgb(ortho_plane_scene({"type": "whitted"}, {"type": "diffuse", "reflectance": rho}, light), 1)
    s_opaque = ortho_plane_scene({"type": "whitted", "shadows": "opaque"},
                                 {"type": "diffuse", "reflectance": rho}, light, {"plate": plate})
    s_trans = ortho_plane_scene({"type": "whitted", "shadows": "transmissive"},
                                {"type": "diffuse", "reflectance": rho}, light, {"plate": plate})
    opaque, trans = render_rgb(s_opaque, 1), render_rgb(s_trans, 1)
    assert open_.min() > 0
    assert opaque.max() == 0.0
    np.testing.assert_allclose(trans, open_ * np.array([0.6, 0.3, 0.1]), rtol=1e-4, atol=1e-7)


@pytest.mark.parametrize("bsdf", [
    {"type": "diffuse", "reflectance": 0.6},
    {"type": "roughconductor", "alpha": 0.3},
    {"type": "roughplastic", "alpha": 0.2},
    {"type": "principled", "base_color": {"type": "rgb", "value": [0.7, 0.4, 0.2]}, "roughness": 0.5,
     "metallic": 0.3},
    {"type": "twosided", "bsdf": {"type": "diffuse", "reflectance": 0.4}},
    {"type": "blendbsdf", "weight": 0.3, "bsdf_0": {"type": "diffuse"}, "bsdf_1": {"type": "roughconductor"}},
    {"type": "whitted_bsdf", "diffuse_reflectance": 0.4, "specular_reflectance": 0.4, "exponent": 40.0},
], ids=lambda b: b["type"])
def test_smooth_bsdfs_lit_by_a_point_light_equal_direct(bsdf):
    """Under one point light, `direct` is deterministic and only its light sampling contributes."""
    def scene(integrator):
        return mi.load_dict({
            "type": "scene", "integrator": integrator,
            "sensor": {"type": "perspective", "fov": 40,
                       "to_world": T().look_at(origin=[0, 0.5, -4], target=[0, 0, 0], up=[0, 1, 0]),
                       "sampler": CENTRES,
                       "film": {"type": "hdrfilm", "width": 32, "height": 32, "rfilter": {"type": "box"},
                                "pixel_format": "rgb"}},
            "ball": {"type": "sphere", "radius": 1.0, "bsdf": bsdf},
            "light": {"type": "point", "position": [2, 3, -3], "intensity": 20.0},
        })
    ours, ref = render_rgb(scene({"type": "whitted"}), 1), render_rgb(scene({"type": "direct"}), 1)
    assert ref.max() > 0.01
    np.testing.assert_allclose(ours, ref, rtol=1e-4, atol=1e-6)


@pytest.mark.parametrize("bsdf", [
    {"type": "dielectric", "int_ior": 1.33},
    {"type": "thindielectric"},
    {"type": "conductor", "material": "Au"},
    {"type": "plastic", "diffuse_reflectance": {"type": "rgb", "value": [0.1, 0.3, 0.7]}},
    {"type": "mask", "opacity": 0.4, "bsdf": {"type": "diffuse"}},
    {"type": "whitted_bsdf", "reflectivity": 0.3, "transmittance": 0.6, "fresnel": True, "eta": 1.4},
], ids=lambda b: b["type"])
def test_delta_bsdfs_match_path_in_the_mean(bsdf):
    """Against `path` on a sphere before a lit diffuse wall (the wall's own diffuse bounce excluded)."""
    from .reference_scenes import register_no_sample_bsdf

    def scene(integrator, wrap):
        wall = {"type": "diffuse", "reflectance": {"type": "checkerboard", "to_uv": T().scale(5)}}
        if wrap:
            wall = {"type": register_no_sample_bsdf(), "nested": wall}
        return mi.load_dict({
            "type": "scene", "integrator": integrator,
            "sensor": {"type": "perspective", "fov": 40,
                       "to_world": T().look_at(origin=[0, 0.5, -4], target=[0, 0, 0], up=[0, 1, 0]),
                       "film": {"type": "hdrfilm", "width": 32, "height": 32, "rfilter": {"type": "box"},
                                "pixel_format": "rgb"}},
            "ball": {"type": "sphere", "radius": 1.0, "bsdf": bsdf},
            "wall": {"type": "rectangle", "to_world": T().translate([0, 0, 2.5]) @ T().rotate([0, 1, 0], 180)
                     @ T().scale(4), "bsdf": wall},
            "sun": {"type": "directional", "direction": [0.2, -0.3, 1.0], "irradiance": 2.0},
        })
    ours = render_rgb(scene({"type": "whitted", "max_depth": 6}, False), 256)
    ref = render_rgb(scene({"type": "path", "max_depth": 7, "rr_depth": 100}, True), 256)
    assert ref.mean() > 0.01
    assert np.isfinite(ours).all() and ours.min() >= 0
    assert abs(ours.mean() - ref.mean()) / ref.mean() < 1e-2


def test_an_area_light_is_seen_directly_and_in_a_mirror():
    facing_camera = T().translate([0, 0, 3]) @ T().rotate([0, 1, 0], 180)

    def scene(layout, hide):
        shapes = {
            # In front of the camera, facing it.
            "direct": {"light": {"type": "rectangle", "to_world": facing_camera @ T().scale(0.5),
                                 "emitter": {"type": "area", "radiance": 4.0}}},
            # Behind the camera, facing a perfect mirror in front of it.
            "mirror": {"light": {"type": "rectangle", "to_world": T().translate([0, 0, -3]) @ T().scale(0.5),
                                 "emitter": {"type": "area", "radiance": 4.0}},
                       "mirror": {"type": "rectangle", "to_world": facing_camera, "bsdf": {"type": "conductor"}}},
        }[layout]
        return mi.load_dict({
            "type": "scene", "integrator": {"type": "whitted", "hide_emitters": hide},
            "sensor": {"type": "perspective", "fov": 60, "to_world": T().look_at(origin=[0, 0, 0], target=[0, 0, 1],
                                                                                 up=[0, 1, 0]),
                       "film": {"type": "hdrfilm", "width": 32, "height": 32, "rfilter": {"type": "box"},
                                "pixel_format": "rgb"}},
            **shapes,
        })
    assert render_rgb(scene("direct", False), 4).max() == pytest.approx(4.0, rel=1e-5)
    assert render_rgb(scene("direct", True), 4).max() == 0.0  # hidden from the camera
    for hide in (False, True):  # a reflection is not a direct view: hide_emitters keeps it
        assert render_rgb(scene("mirror", hide), 4).max() == pytest.approx(4.0, rel=1e-5)


def test_same_seed_gives_a_bit_identical_image_and_another_seed_does_not():
    s = ortho_plane_scene({"type": "whitted", "area_samples": 4}, {"type": "diffuse"},
                          {"sky": {"type": "constant", "radiance": 1.0}})
    a, b = render_rgb(s, 1, seed=5), render_rgb(s, 1, seed=5)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, render_rgb(s, 1, seed=6))


def _envmap(tmp_path) -> str:
    """A small latitude-longitude map with a bright warm sky band and a dim blue lower half."""
    h, w = 16, 32
    data = np.zeros((h, w, 3), np.float32)
    data[: h // 2] = [1.5, 1.0, 0.6]
    data[h // 2:] = [0.1, 0.2, 0.4]
    data[2:4, 5:9] = [20.0, 20.0, 18.0]
    path = tmp_path / "sky.exr"
    mi.Bitmap(data).write(str(path))
    return str(path)


@pytest.mark.parametrize("emitter", ["disk", "sphere", "cube", "envmap", "timed_sunsky"])
def test_area_and_environment_lights_match_bsdf_sampling_in_the_mean(emitter, tmp_path):
    """Whitted samples the lights; the reference samples the plane's BSDF and finds the lights by chance.

    ``timed_sunsky`` (its sky only) cannot be rendered by Mitsuba's own integrators with symbolic calls
    (eager evaluation inside them): the reference runs with them evaluated.

    (Mitsuba's emitter-sampling estimate on the cube light comes out about 6 % darker than both its own
    BSDF-sampling estimate and ours; the BSDF-sampling one shares no code with ours.)
    """
    lights = {
        "disk": {"type": "disk",
                 "to_world": T().translate([0.2, 1.2, 0.1]) @ T().rotate([1, 0, 0], 90) @ T().scale(0.3),
                 "emitter": {"type": "area", "radiance": 5.0}},
        "sphere": {"type": "sphere", "center": [0.3, 1.3, -0.2], "radius": 0.2,
                   "emitter": {"type": "area", "radiance": 8.0}},
        "cube": {"type": "cube", "to_world": T().translate([-0.3, 1.4, 0.2]) @ T().scale(0.15),
                 "emitter": {"type": "area", "radiance": 6.0}},
        "envmap": {"type": "envmap", "filename": _envmap(tmp_path)} if emitter == "envmap" else None,
        "timed_sunsky": {"type": "timed_sunsky", "sun_scale": 0.0},
    }
    light = {"light": lights[emitter]}
    plane = {"type": "diffuse", "reflectance": 0.7}
    symbolic = emitter != "timed_sunsky"
    samples, res = (64, 16) if symbolic else (1024, 8)  # a dim sky: more strata for 1.5 %; its eval is slow
    ours = render_rgb(ortho_plane_scene({"type": "whitted", "area_samples": samples}, plane, light, res=res), 1)
    bsdf_sampling = {"type": "direct", "emitter_samples": 0, "bsdf_samples": 1}
    with dr.scoped_set_flag(dr.JitFlag.SymbolicCalls, symbolic), dr.scoped_set_flag(dr.JitFlag.SymbolicLoops, symbolic):
        ref = render_rgb(ortho_plane_scene(bsdf_sampling, plane, light, res=res), 2048 if symbolic else 1024)
    assert ref.mean() > 1e-3
    assert abs(ours.mean() - ref.mean()) / ref.mean() < 1.5e-2
