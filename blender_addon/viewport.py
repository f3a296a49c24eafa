"""The Rendered viewport: what changed, a worker that refines frames off the UI thread, and drawing.

Blender calls ``view_update`` on the UI thread when the depsgraph changed and ``view_draw`` when
the 3D view must be drawn. ``view_update`` sorts the depsgraph's updates (:func:`classify`):

* a mesh object whose transform alone changed (``is_updated_transform`` without
  ``is_updated_geometry``) is moved in the loaded Mitsuba scene: its vertices are re-placed from the
  positions it was loaded with, and no mesh is written again;
* anything else (geometry, materials, lights, the world, objects added or removed) writes the
  scene again: :mod:`.export` reads the depsgraph on the UI thread (as Blender requires) and leaves
  the meshes' USD authoring and the save to the worker (``write_stage(deferred=True)``).

The :class:`Worker` thread loads the written scene and renders progressively: a quarter-size frame
of one sample first, then half size, then full size, then more samples averaged in, until the
target; any change restarts it at the coarse level. ``view_draw`` draws the newest frame with the
``gpu`` module and asks for another redraw while the worker is refining. Only the worker touches
Mitsuba, and it never touches ``bpy``.
"""

from __future__ import annotations

import math
import os
import shutil
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from . import pipeline

# (fraction of the viewport's size, samples) of the first levels; then full size, one sample more a level.
COARSE_LEVELS = ((0.25, 1), (0.5, 1))
PASS_MB = 16.0  # the viewport integrator's memory budget: about 37 000 samples a pass


@dataclass
class Changes:
    """What a depsgraph update asks of the viewport."""

    rewrite: bool = False  # write and load the scene again
    moved: dict = field(default_factory=dict)  # Blender object name -> its new world matrix (4x4, units)
    reasons: list = field(default_factory=list)  # why the scene is written again (object or data names)

    def merge(self, other: Changes) -> None:
        self.rewrite |= other.rewrite
        self.moved.update(other.moved)
        self.reasons += other.reasons


def classify(updates, mesh_types=frozenset({"MESH"})) -> Changes:
    """Sort ``depsgraph.updates`` into mesh objects moved (transform only) and the rest, which needs
    the scene written again. Cameras ask for nothing (the view is the 3D view's, which follows the
    camera in camera view), nor do the scene and view layer themselves (selection, frame settings):
    their objects arrive as updates of their own."""
    import bpy

    changes = Changes()
    for u in updates:
        block = u.id
        if isinstance(block, bpy.types.Object):
            original = block.original if block.original is not None else block
            if block.type == "CAMERA":
                continue
            if block.type in mesh_types and u.is_updated_transform and not (u.is_updated_geometry
                                                                             or u.is_updated_shading):
                changes.moved[original.name_full] = matrix_array(block.matrix_world)
            elif u.is_updated_geometry or u.is_updated_transform or u.is_updated_shading:
                changes.rewrite = True
                changes.reasons.append(f"object '{original.name_full}'")
        elif isinstance(block, (bpy.types.Scene, bpy.types.ViewLayer, bpy.types.Camera)):
            continue
        elif isinstance(block, bpy.types.ID):  # mesh data, materials, lights, the world, collections
            changes.rewrite = True
            changes.reasons.append(f"{type(block).__name__.lower()} '{block.name_full}'")
    return changes


def matrix_array(m) -> np.ndarray:
    """A Blender ``Matrix`` (4x4) as a numpy array, rows as Blender prints them."""
    return np.array([[float(m[r][c]) for c in range(4)] for r in range(4)])


@dataclass
class View:
    """The 3D view: Blender's view and window (projection) matrices and the region's size."""

    view_matrix: np.ndarray
    window_matrix: np.ndarray
    size: tuple[int, int]

    def sensor_dict(self, size: tuple[int, int], meters_per_unit: float) -> dict:
        """A Mitsuba sensor of this view at ``size`` (perspective, or orthographic)."""
        import mitsuba as mi

        cam_to_world = np.linalg.inv(self.view_matrix)
        cam_to_world[:3, 3] *= meters_per_unit
        # Blender's camera looks down -Z with X right; Mitsuba's looks down +Z with X left.
        to_world = cam_to_world @ np.diag([-1.0, 1.0, -1.0, 1.0])
        wm = self.window_matrix
        film = {"type": "hdrfilm", "width": int(size[0]), "height": int(size[1]), "pixel_format": "rgba",
                "rfilter": {"type": "box"}, "sample_border": False}
        sampler = {"type": "independent", "sample_count": 1}
        if abs(wm[3][3] - 1.0) < 1e-9:  # orthographic: the view spans 2 / wm[i][i] units
            scale = np.diag([meters_per_unit / wm[0][0], meters_per_unit / wm[1][1], 1.0, 1.0])
            return {"type": "orthographic", "to_world": mi.ScalarTransform4f(to_world @ scale), "film": film,
                    "sampler": sampler}
        fov = math.degrees(2.0 * math.atan(1.0 / wm[0][0]))
        return {"type": "perspective", "fov": fov, "fov_axis": "x", "to_world": mi.ScalarTransform4f(to_world),
                "film": film, "sampler": sampler}


