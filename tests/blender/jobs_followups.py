"""The follow-ups job (issues 11 and 13, Blender side), in one Blender subprocess: camera and light
motion blur against Cycles, the Rendered viewport's reaction to visibility switches, and a holdout
seen through a cut-out (Cycles' alpha).

    python jobs_followups.py followups OUT_DIR ZIP

Run the way ``conftest.py`` runs ``jobs.py`` (a private ``BLENDER_USER_RESOURCES``); it writes
``OUT_DIR/followups.json`` and the renders (``CASE_TAG.exr``).
"""

from __future__ import annotations

import time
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

SHUTTER = 0.5  # frames, centred on frame 1
PAN = 2.0  # the camera's speed along +X, units per frame
LIGHT_SPEED = 3.0  # the point light's speed along +X, units per frame
SUBFRAMES = 8  # Cycles blurs no light: its reference is the mean of renders at these sub-frames
VEIL_ALPHA = 0.4
HOLDOUT_SWITCHES = ("is_holdout", "collection_holdout")  # off by default; the ray visibility ones are on


def _linear(obj) -> None:
    """Linear interpolation on every key of ``obj`` (a constant speed through the shutter)."""
    from bpy_extras import anim_utils

    ad = obj.animation_data
    bag = anim_utils.action_get_channelbag_for_slot(ad.action, ad.action_slot)
    for fc in bag.fcurves:
        for k in fc.keyframe_points:
            k.interpolation = "LINEAR"


def _moving(obj, speed: float) -> None:
    x, y, z = obj.location
    for frame in (0, 2):
        obj.location = (x + speed * (frame - 1), y, z)
        obj.keyframe_insert("location", frame=frame)
    _linear(obj)


def pan_scene(scene) -> None:
    """Three balls on a floor under a sun; the camera pans along +X at PAN."""
    clear_scene(scene)
    balls = (("red", -1.5, (0.8, 0.2, 0.2)), ("grey", 0.0, (0.6, 0.6, 0.6)), ("blue", 1.5, (0.2, 0.3, 0.8)))
    for name, x, colour in balls:
        add_mesh(scene, name, make_mesh("sphere", name), (x, 0.0, 0.0), principled(name, colour), smooth=True,
                 scale=(0.5, 0.5, 0.5))
    add_mesh(scene, "floor", make_mesh("plane", "floor"), (0.0, 0.0, -0.5), principled("floor", (0.8, 0.8, 0.8)),
             scale=(3, 3, 1))
    _moving(add_camera(scene, (0.0, -8.0, 1.0), (83, 0, 0)), PAN)
    add_light(scene, "SUN", (0, -5, 5), (40, 0, 20), energy=3.0, angle=0.0)
    scene.frame_set(1)


def light_scene(scene) -> None:
    """A floor lit by a point light 0.6 above it moving along +X at LIGHT_SPEED; a still camera."""
    clear_scene(scene)
    add_mesh(scene, "floor", make_mesh("plane", "floor"), (0, 0, 0), principled("floor", (0.8, 0.8, 0.8)),
             scale=(6, 6, 1))
    add_camera(scene, (0, -6, 5), (45, 0, 0))
    _moving(add_light(scene, "POINT", (0, 0, 0.6), energy=200.0), LIGHT_SPEED)
    scene.frame_set(1)


def _usd_times(out: Path, name: str, scene) -> dict:
    """The operator-path export read back: the time samples of the camera's and the light's transform."""
    import importlib

    from pxr import Usd

    export = importlib.import_module(f"{ADDON}.export")
    path = out / f"{name}.usda"
    export.write_stage(bpy.context.evaluated_depsgraph_get(), str(path), frame_set=scene.frame_set)
    stage = Usd.Stage.Open(str(path))
    res = {}
    for key, prim_path in (("camera", "/root/_camera"), ("light", "/root/POINT_light")):
        prim = stage.GetPrimAtPath(prim_path)
        attr = prim.GetAttribute("xformOp:transform") if prim else None
        res[key] = {"times": attr.GetTimeSamples() if attr else None,
                    "x": [attr.Get(t)[3][0] for t in attr.GetTimeSamples()] if attr else None}
    return res


