"""Convergence of antialiasing (item 4 of issue 6): error against samples per pixel, with slopes.

The test image is the silhouette of an orthographic sphere, whose per-pixel coverage is known
exactly (:func:`validation.references.disk_pixel_coverage`, by piecewise integration). Only pixels
the outline crosses have an error; the RMS error over them is fitted on a log-log plot.

Expected slopes of the RMS error of one pixel crossed by an edge, against N samples:

* independent uniform samples: N^-1/2 (the variance of a mean of Bernoulli samples);
* jittered (stratified) samples: N^-3/4 (only the ~sqrt(N) strata the edge crosses are random;
  Mitchell 1987, Pharr et al.'s PBRT ch. 7);
* a regular grid: deterministic, between N^-1/2 (edges aligned with the grid) and N^-3/4 (edges
  at generic angles, errors per grid column roughly independent); a circle mixes both;
* adaptive supersampling: at least the grid's rate.

When the integrator has an ``aa`` parameter (issue 4), its modes ``grid``, ``jitter`` and
``adaptive`` are measured, with N = n x n cells (``aa_grid = n``; adaptive refines edge pixels down
to ``aa_max_level = log2 n`` with a low threshold, so N counts the samples of an edge pixel);
otherwise the integrator's default (the scene's sampler) is measured
with Mitsuba's ``independent``, ``stratified`` and non-jittered ``stratified`` samplers, and the
case says so.
"""

from __future__ import annotations

import numpy as np

from .. import references as ref
from .. import render as R
from ..case import Case, Comparison, Outcome, Plot, Quality
from ..metrics import Metric, loglog_slope

CAMERA = ref.Camera(origin=(0.0, 0.0, -5.0), target=(0.0, 0.0, 0.0), half_width=1.0)
CENTRE, RADIUS = (0.137, -0.071, 0.0), 0.8  # off the pixel grid's symmetry

# mode: (expected slope, lowest and highest accepted slope)
EXPECTED = {
    "independent": (-0.5, -0.65, -0.35),
    "jitter": (-0.75, -0.95, -0.6),
    "grid": (-0.6, -0.9, -0.4),
    "adaptive": (-0.6, -1.5, -0.4),
}


def _has_aa() -> bool:
    R.ensure_variant()
    from whitted_plugin.registry import register

    cls = register()["integrator"]
    return "aa" in (cls.__doc__ or "")


def convergence(q: Quality) -> Outcome:
    res = q.conv_res
    centre_px = CAMERA.pixel_of(np.array(CENTRE), res, res)
    r_px = RADIUS / (2 * CAMERA.half_width / res)
    exact = ref.disk_pixel_coverage(res, res, (centre_px[0], centre_px[1]), r_px)
    edge = (exact > 0) & (exact < 1)
    use_aa = _has_aa()
    if use_aa:
        # N samples per edge pixel: an n x n grid (n = sqrt N), or adaptive refinement down to n x n.
        modes = {"grid": (lambda n: {"aa": "grid", "aa_grid": n}, None),
                 "jitter": (lambda n: {"aa": "jitter", "aa_grid": n}, None),
                 "adaptive": (lambda n: {"aa": "adaptive", "aa_max_level": int(np.log2(n)), "aa_threshold": 0.01},
                              None)}
    else:
        modes = {"independent": (lambda n: {}, {"type": "independent"}),
                 "jitter": (lambda n: {}, {"type": "stratified", "jitter": True}),
                 "grid": (lambda n: {}, {"type": "stratified", "jitter": False})}
    series, metrics, last = {}, [], {}
    for mode, (params, sampler) in modes.items():
        errs = []
        for spp in q.conv_spp:
            e2 = []
            seeds = 1 if mode in ("grid", "adaptive") else q.conv_seeds
            n = round(np.sqrt(spp))
            for seed in range(seeds):
                smp = dict(sampler or {"type": "independent"}, sample_count=spp)
                # An emitter of radiance 1 on black: each pixel's value is the sphere's coverage.
                scene = {"type": "scene", "integrator": dict({"type": "whitted", "max_depth": 1}, **params(n)),
                         "sensor": R.sensor(CAMERA, res, res, smp, alpha=True),
                         "ball": {"type": "sphere", "center": list(CENTRE), "radius": RADIUS,
                                  "bsdf": {"type": "diffuse", "reflectance": 0.0},
                                  "emitter": {"type": "area", "radiance": 1.0}}}
                cov = R.render(scene, spp=1 if use_aa else spp, seed=seed).channel("R")
                e2.append(float(np.mean((cov[edge] - exact[edge]) ** 2)))
                last[mode] = cov
            errs.append(float(np.sqrt(np.mean(e2))))
        slope, se = loglog_slope(q.conv_spp, errs)
        series[mode] = (list(q.conv_spp), errs)
        want, lo, hi = EXPECTED[mode]
        metrics.append(Metric(f"{mode}: slope of RMS edge error against spp", slope, lo, "in",
                              f"theory {want:+.2f}; band allows the fit's noise (fit SE {se:.2f})", upper=hi))
    metrics.append(Metric("pixels on the outline (exact coverage strictly inside (0, 1))", float(edge.sum()), None,
                          "info", "the pixels whose error is measured", "px"))
    note = ("measured the integrator's aa modes grid, jitter and adaptive" if use_aa else
            "the integrator has no 'aa' parameter yet (issue 4): measured its default, the scene's sampler, with "
            "Mitsuba's independent, stratified (jitter) and stratified without jitter (grid) samplers")
    top = q.conv_spp[-1]
    comps = [Comparison(f"coverage, {mode}, {top} spp", cov, exact.astype(np.float32), scalar=True,
                        reference_label="exact pixel coverage of the disk") for mode, cov in last.items()]
    return Outcome(metrics=metrics, comparisons=comps,
                   plots=[Plot("RMS coverage error on the outline against spp", "samples per pixel", "RMS error",
                               series, {m: EXPECTED[m][0] for m in series})],
                   notes=[note])


CASES = [
    Case("convergence_aa", "convergence rate",
         "RMS error of the silhouette's pixel coverage (exact, by integration) against spp, per antialiasing mode, "
         "with the fitted log-log slope against the theoretical rate.", convergence),
]