@dataclass
class Frame:
    """One viewport frame: linear RGBA, top row first, and how far refinement got."""

    image: np.ndarray
    level: int
    samples: int
    seconds: float  # since the change that started this refinement


class Worker:
    """Loads written scenes and refines frames on its own thread. Every method but the thread's
    own is called from the UI thread and only hands work over (under the lock)."""

    def __init__(self, variant: str, integrator: dict, target_samples: int):
        self.variant, self.target = variant, max(1, int(target_samples))
        # The viewport's integrator: the render's settings with the sampler's random samples, so
        # that every level adds new ones.
        # Small passes, so that a change stops the frame in progress within one pass.
        budget = min(float(integrator.get("memory_budget", PASS_MB)), PASS_MB)
        self.integrator = {**integrator, "type": "whitted", "aa": "sampler", "aovs": "", "memory_budget": budget}
        self.frame: Frame | None = None
        self.error: str | None = None
        self.loads = 0  # scenes loaded (each one written by a rewrite)
        self.moves_applied = 0  # meshes moved without a rewrite
        self.frames: list[tuple[int, tuple[int, int], int, float]] = []  # (level, size, samples, seconds)
        self._lock = threading.Condition()
        self._usd: tuple | None = None  # (file, matrices, metres per unit) to load
        self._moves: dict = {}
        self._view: View | None = None
        self._generation = 0  # bumped by every change: the refinement in progress restarts
        self._shown = -1  # the generation of self.frame
        self._started = time.perf_counter()
        self._stop = False
        self._scene = self._render_integrator = self._params = None
        self._mpu = 1.0
        self._meshes: dict = {}  # Blender object name -> [(shape id, positions, normals, matrix loaded)]
        self._thread = threading.Thread(target=self._run, name="whitted-viewport", daemon=True)
        self._thread.start()

    # -- handing work over (UI thread) -----------------------------------------------------------

    def load(self, usd_path: str, matrices: dict, meters_per_unit: float, finish=None) -> None:
        """Load this written scene (the worker deletes its folder afterwards); ``matrices``: each
        Blender object's world matrix as written; ``finish()``, when given, completes the file first
        (on the worker thread: it needs no ``bpy``)."""
        with self._lock:
            if self._usd is not None:  # never loaded: superseded by this one
                shutil.rmtree(os.path.dirname(self._usd[0]), ignore_errors=True)
            self._usd, self._moves = (usd_path, matrices, meters_per_unit, finish), {}
            self._changed()

    def move(self, moved: dict) -> None:
        """Objects moved: {Blender object name: new world matrix}."""
        with self._lock:
            self._moves.update(moved)
            self._changed()

    def set_view(self, view: View) -> None:
        with self._lock:
            old = self._view
            if old is not None and old.size == view.size and np.array_equal(old.view_matrix, view.view_matrix) \
                    and np.array_equal(old.window_matrix, view.window_matrix):
                return
            self._view = View(np.array(view.view_matrix), np.array(view.window_matrix), tuple(view.size))  # a copy
            self._changed()

    def refining(self) -> bool:
        """True while frames are still to come (draw again soon)."""
        with self._lock:
            f = self.frame
            return self.error is None and (f is None or self._shown != self._generation or f.samples < self.target)

    def wait(self, timeout: float, samples: int = 0) -> Frame | None:
        """Wait until a frame of the current generation with at least ``samples`` samples (0: any)
        exists, at most ``timeout`` seconds (for scripts and the tests)."""
        end = time.perf_counter() + timeout
        with self._lock:
            while self.error is None and not (self._shown == self._generation and self.frame.samples >= samples):
                left = end - time.perf_counter()
                if left <= 0:
                    return None
                self._lock.wait(left)
            return self.frame

    def stop(self) -> None:
        with self._lock:
            self._stop = True
            self._lock.notify_all()
        self._thread.join(timeout=10.0)

    def _changed(self) -> None:
        self._generation += 1
        self._started = time.perf_counter()
        self._lock.notify_all()

    # -- the worker thread -----------------------------------------------------------------------

    def _run(self) -> None:
        try:
            self._loop()
        except Exception as e:  # shown in the viewport instead of the image
            with self._lock:
                self.error = pipeline_message(e)
                self._lock.notify_all()

    def _ready(self, samples: int) -> bool:
        return (self._scene is not None or self._usd is not None) and self._view is not None and samples < self.target

    def _loop(self) -> None:
        generation, level, samples, total = -1, 0, 0, None
        while True:
            with self._lock:
                while not self._stop and generation == self._generation and not self._ready(samples):
                    self._lock.wait()
                if self._stop:
                    return
                if generation != self._generation:
                    generation, level, samples, total = self._generation, 0, 0, None
                usd, moves, view, started = self._usd, self._moves, self._view, self._started
                self._usd, self._moves = None, {}
            if usd is not None:
                self._load(*usd)
            if moves:
                self._apply_moves(moves)
            if self._scene is None or view is None:
                continue
            scale, spp = COARSE_LEVELS[level] if level < len(COARSE_LEVELS) else (1.0, 1)
            size = (max(1, round(view.size[0] * scale)), max(1, round(view.size[1] * scale)))
            image = self._render(view, size, level, lambda _, g=generation: g != self._generation)
            if image is None:
                continue  # stopped by a change: start again at the coarse level
            if level >= len(COARSE_LEVELS):
                total = image if total is None else total + image
                samples += spp
                image = total / samples
            with self._lock:
                if generation == self._generation:  # else a change arrived meanwhile: the frame is stale
                    self.frame = Frame(image, level, samples, time.perf_counter() - started)
                    self._shown = generation
                    self.frames.append((level, size, samples, self.frame.seconds))
                    self._lock.notify_all()
            level += 1

    def _load(self, usd: str, written: dict, meters_per_unit: float, finish=None) -> None:
        import mitsuba as mi

        import whitted_plugin

        whitted_plugin.set_variant(self.variant)
        from whitted_plugin import usd as reader

        try:
            if finish is not None:
                finish()
            spec = reader.read(usd)
            names = pipeline.blender_objects(usd, spec)
            # The stage's per-ray visibility and holdouts go on the integrator (shape ids), as in a render.
            scene = reader.scene_dict(spec, integrator=self.integrator)
            integrator = scene.pop("integrator")
            self._scene = mi.load_dict(scene, parallel=False)
        finally:
            shutil.rmtree(os.path.dirname(usd), ignore_errors=True)
        self._render_integrator = mi.load_dict(integrator)
        self._params = mi.traverse(self._scene)
        self._mpu = meters_per_unit
        self._meshes = {}
        for shape in self._scene.shapes():
            name, key = names.get(shape.id()), f"{shape.id()}.vertex_positions"
            if name is None or name not in written or key not in self._params:
                continue
            n_key = f"{shape.id()}.vertex_normals"
            normals = np.array(self._params[n_key]) if n_key in self._params else np.zeros(0)
            self._meshes.setdefault(name, []).append(
                (shape.id(), np.array(self._params[key], dtype=np.float64).reshape(-1, 3),
                 normals.astype(np.float64).reshape(-1, 3) if normals.size else None, written[name]))
        self.loads += 1

    def _apply_moves(self, moves: dict) -> None:
        """Re-place the vertices (and normals) of moved objects from their loaded positions."""
        import mitsuba as mi

        to_m = np.diag([self._mpu, self._mpu, self._mpu, 1.0])
        for name, matrix in moves.items():
            for shape_id, positions, normals, loaded in self._meshes.get(name, ()):
                delta = to_m @ np.asarray(matrix) @ np.linalg.inv(loaded) @ np.linalg.inv(to_m)
                p = positions @ delta[:3, :3].T + delta[:3, 3]
                self._params[f"{shape_id}.vertex_positions"] = mi.Float(p.astype(np.float32).ravel())
                if normals is not None:
                    n = normals @ np.linalg.inv(delta[:3, :3])  # the inverse transpose, applied to rows
                    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
                    self._params[f"{shape_id}.vertex_normals"] = mi.Float(n.astype(np.float32).ravel())
                self.moves_applied += 1
        self._params.update()

    def _render(self, view: View, size: tuple[int, int], seed: int, stale) -> np.ndarray | None:
        """One sample per pixel at ``size``; None when ``stale()`` turned true during it."""
        import mitsuba as mi

        from whitted_plugin import RenderCancelled

        sensor = mi.load_dict(view.sensor_dict(size, self._mpu))
        try:
            image = self._render_integrator.render(self._scene, sensor, seed=seed, spp=1, progress=stale)
        except RenderCancelled:
            return None
        return np.array(image, dtype=np.float32)[..., :4]


