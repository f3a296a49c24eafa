"""Glossy and translucent rays against Mitsuba's ``path`` (issue 13, reflection and transmission).

The scene (:func:`whitted_plugin.reference.glossy_scene`) holds a rough conductor, a rough
dielectric and a rough plastic (GGX, alpha 0.2) under a point light, an area light and a constant
environment. ``whitted`` traces glossy rays at every hit (``glossy_depth`` = ``max_depth``), combined
with its shadow rays by MIS; ``path`` renders the same scene with every BSDF in the glossy wrapper
(``whittedize(glossy=True)``: it samples delta and glossy lobes only, and leaves the emission a
glossy direction finds to the emitter samples), with ``max_depth + 1`` and no Russian roulette, so
it computes the same transport with another split between the strategies. Both are noisy: the
per-pixel Z-test uses both variances, and the mean error is judged against the noise of both.

``mitsuba_path_glossy_phong`` is the same comparison for ``whitted_bsdf`` with ``glossy_reflection``
(:data:`~whitted_plugin.reference.PHONG_BSDFS`: Phong over diffuse, over Fresnel glass, alone), at
``max_depth`` 5 with one glossy ray per hit: at 3 or 4 the two integrators cut the Fresnel sphere's
inner chains under the constant sky one bounce apart (whitted 2 % darker at 3, with or without glossy
rays; they agree from 6), which is not what this case is about.
"""

from __future__ import annotations

from whitted_plugin.reference import PHONG_BSDFS, glossy_scene, whittedize

from .. import render as R
from ..case import Case, Outcome, Quality
from ..metrics import Metric, signed_mean_relative_error
from .against_mitsuba import path_comparison

MAX_DEPTH = 4
# Glossy rays reaching a light through the dielectric's inner bounces are rare events for both
# integrators (heavy-tailed pixels), so both get more samples than the suite's delta-only cases.
SPP_FACTORS = {"quick": (4, 32), "full": (2, 8)}  # (whitted, path) per suite; at path x8 the reference
# underestimated a heavy-tailed pixel's variance (min p 2e-6 against 3.2e-6 wanted; 4x more: 3.8e-4)


PHONG_DEPTH = 5
PHONG_SPP_FACTORS = {"quick": (8, 32), "full": (4, 8)}  # one glossy ray per hit: more eye samples


def _scene(res: int, bsdfs: dict | None = None) -> dict:
    return glossy_scene(res, max(8, round(0.45 * res)), bsdfs)


def against_path(q: Quality, bsdfs: dict | None = None) -> Outcome:
    phong = bsdfs is not None
    scene = _scene(q.res, bsdfs)
    depth = PHONG_DEPTH if phong else MAX_DEPTH
    samples = 1 if phong else 4
    whitted = {"type": "whitted", "max_depth": depth, "glossy_depth": depth, "glossy_samples": samples}
    path = {"type": "path", "max_depth": depth + 1, "rr_depth": 10 * (depth + 1)}
    k_test, k_ref = (PHONG_SPP_FACTORS if phong else SPP_FACTORS).get(q.name, (1, 1))
    w = R.render_moments(scene, whitted, k_test * q.spp_test, seed=0)
    p = R.render_moments(whittedize(scene, glossy=True), path, k_ref * q.spp_ref, seed=1)
    off = R.render_moments(scene, dict(whitted, glossy_depth=0), q.spp_test, seed=2)
    metrics, comparisons = path_comparison(w, p, "glossy-wrapped path", "path, delta and glossy lobes sampled")
    return Outcome(
        metrics=[*metrics,
                 Metric("glossy_depth 0: mean (whitted - path) / path", signed_mean_relative_error(off.mean, p.mean),
                        None, "info", "the scene's light the rough lobes reflect, which shadow rays alone miss")],
        comparisons=comparisons,
        notes=[f"whitted {w.seconds:.1f} s (glossy_depth {depth}, {samples} glossy samples), wrapped path "
               f"{p.seconds:.1f} s"])


CASES = [
    Case("mitsuba_path_glossy", "Mitsuba path",
         "Rough conductor, dielectric and plastic (GGX alpha 0.2) under a point light, an area light and a constant "
         "environment: whitted with glossy rays at every hit (max_depth 4, 4 glossy samples, MIS with the shadow "
         "rays) against path (max_depth 5, no Russian roulette) sampling only the delta and glossy lobes; per-pixel "
         "Z-test and mean error within noise.", against_path),
    Case("mitsuba_path_glossy_phong", "Mitsuba path",
         "whitted_bsdf with glossy_reflection (Phong over diffuse, over Fresnel glass, and alone) under a point "
         "light, an area light and a constant environment: whitted with one glossy ray per hit at every hit "
         "(max_depth 5, MIS with the shadow rays) against path (max_depth 6, no Russian roulette) sampling only "
         "the delta and glossy lobes; per-pixel Z-test and mean error within noise.",
         lambda q: against_path(q, PHONG_BSDFS)),
]
