"""Runs every item of the benchmark with the sizes of the quick or the full mode."""

from __future__ import annotations

import sys
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import mitsuba as mi

from . import (
    adaptive,
    blender_export,
    farm,
    fixed_cost,
    glossy,
    gradients,
    instancers,
    lens_time,
    light_buffer,
    limit,
    memory,
    scaling,
    schedule,
    throughput,
    vs_path,
)
from .common import classic_scene, machine, versions
from .report import table, targets


@dataclass(frozen=True)
class Config:
    """Sizes and repeats of one bench mode."""

    mode: str
    repeats: int  # timed runs per figure (medians are reported)
    limit_repeats: int
    throughput_res: int  # item 2 (the 1024)
    throughput_spp: int
    path_res: int  # item 3
    path_spps: list[int] = field(default_factory=list)
    resolutions: list[int] = field(default_factory=list)  # item 4
    resolution_spp: int = 4
    triangles: list[int] = field(default_factory=list)
    triangle_res: int = 512
    triangle_spp: int = 4
    depths: list[int] = field(default_factory=list)
    depth_res: int = 512
    depth_spp: int = 4
    latency_res: int = 512  # the target's 512x512
    latency_spp: int = 4
    adaptive_res: int = 512  # item 5
    adaptive_more: list[int] = field(default_factory=list)  # item 5 again at these sizes (issue 14: 256, 1024)
    memory: tuple[int, int, int] = memory.FULL  # item 6: width, height, spp
    instancer_counts: list[int] = field(default_factory=list)  # item 7: PointInstancer sizes (flattened)
    instancer_instance_counts: list[int] = field(default_factory=list)  # ... kept as Mitsuba instances
    instancer_size: tuple[int, int, int] = (640, 480, 4)  # width, height, spp
    farm_frames: int = 0  # item 8: frames of the animation on 1 and 2 local Dask workers (0: not run)
    farm_res: tuple[int, int] = (128, 96)
    blender_export: bool = False  # item 9: a 786k-triangle Blender mesh to a scene ready to trace (bpy child)
    lens_time_res: int = 0  # depth of field and motion blur against path (0: not run)
    lens_time_ref_spp: int = 2048
    lens_time_spps: list[int] = field(default_factory=lambda: [1, 4, 16, 64, 256])
    glossy_res: tuple[int, int] = (0, 0)  # glossy rays: cost against error, and against path (0: not run)
    glossy_ref_spp: int = 4096
    fixed_sizes: list[int] = field(default_factory=lambda: list(fixed_cost.FIT_SIZES))  # the fixed cost per frame
    fixed_ratio_points: list[tuple[int, int]] = field(default_factory=lambda: list(fixed_cost.RATIO_POINTS))
    fixed_own_res: int = 512  # the frame against its own rays
    fixed_small_res: int = fixed_cost.SMALL  # the warm small frame, and with other scenes alive
    fixed_live_counts: list[int] = field(default_factory=lambda: list(fixed_cost.LIVE_COUNTS))
    schedule_points: list[tuple[str, int, int]] = field(default_factory=lambda: list(schedule.POINTS))  # the schedules
    # the light buffer: resolution, the mesh's triangles, frames of one view, rounds of them
    light_buffer: tuple[int, int, int, int] = (512, 200_000, 10, 3)
    gradient_res: int = 256  # derivatives: backward against forward and prb (square, 1 spp)
    gradient_memory: tuple[int, int, int] = gradients.FULL  # ... and the backward's peak memory (max_depth 8)


FULL = Config("full", repeats=5, limit_repeats=7, throughput_res=1024, throughput_spp=4,
              path_res=256, path_spps=[1, 4, 16, 64, 256, 1024],
              resolutions=[256, 512, 1024, 2048], resolution_spp=4,
              triangles=[1_000, 3_000, 10_000, 30_000, 100_000, 300_000, 1_000_000], triangle_res=512, triangle_spp=4,
              depths=[2, 4, 6, 8, 12, 16], depth_res=512, depth_spp=4, adaptive_res=512, memory=memory.FULL,
              instancer_counts=[200, 800, 1_600, 7_000, 30_000, 100_000], instancer_instance_counts=[50, 200])
QUICK = Config("quick", repeats=2, limit_repeats=2, throughput_res=512, throughput_spp=4,
               path_res=128, path_spps=[1, 4, 16, 64, 256],
               resolutions=[256, 512, 1024, 2048], resolution_spp=1,
               triangles=[1_000, 10_000, 100_000, 1_000_000], triangle_res=256, triangle_spp=1,
               depths=[2, 4, 8, 16], depth_res=256, depth_spp=1, adaptive_res=128, memory=(1920, 1080, 4),
               instancer_counts=[700, 7_000], fixed_sizes=[64, 128, 256], fixed_ratio_points=[(512, 1)],
               gradient_res=128, gradient_memory=(256, 256, 1),
               schedule_points=[("classic", 64, 1), ("classic", 512, 1), ("cornell", 128, 1)],
               light_buffer=(128, 20_000, 4, 1))
