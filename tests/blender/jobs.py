"""Work done inside Blender (the PyPI ``bpy`` module) for the tests, in a subprocess of its own.

    python jobs.py JOB OUT_DIR ZIP

Each job installs the built extension zip into the user folder that ``BLENDER_USER_RESOURCES``
names, does its work and writes ``OUT_DIR/JOB.json`` (and images, USD files) for the tests to check.
Blender keeps global state (the loaded file, registered classes, a Mitsuba variant in the add-on),
so it runs apart from the pytest process; headless, the render result has no pixels, so every
render is written with ``write_still=True`` and read back by the tests with OpenImageIO.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import sys
import time
import traceback
from pathlib import Path

import bpy

ADDON = "bl_ext.user_default.whitted_render"
SIZE = (48, 36)
CYCLES_SAMPLES = {"default": 64, "area": 256, "glass": 256, "mirror": 128}


def install(zip_path: str) -> None:
    result = bpy.ops.extensions.package_install_files(filepath=zip_path, repo="user_default",
                                                      enable_on_install=True)
    assert result == {"FINISHED"}, result
    assert ADDON in bpy.context.preferences.addons, "the extension did not enable"


def engine_module():
    import importlib

    return importlib.import_module(f"{ADDON}.engine")


# -- scenes ------------------------------------------------------------------------------------

def clear_scene(scene) -> None:
    for obj in list(scene.objects):
        bpy.data.objects.remove(obj, do_unlink=True)
    for block in (bpy.data.meshes, bpy.data.lights, bpy.data.cameras):
        for item in list(block):
            if item.users == 0:
                block.remove(item)


def principled(name, colour=(0.8, 0.8, 0.8), metallic=0.0, roughness=0.5, transmission=0.0, ior=1.5,
               specular=0.0):
    mat = bpy.data.materials.new(name)
    if mat.node_tree is None:
        mat.use_nodes = True
    bsdf = mat.node_tree.nodes["Principled BSDF"]
    bsdf.inputs["Base Color"].default_value = (*colour, 1.0)
    bsdf.inputs["Metallic"].default_value = metallic
    bsdf.inputs["Roughness"].default_value = roughness
    bsdf.inputs["Transmission Weight"].default_value = transmission
    bsdf.inputs["IOR"].default_value = ior
    bsdf.inputs["Specular IOR Level"].default_value = specular
    return mat


def add_mesh(scene, name, mesh, location=(0, 0, 0), material=None, smooth=False, scale=(1, 1, 1)):
    obj = bpy.data.objects.new(name, mesh)
    obj.location, obj.scale = location, scale
    if material is not None:
        obj.data.materials.append(material)
    if smooth:
        obj.data.polygons.foreach_set("use_smooth", [True] * len(obj.data.polygons))
    scene.collection.objects.link(obj)
    return obj


def make_mesh(kind: str, name: str):
    import bmesh

    bm = bmesh.new()
    if kind == "plane":
        bmesh.ops.create_grid(bm, x_segments=1, y_segments=1, size=5.0)
    elif kind == "sphere":
        bmesh.ops.create_uvsphere(bm, u_segments=48, v_segments=24, radius=1.0)
    elif kind == "cube":
        bmesh.ops.create_cube(bm, size=1.0)
    me = bpy.data.meshes.new(name)
    bm.to_mesh(me)
    bm.free()
    return me


def add_camera(scene, location, rotation_deg, lens=40.0):
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    cam.location = location
    cam.rotation_euler = [math.radians(a) for a in rotation_deg]
    cam.data.lens = lens
    scene.collection.objects.link(cam)
    scene.camera = cam
    return cam


def add_light(scene, kind, location, rotation_deg=(0, 0, 0), energy=1000.0, **props):
    data = bpy.data.lights.new(f"{kind}_light", kind)
    data.energy = energy
    for k, v in props.items():
        setattr(data, k, v)
    if kind in ("POINT", "SPOT"):
        data.shadow_soft_size = 0.0
        data.use_soft_falloff = False
    obj = bpy.data.objects.new(f"{kind}_light", data)
    obj.location = location
    obj.rotation_euler = [math.radians(a) for a in rotation_deg]
    scene.collection.objects.link(obj)
    return obj


def studio(scene, sphere_material, light):
    """A floor, a sphere, a cube behind it and one light, seen from above at an angle."""
    clear_scene(scene)
    floor = principled("floor", (0.8, 0.8, 0.8))
    add_mesh(scene, "floor", make_mesh("plane", "floor"), material=floor)
    add_mesh(scene, "ball", make_mesh("sphere", "ball"), (0, 0, 1), sphere_material, smooth=True)
    add_mesh(scene, "box", make_mesh("cube", "box"), (1.2, 1.8, 0.5), principled("red", (0.8, 0.1, 0.1)))
    add_mesh(scene, "box2", make_mesh("cube", "box2"), (-1.5, 1.5, 0.5), principled("blue", (0.1, 0.2, 0.8)))
    add_camera(scene, (0, -6.5, 4.0), (62, 0, 0))
    light(scene)


SCENES = {
    "point": lambda sc: studio(sc, principled("grey", (0.5, 0.5, 0.5)),
                               lambda s: add_light(s, "POINT", (2, -2, 4), energy=1000.0)),
    "spot": lambda sc: studio(sc, principled("grey", (0.5, 0.5, 0.5)),
                              lambda s: add_light(s, "SPOT", (0, 0, 5), energy=2000.0,
                                                  spot_size=math.radians(70), spot_blend=0.0)),
    "area": lambda sc: studio(sc, principled("grey", (0.5, 0.5, 0.5)),
                              lambda s: add_light(s, "AREA", (0.5, -0.5, 4), energy=400.0, size=1.0)),
    "sun": lambda sc: studio(sc, principled("grey", (0.5, 0.5, 0.5)),
                             lambda s: add_light(s, "SUN", (0, 0, 5), (30, 20, 0), energy=3.0, angle=0.0)),
    "mirror": lambda sc: studio(sc, principled("mirror", (0.9, 0.9, 0.9), metallic=1.0, roughness=0.0),
                                lambda s: add_light(s, "POINT", (2, -2, 4), energy=1000.0)),
    "glass": lambda sc: studio(sc, principled("glass", (1.0, 1.0, 1.0), roughness=0.0, transmission=1.0,
                                              ior=1.5, specular=0.5),
                               lambda s: add_light(s, "POINT", (2, -2, 4), energy=1000.0)),
}


# -- rendering ---------------------------------------------------------------------------------

def comparable_settings(scene, max_depth=8, samples=64):
    """Cycles restricted to what a Whitted tracer computes, and the same for Whitted (docs/cycles.md,
    'Whitted-comparable settings')."""
    scene.render.resolution_x, scene.render.resolution_y = SIZE
    scene.render.resolution_percentage = 100
    scene.render.film_transparent = False
    scene.render.threads_mode = "FIXED"
    scene.render.threads = 2
    scene.view_settings.view_transform = "Standard"
    scene.render.dither_intensity = 0.0
    vl = scene.view_layers[0]
    vl.use_pass_z = vl.use_pass_normal = True
    c = scene.cycles
    c.device = "CPU"
    c.samples = samples
    c.use_adaptive_sampling = False
    c.use_denoising = False
    c.seed = 1
    c.diffuse_bounces = 0
    c.glossy_bounces = c.transmission_bounces = c.max_bounces = max_depth - 1
    c.transparent_max_bounces = max_depth - 1
    c.caustics_reflective = c.caustics_refractive = False
    c.blur_glossy = 0.0
    c.use_light_tree = False
    c.sample_clamp_direct = c.sample_clamp_indirect = 0.0
    c.pixel_filter_type = "BOX"
    c.filter_width = 1.0
    if scene.world is None:
        scene.world = bpy.data.worlds.new("World")
    if scene.world.node_tree is None:
        scene.world.use_nodes = True
    scene.world.node_tree.nodes["Background"].inputs["Strength"].default_value = 0.0
    for obj in scene.objects:
        if obj.type == "LIGHT" and obj.data.type in ("POINT", "SPOT"):
            obj.data.shadow_soft_size = 0.0
            obj.data.use_soft_falloff = False
    w = scene.whitted
    w.max_depth, w.samples, w.antialiasing, w.area_samples = max_depth, 4, "STRATIFIED", 16


def render(scene, engine: str, path: str) -> float:
    scene.render.engine = engine
    s = scene.render.image_settings
    s.media_type = "MULTI_LAYER_IMAGE"
    s.file_format = "OPEN_EXR_MULTILAYER"
    s.color_depth = "32"
    scene.render.filepath = path
    start = time.perf_counter()
    bpy.ops.render.render(write_still=True)
    return time.perf_counter() - start


# -- jobs --------------------------------------------------------------------------------------

def job_main(out: Path, zip_path: str) -> dict:
    """Install, render the default scene and the comparison scenes with both engines, export."""
    t0 = time.perf_counter()
    install(zip_path)
    import whitted_plugin

    res: dict = {"install_seconds": time.perf_counter() - t0, "whitted_plugin": whitted_plugin.__file__,
                 "renders": {}}
    scene = bpy.context.scene
    # The default scene, as it comes (soft point light and all), with both passes.
    comparable_settings(scene, samples=CYCLES_SAMPLES["default"])
    for case in ["default", *SCENES]:
        if case != "default":
            SCENES[case](scene)
            comparable_settings(scene, samples=CYCLES_SAMPLES.get(case, 64))
        times = {}
        for engine, tag in (("WHITTED", "whitted"), ("CYCLES", "cycles")):
            times[tag] = render(scene, engine, str(out / f"{case}_{tag}.exr"))
        # A second Whitted render: warm (kernels compiled), the time a user sees after the first.
        times["whitted_warm"] = render(scene, "WHITTED", str(out / f"{case}_whitted.exr"))
        res["renders"][case] = {"seconds": times, "last": dict(engine_module().LAST_RENDER)}
    res.update(export_and_compare(scene, out))
    res.update(border_renders(scene, out))
    res.update(aa_modes(scene, out))
    res.update(cancel(scene, out))
    res.update(old_file(out))
    res.update(lifecycle())
    return res


def export_and_compare(scene, out: Path) -> dict:
    """The export operator's file, and the same scene through Blender's own USD exporter."""
    SCENES["point"](scene)
    comparable_settings(scene)
    cam = scene.camera
    cam.data.shift_x, cam.data.shift_y = 0.05, -0.03
    bpy.ops.whitted.export_usd(filepath=str(out / "exported.usda"))
    render(scene, "WHITTED", str(out / "exported_engine.exr"))
    bpy.ops.wm.usd_export(filepath=str(out / "blender_persp.usda"), export_materials=False,
                          export_lights=False, selected_objects_only=False)
    bpy.ops.whitted.export_usd(filepath=str(out / "whitted_persp.usda"))
    # A portrait frame with a vertical sensor fit and another lens.
    scene.render.resolution_x, scene.render.resolution_y = SIZE[1], SIZE[0]
    cam.data.sensor_fit, cam.data.sensor_height, cam.data.lens = "VERTICAL", 30.0, 28.0
    bpy.ops.wm.usd_export(filepath=str(out / "blender_portrait.usda"), export_materials=False,
                          export_lights=False, selected_objects_only=False)
    bpy.ops.whitted.export_usd(filepath=str(out / "whitted_portrait.usda"))
    scene.render.resolution_x, scene.render.resolution_y = SIZE
    SCENES["glass"](scene)
    comparable_settings(scene)
    add_node_materials(scene)
    bpy.ops.whitted.export_usd(filepath=str(out / "materials.usda"))
    # Settings away from their defaults, the ones the reader used to drop or the add-on to miss.
    w = scene.whitted
    w.min_weight, w.memory_budget, w.shadows, w.hide_emitters = 0.0125, 512.5, "transmissive", True
    try:
        bpy.ops.whitted.export_usd(filepath=str(out / "settings.usda"))
    finally:
        for name in ("min_weight", "memory_budget", "shadows", "hide_emitters"):
            w.property_unset(name)  # back to the schema's default
    # A value the schema refuses (Blender's range allows it: the schema's minimum is exclusive).
    w.memory_budget = 0.0
    bad: dict = {}
    try:
        try:
            bpy.ops.whitted.export_usd(filepath=str(out / "bad_settings.usda"))
            bad["export_error"] = None
        except RuntimeError as e:
            bad["export_error"] = str(e)
        with contextlib.suppress(RuntimeError):  # the engine's report; LAST_RENDER has it
            render(scene, "WHITTED", str(out / "bad_settings.exr"))
        bad["render_error"] = engine_module().LAST_RENDER.get("error")
    finally:
        w.property_unset("memory_budget")
    return {"export": {"size": list(SIZE)}, "properties": scene_properties(), "bad_settings": bad}


def scene_properties() -> dict:
    """What ``scene.whitted`` declares: each property's type, default, range, label and tooltip."""
    out = {}
    for prop in bpy.types.Scene.bl_rna.properties["whitted"].fixed_type.properties:
        if prop.identifier in ("rna_type", "name"):  # every PropertyGroup's
            continue
        info = {"type": prop.type, "name": prop.name, "description": prop.description}
        if prop.type in ("INT", "FLOAT"):
            array = getattr(prop, "is_array", False) and prop.array_length > 0
            info.update(default=list(prop.default_array) if array else prop.default, hard_min=prop.hard_min,
                        hard_max=prop.hard_max, soft_max=prop.soft_max, size=prop.array_length,
                        subtype=prop.subtype)
        elif prop.type == "BOOLEAN":
            info["default"] = prop.default
        elif prop.type == "ENUM":
            info.update(default=prop.default, items=[[i.identifier, i.value] for i in prop.enum_items])
        out[prop.identifier] = info
    return out


