"""Where the samples of a pass go on the film, and the camera rays through them.

Four sample patterns (the ``aa`` parameter): ``sampler`` places ``spp`` samples per pixel with the
scene's Mitsuba sampler and splats them with the film's filter; ``grid`` puts them at the centres
of an ``n x n`` grid of cells; ``jitter`` moves each inside its cell; ``adaptive`` (see
:mod:`.adaptive`) refines where the image has contrast. Grid, jitter and adaptive are box
filtered. Their positions, and everything else random in the tree, are keyed by the sample's
index in the whole image, so splitting a render into passes does not change a single bit.
"""

from __future__ import annotations

from dataclasses import dataclass

import drjit as dr
import mitsuba as mi

from .random import hash_2d

AA_MODES = ("sampler", "grid", "jitter", "adaptive")


@dataclass
class Samples:
    """One pass of samples: film positions, their pixel in the crop window, and global sample ids."""

    pos: mi.Point2f  # continuous film coordinates, crop offset included
    pixel: mi.UInt32  # index of the pixel (row-major within the crop window)
    inside: mi.Bool  # false for samples in the filter's border outside the crop window
    index: mi.UInt32  # sample id in the whole image: pixel * samples_per_pixel + k


@dataclass
class Band:
    """Rows ``[y0, y1)`` of the (bordered) crop window, rendered as one pass."""

    y0: int
    y1: int
    seed: int  # sampler seed of this pass (sampler mode)


def border(film: mi.Film, aa: str) -> int:
    return film.rfilter().border_size() if aa == "sampler" and film.sample_border() else 0


def band_samples(film: mi.Film, band: Band, spp: int, aa: str, n: int, sampler: mi.Sampler | None,
                 seed) -> Samples:
    """The samples of every pixel in ``band``: ``spp`` from the sampler, or ``n x n`` (times ``spp``
    for jitter) on a grid."""
    w_s, h_s = film.crop_size()
    b_s = border(film, aa)
    rows = band.y1 - band.y0
    lane = dr.arange(mi.UInt32, (w_s + 2 * b_s) * rows * spp)
    # Sizes and offsets as opaque values: a new resolution or band must not compile new kernels.
    w, h, b, width = (dr.opaque(mi.Int32, v) for v in (w_s, h_s, b_s, w_s + 2 * b_s))
    spp_o = dr.opaque(mi.UInt32, spp)
    local = lane // spp_o
    k = lane - local * spp_o
    y = mi.Int32(local) // width + dr.opaque(mi.Int32, band.y0) - b
    x = mi.Int32(local) % width - b
    inside = (x >= 0) & (y >= 0) & (x < w) & (y < h)
    pixel = mi.UInt32(dr.clip(y, 0, h - 1) * w + dr.clip(x, 0, w - 1))
    index = pixel * spp_o + k
    ox, oy = film.crop_offset()
    base = mi.Point2f(mi.Float(x + dr.opaque(mi.Int32, ox)), mi.Float(y + dr.opaque(mi.Int32, oy)))
    if aa == "sampler":
        offset = sampler.next_2d()
    else:
        n_o = dr.opaque(mi.UInt32, n)
        cell = k % (n_o * n_o)
        offset = mi.Point2f(mi.Float(cell % n_o), mi.Float(cell // n_o))
        offset += 0.5 if aa == "grid" else hash_2d(index, seed, dr.opaque(mi.UInt32, 0xFFFF), mi.UInt32(0))
        offset /= mi.Float(n_o)
    return Samples(base + offset, pixel, inside, index)


def camera_rays(sensor: mi.Sensor, pos: mi.Point2f, aperture: mi.Point2f | None = None):
    """Rays through continuous film positions; returns ``(rays, weights)``."""
    film = sensor.film()
    scale = dr.rcp(mi.ScalarVector2f(film.crop_size()))
    offset = -mi.ScalarVector2f(film.crop_offset()) * scale
    ray, weight = sensor.sample_ray_differential(
        sensor.shutter_open(), 0.0, dr.fma(pos, scale, offset),
        aperture if aperture is not None else mi.Point2f(0.5))
    return ray, mi.Color3f(weight)


def prepare_sampler(sensor: mi.Sensor, seed: int, spp: int, lanes: int) -> mi.Sampler:
    """A clone of the sensor's sampler, seeded for a wavefront of ``lanes`` samples, ``spp`` per pixel."""
    sampler = sensor.sampler().clone()
    sampler.set_sample_count(spp)
    sampler.set_samples_per_wavefront(spp)
    if lanes >= 2**32:
        raise ValueError(f"{lanes} samples exceed one wavefront (2^32)")
    sampler.seed(seed, lanes)
    return sampler
