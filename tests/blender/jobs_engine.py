"""The engine's own Blender job: panels, passes, Film > Transparent, reports and the viewport.

    python jobs_engine.py engine OUT_DIR ZIP

Run in a subprocess as ``jobs.py`` is (its helpers are reused); writes ``OUT_DIR/engine.json`` and
the EXR files the tests read back. Everything at 48x36.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import bpy

sys.path.insert(0, str(Path(__file__).parent))
import jobs
from jobs import ADDON, SIZE, add_camera, add_light, clear_scene, install, principled, render

PLANE = 2.0  # the planes' half size (the two together cover -2..2 by -2..2)
CAMERA_HEIGHT = 5.0
LENS = 40.0
MIST = (1.0, 10.0, "QUADRATIC")
INDEX = {"left": 3, "right": 7}
DIFFUSE = (0.2, 0.5, 0.8)
EMISSION = ((1.0, 0.5, 0.25), 2.0)


def addon(name: str):
    import importlib

    return importlib.import_module(f"{ADDON}.{name}")


# -- panels ------------------------------------------------------------------------------------

def panels() -> dict:
    ui = addon("ui")
    every = ui._all_panels()
    for_render = sorted(p.__name__ for p in every if "BLENDER_RENDER" in getattr(p, "COMPAT_ENGINES", ()))
    for_whitted = sorted(p.__name__ for p in every if "WHITTED" in getattr(p, "COMPAT_ENGINES", ()))
    lights = sorted(p.__name__ for p in every if "WHITTED" in getattr(p, "COMPAT_ENGINES", ())
                    and getattr(p, "bl_label", "") == "Light" and getattr(p, "bl_context", "") == "data"
                    and getattr(p, "bl_space_type", "") == "PROPERTIES")
    return {"blender_render": for_render, "whitted": for_whitted, "light_panels": lights,
            "spot_parent": bpy.types.DATA_PT_spot.bl_parent_id,
            "own": sorted(p.__name__ for p in every if p.__name__.startswith("WHITTED_"))}


def panels_after_disable() -> dict:
    import addon_utils

    addon_utils.disable(ADDON, default_set=True)
    every = {c for c in _walk(bpy.types.Panel)}
    left = sorted(p.__name__ for p in every if "WHITTED" in getattr(p, "COMPAT_ENGINES", ()))
    addon_utils.enable(ADDON, default_set=True)
    again = sorted(p.__name__ for p in _walk(bpy.types.Panel) if "WHITTED" in getattr(p, "COMPAT_ENGINES", ()))
    return {"left_after_disable": left, "whitted_after_enable": again}


def _walk(cls):
    for sub in cls.__subclasses__():
        yield sub
        yield from _walk(sub)


# -- the passes scene --------------------------------------------------------------------------

def plane(scene, name: str, x0: float, x1: float, material, pass_index: int):
    """A plane from x0 to x1 by -PLANE..PLANE at z = 0, its UV ((x + PLANE) / 2 PLANE, (y + PLANE) / 2 PLANE)."""
    verts = [(x0, -PLANE, 0.0), (x1, -PLANE, 0.0), (x1, PLANE, 0.0), (x0, PLANE, 0.0)]
    me = bpy.data.meshes.new(name)
    me.from_pydata(verts, [], [(0, 1, 2, 3)])
    uv = me.uv_layers.new(name="UVMap")
    for loop in me.loops:
        x, y, _ = verts[loop.vertex_index]
        uv.data[loop.index].uv = ((x + PLANE) / (2 * PLANE), (y + PLANE) / (2 * PLANE))
    me.materials.append(material)
    obj = bpy.data.objects.new(name, me)
    obj.pass_index = pass_index
    scene.collection.objects.link(obj)
    return obj


def emission_material(name: str):
    mat = bpy.data.materials.new(name)
    if mat.node_tree is None:
        mat.use_nodes = True
    nodes = mat.node_tree.nodes
    nodes.remove(nodes["Principled BSDF"])
    node = nodes.new("ShaderNodeEmission")
    node.inputs["Color"].default_value = (*EMISSION[0], 1.0)
    node.inputs["Strength"].default_value = EMISSION[1]
    mat.node_tree.links.new(node.outputs[0], nodes["Material Output"].inputs["Surface"])
    return mat


def passes_scene(scene) -> None:
    """Two planes side by side seen straight down: the left diffuse (pass index 3), the right
    emitting (pass index 7); one ray through each pixel's centre."""
    clear_scene(scene)
    jobs.comparable_settings(scene)
    plane(scene, "left", -PLANE, 0.0, principled("left_mat", DIFFUSE), INDEX["left"])
    plane(scene, "right", 0.0, PLANE, emission_material("right_mat"), INDEX["right"])
    add_camera(scene, (0, 0, CAMERA_HEIGHT), (0, 0, 0), lens=LENS)
    add_light(scene, "SUN", (0, 0, 5), energy=2.0, angle=0.0)
    mist = scene.world.mist_settings
    mist.start, mist.depth, mist.falloff = MIST
    vl = scene.view_layers[0]
    for switch in ("use_pass_z", "use_pass_mist", "use_pass_position", "use_pass_normal", "use_pass_uv",
                   "use_pass_object_index", "use_pass_diffuse_color", "use_pass_emit"):
        setattr(vl, switch, True)
    scene.whitted.antialiasing = "NONE"


