"""Every Mitsuba 3.9 sensor, sampler, film and reconstruction filter, rendered with ``whitted`` and
compared with Mitsuba's ``direct`` (the reference for a direct-only scene: a diffuse sphere on a
diffuse floor, a point light and an area light), or refused at load with a message naming it.

Means are compared within their noise: each side is rendered with several seeds, and the
difference of the means must be within a few standard errors (or a small fraction of the mean,
for the deterministic patterns, whose error is quadrature error rather than noise).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

import whitted_plugin
from whitted_plugin import backend

T = mi.ScalarTransform4f
W, H = 24, 16

SENSORS = ["perspective", "thinlens", "orthographic", "radiancemeter", "irradiancemeter", "distant", "batch"]
SAMPLERS = ["independent", "stratified", "multijitter", "orthogonal", "ldsampler"]
FILMS = ["hdrfilm", "specfilm"]
RFILTERS = ["box", "tent", "gaussian", "mitchell", "catmullrom", "lanczos"]
METERS = ("radiancemeter", "irradiancemeter", "distant")  # sensors with a 1 x 1 film
# Refused at load, and the words the message must hold (the plugin's name).
REFUSED = {"specfilm": "SpecFilm"}  # Mitsuba's own refusal: spectral variants only (whitted is RGB)


def sensor_dict(kind: str, film: dict, sampler: dict, aperture: float = 0.25) -> dict | None:
    cam = T().look_at(origin=[0, 0.5, -5], target=[0, 0, 0], up=[0, 1, 0])
    if kind in METERS:
        film = {**film, "width": 1, "height": 1}
    common = {"film": film, "sampler": sampler}
    if kind == "perspective":
        return {"type": "perspective", "fov": 35, "to_world": cam, **common}
    if kind == "thinlens":
        return {"type": "thinlens", "fov": 35, "to_world": cam, "aperture_radius": aperture,
                "focus_distance": 12.0, **common}
    if kind == "orthographic":
        return {"type": "orthographic", "to_world": cam @ T().scale([1.6, 1.6, 1]), **common}
    if kind == "radiancemeter":  # looks at a floor point lit by both lights
        return {"type": "radiancemeter", "origin": [2, 0.5, -4], "direction": [0, -1.5, 2.5], **common}
    if kind == "distant":  # parallel rays over the scene's bounding disk
        return {"type": "distant", "direction": [0, -0.6, 1], **common}
    if kind == "batch":
        film = {**film, "width": 2 * film["width"]}
        return {"type": "batch", "film": film, "sampler": sampler,
                "a": {"type": "perspective", "fov": 35, "to_world": cam},
                "b": {"type": "orthographic", "to_world": cam @ T().scale([1.6, 1.6, 1])}}
    return None  # irradiancemeter: attached to a shape (see scene_dict)


def scene_dict(integrator: dict, sensor: str = "perspective", sampler: str = "independent", spp: int = 16,
               film: str = "hdrfilm", rfilter: str = "box", lights: str = "both", aperture: float = 0.25,
               **film_extra) -> dict:
    film_d = {"type": film, "width": W, "height": H, "rfilter": {"type": rfilter}, **film_extra}
    if film == "hdrfilm":
        film_d.setdefault("pixel_format", "rgb")
    sampler_d = {"type": sampler, "sample_count": spp}
    diffuse = {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.8, 0.5, 0.3]}}
    d = {"type": "scene", "integrator": integrator,
         "sphere": {"type": "sphere", "radius": 1.0, "bsdf": diffuse},
         "floor": {"type": "rectangle", "to_world": T().translate([0, -1, 0]).rotate([1, 0, 0], -90).scale(4),
                   "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.5, 0.5, 0.5]}}}}
    s = sensor_dict(sensor, film_d, sampler_d, aperture)
    if s is not None:
        d["sensor"] = s
    else:  # a small patch on the floor, facing up, that sees the area light, the sphere and the sky
        patch = T().translate([2, -0.99, -1.5]).rotate([1, 0, 0], -90).scale(0.05)
        d["meter"] = {"type": "rectangle", "to_world": patch,
                      "sensor": {"type": "irradiancemeter", "film": {**film_d, "width": 1, "height": 1},
                                 "sampler": sampler_d}}
    if lights in ("both", "point"):
        d["point"] = {"type": "point", "position": [2, 3, -2], "intensity": {"type": "rgb", "value": [20, 20, 20]}}
    if lights in ("both", "area"):
        d["area"] = {"type": "rectangle", "to_world": T().translate([1.5, 3, -2]).rotate([1, 0, 0], 90).scale(0.7),
                     "emitter": {"type": "area", "radiance": {"type": "rgb", "value": [6, 6, 6]}}}
    return d


WHITTED = {"type": "whitted", "max_depth": 2}  # direct light only, as `direct` computes it
DIRECT = {"type": "direct"}


def means(scene: mi.Scene, spp: int, seeds, region=None) -> np.ndarray:
    """Per seed, the mean over the image (or ``region``, a boolean pixel mask) of R + G + B."""
    out = []
    for s in seeds:
        img = np.array(mi.render(scene, spp=spp, seed=s))[..., :3].sum(-1)
        out.append(img[region].mean() if region is not None else img.mean())
    return np.array(out)


def agree(name: str, ours: np.ndarray, ref: np.ndarray, floor: float = 0.004, z_max: float = 4.5) -> None:
    """Assert that two sets of per-seed means agree within noise (or within ``floor`` of the mean)."""
    a, b = ours.mean(), ref.mean()
    se = np.hypot(ours.std(ddof=1) / np.sqrt(len(ours)) if len(ours) > 1 else 0.0,
                  ref.std(ddof=1) / np.sqrt(len(ref)) if len(ref) > 1 else 0.0)
    z = abs(a - b) / se if se > 0 else np.inf
    rel = (a - b) / b if b else a
    print(f"{name}: whitted {a:.5f} reference {b:.5f} (rel {rel:+.4f}, {z:.2f} standard errors)")
    assert b > 0, f"{name}: the reference is black; the scene tests nothing"
    assert z < z_max or abs(rel) < floor, f"{name}: whitted {a:.5f} vs reference {b:.5f} (z = {z:.1f})"


def load(integrator: dict, **kw) -> mi.Scene:
    return mi.load_dict(scene_dict(integrator, **kw))


# ---------------------------------------------------------------------------------------------
# One test over every plugin: it matches `direct` within noise, or is refused naming itself.


def _plugins_of(kind: str) -> set[str]:
    folder = Path(mi.__file__).parent / "plugins"
    pm = mi.PluginManager.instance()
    names = set()
    for f in folder.glob("*.so"):
        try:
            if str(pm.plugin_type(f.stem)).endswith("." + kind):
                names.add(f.stem)
        except Exception:  # not a plugin this variant knows
            pass
    return names


@pytest.mark.parametrize(("kind", "listed"), [("Sensor", SENSORS), ("Sampler", SAMPLERS), ("Film", FILMS),
                                              ("ReconstructionFilter", RFILTERS)])
def test_the_lists_cover_every_plugin_mitsuba_ships(kind, listed):
    assert _plugins_of(kind) <= set(listed), f"untested {kind} plugins: {_plugins_of(kind) - set(listed)}"


CASES = ([("sensor", s, {"sensor": s}) for s in SENSORS]
         + [("sampler", s, {"sampler": s, "render_spp": 10}) for s in SAMPLERS]
         + [("film", f, {"film": f}) for f in FILMS]
         + [("rfilter", r, {"rfilter": r, "sample_border": True}) for r in RFILTERS])


@pytest.mark.parametrize(("kind", "name", "kw"), CASES, ids=[f"{k}={n}" for k, n, _ in CASES])
def test_every_plugin_matches_direct_or_is_refused_by_name(kind, name, kw):
    kw = dict(kw)
    spp = kw.pop("render_spp", 0)
    if name in REFUSED:
        with pytest.raises(Exception, match=REFUSED[name]) as e:
            load(WHITTED, **kw)
        print(f"{kind} {name}: refused at load: {str(e.value).splitlines()[0]}")
        return
    meter = name in METERS
    spp = spp or (256 if meter else 32)
    seeds = range(8 if meter else 3)
    ours = means(load(WHITTED, spp=spp, **kw), spp, seeds)
    ref_kw = {k: v for k, v in kw.items() if k != "sampler"}
    ref = means(load(DIRECT, **ref_kw), 4 * spp, seeds)
    agree(f"{kind} {name}", ours, ref)


# ---------------------------------------------------------------------------------------------
# The findings, one by one.


def test_radiancemeter_with_a_point_light_matches_direct():
    # Used to raise `jit_block_reduce(): invalid block size (size=1, block_size=4)`: the sensor
    # gives one ray for all samples, and the trace ran at width 1.
    ours = means(load(WHITTED, sensor="radiancemeter", lights="point", spp=4), 4, range(4))
    ref = means(load(DIRECT, sensor="radiancemeter", lights="point", spp=4), 4, range(4))
    agree("radiancemeter, point light", ours, ref)


_METER_SCRIPT = r"""
import json, sys
import mitsuba as mi
import numpy as np
import whitted_plugin
sys.path.insert(0, sys.argv[1])
from test_sensors_samplers_films import scene_dict, WHITTED, DIRECT
out = {}
for name, integ in [("render", WHITTED), ("sample", {"type": "moment", "nested": WHITTED}), ("direct", DIRECT)]:
    scene = mi.load_dict(scene_dict(integ, sensor=sys.argv[2], lights="area", spp=64))
    out[name] = [float(np.array(mi.render(scene, spp=1024, seed=s))[..., :3].sum()) for s in range(8)]
