"""Depth of field and motion blur: ``whitted`` against Mitsuba's ``path`` at equal time, and what a
time stratum costs.

The scene is :func:`whitted_plugin.reference.whitted_bsdf_scene`, as in item 3; ``path`` renders it
with the BSDFs wrapped to compute Whitted's transport (:func:`whitted_plugin.reference.whittedize`).

* Depth of field: the sensor becomes a ``thinlens`` focused on the Fresnel sphere. The reference is
  the wrapped ``path`` at many samples per pixel; ``whitted`` (jittered 4 x 4 grids, a lens sample
  each) and ``path`` at the spp that takes as long are compared by their RMSE against it.
* Motion blur: the constant-weight sphere moves while the shutter is open (a ``to_world`` track).
  Mitsuba has no motion, so ``path``'s answer is the mean of its renders of the scene in each
  stratum's state (the states set through ``mi.traverse``); the reference is that mean at many
  samples per pixel, and ``path`` at equal time is that mean at the spp whose ``K`` renders take as
  long as ``whitted``'s one.
* Cost per time stratum: ``whitted`` at the same samples with 1, 4 and 16 strata, against the scene
  standing still; the slope of a line through the times is the cost of a stratum (a state change,
  which rebuilds the acceleration structure, and one more trace of the wavefront's share).
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi
import numpy as np

from .. import reference
from ..integrators.motion import Motion, Track, attach, stratum_times
from .common import kernel_log, render, rgb, rmse, time_runs
from .vs_path import WHITTED_DEPTH, _path_point, equal_time_point, fit_time

STRATA = 8  # time strata of the motion-blur comparison
COST_STRATA = (1, 4, 16)
MOVE = (-0.6, 0.6)  # the moving sphere's x offset at the shutter's open and close
WHITTED = {"type": "whitted", "max_depth": WHITTED_DEPTH, "aa": "jitter", "aa_grid": 4}


def _lens(base: dict) -> dict:
    """``base`` seen through a thin lens focused on the Fresnel sphere."""
    sensor = dict(base["sensor"])
    origin = np.asarray(reference.CAMERA["origin"], float)
    focus = float(np.linalg.norm(np.asarray(base["fresnel"]["center"], float) - origin))
    sensor.update(type="thinlens", aperture_radius=0.12, focus_distance=focus)
    return {**base, "sensor": sensor}


def _track(base: dict) -> Track:
    """The constant sphere's ``to_world`` moving along x while the shutter is open."""
    c, r = np.asarray(base["constant"]["center"], float), float(base["constant"]["radius"])

    def at(dx):
        m = np.diag([r, r, r, 1.0])
        m[:3, 3] = c + np.array([dx, 0.0, 0.0])
        return m

    return Track("constant.to_world", [0.0, 1.0], [at(MOVE[0]), at(MOVE[1])])


def _path(base: dict) -> mi.Scene:
    path = {"type": "path", "max_depth": WHITTED_DEPTH + 1, "rr_depth": 10 * (WHITTED_DEPTH + 1)}
    return mi.load_dict(reference.with_integrator(reference.whittedize(base), path))


def _states_mean(scene: mi.Scene, track: Track, spp: int, seed: int) -> np.ndarray:
    """Mean of ``scene`` rendered in each stratum's state (``path`` has no motion of its own), every
    state with the same seed (a new seed compiles new kernels, which the timings would include)."""
    params = mi.traverse(scene)
    kind = type(params[track.key])
    rest = kind(params[track.key])
    out = 0.0
    for u in stratum_times(STRATA):
        params[track.key] = kind(track.at(float(u)).tolist())
        params.update()
        out = out + rgb(render(scene, spp, seed=seed))
    params[track.key] = rest
    params.update()
    return out / STRATA


def depth_of_field(res: int, ref_spp: int, path_spps: list[int], repeats: int) -> dict:
    reference.register()
    base = _lens(reference.whitted_bsdf_scene(res))
    path_scene = _path(base)
    ref_timing, ref_image = time_runs(lambda k: render(path_scene, ref_spp, seed=1), 1, warmup=0)
    ref = rgb(ref_image)
    scene = mi.load_dict(reference.with_integrator(base, WHITTED))
    timing, image = time_runs(lambda k: render(scene, 1), repeats, warmup=1)
    err = rmse(rgb(image), ref)
    points = [_path_point(path_scene, spp, repeats, ref, 100 * i) for i, spp in enumerate(path_spps)]
    a, b = fit_time(points)
    eq = equal_time_point(path_scene, timing.median, a, b, repeats, ref, 9100)
    return {"sensor": {k: base["sensor"][k] for k in ("type", "aperture_radius", "focus_distance")},
            "reference": {"integrator": "path (whittedize)", "spp": ref_spp, "seconds": ref_timing.median},
            "whitted": {"params": WHITTED, "samples_per_pixel": 16, **timing.to_dict(), "rmse": err},
            "path_points": points,
            "equal_time": {"path_spp": eq["spp"], "path_s": eq["median_s"], "path_rmse": eq["rmse"],
                           "error_ratio": eq["rmse"] / err}}


