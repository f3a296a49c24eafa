"""The patterns that place a fixed number of samples in every pixel: ``sampler``, ``grid``, ``jitter``.

They share one render loop: the frame is split into bands of whole rows under the memory budget,
each band is one wavefront, and a pixel's samples are consecutive lanes. ``sampler`` lets the
scene's Mitsuba sampler place ``spp`` samples (as many as the sampler keeps of ``spp``: some round
it) and splats them with the film's filter (a box filter sums them directly); ``grid`` puts
``n x n`` samples at cell centres; ``jitter`` moves each inside its cell, ``spp`` such grids. Grid
and jitter are box filtered. Positions, and everything else random in the tree, are keyed by the
sample's index in the whole image.
"""

from __future__ import annotations

from dataclasses import dataclass

import drjit as dr
import mitsuba as mi

from .base import Band, Pattern, plan_bands
from .random import jitter_position, lens_position, stratified_time


@dataclass
class Samples:
    """One pass of samples: film positions, their pixel in the crop window, and global sample ids."""

    pos: mi.Point2f  # continuous film coordinates, crop offset included
    pixel: mi.UInt32  # index of the pixel (row-major within the crop window)
    inside: mi.Bool  # false for samples in the filter's border outside the crop window
    index: mi.UInt32  # sample id in the whole image: pixel * samples_per_pixel + k


def _divmod(a: mi.Int32, b: int) -> tuple[mi.Int32, mi.Int32]:
    """``a // b`` and ``a % b`` for ``0 <= a < 2^31`` and a divisor ``b >= 1`` held opaque (one kernel for
    every ``b``). x86 has no vector integer division: LLVM divides lane by lane, and the camera samples'
    kernel spent most of its time there. A double-precision quotient is within one of the exact one (its
    relative error is below 2^-52), and one correction each way makes it exact."""
    b_o = dr.opaque(mi.Int32, b)
    q = mi.Int32(mi.Float64(a) * dr.opaque(mi.Float64, 1.0 / b))
    r = a - q * b_o
    low = r < 0
    q, r = dr.select(low, q - 1, q), dr.select(low, r + b_o, r)
    high = r >= b_o
    return dr.select(high, q + 1, q), dr.select(high, r - b_o, r)