def job_motion(scene, out: Path) -> dict:
    res: dict = {}
    for case, build in (("pan", pan_scene), ("light", light_scene)):
        build(scene)
        comparable_settings(scene, samples=32)
        scene.whitted.samples, scene.whitted.time_samples = 32, 16
        scene.render.motion_blur_shutter, scene.render.motion_blur_position = SHUTTER, "CENTER"
        seconds = {}
        for blur in (True, False):
            scene.render.use_motion_blur = blur
            tag = "whitted" if blur else "whitted_still"
            seconds[tag] = render(scene, "WHITTED", str(out / f"{case}_{tag}.exr"))
            res.setdefault(case, {})[f"last_{tag}"] = dict(engine_module().LAST_RENDER)
        scene.render.use_motion_blur = True
        seconds["cycles"] = render(scene, "CYCLES", str(out / f"{case}_cycles.exr"))
        res[case]["usd"] = _usd_times(out, case, scene)
        if case == "light":  # Cycles does not blur lights: its renders at sub-frames, motion blur off
            scene.render.use_motion_blur = False
            scene.cycles.samples = 16
            t = time.perf_counter()
            for i in range(SUBFRAMES):
                u = 1 - SHUTTER / 2 + SHUTTER * (i + 0.5) / SUBFRAMES
                scene.frame_set(int(u), subframe=u - int(u))
                render(scene, "CYCLES", str(out / f"light_sub{i}.exr"))
            seconds["cycles_subframes"] = time.perf_counter() - t
            scene.frame_set(1)
        res[case]["seconds"] = seconds
    scene.render.use_motion_blur = False
    return res


def veil_scene(scene) -> None:
    """A ball held out, half behind an alpha 0.4 plane (a cut-out), over a floor; Film > Transparent."""
    clear_scene(scene)
    ball = add_mesh(scene, "ball", make_mesh("sphere", "ball"), (0, 0, 0), principled("ball", (0.8, 0.2, 0.2)),
                    smooth=True, scale=(0.8, 0.8, 0.8))
    ball.is_holdout = True
    veil_mat = principled("veil", (0.2, 0.6, 0.2))
    veil_mat.node_tree.nodes["Principled BSDF"].inputs["Alpha"].default_value = VEIL_ALPHA
    veil = add_mesh(scene, "veil", make_mesh("plane", "veil"), (0.8, -2.0, 0.0), veil_mat, scale=(0.14, 0.14, 1))
    veil.rotation_euler = (1.5707963, 0.0, 0.0)
    add_mesh(scene, "floor", make_mesh("plane", "floor"), (0, 0, -0.8), principled("floor"), scale=(3, 3, 1))
    add_camera(scene, (0.0, -8.0, 0.0), (90, 0, 0))
    add_light(scene, "SUN", (0, -5, 5), (40, 0, 20), energy=3.0, angle=0.0)


def job_veil(scene, out: Path) -> dict:
    veil_scene(scene)
    comparable_settings(scene, samples=64)
    scene.render.film_transparent = True
    scene.whitted.samples = 16
    seconds = {tag: render(scene, engine, str(out / f"veil_{tag}.exr"))
               for engine, tag in (("WHITTED", "whitted"), ("CYCLES", "cycles"))}
    last = dict(engine_module().LAST_RENDER)
    scene.render.film_transparent = False
    return {"veil": {"seconds": seconds, "last": last}}


