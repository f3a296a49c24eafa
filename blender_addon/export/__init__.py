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

from dataclasses import dataclass, field

from pxr import Gf, Sdf, Usd, UsdGeom, UsdRender

from .. import schema
from . import camera, light, material, mesh, world
from .names import NameTable

MESH_TYPES = {"MESH", "CURVE", "CURVES_LEGACY", "SURFACE", "META", "FONT"}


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
                camera_object=None, is_preview: bool = False, integrator: dict | None = None) -> Summary:
    """Write the evaluated scene of ``depsgraph`` to a USD file at ``path``.

    ``resolution`` defaults to the scene's render size; ``camera_object`` to the scene camera;
    ``integrator`` (default: the scene's Whitted settings) goes on the ``UsdRender.Settings``
    prim as ``whitted:*`` attributes, so that ``whitted render FILE`` renders what the engine does.
    """
    scene = depsgraph.scene
    if integrator is None and getattr(scene, "whitted", None) is not None:
        integrator = usd_settings(scene.whitted)
    attributes = _integrator_attributes(integrator or {})  # a bad setting fails before anything is written
    stage = Usd.Stage.CreateNew(str(path))
    summary = write_to_stage(depsgraph, stage, resolution=resolution or render_size(scene.render),
                             camera_object=camera_object or scene.camera, is_preview=is_preview)
    prim = stage.GetPrimAtPath("/Render/settings")
    for name, vtype, value in attributes:
        prim.CreateAttribute(name, vtype).Set(value)
    stage.GetRootLayer().Save()
    summary.path = str(path)
    return summary


def write_to_stage(depsgraph, stage: Usd.Stage, *, resolution, camera_object, is_preview=False) -> Summary:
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
    protos = Sdf.Path("/root/_prototypes")

    # Blender hands out temporary objects for instances, valid only while the iterator is on them:
    # so count first (which geometry is drawn more than once becomes an instanced prototype), then
    # write during a second iteration.
    uses: dict[tuple, int] = {}
    for inst in depsgraph.object_instances:
        obj = inst.object
        if obj.type in MESH_TYPES and _visible(inst, obj):
            key = mesh.geometry_key(obj)
            uses[key] = uses.get(key, 0) + 1

    written: dict[tuple, Sdf.Path | None] = {}
    light_scale = mpu * mpu  # Cycles' light falloff is in scene units; USD's in metres
    for inst in depsgraph.object_instances:
        obj = inst.object
        if not (obj.type in MESH_TYPES or obj.type == "LIGHT") or not _visible(inst, obj):
            continue
        matrix = inst.matrix_world
        base = names.unique(f"/root/{names.clean(obj.name)}")
        if obj.type == "LIGHT":
            if light.write(stage, base, obj, matrix, light_scale, summary.warnings):
                summary.lights += 1
            continue
        key = mesh.geometry_key(obj)
        if uses[key] > 1:
            if key not in written:
                if not stage.GetPrimAtPath(protos):
                    stage.CreateClassPrim(protos)
                proto_path = names.unique(f"{protos}/{names.clean(obj.name)}")
                ok = mesh.write(stage, proto_path, obj, depsgraph, materials, summary.warnings)
                written[key] = Sdf.Path(proto_path) if ok else None
                summary.meshes += bool(ok)
            if written[key] is None:
                continue
            xf = UsdGeom.Xform.Define(stage, base)
            _set_matrix(xf, matrix)
            xf.GetPrim().GetReferences().AddInternalReference(written[key])
            xf.GetPrim().SetInstanceable(True)
            summary.instances += 1
        else:
            xf = UsdGeom.Xform.Define(stage, base)
            _set_matrix(xf, matrix)
            if mesh.write(stage, f"{base}/mesh", obj, depsgraph, materials, summary.warnings):
                summary.meshes += 1
        original = obj.original if obj.original is not None else obj
        xf.GetPrim().CreateAttribute("userProperties:blender:object_name",
                                     Sdf.ValueTypeNames.String).Set(original.name)

    if camera_object is not None:
        cam_eval = camera_object.evaluated_get(depsgraph)
        summary.camera = camera.write(stage, names.unique("/root/_camera"), cam_eval, scene.render, resolution, mpu)
    else:
        summary.warnings.append("the scene has no camera")
    world.write(stage, "/root/world", scene.world, summary.warnings)
    summary.materials = materials.count
    _write_render_settings(stage, summary)
    return summary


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


def _visible(inst, obj) -> bool:
    """The view layer's visibility has been applied by the depsgraph; honour the per-object switches."""
    original = obj.original if obj.original is not None else obj
    if getattr(original, "hide_render", False):
        return False
    if inst.is_instance and not inst.show_self:
        return False
    return getattr(obj, "visible_camera", True) or obj.type == "LIGHT"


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
