"""Whitted's adaptive supersampling, one wavefront per refinement level.

Level 0 traces the pixel corners (a lattice shared by neighbouring pixels) and the pixel centres.
A cell whose five samples differ by more than the threshold in any channel (contrast
``(max - min) / (max + min)``, as Rayshade and Mitchell measure it; the threshold grows by
:data:`LEVEL_GROWTH` per level) is split into four; the new cells reuse the parent's corners and
centre and need four edge midpoints and four centres, all traced together in the next level's
wavefront. At the deepest level only the centres are traced
(no test follows). A cell that stops early is worth the mean of its five samples; a cell at the
deepest level is its centre; a split cell is the mean of its four children. Refined everywhere,
the pixel is therefore exactly the ``2^max_level x 2^max_level`` grid. The values are summed
bottom-up by gathers, in a fixed order, so the image is deterministic.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import drjit as dr
import mitsuba as mi

from ..errors import RenderCancelled
from .base import Pattern, budget_lanes
from .random import lens_position, time_position

# trace(positions, ids) -> (radiance, rays cast) for continuous film positions
TraceFn = Callable[..., tuple]
# The contrast a cell must show to be split grows by this factor per level: a split at level l refines
# 4^-l of the pixel, so it buys less error for its samples than the split above it. Measured on the
# classic scene against a 16 x 16 grid (issue 14, bench item 5), at the default threshold and level:
# growth 1 traced 51 % of grid 4x4's primary rays at 0.62x its error at 256^2 (33 % at 0.60x at
# 512^2); growth 3 traces 31 % at 0.94x (22 % at 0.90x). With the default thresholds (times 9 > 1 at
# level 2) the third split is then never made, and cells of a quarter pixel are worth their five samples.
LEVEL_GROWTH = 3.0


@dataclass
class AdaptiveResult:
    """Per-pixel box-filtered radiance and rays cast, and how many cells each level refined."""

    L: mi.Color3f
    rays: mi.UInt32
    refined: list[int]


def contrast_exceeds(samples: list, threshold: mi.ScalarColor3f) -> mi.Bool:
    """True where, in any channel, (max - min) / (max + min) over the samples exceeds the threshold."""
    lo, hi = samples[0], samples[0]
    for s in samples[1:]:
        lo, hi = dr.minimum(lo, s), dr.maximum(hi, s)
    total = hi + lo
    c = dr.select(total > 0, (hi - lo) / dr.maximum(total, 1e-30), 0.0)
    return (c.x > threshold[0]) | (c.y > threshold[1]) | (c.z > threshold[2])


def point_ids(pos: mi.Point2f, seed) -> mi.UInt32:
    """A per-position id for the tree's random numbers (the same point always gets the same numbers)."""
    a, _ = mi.sample_tea_32(dr.reinterpret_array(mi.UInt32, pos.x), dr.reinterpret_array(mi.UInt32, pos.y) ^ seed)
    return a


@dataclass
class _Cells:
    x0: mi.Float
    y0: mi.Float
    s: mi.Float
    corners: list  # c00, c10, c01, c11 (None at the deepest level)
    centre: mi.Color3f


