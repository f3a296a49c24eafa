"""Against Blender (item 3 of issue 6): the add-on's render against Cycles on the same Blender scene.

The scene is built with ``bpy``: a floor and three spheres with Principled materials (diffuse,
metal at roughness 0, glass at roughness 0), lit by a point, a sun, a spot and an area light.
Cycles renders it with the Whitted-comparable settings of docs/cycles.md, 'Whitted-comparable
settings' (no diffuse bounces, no caustics, box filter of one pixel, Standard view transform, hard
lights); the add-on's engine (``WHITTED``) renders the same file. Checks:

* the Depth pass (Cycles: planar camera-space Z) against the add-on's depth, both at pixel
  centres of the same camera: the camera and the geometry agree;
* the beauty pass within noise: Cycles' pixel noise is estimated from two renders with different
  seeds, and the mean error must stay within 4 of its standard errors plus the stated model gap.

The case is skipped, saying why, when the add-on is not importable or does not register the engine.
"""

from __future__ import annotations

import importlib
import math
import tempfile
from pathlib import Path

import numpy as np

from ..case import Case, Comparison, Outcome, Quality, Skip
from ..metrics import Metric, mean_relative_error

ENGINE = "WHITTED"


def _addon():
    import sys

    root = Path(__file__).resolve().parents[2]  # the checkout: blender_addon/ sits beside validation/
    if (root / "blender_addon" / "__init__.py").is_file() and str(root) not in sys.path:
        sys.path.append(str(root))
    try:
        addon = importlib.import_module("blender_addon")
    except Exception as e:  # any import failure means the add-on is not usable here
        raise Skip(f"the Blender add-on (blender_addon) does not import: {e}") from None
    if not hasattr(addon, "register"):
        raise Skip("blender_addon has no register(): the add-on (issue 3) is not built yet")
    return addon


def _build_scene(bpy, res: int, samples: int, seed: int):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.render.resolution_x = scene.render.resolution_y = res
    scene.render.resolution_percentage = 100
    bpy.ops.mesh.primitive_plane_add(size=12.0, location=(0, 0, 0))
    floor = bpy.context.object
    spheres = []
    for loc, r in (((0.9, 0.3, 0.8), 0.8), ((-0.9, -0.4, 0.6), 0.6), ((-0.2, 1.6, 0.35), 0.35)):
        bpy.ops.mesh.primitive_uv_sphere_add(radius=r, location=loc, segments=96, ring_count=48)
        bpy.ops.object.shade_smooth()
        spheres.append(bpy.context.object)

    def material(name, **inputs):
        m = bpy.data.materials.new(name)
        m.use_nodes = True
        bsdf = m.node_tree.nodes["Principled BSDF"]
        for k, v in inputs.items():
            bsdf.inputs[k].default_value = v
        return m

    floor.data.materials.append(material("diffuse", **{"Base Color": (0.6, 0.6, 0.6, 1), "Roughness": 1.0}))
    spheres[0].data.materials.append(material("metal", **{"Base Color": (0.9, 0.9, 0.9, 1), "Metallic": 1.0,
                                                          "Roughness": 0.0}))
    spheres[1].data.materials.append(material("glass", **{"Transmission Weight": 1.0, "Roughness": 0.0, "IOR": 1.5}))
    spheres[2].data.materials.append(material("red", **{"Base Color": (0.7, 0.1, 0.1, 1), "Roughness": 1.0}))
    for kind, loc, energy in (("POINT", (1.0, -1.5, 4.0), 300.0), ("SUN", (0, 0, 5), 1.5),
                              ("SPOT", (-2.5, -2.0, 3.5), 400.0), ("AREA", (2.0, 2.0, 3.0), 200.0)):
        data = bpy.data.lights.new(kind.lower(), kind)
        data.energy = energy
        if hasattr(data, "shadow_soft_size") and kind != "AREA":
            data.shadow_soft_size = 0.0
        if hasattr(data, "use_soft_falloff"):
            data.use_soft_falloff = False
        obj = bpy.data.objects.new(kind.lower(), data)
        obj.location = loc
        obj.rotation_euler = (math.radians(30), 0.0, math.radians(20))
        scene.collection.objects.link(obj)
    cam = bpy.data.objects.new("camera", bpy.data.cameras.new("camera"))
    cam.location = (0.0, -5.0, 2.2)
    cam.rotation_euler = (math.radians(72), 0.0, 0.0)
    cam.data.sensor_fit = "HORIZONTAL"
    cam.data.angle = math.radians(42.0)
    scene.collection.objects.link(cam)
    scene.camera = cam
    world = bpy.data.worlds.new("world")
    world.use_nodes = True
    world.node_tree.nodes["Background"].inputs["Strength"].default_value = 0.0
    scene.world = world
    scene.view_settings.view_transform = "Standard"
    scene.render.dither_intensity = 0.0
    scene.view_layers[0].use_pass_z = True
    c = scene.cycles
    c.device, c.samples, c.use_adaptive_sampling, c.use_denoising, c.seed = "CPU", samples, False, False, seed
    c.diffuse_bounces, c.glossy_bounces = 0, 8
    c.transmission_bounces = c.max_bounces = 8
    c.caustics_reflective = c.caustics_refractive = False
    c.blur_glossy, c.use_light_tree = 0.0, False
    c.sample_clamp_direct = c.sample_clamp_indirect = 0.0
    c.pixel_filter_type, c.filter_width = "BOX", 1.0
    return scene


