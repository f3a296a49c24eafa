"""The render engine: a thin bridge from Blender to the exporter and the Mitsuba pipeline.

``render(depsgraph)`` writes the evaluated depsgraph to a USD file (:mod:`.export`), loads and
renders it with ``whitted_plugin`` (:mod:`.pipeline`) and hands Blender its passes. It reads only
the depsgraph and the engine's own state: in the interface a final render runs off the main thread,
where touching ``bpy.context`` or calling operators crashes Blender (BlendLuxCore issue 221).
"""

import os
import shutil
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
        for p in pipeline.PASSES:
            if getattr(renderlayer, p.switch, False):
                self.register_pass(scene, renderlayer, p.name, len(p.chan_id), p.chan_id, p.kind)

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
        notes = unproduced_passes(depsgraph.view_layer)
        warnings: list[str] = []
        self.progress_fraction = 0.0  # what escape_pressed may read, from the export on
        folder = export.temporary_folder()
        try:
            path = os.path.join(folder, export.STAGE_FILE)
            self.update_stats("", "Writing USD")
            start = time.perf_counter()
            summary = export.write_stage(depsgraph, path, resolution=size, camera_object=camera,
                                         is_preview=self.is_preview,
                                         integrator=export.usd_settings(settings, self.is_preview),
                                         should_stop=self.escape_pressed, frame_set=self.frame_set)
            LAST_RENDER["export_seconds"] = time.perf_counter() - start
            warnings = LAST_RENDER["warnings"] = list(summary.warnings)
            stats = f"{summary.meshes} meshes, {summary.instances} instances, {summary.lights} lights"
            self.update_stats(stats, "Loading scene")
            opts = render_options(scene, settings, size, crop, summary, camera, self.is_preview,
                                  depsgraph.view_layer)
            shape_objects: dict | None = {} if "Object Index" in opts.passes else None
            with pipeline.captured_notes(notes, path):
                scene_mi, spp = pipeline.load(path, opts, backend.variant(settings.backend), warnings,
                                              shape_objects)
            if shape_objects is not None:
                opts.object_index = object_indices(depsgraph, shape_objects)
            sensor = LAST_RENDER["sensor"] = sensor_facts(scene_mi.sensors()[0])
            notes += unrendered_settings(scene, camera, sensor)
            LAST_RENDER["load_seconds"] = time.perf_counter() - start

            def progress(fraction, text):
                self.progress_fraction = fraction
                self.update_progress(fraction)
                self.update_stats(stats, text)

            self.progress_fraction = 0.0
            with pipeline.captured_notes(notes, path):
                frame = pipeline.render(scene_mi, spp, opts, progress, self.escape_pressed)
            notes += scene_mi.integrator().approximations
        finally:
            shutil.rmtree(folder, ignore_errors=True)
            if not self.is_preview:
                self._report_notes(warnings + notes)
        self._write_result(depsgraph, frame, crop or (0, 0, *size))
        LAST_RENDER.update(passes=frame.passes, calls=frame.calls, samples=frame.samples, rays=frame.rays,
                           refined=frame.refined, aa=opts.integrator["aa"], render_seconds=frame.seconds,
                           cancelled=frame.cancelled,
                           seconds=time.perf_counter() - start)
        self.update_stats(stats, f"Done: {frame.rays} rays in {frame.seconds:.2f} s")

    def _report_notes(self, notes: list[str]) -> None:
        """Each approximation of this render once, in the report area and the Info editor."""
        notes = pipeline.unique_notes(notes)
        LAST_RENDER["reported"] = notes
        for note in notes:
            self.report({"WARNING"}, f"Whitted: {note}")

    # -- the Rendered viewport (viewport.Session does the work) ----------------------------------

    def view_update(self, context, depsgraph):
        try:
            self._viewport_session().update(depsgraph)
        except Exception as e:  # the viewport must keep the UI alive: say it, draw nothing
            traceback.print_exc()
            self.report({"ERROR"}, f"Whitted: {_one_line(e)}")

    def view_draw(self, context, depsgraph):
        self._viewport_session().draw(self, context)

    def _viewport_session(self):
        session = getattr(self, "_viewport", None)
        if session is None:
            from . import viewport

            session = self._viewport = viewport.Session()
        return session

    def __del__(self):
        session = getattr(self, "_viewport", None)
        if session is not None:
            session.stop()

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
            for name, image in frame.extra.items():
                target = layer.passes.get(name)
                if target is not None:
                    target.rect = _rect(image)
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