print(json.dumps(out))
"""


@pytest.mark.parametrize("sensor", ["radiancemeter", "irradiancemeter", "distant"])
def test_meters_with_an_area_light_render_in_a_subprocess_and_match_direct(sensor):
    # Used to abort the process (LLVM: `use of undefined value`): a width-1 ray traced with
    # per-sample keys through the area light's symbolic loop. In a subprocess, so that a
    # regression fails this test instead of killing the test run. Both the integrator's own
    # render() and sample() (through Mitsuba's `moment`) are covered.
    proc = subprocess.run([sys.executable, "-c", _METER_SCRIPT, str(Path(__file__).parent), sensor],
                          capture_output=True, text=True, timeout=600, env={**os.environ})
    assert proc.returncode == 0, f"{sensor} with an area light: exit {proc.returncode}\n{proc.stderr[-2000:]}"
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    ref = np.array(out["direct"])
    agree(f"{sensor}, area light, render()", np.array(out["render"]), ref)
    agree(f"{sensor}, area light, sample() via moment", np.array(out["sample"]), ref)


@pytest.mark.parametrize("aa", ["sampler", "grid", "jitter", "adaptive"])
@pytest.mark.parametrize("sensor", ["radiancemeter", "irradiancemeter"])
def test_meters_match_direct_in_every_aa_mode(sensor, aa):
    # The irradiancemeter's integrand is over directions (its aperture sample): grid and adaptive
    # give it only their fixed number of samples (32 x 32 here), so the means are compared over seeds.
    integ = {**WHITTED, "aa": aa, "aa_grid": 32, "aa_threshold": [-1.0, -1.0, -1.0], "aa_max_level": 5}
    ours = means(load(integ, sensor=sensor, spp=1024), 1024 if aa == "sampler" else 1, range(16))
    ref = means(load(DIRECT, sensor=sensor, spp=4096), 4096, range(16))
    agree(f"{sensor}, aa={aa}", ours, ref)


def test_irradiancemeter_gives_irradiance():
    # Only the area light reaches the meter (a point light cannot be hit by a ray, in `direct` too);
    # its irradiance is the integral of L cos(theta) over the light's solid angle, which for a small
    # light seen from far is L A cos(theta) cos(theta') / r^2.
    ours = means(load(WHITTED, sensor="irradiancemeter", lights="area", spp=256), 256, range(16))
    ref = means(load(DIRECT, sensor="irradiancemeter", lights="area", spp=256), 256, range(16))
    agree("irradiancemeter, area light", ours, ref)
    p, c, n, area, radiance = np.array([2, -0.99, -1.5]), np.array([1.5, 3, -2]), np.array([0, -1, 0]), 1.4**2, 6.0
    d = c - p
    r2 = d @ d
    cos_meter, cos_light = d[1] / np.sqrt(r2), -(d @ n) / np.sqrt(r2)
    closed = 3 * radiance * area * cos_meter * cos_light / r2  # R + G + B
    print(f"irradiance from the area light: whitted {ours.mean():.4f}, small-light closed form {closed:.4f}")
    assert abs(ours.mean() - closed) / closed < 0.25  # the light is not small: only roughly


@pytest.mark.parametrize("sampler", SAMPLERS)
def test_any_sample_count_the_sampler_accepts_for_path_works(sampler):
    # `stratified` with 10 and `orthogonal` with 16 used to fail with 'sample_count should be a
    # multiple of samples_per_wavefront': the sampler rounds the count, as in Mitsuba's own render().
    whitted_scene = load(WHITTED, sampler=sampler, spp=4)
    path_scene = load({"type": "path", "max_depth": 2}, sampler=sampler, spp=4)
    integrator = whitted_scene.integrator()
    for spp in (1, 2, 3, 5, 10, 16):
        ref = np.array(mi.render(path_scene, spp=spp))  # what `path` accepts
        img = np.array(mi.render(whitted_scene, spp=spp))
        clone = whitted_scene.sensors()[0].sampler().clone()
        clone.set_sample_count(spp)
        kept = clone.sample_count()
        print(f"{sampler} spp {spp}: the sampler keeps {kept}; whitted {img.sum():.2f} path {ref.sum():.2f}")
        assert img.shape == ref.shape and np.isfinite(img).all()
        assert integrator.stats.samples == W * H * kept


def defocus_scene(integrator: dict, aperture: float, spp: int) -> mi.Scene:
    """A thin lens 5 units in front of a bright half-plane (x > 0), focused at 2.5 units: the edge's
    circle of confusion has a radius of ``aperture`` units there (about 7.6 pixels a unit)."""
    return mi.load_dict({
        "type": "scene", "integrator": integrator,
        "sensor": {"type": "thinlens", "fov": 35, "aperture_radius": aperture, "focus_distance": 2.5,
                   "to_world": T().look_at(origin=[0, 0, -5], target=[0, 0, 0], up=[0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": W, "height": H, "rfilter": {"type": "box"},
                            "pixel_format": "rgb"},
                   "sampler": {"type": "independent", "sample_count": spp}},
        "light": {"type": "rectangle", "to_world": T().translate([5, 0, 0]).rotate([0, 1, 0], 180).scale(5),
                  "emitter": {"type": "area", "radiance": 1.0}},
    })


def edge_width(images: list) -> int:
    """Columns of the seed-averaged column profile that are neither dark nor lit (the edge's width)."""
    profile = np.mean([img[..., 0].mean(0) for img in images], 0)
    return int(((profile > 0.05) & (profile < 0.95)).sum())


@pytest.mark.parametrize(("aa", "threshold", "min_width"), [
    ("sampler", None, 5), ("grid", None, 5), ("jitter", None, 5),
    # Whitted's contrast test sees 5 samples, each through its own lens point: in the blur's tails
    # they often agree and the cell stops early, so the edge stays narrower than a full grid's.
    ("adaptive", None, 4),
    ("adaptive", -1.0, 5),  # refined everywhere: the 8 x 8 grid
])
def test_thinlens_defocus_in_every_aa_mode(aa, threshold, min_width):
    # `adaptive` used to ignore the aperture (a pinhole image). Out of focus, a wide aperture
    # spreads the edge over about 2 x 3.8 pixels; a tiny one leaves it at most a pixel wide; the
    # mean is that of `sampler` mode within noise.
    integ = {**WHITTED, "aa": aa, "aa_grid": 4}
    if threshold is not None:
        integ["aa_threshold"] = [threshold] * 3
    spp = 16 if aa in ("sampler", "jitter") else 1
    seeds = range(4)
    sharp = [np.array(mi.render(defocus_scene(integ, 1e-4, spp), spp=spp, seed=s)) for s in seeds]
    blurred = [np.array(mi.render(defocus_scene(integ, 0.5, spp), spp=spp, seed=s)) for s in seeds]
    w0, w1 = edge_width(sharp), edge_width(blurred)
    print(f"aa={aa}: edge width {w0} columns with a pinhole-like aperture, {w1} with aperture 0.5")
    assert w0 <= 1 and w1 >= min_width
    ours = np.array([b[..., :3].sum(-1).mean() for b in blurred])
    ref = means(defocus_scene(WHITTED, 0.5, 64), 64, seeds)
    agree(f"thinlens aa={aa} vs sampler mode", ours, ref, floor=0.01)


@pytest.mark.parametrize("rfilter", RFILTERS)
def test_every_rfilter_matches_direct_on_the_border_pixels(rfilter):
    # The filter splats samples into neighbouring pixels, and with sample_border samples outside
    # the window splat into it: the outer ring of pixels shows whether both happen as in `direct`.
    ring = np.ones((H, W), bool)
    ring[2:-2, 2:-2] = False
    kw = {"rfilter": rfilter, "sample_border": True}
    ours = means(load(WHITTED, spp=64, **kw), 64, range(3), ring)
    ref = means(load(DIRECT, spp=256, **kw), 256, range(3), ring)
    agree(f"rfilter {rfilter}, border pixels", ours, ref)


def test_cuda_without_a_gpu_is_one_line_naming_the_variant():
    if backend.cuda_usable():
        pytest.skip("this machine has a CUDA device")
    before = mi.variant()
    with pytest.raises(backend.BackendError) as e:
        whitted_plugin.set_variant("cuda_ad_rgb")
    msg = str(e.value)
    print(msg)
    assert "\n" not in msg and "cuda_ad_rgb" in msg and "jit_init" not in msg
    assert mi.variant() == before


def test_eye_rays_stop_at_the_cameras_far_clip_as_direct_does():
    """A floor reaching past far_clip: beyond it the camera sees nothing (whitted traced eye rays to
    infinity, and a USD camera's clipping range lit a band of floor that path and direct leave black)."""
    T = mi.ScalarTransform4f
    d = {"type": "scene",
         "sensor": {"type": "perspective", "fov": 60, "far_clip": 4.0,
                    "to_world": T().look_at(origin=[0, 1, -3], target=[0, 0, 2], up=[0, 1, 0]),
                    "film": {"type": "hdrfilm", "width": 16, "height": 16, "rfilter": {"type": "box"},
                             "pixel_format": "rgb"},
                    "sampler": {"type": "stratified", "sample_count": 1, "jitter": False}},
         "floor": {"type": "rectangle", "to_world": T().rotate([1, 0, 0], -90).scale(20), "bsdf": {"type": "diffuse"}},
         "sun": {"type": "directional", "direction": [0, -1, 0.2], "irradiance": 1.0}}
    ours = np.array(mi.render(mi.load_dict({**d, "integrator": {"type": "whitted"}}), spp=1))
    ref = np.array(mi.render(mi.load_dict({**d, "integrator": {"type": "direct"}}), spp=1))
    assert (ref == 0).any() and (ref > 0).any()  # the clip plane crosses the floor in the image
    np.testing.assert_allclose(ours, ref, rtol=1e-5, atol=1e-7)


def _rows_put_by_the_block(film, values) -> np.ndarray:
    """The reference: the rows written through the block's own (filtered, atomic) put."""
    w, h = film.size
    pixel = dr.arange(mi.UInt32, w * h)
    pos = mi.Point2f(mi.Float(pixel % w), mi.Float(pixel // w)) + mi.Point2f(film.offset)
    film.block.put(pos, values)
    return np.array(film.block.tensor())


@pytest.mark.parametrize("rfilter", ["box", "gaussian"])
def test_rows_written_to_the_film_equal_the_blocks_own_put(rfilter):
    # A box filter's rows go straight into the block's tensor (no filter, no atomics); others are splatted.
    from whitted_plugin.integrators.film import Film

    sensor = mi.load_dict({"type": "perspective", "film": {"type": "hdrfilm", "width": 7, "height": 5,
                                                           "rfilter": {"type": rfilter}}})
    rng = np.random.default_rng(4)
    values = [mi.Float(rng.random(35, dtype=np.float32)) for _ in range(5)]  # R, G, B, weight, depth
    film = Film(sensor, ("depth",))
    film.put_rows(0, 2, [dr.gather(mi.Float, v, dr.arange(mi.UInt32, 14)) for v in values])
    film.put_rows(2, 5, [dr.gather(mi.Float, v, dr.arange(mi.UInt32, 21) + 14) for v in values])
    assert film.box == (rfilter == "box")
    written, reference = np.array(film.block.tensor()), _rows_put_by_the_block(Film(sensor, ("depth",)), values)
    if rfilter == "box":
        assert np.array_equal(written, reference)
    else:  # splatted into the neighbours by atomic additions, whose order varies in the last bit
        np.testing.assert_allclose(written, reference, rtol=1e-6)