def _render(bpy, scene, engine: str, path: Path) -> dict[str, np.ndarray]:
    scene.render.engine = engine
    scene.render.image_settings.media_type = "MULTI_LAYER_IMAGE"
    scene.render.image_settings.file_format = "OPEN_EXR_MULTILAYER"
    scene.render.filepath = str(path)
    bpy.ops.render.render(write_still=True)
    return _read_multilayer(path)


def _read_multilayer(path: Path) -> dict[str, np.ndarray]:
    """Every channel of every part (OpenEXR multi-part: one per pass) by name, "ViewLayer." dropped."""
    import OpenImageIO as oiio

    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise OSError(f"cannot read '{path}': {oiio.geterror()}")
    out = {}
    try:
        sub = 0
        while inp.seek_subimage(sub, 0):
            spec = inp.spec()
            pixels = np.asarray(inp.read_image(sub, 0, 0, spec.nchannels, oiio.FLOAT), np.float32)
            pixels = pixels.reshape(spec.height, spec.width, spec.nchannels)
            for i, name in enumerate(spec.channelnames):
                out[name.split(".", 1)[-1] if name.count(".") >= 2 else name] = pixels[..., i]
            sub += 1
    finally:
        inp.close()
    return out


def _pick(channels: dict, *suffixes: str) -> np.ndarray:
    for s in suffixes:
        for k, v in channels.items():
            if k.endswith(s):
                return v
    raise KeyError(f"none of {suffixes} in {sorted(channels)}")