class BandedPattern(Pattern):
    """A fixed number of samples per pixel, rendered in bands of rows (see the module docstring)."""

    def border(self, film: mi.Film) -> int:
        """Pixels of filter border around the crop window that are traced too (splatting filters only)."""
        return 0

    def offsets(self, k: mi.UInt32, index: mi.UInt32, sampler: mi.Sampler | None, seed) -> mi.Point2f:
        """Where sample ``k`` of its pixel falls inside the pixel, in [0, 1)^2."""
        raise NotImplementedError

    def lens_sample(self, index: mi.UInt32, sampler: mi.Sampler | None, seed) -> mi.Point2f:
        """The aperture position of each sample (for sensors with a lens)."""
        return lens_position(index, seed)

    def time_sample(self, samples: Samples, spp: int, sampler: mi.Sampler | None, seed) -> mi.Float:
        """When in the shutter interval each sample is taken, in [0, 1) (scenes that move): stratified
        over the ``spp`` samples of its pixel."""
        spp_o = dr.opaque(mi.UInt32, spp)
        return stratified_time(samples.index - samples.pixel * spp_o, spp_o, samples.pixel, samples.index, seed)

    def band_samples(self, film: mi.Film, band: Band, spp: int, sampler: mi.Sampler | None, seed) -> Samples:
        """The ``spp`` samples of every pixel in ``band`` (``spp`` here: camera samples per pixel)."""
        w_s, h_s = film.crop_size()
        b_s = self.border(film)
        rows = band.y1 - band.y0
        lane = dr.arange(mi.UInt32, (w_s + 2 * b_s) * rows * spp)
        # Sizes and offsets as opaque values: a new resolution or band must not compile new kernels.
        w, h, b = (dr.opaque(mi.Int32, v) for v in (w_s, h_s, b_s))
        spp_o = dr.opaque(mi.UInt32, spp)
        local, k = _divmod(mi.Int32(lane), spp)
        row, x = _divmod(local, w_s + 2 * b_s)
        y = row + dr.opaque(mi.Int32, band.y0) - b
        x = x - b
        k = mi.UInt32(k)
        inside = (x >= 0) & (y >= 0) & (x < w) & (y < h)
        pixel = mi.UInt32(dr.clip(y, 0, h - 1) * w + dr.clip(x, 0, w - 1))
        index = pixel * spp_o + k
        ox, oy = film.crop_offset()
        base = mi.Point2f(mi.Float(x + dr.opaque(mi.Int32, ox)), mi.Float(y + dr.opaque(mi.Int32, oy)))
        return Samples(base + self.offsets(k, index, sampler, seed), pixel, inside, index)

    def prepare_sampler(self, sensor: mi.Sensor, seed: int, spp: int, lanes: int) -> mi.Sampler | None:
        """The Mitsuba sampler a band draws from, or None when the pattern needs none."""
        return None

    def sample_count(self, sensor: mi.Sensor, spp: int) -> int:
        """The render call's ``spp`` as this pattern uses it (the sampler pattern lets the sampler round it)."""
        return spp

    def render(self, job, spp: int) -> None:
        film = job.film
        w, h = film.size
        spp_px = self.samples_per_pixel(self.sample_count(job.sensor, spp))
        b = self.border(film.mi_film)
        bands = plan_bands(h + 2 * b, w + 2 * b, spp_px, job.budget_mb, job.seed)
        box = self.box_filtered(film.mi_film)
        seed = dr.opaque(mi.UInt32, job.seed)
        for i, band in enumerate(bands):
            lanes = (w + 2 * b) * (band.y1 - band.y0) * spp_px
            sampler = self.prepare_sampler(job.sensor, band.seed, spp_px, lanes)
            samples = self.band_samples(film.mi_film, band, spp_px, sampler, seed)
            lens = self.lens_sample(samples.index, sampler, seed) if job.sensor.needs_aperture_sample() else None
            time = self.time_sample(samples, spp_px, sampler, seed) if job.moving else None
            L, result = job.trace(samples.pos, samples.index, lens, lambda f, i=i: job.report((i + f) / len(bands)),
                                  time)
            if box:
                # One value per pixel (its samples are consecutive lanes): no atomics, a fixed sum order.
                # The ray counts are stored so too (at 512^2 their atomic add took ~5 ms).
                first = dr.arange(mi.UInt32, dr.width(samples.pixel) // spp_px) * spp_px  # each pixel's first lane
                sums = _pixel_sums([*film.sample_values(L, result), result.rays], first, spp_px)
                film.put_rows(band.y0, band.y1, [v / spp_px for v in sums[:-1]])
                film.put_rays(sums[-1], samples.pixel if spp_px == 1 else dr.gather(mi.UInt32, samples.pixel, first))
            else:
                film.splat(samples.pos, film.sample_values(L, result))
                film.add_rays(result.rays, samples.pixel, samples.inside)
            film.evaluate()
            del samples, result, L, sampler
            job.end_pass(i, len(bands), lanes)


def _pixel_sums(values: list, first: mi.UInt32, n: int) -> list:
    """Each pixel's sum of its ``n`` consecutive samples (from its lane ``first``), of every array of
    ``values``, left lazy: added up in the kernels that store them. (``dr.block_sum`` made one
    reduction kernel per channel, 3.5 ms each at 1024^2 4 spp; evaluated on their own, the sums'
    gathers before the kernel's non-temporal stores took 17-19 ms.)"""
    if n == 1:
        return values
    out = []
    for v in values:
        total = dr.gather(type(v), v, first)
        for k in range(1, n):
            total += dr.gather(type(v), v, first + k)
        out.append(total)
    return out


class SamplerPattern(BandedPattern):
    """``sampler``: the scene's Mitsuba sampler places ``spp`` samples; the film's filter splats them."""

    name = "sampler"
    splittable = True

    def samples_per_pixel(self, spp: int) -> int:
        return spp

    def border(self, film: mi.Film) -> int:
        return film.rfilter().border_size() if film.sample_border() else 0

    def box_filtered(self, film) -> bool:
        return film.rfilter().is_box_filter()

    def offsets(self, k, index, sampler, seed) -> mi.Point2f:
        return sampler.next_2d()

    def lens_sample(self, index, sampler, seed) -> mi.Point2f:
        return sampler.next_2d()

    def time_sample(self, samples, spp, sampler, seed) -> mi.Float:
        return sampler.next_1d()

    def sample_count(self, sensor: mi.Sensor, spp: int) -> int:
        """The count the sampler takes for ``spp``, as Mitsuba's own render() does: it asks the sampler
        for ``spp`` and uses what it keeps (``stratified`` rounds 10 up to 16, ``orthogonal`` 16 up to
        25, ``ldsampler`` to a power of two)."""
        sampler = sensor.sampler().clone()
        sampler.set_sample_count(spp)
        return int(sampler.sample_count())

    def prepare_sampler(self, sensor: mi.Sensor, seed: int, spp: int, lanes: int) -> mi.Sampler:
        """A clone of the sensor's sampler, seeded for a wavefront of ``lanes`` samples, ``spp`` per pixel
        (a count the sampler keeps: see :meth:`sample_count`)."""
        sampler = sensor.sampler().clone()
        sampler.set_sample_count(spp)
        sampler.set_samples_per_wavefront(spp)
        if lanes >= 2**32:
            raise ValueError(f"{lanes} samples exceed one wavefront (2^32)")
        sampler.seed(seed, lanes)
        return sampler

    def describe(self, spp: int) -> str:
        return f"{spp} samples"


class GridPattern(BandedPattern):
    """``grid``: ``n x n`` samples at the centres of the cells of each pixel (the call's spp is ignored)."""

    name = "grid"

    def __init__(self, n: int):
        self.n = n

    def samples_per_pixel(self, spp: int) -> int:
        return self.n * self.n

    def cell(self, k: mi.UInt32) -> mi.Point2f:
        n_o = dr.opaque(mi.UInt32, self.n)
        c = k % (n_o * n_o)
        return mi.Point2f(mi.Float(c % n_o), mi.Float(c // n_o))

    def offsets(self, k, index, sampler, seed) -> mi.Point2f:
        return (self.cell(k) + 0.5) / mi.Float(dr.opaque(mi.UInt32, self.n))

    def describe(self, spp: int) -> str:
        return f"{self.n}x{self.n} grid"


class JitterPattern(GridPattern):
    """``jitter``: ``spp`` grids of ``n x n`` cells, each sample at a random place inside its cell."""

    name = "jitter"
    splittable = True

    def samples_per_pixel(self, spp: int) -> int:
        return self.n * self.n * spp

    def offsets(self, k, index, sampler, seed) -> mi.Point2f:
        u = jitter_position(index, seed)
        return (self.cell(k) + u) / mi.Float(dr.opaque(mi.UInt32, self.n))

    def describe(self, spp: int) -> str:
        return f"{spp} jittered {self.n}x{self.n} grids"
