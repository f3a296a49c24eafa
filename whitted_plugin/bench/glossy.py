"""Glossy rays: their cost against their error, and ``whitted`` against ``path`` at equal time.

The scene is :func:`whitted_plugin.reference.glossy_scene` (a rough conductor, dielectric and
plastic sphere; a point light, an area light and an environment). The reference is Mitsuba's
``path`` with the BSDFs in the glossy wrapper (:func:`whitted_plugin.reference.whittedize` with
``glossy=True``: Whitted's transport with glossy rays at every hit), ``max_depth + 1``, no Russian
roulette, at many samples per pixel.

* Cost against error: ``whitted`` for each ``glossy_depth`` x ``glossy_samples`` at the same pixel
  samples, two seeds: its time (warm, seed 0), its RMSE against the reference, split into noise
  (from the difference of the two seeds) and bias (the light a ``glossy_depth`` below ``max_depth``
  leaves out), and the RMSE it would have at an equal time of :data:`BUDGET_S` seconds (the noise
  scaled by ``t / BUDGET_S``, the bias kept). The defaults of :mod:`whitted_plugin.settings` were
  chosen from this table.
* Equal time: ``path`` (wrapped) at the spp whose time matches the default ``whitted``'s, and the
  ratio of their errors (path / whitted).
"""

from __future__ import annotations

import math

import mitsuba as mi
import numpy as np

from .. import reference
from ..integrators.glossy import AUTO_DEPTH
from .common import render, rgb, rmse, time_runs
from .vs_path import _path_point, equal_time_point, fit_time

MAX_DEPTH = 4
DEPTHS = (1, 2, 3, 4)
SAMPLES = (1, 4, 9)
WHITTED_SPP = 4
BUDGET_S = 1.0
DEFAULT_SAMPLES = 4  # settings.py's glossy_samples default


def scenes(res: tuple[int, int]):
    """The glossy scene with ``whitted`` (a function of its parameters) and with the wrapped ``path``."""
    reference.register()
    base = reference.glossy_scene(*res)

    def whitted(**params) -> mi.Scene:
        return mi.load_dict(reference.with_integrator(base, {"type": "whitted", "max_depth": MAX_DEPTH, **params}))

    path = {"type": "path", "max_depth": MAX_DEPTH + 1, "rr_depth": 10 * (MAX_DEPTH + 1)}
    return whitted, mi.load_dict(reference.with_integrator(reference.whittedize(base, glossy=True), path))


def measure(res: tuple[int, int], ref_spp: int, repeats: int, path_spps: list[int], log=lambda msg: None) -> dict:
    """The cost-error table over ``glossy_depth`` x ``glossy_samples`` and the equal-time comparison."""
    whitted, path_scene = scenes(res)
    ref_timing, ref_image = time_runs(lambda k: render(path_scene, ref_spp, seed=1), 1, warmup=0)
    ref = rgb(ref_image)
    rows = []
    for depth in (0, *DEPTHS):
        # 9 samples beyond depth 2 would trace 729 rays per eye ray: left out.
        for samples in (1,) if not depth else SAMPLES if depth <= 2 else SAMPLES[:2]:
            scene = whitted(glossy_depth=depth, glossy_samples=samples)
            # Warm runs reuse seed 0 (a new seed recompiles a few kernels in sampler mode, see the runner's notes).
            timing, image = time_runs(lambda k, s=scene: render(s, WHITTED_SPP, seed=0), repeats, warmup=1)
            a, b = rgb(image), rgb(render(scene, WHITTED_SPP, seed=1))
            noise2 = float(np.mean((a - b) ** 2)) / 2.0  # per-image noise variance
            bias2 = max(0.0, float(np.mean(((a + b) / 2.0 - ref) ** 2)) - noise2 / 2.0)
            err = rmse(a, ref)
            at_budget = math.sqrt(bias2 + noise2 * timing.median / BUDGET_S)
            log(f"bench: glossy_depth {depth}, glossy_samples {samples}: {timing.median:.2f} s, RMSE {err:.4f}, "
                f"at {BUDGET_S:g} s {at_budget:.4f}")
            rows.append({"glossy_depth": depth, "glossy_samples": samples, "spp": WHITTED_SPP, **timing.to_dict(),
                         "rays": scene.integrator().stats.rays, "rmse": err, "noise": math.sqrt(noise2),
                         "bias": math.sqrt(bias2), "rmse_at_budget": at_budget})

    default = next(r for r in rows if r["glossy_depth"] == AUTO_DEPTH and r["glossy_samples"] == DEFAULT_SAMPLES)
    points = []
    for i, spp in enumerate(path_spps):
        render(path_scene, spp, seed=0)  # compile for this spp before timing
        points.append(_path_point(path_scene, spp, repeats, ref, 100 * i))
    a, b = fit_time(points)
    eq = equal_time_point(path_scene, default["median_s"], a, b, repeats, ref, 9000)
    exact = next(r for r in rows if r["glossy_depth"] == MAX_DEPTH and r["glossy_samples"] == DEFAULT_SAMPLES)
    eq_exact = equal_time_point(path_scene, exact["median_s"], a, b, repeats, ref, 9500)
    return {
        "scene": "whitted_plugin.reference.glossy_scene", "resolution": list(res), "max_depth": MAX_DEPTH,
        "reference": {"integrator": "path", "bsdfs": "whittedize(glossy=True)", "max_depth": MAX_DEPTH + 1,
                      "spp": ref_spp, "seconds": ref_timing.median},
        "whitted": rows,
        "path": {"points": points, "time_fit": {"a_s": a, "b_s_per_spp": b}},
        "equal_time": [
            {"whitted": {k: r[k] for k in ("glossy_depth", "glossy_samples", "spp", "median_s", "rmse")},
             "path_spp": e["spp"], "path_s": e["median_s"], "path_rmse": e["rmse"],
             "error_ratio": e["rmse"] / r["rmse"]}
            for r, e in ((default, eq), (exact, eq_exact))],
    }


def table_rows(result: dict) -> list[tuple[str, str]]:
    """The cost-error rows and the equal-time rows, as (name, value) lines of the bench's table."""
    rows = []
    for r in result["whitted"]:
        rows.append((f"glossy_depth {r['glossy_depth']}, glossy_samples {r['glossy_samples']}",
                     f"{r['median_s']:.3f} s, {r['rays']:,} rays, RMSE {r['rmse']:.4f} (noise {r['noise']:.4f}, "
                     f"bias {r['bias']:.4f}), at {BUDGET_S:g} s {r['rmse_at_budget']:.4f}"))
    for e in result["equal_time"]:
        w = e["whitted"]
        rows.append((f"equal time: whitted ({w['glossy_depth']}, {w['glossy_samples']}) against path",
                     f"whitted {w['median_s']:.3f} s RMSE {w['rmse']:.4f}; path {e['path_spp']} spp "
                     f"{e['path_s']:.3f} s RMSE {e['path_rmse']:.4f}; path/whitted error {e['error_ratio']:.2f}"))
    return rows