def job_passes(scene, out: Path) -> dict:
    passes_scene(scene)
    seconds = render(scene, "WHITTED", str(out / "passes.exr"))
    last = dict(addon("engine").LAST_RENDER)
    cam = scene.camera.data
    return {"passes": {"seconds": seconds, "error": last.get("error"), "sensor_width": cam.sensor_width,
                       "lens": cam.lens, "height": CAMERA_HEIGHT, "half": PLANE, "mist": MIST, "index": INDEX,
                       "diffuse": DIFFUSE, "emission": [c * EMISSION[1] for c in EMISSION[0]]}}


def job_reports(scene, out: Path) -> dict:
    """The passes scene with depth of field, motion blur and passes the engine does not produce
    switched on, and whatever the export and the reader note."""
    passes_scene(scene)
    cam = scene.camera
    vl = scene.view_layers[0]
    cam.data.dof.use_dof = scene.render.use_motion_blur = True
    cam.data.dof.focus_distance, cam.data.dof.aperture_fstop = 5.0, 2.8
    vl.use_pass_ambient_occlusion = vl.use_pass_cryptomatte_object = True
    toon = bpy.data.materials.new("toon_mat")  # a shader the export approximates (and notes)
    if toon.node_tree is None:
        toon.use_nodes = True
    nodes = toon.node_tree.nodes
    node = nodes.new("ShaderNodeBsdfToon")
    toon.node_tree.links.new(node.outputs[0], nodes["Material Output"].inputs["Surface"])
    plane(scene, "toon", -1.0, -0.5, toon, 0).location.z = 0.1
    try:
        render(scene, "WHITTED", str(out / "reports.exr"))
    finally:
        cam.data.dof.use_dof = scene.render.use_motion_blur = False
        vl.use_pass_ambient_occlusion = vl.use_pass_cryptomatte_object = False
    last = addon("engine").LAST_RENDER
    return {"reports": {"reported": last.get("reported"), "export_warnings": last.get("warnings"),
                        "camera": cam.name, "view_layer": vl.name, "sensor": last.get("sensor"),
                        "material": toon.name}}


# -- Film > Transparent against Cycles ---------------------------------------------------------

def job_transparent(scene, out: Path) -> dict:
    """The studio scene under a lit world (strength 1), Film > Transparent on, with both engines."""
    jobs.SCENES["point"](scene)
    jobs.comparable_settings(scene, samples=16)
    scene.world.node_tree.nodes["Background"].inputs["Strength"].default_value = 1.0
    scene.render.film_transparent = True
    res = {}
    try:
        for engine, tag in (("WHITTED", "whitted"), ("CYCLES", "cycles")):
            res[tag] = render(scene, engine, str(out / f"transparent_{tag}.exr"))
    finally:
        scene.render.film_transparent = False
    return {"transparent": {"seconds": res}}


# -- the viewport ------------------------------------------------------------------------------

