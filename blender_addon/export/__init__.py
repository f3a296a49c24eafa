"""The depsgraph-to-USD writer: what the engine renders and what File > Export writes.

It reads only the evaluated depsgraph it is given (never ``bpy.context``, never an operator), so it
is safe in a final render, which Blender runs off the main thread. One translator module per kind
of data, as hdmitsuba's ``usd_mitsuba`` reads them back: :mod:`.mesh`, :mod:`.camera`,
:mod:`.light`, :mod:`.material`, :mod:`.world`; this module walks the depsgraph and drives them.

The stage is Z-up with ``metersPerUnit`` = the scene's unit scale, everything under ``/root``,
materials under ``/root/_materials``. Light intensities follow the UsdLux clarification proposal so
that a Blender light renders as bright as in Cycles (see :mod:`.light`).
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable
from dataclasses import dataclass, field

from pxr import Gf, Sdf, Usd, UsdGeom, UsdRender

from .. import schema
from . import camera, light, material, mesh, motion, points, visibility, world
from .names import NameTable

MESH_TYPES = {"MESH", "CURVE", "CURVES_LEGACY", "SURFACE", "META", "FONT"}
SKIPPED_TYPES = {"VOLUME": "volumes"}
WRITTEN_TYPES = {*MESH_TYPES, "LIGHT", "POINTCLOUD", "CURVES", *SKIPPED_TYPES}  # SKIPPED_TYPES: only noted
OBJECT_NAME = "userProperties:blender:object_name"  # as Blender's own exporter writes it


@dataclass
class Summary:
    """What was written, for update_stats and the export operator's report."""

    path: str = ""
    meshes: int = 0
    instances: int = 0
    lights: int = 0
    materials: int = 0
    camera: str | None = None
    resolution: tuple[int, int] = (0, 0)
    crop: tuple[int, int, int, int] | None = None  # x, y (from the top), width, height in pixels
    meters_per_unit: float = 1.0
    warnings: list[str] = field(default_factory=list)
    finish: Callable[[], None] | None = None  # write_stage(deferred=True): what is left to write


STAGE_FILE = "scene.usdc"  # the engine's stage: binary, 5x smaller and faster to write and read than text


def temporary_folder() -> str:
    """A new folder for the engine's stage inside Blender's temporary folder (``bpy.app.tempdir``,
    which Blender empties on exit); the caller removes it after loading."""
    import bpy

    return tempfile.mkdtemp(prefix="whitted-", dir=bpy.app.tempdir or None)


def render_size(render) -> tuple[int, int]:
    """Blender's render size: resolution times percentage (truncated, as Blender does)."""
    pct = render.resolution_percentage
    return max(1, int(render.resolution_x * pct / 100)), max(1, int(render.resolution_y * pct / 100))


def border_window(render, size: tuple[int, int]) -> tuple[int, int, int, int] | None:
    """The render border as a pixel window (x, y from the top, width, height); None when unused."""
    if not render.use_border:
        return None
    w, h = size
    x0, x1 = int(render.border_min_x * w), int(render.border_max_x * w)
    y0, y1 = int(render.border_min_y * h), int(render.border_max_y * h)  # from the bottom
    if x1 <= x0 or y1 <= y0:
        return None
    return x0, h - y1, x1 - x0, y1 - y0


