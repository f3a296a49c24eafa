"""The eye-point and frame-time dimensions (issue 13): depth of field and motion blur against closed forms.

- ``lens_defocus``: an emitting sphere out of focus behind Mitsuba's ``thinlens``. Its pinhole
  image is a disc of radius R (the tangent cone); each lens point shifts it by ``L (1/f - 1/z)``
  on the image plane (z the depth of the silhouette circle, f the focus distance), so the image is
  the disc convolved with the lens disc scaled by the circle of confusion ``c = A |1/f - 1/z|``:
  the area of two overlapping discs over ``pi c^2``. Checked: the mean error against it (noise
  bound), the blur radius that fits the image best against ``c``.
- ``motion_sweep``: an emitting sphere moving across an orthographic view while the shutter is
  open. A point is covered for the fraction of the shutter its chord ``2 sqrt(r^2 - y^2)`` overlaps
  the centre's path: the closed-form time-averaged coverage. The renderer's ``K`` states at the
  strata midpoints stand for the sweep; the gap between their mean and the sweep is computed in
  closed form too and allowed for.

Tolerances: a pixel of N samples of a coverage p has a standard deviation of at most
``sqrt(p (1 - p) / N)`` (independent samples; stratification only lowers it); the mean absolute
error of pure noise is ``sqrt(2 / pi)`` of it, allowed 1.5 times.
"""

from __future__ import annotations

import math

import numpy as np

from ..case import Case, Comparison, Outcome, Quality
from ..metrics import Metric

WHITE = {"type": "area", "radiance": {"type": "rgb", "value": 1.0}}


# --- closed forms ----------------------------------------------------------------------------------

def disc_overlap(R: float, c: float, rho: np.ndarray) -> np.ndarray:
    """Area of the intersection of a disc of radius ``R`` and one of radius ``c``, centres ``rho`` apart."""
    rho = np.maximum(rho, 1e-12)
    a = np.clip((rho**2 + R**2 - c**2) / (2 * rho * R), -1, 1)
    b = np.clip((rho**2 + c**2 - R**2) / (2 * rho * c), -1, 1)
    k = np.sqrt(np.clip((-rho + R + c) * (rho + R - c) * (rho - R + c) * (rho + R + c), 0, None))
    lens = R**2 * np.arccos(a) + c**2 * np.arccos(b) - 0.5 * k
    return np.where(rho >= R + c, 0.0, np.where(rho <= abs(R - c), np.pi * min(R, c) ** 2, lens))


def pixel_average(f, width: int, height: int, x_of, y_of, n: int = 8) -> np.ndarray:
    """The box-filtered image of a point function ``f(x, y)`` (``x_of``, ``y_of`` map pixel
    coordinates to its arguments), by n x n midpoint quadrature in each pixel."""
    s = (np.arange(n) + 0.5) / n
    px = np.arange(width)[None, :, None, None] + s[None, None, :, None]
    py = np.arange(height)[:, None, None, None] + s[None, None, None, :]
    return f(x_of(px), y_of(py)).mean(axis=(2, 3))


def defocused_disc(width: int, tan_half: float, R: float, c: float) -> np.ndarray:
    """A square image (``tan_half`` the half field of view's tangent) of a disc of radius ``R``
    (image-plane tangent units) through a thin lens whose circle of confusion has radius ``c``."""
    def to_t(p):
        return (2 * p / width - 1) * tan_half

    return pixel_average(lambda x, y: disc_overlap(R, c, np.hypot(x, y)) / (np.pi * c * c), width, width, to_t, to_t)


def silhouette_blur(d: float, r: float, f: float, A: float) -> tuple[float, float]:
    """(R, c) of a sphere of radius ``r`` at distance ``d`` on the axis, lens radius ``A`` focused at
    ``f``: its silhouette's radius and circle of confusion on the image plane (tangent units)."""
    z = (d * d - r * r) / d  # the depth of the silhouette circle
    return r / math.sqrt(d * d - r * r), A * abs(1 / f - 1 / z)


def swept_disc(width: int, height: int, half_w: float, r: float, x0: float, x1: float) -> np.ndarray:
    """Time-averaged coverage of a disc of radius ``r`` whose centre moves from ``x0`` to ``x1`` along
    y = 0 while the shutter is open (``x1 == x0``: still), seen by an orthographic camera ``2 half_w``
    wide whose image left is +x (Mitsuba's camera frame)."""
    half_h = half_w * height / width

    def f(x, y):
        h = np.sqrt(np.clip(r * r - y * y, 0, None))
        if x1 == x0:
            return (np.abs(x - x0) < h).astype(float)
        lo, hi = min(x0, x1), max(x0, x1)
        return np.clip(np.minimum(x + h, hi) - np.maximum(x - h, lo), 0, None) / (hi - lo)

    return pixel_average(f, width, height, lambda p: half_w - 2 * half_w * p / width,
                         lambda p: half_h - 2 * half_h * p / height)


def noise_bound(p: np.ndarray, n: int) -> float:
    """1.5 x the mean absolute error of pure noise of ``n`` independent samples per pixel of coverage ``p``."""
    return 1.5 * math.sqrt(2 / math.pi) * float(np.sqrt(np.clip(p * (1 - p), 0, None) / n).mean())