def add_node_materials(scene):
    """One small cube per shader node the writer reads, and one with the Whitted panel switched on."""
    def node_material(name, node_type, **inputs):
        mat = bpy.data.materials.new(name)
        if mat.node_tree is None:
            mat.use_nodes = True
        nodes = mat.node_tree.nodes
        nodes.remove(nodes["Principled BSDF"])
        node = nodes.new(node_type)
        for key, value in inputs.items():
            node.inputs[key].default_value = value
        mat.node_tree.links.new(node.outputs[0], nodes["Material Output"].inputs["Surface"])
        return mat

    mats = [node_material("m_glass", "ShaderNodeBsdfGlass", Color=(0.9, 1.0, 0.9, 1), IOR=1.33),
            node_material("m_glossy", "ShaderNodeBsdfGlossy", Color=(0.9, 0.6, 0.2, 1), Roughness=0.0),
            node_material("m_diffuse", "ShaderNodeBsdfDiffuse", Color=(0.2, 0.7, 0.3, 1)),
            node_material("m_emission", "ShaderNodeEmission", Color=(1, 0.5, 0.25, 1), Strength=4.0)]
    panel = principled("m_panel", (0.5, 0.5, 0.5))
    panel.whitted.use_override = True
    panel.whitted.reflectivity = (0.3, 0.3, 0.3)
    panel.whitted.transmittance = (0.6, 0.6, 0.6)
    panel.whitted.ior, panel.whitted.exponent = 1.7, 64.0
    for i, mat in enumerate([*mats, panel]):
        add_mesh(scene, f"sample_{i}", make_mesh("cube", f"sample_{i}"), (-2 + i, -2.5, 0.3), mat,
                 scale=(0.3, 0.3, 0.3))