FULL = replace(FULL, adaptive_more=[256, 1024])  # the other sizes (1024^2: a 16x16 reference, a minute)
FULL = replace(FULL, blender_export=True)  # item 9: a Blender process of its own, the full mode only
FULL = replace(FULL, farm_frames=24)  # item 8 starts two local clusters (about a minute): the full mode only
FULL = replace(FULL, lens_time_res=128)  # lens and time: minutes of path references, the full mode only
FULL = replace(FULL, glossy_res=(96, 40))  # glossy rays: a minute or two at this size, the full mode only


def _step(log, name: str, fn, *args):
    log(f"bench: {name} ...")
    t0 = time.perf_counter()
    out = fn(*args)
    log(f"bench: {name} done in {time.perf_counter() - t0:.1f} s")
    return out


def run(config: Config, log=lambda msg: print(msg, file=sys.stderr, flush=True)) -> dict:
    """Every item; returns the results dictionary (what the JSON file holds)."""
    t0 = time.perf_counter()
    c = config
    r: dict = {"mode": c.mode, "config": asdict(c), "variant": mi.variant(), "machine": machine(),
               "versions": versions(),
               "notes": ["times are medians of warm runs (kernels compiled) unless named first or cold; rays/s of "
                         "items 1 and 2 (and their ratio) use the best run of each, the medians are beside them",
                         "warm runs reuse seed 0: in aa='sampler' mode each new seed recompiles a few kernels "
                         "(scaling.latency.new_seed)"]}

    def limits():
        classic = classic_scene((c.throughput_res, c.throughput_res))
        out = {"classic": limit.measure(classic, c.throughput_spp, c.limit_repeats)}
        base, _, with_integrator = vs_path.scenes(c.throughput_res)
        equivalent = mi.load_dict(with_integrator(base, {"type": "whitted"}))
        out["whitted_equivalent"] = limit.measure(equivalent, c.throughput_spp, c.limit_repeats)
        return out

    r["limit"] = _step(log, "1 limit", limits)
    r["throughput"] = _step(log, "2 whitted throughput", throughput.measure, c.throughput_res, c.throughput_spp,
                            c.repeats, r["limit"]["classic"])
    r["vs_path"] = _step(log, "3 against path", vs_path.measure, c.path_res, c.path_spps, c.repeats)
    r["scaling"] = {
        "resolution": _step(log, "4 scaling: resolution", scaling.resolution, c.resolutions, c.resolution_spp,
                            c.repeats),
        "triangles": _step(log, "4 scaling: triangles", scaling.triangles, c.triangles, c.triangle_res,
                           c.triangle_spp, c.repeats, c.limit_repeats),
        "max_depth": _step(log, "4 scaling: max_depth", scaling.max_depth, c.depths, c.depth_res, c.depth_spp),
        "latency": _step(log, "4 first-render latency", scaling.latency, c.latency_res, c.latency_spp),
    }
    r["fixed_cost"] = _step(log, "fixed cost per frame", fixed_cost.measure, c.fixed_sizes, c.repeats,
                            c.fixed_ratio_points, c.fixed_own_res, c.fixed_small_res, c.fixed_live_counts)
    r["adaptive"] = _step(log, "5 adaptive vs grid", adaptive.measure, c.adaptive_res, c.repeats)
    r["adaptive"]["more"] = [_step(log, f"5 adaptive vs grid at {res}^2", adaptive.measure, res, c.repeats)
                             for res in c.adaptive_more]
    r["memory"] = _step(log, "6 peak memory", memory.measure, *c.memory)
    r["instancers"] = _step(log, "7 point instancers", instancers.measure, c.instancer_counts, *c.instancer_size,
                            c.instancer_instance_counts)
    if c.farm_frames:
        r["distributed"] = _step(log, "8 distributed frames", farm.measure, c.farm_frames, c.farm_res)
    if c.blender_export:
        r["blender_export"] = _step(log, "9 Blender export", blender_export.measure)
    if c.lens_time_res:
        r["lens_time"] = _step(log, "lens and time", lens_time.measure, c.lens_time_res, c.lens_time_ref_spp,
                               c.lens_time_spps, c.repeats)
    if c.glossy_res[0]:
        r["glossy"] = _step(log, "glossy rays", glossy.measure, c.glossy_res, c.glossy_ref_spp, c.repeats,
                            [4, 16, 64], log)
    r["schedule"] = _step(log, "tree schedules", schedule.measure, c.schedule_points, c.repeats)
    r["light_buffer"] = _step(log, "light buffer", light_buffer.measure, *c.light_buffer[:3], c.light_buffer[3],
                              max(3, c.repeats))
    r["gradients"] = _step(log, "derivatives", gradients.measure, c.gradient_res, 1, c.repeats, c.gradient_memory)
    r["seconds"] = time.perf_counter() - t0
    r["targets"] = targets(r)
    return r


def write_plots(results: dict, folder: Path) -> list[Path]:
    """``scaling.png`` (item 4) and ``adaptive.png`` (item 5) in ``folder``."""
    from . import plots

    folder.mkdir(parents=True, exist_ok=True)
    return [plots.scaling(results["scaling"], folder / "scaling.png"),
            plots.adaptive(results["adaptive"], folder / "adaptive.png")]


__all__ = ["FULL", "QUICK", "Config", "run", "table", "write_plots"]
