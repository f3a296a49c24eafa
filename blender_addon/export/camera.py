"""The scene camera to ``UsdGeom.Camera``, with the render's aspect, sensor fit and shift.

USD's focal length and apertures are in tenths of a scene unit (docs/usd.md, 'Cameras'), so a
50 mm lens is 0.5 on a stage in metres, as Blender's own exporter writes it. The apertures are
those of the frame actually rendered: Blender fits its sensor width to the larger side of the frame
(``AUTO``) or to the side the camera names, and its shift is a fraction of that side. Scale is taken out of
the transform (USD cameras and Mitsuba sensors take none).

An equirectangular panorama has no USD projection: it is written as a perspective camera (for any
other reader) with ``whitted:projection = "equirectangular"`` and its longitude and latitude ranges
in degrees (``whitted:longitudeRange``, ``whitted:latitudeRange``), which the reader renders with
the project's ``equirectangular`` sensor. Other panoramas are refused before anything is written.

Depth of field writes ``fStop`` and ``focusDistance`` (scene units; a focus object's distance along
the view axis, :func:`focus_distance`); the shutter of motion blur is :mod:`.motion`'s.
"""

from __future__ import annotations

import math

from pxr import Gf, Sdf, UsdGeom


class UnsupportedCamera(RuntimeError):
    """The camera cannot be rendered: the message names it and says what to change."""


def check_supported(cam_obj) -> None:
    """Raise :class:`UnsupportedCamera` for a panorama other than equirectangular."""
    cam = getattr(cam_obj, "data", None)
    if cam is None or getattr(cam, "type", None) != "PANO" or cam.panorama_type == "EQUIRECTANGULAR":
        return
    kind = cam.bl_rna.properties["panorama_type"].enum_items[cam.panorama_type].name
    raise UnsupportedCamera(f"camera '{cam_obj.name}': the {kind} panorama is not supported "
                            "(use Equirectangular, Perspective or Orthographic)")


def gf_matrix(m) -> Gf.Matrix4d:
    """A Blender matrix (column vectors) as a Gf matrix (row vectors): the transpose."""
    return Gf.Matrix4d(*[[float(m[c][r]) for c in range(4)] for r in range(4)])


def without_scale(m):
    from mathutils import Matrix

    loc, rot, _ = m.decompose()
    return Matrix.LocRotScale(loc, rot, None)


def frame_apertures(cam, render, resolution) -> tuple[float, float, float]:
    """(horizontal, vertical, fitted) frame size in the camera's sensor unit (mm, or scene units
    for orthographic), for the rendered aspect ratio."""
    w, h = resolution
    aspect = (w * render.pixel_aspect_x) / (h * render.pixel_aspect_y)
    size = cam.ortho_scale if cam.type == "ORTHO" else cam.sensor_width
    fit = cam.sensor_fit
    if fit == "AUTO":
        fit = "HORIZONTAL" if aspect >= 1 else "VERTICAL"
    elif fit == "VERTICAL" and cam.type != "ORTHO":
        size = cam.sensor_height
    if fit == "HORIZONTAL":
        return size, size / aspect, size
    return size * aspect, size, size


def focus_distance(cam_obj) -> float:
    """The distance in focus, in scene units: the focus object's distance along the camera's view
    axis when one is set (as Cycles measures it, ``blender_camera_focal_distance``), else the
    camera's focus distance."""
    dof = cam_obj.data.dof
    target = dof.focus_object
    if target is None:
        return float(dof.focus_distance)
    m = cam_obj.matrix_world
    axis = m.col[2].xyz.normalized()
    return abs(float(axis.dot(m.col[3].xyz - target.matrix_world.col[3].xyz)))


def write(stage, path: str, cam_obj, render, resolution, meters_per_unit: float = 1.0) -> str:
    cam = cam_obj.data
    usd_cam = UsdGeom.Camera.Define(stage, path)
    usd_cam.AddTransformOp().Set(gf_matrix(without_scale(cam_obj.matrix_world)))
    h_ap, v_ap, fitted = frame_apertures(cam, render, resolution)
    if cam.type == "PANO":
        _write_equirectangular(usd_cam, cam)
        usd_cam.CreateClippingRangeAttr(Gf.Vec2f(float(cam.clip_start), float(cam.clip_end)))
        return path
    if cam.type == "ORTHO":
        usd_cam.CreateProjectionAttr(UsdGeom.Tokens.orthographic)
        k = 10.0  # scene units to tenths of a scene unit
    else:
        usd_cam.CreateProjectionAttr(UsdGeom.Tokens.perspective)
        k = 1.0 / (100.0 * meters_per_unit)  # millimetres to tenths of a scene unit
        usd_cam.CreateFocalLengthAttr(float(cam.lens) * k)
        if cam.dof.use_dof:
            usd_cam.CreateFStopAttr(float(cam.dof.aperture_fstop))
            usd_cam.CreateFocusDistanceAttr(focus_distance(cam_obj))
    usd_cam.CreateHorizontalApertureAttr(float(h_ap) * k)
    usd_cam.CreateVerticalApertureAttr(float(v_ap) * k)
    usd_cam.CreateHorizontalApertureOffsetAttr(float(cam.shift_x * fitted) * k)
    usd_cam.CreateVerticalApertureOffsetAttr(float(cam.shift_y * fitted) * k)
    usd_cam.CreateClippingRangeAttr(Gf.Vec2f(float(cam.clip_start), float(cam.clip_end)))
    return path


def _write_equirectangular(usd_cam: UsdGeom.Camera, cam) -> None:
    """The panorama's ranges; a perspective camera of the same horizontal view for other readers."""
    usd_cam.CreateProjectionAttr(UsdGeom.Tokens.perspective)
    prim = usd_cam.GetPrim()
    prim.CreateAttribute("whitted:projection", Sdf.ValueTypeNames.Token).Set("equirectangular")
    lon = (math.degrees(cam.longitude_min), math.degrees(cam.longitude_max))
    lat = (math.degrees(cam.latitude_min), math.degrees(cam.latitude_max))
    prim.CreateAttribute("whitted:longitudeRange", Sdf.ValueTypeNames.Float2).Set(Gf.Vec2f(*lon))
    prim.CreateAttribute("whitted:latitudeRange", Sdf.ValueTypeNames.Float2).Set(Gf.Vec2f(*lat))
    half = math.radians(min(abs(lon[1] - lon[0]), 170.0)) / 2  # what a perspective camera can show of it
    usd_cam.CreateFocalLengthAttr(1.0)
    usd_cam.CreateHorizontalApertureAttr(2.0 * math.tan(half))
    usd_cam.CreateVerticalApertureAttr(2.0 * math.tan(half) * abs(lat[1] - lat[0]) / max(abs(lon[1] - lon[0]), 1e-6))
