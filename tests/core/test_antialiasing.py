"""Antialiasing patterns (grid, jitter, adaptive), passes under a memory budget, and cancelling."""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import mitsuba as mi
import numpy as np
import pytest

import whitted_plugin
from whitted_plugin.sampling import Band, GridPattern, JitterPattern

T = mi.ScalarTransform4f
RES = 16
EDGE_X = 0.3137  # the lit half-plane's edge, in the camera's [-1, 1] view coordinates


def edge_scene(integrator: dict, res: int = RES, extra: dict | None = None) -> mi.Scene:
    """An orthographic view of a bright half-plane (x' < EDGE_X in view coordinates) on black."""
    # A look_at camera's +x is the image's left; the emitter covers world x > -EDGE_X, which is the
    # image's left part up to the column where view x' = EDGE_X.
    return mi.load_dict({
        "type": "scene", "integrator": integrator,
        "sensor": {"type": "orthographic", "to_world": T().look_at(origin=[0, 0, -1], target=[0, 0, 0], up=[0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": res, "height": res, "rfilter": {"type": "box"},
                            "pixel_format": "rgb"}},
        "light": {"type": "rectangle", "to_world": T().translate([-EDGE_X + 5, 0, 1]).rotate([0, 1, 0], 180).scale(5),
                  "emitter": {"type": "area", "radiance": 1.0}},
        **(extra or {}),
    })


def coverage(n: int, res: int = RES) -> np.ndarray:
    """Fraction of an n x n grid of cell centres in each pixel that see the lit half-plane."""
    u = (np.arange(res * n) + 0.5) / (res * n)  # film x in [0, 1], left to right
    lit = (1 - 2 * u) > -EDGE_X  # view x' = 1 - 2u (the image's left is +x')
    per_pixel = lit.reshape(res, n).mean(1)
    return np.broadcast_to(per_pixel, (res, res))


def render(scene, spp=1, seed=0):
    return np.array(mi.render(scene, spp=spp, seed=seed))


@pytest.mark.parametrize("n", [3, 4])
def test_grid_puts_n_by_n_samples_at_cell_centres(n):
    img = render(edge_scene({"type": "whitted", "aa": "grid", "aa_grid": n}))[..., 0]
    np.testing.assert_allclose(img, coverage(n), atol=1e-6)


def test_grid_sample_positions_are_exact_cell_centres():
    film = mi.load_dict({"type": "hdrfilm", "width": 4, "height": 2, "rfilter": {"type": "box"}})
    s = GridPattern(3).band_samples(film, Band(0, 2, 0), 9, None, mi.UInt32(0))
    pos = np.array(s.pos).T
    pixel = np.array(s.pixel)
    k = np.arange(len(pixel)) % 9
    expected = np.stack([pixel % 4 + (k % 3 + 0.5) / 3, pixel // 4 + (k // 3 + 0.5) / 3], -1)
    np.testing.assert_allclose(pos, expected, atol=1e-6)


def test_jitter_keeps_each_sample_inside_its_cell():
    film = mi.load_dict({"type": "hdrfilm", "width": 8, "height": 8, "rfilter": {"type": "box"}})
    n, spp = 4, 2
    s = JitterPattern(n).band_samples(film, Band(0, 8, 0), n * n * spp, None, mi.UInt32(5))
    pos, pixel = np.array(s.pos).T, np.array(s.pixel)
    k = np.arange(len(pixel)) % (n * n)
    frac = (pos - np.stack([pixel % 8, pixel // 8], -1)) * n
    np.testing.assert_array_equal(np.floor(frac[:, 0]), k % n)
    np.testing.assert_array_equal(np.floor(frac[:, 1]), k // n)
    offsets = frac - np.floor(frac)
    assert 0.45 < offsets.mean() < 0.55 and offsets.std() > 0.2  # spread over the cells, not centred


def test_adaptive_refines_only_where_the_contrast_exceeds_the_threshold():
    scene = edge_scene({"type": "whitted", "aa": "adaptive", "aa_max_level": 2, "aovs": "rays"})
    img = render(scene)
    rays = img[..., 3]
    # Level 0 costs each pixel its centre and one corner (no lights: no shadow rays).
    col = (np.arange(RES) + 0.5) / RES
    x0, x1 = 1 - 2 * (col - 0.5 / RES), 1 - 2 * (col + 0.5 / RES)  # the pixel's view-x extent
    straddles = (x1 < -EDGE_X) & (x0 > -EDGE_X)
    # A pixel whose corners and centre all agree is not refined, even next to the edge. Level 0 costs
    # each pixel its centre and its top-left corner; the last column and row also pay the outer corners.
    base = np.full((RES, RES), 2.0)
    base[:, -1] += 1
    base[-1, :] += 1
    base[-1, -1] += 1
    assert (rays[:, ~straddles] == base[:, ~straddles]).all()
    assert (rays[:, straddles] > 2).all()
    # Where it refined (all the way, the edge crosses every level), it equals the 4 x 4 grid.
    grid = render(edge_scene({"type": "whitted", "aa": "grid", "aa_grid": 4}))[..., 0]
    np.testing.assert_allclose(img[:, straddles, 0], grid[:, straddles], atol=1e-6)
    assert int(rays.sum()) == scene.integrator().last_ray_count


def test_adaptive_equals_the_grid_where_it_refines_everywhere():
    # A sphere lit by a directional light: nothing random, so the sample values depend on position only.
    def scene(integrator):
        return mi.load_dict({
            "type": "scene", "integrator": integrator,
            "sensor": {"type": "perspective", "fov": 40, "film": {"type": "hdrfilm", "width": RES, "height": RES,
                                                                  "rfilter": {"type": "box"}, "pixel_format": "rgb"}},
            "ball": {"type": "sphere", "radius": 1.0, "center": [0.2, 0, 4], "bsdf": {"type": "diffuse"}},
            "sun": {"type": "directional", "direction": [0.3, -0.5, 1], "irradiance": 2.0},
        })
    everywhere = {"type": "whitted", "aa": "adaptive", "aa_max_level": 2, "aa_threshold": -1.0}
    a, g = render(scene(everywhere)), render(scene({"type": "whitted", "aa": "grid", "aa_grid": 4}))
    assert a.std() > 0.05
    np.testing.assert_allclose(a, g, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("aa", ["grid", "jitter", "adaptive"])
def test_passes_under_a_small_budget_give_the_same_image_bit_for_bit(aa):
    extra = {"ball": {"type": "sphere", "radius": 0.4, "bsdf": {"type": "dielectric"}},
             "sun": {"type": "directional", "direction": [0.2, -0.4, 1], "irradiance": 1.0}}
    one = edge_scene({"type": "whitted", "aa": aa, "aovs": "depth,rays"}, res=48, extra=extra)
    many = edge_scene({"type": "whitted", "aa": aa, "aovs": "depth,rays", "memory_budget": 0.2}, res=48, extra=extra)
    a, b = render(one, spp=2, seed=3), render(many, spp=2, seed=3)
    assert many.integrator().stats.passes > 4 * one.integrator().stats.passes / 3
    np.testing.assert_array_equal(a, b)


def test_sampler_mode_passes_give_the_same_image_statistically():
    one = edge_scene({"type": "whitted"}, res=64)
    many = edge_scene({"type": "whitted", "memory_budget": 0.5}, res=64)
    a, b = render(one, spp=16), render(many, spp=16)
    assert many.integrator().stats.passes > 4
    assert abs(a.mean() - b.mean()) < 2e-3
    np.testing.assert_allclose(a.mean(axis=0), b.mean(axis=0), atol=0.02)  # column profiles of the edge


@pytest.mark.parametrize("aa", ["grid", "adaptive"])
def test_a_progress_callback_that_asks_to_stop_cancels_after_the_current_pass(aa):
    scene = edge_scene({"type": "whitted", "aa": aa, "memory_budget": 0.2}, res=48)
    calls = []

    def progress(fraction):
        calls.append(fraction)
        return fraction > 0.1

    with pytest.raises(whitted_plugin.RenderCancelled) as info:
        scene.integrator().render(scene, progress=progress)
    assert 1 <= info.value.done < info.value.total
    assert calls == sorted(calls)


def test_ctrl_c_stops_the_cli_after_the_current_pass_and_writes_nothing(tmp_path):
    root = Path(__file__).resolve().parents[2]
    out = tmp_path / "big.exr"
    proc = subprocess.Popen(
        [sys.executable, "-m", "whitted_plugin.cli.main", "render", str(root / "usd_scenes" / "whitted_1980.xml"),
         "-o", str(out), "--resolution", "256x256", "--spp", "1024", "--memory-budget", "16M"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    err: list[str] = []
    reader = threading.Thread(target=lambda: err.extend(iter(lambda: proc.stderr.read(1), "")), daemon=True)
    reader.start()
    deadline = time.time() + 120
    # The bar appears after 0.5 s; the render (2,048 passes, tens of seconds) must still be running then.
    while time.time() < deadline and "rendering" not in "".join(err) and proc.poll() is None:
        time.sleep(0.05)
    assert proc.poll() is None, "the render ended before it could be interrupted: " + "".join(err)
    proc.send_signal(signal.SIGINT)
    proc.wait(timeout=120)
    reader.join(timeout=10)
    text = "".join(err)
    assert proc.returncode == 130, text
    assert "stopping after the current pass" in text and "no output was written" in text
    assert not out.exists() and not list(tmp_path.iterdir())


def test_rays_aov_sums_to_the_total_in_every_mode():
    extra = {"ball": {"type": "sphere", "radius": 0.4, "bsdf": {"type": "diffuse"}},
             "sun": {"type": "directional", "direction": [0.2, -0.4, 1], "irradiance": 1.0}}
    for aa in ("sampler", "grid", "jitter", "adaptive"):
        scene = edge_scene({"type": "whitted", "aa": aa, "aovs": "rays"}, extra=extra)
        img = render(scene, spp=2)
        assert int(img[..., 3].sum()) == scene.integrator().last_ray_count, aa

