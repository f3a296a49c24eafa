"""The scene camera to ``UsdGeom.Camera``, with the render's aspect, sensor fit and shift.

USD's focal length and apertures are in tenths of a scene unit (docs/usd.md, 'Cameras'), so a
50 mm lens is 0.5 on a stage in metres, as Blender's own exporter writes it. The apertures are
those of the frame actually rendered: Blender fits its sensor width to the larger side of the frame
(``AUTO``) or to the side the camera names, and its shift is a fraction of that side. Scale is taken out of
the transform (USD cameras and Mitsuba sensors take none).
"""

from __future__ import annotations

from pxr import Gf, UsdGeom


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


def write(stage, path: str, cam_obj, render, resolution, meters_per_unit: float = 1.0) -> str:
    cam = cam_obj.data
    usd_cam = UsdGeom.Camera.Define(stage, path)
    usd_cam.AddTransformOp().Set(gf_matrix(without_scale(cam_obj.matrix_world)))
    h_ap, v_ap, fitted = frame_apertures(cam, render, resolution)
    if cam.type == "ORTHO":
        usd_cam.CreateProjectionAttr(UsdGeom.Tokens.orthographic)
        k = 10.0  # scene units to tenths of a scene unit
    else:
        usd_cam.CreateProjectionAttr(UsdGeom.Tokens.perspective)
        k = 1.0 / (100.0 * meters_per_unit)  # millimetres to tenths of a scene unit
        usd_cam.CreateFocalLengthAttr(float(cam.lens) * k)
        if cam.dof.use_dof:
            usd_cam.CreateFStopAttr(float(cam.dof.aperture_fstop))
            usd_cam.CreateFocusDistanceAttr(float(cam.dof.focus_distance))
    usd_cam.CreateHorizontalApertureAttr(float(h_ap) * k)
    usd_cam.CreateVerticalApertureAttr(float(v_ap) * k)
    usd_cam.CreateHorizontalApertureOffsetAttr(float(cam.shift_x * fitted) * k)
    usd_cam.CreateVerticalApertureOffsetAttr(float(cam.shift_y * fitted) * k)
    usd_cam.CreateClippingRangeAttr(Gf.Vec2f(float(cam.clip_start), float(cam.clip_end)))
    return path