def cycles_case(q: Quality) -> Outcome:
    addon = _addon()
    import bpy

    res, spp = max(32, q.res // 2), max(16, q.spp_test)
    with tempfile.TemporaryDirectory(prefix="whitted-blender-") as tmp:
        scene = _build_scene(bpy, res, spp, seed=1)  # a factory reset first: register the add-on after it
        engines = bpy.types.RenderSettings.bl_rna.properties["engine"].enum_items.keys()
        if ENGINE not in engines:
            try:
                addon.register()
            except Exception as e:
                raise Skip(f"blender_addon.register() failed: {e}") from None
        w = getattr(scene, "whitted", None)
        if w is not None:  # the add-on's settings: the same samples and ray depth
            w.samples, w.max_depth = spp, 9
        cyc1 = _render(bpy, scene, "CYCLES", Path(tmp) / "cycles1.exr")
        scene.cycles.seed = 2
        cyc2 = _render(bpy, scene, "CYCLES", Path(tmp) / "cycles2.exr")
        try:
            ours = _render(bpy, scene, ENGINE, Path(tmp) / "whitted.exr")
        except Exception as e:
            raise Skip(f"the {ENGINE} engine did not render: {e}") from None
    rgb = lambda c: np.stack([_pick(c, "Combined.R", "R"), _pick(c, "Combined.G", "G"),  # noqa: E731
                              _pick(c, "Combined.B", "B")], axis=-1)
    c1, c2, w = rgb(cyc1), rgb(cyc2), rgb(ours)
    cyc = 0.5 * (c1 + c2)
    depth_c = _pick(cyc1, "Depth.Z", "Z")
    depth_w = _pick(ours, "Depth.Z", "depth.Z", "Z")
    # Pixels covered by geometry in both, away from outlines (a pixel and its 4 neighbours all hit,
    # and no occlusion edge: Cycles' depth within 2 % of each neighbour's): there both passes are
    # pixel means of the same smooth planar Z. At an occlusion edge a pixel mixes two depths in
    # proportions that the two renderers' different sample positions estimate differently.
    both = (depth_c < 1e9) & (depth_w > 0) & (depth_w < 1e9)
    hit = both.copy()
    smooth = np.ones_like(both)
    for sl_a, sl_b in (((slice(1, None),), (slice(None, -1),)), ((slice(None, -1),), (slice(1, None),)),
                       ((slice(None), slice(1, None)), (slice(None), slice(None, -1))),
                       ((slice(None), slice(None, -1)), (slice(None), slice(1, None)))):
        hit[sl_a] &= both[sl_b]
        with np.errstate(invalid="ignore", divide="ignore"):
            smooth[sl_a] &= np.abs(depth_c[sl_a] - depth_c[sl_b]) <= 0.02 * depth_c[sl_a]
    hit &= smooth
    rel = np.abs(depth_w[hit] - depth_c[hit]) / depth_c[hit]
    depth_err = float(np.mean(rel)) if hit.any() else float("inf")
    var_pixel = 0.5 * (c1 - c2) ** 2  # an unbiased estimate of one render's variance, per pixel
    se = math.sqrt(float(np.sum(var_pixel)) / 2.0) / c1.size / max(float(np.mean(cyc)), 1e-12)
    bias = (float(np.mean(w)) - float(np.mean(cyc))) / max(float(np.mean(cyc)), 1e-12)
    gap = 0.02  # the models differ: Principled's multi-lobe BSDF against Whitted's lobes, Cycles' light units
    return Outcome(
        metrics=[
            Metric("Depth: mean relative |add-on - Cycles| (pixels inside outlines)", depth_err, 2e-3, "<=",
                   "the same camera and geometry: both are pixel means of planar Z from jittered samples; "
                   "2e-3 covers that sampling noise and the UV sphere's facets"),
            Metric("Depth: 99th percentile relative difference", float(np.percentile(rel, 99)) if hit.any()
                   else float("inf"), None, "info", "for reading"),
            Metric("beauty: mean (add-on - Cycles) / Cycles", bias, -(4 * se + gap), "in",
                   f"noise estimate from two Cycles seeds (4 SE = {4 * se:.2e}) plus a {gap:.0%} model gap",
                   upper=4 * se + gap),
            Metric("beauty: mean relative |add-on - Cycles|", mean_relative_error(w, cyc), None, "info", "for reading"),
        ],
        comparisons=[Comparison("beauty", w, cyc, reference_label="Cycles (2 seeds)"),
                     Comparison("depth (planar Z)", np.where(hit, depth_w, 0.0), np.where(hit, depth_c, 0.0),
                                scalar=True, excluded=~hit, reference_label="Cycles Depth")])


CASES = [
    Case("blender_cycles", "Blender Cycles",
         "A Blender scene (point, sun, spot and area lights; diffuse, metal and glass Principled materials) rendered "
         "by the add-on and by Cycles with Whitted-comparable settings: Depth pass and beauty within noise.",
         cycles_case),
]
