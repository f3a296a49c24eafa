"""The fixed cost of a frame: what ``whitted`` pays beyond its rays, at the small sizes users render.

On the classic scene at 1 spp (the scene's sampler, box filter), warm, medians of repeated runs:

* ``fit``: time = a + b * rays over several square sizes for ``whitted`` (rays: every ray it casts,
  shadow segments included), Mitsuba's ``path`` (max_depth 9) and ``direct`` (rays: their camera
  rays, so their 1/b is camera samples per second); a is the fixed cost per frame;
* ``warm_small``: one warm 64 x 64 frame (the viewport's first frame), its kernel launches and the
  CPU time of the Python thread;
* ``live_scenes``: the same 64 x 64 frame with 1, 5 and 10 copies of the scene alive in the process;
* ``own_rays``: the frame against its own rays traced alone: the camera rays and each depth's queue
  through the frame's own intersector's ``ray_intersect`` (every field evaluated; Embree, or the
  small-scene tracer of :mod:`..integrators.small_scene`), then, from each hit, one shadow segment to
  the scene's point light through ``ray_test`` (timed with and without those shadow segments: their
  share of the frame bounds what a light buffer, a cached occluder per light and pixel, could save);
* ``rays_vs_intersect``: rays per second of the frame against ``ray_intersect`` on as many camera
  rays in the same run (best runs), at 512^2 1 spp and 1024^2 4 spp (the bench's item 1 rays); where
  the frame's rays skip Embree (the small-scene tracer), the same frame through Embree too, and the
  frame against the tracer's own ``ray_intersect``;
* ``lane_utilisation``: at the same points, how much of the tree walk's packets is useful work: a
  lane walks one sample's tree (one loop iteration per node below the root, whose step runs before
  the loop), and a packet of 16 (AVX-512) or 8 lanes iterates while any of its lanes has work.
"""

from __future__ import annotations

import gc
import time

import drjit as dr
import mitsuba as mi
import numpy as np

from . import limit
from .common import classic_scene, kernel_log, render, sync, time_runs

FIT_SIZES = (64, 128, 256, 512)
SMALL = 64
LIVE_COUNTS = (1, 5, 10)
RATIO_POINTS = ((512, 1), (1024, 4))
REFERENCE_INTEGRATORS = {"path": {"type": "path", "max_depth": 9}, "direct": {"type": "direct"}}


def _fit(sizes: list[int], times: list[float], rays: list[int]) -> dict:
    b, a = np.polyfit(np.asarray(rays, float), np.asarray(times, float), 1)
    return {"a_ms": 1e3 * float(a), "rays_per_s_marginal": float(1.0 / b) if b > 0 else float("inf"),
            "points": [{"resolution": s, "median_ms": 1e3 * t, "rays": r} for s, t, r in zip(sizes, times, rays,
                                                                                            strict=True)]}


def fit(sizes=FIT_SIZES, repeats: int = 5) -> dict:
    """Time against rays for whitted, path and direct on the classic scene at ``sizes`` (1 spp)."""
    out = {}
    rows = {name: ([], []) for name in ("whitted", *REFERENCE_INTEGRATORS)}
    for res in sizes:
        scene = classic_scene((res, res))
        timing, _ = time_runs(lambda k, s=scene: render(s, 1, seed=0), repeats, warmup=2)
        rows["whitted"][0].append(timing.median)
        rows["whitted"][1].append(scene.integrator().stats.rays)
        for name, spec in REFERENCE_INTEGRATORS.items():
            integrator = mi.load_dict(spec)

            def run(k, s=scene, i=integrator):
                image = mi.render(s, integrator=i, spp=1, seed=0)
                dr.eval(image)
                sync()

            timing, _ = time_runs(run, repeats, warmup=2)
            rows[name][0].append(timing.median)
            rows[name][1].append(res * res)
        del scene
    for name, (times, rays) in rows.items():
        out[name] = _fit(list(sizes), times, rays)
    out["a_vs_path"] = out["whitted"]["a_ms"] / out["path"]["a_ms"] if out["path"]["a_ms"] > 0 else float("inf")
    return out


def warm_small(repeats: int = 9, res: int = SMALL) -> dict:
    """A warm ``res`` x ``res`` frame: median time, kernel launches and their execution time, and the
    median CPU time of the Python thread (what the frame pays besides its kernels, less sensitive to
    other work on a shared machine than the wall clock)."""
    gc.collect()  # the scenes of earlier items, held in reference cycles, would count as live scenes
    scene = classic_scene((res, res))
    timing, _ = time_runs(lambda k: render(scene, 1, seed=0), repeats, warmup=2)
    cpu = []
    for _ in range(repeats):
        t0 = time.thread_time()
        render(scene, 1, seed=0)
        cpu.append(time.thread_time() - t0)
    with kernel_log() as ks:
        render(scene, 1, seed=0)
    return {"resolution": res, **timing.to_dict(), "median_ms": 1e3 * timing.median,
            "main_thread_cpu_ms": 1e3 * float(np.median(cpu)),
            "kernels_launched": ks.launched, "kernel_execution_ms": ks.execution_ms, "codegen_ms": ks.codegen_ms}


