"""Item 2: ``whitted`` on the classic scene: time, rays cast (shadow rays included), rays per second,
and the ratio to the ``ray_intersect`` limit of item 1 on the same scene and the same primary rays."""

from __future__ import annotations

from .common import classic_scene, kernel_log, render, time_runs


def measure(resolution: int, spp: int, repeats: int, limit: dict) -> dict:
    """Warm renders of the classic scene at ``resolution``^2 and ``spp`` (the scene's sampler)."""
    scene = classic_scene((resolution, resolution))
    integrator = scene.integrator()
    # One seed for every run: in aa="sampler" mode a new seed recompiles a few kernels (see the report).
    timing, _ = time_runs(lambda k: render(scene, spp, seed=0), repeats, warmup=1)
    stats = integrator.stats
    with kernel_log(top=6) as kernels:  # one more warm render, for where its time goes
        render(scene, spp, seed=0)
    rays_per_s = stats.rays / timing.best  # best run, as the limit's
    limit_rate = limit["ray_intersect"]["rays_per_s"]
    return {
        "resolution": [resolution, resolution], "spp": spp, "aa": integrator.pattern.name,
        "max_depth": integrator.config.max_depth, **timing.to_dict(),
        "rays": stats.rays, "primary": stats.primary, "passes": stats.passes,
        "rays_per_primary": stats.rays / stats.primary,
        "rays_per_s": rays_per_s, "rays_per_s_median": stats.rays / timing.median,
        "ratio_to_ray_intersect": rays_per_s / limit_rate,
        "ratio_to_ray_test": rays_per_s / limit["ray_test"]["rays_per_s"],
        "limit_rays_per_s": limit_rate,
        "kernels": kernels.to_dict(),
    }