def job_viewport(scene) -> dict:
    """The viewport's core driven with the real depsgraph: first frame, progressive refinement, a
    transform-only update (no rewrite), a geometry update (a rewrite). Headless there is no 3D view
    and no GPU context: the view is the scene camera's and nothing is drawn."""
    vp = addon("viewport")
    passes_scene(scene)
    scene.whitted.samples = 4
    depsgraph = bpy.context.evaluated_depsgraph_get()
    session = vp.Session()
    res: dict = {}
    updates: list = []

    def on_update(_scene, dg):
        updates.append(session.update(dg))

    try:
        t0 = time.perf_counter()
        session.update(depsgraph)
        view = vp.camera_view(depsgraph, scene.camera, SIZE)
        session.worker.set_view(view)
        first = session.worker.wait(120.0)
        res["cold_first_frame_seconds"] = time.perf_counter() - t0
        res["first_frame"] = {"level": first.level, "shape": list(first.image.shape)}
        done = session.worker.wait(60.0, samples=4)
        res["refined_seconds"] = time.perf_counter() - t0
        # A view change on the loaded scene: the time to its first (coarse) frame.
        moved_view = vp.View(view.view_matrix.copy(), view.window_matrix, view.size)
        moved_view.view_matrix[0, 3] += 0.01
        t1 = time.perf_counter()
        session.worker.set_view(moved_view)
        session.worker.wait(30.0)
        res["warm_first_frame_seconds"] = time.perf_counter() - t1
        # A viewport-sized view (640x360): the time to its coarse frame; then back to 48x36.
        big = vp.camera_view(depsgraph, scene.camera, (640, 360))
        t2 = time.perf_counter()
        session.worker.set_view(big)
        coarse = session.worker.wait(30.0)
        res["viewport_size_first_frame"] = {"seconds": time.perf_counter() - t2, "shape": list(coarse.image.shape)}
        big.view_matrix[0, 3] += 0.01  # the same size again, the view moved: kernels for it exist now
        t2 = time.perf_counter()
        session.worker.set_view(big)
        session.worker.wait(30.0)
        res["viewport_size_first_frame"]["again_seconds"] = time.perf_counter() - t2
        res["error"] = session.worker.error
        n = len(session.worker.frames)
        session.worker.set_view(view)
        session.worker.wait(60.0, samples=4)
        res["frames"] = [list(map(_plain, f)) for f in session.worker.frames[:n - 1]]
        bpy.app.handlers.depsgraph_update_post.append(on_update)
        # Transform only: the right plane moves 0.5 to the left, over the left one.
        rewrites = session.rewrites
        bpy.data.objects["right"].location.x -= 0.5
        bpy.context.view_layer.update()
        moved = session.worker.wait(60.0, samples=4)
        res["transform"] = {"updates": [_changes(c) for c in updates], "rewrites": session.rewrites - rewrites,
                            "moves_applied": session.worker.moves_applied, "loads": session.worker.loads}
        # The same scene written afresh: the moved frame must be that picture.
        fresh = vp.Session()
        try:
            fresh.update(bpy.context.evaluated_depsgraph_get())
            fresh.worker.set_view(view)
            ref = fresh.worker.wait(120.0, samples=4)
            diff = abs(moved.image - ref.image)
            res["transform"]["max_difference"] = float(diff.max())
            res["transform"]["mean"] = float(ref.image[..., :3].mean())
        finally:
            fresh.stop()
        # Geometry: a vertex of the left plane moves up.
        updates.clear()
        rewrites = session.rewrites
        bpy.data.objects["left"].data.vertices[0].co.z += 0.5
        bpy.data.objects["left"].data.update()
        bpy.context.view_layer.update()
        res["geometry"] = {"updates": [_changes(c) for c in updates], "rewrites": session.rewrites - rewrites}
        res["done_samples"] = done.samples
    finally:
        if on_update in bpy.app.handlers.depsgraph_update_post:
            bpy.app.handlers.depsgraph_update_post.remove(on_update)
        session.stop()
    res["gpu"] = _gpu_available()
    return {"viewport": res}


def _changes(c) -> dict:
    return {"rewrite": c.rewrite, "moved": sorted(c.moved), "reasons": c.reasons}


def _plain(v):
    return list(v) if isinstance(v, tuple) else v


def _gpu_available() -> str:
    """Whether the gpu module can make a texture here (headless bpy: no GPU context)."""
    try:
        import gpu

        gpu.types.GPUTexture((4, 4), format="RGBA16F")
        return "ok"
    except Exception as e:
        return f"{type(e).__name__}: {e}"


def job_engine(out: Path, zip_path: str) -> dict:
    t0 = time.perf_counter()
    install(zip_path)
    res: dict = {"install_seconds": time.perf_counter() - t0, "panels": panels()}
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = SIZE
    timings = {}
    for name, job in (("passes", lambda: job_passes(scene, out)), ("transparent", lambda: job_transparent(scene, out)),
                      ("reports", lambda: job_reports(scene, out)), ("viewport", lambda: job_viewport(scene))):
        t = time.perf_counter()
        res.update(job())
        timings[name] = time.perf_counter() - t
    res["panels"].update(panels_after_disable())
    res["timings"] = timings
    res["total_seconds"] = time.perf_counter() - t0
    return res


if __name__ == "__main__":
    jobs.main({"engine": job_engine})
