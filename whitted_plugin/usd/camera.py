"""Cameras: ``UsdGeom.Camera`` to Mitsuba ``perspective`` / ``orthographic`` sensors.

USD cameras look down their local -Z with +X to the right of the image and +Y up. Mitsuba's look
down +Z and put camera-space +X on the image's left, so the sensor frame is the USD camera frame
turned half a turn about Y (``diag(-1, 1, -1)``, a rotation: no mirror). Mitsuba's ``perspective``
rejects scale, so the camera's world transform loses its scale and shear first.

Focal length and apertures are in tenths of a scene unit; only their ratios matter for a
perspective camera, while an orthographic camera's apertures are its window in scene units / 10.
When the image aspect differs from the apertures' the window is expanded to fit (usdview's
default ``fit`` policy): the whole aperture stays visible.
"""

from __future__ import annotations

import math

import numpy as np
from pxr import Gf, Usd, UsdGeom, UsdRender

from .stage import Context, rigid

DEFAULT_WIDTH = 640
FLIP = np.diag([-1.0, 1.0, -1.0, 1.0])  # USD camera frame -> Mitsuba sensor frame


def render_settings(ctx: Context) -> Usd.Prim | None:
    """The stage's ``UsdRender.Settings`` prim: the one the root layer names, else the first one."""
    stage = ctx.stage
    path = stage.GetMetadata("renderSettingsPrimPath") if stage.HasMetadata("renderSettingsPrimPath") else ""
    if path:
        prim = stage.GetPrimAtPath(path)
        if prim and prim.IsA(UsdRender.Settings):
            return prim
    for prim in stage.Traverse():
        if prim.IsA(UsdRender.Settings):
            return prim
    return None


def settings_resolution(settings: Usd.Prim | None) -> tuple[int, int] | None:
    if settings is None:
        return None
    attr = UsdRender.Settings(settings).GetResolutionAttr()
    if not attr.HasAuthoredValue():
        return None
    w, h = attr.Get()
    return (int(w), int(h)) if w > 0 and h > 0 else None


def settings_camera(settings: Usd.Prim | None) -> str | None:
    if settings is None:
        return None
    targets = UsdRender.Settings(settings).GetCameraRel().GetForwardedTargets()
    return str(targets[0]) if targets else None


def fit_aperture(h_ap: float, v_ap: float, aspect: float) -> tuple[float, float]:
    """Expand the aperture (h, v) to the image aspect, keeping all of it visible."""
    if h_ap / v_ap < aspect:
        return v_ap * aspect, v_ap
    return h_ap, h_ap / aspect


def sensor_dict(ctx: Context, prim: Usd.Prim, resolution: tuple[int, int] | None, spp: int) -> dict:
    """The Mitsuba sensor for a ``UsdGeom.Camera`` prim, with its film and sampler."""
    gf: Gf.Camera = UsdGeom.Camera(prim).GetCamera(ctx.time)
    h_ap, v_ap = float(gf.horizontalAperture), float(gf.verticalAperture)
    if not (h_ap > 0 and v_ap > 0 and np.isfinite(h_ap) and np.isfinite(v_ap)):
        ctx.warn("camera", prim, f"apertures ({h_ap}, {v_ap}) are not positive; using 20.955 x 15.2908")
        h_ap, v_ap = 20.955, 15.2908
    if resolution is None:
        resolution = (DEFAULT_WIDTH, max(1, round(DEFAULT_WIDTH * v_ap / h_ap)))
    width, height = resolution
    h_eff, v_eff = fit_aperture(h_ap, v_ap, width / height)
    world = ctx.world(prim)
    frame = rigid(world)
    near, far = float(gf.clippingRange.min), float(gf.clippingRange.max)
    mpu = ctx.meters_per_unit
    near, far = max(near * mpu, 1e-6), far * mpu
    if not far > near:
        ctx.warn("camera", prim, f"clipping range ({near}, {far}) is empty; using (near, 1e6 near)")
        far = near * 1e6
    if gf.projection == Gf.Camera.Orthographic:
        # Offsets move the window in the camera plane; the window is in tenths of a scene unit.
        shift = np.eye(4)
        shift[0, 3] = float(gf.horizontalApertureOffset) / 10 * mpu
        shift[1, 3] = float(gf.verticalApertureOffset) / 10 * mpu
        half_w = h_eff / 20 * mpu
        # Mitsuba's orthographic window is [-sx, sx] x [-sy / aspect, sy / aspect].
        to_world = frame @ shift @ FLIP @ np.diag([half_w, half_w, 1.0, 1.0])
        sensor = {"type": "orthographic"}
    else:
        focal = float(gf.focalLength)
        if not focal > 0:
            ctx.warn("camera", prim, f"focalLength {focal} is not positive; using 50")
            focal = 50.0
        sensor = {
            "type": "perspective",
            "fov_axis": "x",
            "fov": math.degrees(2 * math.atan(h_eff / (2 * focal))),
            # Mitsuba's offsets are fractions of the film; its +x is image right, +y image down.
            "principal_point_offset_x": float(gf.horizontalApertureOffset) / h_eff,
            "principal_point_offset_y": -float(gf.verticalApertureOffset) / v_eff,
        }
        to_world = frame @ FLIP
        if gf.fStop > 0 and gf.focusDistance > 0:
            ctx.warn("camera", prim, "depth of field (fStop, focusDistance) is ignored: a pinhole camera renders")
    import mitsuba as mi

    sensor.update({
        "to_world": mi.ScalarTransform4f(to_world.tolist()),
        "near_clip": near,
        "far_clip": far,
        "film": film_dict(width, height),
        "sampler": {"type": "independent", "sample_count": int(spp)},
    })
    return sensor


def film_dict(width: int, height: int) -> dict:
    return {"type": "hdrfilm", "width": int(width), "height": int(height), "rfilter": {"type": "box"}}


def default_sensor(ctx: Context, bounds: Gf.Range3d, resolution: tuple[int, int] | None, spp: int) -> dict:
    """A perspective camera framing ``bounds`` (world, scene units) from the front, a little above."""
    import mitsuba as mi

    width, height = resolution or (DEFAULT_WIDTH, round(DEFAULT_WIDTH * 3 / 4))
    mpu = ctx.meters_per_unit
    if bounds.IsEmpty():
        center, radius = np.zeros(3), 1.0 / mpu
    else:
        center = np.array(bounds.GetMidpoint())
        radius = max(float(np.linalg.norm(np.array(bounds.GetSize()))) / 2, 1e-6)
    up = np.array([0.0, 0.0, 1.0]) if ctx.up_axis == "Z" else np.array([0.0, 1.0, 0.0])
    # Front is +Z on a Y-up stage and -Y on a Z-up one (the usual "front" view of each convention).
    front = np.array([0.0, -1.0, 0.0]) if ctx.up_axis == "Z" else np.array([0.0, 0.0, 1.0])
    view = front + 0.35 * up + 0.25 * np.cross(up, front)
    view /= np.linalg.norm(view)
    fov = 40.0
    half = math.radians(fov) / 2 * min(1.0, height / width)
    dist = radius / math.sin(half) * 1.05
    origin = (center + view * dist) * mpu
    target = center * mpu
    return {
        "type": "perspective",
        "fov_axis": "smaller",
        "fov": fov,
        "to_world": mi.ScalarTransform4f().look_at(origin.tolist(), target.tolist(), up.tolist()),
        "near_clip": max(dist - radius, dist * 1e-3) * mpu * 0.5,
        "far_clip": (dist + radius) * mpu * 2,
        "film": film_dict(width, height),
        "sampler": {"type": "independent", "sample_count": int(spp)},
    }