def border_renders(scene, out: Path) -> dict:
    SCENES["point"](scene)
    comparable_settings(scene)
    r = scene.render
    r.resolution_percentage = 50
    r.resolution_x, r.resolution_y = 2 * SIZE[0], 2 * SIZE[1]  # 50 % of this is SIZE
    render(scene, "WHITTED", str(out / "percentage.exr"))
    r.use_border = True
    r.border_min_x, r.border_max_x, r.border_min_y, r.border_max_y = 0.25, 0.75, 0.5, 1.0
    r.use_crop_to_border = True
    render(scene, "WHITTED", str(out / "border_crop.exr"))
    r.use_crop_to_border = False
    render(scene, "WHITTED", str(out / "border_nocrop.exr"))
    r.use_border = False
    r.resolution_percentage = 100
    return {"border": {"min_x": 0.25, "max_x": 0.75, "min_y": 0.5, "max_y": 1.0}}


AA_MODES = ("RANDOM", "STRATIFIED", "GRID", "JITTER", "ADAPTIVE", "NONE")


def aa_modes(scene, out: Path) -> dict:
    """The point scene in every antialiasing mode (16 samples), jitter split into calls too, and
    the adaptive settings exported."""
    SCENES["point"](scene)
    comparable_settings(scene)
    w = scene.whitted
    w.samples, w.jitter_grid, w.aa_threshold, w.aa_max_level = 16, 2, (0.25, 0.2, 0.4), 2
    res = {}
    try:
        for mode in AA_MODES:
            w.antialiasing = mode
            t = render(scene, "WHITTED", str(out / f"aa_{mode}.exr"))
            res[mode] = dict(engine_module().LAST_RENDER, wall=t)
        w.antialiasing = "JITTER"
        w.memory_budget = 3  # 6990 lanes: one 2x2 grid over 48x36 per call
        t = render(scene, "WHITTED", str(out / "aa_JITTER_split.exr"))
        res["JITTER_split"] = dict(engine_module().LAST_RENDER, wall=t)
        w.property_unset("memory_budget")
        w.antialiasing, w.aa_threshold, w.aa_max_level = "ADAPTIVE", (0.1, 0.1, 0.1), 3
        bpy.ops.whitted.export_usd(filepath=str(out / "adaptive.usda"))
        t = render(scene, "WHITTED", str(out / "aa_ADAPTIVE_fine.exr"))
        res["ADAPTIVE_fine"] = dict(engine_module().LAST_RENDER, wall=t)
    finally:
        w.antialiasing, w.samples = "STRATIFIED", 4
        w.property_unset("memory_budget")
        w.aa_threshold, w.aa_max_level = (0.25, 0.2, 0.4), 2
    return {"aa": res}


