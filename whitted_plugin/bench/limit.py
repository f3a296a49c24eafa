"""Item 1, the limit: how fast Embree (through Mitsuba) intersects camera rays with a scene.

The rays are the ones ``whitted`` would cast first for the same image: through every pixel at
``spp`` random offsets. Each timed run gets fresh rays (another seed): Dr.Jit would otherwise
reuse the still-alive result of an identical expression and time nothing. Timed:

* ``ray_intersect``: nearest hit plus the surface interaction the integrator reads (t, p, n,
  uv, shape), every field evaluated;
* ``ray_intersect_preliminary``: nearest hit only (t, shape, primitive index);
* ``ray_test``: any hit (shadow rays), its mask reduced by ``dr.count`` so the kernel must run.
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi

from ..integrators.frame import camera_rays
from .common import Timing, kernel_log, sync


def primary_rays(sensor: mi.Sensor, spp: int, seed: int) -> mi.Ray3f:
    """``spp`` camera rays through random points of every pixel of the sensor's film, evaluated."""
    w, h = sensor.film().crop_size()
    n = w * h * spp
    lane = dr.arange(mi.UInt32, n)
    pixel = lane // spp
    rng = mi.PCG32(size=n, initstate=lane, initseq=dr.opaque(mi.UInt64, seed + 1))
    corner = mi.Point2f(mi.Float(pixel % w), mi.Float(pixel // w)) + mi.Point2f(sensor.film().crop_offset())
    pos = corner + mi.Point2f(rng.next_float32(), rng.next_float32())
    rays, _ = camera_rays(sensor, pos)
    rays = mi.Ray3f(rays)
    dr.eval(rays)
    sync()
    return rays


def _timed(scene: mi.Scene, sensor: mi.Sensor, spp: int, repeats: int, seed0: int, query) -> tuple[Timing, dict]:
    """Time ``query(scene, rays)`` (which evaluates what it computes) on fresh rays per run."""
    seconds, facts = [], {}
    for k in range(repeats + 1):  # the first run compiles and warms up, untimed
        rays = primary_rays(sensor, spp, seed0 + k)
        with kernel_log() as ks:
            t = query(scene, rays, facts)
        if k:
            seconds.append(t)
            facts["kernel_execution_ms"] = ks.execution_ms
            facts["kernels"] = ks.launched
        del rays
    return Timing(seconds), facts


def _intersect(scene: mi.Scene, rays: mi.Ray3f, facts: dict) -> float:
    import time

    t0 = time.perf_counter()
    si = scene.ray_intersect(rays)
    dr.eval(si.t, si.p, si.n, si.uv, si.shape)
    sync()
    t = time.perf_counter() - t0
    valid = si.is_valid()
    facts["hits"] = int(dr.count(valid)[0])
    facts["mean_t"] = float(dr.sum(dr.select(valid, si.t, 0.0))[0]) / max(facts["hits"], 1)
    return t


def _preliminary(scene: mi.Scene, rays: mi.Ray3f, facts: dict) -> float:
    import time

    t0 = time.perf_counter()
    pi = scene.ray_intersect_preliminary(rays)
    dr.eval(pi.t, pi.shape, pi.prim_index)
    sync()
    t = time.perf_counter() - t0
    facts["hits"] = int(dr.count(dr.isfinite(pi.t))[0])
    return t


def _test(scene: mi.Scene, rays: mi.Ray3f, facts: dict) -> float:
    import time

    t0 = time.perf_counter()
    hit = dr.count(scene.ray_test(rays))
    dr.eval(hit)
    sync()
    t = time.perf_counter() - t0
    facts["hits"] = int(hit[0])
    return t


def measure(scene: mi.Scene, spp: int, repeats: int, tracer=None) -> dict:
    """Rays per second of the three queries on ``scene``'s camera rays (``spp`` per pixel): the best
    run (interference on a shared machine only ever slows a run down), the median beside it.
    ``tracer``: something else with the scene's queries (a prepared
    :class:`~whitted_plugin.integrators.small_scene.SmallScene`) to time instead of the scene."""
    sensor = scene.sensors()[0]
    w, h = sensor.film().crop_size()
    rays = w * h * spp
    out: dict = {"rays": rays, "resolution": [w, h], "spp": spp}
    for name, query, seed in (("ray_intersect", _intersect, 1000), ("ray_intersect_preliminary", _preliminary, 2000),
                              ("ray_test", _test, 3000)):
        timing, facts = _timed(scene if tracer is None else tracer, sensor, spp, repeats, seed, query)
        out[name] = {**timing.to_dict(), "rays_per_s": rays / timing.best, "rays_per_s_median": rays / timing.median,
                     **facts}
    isect, test = out["ray_intersect"], out["ray_test"]
    out["test_over_intersect"] = test["rays_per_s"] / isect["rays_per_s"]
    # Both find the same geometry (the test any hit, the intersection the nearest).
    out["sane"] = bool(out["test_over_intersect"] < 10 and isect["hits"] > 0
                       and abs(test["hits"] - isect["hits"]) <= 0.01 * rays)
    return out
