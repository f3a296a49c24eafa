"""The two schedules of the ray tree against each other and against ``ray_intersect``.

For each scene and size: ``whitted`` with ``schedule`` = ``wavefront`` (one depth of every tree at a
time) and ``loop`` (the trees walked depth first in one symbolic loop, :mod:`..integrators.tree_loop`),
the two scenes alive side by side and timed interleaved (warm, medians and best runs), their kernel
launches per frame, whether their images are bit-identical, and the rays per second of each against
``ray_intersect`` on as many camera rays in the same run (:func:`.limit.measure`).
"""

from __future__ import annotations

import gc
import statistics
import time

import numpy as np

from ..scene_io import LoadOptions, load_scene
from . import limit
from .common import ROOT, classic_scene, kernel_log, render

SCHEDULES = ("wavefront", "loop")
# (scene, resolution, spp): the classic scene at the sizes, a glass scene with total internal
# reflection and transmissive shadows, and the Cornell box (an area light's strata in every hit).
POINTS = (("classic", 64, 1), ("classic", 512, 1), ("classic", 1024, 4), ("glass", 256, 1), ("cornell", 256, 1))
_USD = {"glass": ("refraction_tir.usda", {"shadows": "transmissive"}), "cornell": ("cornell_box.usda", {})}


def scene(name: str, res: int, **integrator):
    """One of the item's scenes at ``res`` x ``res`` with ``integrator`` overriding whitted's parameters."""
    if name == "classic":
        return classic_scene((res, res), **integrator)
    path, extra = _USD[name]
    options = LoadOptions(resolution=(res, res), integrator={**extra, **integrator})
    return load_scene(ROOT / "usd_scenes" / path, options)


def point(name: str, res: int, spp: int, repeats: int) -> dict:
    """Both schedules on one scene and size (see the module docstring)."""
    scenes = {k: scene(name, res, schedule=k) for k in SCHEDULES}
    images = {}
    for k, s in scenes.items():
        for _ in range(2):  # the first records the frozen functions
            images[k] = np.array(render(s, spp))
    lim = limit.measure(scenes["wavefront"], spp, repeats)["ray_intersect"]["rays_per_s"]
    times: dict = {k: [] for k in SCHEDULES}
    for _ in range(repeats):
        for k, s in scenes.items():
            t0 = time.perf_counter()
            render(s, spp)
            times[k].append(time.perf_counter() - t0)
    out = {"scene": name, "resolution": res, "spp": spp, "ray_intersect_rays_per_s": lim,
           "identical": bool(np.array_equal(images["wavefront"], images["loop"]))}
    for k, s in scenes.items():
        with kernel_log() as ks:
            render(s, spp)
        rays = s.integrator().stats.rays
        med, best = statistics.median(times[k]), min(times[k])
        out[k] = {"median_ms": 1e3 * med, "best_ms": 1e3 * best, "rays": rays, "rays_per_s": rays / best,
                  "ratio": rays / best / lim, "ratio_median": rays / med / lim, "kernels_launched": ks.launched}
    out["loop_speedup"] = out["wavefront"]["median_ms"] / out["loop"]["median_ms"]
    del scenes
    gc.collect()
    return out


def measure(points=POINTS, repeats: int = 5) -> dict:
    """Every point of :data:`POINTS` (or ``points``)."""
    t0 = time.perf_counter()
    out = {"rows": [point(n, r, s, repeats) for n, r, s in points]}
    out["seconds"] = time.perf_counter() - t0
    return out


def table_rows(result: dict) -> list[tuple[str, str]]:
    """One line per scene and size, as (name, value) lines of the bench's table."""
    rows = []
    for x in result["rows"]:
        w, lp = x["wavefront"], x["loop"]
        rows.append((f"{x['scene']} {x['resolution']}^2 {x['spp']} spp: wavefront / loop",
                     f"{w['median_ms']:.1f} / {lp['median_ms']:.1f} ms ({x['loop_speedup']:.2f}x), against "
                     f"ray_intersect {w['ratio']:.2f} / {lp['ratio']:.2f}, launches {w['kernels_launched']} / "
                     f"{lp['kernels_launched']}, {'bit-identical' if x['identical'] else 'DIFFERENT'}"))
    return rows