def render_adaptive(trace: TraceFn, size: tuple[int, int], offset: tuple[int, int], threshold,
                    max_level: int, seed) -> AdaptiveResult:
    w, h = size
    ox, oy = offset
    # Level 0: the corner lattice and the centres, traced together.
    lattice = dr.arange(mi.UInt32, (w + 1) * (h + 1))
    lx, ly = mi.Float(lattice % (w + 1)), mi.Float(lattice // (w + 1))
    pixel = dr.arange(mi.UInt32, w * h)
    px, py = mi.Float(pixel % w), mi.Float(pixel // w)
    pos = mi.Point2f(dr.concat([lx, px + 0.5]) + ox, dr.concat([ly, py + 0.5]) + oy)
    L, rays = trace(pos, point_ids(pos, seed))
    n_corner = (w + 1) * (h + 1)
    corner_L = dr.gather(mi.Color3f, L, dr.arange(mi.UInt32, n_corner))
    corner_rays = dr.gather(mi.UInt32, rays, dr.arange(mi.UInt32, n_corner))
    centre = dr.gather(mi.Color3f, L, pixel + n_corner)
    own_rays = dr.gather(mi.UInt32, rays, pixel + n_corner)
    # Each corner's rays count for the pixel whose top-left corner it is (the last row/column's
    # outer corners for the pixel beside them), so the counts add up to the render's total.
    cx = dr.minimum(lattice % (w + 1), w - 1)
    cy = dr.minimum(lattice // (w + 1), h - 1)
    dr.scatter_add(own_rays, corner_rays, cy * w + cx)  # integer adds: order does not matter

    def corner(dx, dy):
        return dr.gather(mi.Color3f, corner_L, mi.UInt32(py + dy) * (w + 1) + mi.UInt32(px + dx))

    cells = _Cells(px + ox, py + oy, dr.full(mi.Float, 1.0, w * h),
                   [corner(0, 0), corner(1, 0), corner(0, 1), corner(1, 1)] if max_level > 0 else None, centre)
    levels = []  # (leaf value, refine mask, rays spent on the children)
    refined = []
    for level in range(max_level + 1):
        if level == max_level or cells.corners is None:
            leaf = cells.centre
            refine = dr.zeros(mi.Bool, dr.width(cells.s))
        else:
            samples = [*cells.corners, cells.centre]
            leaf = sum(samples[1:], samples[0]) / 5.0
            refine = contrast_exceeds(samples, threshold * LEVEL_GROWTH ** level)
        dr.eval(leaf, refine)
        count = int(dr.count(refine)[0]) if level < max_level else 0
        refined.append(count)
        if count == 0:
            levels.append((leaf, refine, None))
            break
        cells, spent = _split(trace, cells, refine, last=level + 1 == max_level, seed=seed)
        levels.append((leaf, refine, spent))

    # Bottom-up: a split cell is the mean of its four children.
    value, total = levels[-1][0], dr.zeros(mi.UInt32, dr.width(levels[-1][0]))
    for leaf, refine, spent in reversed(levels[:-1]):
        first = 4 * dr.prefix_sum(mi.UInt32(refine))
        child_sum = dr.zeros(mi.Color3f, dr.width(leaf))
        child_rays = dr.zeros(mi.UInt32, dr.width(leaf))
        for k in range(4):
            child_sum += dr.gather(mi.Color3f, value, first + k, refine)
            child_rays += dr.gather(mi.UInt32, total, first + k, refine)
        spent_here = dr.gather(mi.UInt32, spent, dr.prefix_sum(mi.UInt32(refine)), refine)
        value = dr.select(refine, child_sum * 0.25, leaf)
        total = dr.select(refine, spent_here + child_rays, 0)
        dr.eval(value, total)
    return AdaptiveResult(value, total + own_rays, refined)


def _split(trace: TraceFn, cells: _Cells, refine: mi.Bool, last: bool, seed):
    """The four children of each refined cell; new samples traced in one wavefront."""
    idx = dr.compress(refine)
    n = dr.width(idx)
    x0, y0, s = (dr.gather(mi.Float, a, idx) for a in (cells.x0, cells.y0, cells.s))
    c00, c10, c01, c11 = (dr.gather(mi.Color3f, c, idx) for c in cells.corners)
    cm = dr.gather(mi.Color3f, cells.centre, idx)
    half = s * 0.5
    # New points, as fractions of the cell: the four children's centres, then (unless this is the
    # last level, where no test follows) the four edge midpoints: top, bottom, left, right.
    offsets = [(0.25, 0.25), (0.75, 0.25), (0.25, 0.75), (0.75, 0.75)]
    if not last:
        offsets += [(0.5, 0.0), (0.5, 1.0), (0.0, 0.5), (1.0, 0.5)]
    m = len(offsets)
    lane = dr.arange(mi.UInt32, n * m)
    parent, k = lane // m, lane % m
    fx, fy = dr.zeros(mi.Float, n * m), dr.zeros(mi.Float, n * m)
    for j, (ox, oy) in enumerate(offsets):
        fx = dr.select(k == j, ox, fx)
        fy = dr.select(k == j, oy, fy)
    ps = dr.gather(mi.Float, s, parent)
    pos = mi.Point2f(dr.gather(mi.Float, x0, parent) + fx * ps, dr.gather(mi.Float, y0, parent) + fy * ps)
    L, rays = trace(pos, point_ids(pos, seed))
    new = [dr.gather(mi.Color3f, L, dr.arange(mi.UInt32, n) * m + j) for j in range(m)]
    spent = dr.block_sum(rays, m)

    # Children in the order (a, b) = (0,0), (1,0), (0,1), (1,1), four per parent, consecutive.
    lane4 = dr.arange(mi.UInt32, 4 * n)
    p4, c4 = lane4 // 4, lane4 % 4
    a, b = mi.Float(c4 % 2), mi.Float(c4 // 2)
    g = dr.gather
    cx0, cy0, cs = g(mi.Float, x0, p4) + a * g(mi.Float, half, p4), g(mi.Float, y0, p4) + b * g(mi.Float, half, p4), \
        g(mi.Float, half, p4)
    centre = dr.zeros(mi.Color3f, 4 * n)
    for j in range(4):
        centre = dr.select(c4 == j, g(mi.Color3f, new[j], p4), centre)
    corners = None
    if not last:
        top, bottom, left, right = new[4:]
        # The parent's 3 x 3 lattice of samples, P[i][j] with i along x and j along y.
        P = [[c00, left, c01], [top, cm, bottom], [c10, right, c11]]
        corners = []
        for dx, dy in ((0, 0), (1, 0), (0, 1), (1, 1)):
            v = dr.zeros(mi.Color3f, 4 * n)
            for j in range(4):
                ai, bi = j % 2, j // 2
                v = dr.select(c4 == j, g(mi.Color3f, P[ai + dx][bi + dy], p4), v)
            corners.append(v)
    children = _Cells(cx0, cy0, cs, corners, centre)
    dr.eval(children.x0, children.y0, children.s, children.centre, children.corners, spent)
    return children, spent


class AdaptivePattern(Pattern):
    """``adaptive``: Whitted's adaptive supersampling (see the module docstring), box filtered.

    Each refinement level is one wavefront, cut into chunks that fit the memory budget; alpha and
    the AOVs come from the pixel centres of level 0.
    """

    name = "adaptive"

    def __init__(self, threshold: tuple[float, float, float], max_level: int):
        self.threshold, self.max_level = tuple(threshold), max_level

    def samples_per_pixel(self, spp: int) -> int:
        return 2  # a pixel's centre and its share of the corner lattice, before any refinement

    def render(self, job, spp: int) -> None:
        film = job.film
        w, h = film.size
        chunk = max(1024, budget_lanes(job.budget_mb))
        seed = dr.opaque(mi.UInt32, job.seed)
        first: list = []  # per-point [alpha, weight, AOVs...] of level 0 (corners, then centres)
        level = [0]  # refinement levels traced so far
        stats = job.stats
        lens = job.sensor.needs_aperture_sample()

        def trace_points(pos: mi.Point2f, ids: mi.UInt32):
            """Trace film positions in chunks that fit the budget."""
            n = dr.width(pos)
            L = dr.zeros(mi.Color3f, n)
            rays_out = dr.zeros(mi.UInt32, n)
            level0 = not first
            for start in range(0, n, chunk):
                sel = dr.arange(mi.UInt32, min(chunk, n - start)) + start
                ids_c = dr.gather(mi.UInt32, ids, sel)
                L_c, result = job.trace(dr.gather(mi.Point2f, pos, sel), ids_c,
                                        lens_position(ids_c, seed) if lens else None, None,
                                        time_position(ids_c, seed) if job.moving else None)
                dr.scatter(L, L_c, sel)
                dr.scatter(rays_out, result.rays, sel)
                if level0:
                    extra = film.sample_values(None, result)
                    if not first:
                        first.extend(dr.zeros(mi.Float, n) for _ in extra)
                    for target, v in zip(first, extra, strict=True):
                        dr.scatter(target, v, sel)
                    dr.eval(first)
                dr.eval(L, rays_out)
                stats.passes += 1
            stats.primary += n
            level[0] += 1
            job.report(min(0.95, stats.primary / (4.0 * w * h)))
            if job.stop_requested and level[0] <= self.max_level:  # stop between refinement levels
                raise RenderCancelled(level[0], self.max_level + 1)
            return L, rays_out

        res = render_adaptive(trace_points, (w, h), tuple(film.offset), mi.ScalarColor3f(self.threshold),
                              self.max_level, seed)
        stats.refined, stats.samples = res.refined, stats.primary
        # Alpha and AOVs come from the pixel centres, which level 0 traced after the corner lattice.
        pixel = dr.arange(mi.UInt32, w * h)
        centre = pixel + (w + 1) * (h + 1)
        film.put_rows(0, h, [res.L.x, res.L.y, res.L.z] + [dr.gather(mi.Float, v, centre) for v in first])
        film.set_rays(res.rays)
        film.evaluate()
        job.report(1.0)

    def describe(self, spp: int) -> str:
        return "adaptive"