class Session:
    """The engine's viewport: what ``view_update`` and ``view_draw`` do (the engine holds one)."""

    def __init__(self):
        self.worker: Worker | None = None
        self.rewrites = 0  # scenes written (the first included)
        self.moved = 0  # transform-only updates handed over without writing
        self.last: Changes | None = None
        self._settings: dict | None = None
        self._held_out: set[str] = set()  # the objects of the collections held out, as last written

    def update(self, depsgraph) -> Changes:
        """``view_update``: write the scene the first time and when more than transforms changed,
        hand transform-only changes over; a change of the Whitted settings starts afresh."""
        from . import backend, export

        settings = depsgraph.scene.whitted
        integrator = export.integrator_settings(settings)
        if depsgraph.scene.render.film_transparent:
            integrator["hide_emitters"] = True  # alpha 0 where the world is seen, as in the final render
        if self.worker is not None and integrator != self._settings:
            self.stop()
        if self.worker is None:
            problem = backend.problem(settings.backend)
            if problem is not None:
                raise RuntimeError(problem)
            self._settings = dict(integrator)
            self.worker = Worker(backend.variant(settings.backend), integrator, settings.samples)
            changes = Changes(rewrite=True, reasons=["the first update"])
        else:
            changes = classify(depsgraph.updates)
        held_out = _held_out(depsgraph)
        if held_out != self._held_out and not changes.rewrite:
            # View Layer > Holdout on a collection arrives as an update of the scene alone.
            changes.rewrite = True
            changes.reasons.append("a collection's holdout")
        self._held_out = held_out
        if changes.rewrite:
            self.worker.load(*write_scene(depsgraph, export, export.usd_settings(settings)))
            self.rewrites += 1
        elif changes.moved:
            self.worker.move(changes.moved)
            self.moved += 1
        self.last = changes
        return changes

    def draw(self, engine, context) -> None:
        """``view_draw``: follow the 3D view, draw the newest frame, ask for more while refining."""
        if self.worker is None:
            return
        self.worker.set_view(view_of(context))
        if self.worker.error is not None:
            engine.update_stats("", self.worker.error)
            return
        frame = self.worker.frame
        if frame is not None:
            draw(engine, context, frame)
            engine.update_stats("", f"Whitted: {frame.samples or 'coarse'} sample(s), {frame.seconds:.2f} s")
        if self.worker.refining():
            engine.tag_redraw()

    def stop(self) -> None:
        if self.worker is not None:
            self.worker.stop()
            self.worker = None


