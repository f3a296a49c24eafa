"""Blender's motion blur as what the USD reader blurs: the camera's shutter and time samples.

With Render > Motion Blur on, the camera gets ``shutter:open`` / ``shutter:close`` in frames
relative to the frame (:func:`shutter`), and the scene is evaluated again at :data:`KNOTS` sub-frame
times spread over the shutter (its ends included) and at the frame itself. A written object
(an Xform carrying ``userProperties:blender:object_name``), light or the camera whose world matrix
differs at any of them gets time samples on its transform (a light's and the camera's without
scale, as they are written); one whose deformation Blender reports
(``Object.is_deform_modified``, what Cycles asks) and whose vertices move gets time samples on its
``points`` while the vertex count stays that of the frame (else a note, and only its transform moves).
The stage's ``startTimeCode`` and ``endTimeCode`` are the frame, which the reader reads without
``--frame``; the samples around it lie inside the shutter.

Evaluating another time replaces the depsgraph's evaluated data, so :func:`write` runs after every
other part of the export, and puts the frame back. Inside ``RenderEngine.render`` that is the
engine's own ``frame_set`` (what Cycles calls for its motion steps); elsewhere ``Scene.frame_set``.
Not blurred (as the reader): instances, point clouds and hair; nor a light's size, colour or power
(only where it is and where it points).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from pxr import Gf, Usd, UsdGeom, Vt

from .camera import without_scale

KNOTS = 5  # sub-frame times over the shutter, its ends included (the frame is added)
OBJECT_NAME = "userProperties:blender:object_name"


def shutter(render) -> tuple[float, float] | None:
    """The shutter (open, close) in frames relative to the frame for Blender's motion blur settings;
    None when motion blur is off or the shutter has no length."""
    if not render.use_motion_blur or render.motion_blur_shutter <= 0:
        return None
    s = float(render.motion_blur_shutter)
    return {"START": (0.0, s), "END": (-s, 0.0)}.get(render.motion_blur_position, (-s / 2, s / 2))


def write(stage: Usd.Stage, depsgraph, camera_path: str | None, window: tuple[float, float],
          frame_set: Callable[..., None], warnings: list[str], camera_name: str | None = None,
          lights: dict[str, str] | None = None) -> list[str]:
    """Write the shutter ``window`` on the camera at ``camera_path`` and the moving objects' time
    samples (``frame_set(frame, subframe=...)`` evaluates ``depsgraph`` at another time): the
    written objects', the lights' (``lights``: {object name: its Xform's path}) and the camera's
    (the object ``camera_name``, written at ``camera_path``). Returns the names of the objects that
    move."""
    scene = depsgraph.scene
    frame, subframe = int(scene.frame_current), float(scene.frame_subframe)
    centre = frame + subframe
    if camera_path is not None:
        cam = UsdGeom.Camera(stage.GetPrimAtPath(camera_path))
        cam.CreateShutterOpenAttr(window[0])
        cam.CreateShutterCloseAttr(window[1])
    stage.SetStartTimeCode(centre)
    stage.SetEndTimeCode(centre)
    fps = scene.render.fps / scene.render.fps_base
    stage.SetTimeCodesPerSecond(fps)
    stage.SetFramesPerSecond(fps)

    targets = _written_objects(stage)
    rigid = {name: stage.GetPrimAtPath(path) for name, path in (lights or {}).items()}
    if camera_path is not None and camera_name is not None:
        rigid[camera_name] = stage.GetPrimAtPath(camera_path)
    targets.update({name: (prim, None) for name, prim in rigid.items() if prim and name not in targets})
    times = sorted({centre, *(centre + np.linspace(window[0], window[1], KNOTS)).tolist()})
    states: dict[str, list] = {name: [] for name in targets}
    try:
        for t in times:
            whole = math.floor(t)
            frame_set(int(whole), subframe=float(t - whole))
            _sample(depsgraph, scene, targets, states, set(rigid))
    finally:
        frame_set(frame, subframe=subframe)

    moving = []
    for name, (xf_prim, mesh_prim) in targets.items():
        samples = states[name]
        if len(samples) != len(times):
            continue  # not drawn as itself at every time (an instance): not blurred, as the reader
        moved = _write_transform(xf_prim, times, [m for m, _ in samples], times.index(centre))
        if _write_points(mesh_prim, times, [p for _, p in samples], name, warnings) or moved:
            moving.append(name)
    return moving


def _written_objects(stage: Usd.Stage) -> dict[str, tuple[Usd.Prim, Usd.Prim | None]]:
    """{Blender object name: (its Xform, its Mesh or None)} of the objects written as themselves."""
    out = {}
    root = stage.GetPrimAtPath("/root")
    for prim in root.GetChildren() if root else ():
        attr = prim.GetAttribute(OBJECT_NAME)
        if attr and attr.HasAuthoredValue() and UsdGeom.Xformable(prim).GetOrderedXformOps():
            mesh = prim.GetChild("mesh")
            out[str(attr.Get())] = (prim, mesh if mesh and mesh.IsA(UsdGeom.Mesh) else None)
    return out


def _sample(depsgraph, scene, targets: dict, states: dict[str, list], unscaled: set[str]) -> None:
    """Append (world matrix, vertices or None) of each target object at the depsgraph's time; the
    matrix without its scale for the objects in ``unscaled`` (lights and the camera, written so)."""
    for obj in depsgraph.objects:
        original = obj.original if obj.original is not None else obj
        name = original.name_full
        if name not in targets:
            continue
        points = None
        if targets[name][1] is not None and original.is_deform_modified(scene, "RENDER"):
            points = _vertices(obj, depsgraph)
        matrix = without_scale(obj.matrix_world) if name in unscaled else obj.matrix_world
        states[name].append((np.array(matrix, dtype=np.float64), points))


def _vertices(obj, depsgraph) -> np.ndarray | None:
    """The evaluated object's vertex positions (object space), as the mesh writer reads them."""
    try:
        me = obj.to_mesh(preserve_all_data_layers=False, depsgraph=depsgraph)
    except RuntimeError:
        return None
    try:
        if me is None:
            return None
        out = np.empty(3 * len(me.vertices), np.float32)
        me.vertices.foreach_get("co", out)
        return out.reshape(-1, 3)
    finally:
        obj.to_mesh_clear()


def _write_transform(prim: Usd.Prim, times: list[float], matrices: list[np.ndarray], at_frame: int) -> bool:
    """Time samples on the prim's transform when the matrix changes over the shutter; the frame's
    must be the one written (else the prim is not this object's own drawing: left alone)."""
    op = UsdGeom.Xformable(prim).GetOrderedXformOps()[0]
    written = np.array(op.Get(), dtype=np.float64)  # row vectors: Blender's matrix transposed
    stack = np.stack(matrices)
    if not np.allclose(stack[at_frame].T, written, atol=1e-6):
        return False
    if np.allclose(stack, stack[:1], atol=1e-9):
        return False
    for t, m in zip(times, stack, strict=True):
        op.Set(Gf.Matrix4d(*m.T.tolist()), Usd.TimeCode(t))
    return True


def _write_points(prim: Usd.Prim | None, times: list[float], points: list, name: str,
                  warnings: list[str]) -> bool:
    """Time samples on a deforming mesh's ``points`` when they move and keep the frame's count."""
    if prim is None or any(p is None for p in points):
        return False
    attr = UsdGeom.Mesh(prim).GetPointsAttr()
    n = len(attr.Get())
    if any(len(p) != n for p in points):
        warnings.append(f"object '{name}': its vertex count changes during the shutter, so its "
                        "deformation is not blurred")
        return False
    if all(np.array_equal(p, points[0]) for p in points[1:]):
        return False
    for t, p in zip(times, points, strict=True):
        attr.Set(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(p)), Usd.TimeCode(t))
    return True
