"""Mitsuba's ``path`` made to compute exactly Whitted's transport: the reference for ``whitted``.

Whitted's transport at a surface point is: the light arriving straight from the emitters, weighted
by the BSDF (its smooth lobes: diffuse, Blinn-Phong), plus the radiance of the mirror and
refraction directions (the BSDF's delta lobes), followed recursively. It leaves out light
reaching a smooth lobe from other surfaces (diffuse interreflection, caustics).

``path`` estimates the full rendering equation with two strategies per bounce: emitter sampling
(``eval`` of the BSDF towards a sampled light point, MIS-weighted against the BSDF's ``pdf``) and
BSDF sampling (``sample``, continuing the path). The wrapper :data:`NAME` around every BSDF of a
scene (:func:`whittedize`) changes only what those two strategies see:

* ``eval`` is the wrapped BSDF's, so emitter sampling lights the smooth lobes exactly as Whitted's
  shadow rays do (with delta lights it is the same single evaluation);
* ``sample`` draws only from the wrapped BSDF's delta lobes, with their own weights, and returns
  weight 0 where the BSDF has none: the path continues along the mirror and refraction chains and
  nowhere else, so a smooth lobe never gathers indirect light;
* ``pdf`` is 0: no smooth-lobe direction can be produced by BSDF sampling, so emitter samples take
  the full MIS weight and are not double-counted (with delta lights only the pdf is never read).

With glossy rays (the wrapper's ``glossy`` property, for ``whitted``'s ``glossy_depth``),
``sample`` also draws the wrapped BSDF's glossy lobes (only for BSDFs whose glossy lobes can be
sampled alone, :func:`~whitted_plugin.integrators.glossy.spawns_glossy`), with their weights but
pdf 0: ``path`` then weights the emission such a path finds next by 0, so the light reaching a
glossy lobe straight from an emitter is the emitter samples' alone (``eval`` is the whole BSDF,
``pdf`` still 0), and what the glossy direction sees beyond its first emission (lit surfaces,
mirrors, more glossy lobes) is the BSDF samples'. Where every smooth lobe of the BSDF is glossy
(``roughconductor``, ``roughdielectric``), ``pdf`` is the glossy lobes' and the sampled pdf is
kept: ``path``'s own MIS then splits the emitted light between its two strategies exactly (nothing
diffuse is left for the emitter samples alone), with much less noise where a sharp lobe sees a
bright emitter that the emitter samples rarely pick. That is the same integral ``whitted`` splits
between its shadow and glossy rays by MIS, estimated differently; with ``glossy_depth >=
max_depth`` every hit of both samples its glossy lobes, so the transports are the same.

What is left is Whitted's recursion, estimated without bias; with ``max_depth`` one more than
``whitted``'s (``path`` counts the emitter connection as a bounce) and Russian roulette pushed
past it, the two integrators converge to the same image. The validation suite
(``mitsuba_path_*`` cases), the tests and the benchmark's item 3 compare against it.

:func:`whitted_bsdf_scene` is the scene the validation and the benchmark share for it: whitted_bsdf
surfaces with constant and Fresnel weights, a tinted mirror and a Blinn-Phong floor, a point and a
spot light.
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi
import numpy as np

from .integrators import principled
from .integrators.glossy import GLOSSY, resolve_depth, spawns_glossy
from .registry import register as register_plugins

NAME = "whitted_delta_only"
_defined: dict[str, type] = {}


def register() -> str:
    """Register the wrapper (and the whitted plugins) for the active variant; returns its plugin name."""
    register_plugins()
    variant = mi.variant()
    if variant not in _defined:
        cls = _define()
        _defined[variant] = cls
        mi.register_bsdf(NAME, lambda props: cls(props))
    return NAME


def _define() -> type:
    class DeltaOnly(mi.BSDF):
        """Wraps a BSDF so that Mitsuba's ``path`` computes Whitted's transport (see the module).

        ``eval`` is the wrapped BSDF's (light sampling still lights the smooth lobes), ``sample``
        only ever returns the wrapped BSDF's delta lobes (the mirror and refraction chains; weight 0
        when it has none), and ``pdf`` is 0: a smooth lobe is never sampled, so emitter samples must
        get the full MIS weight. (With delta lights only, the pdf is never read.)
        """

        def __init__(self, props: mi.Properties):
            super().__init__(props)
            self.nested = props["nested"]
            self.m_flags = self.nested.flags()
            self.m_components = [self.nested.flags(i) for i in range(self.nested.component_count())]
            self.glossy = bool(props.get("glossy", False)) and spawns_glossy(self.nested)
            self.types = int(mi.BSDFFlags.Delta) | (GLOSSY if self.glossy else 0)
            self.delta = mi.has_flag(self.m_flags, mi.BSDFFlags.Delta) or self.glossy
            # Every smooth lobe glossy (no diffuse one): path's own MIS splits the light exactly (see the module).
            self.mis = self.glossy and not any(int(f) & int(mi.BSDFFlags.Diffuse) for f in self.m_components)
            # principled ignores the context: every lobe's sample, weighted by its glossy part (as whitted's
            # rays); without a diffuse part its pdf is the glossy rays' own and path's MIS splits the light exactly.
            self.principled = self.glossy and principled.is_principled(self.nested)
            self.mis = self.mis or (self.principled and principled.diffuse_free(self.nested))

        def sample(self, ctx, si, sample1, sample2, active=True):
            if not self.delta:
                return dr.zeros(mi.BSDFSample3f), mi.Color3f(0.0)
            sub = mi.BSDFContext(ctx.mode, ctx.type_mask & self.types, ctx.component)
            bs, w = self.nested.sample(sub, si, sample1, sample2, active)
            ok = active & mi.has_flag(bs.sampled_type, mi.BSDFFlags.Delta)
            if self.glossy:  # pdf 0 unless self.mis: the emission it finds is the emitter samples' (see the module)
                glossy = active & ~ok & ((mi.UInt32(bs.sampled_type) & GLOSSY) != 0) & (bs.pdf > 0)
                if self.principled:
                    glossy = active & (bs.pdf > 0)
                    f = w * bs.pdf - principled.diffuse_part(self.nested, si, bs.wo, glossy)
                    w = dr.maximum(f, 0.0) / dr.maximum(bs.pdf, 1e-30)
                if not self.mis:
                    bs.pdf = dr.select(glossy, 0.0, bs.pdf)
                ok |= glossy
            return bs, dr.select(ok, w, 0.0)

        def eval(self, ctx, si, wo, active=True):
            return self.nested.eval(ctx, si, wo, active)

        def pdf(self, ctx, si, wo, active=True):
            if not self.mis:
                return mi.Float(0.0)
            return self.nested.pdf(mi.BSDFContext(ctx.mode, ctx.type_mask & self.types, ctx.component), si, wo, active)

        def eval_pdf(self, ctx, si, wo, active=True):
            return self.nested.eval(ctx, si, wo, active), self.pdf(ctx, si, wo, active)

        def eval_diffuse_reflectance(self, si, active=True):
            return self.nested.eval_diffuse_reflectance(si, active)

        def to_string(self):
            return f"DeltaOnly[{self.nested}]"

    return DeltaOnly


def wrap(bsdf: dict | mi.BSDF, glossy: bool = False) -> dict:
    """One BSDF (a dictionary or a loaded plugin) inside the wrapper; ``glossy``: sample its glossy
    lobes too (``whitted`` with glossy rays at every hit)."""
    register()
    out = {"type": NAME, "nested": mi.load_dict(bsdf) if isinstance(bsdf, dict) else bsdf}
    if glossy:
        out["glossy"] = True
    return out


def whittedize(scene: dict, glossy: bool = False) -> dict:
    """The scene dictionary with every shape's BSDF wrapped in :data:`NAME` (for ``path`` = Whitted;
    ``glossy``: = Whitted with ``glossy_depth >= max_depth``)."""
    out = {}
    for key, value in scene.items():
        if isinstance(value, dict) and "bsdf" in value:
            value = dict(value, bsdf=wrap(value["bsdf"], glossy))
        out[key] = value
    return out


def with_integrator(scene: dict, integrator: dict) -> dict:
    """The scene dictionary with its integrator replaced."""
    out = dict(scene)
    out["integrator"] = integrator
    return out


# -- the shared comparison scene -------------------------------------------------------------------

CAMERA = {"origin": (0.0, 2.2, -5.0), "target": (0.0, 0.6, 0.0), "up": (0.0, 1.0, 0.0), "fov_x": 42.0}


def _transform(matrix) -> mi.ScalarTransform4f:
    return mi.ScalarTransform4f(np.asarray(matrix, dtype=np.float32))


def _normalize(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def camera_matrix(origin, target, up) -> np.ndarray:
    """Camera-to-world in float64, columns (left, up, forward, origin): ``left = up x forward``."""
    f = _normalize(np.asarray(target, float) - np.asarray(origin, float))
    left = _normalize(np.cross(np.asarray(up, float), f))
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = left, np.cross(f, left), f, origin
    return m


def _rgb(value) -> dict:
    return {"type": "rgb", "value": [float(v) for v in value]}


def _plane_y0(half: float, bsdf: dict) -> dict:
    """The square |x|, |z| <= half in the plane y = 0, normal +y."""
    m = np.diag([half, half, half, 1.0])
    rot = np.array([[1, 0, 0, 0], [0, 0, 1, 0], [0, -1, 0, 0], [0, 0, 0, 1]], float)  # z -> +y
    return {"type": "rectangle", "to_world": _transform(rot @ m), "bsdf": bsdf}


def whitted_bsdf_scene(width: int) -> dict:
    """whitted_bsdf surfaces (constant weights k_s 0.3, k_t 0.6, eta 1.5; exact Fresnel, eta 1.33; a
    tinted mirror; a Blinn-Phong floor), a point and a spot light; ``width`` x ``width`` pixels,
    box filter, independent sampler, no integrator (add one with :func:`with_integrator`)."""
    sensor = {
        "type": "perspective", "fov": CAMERA["fov_x"], "fov_axis": "x",
        "to_world": _transform(camera_matrix(CAMERA["origin"], CAMERA["target"], CAMERA["up"])),
        "near_clip": 1e-3, "far_clip": 1e4, "sampler": {"type": "independent"},
        "film": {"type": "hdrfilm", "width": width, "height": width, "rfilter": {"type": "box"},
                 "pixel_format": "rgb", "sample_border": False},
    }
    spot = mi.ScalarTransform4f().look_at([-2.5, 3.5, -2.0], [-0.5, 0.0, 0.5], [0, 1, 0])
    return {
        "type": "scene",
        "sensor": sensor,
        "floor": _plane_y0(6.0, {"type": "whitted_bsdf", "diffuse_reflectance": _rgb([0.55, 0.55, 0.5]),
                                 "exponent": 20.0}),
        "constant": {"type": "sphere", "center": [0.9, 0.8, 0.4], "radius": 0.8,
                     "bsdf": {"type": "whitted_bsdf", "diffuse_reflectance": _rgb([0.1, 0.1, 0.1]),
                              "specular_reflectance": _rgb([0.2, 0.2, 0.2]), "reflectivity": 0.3,
                              "transmittance": 0.6, "eta": 1.5, "fresnel": False}},
        "fresnel": {"type": "sphere", "center": [-0.9, 0.6, -0.4], "radius": 0.6,
                    "bsdf": {"type": "whitted_bsdf", "diffuse_reflectance": 0.0, "specular_reflectance": 0.0,
                             "reflectivity": 1.0, "transmittance": 1.0, "eta": 1.33, "fresnel": True}},
        "mirror": {"type": "sphere", "center": [-0.2, 0.35, 1.6], "radius": 0.35,
                   "bsdf": {"type": "whitted_bsdf", "diffuse_reflectance": _rgb([0.3, 0.05, 0.05]),
                            "reflectivity": 0.7}},
        "lamp": {"type": "point", "position": [1.0, 4.0, -1.5], "intensity": _rgb([18, 18, 18])},
        "spot": {"type": "spot", "to_world": _transform(np.asarray(spot.matrix)),
                 "intensity": _rgb([30, 26, 22]), "cutoff_angle": 35.0},
    }


ROUGH_BSDFS = {
    "conductor": {"type": "roughconductor", "alpha": 0.2},
    "dielectric": {"type": "roughdielectric", "alpha": 0.2},
    "plastic": {"type": "roughplastic", "alpha": 0.2, "diffuse_reflectance": _rgb([0.2, 0.3, 0.6])},
}


# whitted_bsdf with its Phong lobe as a glossy lobe: diffuse + Phong, Phong over Fresnel glass, Phong alone.
PHONG_BSDFS = {
    "phong_diffuse": {"type": "whitted_bsdf", "diffuse_reflectance": _rgb([0.2, 0.3, 0.6]),
                      "specular_reflectance": 0.4, "exponent": 30.0, "glossy_reflection": True},
    "phong_glass": {"type": "whitted_bsdf", "diffuse_reflectance": 0.0, "specular_reflectance": 0.3,
                    "exponent": 60.0, "reflectivity": 1.0, "transmittance": 1.0, "eta": 1.5, "fresnel": True,
                    "glossy_reflection": True},
    "phong_metal": {"type": "whitted_bsdf", "diffuse_reflectance": 0.0, "specular_reflectance": _rgb([0.9, 0.7, 0.4]),
                    "exponent": 40.0, "glossy_reflection": True},
}


def glossy_scene(width: int, height: int, bsdfs: dict | None = None) -> dict:
    """The glossy rays' comparison scene: a rough conductor, dielectric and plastic sphere (GGX, alpha
    0.2; or the three ``bsdfs``, e.g. :data:`PHONG_BSDFS`) side by side on a checkered diffuse floor,
    lit by a point light, a small area light and a constant environment (every kind of emitter the
    glossy rays' MIS weights treat); box filter, independent sampler, no integrator. The conductor
    (the last BSDF) is on the right of the frame, the plastic (the first) on the left."""
    sensor = {
        "type": "perspective", "fov": 55,
        "to_world": mi.ScalarTransform4f().look_at([0, 1.2, -4.2], [0, 0.6, 0], [0, 1, 0]),
        "sampler": {"type": "independent"},
        "film": {"type": "hdrfilm", "width": width, "height": height, "rfilter": {"type": "box"},
                 "pixel_format": "rgb", "sample_border": False},
    }
    checker = {"type": "checkerboard", "color0": 0.2, "color1": 0.8, "to_uv": mi.ScalarTransform3f().scale(8)}
    scene = {
        "type": "scene", "sensor": sensor,
        "floor": _plane_y0(5.0, {"type": "diffuse", "reflectance": checker}),
        "lamp": {"type": "point", "position": [2, 4, -2], "intensity": 30.0},
        "panel": {"type": "rectangle", "emitter": {"type": "area", "radiance": 6.0},
                  "to_world": mi.ScalarTransform4f().translate([-1.5, 2.5, -1]).rotate([1, 0, 0], 90).scale(0.6)},
        "sky": {"type": "constant", "radiance": 0.3},
    }
    bsdfs = ROUGH_BSDFS if bsdfs is None else bsdfs
    for x, name in zip((-1.7, 0.0, 1.7), bsdfs, strict=True):
        scene[name] = {"type": "sphere", "center": [x, 0.8, 0.0], "radius": 0.75, "bsdf": bsdfs[name]}
    return scene


def glossy_overrides(scene: mi.Scene) -> dict:
    """The ``whitted`` settings under which ``path`` with the glossy wrapper computes the transport
    of ``scene``'s ``whitted`` integrator: glossy rays at every hit (``glossy_depth`` = ``max_depth``),
    one per hit (so the tree does not grow); ``{}`` when it spawns no glossy rays in that scene."""
    integrator = scene.integrator()
    glossy, c = integrator.wavefront.lighting.glossy, integrator.config
    if glossy is None or not any(spawns_glossy(b) for b in integrator.scene_lobes(scene).bsdfs):
        return {}
    wanted = {"glossy_depth": glossy.max_depth, "glossy_samples": 1}
    return {} if glossy.depth >= glossy.max_depth and c.glossy_samples == 1 else wanted


def wraps_glossy(config) -> bool:
    """Whether ``path``'s wrapper must sample glossy lobes to match ``whitted`` with ``config``."""
    return resolve_depth(config.glossy_depth, config.shading) > 0
