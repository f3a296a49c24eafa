"""Item 3: ``whitted`` against Mitsuba's ``path`` on the validation's Whitted-equivalent scene.

The scene is :func:`whitted_plugin.reference.whitted_bsdf_scene`, the one the validation's
``mitsuba_path_whitted_bsdf`` case uses (whitted_bsdf surfaces with constant and Fresnel weights, a
mirror, a Blinn-Phong floor, a point and a spot light). ``path`` renders it with every BSDF wrapped
so that only delta lobes are sampled (:func:`whitted_plugin.reference.whittedize`), which makes it
compute exactly Whitted's transport, with max_depth + 1 and no Russian roulette, as the validation
does.

The exact reference is ``whitted`` on a 16 x 16 grid of samples per pixel (box filter, as the
scene's film): its only approximation is the pixel integral, the same for both integrators.

* Equal time: ``path`` gets the samples per pixel that take as long as ``whitted``'s render
  (from a fit ``t = a + b spp`` of measured times) and the RMSE of each against the reference is
  compared: ratio = path error / whitted error.
* Time to the same error: ``path``'s error is fitted as ``c / sqrt(spp)`` over its measured points,
  solved for ``whitted``'s error and turned into seconds with the time fit. Beyond the largest
  measured spp this is an extrapolation, and the result says so.
"""

from __future__ import annotations

import math

import mitsuba as mi
import numpy as np

from .. import reference
from .common import Timing, render, rgb, rmse, time_runs

WHITTED_DEPTH = 6
# whitted configurations compared: (label, integrator parameters, spp)
CONFIGS = (
    ("grid 4x4", {"aa": "grid", "aa_grid": 4}, 1),
    ("adaptive", {"aa": "adaptive"}, 1),
    ("sampler 4 spp", {"aa": "sampler"}, 4),
)


def scenes(res: int):
    """The Whitted-equivalent scene dictionary, its path version (delta lobes only) and ``with_integrator``."""
    reference.register()
    base = reference.whitted_bsdf_scene(res)
    path = {"type": "path", "max_depth": WHITTED_DEPTH + 1, "rr_depth": 10 * (WHITTED_DEPTH + 1)}
    return base, reference.with_integrator(reference.whittedize(base), path), reference.with_integrator


def _render_path(scene: mi.Scene, spp: int, seed: int) -> mi.TensorXf:
    import drjit as dr

    image = mi.render(scene, spp=spp, seed=seed)
    dr.eval(image)
    dr.sync_thread()
    return image


def _path_point(scene: mi.Scene, spp: int, repeats: int, reference: np.ndarray, seed0: int) -> dict:
    """Time and RMSE of ``path`` at ``spp``: median time, error as the RMS over ``repeats`` seeds."""
    errors = []

    def run(k: int):
        img = _render_path(scene, spp, seed0 + k)
        errors.append(rmse(rgb(img), reference))

    timing, _ = time_runs(run, repeats, warmup=0)
    return {"spp": spp, **timing.to_dict(), "rmse": float(np.sqrt(np.mean(np.square(errors)))),
            "rmse_runs": errors}


