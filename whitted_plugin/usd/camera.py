"""Cameras: ``UsdGeom.Camera`` to a :class:`~.specs.CameraSpec` (Mitsuba ``perspective`` / ``orthographic``).

USD cameras look down their local -Z with +X to the right of the image and +Y up. Mitsuba's look
down +Z and put camera-space +X on the image's left, so the sensor frame is the USD camera frame
turned half a turn about Y (``diag(-1, 1, -1)``, a rotation: no mirror). Mitsuba's ``perspective``
rejects scale, so the camera's world transform loses its scale and shear first.

Focal length and apertures are in tenths of a scene unit; only their ratios matter for a
perspective camera, while an orthographic camera's apertures are its window in scene units / 10.
When the image aspect differs from the apertures' the window is expanded to fit (usdview's
default ``fit`` policy): the whole aperture stays visible.

USD has no panoramic projection: a camera with ``whitted:projection = "equirectangular"`` (what the
Blender add-on writes for an equirectangular panorama) renders with the project's
``equirectangular`` sensor over ``whitted:longitudeRange`` and ``whitted:latitudeRange`` (degrees;
default the whole sphere), its apertures ignored. Any other ``whitted:projection`` is a warning.

Depth of field: ``fStop > 0`` with ``focusDistance > 0`` makes Mitsuba's ``thinlens``, aperture
radius ``focalLength / (2 fStop)`` (tenths of a scene unit), focused at ``focusDistance`` (scene
units); ``fStop = 0`` is a pinhole. The shutter, ``shutter:open`` .. ``shutter:close`` (time codes
relative to the frame), goes into the spec for :mod:`.motion`.
"""

from __future__ import annotations

import math

import numpy as np
from pxr import Gf, Usd, UsdGeom, UsdRender

from .specs import CameraSpec, matrix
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


def camera_spec(ctx: Context, prim: Usd.Prim, resolution: tuple[int, int] | None) -> CameraSpec:
    """The sensor of a ``UsdGeom.Camera`` prim."""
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
    common = {"prim": str(prim.GetPath()), "near_clip": near, "far_clip": far, "width": int(width),
              "height": int(height)}
    common["shutter"] = shutter(ctx, prim)
    projection = prim.GetAttribute("whitted:projection")
    if projection and projection.HasAuthoredValue():
        if str(projection.Get()) == "equirectangular":
            return CameraSpec(projection="equirectangular", to_world=matrix(frame @ FLIP),
                              ranges=_panorama_ranges(prim), **common)
        ctx.warn("camera", prim, f"whitted:projection '{projection.Get()}' is not supported; "
                                 "the USD projection renders")
    if gf.projection == Gf.Camera.Orthographic:
        # Offsets move the window in the camera plane; the window is in tenths of a scene unit.
        shift = np.eye(4)
        shift[0, 3] = float(gf.horizontalApertureOffset) / 10 * mpu
        shift[1, 3] = float(gf.verticalApertureOffset) / 10 * mpu
        half_w = h_eff / 20 * mpu
        # Mitsuba's orthographic window is [-sx, sx] x [-sy / aspect, sy / aspect].
        to_world = frame @ shift @ FLIP @ np.diag([half_w, half_w, 1.0, 1.0])
        return CameraSpec(projection="orthographic", to_world=matrix(to_world), **common)
    focal = float(gf.focalLength)
    if not focal > 0:
        ctx.warn("camera", prim, f"focalLength {focal} is not positive; using 50")
        focal = 50.0
    lens = thin_lens(ctx, prim, gf, focal)
    if lens and (gf.horizontalApertureOffset or gf.verticalApertureOffset):
        ctx.warn("camera", prim, "aperture offsets are ignored with depth of field (Mitsuba's thinlens has none)")
    return CameraSpec(
        projection="perspective", to_world=matrix(frame @ FLIP),
        fov=math.degrees(2 * math.atan(h_eff / (2 * focal))), fov_axis="x",
        # Mitsuba's offsets are fractions of the film; its +x is image right, +y image down.
        principal_point=(float(gf.horizontalApertureOffset) / h_eff, -float(gf.verticalApertureOffset) / v_eff),
        **lens, **common)


def thin_lens(ctx: Context, prim: Usd.Prim, gf: Gf.Camera, focal: float) -> dict:
    """Depth of field: Mitsuba ``thinlens`` parameters in metres (``{}`` for a pinhole). ``fStop`` 0
    is a pinhole; the aperture radius is ``focalLength / (2 fStop)`` (tenths of a scene unit) and
    the lens focuses at ``focusDistance`` (scene units)."""
    f_stop, focus = float(gf.fStop), float(gf.focusDistance)
    if not (f_stop > 0 and math.isfinite(f_stop)):
        return {}
    if not (focus > 0 and math.isfinite(focus)):
        ctx.warn("camera", prim, f"fStop {f_stop:g} with focusDistance {focus:g}: no focus plane, a pinhole renders")
        return {}
    mpu = ctx.meters_per_unit
    return {"aperture_radius": focal / 10 * mpu / (2 * f_stop), "focus_distance": focus * mpu}


def shutter(ctx: Context, prim: Usd.Prim) -> tuple[float, float]:
    """The camera's ``shutter:open`` and ``shutter:close`` (time codes relative to the frame); an
    interval that does not open (close <= open) is an instant, (0, 0)."""
    c = UsdGeom.Camera(prim)
    t_open, t_close = float(c.GetShutterOpenAttr().Get(ctx.time)), float(c.GetShutterCloseAttr().Get(ctx.time))
    if not (math.isfinite(t_open) and math.isfinite(t_close)) or t_close < t_open:
        ctx.warn("camera", prim, f"shutter ({t_open:g}, {t_close:g}) does not open; no motion blur")
        return (0.0, 0.0)
    return (t_open, t_close) if t_close > t_open else (0.0, 0.0)


def _panorama_ranges(prim: Usd.Prim) -> tuple[tuple[str, float], ...]:
    """The equirectangular sensor's ranges (degrees) from ``whitted:longitudeRange`` / ``latitudeRange``."""
    out = []
    for axis, default in (("longitude", (-180.0, 180.0)), ("latitude", (-90.0, 90.0))):
        attr = prim.GetAttribute(f"whitted:{axis}Range")
        lo, hi = attr.Get() if attr and attr.HasAuthoredValue() else default
        out += [(f"{axis}_min", float(lo)), (f"{axis}_max", float(hi))]
    return tuple(out)


def default_camera(ctx: Context, bounds: Gf.Range3d, resolution: tuple[int, int] | None) -> CameraSpec:
    """A perspective camera framing ``bounds`` (world, scene units) from the front, a little above."""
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
    return CameraSpec(
        prim=None, projection="perspective", to_world=matrix(look_at(origin, target, up)),
        near_clip=max(dist - radius, dist * 1e-3) * mpu * 0.5, far_clip=(dist + radius) * mpu * 2,
        width=int(width), height=int(height), fov=fov, fov_axis="smaller",
        look_at=(tuple(origin.tolist()), tuple(target.tolist()), tuple(up.tolist())))


def look_at(origin, target, up) -> np.ndarray:
    """Mitsuba's ``Transform4f.look_at``: columns left, up, forward, origin."""
    origin, target, up = (np.asarray(v, dtype=np.float64) for v in (origin, target, up))
    d = target - origin
    d /= np.linalg.norm(d)
    left = np.cross(up, d)
    left /= np.linalg.norm(left)
    new_up = np.cross(d, left)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = left, new_up, d, origin
    return m
