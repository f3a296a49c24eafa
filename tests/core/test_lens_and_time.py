"""The eye-point and frame-time dimensions: depth of field (Mitsuba's ``thinlens``) and motion blur
(time strata), against closed forms and Mitsuba's own integrators."""

from __future__ import annotations

import mitsuba as mi
import numpy as np
import pytest

from whitted_plugin.integrators.motion import Motion, Track, attach, stratum_times
from whitted_plugin.validation.cases.lens_and_time import WHITE, defocused_disc, silhouette_blur, swept_disc

from .reference_scenes import moment_render, render_rgb, sidak_z_test, to_xyz

# --- depth of field ------------------------------------------------------------------------------

def lens_scene(aperture: float, res: int, integrator: dict) -> mi.Scene:
    return mi.load_dict({
        "type": "scene", "integrator": integrator,
        "sensor": {"type": "thinlens", "fov": 30, "fov_axis": "x", "aperture_radius": aperture,
                   "focus_distance": 5.0, "film": {"type": "hdrfilm", "width": res, "height": res,
                                                   "rfilter": {"type": "box"}}},
        "ball": {"type": "sphere", "center": [0, 0, 10], "radius": 1.0, "emitter": WHITE},
    })


def test_defocus_blur_of_a_sphere_silhouette_is_the_thin_lens_circle_of_confusion():
    res, A, d, r, f = 48, 0.5, 10.0, 1.0, 5.0
    tan_half = np.tan(np.radians(15))
    img = render_rgb(lens_scene(A, res, {"type": "whitted", "aa": "jitter", "aa_grid": 8}), spp=4)[..., 0]
    R, c = silhouette_blur(d, r, f, A)  # the silhouette's radius and circle of confusion (tangent units)
    expected = defocused_disc(res, tan_half, R, c)
    print(f"mean error {np.abs(img - expected).mean():.4f}")
    assert np.abs(img - expected).mean() < 5e-3
    # The blur radius that fits the image best is the circle of confusion.
    trial = np.linspace(0.6, 1.4, 33) * c
    err = [np.square(img - defocused_disc(res, tan_half, R, t)).sum() for t in trial]
    best = trial[int(np.argmin(err))]
    print(f"circle of confusion {c * res / (2 * tan_half):.2f} px, fitted {best * res / (2 * tan_half):.2f} px")
    assert abs(best / c - 1) < 0.05