def write_stage(depsgraph, path: str, *, resolution: tuple[int, int] | None = None,
                camera_object=None, is_preview: bool = False, integrator: dict | None = None,
                should_stop=None, frame_set=None, deferred: bool = False) -> Summary:
    """Write the evaluated scene of ``depsgraph`` to a USD file at ``path`` (binary for a ``.usdc``
    or ``.usd`` path, text for ``.usda``).

    ``resolution`` defaults to the scene's render size; ``camera_object`` to the scene camera;
    ``integrator`` (default: the scene's Whitted settings) goes on the ``UsdRender.Settings``
    prim as ``whitted:*`` attributes, so that ``whitted render FILE`` renders what the engine does.
    ``should_stop()`` (the engine's ``test_break``) is asked between objects: True raises
    :class:`~blender_addon.pipeline.Cancelled` and nothing is saved. ``frame_set(frame, subframe=...)``
    (the engine's ``RenderEngine.frame_set``, or ``Scene.frame_set`` outside a render) turns on
    Blender's motion blur when the scene asks for it: without it the frame is an instant
    (:mod:`.motion`; previews never blur). ``deferred``: only what reads Blender is done here; the
    meshes' USD authoring, the instances and the save are left to ``summary.finish()``, which needs no
    ``bpy`` (the viewport calls it on its worker thread, off the UI thread).
    """
    scene = depsgraph.scene
    if integrator is None and getattr(scene, "whitted", None) is not None:
        integrator = usd_settings(scene.whitted)
    attributes = _integrator_attributes(integrator or {})  # a bad setting fails before anything is written
    camera.check_supported(camera_object or scene.camera)  # an unsupported camera fails before any work
    layer = Sdf.Layer.CreateNew(str(path))
    stage = Usd.Stage.Open(layer)
    pending: list[Callable[[], None]] = []  # the meshes' authoring (see mesh.write)
    summary, instances, lights = _write_scene(depsgraph, stage, resolution=resolution or render_size(scene.render),
                                      camera_object=camera_object or scene.camera, is_preview=is_preview,
                                      should_stop=should_stop, pending=pending)
    window = motion.shutter(scene.render) if frame_set is not None and not is_preview else None
    if window is not None:  # last: evaluating other times replaces the depsgraph's evaluated data
        for author in pending:  # the time samples go on the meshes' points
            author()
        pending.clear()
        camera_name = _name(camera_object or scene.camera) if (camera_object or scene.camera) else None
        motion.write(stage, depsgraph, summary.camera, window, frame_set, summary.warnings, camera_name, lights)
    prim = stage.GetPrimAtPath("/Render/settings")
    for name, vtype, value in attributes:
        prim.CreateAttribute(name, vtype).Set(value)
    keep = [stage]  # the meshes' authoring needs the stage; then it goes
    del stage, prim

    def finish() -> None:
        for author in pending:
            author()
        keep.clear()  # the instances go straight into the layer, with no stage to recompose
        _write_instances(layer, instances)
        layer.Save()

    summary.path = str(path)
    if deferred:
        summary.finish = finish
    else:
        finish()
    return summary


def _write_scene(depsgraph, stage: Usd.Stage, *, resolution, camera_object, is_preview=False,
                 should_stop=None, pending: list | None = None) -> tuple[Summary, list[tuple], dict[str, str]]:
    """Write the evaluated scene into ``stage`` (see :func:`write_stage`), all but the instances,
    which it returns for :func:`_write_instances`, with the lights written as themselves ({object
    name: Xform path}, for :mod:`.motion`). The summary's ``warnings`` are the export's
    notes, one per object or material and kind of approximation."""
    scene = depsgraph.scene
    mpu = float(scene.unit_settings.scale_length) or 1.0
    summary = Summary(resolution=tuple(resolution), meters_per_unit=mpu)
    summary.crop = None if is_preview else border_window(scene.render, resolution)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, mpu)
    root = UsdGeom.Xform.Define(stage, "/root")
    stage.SetDefaultPrim(root.GetPrim())
    stage.SetMetadata("comment", "Written by the Whitted render add-on for Blender")
    names = NameTable()
    materials = material.MaterialWriter(stage, "/root/_materials", names)
    writer = _ObjectWriter(stage, depsgraph, names, materials, summary, mpu, pending)

    # Blender hands out temporary objects for instances, valid only while the iterator is on them:
    # so count first (which geometry is drawn more than once becomes an instanced prototype), then
    # write during a second iteration.
    for inst in depsgraph.object_instances:
        obj = inst.object
        if obj.type in MESH_TYPES and _visible(inst, obj, summary.warnings):
            key = mesh.geometry_key(obj)
            writer.uses[key] = writer.uses.get(key, 0) + 1
    for inst in depsgraph.object_instances:
        if should_stop is not None and should_stop():
            from ..pipeline import Cancelled

            raise Cancelled()
        writer.write(inst)

    if camera_object is not None:
        cam_eval = camera_object.evaluated_get(depsgraph)
        summary.camera = camera.write(stage, names.unique("/root/_camera"), cam_eval, scene.render, resolution, mpu)
    else:
        summary.warnings.append("the scene has no camera")
    world.write(stage, "/root/world", scene.world, summary.warnings)
    summary.materials = materials.count
    summary.warnings = list(dict.fromkeys(summary.warnings + materials.notes))  # each note once
    _write_render_settings(stage, summary)
    return summary, writer.instances, writer.lights