def cancel(scene, out: Path) -> dict:
    """Escape cannot be pressed headless: an engine whose test_break answers True once a quarter of
    the render is done stands in for a user pressing it then."""
    base = engine_module().WhittedEngineBase

    class EscapeAfterFirstPass(base, bpy.types.RenderEngine):
        bl_idname = "WHITTED_ESCAPE_TEST"
        bl_label = "Whitted (Escape test)"
        def escape_pressed(self):
            return self.progress_fraction >= 0.25 - 1e-6

    bpy.utils.register_class(EscapeAfterFirstPass)
    res = {}
    try:
        SCENES["point"](scene)
        comparable_settings(scene)
        w = scene.whitted
        # Random: 16 samples in calls of 4 (6990 lanes per pass over 48x36): Escape keeps the first.
        # Grid: 3x3 in passes of 9 rows (2 MB: 4660 lanes, 432 a row). Adaptive: 1 MB.
        for mode, samples, budget in (("RANDOM", 16, 3), ("GRID", 9, 2), ("ADAPTIVE", 16, 1)):
            w.samples, w.antialiasing, w.memory_budget = samples, mode, budget
            t = render(scene, "WHITTED", str(out / f"full_{mode}.exr"))
            full = dict(engine_module().LAST_RENDER, wall=t)
            t = render(scene, "WHITTED_ESCAPE_TEST", str(out / f"cancelled_{mode}.exr"))
            res[mode] = {"full": full, "cancelled": dict(engine_module().LAST_RENDER, wall=t)}
    finally:
        bpy.utils.unregister_class(EscapeAfterFirstPass)
        w.antialiasing, w.samples = "STRATIFIED", 4
        w.property_unset("memory_budget")
    return {"cancel": res}