@pytest.mark.parametrize("aa", ["sampler", "jitter", "adaptive"])
def test_thin_lens_matches_mitsuba_direct_through_the_same_lens(aa):
    """A lit diffuse scene out of focus: whitted against ``direct`` (one delta light: its only noise is
    the pixel and lens positions, the same per-sample variance as ours), per-pixel Z-test and mean."""
    spp = 256

    def scene(integrator):
        return mi.load_dict({
            "type": "scene", "integrator": integrator,
            "sensor": {"type": "thinlens", "fov": 45, "aperture_radius": 0.15, "focus_distance": 3.0,
                       "to_world": mi.ScalarTransform4f().look_at([0, 1.5, -4], [0, 0.5, 0], [0, 1, 0]),
                       "sampler": {"type": "independent"},
                       "film": {"type": "hdrfilm", "width": 24, "height": 20, "rfilter": {"type": "box"}}},
            "floor": {"type": "rectangle", "to_world": mi.ScalarTransform4f().rotate([1, 0, 0], -90).scale(3),
                      "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.7, 0.6, 0.5]}}},
            "ball": {"type": "sphere", "center": [0.3, 0.7, 0.2], "radius": 0.7, "bsdf": {"type": "diffuse"}},
            "light": {"type": "point", "position": [1, 3, -1], "intensity": 10.0},
        })

    params = {"sampler": {}, "jitter": {"aa_grid": 4}, "adaptive": {"aa_threshold": -1.0, "aa_max_level": 3}}[aa]
    n_ours = {"sampler": spp, "jitter": spp, "adaptive": 64}[aa]  # adaptive refined everywhere: 8 x 8 centres
    ours = to_xyz(render_rgb(scene({"type": "whitted", "aa": aa, **params}), spp=spp // 16 if aa == "jitter" else spp))
    mean, var = moment_render(scene({"type": "direct"}), {"type": "direct"}, spp=spp)
    assert abs(ours.mean() / mean.mean() - 1) < 0.01
    # Both estimates are noisy: the variance of the difference is var (1/spp + 1/n_ours).
    passed, p, n, _ = sidak_z_test(mean, var * (1 + spp / n_ours), ours, spp)
    assert n > 0.5 * mean.size
    assert passed, f"per-pixel Z-test failed: p = {p:.3g} over {n} pixel-channels"


def test_adaptive_refines_where_the_defocused_image_varies():
    """Out of focus, the silhouette's band of partial coverage widens (and each point has its own
    lens position): more cells differ and are refined, but not the flat inside and background."""
    res = 32
    refined = {}
    for A in (1e-4, 0.5):
        scene = lens_scene(A, res, {"type": "whitted", "aa": "adaptive", "aovs": "rays"})
        rays = np.array(mi.render(scene, spp=1))[..., -1]
        refined[A] = scene.integrator().stats.refined[0]
        assert rays[res // 2, res // 2] == rays.min() and rays[0, 0] == rays.min()  # flat: not refined
    print(f"pixels refined at level 0: in focus {refined[1e-4]}, out of focus {refined[0.5]}")
    assert refined[0.5] > 2 * refined[1e-4] > 0
    assert refined[0.5] < 0.5 * res * res


@pytest.mark.parametrize("aa", ["sampler", "jitter", "adaptive"])
def test_the_same_seed_gives_the_same_defocused_image_bit_for_bit(aa):
    scene = lens_scene(0.5, 16, {"type": "whitted", "aa": aa, "aa_threshold": 0.05})
    a, b = (render_rgb(scene, spp=4, seed=7) for _ in range(2))
    assert np.array_equal(a, b)
    assert not np.array_equal(a, render_rgb(scene, spp=4, seed=8))


# --- motion blur ---------------------------------------------------------------------------------

def moving_ball_scene(integrator: dict, width: int, height: int, center=(0.0, 0.0, 5.0), lit: bool = False):
    d = {
        "type": "scene", "integrator": integrator,
        "sensor": {"type": "orthographic", "film": {"type": "hdrfilm", "width": width, "height": height,
                                                    "rfilter": {"type": "box"}},
                   "to_world": mi.ScalarTransform4f().look_at([0, 0, 0], [0, 0, 1], [0, 1, 0]).scale([4, 4, 1])},
        "ball": {"type": "sphere", "center": list(center), "radius": 1.0,
                 **({"bsdf": {"type": "diffuse"}} if lit else {"emitter": WHITE})},
    }
    if lit:  # a floor behind the ball, lit from the camera's side: the shadow moves too
        d["wall"] = {"type": "rectangle", "to_world": mi.ScalarTransform4f().translate([0, 0, 7]).scale(8),
                     "bsdf": {"type": "diffuse"}}
        d["light"] = {"type": "point", "position": [1.0, 1.5, 0.0], "intensity": 40.0}
    return mi.load_dict(d)


def translation(x: float, z: float = 5.0) -> np.ndarray:
    m = np.eye(4)
    m[0, 3], m[2, 3] = x, z
    return m


def test_a_moving_sphere_covers_each_pixel_for_the_closed_form_fraction_of_the_shutter():
    w, h, x0, x1 = 64, 8, -2.0, 2.0
    scene = moving_ball_scene({"type": "whitted", "aa": "jitter", "aa_grid": 8, "time_samples": 32}, w, h)
    attach(scene, Motion([Track("ball.to_world", [0, 1], [translation(x0), translation(x1)])]))
    img = render_rgb(scene, spp=2)[..., 0]
    assert scene.integrator().stats.time_states == 32  # one pass: each stratum's state entered once
    expected = swept_disc(w, h, 4.0, 1.0, x0, x1)
    err = np.abs(img - expected)
    print(f"time-averaged coverage: mean error {err.mean():.4f}, max {err.max():.4f}")
    # 128 samples a pixel (4 in each of the 32 strata, whose states stand for the continuous sweep)
    assert err.mean() < 7.5e-3 and err.max() < 0.06
    assert img.sum() == pytest.approx(expected.sum(), rel=5e-3)  # the area is conserved
    # and the scene is put back as it was loaded
    assert np.allclose(np.array(mi.traverse(scene)["ball.to_world"].matrix)[..., 0], translation(0.0))


@pytest.mark.parametrize("aa", ["jitter", "adaptive"])
def test_motion_blur_is_the_mean_of_static_renders_at_the_stratum_times(aa):
    """The moving render against N static scenes (built with the ball where each stratum puts it),
    rendered at the same sample count each and averaged, on a lit ball whose shadow moves too."""
    K, w, h, x0, x1 = 4, 32, 8, -2.5, 1.5
    params = {"jitter": {"aa_grid": 4}, "adaptive": {"aa_threshold": -1.0, "aa_max_level": 3}}[aa]
    integrator = {"type": "whitted", "aa": aa, "time_samples": K, **params}
    moving = moving_ball_scene(integrator, w, h, lit=True)
    attach(moving, Motion([Track("ball.to_world", [0, 1], [translation(x0), translation(x1)])]))
    ours = render_rgb(moving, spp=16)
    statics = [render_rgb(moving_ball_scene(integrator, w, h, (x0 + (x1 - x0) * u, 0.0, 5.0), lit=True), spp=16)
               for u in stratum_times(K)]
    ref = np.mean(statics, axis=0)
    assert np.abs(ours.mean() / ref.mean() - 1) < 0.01
    # The motion render takes 1/K of each pixel's samples from each state: it differs from the mean
    # of the static images by noise alone, as much as from itself with another seed (the mean of K
    # static renders at the full sample count has K times less variance).
    noise = np.abs(ours - render_rgb(moving, spp=16, seed=1)).mean() / np.sqrt(2)
    diff = np.abs(ours - ref).mean()
    print(f"{aa}: |moving - mean of statics| {diff:.4f}, noise {noise:.4f}")
    assert diff < 1.3 * noise
    assert np.abs(ours - statics[0]).mean() > 5 * noise


@pytest.mark.parametrize("aa", ["sampler", "grid", "adaptive"])
def test_the_same_seed_gives_the_same_motion_blurred_image_bit_for_bit(aa):
    scene = moving_ball_scene({"type": "whitted", "aa": aa, "time_samples": 4, "aa_threshold": 0.05}, 16, 8)
    attach(scene, Motion([Track("ball.to_world", [0, 1], [translation(-2), translation(2)])]))
    a, b = (render_rgb(scene, spp=4, seed=3) for _ in range(2))
    assert np.array_equal(a, b)


def test_a_scene_without_motion_renders_the_same_image_whatever_time_samples_says():
    a = render_rgb(moving_ball_scene({"type": "whitted", "aa": "jitter"}, 16, 8), spp=2, seed=1)
    b = render_rgb(moving_ball_scene({"type": "whitted", "aa": "jitter", "time_samples": 32}, 16, 8), spp=2, seed=1)
    assert np.array_equal(a, b)


def test_a_track_interpolates_linearly_between_knots_and_holds_beyond_them():
    t = Track("x.vertex_positions", [0.0, 0.5, 1.0], [[0.0], [1.0], [3.0]])
    assert [float(t.at(u)[0]) for u in (-1, 0.25, 0.5, 0.75, 2)] == [0.0, 0.5, 1.0, 2.0, 3.0]
    with pytest.raises(ValueError, match="times must increase"):
        Track("x.to_world", [0.0, 0.0], [np.eye(4), np.eye(4)])


def test_motion_naming_a_parameter_the_scene_lacks_is_refused_by_name():
    scene = moving_ball_scene({"type": "whitted"}, 8, 4)
    attach(scene, Motion([Track("bal.to_world", [0, 1], [translation(0), translation(1)])]))
    with pytest.raises(ValueError, match=r"bal\.to_world"):
        scene.integrator().render(scene, scene.sensors()[0], spp=1)
