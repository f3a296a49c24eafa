"""Against Mitsuba's own integrators (item 2 of issue 6).

* ``direct`` on diffuse-only scenes with delta lights is deterministic once the camera rays are
  fixed: with samples at the strata centres both integrators see the same rays and must agree to
  float32 rounding.
* ``path`` on Whitted-equivalent scenes: every BSDF is wrapped so that ``path`` samples only its
  delta lobes (:func:`whitted_plugin.reference.whittedize`), which leaves Mitsuba's integrator
  computing exactly Whitted's transport. The two images must agree within noise, judged per pixel by the
  Z-test of Mitsuba's render tests (moments from the ``moment`` integrator, two-sided p-values,
  alpha 0.01 with Sidak's correction over all pixel-channels), and in the mean.
* Plain ``path`` on the same scene is shown beside it: the difference is Whitted's approximation
  (no diffuse interreflection, no caustics), not an error.
"""

from __future__ import annotations

import mitsuba as mi
import numpy as np

from whitted_plugin.reference import whitted_bsdf_scene as scene_whitted_bsdf
from whitted_plugin.reference import whittedize

from .. import references as ref
from .. import render as R
from ..case import Case, Comparison, Outcome, Quality
from ..metrics import (
    Metric,
    max_relative_error,
    mean_error_noise,
    mean_relative_error,
    signed_mean_relative_error,
    z_test,
)

CAMERA = ref.Camera(origin=(0.0, 2.2, -5.0), target=(0.0, 0.6, 0.0), fov_x=42.0)
ALPHA = 0.01
LIGHTS = ("lamp", "spot", "sun")


def _base(width: int, sampler: dict) -> dict:
    return {"type": "scene", "sensor": R.sensor(CAMERA, width, width, sampler)}


def _diffuse(rgb) -> dict:
    return {"type": "diffuse", "reflectance": R.rgb(rgb)}


def direct_scene(width: int) -> dict:
    s = _base(width, R.centre_sampler(2))
    s.update(
        floor=R.plane_y0(6.0, _diffuse([0.6, 0.6, 0.55])),
        ball=dict(type="sphere", center=[0.9, 0.8, 0.3], radius=0.8, bsdf=_diffuse([0.8, 0.3, 0.2])),
        glossy=dict(type="sphere", center=[-1.0, 0.6, -0.2], radius=0.6,
                    bsdf={"type": "whitted_bsdf", "diffuse_reflectance": R.rgb([0.2, 0.4, 0.7]), "exponent": 30.0}),
        lamp={"type": "point", "position": [1.5, 3.5, -1.5], "intensity": R.rgb([10, 10, 10])},
        spot={"type": "spot", "to_world": R.transform(np.asarray(
            mi.ScalarTransform4f().look_at([-2.5, 3.0, -1.0], [-0.8, 0.0, 0.3], [0, 1, 0]).matrix)),
            "intensity": R.rgb([25, 22, 18]), "cutoff_angle": 30.0},
        sun={"type": "directional", "direction": [0.3, -1.0, 0.4], "irradiance": R.rgb([0.6, 0.6, 0.7])},
    )
    return s


def against_direct(q: Quality) -> Outcome:
    scene = direct_scene(q.res)
    w = R.render(R.with_integrator(scene, {"type": "whitted", "max_depth": 1}), spp=4)
    # With several lights ``direct`` picks one at random per sample; with one it is deterministic.
    # Light transport is linear in the emitters, so the sum of one-light renders is the exact reference.
    lights = [k for k in LIGHTS if k in scene]
    parts = [R.render(R.with_integrator({k: v for k, v in scene.items() if k not in lights or k == light},
                                        {"type": "direct", "emitter_samples": 1, "bsdf_samples": 0}), spp=4)
             for light in lights]
    d = R.Image(sum(x.pixels for x in parts), parts[0].channels, sum(x.seconds for x in parts))
    peak = float(d.rgb.max())
    err = max_relative_error(w.rgb, d.rgb, np.ones(d.rgb.shape, bool), 1e-2 * peak)
    differ = np.abs(w.rgb - d.rgb).max(axis=2) > 1e-4 * peak
    return Outcome(
        metrics=[
            Metric("max |whitted - direct| / max(direct, 1% peak)", err, 1e-4, "<=",
                   "float32 rounding: the same rays, the same BSDF and emitter evaluations"),
            Metric("mean relative error", mean_relative_error(w.rgb, d.rgb), 1e-5, "<=", "float32 rounding"),
            Metric("pixels differing by more than 1e-4 of the peak", float(differ.sum()), None, "info",
                   "shadow-ray offsets can flip a sample exactly on a shadow edge", "px"),
        ],
        comparisons=[Comparison("diffuse, Blinn-Phong; point, spot and directional lights", w.rgb, d.rgb,
                                reference_label="sum of one-light Mitsuba direct renders")],
        notes=[f"whitted {w.seconds:.2f} s, direct {d.seconds:.2f} s at 4 spp"])


