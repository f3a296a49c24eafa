"""Rendering for the validation cases: the renderer under test and Mitsuba's reference integrators.

Everything that touches Mitsuba lives here, so the references stay free of it. Large renders are
split into passes of at most :data:`MAX_LANES` samples (one wavefront each: docs/mitsuba.md,
'Memory: one wavefront') and their moments combined.
"""

from __future__ import annotations

from dataclasses import dataclass

import drjit as dr
import mitsuba as mi
import numpy as np

import whitted_plugin
from whitted_plugin import reference
from whitted_plugin.reference import with_integrator

MAX_LANES = 1 << 22  # samples per wavefront: 4M lanes keep each float array at 16 MiB
NOSAMPLE = reference.NAME  # the Whitted-transport wrapper of whitted_plugin.reference


def ensure_variant() -> str:
    """The CPU/GPU variant the plugins are registered for, and the Whitted-transport wrapper registered too."""
    variant = mi.variant() or whitted_plugin.set_variant()
    reference.register()
    return variant


@dataclass
class Image:
    pixels: np.ndarray  # (H, W, C) float32
    channels: list[str]
    seconds: float

    def channel(self, *names: str) -> np.ndarray:
        idx = [self.channels.index(n) for n in names]
        return self.pixels[..., idx] if len(idx) > 1 else self.pixels[..., idx[0]]

    @property
    def rgb(self) -> np.ndarray:
        return self.channel("R", "G", "B")


def _channels(scene: mi.Scene, count: int) -> list[str]:
    film = scene.sensors()[0].film()
    base = ["R", "G", "B"] + (["A"] if mi.has_flag(film.flags(), mi.FilmFlags.Alpha) else [])
    names = base + list(scene.integrator().aov_names())
    return names if len(names) == count else [f"C{i}" for i in range(count)]


def render(scene_dict: dict, spp: int, seed: int = 0) -> Image:
    """One render of a scene dictionary (its integrator, its sensor), all channels."""
    import time

    ensure_variant()
    scene = mi.load_dict(scene_dict)
    t0 = time.perf_counter()
    img = mi.render(scene, spp=spp, seed=seed)
    dr.eval(img)
    pixels = np.array(img, dtype=np.float32)
    return Image(pixels, _channels(scene, pixels.shape[2]), time.perf_counter() - t0)


@dataclass
class Moments:
    """Per-pixel mean and per-sample variance of an estimator, from ``spp`` samples per pixel."""

    mean: np.ndarray
    var: np.ndarray
    spp: int
    seconds: float


def render_moments(scene_dict: dict, nested: dict, spp: int, seed: int = 0) -> Moments:
    """Mean and variance per pixel with Mitsuba's ``moment`` integrator around ``nested``.

    Split into passes of equal spp (independent seeds) when one wavefront would exceed
    :data:`MAX_LANES`; the first and second moments of equal-sized passes average exactly.
    """
    ensure_variant()
    scene = mi.load_dict(with_integrator(scene_dict, {"type": "moment", "nested": nested}))
    return _moments(scene, scene.integrator(), spp, seed)


def scene_moments(scene: mi.Scene, nested: mi.Integrator, spp: int, seed: int = 0) -> Moments:
    """:func:`render_moments` for a scene already loaded: ``nested`` (a loaded integrator, the
    scene's own or another) inside a ``moment`` integrator, the scene left as it is."""
    ensure_variant()
    return _moments(scene, mi.load_dict({"type": "moment", "nested": nested}), spp, seed)


def _moments(scene: mi.Scene, integrator: mi.Integrator, spp: int, seed: int) -> Moments:
    import time

    w, h = scene.sensors()[0].film().crop_size()
    per_pass = max(1, min(spp, MAX_LANES // (w * h)))
    passes = -(-spp // per_pass)
    per_pass = -(-spp // passes)
    names = list(integrator.aov_names())
    i_m1 = [names.index(f"nested.{c}") for c in "XYZ"]
    i_m2 = [names.index(f"m2_nested.{c}") for c in "XYZ"]
    t0 = time.perf_counter()
    m1 = np.zeros((h, w, 3))
    m2 = np.zeros((h, w, 3))
    for k in range(passes):
        img = mi.render(scene, integrator=integrator, spp=per_pass, seed=seed * 100003 + k)
        arr = np.array(img, dtype=np.float64)
        base = arr.shape[2] - len(names)
        m1 += arr[..., [base + i for i in i_m1]]
        m2 += arr[..., [base + i for i in i_m2]]
    n = per_pass * passes
    m1 /= passes
    m2 /= passes
    var = np.maximum(m2 - m1 * m1, 0.0) * n / max(n - 1, 1)
    return Moments(m1.astype(np.float32), var.astype(np.float32), n, time.perf_counter() - t0)


# -- scene pieces ---------------------------------------------------------------------------------


def transform(matrix: np.ndarray) -> mi.ScalarTransform4f:
    return mi.ScalarTransform4f(np.asarray(matrix, dtype=np.float32))


def sensor(camera, width: int, height: int, sampler: dict, alpha: bool = False) -> dict:
    """A Mitsuba sensor with exactly the geometry of a :class:`validation.references.Camera`."""
    d = {
        "to_world": transform(camera.matrix()),
        "near_clip": camera.near,
        "far_clip": 1e4,
        "sampler": sampler,
        "film": {"type": "hdrfilm", "width": width, "height": height, "rfilter": {"type": "box"},
                 "pixel_format": "rgba" if alpha else "rgb", "sample_border": False},
    }
    if camera.half_width is None:
        d.update(type="perspective", fov=camera.fov_x, fov_axis="x")
    else:
        d.update(type="orthographic")
    return d


def centre_sampler(n: int = 1) -> dict:
    """Samples at the centres of an n x n grid of pixel strata (n = 1: the pixel centre)."""
    return {"type": "stratified", "sample_count": n * n, "jitter": False}


def rgb(value) -> dict:
    return {"type": "rgb", "value": [float(v) for v in value]}


def envmap(bitmap: np.ndarray) -> dict:
    return {"type": "envmap", "bitmap": mi.Bitmap(np.ascontiguousarray(bitmap, dtype=np.float32))}


def plane_y0(half: float, bsdf: dict) -> dict:
    """The square |x|, |z| <= half in the plane y = 0, normal +y."""
    m = np.diag([half, half, half, 1.0])
    rot = np.array([[1, 0, 0, 0], [0, 0, 1, 0], [0, -1, 0, 0], [0, 0, 0, 1]], float)  # z -> +y
    return {"type": "rectangle", "to_world": transform(rot @ m), "bsdf": bsdf}


def envmap_probe(env: dict, directions: np.ndarray) -> np.ndarray:
    """Mitsuba's ``envmap`` radiance along ``directions`` (checks a bitmap's parametrisation)."""
    ensure_variant()
    emitter = mi.load_dict(env)
    si = dr.zeros(mi.SurfaceInteraction3f, len(directions))
    d = -np.asarray(directions, dtype=np.float32)
    si.wi = mi.Vector3f(d[:, 0], d[:, 1], d[:, 2])
    return np.array(emitter.eval(si)).T if np.array(emitter.eval(si)).shape[0] == 3 else np.array(emitter.eval(si))