def job_viewport(scene) -> dict:
    """The viewport's core (``viewport.Session``, as ``jobs_engine.py`` drives it) on the veil scene
    without its holdout: each visibility switch turned, the update it gives and the frame after it."""
    import importlib

    import numpy as np

    vp = importlib.import_module(f"{ADDON}.viewport")
    veil_scene(scene)
    comparable_settings(scene)
    bpy.data.objects["ball"].is_holdout = False
    scene.render.film_transparent = True
    scene.whitted.samples = 1
    session = vp.Session()
    res: dict = {}
    updates: list = []

    def on_update(_scene, dg):
        updates.append(session.update(dg))

    def frame():
        return session.worker.wait(60.0, samples=1)

    try:
        depsgraph = bpy.context.evaluated_depsgraph_get()
        session.update(depsgraph)
        session.worker.set_view(vp.camera_view(depsgraph, scene.camera, jobs.SIZE))
        bpy.app.handlers.depsgraph_update_post.append(on_update)
        ball = bpy.data.objects["ball"]
        coll = bpy.data.collections.new("held")
        scene.collection.children.link(coll)
        bpy.context.view_layer.update()
        steps = (("visible_camera", lambda v: setattr(ball, "visible_camera", v)),
                 ("visible_shadow", lambda v: setattr(ball, "visible_shadow", v)),
                 ("is_holdout", lambda v: setattr(ball, "is_holdout", v)),
                 ("collection_holdout", lambda v: setattr(
                     scene.view_layers[0].layer_collection.children["held"], "holdout", v)))
        scene.collection.objects.unlink(ball)
        coll.objects.link(ball)
        t = time.perf_counter()
        bpy.context.view_layer.update()
        before = frame().image
        res["first_frame_seconds"] = time.perf_counter() - t
        for i, (name, turn) in enumerate(steps):
            # Turned away from the default (a frame waited for), then back (the last one waited for too).
            for value in (name in HOLDOUT_SWITCHES, name not in HOLDOUT_SWITCHES):
                updates.clear()
                rewrites = session.rewrites
                t = time.perf_counter()
                turn(value)
                bpy.context.view_layer.update()
                back = value == (name not in HOLDOUT_SWITCHES)
                after = frame() if not back or i == len(steps) - 1 else None
                res[f"{name}={value}"] = {
                    "rewrites": session.rewrites - rewrites, "reasons": [r for c in updates for r in c.reasons],
                    "difference": None if after is None else float(np.abs(after.image - before).max()),
                    "alpha_mean": None if after is None else float(after.image[..., 3].mean()),
                    "seconds": time.perf_counter() - t}
        res["error"] = session.worker.error
    finally:
        if on_update in bpy.app.handlers.depsgraph_update_post:
            bpy.app.handlers.depsgraph_update_post.remove(on_update)
        session.stop()
        scene.render.film_transparent = False
    return {"viewport": res}


def job_deferred(scene, out: Path) -> dict:
    """The viewport's export (``write_stage(deferred=True)``, then ``finish()``) against the plain one:
    the same file, byte for byte, and what each leaves on the calling thread."""
    import importlib

    export = importlib.import_module(f"{ADDON}.export")
    veil_scene(scene)
    depsgraph = bpy.context.evaluated_depsgraph_get()
    res = {}
    for deferred in (False, True):
        path = out / f"deferred_{deferred}.usdc"
        t = time.perf_counter()
        summary = export.write_stage(depsgraph, str(path), deferred=deferred)
        res[f"calling_thread_{deferred}"] = time.perf_counter() - t
        size = path.stat().st_size if path.is_file() else 0
        if summary.finish is not None:
            summary.finish()
        res[f"complete_before_finish_{deferred}"] = size == path.stat().st_size  # Sdf makes an empty file at once
        res[f"finish_{deferred}"] = summary.finish is not None
    res["same_bytes"] = (out / "deferred_False.usdc").read_bytes() == (out / "deferred_True.usdc").read_bytes()
    return {"deferred": res}


def job_followups(out: Path, zip_path: str) -> dict:
    install(zip_path)
    scene = bpy.context.scene
    res: dict = {"timings": {}}
    for name, part in (("motion", lambda: job_motion(scene, out)), ("veil", lambda: job_veil(scene, out)),
                       ("viewport", lambda: job_viewport(scene)), ("deferred", lambda: job_deferred(scene, out))):
        t = time.perf_counter()
        res.update({name: part()} if name == "motion" else part())
        res["timings"][name] = time.perf_counter() - t
    return res


JOBS = {"followups": job_followups}

if __name__ == "__main__":
    jobs.main(JOBS)