def live_scenes(counts=LIVE_COUNTS, repeats: int = 7, res: int = SMALL) -> dict:
    """The warm ``res`` x ``res`` frame of one scene while ``count`` copies of it are alive (each rendered once)."""
    rows = []
    alive: list = []
    gc.collect()
    for count in counts:
        while len(alive) < count:
            scene = classic_scene((res, res))
            render(scene, 1, seed=0)
            alive.append(scene)
        timing, _ = time_runs(lambda k: render(alive[0], 1, seed=0), repeats, warmup=2)
        rows.append({"scenes": count, "median_ms": 1e3 * timing.median})
    alive.clear()
    gc.collect()
    base = rows[0]["median_ms"]
    for r in rows:
        r["vs_one"] = r["median_ms"] / base
    return {"resolution": res, "rows": rows}


def _recorded_rays(scene: mi.Scene) -> list:
    """The rays of each depth of one render: (origins, directions, max t), captured as the tree goes."""
    from ..integrators import wavefront

    depths = []
    trace, next_level = wavefront.Wavefront.trace, wavefront._next_level

    def on_trace(self, scene_, table, lobes, ray, *args, **kwargs):
        depths.append((mi.Point3f(ray.o), mi.Vector3f(ray.d), mi.Float(ray.maxt)))
        return trace(self, scene_, table, lobes, ray, *args, **kwargs)

    def on_level(parts, Queue):
        queue, links = next_level(parts, Queue)
        if queue is not None:
            depths.append((mi.Point3f(queue.o), mi.Vector3f(queue.d), dr.full(mi.Float, dr.inf, dr.width(queue.o))))
        return queue, links

    wavefront.Wavefront.trace, wavefront._next_level = on_trace, on_level
    tree = scene.integrator().tree  # the depths are the wavefront's queues, whichever schedule renders the frame
    schedule, tree.schedule = tree.schedule, "wavefront"
    try:
        render(scene, 1, seed=0)
    finally:
        wavefront.Wavefront.trace, wavefront._next_level = trace, next_level
        tree.schedule = schedule
    dr.eval(depths)
    return depths


def _intersector(scene: mi.Scene):
    """What the scene's whitted integrator intersects rays with (prepared: see :mod:`..integrators.small_scene`)."""
    lobes = scene.integrator().scene_lobes(scene)
    if lobes.tracer is not None:
        lobes.tracer.prepare()
    return lobes.intersector(scene)


def _intersector_name(tracer) -> str:
    return "embree" if isinstance(tracer, mi.Scene) else "small scene (in the kernel)"


def own_rays(res: int = 512, repeats: int = 5) -> dict:
    """The frame against its own rays traced alone (see the module docstring)."""
    scene = classic_scene((res, res))
    frame, _ = time_runs(lambda k: render(scene, 1, seed=0), repeats, warmup=2)
    stats = scene.integrator().stats
    depths = _recorded_rays(scene)
    lights = [e for e in scene.emitters() if mi.has_flag(e.flags(), mi.EmitterFlags.DeltaPosition)]
    light_p = mi.Point3f(mi.traverse(lights[0])["position"]) if lights else None
    tracer = _intersector(scene)  # the frame's own: the small-scene tracer where the scene has one

    def depth_rays(o, d, maxt, lit=None):
        si = tracer.ray_intersect(mi.Ray3f(o, d, maxt, 0.0, mi.Color0f()))
        blocked = None if lit is None else tracer.ray_test(si.spawn_ray_to(light_p), lit)
        return si, blocked

    # Which hits cast a shadow ray, found before timing: front-facing hits that face the light (what
    # the frame's classic shading lights; the glass sphere's highlight included).
    shadowed, count = [], 0
    for o, d, maxt in depths:
        si, _ = depth_rays(o, d, maxt)
        lit = si.is_valid() & (mi.Frame3f.cos_theta(si.wi) > 0)
        if light_p is not None:
            lit &= dr.dot(si.sh_frame.n, light_p - si.p) > 0
        dr.eval(lit)
        shadowed.append(lit if light_p is not None else None)
        count += dr.width(o) + (int(dr.count(lit)[0]) if light_p is not None else 0)

    def alone(k, shadows=True):
        for (o, d, maxt), lit in zip(depths, shadowed, strict=True):
            si, blocked = depth_rays(o, d, maxt, lit if shadows else None)
            dr.eval(si.t, si.p, si.n, si.uv, si.shape, blocked)
        sync()

    timing, _ = time_runs(alone, repeats, warmup=1)
    # What a light buffer (a cached occluder per light and pixel) could save at most: the shadow rays' time.
    unshadowed, _ = time_runs(lambda k: alone(k, shadows=False), repeats, warmup=1)
    return {"resolution": res, "spp": 1, "frame_ms": 1e3 * frame.median, "alone_ms": 1e3 * timing.median,
            "frame_vs_alone": frame.median / timing.median,
            "per_ray_vs_alone": (frame.median / stats.rays) / (timing.median / count), "depths": len(depths),
            "rays_alone": count, "rays_frame": stats.rays, "intersector": _intersector_name(tracer),
            "shadow_ms": 1e3 * max(0.0, timing.median - unshadowed.median),
            "shadow_share_of_frame": max(0.0, timing.median - unshadowed.median) / frame.median}