# --- the cases ---------------------------------------------------------------------------------------

def lens_defocus(q: Quality) -> Outcome:
    from .. import render as R_

    res, A, d, r, f = q.res, 0.5, 10.0, 1.0, 5.0
    tan_half = math.tan(math.radians(15))
    grid, spp = 8, max(1, q.spp_test // 8)
    R_.ensure_variant()
    scene = {"type": "scene", "integrator": {"type": "whitted", "aa": "jitter", "aa_grid": grid},
             "sensor": {"type": "thinlens", "fov": 30, "fov_axis": "x", "aperture_radius": A, "focus_distance": f,
                        "film": {"type": "hdrfilm", "width": res, "height": res, "rfilter": {"type": "box"}}},
             "ball": {"type": "sphere", "center": [0, 0, d], "radius": r, "emitter": WHITE}}
    img = R_.render(scene, spp=spp).channel("R")
    R, c = silhouette_blur(d, r, f, A)
    expected = defocused_disc(res, tan_half, R, c)
    n = grid * grid * spp
    trial = np.linspace(0.8, 1.2, 17) * c
    best = float(trial[int(np.argmin([np.square(img - defocused_disc(res, tan_half, R, t)).sum() for t in trial]))])
    px = res / (2 * tan_half)
    return Outcome(
        metrics=[
            Metric("mean |image - disc (x) circle of confusion|", float(np.abs(img - expected).mean()),
                   noise_bound(expected, n), "<=", f"noise of {n} samples a pixel (module docstring)"),
            Metric("fitted blur radius / thin-lens circle of confusion", best / c, 0.95, "in",
                   "the best of 17 radii 2.5 % apart, noise", upper=1.05),
        ],
        comparisons=[Comparison("defocused sphere (coverage)", img, expected, scalar=True,
                                reference_label="disc convolved with the circle of confusion")],
        notes=[f"circle of confusion {c * px:.2f} px, fitted {best * px:.2f} px; silhouette radius {R * px:.2f} px"])


def motion_sweep(q: Quality) -> Outcome:
    import mitsuba as mi

    from whitted_plugin.integrators.motion import Motion, Track, attach, stratum_times

    from .. import render as R_

    w, h, K, x0, x1 = 2 * q.res, max(4, q.res // 4), 32, -2.0, 2.0
    grid, spp = 8, max(2, q.spp_test // 16)
    R_.ensure_variant()
    scene = mi.load_dict({
        "type": "scene", "integrator": {"type": "whitted", "aa": "jitter", "aa_grid": grid, "time_samples": K},
        "sensor": {"type": "orthographic", "film": {"type": "hdrfilm", "width": w, "height": h,
                                                    "rfilter": {"type": "box"}},
                   "to_world": mi.ScalarTransform4f().look_at([0, 0, 0], [0, 0, 1], [0, 1, 0]).scale([4, 4, 1])},
        "ball": {"type": "sphere", "center": [0, 0, 5], "radius": 1.0, "emitter": WHITE}})

    def at(x):
        m = np.eye(4)
        m[0, 3], m[2, 3] = x, 5.0
        return m

    attach(scene, Motion([Track("ball.to_world", [0, 1], [at(x0), at(x1)])]))
    img = np.array(mi.render(scene, spp=spp))[..., 0]
    sweep = swept_disc(w, h, 4.0, 1.0, x0, x1)
    states = np.mean([swept_disc(w, h, 4.0, 1.0, x, x) for x in x0 + (x1 - x0) * stratum_times(K)], axis=0)
    gap = float(np.abs(states - sweep).mean())
    n = grid * grid * spp
    return Outcome(
        metrics=[
            Metric("mean |image - time-averaged coverage|", float(np.abs(img - sweep).mean()),
                   noise_bound(sweep, n) + gap, "<=",
                   f"noise of {n} samples a pixel, plus the {K} midpoint states' closed-form gap to the sweep"),
            Metric("covered area / the disc's area", float(img.sum() / sweep.sum()), 0.995, "in",
                   "motion moves coverage, it neither makes nor loses it; noise", upper=1.005),
        ],
        comparisons=[Comparison("moving sphere (coverage)", img, sweep, scalar=True,
                                reference_label="closed-form time-averaged coverage")],
        notes=[f"{K} time strata; their states' mean differs from the continuous sweep by {gap:.4f} on average"])


CASES = [
    Case("lens_defocus", "closed form",
         "Depth of field: an emitting sphere out of focus through Mitsuba's thinlens, against its pinhole disc "
         "convolved with the thin lens's circle of confusion (two overlapping discs); the blur radius that fits "
         "best against the circle of confusion. Tolerance: sampling noise.", lens_defocus),
    Case("motion_sweep", "closed form",
         "Motion blur: an emitting sphere moving across an orthographic view in the shutter, against the "
         "closed-form time-averaged coverage of its silhouette. Tolerance: sampling noise plus the strata "
         "midpoints' closed-form gap to the continuous sweep.", motion_sweep),
]
