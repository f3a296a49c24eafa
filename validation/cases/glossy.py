"""Glossy and translucent rays against Mitsuba's ``path`` (issue 13, reflection and transmission).

The scene (:func:`whitted_plugin.reference.glossy_scene`) holds a rough conductor, a rough
dielectric and a rough plastic (GGX, alpha 0.2) under a point light, an area light and a constant
environment. ``whitted`` traces glossy rays at every hit (``glossy_depth`` = ``max_depth``), combined
with its shadow rays by MIS; ``path`` renders the same scene with every BSDF in the glossy wrapper
(``whittedize(glossy=True)``: it samples delta and glossy lobes only, and leaves the emission a
glossy direction finds to the emitter samples), with ``max_depth + 1`` and no Russian roulette, so
it computes the same transport with another split between the strategies. Both are noisy: the
per-pixel Z-test uses both variances, and the mean error is judged against the noise of both.
"""

from __future__ import annotations

from whitted_plugin.reference import glossy_scene, whittedize

from .. import render as R
from ..case import Case, Outcome, Quality
from ..metrics import Metric, signed_mean_relative_error
from .against_mitsuba import path_comparison

MAX_DEPTH = 4
# Glossy rays reaching a light through the dielectric's inner bounces are rare events for both
# integrators (heavy-tailed pixels), so both get more samples than the suite's delta-only cases.
SPP_FACTORS = {"quick": (4, 32), "full": (2, 8)}  # (whitted, path) per suite; at path x8 the reference
# underestimated a heavy-tailed pixel's variance (min p 2e-6 against 3.2e-6 wanted; 4x more: 3.8e-4)


def _scene(res: int) -> dict:
    return glossy_scene(res, max(8, round(0.45 * res)))


def against_path(q: Quality) -> Outcome:
    scene = _scene(q.res)
    whitted = {"type": "whitted", "max_depth": MAX_DEPTH, "glossy_depth": MAX_DEPTH, "glossy_samples": 4}
    path = {"type": "path", "max_depth": MAX_DEPTH + 1, "rr_depth": 10 * (MAX_DEPTH + 1)}
    k_test, k_ref = SPP_FACTORS.get(q.name, (1, 1))
    w = R.render_moments(scene, whitted, k_test * q.spp_test, seed=0)
    p = R.render_moments(whittedize(scene, glossy=True), path, k_ref * q.spp_ref, seed=1)
    off = R.render_moments(scene, dict(whitted, glossy_depth=0), q.spp_test, seed=2)
    metrics, comparisons = path_comparison(w, p, "glossy-wrapped path", "path, delta and glossy lobes sampled")
    return Outcome(
        metrics=[*metrics,
                 Metric("glossy_depth 0: mean (whitted - path) / path", signed_mean_relative_error(off.mean, p.mean),
                        None, "info", "the scene's light the rough lobes reflect, which shadow rays alone miss")],
        comparisons=comparisons,
        notes=[f"whitted {w.seconds:.1f} s (glossy_depth {MAX_DEPTH}, 4 glossy samples), wrapped path "
               f"{p.seconds:.1f} s"])


CASES = [
    Case("mitsuba_path_glossy", "Mitsuba path",
         "Rough conductor, dielectric and plastic (GGX alpha 0.2) under a point light, an area light and a constant "
         "environment: whitted with glossy rays at every hit (max_depth 4, 4 glossy samples, MIS with the shadow "
         "rays) against path (max_depth 5, no Russian roulette) sampling only the delta and glossy lobes; per-pixel "
         "Z-test and mean error within noise.", against_path),
]
