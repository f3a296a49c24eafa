"""The motion job: Blender's motion blur and depth of field through the add-on, against Cycles, in
one Blender subprocess.

    python jobs_motion.py motion OUT_DIR ZIP

Run the way ``conftest.py`` runs ``jobs.py`` (a private ``BLENDER_USER_RESOURCES``); it writes
``OUT_DIR/motion.json`` and the renders (``CASE_whitted.exr``, ``CASE_cycles.exr``).
"""

from __future__ import annotations

from pathlib import Path

import bpy
import jobs
from jobs import (
    ADDON,
    add_camera,
    add_light,
    add_mesh,
    clear_scene,
    comparable_settings,
    engine_module,
    install,
    make_mesh,
    principled,
    render,
)

SPEED = 4.0  # the ball's speed along +X, scene units per frame
SHUTTER = 0.5  # frames, centred on the frame: the ball moves SPEED * SHUTTER while it is open
FOCUS = (1.0, 0.0, 0.5)  # the focus object: 8 units ahead of the camera along its view axis, off it


def export_module():
    import importlib

    return importlib.import_module(f"{ADDON}.export")


def moving_ball_scene(scene) -> None:
    """A grey ball crossing a black frame along +X at SPEED (linear keys at frames 0 and 2, the frame
    rendered is 1), a sun from behind the camera, a shape-keyed cube that swells (deforms) in frame."""
    clear_scene(scene)
    ball = add_mesh(scene, "ball", make_mesh("sphere", "ball"), material=principled("grey", (0.5, 0.5, 0.5)),
                    smooth=True, scale=(0.5, 0.5, 0.5))
    bpy.context.preferences.edit.keyframe_new_interpolation_type = "LINEAR"
    for frame in (0, 2):
        ball.location = (SPEED * (frame - 1), 0.0, 0.0)
        ball.keyframe_insert("location", frame=frame)
    cube = add_mesh(scene, "swelling", make_mesh("cube", "swelling"), (0.0, 0.0, 2.5),
                    principled("white", (0.8, 0.8, 0.8)), scale=(0.3, 0.3, 0.3))
    cube.shape_key_add(name="basis")
    key = cube.shape_key_add(name="big")
    for v in key.data:
        v.co = v.co * 1.5
    for frame, value in ((0, 0.0), (2, 1.0)):
        key.value = value
        key.keyframe_insert("value", frame=frame)
    add_camera(scene, (0.0, -8.0, 0.0), (90, 0, 0))
    add_light(scene, "SUN", (0, -5, 0), (90, 0, 0), energy=3.0, angle=0.0)
    scene.frame_set(1)


def focus_scene(scene) -> None:
    """Three balls at 4, 8 and 14 units, the middle one the camera's focus object, an 80 mm lens
    at f/0.1 (aperture radius 0.4: the near ball's blur is about 10 pixels across, the far one's 5)."""
    clear_scene(scene)
    balls = (("near", (-0.6, -4.0), (0.8, 0.2, 0.2)), ("focus", FOCUS[:2], (0.5, 0.5, 0.5)),
             ("far", (-2.0, 6.0), (0.2, 0.3, 0.8)))
    for name, (x, y), colour in balls:
        add_mesh(scene, name, make_mesh("sphere", name), (x, y, FOCUS[2] if name == "focus" else 0.0),
                 principled(name, colour), smooth=True, scale=(0.6, 0.6, 0.6))
    add_mesh(scene, "floor", make_mesh("plane", "floor"), (0.0, 2.0, -0.8), principled("floor", (0.8, 0.8, 0.8)),
             scale=(3, 3, 1))
    cam = add_camera(scene, (0.0, -8.0, 0.0), (90, 0, 0), lens=80.0)
    cam.data.dof.use_dof = True
    cam.data.dof.focus_object = bpy.data.objects["focus"]
    cam.data.dof.focus_distance = 2.0  # ignored: the focus object wins, as in Cycles
    cam.data.dof.aperture_fstop = 0.1
    add_light(scene, "SUN", (0, -5, 5), (60, 0, 20), energy=3.0, angle=0.0)


def _exported(out: Path, name: str, scene) -> dict:
    """The operator-path export (``Scene.frame_set`` between times) read back: the camera's lens and
    shutter, the stage's time range and the time samples of the ball's transform and the cube's points."""
    from pxr import Usd, UsdGeom

    path = out / f"{name}.usda"
    summary = export_module().write_stage(bpy.context.evaluated_depsgraph_get(), str(path),
                                          frame_set=scene.frame_set)
    stage = Usd.Stage.Open(str(path))
    cam = UsdGeom.Camera(stage.GetPrimAtPath(summary.camera))

    def samples(prim_path, attr):
        prim = stage.GetPrimAtPath(prim_path)
        return prim.GetAttribute(attr).GetTimeSamples() if prim else None

    return {"shutter": [cam.GetShutterOpenAttr().Get(), cam.GetShutterCloseAttr().Get()],
            "shutter_authored": cam.GetShutterOpenAttr().HasAuthoredValue(),
            "focus_distance": cam.GetFocusDistanceAttr().Get(), "fstop": cam.GetFStopAttr().Get(),
            "time_range": [stage.GetStartTimeCode(), stage.GetEndTimeCode()]
            if stage.HasAuthoredTimeCodeRange() else None,
            "ball_times": samples("/root/ball", "xformOp:transform"),
            "swelling_times": samples("/root/swelling/mesh", "points"),
            "frame_after": scene.frame_current, "subframe_after": scene.frame_subframe,
            "warnings": summary.warnings}


def job_motion(out: Path, zip_path: str) -> dict:
    install(zip_path)
    scene = bpy.context.scene
    res: dict = {"renders": {}, "usd": {}}
    for case, build in (("blur", moving_ball_scene), ("dof", focus_scene)):
        build(scene)
        comparable_settings(scene, samples=64)
        scene.whitted.samples, scene.whitted.time_samples = 64, 16
        scene.render.use_motion_blur = case == "blur"
        scene.render.motion_blur_shutter, scene.render.motion_blur_position = SHUTTER, "CENTER"
        for engine, tag in (("WHITTED", "whitted"), ("CYCLES", "cycles")):
            seconds = render(scene, engine, str(out / f"{case}_{tag}.exr"))
            if tag == "whitted":
                res["renders"][case] = {"last": dict(engine_module().LAST_RENDER), "seconds": {}}
            res["renders"][case]["seconds"][tag] = seconds
        res["usd"][case] = _exported(out, case, scene)
    moving_ball_scene(scene)
    scene.render.use_motion_blur = False
    res["usd"]["still"] = _exported(out, "still", scene)
    return res


JOBS = {"motion": job_motion}

if __name__ == "__main__":
    jobs.main(JOBS)