def _write_instances(layer: Sdf.Layer, instances: list[tuple]) -> None:
    """The instances (path, prototype, matrix, object name, visibility flags), written straight into ``layer`` in
    one change block, with no stage open on it: through the Usd API every new instanceable prim
    recomposes the stage's instancing (10,000 instances: 79 s of CPU; so: 1 s)."""
    with Sdf.ChangeBlock():
        for path, proto, matrix, name, flags in instances:
            prim = Sdf.CreatePrimInLayer(layer, path)
            prim.specifier, prim.typeName, prim.instanceable = Sdf.SpecifierDef, "Xform", True
            prim.referenceList.Prepend(Sdf.Reference(primPath=proto))
            Sdf.AttributeSpec(prim, "xformOp:transform", Sdf.ValueTypeNames.Matrix4d).default = matrix
            Sdf.AttributeSpec(prim, "xformOpOrder", Sdf.ValueTypeNames.TokenArray,
                              Sdf.VariabilityUniform).default = ["xformOp:transform"]
            Sdf.AttributeSpec(prim, OBJECT_NAME, Sdf.ValueTypeNames.String).default = name
            visibility.author_spec(prim, flags)


class _ObjectWriter:
    """Writes one depsgraph instance at a time: a light, a mesh, or an instance of a prototype
    (geometry drawn more than once: an Xform holding the mesh, under the ``/root/_prototypes``
    class, referenced by instanceable Xforms that carry each copy's transform)."""

    PROTOTYPES = "/root/_prototypes"

    def __init__(self, stage, depsgraph, names, materials, summary: Summary, mpu: float, pending: list | None = None):
        self.stage, self.depsgraph, self.names, self.pending = stage, depsgraph, names, pending
        self.materials, self.summary = materials, summary
        self.light_scale = mpu * mpu  # Cycles' light falloff is in scene units; USD's in metres
        self.uses: dict[tuple, int] = {}
        self.written: dict[tuple, Sdf.Path | None] = {}
        self.instances: list[tuple] = []  # (path, prototype, matrix, object name, flags): see _write_instances
        self.lights: dict[str, str] = {}  # {object name: Xform path} of the lights drawn as themselves
        self.held_out = visibility.held_out_objects(getattr(depsgraph, "view_layer", None))

    def write(self, inst) -> None:
        obj, summary = inst.object, self.summary
        if obj.type not in WRITTEN_TYPES or not _visible(inst, obj, summary.warnings):
            return
        if obj.type in SKIPPED_TYPES:
            summary.warnings.append(f"object '{_name(obj)}': {SKIPPED_TYPES[obj.type]} are not rendered; skipped")
            return
        matrix = inst.matrix_world
        base = self.names.unique(f"/root/{self.names.clean(obj.name)}")
        if obj.type == "LIGHT":
            if light.write(self.stage, base, obj, matrix, self.light_scale, summary.warnings):
                summary.lights += 1
                if not inst.is_instance:
                    self.lights.setdefault(_name(obj), base)
            return
        flags = visibility.attributes(obj, _name(obj), self.held_out, summary.warnings)
        if obj.type in ("POINTCLOUD", "CURVES"):
            xf = UsdGeom.Xform.Define(self.stage, base)
            _set_matrix(xf, matrix)
            visibility.author(xf.GetPrim(), flags)
            if obj.type == "POINTCLOUD":
                summary.meshes += points.write(self.stage, f"{base}/points", obj, self.materials)
                return
            summary.meshes += points.write_curves(self.stage, f"{base}/curves", obj, self.materials, summary.warnings)
            shape = getattr(getattr(self.depsgraph.scene, "cycles_curves", None), "shape", "THICK")
            if shape != "THICK":
                summary.warnings.append(f"object '{_name(obj)}': hair curves render as round tubes (Cycles' 3D "
                                        f"curves), not as {shape.lower()}")
            return
        _note_particles(obj, summary.warnings)
        key = mesh.geometry_key(obj)
        if self.uses.get(key, 0) > 1:
            proto = self._prototype(key, obj)
            if proto is not None:
                self.instances.append((base, proto, camera.gf_matrix(matrix), _name(obj), flags))
                summary.instances += 1
            return
        xf = UsdGeom.Xform.Define(self.stage, base)
        _set_matrix(xf, matrix)
        if mesh.write(self.stage, f"{base}/mesh", obj, self.depsgraph, self.materials, summary.warnings, self.pending):
            summary.meshes += 1
        xf.GetPrim().CreateAttribute(OBJECT_NAME, Sdf.ValueTypeNames.String).Set(_name(obj))
        visibility.author(xf.GetPrim(), flags)

    def _prototype(self, key: tuple, obj) -> Sdf.Path | None:
        """The prototype of ``key`` (written on first use): an Xform holding the mesh, so that the
        instance's own Xform type does not override the Mesh's; None when it has no faces."""
        if key not in self.written:
            if not self.stage.GetPrimAtPath(self.PROTOTYPES):
                self.stage.CreateClassPrim(self.PROTOTYPES)
            path = self.names.unique(f"{self.PROTOTYPES}/{self.names.clean(_name(obj))}")
            UsdGeom.Xform.Define(self.stage, path)
            ok = mesh.write(self.stage, f"{path}/mesh", obj, self.depsgraph, self.materials, self.summary.warnings,
                            self.pending)
            if not ok:
                self.stage.RemovePrim(path)
            self.written[key] = Sdf.Path(path) if ok else None
            self.summary.meshes += bool(ok)
        return self.written[key]


