"""Item 4: how the render time scales, and what compiling kernels costs.

* Resolution: the classic scene at each size, in this process (warm kernel cache); the first
  render's compile time (kernel history: tracing + LLVM) is shown apart from the warm time.
* Triangle count: the classic layout with a glass UV sphere of 1 thousand to 1 million triangles
  (:mod:`.meshes`). Embree's BVH (the seed's "bounding volumes" and "spatial subdivision") makes
  the cost of a ray grow about logarithmically with the triangle count; the fitted log-log slope
  says how sub-linear the measured growth is. The BVH build is part of the scene load, timed apart.
* max_depth: one fresh process per depth with an empty kernel cache (``DRJIT_CACHE_DIR``), so the
  compile time of every depth is measured cold; then a warm render in the same process.
* First-render latency: a fresh process and an empty cache (cold), then a fresh process on the
  cache the cold one filled (warm); the scene load is excluded, the render's compile included.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import mitsuba as mi

from . import limit
from .common import classic_scene, kernel_log, loglog_slope, render, time_runs
from .meshes import mesh_scene, uv_sphere, write_ply
from .worker import run_worker


def _timed_render(scene: mi.Scene, spp: int, repeats: int) -> dict:
    """First render (compile shown apart) and warm renders of a loaded scene."""
    with kernel_log() as first:
        t0 = time.perf_counter()
        render(scene, spp, seed=0)
        first_s = time.perf_counter() - t0
    timing, _ = time_runs(lambda k: render(scene, spp, seed=0), repeats, warmup=0)
    stats = scene.integrator().stats
    return {**timing.to_dict(), "first_s": first_s, "first_compile_ms": first.compile_ms,
            "first_kernels_compiled": first.compiled, "rays": stats.rays, "primary": stats.primary,
            "rays_per_s": stats.rays / timing.median}


def resolution(sizes: list[int], spp: int, repeats: int) -> dict:
    """Render time of the classic scene against its (square) resolution."""
    rows = []
    for n in sizes:
        row = _timed_render(classic_scene((n, n)), spp, repeats)
        rows.append({"resolution": n, "pixels": n * n, **row, "ns_per_sample": 1e9 * row["median_s"] / (n * n * spp)})
    return {"scene": "classic", "spp": spp, "rows": rows,
            "slope_time_vs_pixels": loglog_slope([r["pixels"] for r in rows], [r["median_s"] for r in rows])}


def triangles(counts: list[int], res: int, spp: int, repeats: int, limit_repeats: int) -> dict:
    """Render time against the triangle count of the glass sphere, with the ray_intersect limit of
    each mesh scene (item 1 on the same scenes)."""
    rows = []
    with tempfile.TemporaryDirectory(prefix="whitted-bench-") as tmp:
        for n in counts:
            t0 = time.perf_counter()
            positions, faces, normals = uv_sphere(n)
            ply = Path(tmp) / f"sphere_{len(faces)}.ply"
            write_ply(ply, positions, faces, normals)
            t1 = time.perf_counter()
            scene = mi.load_dict(mesh_scene(ply, res, spp))  # the BVH is built here
            t2 = time.perf_counter()
            row = _timed_render(scene, spp, repeats)
            lim = limit.measure(scene, spp, limit_repeats)
            rows.append({"triangles": len(faces), "make_mesh_s": t1 - t0, "load_and_bvh_s": t2 - t1, **row,
                         "ray_intersect_rays_per_s": lim["ray_intersect"]["rays_per_s"],
                         "ray_test_rays_per_s": lim["ray_test"]["rays_per_s"],
                         "limit_sane": lim["sane"]})
            del scene
    tri = [r["triangles"] for r in rows]
    slope = loglog_slope(tri, [r["median_s"] for r in rows])
    growth = rows[-1]["median_s"] / rows[0]["median_s"]
    factor = tri[-1] / tri[0]
    return {"scene": "classic layout, glass sphere as a UV-sphere mesh", "resolution": [res, res], "spp": spp,
            "rows": rows, "slope_time_vs_triangles": slope, "time_growth": growth, "triangle_growth": factor,
            "sub_linear": bool(slope < 1.0),
            "note": (f"render time grew x{growth:.2f} for x{factor:.0f} triangles (log-log slope {slope:.2f}): "
                     "Embree's BVH, the seed's bounding volumes and spatial subdivision, makes a ray's cost "
                     "about logarithmic in the triangle count, where testing every triangle would grow "
                     f"x{factor:.0f}; the BVH build is in load_and_bvh_s")}


def max_depth(depths: list[int], res: int, spp: int) -> dict:
    """Cold compile time and render time against max_depth, one fresh process and cache per depth."""
    rows = []
    for d in depths:
        with tempfile.TemporaryDirectory(prefix="whitted-bench-cache-") as cache:
            out = run_worker("first-render", {"resolution": res, "spp": spp, "max_depth": d, "seeds": "0,0",
                                              "variant": mi.variant()}, env={"DRJIT_CACHE_DIR": cache})
        cold, warm = out["renders"]
        rows.append({"max_depth": d, "cold_first_s": cold["seconds"], "compile_ms": cold["compile_ms"],
                     "codegen_ms": cold["codegen_ms"], "backend_ms": cold["backend_ms"],
                     "kernels_compiled": cold["compiled"], "kernels_launched": cold["launched"],
                     "warm_s": warm["seconds"], "warm_execution_ms": warm["execution_ms"], "rays": out["rays"]})
    slope = loglog_slope([r["max_depth"] for r in rows], [r["compile_ms"] for r in rows])
    ratio = rows[-1]["compile_ms"] / rows[0]["compile_ms"]
    depth_ratio = rows[-1]["max_depth"] / rows[0]["max_depth"]
    return {"scene": "classic", "resolution": [res, res], "spp": spp, "rows": rows,
            "slope_compile_vs_depth": slope, "compile_growth": ratio, "depth_growth": depth_ratio,
            "at_most_linear": bool(slope <= 1.0 and ratio <= depth_ratio),
            "slope_warm_time_vs_depth": loglog_slope([r["max_depth"] for r in rows], [r["warm_s"] for r in rows])}


def latency(res: int, spp: int, warm_runs: int = 3) -> dict:
    """First-render latency of a fresh process: cold (empty kernel cache) and warm (filled cache,
    the median of ``warm_runs`` processes).
    The warm process also renders a second seed, and a third process on the same cache another
    resolution: what each recompiles."""
    opts = {"resolution": res, "spp": spp, "variant": mi.variant()}
    with tempfile.TemporaryDirectory(prefix="whitted-bench-cache-") as cache:
        cold = run_worker("first-render", {**opts, "seeds": "0"}, env={"DRJIT_CACHE_DIR": cache})
        cache_files = sum(1 for _ in Path(cache).iterdir())
        # Several warm processes: the kernels a process builds are not always bit-identical to the
        # cached ones (a few may recompile), so one process could mislead either way.
        warms = [run_worker("first-render", {**opts, "seeds": "0,1"}, env={"DRJIT_CACHE_DIR": cache})
                 for _ in range(warm_runs)]
        # The same cache, a resolution it has not seen: kernels with the image size baked in recompile.
        other = run_worker("first-render", {**opts, "resolution": res - 3, "seeds": "0"},
                           env={"DRJIT_CACHE_DIR": cache})

    def pick(r: dict) -> dict:
        return {"first_render_s": r["renders"][0]["seconds"], "compile_ms": r["renders"][0]["compile_ms"],
                "kernels_compiled": r["renders"][0]["compiled"], "import_s": r["import_s"], "load_s": r["load_s"],
                "process_s": r["process_s"]}

    runs = sorted(warms, key=lambda r: r["renders"][0]["seconds"])
    warm = runs[len(runs) // 2]  # the median process
    new_seed = warm["renders"][1]
    return {"scene": "classic", "resolution": [res, res], "spp": spp, "max_depth": 8,
            "cold": pick(cold), "warm": pick(warm), "cache_files_after_cold": cache_files,
            "warm_runs": [pick(r) for r in warms],
            "cache_dir_honoured": bool(cache_files > 0 and all(
                r["renders"][0]["compiled"] < cold["renders"][0]["compiled"] for r in warms)),
            "new_seed": {"seconds": new_seed["seconds"], "kernels_compiled": new_seed["compiled"],
                         "backend_ms": new_seed["backend_ms"]},
            "new_resolution": {"resolution": [res - 3, res - 3], **pick(other)}}
