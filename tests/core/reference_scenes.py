"""Scenes and helpers for comparing ``whitted`` with Mitsuba's own integrators."""

from __future__ import annotations

import math

import mitsuba as mi
import numpy as np


def register_no_sample_bsdf() -> str:
    """The BSDF wrapper that leaves Mitsuba's ``path`` with Whitted's transport
    (:mod:`whitted_plugin.reference`; docs/mitsuba.md, 'The Whitted-transport wrapper'): registered
    for the active variant, its plugin name returned."""
    from whitted_plugin import reference

    return reference.register()


def glass_mirror_scene(integrator: dict, *, wrap_floor: bool, res: int = 48, drop=()) -> mi.Scene:
    """A diffuse floor, a glass and a mirror sphere, a point and a directional light."""
    floor = {"type": "diffuse", "reflectance": {"type": "checkerboard",
                                                "color0": {"type": "rgb", "value": [0.8, 0.2, 0.1]},
                                                "color1": {"type": "rgb", "value": [0.8, 0.8, 0.2]},
                                                "to_uv": mi.ScalarTransform4f().scale(6)}}
    if wrap_floor:
        floor = {"type": register_no_sample_bsdf(), "nested": floor}
    scene = {
        "type": "scene",
        "integrator": integrator,
        "sensor": {
            "type": "perspective", "fov": 45,
            "to_world": mi.ScalarTransform4f().look_at(origin=[0, 1.5, -4.5], target=[0, 0.7, 0], up=[0, 1, 0]),
            "film": {"type": "hdrfilm", "width": res, "height": res, "rfilter": {"type": "box"},
                     "pixel_format": "rgb"},
        },
        "floor": {"type": "rectangle", "to_world": mi.ScalarTransform4f().rotate([1, 0, 0], -90).scale(4),
                  "bsdf": floor},
        "glass": {"type": "sphere", "center": [-0.7, 0.8, -0.3], "radius": 0.8,
                  "bsdf": {"type": "dielectric", "int_ior": 1.5}},
        "mirror": {"type": "sphere", "center": [0.9, 0.9, 1.0], "radius": 0.9,
                   "bsdf": {"type": "conductor"}},
        "point": {"type": "point", "position": [1.5, 4.0, -2.0], "intensity": 25.0},
        "sun": {"type": "directional", "direction": [0.3, -1.0, 0.4], "irradiance": 1.5},
    }
    return mi.load_dict({k: v for k, v in scene.items() if k not in drop})


def render_rgb(scene: mi.Scene, spp: int, seed: int = 0, integrator=None) -> np.ndarray:
    return np.array(mi.render(scene, spp=spp, seed=seed, integrator=integrator))[..., :3]


def moment_render(scene: mi.Scene, nested: dict, spp: int, seed: int = 0):
    """Per-pixel mean and variance of one sample, in CIE XYZ, from Mitsuba's ``moment`` integrator.

    (Mitsuba stores spectral AOVs as XYZ; compare RGB images through :func:`to_xyz`.)
    """
    integ = mi.load_dict({"type": "moment", "nested": nested})
    img = np.array(mi.render(scene, spp=spp, seed=seed, integrator=integ))
    mean, m2 = img[..., 3:6], img[..., 6:9]
    return mean, np.maximum(m2 - mean**2, 0.0)


def to_xyz(rgb: np.ndarray) -> np.ndarray:
    """Linear sRGB to CIE XYZ with Mitsuba's own matrix."""
    flat = rgb.reshape(-1, 3)
    xyz = mi.srgb_to_xyz(mi.Color3f(flat[:, 0], flat[:, 1], flat[:, 2]))
    return np.array(xyz).T.reshape(rgb.shape)


def sidak_z_test(mean, var, ref, spp: int, alpha: float = 0.01, min_hits: float = 10.0):
    """Per-pixel two-sided Z-test of ``ref`` against ``spp`` samples of mean ``mean`` and variance ``var``.

    As Mitsuba's own render tests: z = |mean - ref| sqrt(spp / var), p-values Sidak-corrected over the
    tested pixel-channels. The normal approximation behind the test needs several contributing
    samples: ``path`` picks a dielectric's lobes with probability F, so chains of internal
    reflections are rare events that a finite reference sees a few times or not at all. The
    number of contributing samples is estimated as ``spp mean^2 / var`` (exact when they contribute
    alike); pixel-channels below ``min_hits`` are not Z-tested but returned for a separate bound.
    Returns (passed, corrected p-value of the worst pixel-channel, number tested, unresolved mask).
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        hits = np.where(var > 0, spp * mean**2 / var, 0.0)
    resolved = hits >= min_hits
    z = np.abs(mean - ref)[resolved] * np.sqrt(spp / var[resolved])
    p_min = min((math.erfc(v / math.sqrt(2)) for v in z.ravel()), default=1.0)
    n = int(resolved.sum())
    p_corrected = 1.0 - (1.0 - p_min) ** n
    return p_corrected >= alpha, p_corrected, n, ~resolved