def integrator_values(settings, is_preview: bool = False) -> dict:
    """The integrator's settings for the scene's Whitted settings (``scene.whitted``), checked and
    coerced by ``whitted_plugin.settings`` (``{name: value}``, a colour as a 3-tuple): every setting
    that has a Blender property, and ``aa``/``aa_grid`` from the antialiasing mode. Previews use
    stratified sampling and a shallower tree. A bad value raises ``SettingError``, naming the setting."""
    plan = _aa_plan(settings, is_preview)
    values = {s.name: _value(getattr(settings, s.name)) for s in schema.blender_settings()}
    if is_preview:
        values["max_depth"] = min(values["max_depth"], 4)
        values["area_samples"] = min(values["area_samples"], 4)
    values.update(aa=plan.aa, aa_grid=plan.grid)
    config = schema.settings().make_config(values, where="scene.whitted")
    return {name: getattr(config, name) for name in values}


def integrator_settings(settings, is_preview: bool = False) -> dict:
    """The ``whitted`` integrator dictionary (Mitsuba's form) of :func:`integrator_values`."""
    return {"type": "whitted", **schema.settings().to_mitsuba(integrator_values(settings, is_preview))}


def usd_settings(settings, is_preview: bool = False) -> dict:
    """What goes on ``/Render/settings`` as ``whitted:*``: :func:`integrator_values` and the spp
    (the sampler's count: sampler, samples; jitter, grids), so that ``whitted render FILE`` renders
    what the engine does."""
    return {**integrator_values(settings, is_preview), "spp": _aa_plan(settings, is_preview).spp}