def motion_blur(res: int, ref_spp: int, path_spps: list[int], repeats: int) -> dict:
    reference.register()
    base = reference.whitted_bsdf_scene(res)
    track = _track(base)
    path_scene = _path(base)
    ref_timing, ref = time_runs(lambda k: _states_mean(path_scene, track, ref_spp, 1), 1, warmup=0)

    def whitted(strata: int | None) -> mi.Scene:
        scene = mi.load_dict(reference.with_integrator(base, {**WHITTED, "time_samples": strata or 1}))
        if strata:
            attach(scene, Motion([track]))
        return scene

    scene = whitted(STRATA)
    timing, image = time_runs(lambda k: render(scene, 1), repeats, warmup=1)
    err = rmse(rgb(image), ref)

    points = []
    for i, spp in enumerate(path_spps):
        t, img = time_runs(lambda k, s=spp, i=i: _states_mean(path_scene, track, s, 100 + i), repeats, warmup=0)
        points.append({"spp": spp, **t.to_dict(), "rmse": rmse(img, ref)})
    a, b = fit_time(points)
    spp_eq = max(1, round((timing.median - a) / b))
    t_eq, img_eq = time_runs(lambda k: _states_mean(path_scene, track, spp_eq, 200), repeats, warmup=0)
    err_eq = rmse(img_eq, ref)

    cost = []
    for strata in (None, *COST_STRATA):
        s = whitted(strata)
        t, _ = time_runs(lambda k, s=s: render(s, 1), repeats, warmup=1)
        with kernel_log() as kernels:
            render(s, 1)
        cost.append({"strata": strata or 0, **t.to_dict(), "kernels_launched": kernels.launched})
        del s
        dr.flush_malloc_cache()
    moving = [c for c in cost if c["strata"]]
    slope, intercept = np.polyfit([c["strata"] for c in moving], [c["median_s"] for c in moving], 1)
    return {"moving": {"shape": "constant", "dx": list(MOVE)}, "strata": STRATA,
            "reference": {"integrator": f"path (whittedize), mean of {STRATA} states", "spp": ref_spp,
                          "seconds": ref_timing.median},
            "whitted": {"params": {**WHITTED, "time_samples": STRATA}, "samples_per_pixel": 16, **timing.to_dict(),
                        "rmse": err},
            "path_points": points,
            "equal_time": {"path_spp": spp_eq, "path_s": t_eq.median, "path_rmse": err_eq,
                           "error_ratio": err_eq / err},
            "cost": {"rows": cost, "seconds_per_stratum": float(slope), "fixed_s": float(intercept),
                     "still_s": cost[0]["median_s"]}}


def measure(res: int, ref_spp: int, path_spps: list[int], repeats: int) -> dict:
    """Both dimensions against ``path`` at equal time, and the cost of a time stratum."""
    return {"resolution": [res, res], "depth_of_field": depth_of_field(res, ref_spp, path_spps, repeats),
            "motion_blur": motion_blur(res, ref_spp, path_spps, repeats)}


def table_rows(r: dict) -> list[tuple[str, str]]:
    """The bench table's lines for this item."""
    rows = []
    for name, key in (("depth of field", "depth_of_field"), ("motion blur", "motion_blur")):
        x = r[key]
        w, eq = x["whitted"], x["equal_time"]
        rows.append((f"{name}: whitted 16 samples/px", f"{w['median_s']:.3f} s, rmse {w['rmse']:.2e}"))
        rows.append(("  path at equal time", f"{eq['path_spp']} spp, {eq['path_s']:.3f} s, rmse "
                                             f"{eq['path_rmse']:.2e}: error ratio {eq['error_ratio']:.1f}x"))
    c = r["motion_blur"]["cost"]
    launches = c["rows"][-1]["kernels_launched"] - c["rows"][0]["kernels_launched"]
    rows.append(("  cost per time stratum", f"{1e3 * c['seconds_per_stratum']:.1f} ms (fixed {c['fixed_s']:.3f} s; "
                                            f"still scene {c['still_s']:.3f} s; {launches / COST_STRATA[-1]:.0f} "
                                            "kernel launches a stratum)"))
    return rows