def lane_utilisation(res: int, spp: int, widths=(16, 8)) -> dict:
    """The tree walk's packet utilisation on the classic scene (see the module docstring): nodes per tree
    counted from the wavefront's queues (the same trees, each entry carrying its sample's slot), lanes
    in the walk's order (the samples' order)."""
    from ..integrators import wavefront

    scene = classic_scene((res, res))
    slots = []
    next_level = wavefront._next_level

    def on_level(parts, Queue):
        queue, links = next_level(parts, Queue)
        if queue is not None:
            slots.append(queue.slot.numpy())
        return queue, links

    tree = scene.integrator().tree
    schedule, tree.schedule = tree.schedule, "wavefront"
    wavefront._next_level = on_level
    try:
        render(scene, spp, seed=0)
    finally:
        wavefront._next_level = next_level
        tree.schedule = schedule
    n = res * res * spp  # (slots are sample indices, which a pass gives its lanes in order)
    below = np.zeros(n, np.int64)  # nodes below each tree's root: the walk's loop iterations
    for s in slots:
        below += np.bincount(s, minlength=n)[:n]
    out = {"resolution": res, "spp": spp, "nodes_per_tree": 1.0 + float(below.mean())}
    for width in widths:
        busiest = below[: n - n % width].reshape(-1, width).max(axis=1)
        out[f"loop_{width}"] = float(below[: n - n % width].sum() / max(1, width * busiest.sum()))
        # with the root's step, which every lane does once before the loop
        out[f"step_{width}"] = float((n + below.sum()) / (n + width * busiest.sum()))
    return out


def rays_vs_intersect(points=RATIO_POINTS, repeats: int = 5, limit_repeats: int = 5) -> list[dict]:
    """Rays/s of whitted against ray_intersect on as many camera rays, in the same run (best runs);
    where the frame's rays go through the small-scene tracer, also the same frame through Embree and
    the tracer's own ``ray_intersect`` on the camera rays."""
    rows = []
    for res, spp in points:
        scene = classic_scene((res, res))
        tracer = _intersector(scene)
        lim = limit.measure(scene, spp, limit_repeats)
        timing, _ = time_runs(lambda k, s=scene, n=spp: render(s, n, seed=0), repeats, warmup=1)
        rays = scene.integrator().stats.rays
        rate = rays / timing.best
        isect = lim["ray_intersect"]["rays_per_s"]
        row = {"resolution": res, "spp": spp, "rays": rays, "frame_s_best": timing.best,
               "frame_s_median": timing.median, "rays_per_s": rate, "ray_intersect_rays_per_s": isect,
               "ratio": rate / isect, "intersector": _intersector_name(tracer)}
        if not isinstance(tracer, mi.Scene):
            own = limit.measure(scene, spp, limit_repeats, tracer)["ray_intersect"]["rays_per_s"]
            embree = classic_scene((res, res))
            embree.integrator().small_scene = False
            t_embree, _ = time_runs(lambda k, s=embree, n=spp: render(s, n, seed=0), repeats, warmup=1)
            rays_embree = embree.integrator().stats.rays
            row.update({"own_intersect_rays_per_s": own, "ratio_to_own_intersect": rate / own,
                        "embree_frame_s_best": t_embree.best, "embree_rays_per_s": rays_embree / t_embree.best,
                        "embree_ratio": rays_embree / t_embree.best / isect})
            del embree
        rows.append(row)
        del scene
    return rows


def measure(sizes=FIT_SIZES, repeats: int = 5, ratio_points=RATIO_POINTS, own_res: int = 512, small_res: int = SMALL,
            live_counts=LIVE_COUNTS) -> dict:
    """Every figure of this item (see the module docstring)."""
    t0 = time.perf_counter()
    out = {"scene": "classic", "spp": 1, "fit": fit(list(sizes), repeats),
           "warm_small": warm_small(2 * repeats, small_res),
           "live_scenes": live_scenes(list(live_counts), repeats, small_res), "own_rays": own_rays(own_res, repeats),
           "rays_vs_intersect": rays_vs_intersect([tuple(p) for p in ratio_points], repeats, repeats),
           "lane_utilisation": [lane_utilisation(res, spp) for res, spp in ratio_points]}
    out["seconds"] = time.perf_counter() - t0
    return out