def render_options(scene, settings, size, crop, summary, camera, is_preview,
                   view_layer=None) -> pipeline.RenderOptions:
    """The pipeline's options from the scene's Whitted settings (smaller and faster for previews)
    and the passes ``view_layer`` asks for. Film > Transparent hides what the camera sees of the
    emitters and the world (the integrator's ``hide_emitters``), so that alpha is 0 there, as in Cycles."""
    passes = tuple(p.name for p in pipeline.PASSES if p.name not in ("Depth", "Normal")
                   and not is_preview and getattr(view_layer, p.switch, False))
    transparent = bool(scene.render.film_transparent) or is_preview
    integrator = {**export.integrator_settings(settings, is_preview), "aovs": pipeline.integrator_aovs(passes)}
    if transparent:
        integrator["hide_emitters"] = True
    rot = camera.matrix_world.to_3x3().normalized()
    m = scene.world.mist_settings if scene.world is not None else None
    mist = (float(m.start), float(m.depth), str(m.falloff)) if m is not None else pipeline.RenderOptions.mist
    return pipeline.RenderOptions(
        resolution=size, crop=crop,
        samples=settings.preview_samples if is_preview else settings.samples,
        antialiasing="STRATIFIED" if is_preview else settings.antialiasing,
        seed=settings.seed, integrator=integrator,
        transparent=transparent,
        meters_per_unit=summary.meters_per_unit,
        camera_rotation=[[float(rot[r][c]) for c in range(3)] for r in range(3)],
        passes=passes,
        mist=mist)


def object_indices(depsgraph, shape_objects: dict[str, str]) -> dict[str, int]:
    """{Mitsuba shape id: the Blender object's pass index} (the Object Index pass)."""
    index = {}
    for obj in depsgraph.objects:
        original = obj.original if obj.original is not None else obj
        index[original.name_full] = index[original.name] = int(original.pass_index)
    return {shape: index.get(name, 0) for shape, name in shape_objects.items()}


def sensor_facts(sensor) -> dict:
    """What the loaded Mitsuba sensor renders of the lens and the shutter."""
    return {"thin_lens": str(sensor).startswith("ThinLensCamera"), "shutter": float(sensor.shutter_open_time())}


def unrendered_settings(scene, camera, sensor: dict) -> list[str]:
    """The lens settings switched on that the loaded scene does not render: depth of field without
    a thin-lens sensor. (Motion blur always renders: the export writes the shutter.)"""
    notes = []
    cam = getattr(camera, "data", None)
    if getattr(cam, "dof", None) is not None and cam.dof.use_dof and not sensor["thin_lens"]:
        notes.append(f"camera '{camera.name}': Depth of Field is not rendered (the image is in focus everywhere)")
    return notes


def unproduced_passes(view_layer) -> list[str]:
    """The passes ``view_layer`` asks for that this engine does not produce, named in one note."""
    names = [name for switch, name in pipeline.NOT_PRODUCED if getattr(view_layer, switch, False)]
    names += [f"AOV '{aov.name}'" for aov in getattr(view_layer, "aovs", ())]
    names += [f"light group '{g.name}'" for g in getattr(view_layer, "lightgroups", ())]
    if not names:
        return []
    return [f"view layer '{view_layer.name}': passes not produced by this engine: {', '.join(names)}"]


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