def scene_mitsuba_bsdfs(width: int) -> dict:
    s = _base(width, {"type": "independent"})
    s.update(
        floor=R.plane_y0(6.0, _diffuse([0.6, 0.6, 0.6])),
        mirror=dict(type="sphere", center=[0.9, 0.8, 0.6], radius=0.8, bsdf={"type": "conductor"}),
        glass=dict(type="sphere", center=[-0.9, 0.6, -0.4], radius=0.6, bsdf={"type": "dielectric", "int_ior": 1.5}),
        matte=dict(type="sphere", center=[-0.2, 0.35, 1.6], radius=0.35, bsdf=_diffuse([0.2, 0.7, 0.3])),
        lamp={"type": "point", "position": [1.0, 4.0, -1.5], "intensity": R.rgb([18, 18, 18])},
        sun={"type": "directional", "direction": [-0.4, -1.0, 0.5], "irradiance": R.rgb([0.5, 0.5, 0.6])},
    )
    return s


def path_comparison(w, p, what: str, reference_label: str, noise_se: float = 4.0, image=lambda x: x):
    """The metrics and images of whitted's moments ``w`` against path's ``p`` (both :class:`~..render.Moments`):
    the per-pixel Z-test with Sidak's correction, the mean error within ``noise_se`` standard errors,
    the images (through ``image``) and the z map. Shared by the suite's cases and ``whitted validate SCENE``."""
    zt = z_test(w.mean, w.var, w.spp, p.mean, p.var, p.spp, alpha=ALPHA)
    bias = signed_mean_relative_error(w.mean, p.mean)
    se = mean_error_noise(w.var, w.spp, p.var, p.spp, float(np.mean(p.mean)))
    tol = noise_se * se
    metrics = [
        Metric("Z-test: smallest per-pixel p-value", zt.min_p, zt.alpha_pixel, ">=",
               f"alpha {ALPHA} with Sidak's correction over {zt.count} pixel-channels "
               f"(whitted {w.spp} spp, path {p.spp} spp, moment variances floored at 1e-4)"),
        Metric("pixel-channels failing the Z-test", float(zt.failing), None, "info", "for reading"),
        Metric("mean error (whitted - path) / path", bias, -tol, "in",
               f"noise estimate: {noise_se:g} standard errors of the mean difference (SE = {se:.2e})", upper=tol),
    ]
    comparisons = [
        Comparison(f"whitted {w.spp} spp against {what} {p.spp} spp", image(w.mean), image(p.mean),
                   reference_label=reference_label),
        Comparison("z per pixel (max over channels)", zt.z.max(axis=2),
                   np.full(zt.z.shape[:2], float(np.sqrt(2) * _erfcinv(zt.alpha_pixel))), scalar=True,
                   test_label="z", reference_label="Sidak critical z"),
    ]
    return metrics, comparisons


def against_path(scene_fn, max_depth: int = 6):
    def run(q: Quality) -> Outcome:
        scene = scene_fn(q.res)
        path = {"type": "path", "max_depth": max_depth + 1, "rr_depth": 10 * (max_depth + 1)}
        w = R.render_moments(scene, {"type": "whitted", "max_depth": max_depth}, q.spp_test, seed=0)
        p = R.render_moments(whittedize(scene), path, q.spp_ref, seed=1)
        plain = R.render_moments(scene, path, q.spp_ref, seed=2)
        metrics, comparisons = path_comparison(w, p, "Whitted-equivalent path", "path, diffuse lobes not sampled")
        return Outcome(
            metrics=[
                *metrics,
                Metric("plain path: mean (whitted - path) / path", signed_mean_relative_error(w.mean, plain.mean),
                       None, "info", "Whitted's approximation: diffuse interreflection and caustics are left out"),
                Metric("plain path: mean |whitted - path| / path", mean_relative_error(w.mean, plain.mean),
                       None, "info", "the same, per pixel"),
            ],
            comparisons=[
                *comparisons,
                Comparison("whitted against plain path (Whitted's approximation)", w.mean, plain.mean,
                           reference_label="plain path"),
            ],
            notes=[f"whitted {w.seconds:.1f} s, Whitted-equivalent path {p.seconds:.1f} s, plain path "
                   f"{plain.seconds:.1f} s"])
    return run


def _erfcinv(p: float) -> float:
    """Inverse complementary error function, by bisection (p in (0, 1])."""
    import math

    lo, hi = 0.0, 10.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if math.erfc(mid) > p:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


CASES = [
    Case("mitsuba_direct_equal", "Mitsuba direct",
         "Diffuse and Blinn-Phong surfaces under point, spot and directional lights, samples at the 2x2 strata "
         "centres: whitted (max_depth 1, all lights) must equal the sum of Mitsuba direct renders with one light "
         "each (direct is deterministic with one delta light) to float32 rounding.", against_direct),
    Case("mitsuba_path_glass_mirror", "Mitsuba path",
         "Mitsuba's dielectric (eta 1.5), conductor (perfect mirror) and diffuse BSDFs, point + directional light: "
         "whitted (max_depth 6) against path (max_depth 7, no Russian roulette) with diffuse lobes not sampled; "
         "per-pixel Z-test and mean error. Plain path shown beside.", against_path(scene_mitsuba_bsdfs)),
    Case("mitsuba_path_whitted_bsdf", "Mitsuba path",
         "The whitted_bsdf rendered by both integrators: constant weights (k_s 0.3, k_t 0.6, eta 1.5), exact "
         "Fresnel (eta 1.33), a tinted mirror and a Blinn-Phong floor; point + spot light.",
         against_path(scene_whitted_bsdf)),
]