def _held_out(depsgraph) -> set[str]:
    from .export import visibility

    return visibility.held_out_objects(getattr(depsgraph, "view_layer", None))


def pipeline_message(e: Exception) -> str:
    text = str(e).strip()
    return f"Whitted: {text.splitlines()[-1] if text else type(e).__name__}"


def write_scene(depsgraph, export, integrator: dict) -> tuple[str, dict, float, object]:
    """Write the viewport's scene to a fresh temporary folder (UI thread: it reads the depsgraph);
    returns the file, {Blender object name: world matrix as written}, the metres per unit and the
    ``finish()`` that completes the file (the worker calls it)."""
    path = os.path.join(export.temporary_folder(), export.STAGE_FILE)
    summary = export.write_stage(depsgraph, path, camera_object=depsgraph.scene.camera, integrator=integrator,
                                 deferred=True)
    matrices = {}
    for obj in depsgraph.objects:
        original = obj.original if obj.original is not None else obj
        matrices[original.name_full] = matrix_array(obj.matrix_world)
    return path, matrices, summary.meters_per_unit, summary.finish


def draw(engine, context, frame: Frame) -> None:
    """Draw ``frame`` over the region with Blender's display transform (the ``gpu`` module)."""
    import gpu
    from gpu_extras.presets import draw_texture_2d

    region = context.region
    image = np.ascontiguousarray(frame.image[::-1], dtype=np.float32)  # GPU textures are bottom row first
    h, w = image.shape[:2]
    buffer = gpu.types.Buffer("FLOAT", w * h * 4, image.ravel())
    texture = gpu.types.GPUTexture((w, h), format="RGBA16F", data=buffer)
    gpu.state.blend_set("ALPHA_PREMULT")
    engine.bind_display_space_shader(context.scene)
    draw_texture_2d(texture, (0, 0), region.width, region.height)
    engine.unbind_display_space_shader()
    gpu.state.blend_set("NONE")


def view_of(context) -> View:
    """The 3D view of ``context`` (its region's matrices and size)."""
    rv3d, region = context.region_data, context.region
    return View(matrix_array(rv3d.view_matrix), matrix_array(rv3d.window_matrix), (region.width, region.height))


def camera_view(depsgraph, camera, size: tuple[int, int]) -> View:
    """The view through ``camera`` at ``size`` (what a viewport in camera view shows, less the
    passepartout): for scripts and the tests, which have no 3D view."""
    view = matrix_array(camera.matrix_world.inverted())
    window = matrix_array(camera.calc_matrix_camera(depsgraph, x=size[0], y=size[1]))
    return View(view, window, size)
