"""Rendering one frame: passes under a memory budget, antialiasing patterns, film and AOVs."""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass, field

import drjit as dr
import mitsuba as mi

from ..errors import RenderCancelled
from .adaptive import render_adaptive
from .camera import band_samples, border, camera_rays, prepare_sampler
from .passes import BYTES_PER_LANE, plan_bands
from .random import hash_2d

# progress(fraction_done) -> True to stop after the current pass
Progress = Callable[[float], bool | None]


@dataclass
class FrameStats:
    """What the last frame cost."""

    rays: int = 0
    passes: int = 0
    samples: int = 0
    primary: int = 0
    refined: list = field(default_factory=list)


@dataclass
class AASettings:
    mode: str = "sampler"
    grid: int = 3
    threshold: tuple = (0.25, 0.2, 0.4)
    max_level: int = 3
    memory_budget_mb: float = 1024.0


def samples_per_pixel(aa: AASettings, spp: int) -> int:
    if aa.mode == "grid":
        return aa.grid * aa.grid
    if aa.mode == "jitter":
        return aa.grid * aa.grid * spp
    return spp


class _Cancel:
    def __init__(self, progress: Progress | None):
        self.progress, self.requested = progress, False

    def __call__(self, fraction: float) -> None:
        if self.progress is not None and self.progress(min(1.0, fraction)):
            self.requested = True