def old_file(out: Path) -> dict:
    """A .blend from before the settings schema: memory_budget stored as an integer."""
    w = bpy.context.scene.whitted
    w["memory_budget"] = 300  # what an IntProperty stored
    path = str(out / "old_settings.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.open_mainfile(filepath=path)
    w = bpy.context.scene.whitted
    return {"old_file": {"memory_budget": w.memory_budget, "stored": type(w.get("memory_budget")).__name__}}


def lifecycle() -> dict:
    import addon_utils

    before = {"engine": "WHITTED" in _engines(),
              "scene_props": hasattr(bpy.types.Scene, "whitted"),
              "material_props": hasattr(bpy.types.Material, "whitted"),
              "lens_panel": "WHITTED" in bpy.types.DATA_PT_lens.COMPAT_ENGINES,
              "export_menu": "whitted.export_usd" in _menu_ops()}
    addon_utils.disable(ADDON, default_set=True)
    after = {"engine": "WHITTED" in _engines(), "scene_props": hasattr(bpy.types.Scene, "whitted"),
             "material_props": hasattr(bpy.types.Material, "whitted"),
             "lens_panel": "WHITTED" in bpy.types.DATA_PT_lens.COMPAT_ENGINES,
             "export_menu": "whitted.export_usd" in _menu_ops()}
    addon_utils.enable(ADDON, default_set=True)
    again = {"engine": "WHITTED" in _engines()}
    return {"lifecycle": {"enabled": before, "disabled": after, "re_enabled": again}}


def _engines() -> set[str]:
    return set(bpy.types.RenderSettings.bl_rna.properties["engine"].enum_items.keys())


def _op_exists(name: str) -> bool:
    return hasattr(bpy.types, name)


def _menu_ops() -> set[str]:
    return {"whitted.export_usd"} if _op_exists("WHITTED_OT_export_usd") else set()


def job_prefs(out: Path, zip_path: str) -> dict:
    """With no usable backend: what the preferences say, and what a render reports."""
    install(zip_path)
    # What registering loaded (the property group is made from whitted_plugin.settings).
    loaded = sorted(m for m in ("mitsuba", "drjit", "whitted_plugin") if m in sys.modules)
    mod = __import__(f"{ADDON}.backend", fromlist=["describe"])
    res = {"loaded_at_install": loaded, "describe": mod.describe(), "problem": mod.problem()}
    scene = bpy.context.scene
    comparable_settings(scene)
    try:
        render(scene, "WHITTED", str(out / "no_backend.exr"))
        res["render_error"] = None
    except RuntimeError as e:
        res["render_error"] = str(e)
    res["file_written"] = (out / "no_backend.exr").exists()
    return res


JOBS = {"main": job_main, "prefs": job_prefs}

def main(table: dict) -> None:
    """``python JOBFILE JOB OUT_DIR ZIP``: run ``table[JOB]`` and write ``OUT_DIR/JOB.json`` (the job's
    result, or its traceback as ``job_error``), whatever job module ``table`` comes from."""
    job, out_dir, zip_file = sys.argv[1], Path(sys.argv[2]), sys.argv[3]
    out_dir.mkdir(parents=True, exist_ok=True)
    try:
        result = table[job](out_dir, zip_file)
    except Exception:
        result = {"job_error": traceback.format_exc()}
    (out_dir / f"{job}.json").write_text(json.dumps(result, indent=1, default=str))
    os._exit(0)  # skip Blender's slow, noisy teardown


if __name__ == "__main__":
    main(JOBS)
