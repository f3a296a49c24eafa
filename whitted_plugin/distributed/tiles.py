"""One frame as row bands rendered apart and put back together, bit for bit.

A band is rows ``[y0, y1)`` of the frame. It is rendered by the frame's own sampling pattern
(:mod:`whitted_plugin.sampling`), through the integrator's usual ``render()``, with two views that
make the pattern see the band as its whole image while everything it computes stays what the full
frame computes:

- the *film* it writes to is the full frame's film seen through a window of the band's rows (its
  size is the band's, its offset moved down by ``y0``, its row writes moved down with it). Film
  positions are therefore the same numbers as in the full frame, and the camera (the real,
  uncropped sensor) turns them into the same rays. A Mitsuba crop window would not do: the
  camera's film-to-sample mapping then differs in the last bit;
- the banded patterns (``grid``, ``jitter``, ``sampler``) key every random number by the sample's
  pixel and index in the image (``pixel * spp + k``); in the band both are counted from the band's
  first row, so the band's pattern adds ``y0 * width`` (and ``y0 * width * spp``) back, and the
  ray counts land on the frame's pixels. Adaptive sampling keys its numbers by film position and
  needs nothing more.

Grid, jitter and adaptive bands are then the rows of the one-pass image exactly (the same claim
the patterns make for their own passes under the memory budget). ``sampler`` mode draws per
wavefront lane, so its bands are statistically, not bitwise, the same image. Adaptive sampling
traces the corner row between two bands in both, so the ``rays`` AOV (and the ray total) of a
banded adaptive frame counts those corners twice; the colours and other AOVs are exact.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np


def split_rows(height: int, count: int) -> list[tuple[int, int]]:
    """``count`` bands of whole rows, as even as possible, covering ``[0, height)`` (fewer when
    the image has fewer rows)."""
    count = max(1, min(count, height))
    step = math.ceil(height / count)
    return [(y0, min(height, y0 + step)) for y0 in range(0, height, step)]


def assemble(bands: list[tuple[int, np.ndarray]], height: int) -> np.ndarray:
    """The (H, W, C) image from ``(y0, rows)`` pairs that cover every row once."""
    bands = sorted(bands, key=lambda b: b[0])
    image = np.concatenate([rows for _, rows in bands], axis=0)
    covered = [y0 for y0, _ in bands]
    if image.shape[0] != height or covered[0] != 0:
        raise ValueError(f"bands starting at rows {covered} do not make an image of {height} rows")
    return image


class _BandFilm:
    """The frame's film (:class:`~whitted_plugin.integrators.film.Film`) seen through rows ``[y0, y1)``."""

    def __init__(self, film, y0: int, y1: int):
        self._film, self._y0 = film, y0
        w, _ = film.size
        self.size = (w, y1 - y0)
        self.offset = (film.offset[0], film.offset[1] + y0)
        self.mi_film = _BandMitsubaFilm(film.mi_film, self.size, self.offset)

    def __getattr__(self, name):
        return getattr(self._film, name)

    def put_rows(self, y0: int, y1: int, values: list) -> None:
        self._film.put_rows(y0 + self._y0, y1 + self._y0, values)

    def set_rays(self, rays) -> None:
        import drjit as dr
        import mitsuba as mi

        w, rows = self.size
        dr.scatter(self._film.counts, mi.UInt32(rays), dr.arange(mi.UInt32, w * rows) + self._y0 * w)


class _BandMitsubaFilm:
    """Mitsuba's film as a banded pattern asks it (crop size and offset) for rows of the frame."""

    def __init__(self, film, size, offset):
        self._film, self._size, self._offset = film, size, offset

    def __getattr__(self, name):
        return getattr(self._film, name)

    def crop_size(self):
        return self._size

    def crop_offset(self):
        return self._offset


class _BandJob:
    """A :class:`~whitted_plugin.integrators.frame.FrameJob` whose film is a band's view."""

    def __init__(self, job, film: _BandFilm):
        self._job, self.film = job, film

    def __getattr__(self, name):
        return getattr(self._job, name)


class _ImageIndex:
    """Mixed into a banded pattern: pixels and sample indices counted from the frame's first row,
    not the band's (the random numbers of a sample, its time among them, follow both; the ray
    counts go to the frame's pixel)."""

    index_shift_pixels = 0  # y0 * width of the band

    def band_samples(self, film, band, spp, sampler, seed):
        self._shift = self.index_shift_pixels * spp
        s = super().band_samples(film, band, spp, sampler, seed)
        return dataclasses.replace(s, pixel=s.pixel + self.index_shift_pixels, index=s.index + self._shift)

    def offsets(self, k, index, sampler, seed):
        return super().offsets(k, index + self._shift, sampler, seed)


class BandPattern:
    """Renders rows ``[y0, y1)`` of a frame with the frame's ``pattern`` (see the module docstring)."""

    def __init__(self, pattern, y0: int, y1: int, width: int):
        from ..sampling.banded import BandedPattern

        if isinstance(pattern, BandedPattern):
            cls = type(f"Band{type(pattern).__name__}", (_ImageIndex, type(pattern)), {})
            inner = cls.__new__(cls)
            inner.__dict__.update(pattern.__dict__)
            inner.index_shift_pixels = y0 * width
        else:
            inner = pattern
        self.inner, self.y0, self.y1 = inner, y0, y1
        self.name = pattern.name

    def __getattr__(self, name):
        return getattr(self.inner, name)

    def render(self, job, spp: int) -> None:
        self.inner.render(_BandJob(job, _BandFilm(job.film, self.y0, self.y1)), spp)


def render_band(integrator, scene, sensor, y0: int, y1: int, seed: int, spp: int, progress=None) -> np.ndarray:
    """Rows ``[y0, y1)`` of the frame ``integrator.render(scene, sensor, ...)`` gives, as (rows, W, C)."""
    width = int(sensor.film().crop_size()[0])
    full = integrator.pattern
    integrator.pattern = BandPattern(full, y0, y1, width)
    try:
        image = integrator.render(scene, sensor, seed=seed, spp=spp, progress=progress)
    finally:
        integrator.pattern = full
    return np.asarray(image.numpy())[y0:y1]