def equal_time_point(path_scene: mi.Scene, target_s: float, a: float, b: float, repeats: int,
                     reference: np.ndarray, seed0: int, tries: int = 3) -> dict:
    """``path`` at the spp whose median time is closest to ``target_s``: first from the time fit,
    then corrected by the measured time (the cost per sample is not quite constant).

    Each correction moves the spp by at most 8x, and no spp exceeds what one Mitsuba wavefront holds
    (2^31 samples over the film): a noisy point timed below the fit's intercept once asked ``path``
    for millions of samples per pixel, which Mitsuba refuses."""
    width, height = path_scene.sensors()[0].film().crop_size()
    most = max(1, 2**31 // (width * height))
    spp = int(min(max(1, round((target_s - a) / max(b, 1e-12))), most))
    best = None
    for i in range(tries):
        point = _path_point(path_scene, spp, repeats, reference, seed0 + 10 * i)
        if best is None or abs(point["median_s"] - target_s) < abs(best["median_s"] - target_s):
            best = point
        if abs(point["median_s"] - target_s) <= 0.1 * target_s:
            break
        per_spp = max(point["median_s"] - a, 1e-6) / spp
        spp = int(min(max(1, spp // 8, round((target_s - a) / per_spp)), 8 * spp, most))
    return best


def fit_time(points: list[dict]) -> tuple[float, float]:
    """Least-squares ``t = a + b spp`` (a clamped at 0) over measured ``path`` points."""
    spp = np.array([p["spp"] for p in points], float)
    t = np.array([p["median_s"] for p in points], float)
    b, a = np.polyfit(spp, t, 1)
    if a < 0:
        a, b = 0.0, float(np.sum(spp * t) / np.sum(spp * spp))
    return float(a), float(b)


def fit_error(points: list[dict]) -> float:
    """``c`` of ``rmse = c / sqrt(spp)``: the geometric mean of ``rmse sqrt(spp)`` over the points."""
    return float(np.exp(np.mean([math.log(p["rmse"] * math.sqrt(p["spp"])) for p in points])))


def measure(res: int, path_spps: list[int], repeats: int) -> dict:
    """Whitted (three antialiasing modes) against ``path`` at equal time and at equal error."""
    base, path_dict, with_integrator = scenes(res)
    ref_scene = mi.load_dict(with_integrator(base, {"type": "whitted", "max_depth": WHITTED_DEPTH,
                                                    "aa": "grid", "aa_grid": 16}))
    ref_timing, ref_image = time_runs(lambda k: render(ref_scene, 1), 1, warmup=0)
    reference = rgb(ref_image)
    del ref_image

    path_scene = mi.load_dict(path_dict)
    _render_path(path_scene, 1, 0)  # compile
    points = [_path_point(path_scene, spp, repeats, reference, 100 * i) for i, spp in enumerate(path_spps)]
    a, b = fit_time(points)
    c = fit_error(points)
    free_slope = float(np.polyfit(np.log([p["spp"] for p in points]), np.log([p["rmse"] for p in points]), 1)[0])

    rows = []
    for label, params, spp in CONFIGS:
        scene = mi.load_dict(with_integrator(base, {"type": "whitted", "max_depth": WHITTED_DEPTH, **params}))
        timing, image = time_runs(lambda k, s=scene, n=spp: render(s, n, seed=0), repeats, warmup=1)
        err = rmse(rgb(image), reference)
        rows.append(_compare(label, params, spp, timing, err, scene.integrator().stats, path_scene, reference,
                             (a, b, c), max(path_spps), repeats))
    return {
        "scene": "whitted_plugin.reference.whitted_bsdf_scene", "resolution": [res, res],
        "reference": {"integrator": "whitted", "aa": "grid", "aa_grid": 16, "max_depth": WHITTED_DEPTH,
                      "seconds": ref_timing.median},
        "path": {"max_depth": WHITTED_DEPTH + 1, "bsdfs": "whittedize (delta lobes only sampled)",
                 "points": points, "time_fit": {"a_s": a, "b_s_per_spp": b}, "error_fit_c": c,
                 "error_slope_measured": free_slope},
        "whitted": rows,
    }


def _compare(label: str, params: dict, spp: int, timing: Timing, err: float, stats, path_scene: mi.Scene,
             reference: np.ndarray, fits: tuple[float, float, float], max_spp: int, repeats: int) -> dict:
    """One whitted configuration: its time and error, ``path`` at equal time, ``path``'s time to its error."""
    a, b, c = fits
    t_w = timing.median
    eq = equal_time_point(path_scene, t_w, a, b, repeats, reference, 7000 + 31 * len(label))
    spp_needed = (c / err) ** 2
    t_needed = a + b * spp_needed
    return {
        "config": label, "params": params, "spp": spp, **timing.to_dict(), "rmse": err,
        "primary": stats.primary, "rays": stats.rays,
        "equal_time": {"path_spp": eq["spp"], "path_s": eq["median_s"], "path_rmse": eq["rmse"],
                       "error_ratio": eq["rmse"] / err},
        "same_error": {"path_spp": spp_needed, "path_s": t_needed, "time_ratio": t_needed / t_w,
                       "extrapolated": bool(spp_needed > max_spp),
                       "method": "rmse = c / sqrt(spp) fitted to the measured path points, t = a + b spp"},
    }
