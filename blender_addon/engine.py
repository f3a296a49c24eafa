"""The render engine: a thin bridge from Blender to the exporter and the Mitsuba pipeline.

``render(depsgraph)`` writes the evaluated depsgraph to a USD file (:mod:`.export`), loads and
renders it with ``whitted_plugin`` (:mod:`.pipeline`) and hands Blender its passes. It reads only
the depsgraph and the engine's own state: in the interface a final render runs off the main thread,
where touching ``bpy.context`` or calling operators crashes Blender (BlendLuxCore issue 221).
"""

import os
import shutil
import tempfile
import time
import traceback

import bpy
import numpy as np

from . import backend, export, pipeline, schema

# What the last render did, for the tests and for anyone scripting Blender.
LAST_RENDER: dict = {}


class WhittedEngineBase:
    """The engine's behaviour, apart from its registration (a registered RenderEngine cannot be
    subclassed again; the tests build an engine whose test_break plays the user's Escape)."""

    def __init__(self, *args, **kwargs):
        # Blender may make several engines per render: keep this cheap.
        super().__init__(*args, **kwargs)

    def update_render_passes(self, scene=None, renderlayer=None):
        self.register_pass(scene, renderlayer, "Combined", 4, "RGBA", "COLOR")
        if renderlayer.use_pass_z:
            self.register_pass(scene, renderlayer, "Depth", 1, "Z", "VALUE")
        if renderlayer.use_pass_normal:
            self.register_pass(scene, renderlayer, "Normal", 3, "XYZ", "VECTOR")

    def render(self, depsgraph):
        LAST_RENDER.clear()
        try:
            self._render(depsgraph)
        except pipeline.Cancelled as e:  # Escape before any image was finished: nothing to show
            LAST_RENDER.update(cancelled=True, passes=e.done, passes_total=e.total, primary=e.primary)
            # A blank result: Blender (5.0, headless) crashes saving a render that never had one.
            result = self.begin_result(0, 0, int(self.resolution_x), int(self.resolution_y),
                                       layer=depsgraph.view_layer.name)
            self.end_result(result)
        except Exception as e:  # a failed render must reach the user, not only the console
            if not isinstance(e, schema.settings().SettingError):  # a setting's own message says it all
                traceback.print_exc()
            LAST_RENDER["error"] = message = f"Whitted: {_one_line(e)}"
            self.report({"ERROR"}, message)

    def _render(self, depsgraph):
        scene = depsgraph.scene
        settings = scene.whitted
        problem = backend.problem(settings.backend)
        if problem is not None:
            raise RuntimeError(problem)
        size = (int(self.resolution_x), int(self.resolution_y))
        crop = None if self.is_preview else export.border_window(scene.render, size)
        camera = self.camera_override or scene.camera
        if camera is None:
            raise RuntimeError("the scene has no camera: add one and make it the scene camera")
        folder = tempfile.mkdtemp(prefix="whitted-")
        try:
            path = os.path.join(folder, "scene.usda")
            self.update_stats("", "Writing USD")
            start = time.perf_counter()
            summary = export.write_stage(depsgraph, path, resolution=size, camera_object=camera,
                                         is_preview=self.is_preview,
                                         integrator=export.usd_settings(settings, self.is_preview))
            LAST_RENDER["export_seconds"] = time.perf_counter() - start
            warnings = LAST_RENDER["warnings"] = list(summary.warnings)
            stats = f"{summary.meshes} meshes, {summary.instances} instances, {summary.lights} lights"
            self.update_stats(stats, "Loading scene")
            opts = render_options(scene, settings, size, crop, summary, camera, self.is_preview)
            scene_mi, spp = pipeline.load(path, opts, backend.variant(settings.backend), warnings)
            if warnings and not self.is_preview:
                self.report({"WARNING"}, f"Whitted: {len(warnings)} warning(s); the first: {warnings[0]}")
            LAST_RENDER["load_seconds"] = time.perf_counter() - start

            def progress(fraction, text):
                self.progress_fraction = fraction
                self.update_progress(fraction)
                self.update_stats(stats, text)

            self.progress_fraction = 0.0
            frame = pipeline.render(scene_mi, spp, opts, progress, self.escape_pressed)
        finally:
            shutil.rmtree(folder, ignore_errors=True)
        self._write_result(depsgraph, frame, crop or (0, 0, *size))
        LAST_RENDER.update(passes=frame.passes, calls=frame.calls, samples=frame.samples, rays=frame.rays,
                           refined=frame.refined, aa=opts.integrator["aa"], render_seconds=frame.seconds,
                           cancelled=frame.cancelled,
                           seconds=time.perf_counter() - start)
        self.update_stats(stats, f"Done: {frame.rays} rays in {frame.seconds:.2f} s")

    def escape_pressed(self) -> bool:
        """Blender's test_break. (A Python subclass cannot override an RNA function such as
        test_break, so the tests, which cannot press Escape headless, override this.)"""
        return self.test_break()

    def _write_result(self, depsgraph, frame, window):
        _, _, w, h = window
        result = self.begin_result(0, 0, w, h, layer=depsgraph.view_layer.name)
        try:
            layer = result.layers[0]
            layer.passes["Combined"].rect = _rect(frame.combined)
            depth = layer.passes.get("Depth")
            if depth is not None:
                depth.rect = _rect(frame.depth[..., None])
            normal = layer.passes.get("Normal")
            if normal is not None:
                normal.rect = _rect(frame.normal)
        except Exception:
            self.end_result(result, cancel=True)
            raise
        self.end_result(result)


class WhittedRenderEngine(WhittedEngineBase, bpy.types.RenderEngine):
    bl_idname = "WHITTED"
    bl_label = "Whitted"
    bl_use_preview = True
    bl_use_shading_nodes_custom = False  # let artists edit Principled BSDF trees
    bl_use_postprocess = True


def render_options(scene, settings, size, crop, summary, camera, is_preview) -> pipeline.RenderOptions:
    """The pipeline's options from the scene's Whitted settings (smaller and faster for previews)."""
    integrator = {**export.integrator_settings(settings, is_preview), "aovs": "depth,normal"}
    rot = camera.matrix_world.to_3x3().normalized()
    return pipeline.RenderOptions(
        resolution=size, crop=crop,
        samples=settings.preview_samples if is_preview else settings.samples,
        antialiasing="STRATIFIED" if is_preview else settings.antialiasing,
        seed=settings.seed, integrator=integrator,
        transparent=bool(scene.render.film_transparent) or is_preview,
        meters_per_unit=summary.meters_per_unit,
        camera_rotation=[[float(rot[r][c]) for c in range(3)] for r in range(3)])


def _rect(image: np.ndarray) -> np.ndarray:
    """Blender's pass layout: (w * h, channels), bottom row first."""
    h, w, c = image.shape
    return np.ascontiguousarray(image[::-1].reshape(h * w, c), dtype=np.float32)


def _one_line(e: Exception) -> str:
    text = str(e).strip()
    return text.splitlines()[-1] if text else type(e).__name__


def register():
    bpy.utils.register_class(WhittedRenderEngine)


def unregister():
    bpy.utils.unregister_class(WhittedRenderEngine)