def _aa_plan(settings, is_preview: bool):
    from ..pipeline import aa_plan

    mode = "STRATIFIED" if is_preview else settings.antialiasing
    return aa_plan(mode, settings.preview_samples if is_preview else settings.samples, settings.jitter_grid)


def _value(v):
    """A Blender property's value as plain Python (a colour's bpy_prop_array as a tuple)."""
    return tuple(v) if hasattr(v, "__len__") and not isinstance(v, str) else v


def _integrator_attributes(integrator: dict) -> list[tuple[str, Sdf.ValueTypeName, object]]:
    """The ``whitted:NAME`` attributes (name, type, value) of the settings in ``integrator``, typed
    and checked by ``whitted_plugin.settings``, and ``whitted:spp``."""
    settings = schema.settings()
    values = {k: v for k, v in integrator.items() if k not in ("type", "spp")}
    config = settings.make_config(values, where="whitted:* settings")
    out = []
    for name in values:
        setting = settings.BY_NAME[name]
        if not setting.usd:
            continue
        value = settings.to_usd(setting, getattr(config, name))
        if setting.kind == "rgb":
            value = Gf.Vec3f(*value)
        out.append((setting.usd_name, getattr(Sdf.ValueTypeNames, settings.usd_type(setting)), value))
    if "spp" in integrator:
        out.append(("whitted:spp", Sdf.ValueTypeNames.Int, int(integrator["spp"])))
    return out


def _name(obj) -> str:
    """The Blender object's unique name (``name_full``: library objects carry their library's)."""
    original = obj.original if obj.original is not None else obj
    return original.name_full


def _visible(inst, obj, warnings: list[str]) -> bool:
    """The view layer's visibility has been applied by the depsgraph; honour the object's render switch.
    (Its ray visibility and holdout are written as attributes: :mod:`.visibility`.)"""
    original = obj.original if obj.original is not None else obj
    return not getattr(original, "hide_render", False) and bool(inst.show_self)


def _note_particles(obj, warnings: list[str]) -> None:
    for ps in getattr(obj, "particle_systems", ()):
        if ps.settings.type == "HAIR" and ps.settings.render_type == "PATH":
            warnings.append(f"object '{_name(obj)}': hair particles '{ps.name}' are not rendered; skipped")


def _set_matrix(xformable: UsdGeom.Xformable, matrix) -> None:
    xformable.AddTransformOp().Set(camera.gf_matrix(matrix))


def _write_render_settings(stage: Usd.Stage, summary: Summary) -> None:
    """A UsdRender.Settings prim, so that `whitted render FILE.usda` renders the same size and camera."""
    settings = UsdRender.Settings.Define(stage, "/Render/settings")
    settings.CreateResolutionAttr().Set(Gf.Vec2i(*(int(v) for v in summary.resolution)))
    settings.CreatePixelAspectRatioAttr().Set(1.0)
    if summary.camera:
        settings.CreateCameraRel().SetTargets([Sdf.Path(summary.camera)])
    if summary.crop is not None:
        w, h = summary.resolution
        x, y, cw, ch = summary.crop
        # dataWindowNDC is (xmin, ymin, xmax, ymax) with the origin at the bottom left.
        settings.CreateDataWindowNDCAttr().Set(Gf.Vec4f(x / w, 1 - (y + ch) / h, (x + cw) / w, 1 - y / h))
    # Blender renders only the lights it has: the reader must not add its default dome.
    settings.GetPrim().CreateAttribute("whitted:defaultLight", Sdf.ValueTypeNames.Bool).Set(False)