def render_frame(trace, aov_names: list[str], aov_values, scene: mi.Scene, sensor: mi.Sensor, seed: int,
                 spp: int, aa: AASettings, progress: Progress | None, stats: FrameStats, develop: bool = True):
    """Render ``sensor``'s film; ``trace(rays, ids, progress)`` traces a batch of camera rays."""
    film = sensor.film()
    w, h = film.crop_size()
    film.prepare(aov_names)
    block = film.create_block()
    counts = dr.zeros(mi.UInt32, w * h)
    eye = mi.Point3f(sensor.world_transform().translation())
    cancel = _Cancel(progress)
    box = aa.mode != "sampler" or film.rfilter().is_box_filter()
    alpha = mi.has_flag(film.flags(), mi.FilmFlags.Alpha)

    def put(L, valid, result):
        """The block channels of a sample: colour, alpha (if the film has it), weight, AOVs."""
        weight = dr.full(mi.Float, 1.0, dr.width(L))
        return [L.x, L.y, L.z] + ([dr.select(valid, 1.0, 0.0)] if alpha else []) + [weight] + aov_values(result)

    if aa.mode == "adaptive":
        _render_adaptive(trace, put, block, counts, film, sensor, eye, seed, aa, cancel, stats)
    else:
        spp_px = samples_per_pixel(aa, spp)
        b = border(film, aa.mode)
        bands = plan_bands(h + 2 * b, w + 2 * b, spp_px, aa.memory_budget_mb, seed)
        stats.passes, stats.samples, stats.primary = len(bands), 0, 0
        start_mb = _resident_mb()
        for i, band in enumerate(bands):
            lanes = (w + 2 * b) * (band.y1 - band.y0) * spp_px
            sampler = prepare_sampler(sensor, band.seed, spp_px, lanes) if aa.mode == "sampler" else None
            samples = band_samples(film, band, spp_px, aa.mode, aa.grid, sampler, dr.opaque(mi.UInt32, seed))
            aperture = None
            if sensor.needs_aperture_sample():
                aperture = sampler.next_2d() if sampler is not None else hash_2d(
                    samples.index, dr.opaque(mi.UInt32, seed), dr.opaque(mi.UInt32, 0xFFFE), mi.UInt32(0))
            rays, weight = camera_rays(sensor, samples.pos, aperture)
            result = trace(rays, samples.index, lambda f, i=i: cancel((i + f) / len(bands)))
            _depth_from_eye(result, rays, eye)
            L = result.L * weight
            if box:
                # One value per pixel (its samples are consecutive lanes): no atomics, a fixed sum order.
                w_o = dr.opaque(mi.UInt32, w)
                pixel = dr.arange(mi.UInt32, w * (band.y1 - band.y0)) + dr.opaque(mi.UInt32, band.y0 * w)
                pos = mi.Point2f(mi.Float(pixel % w_o), mi.Float(pixel // w_o)) + mi.Point2f(film.crop_offset())
                block.put(pos, [dr.block_sum(v, spp_px) / spp_px for v in put(L, result.valid, result)])
            else:
                block.put(samples.pos, put(L, result.valid, result))
            dr.scatter_add(counts, result.rays, samples.pixel, samples.inside)
            dr.eval(block.tensor(), counts)
            del samples, rays, weight, result, L, sampler
            resident = _resident_mb()
            if len(bands) > 1 and (resident is None or resident > start_mb + aa.memory_budget_mb):
                # The tree's arrays differ in size from pass to pass and Dr.Jit's allocator keeps
                # every size it has seen: give them back once they exceed the budget (not after every
                # pass: fresh pages cost a third of a pass's time).
                dr.flush_malloc_cache()
            stats.samples += lanes
            cancel((i + 1) / len(bands))
            if cancel.requested and i + 1 < len(bands):
                raise RenderCancelled(i + 1, len(bands))
        stats.primary = stats.samples
    stats.rays = int(dr.sum(mi.UInt64(counts)).numpy().item())
    film.put_block(block)
    if not develop:
        return block.tensor()
    image = film.develop()
    if "rays.count" in aov_names:
        image = _with_channel(image, mi.Float(counts), aov_names.index("rays.count") - len(aov_names))
    return image


def _resident_mb() -> float | None:
    """This process's resident memory in MiB (Linux), or None where it cannot be read (then the
    allocator is flushed after every pass)."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError, IndexError):
        return None


def _depth_from_eye(result, rays, eye) -> None:
    if result.depth is None:
        return
    near = dr.dot(rays.o - eye, rays.d)
    result.depth = dr.select(result.depth > 0, result.depth + near, 0.0)


def _render_adaptive(trace, put, block, counts, film, sensor, eye, seed, aa, cancel, stats):
    w, h = film.crop_size()
    budget_lanes = max(1024, int(aa.memory_budget_mb * 2**20 / BYTES_PER_LANE))
    first: list = []  # per-point [alpha, weight, AOVs...] of level 0 (corners, then centres)
    level = [0]  # refinement levels traced so far
    stats.primary = stats.passes = 0

    def trace_points(pos: mi.Point2f, ids: mi.UInt32):
        """Trace film positions in chunks that fit the budget."""
        n = dr.width(pos)
        L = dr.zeros(mi.Color3f, n)
        rays_out = dr.zeros(mi.UInt32, n)
        level0 = not first
        for start in range(0, n, budget_lanes):
            sel = dr.arange(mi.UInt32, min(budget_lanes, n - start)) + start
            rays, weight = camera_rays(sensor, dr.gather(mi.Point2f, pos, sel))
            result = trace(rays, dr.gather(mi.UInt32, ids, sel), None)
            dr.scatter(L, result.L * weight, sel)
            dr.scatter(rays_out, result.rays, sel)
            if level0:
                _depth_from_eye(result, rays, eye)
                extra = put(dr.zeros(mi.Color3f, dr.width(result.valid)), result.valid, result)[3:]
                if not first:
                    first.extend(dr.zeros(mi.Float, n) for _ in extra)
                for target, v in zip(first, extra, strict=True):
                    dr.scatter(target, v, sel)
                dr.eval(first)
            dr.eval(L, rays_out)
            stats.passes += 1
        stats.primary += n
        level[0] += 1
        cancel(min(0.95, stats.primary / (4.0 * w * h)))
        if cancel.requested and level[0] <= aa.max_level:  # stop between refinement levels
            raise RenderCancelled(level[0], aa.max_level + 1)
        return L, rays_out

    res = render_adaptive(trace_points, (w, h), tuple(film.crop_offset()), mi.ScalarColor3f(aa.threshold),
                          aa.max_level, dr.opaque(mi.UInt32, seed))
    stats.refined, stats.samples = res.refined, stats.primary
    # Alpha and AOVs come from the pixel centres, which level 0 traced after the corner lattice.
    pixel = dr.arange(mi.UInt32, w * h)
    centre = pixel + (w + 1) * (h + 1)
    values = [res.L.x, res.L.y, res.L.z] + [dr.gather(mi.Float, v, centre) for v in first]
    pos = mi.Point2f(mi.Float(pixel % w), mi.Float(pixel // w)) + mi.Point2f(film.crop_offset())
    block.put(pos, values)
    dr.scatter(counts, res.rays, pixel)
    dr.eval(block.tensor(), counts)
    cancel(1.0)


def _with_channel(image: mi.TensorXf, values: mi.Float, channel: int) -> mi.TensorXf:
    """``image`` with channel ``channel`` (negative: from the end) replaced by ``values``."""
    h, w, c = image.shape
    data = image.array
    dr.scatter(data, values, dr.arange(mi.UInt32, w * h) * c + (c + channel))
    return mi.TensorXf(data, image.shape)


__all__ = ["AASettings", "FrameStats", "RenderCancelled", "render_frame"]
