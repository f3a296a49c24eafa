"""Primary rays and the film: where each sample starts, and where its value lands."""

from __future__ import annotations

from dataclasses import dataclass

import drjit as dr
import mitsuba as mi


@dataclass
class PrimaryRays:
    """One wavefront of camera rays: the rays, their sensor weights, splat positions and pixel ids."""

    ray: mi.RayDifferential3f
    weight: mi.Color3f
    pos: mi.Vector2f
    pixel: mi.UInt32
    inside: mi.Bool


def prepare_sampler(sensor: mi.Sensor, seed: int, spp: int) -> tuple[mi.Sampler, int]:
    """Clone and seed the sensor's sampler for one wavefront of ``pixels x spp`` samples."""
    film = sensor.film()
    sampler = sensor.sampler().clone()
    if spp != 0:
        sampler.set_sample_count(spp)
    spp = sampler.sample_count()
    sampler.set_samples_per_wavefront(spp)
    size = film.crop_size()
    if film.sample_border():
        size += 2 * film.rfilter().border_size()
    wavefront = int(dr.prod(size)) * spp
    if wavefront >= 2**32:
        raise ValueError(f"{wavefront} samples exceed one wavefront (2^32): use fewer samples per pixel")
    sampler.seed(seed, wavefront)
    return sampler, spp


def sample_primary_rays(sensor: mi.Sensor, sampler: mi.Sampler, spp: int) -> PrimaryRays:
    """Camera rays for every pixel of the film's crop window, ``spp`` each, placed by the sampler."""
    film = sensor.film()
    size = film.crop_size()
    border = film.rfilter().border_size() if film.sample_border() else 0
    size_b = size + 2 * border
    idx = dr.arange(mi.UInt32, int(dr.prod(size_b)) * spp) // dr.opaque(mi.UInt32, spp)
    pos = mi.Vector2i()
    pos.y = mi.Int32(idx // size_b[0])
    pos.x = mi.Int32(idx) - pos.y * size_b[0]
    pos -= border
    inside = (pos.x >= 0) & (pos.y >= 0) & (pos.x < size[0]) & (pos.y < size[1])
    pixel = mi.UInt32(dr.maximum(pos.y, 0) * size[0] + dr.maximum(pos.x, 0))
    pos += mi.Vector2i(film.crop_offset())

    pos_f = mi.Vector2f(pos) + sampler.next_2d()
    # The sensor expects positions relative to the crop window, in [0, 1]^2.
    scale = dr.rcp(mi.ScalarVector2f(size))
    offset = -mi.ScalarVector2f(film.crop_offset()) * scale
    aperture = sampler.next_2d() if sensor.needs_aperture_sample() else mi.Point2f(0.5)
    time = sensor.shutter_open()
    if sensor.shutter_open_time() > 0:
        time += sampler.next_1d() * sensor.shutter_open_time()
    ray, weight = sensor.sample_ray_differential(time, 0.0, dr.fma(pos_f, scale, offset), aperture)
    # A box filter puts the whole sample in its pixel: splat at the pixel to avoid rounding at edges.
    splat = mi.Vector2f(pos) if film.rfilter().is_box_filter() else pos_f
    return PrimaryRays(ray, mi.Color3f(weight), splat, pixel, inside)


def splat(film: mi.Film, block: mi.ImageBlock, rays: PrimaryRays, L, valid, aovs: list) -> None:
    """Accumulate sample values into an image block with the film's reconstruction filter."""
    rgb = L * rays.weight
    values = [rgb.x, rgb.y, rgb.z]
    if mi.has_flag(film.flags(), mi.FilmFlags.Alpha):
        values.append(dr.select(valid, 1.0, 0.0))
    values.append(mi.Float(1.0))
    block.put(rays.pos, values + aovs)
