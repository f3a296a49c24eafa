"""The driver: walks the composed stage and asks each translator for the specs of its prims.

Order of work: open the stage (units, up axis, time), walk it with the default predicate (active,
loaded, defined, not abstract), pruning invisible prims, proxy and guide purposes, materials and
render prims; gprims go to :mod:`.geometry` with their bound material from :mod:`.materials`,
lights to :mod:`.lights`, instances and point instancers to :mod:`.instancing`; then the camera
(the one asked for, else the render settings', else the first, else one framing the bounds) and
the stage's ``whitted:*`` integrator settings. The result is a :class:`~.specs.StageSpec`, plain
data: nothing here needs Mitsuba (:mod:`.build` makes the Mitsuba scene from it).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
from pxr import Gf, Usd, UsdGeom, UsdLux, UsdShade

from ..settings import SettingError, from_usd
from . import camera as cam
from . import curves, instancing, lights
from . import geometry as geo
from .diagnostics import Report, UsdSceneError
from .materials import MaterialTranslator, display_color_material, rgb
from .motion import read_motion
from .specs import (
    InstanceSpec,
    LightSpec,
    MaterialSpec,
    MeshSpec,
    PointInstancerSpec,
    ShapeGroupSpec,
    SphereSpec,
    StageSpec,
    matrix,
)
from .stage import Context, is_rendered, make_context, open_stage
from .visibility import VisibilityReader

IMPLICIT = ("Sphere", "Cube", "Cylinder", "Cylinder_1", "Cone", "Capsule", "Capsule_1", "Plane")
UNSUPPORTED = ("NurbsCurves", "HermiteCurves", "NurbsPatch", "Volume", "TetMesh",
               "OpenVDBAsset", "Field3DAsset", "GeometryLight", "PortalLight", "PluginLight")
SKIPPED = ("Material", "Shader", "NodeGraph", "RenderSettings", "RenderProduct", "RenderVar", "RenderPass",
           "GeomSubset")
DEFAULT_SPP = 4


class _Reader:
    def __init__(self, ctx: Context):
        self.ctx = ctx
        self.translator = MaterialTranslator(ctx)
        self.items: list = []  # the scene, in stage order
        self.materials: dict[str, MaterialSpec] = {}
        self.groups: dict = {}
        self.names: set = set()
        self.cameras: list[Usd.Prim] = []
        self.environment = None
        self.usdlux_lights = 0  # UsdLux light prims and MeshLightAPI gprims met (emissive materials are not)
        self.vis = VisibilityReader(ctx.time)
        self.visibility: dict[str, frozenset] = {}  # item name -> the visibility settings naming it

    # --- naming and materials -------------------------------------------------------------------

    def name(self, base: str) -> str:
        n = re.sub(r"[^A-Za-z0-9_]", "_", base).strip("_") or "prim"
        out, k = n, 1
        while out in self.names:
            k += 1
            out = f"{n}_{k}"
        self.names.add(out)
        return out

    def material_key(self, mat: MaterialSpec) -> str:
        """The key of ``mat`` in the spec's materials: the material's path, or a displayColor name
        that says the colour."""
        if mat.name != "displayColor":
            key = mat.name
        else:
            d = mat.bsdf["diffuse_reflectance"]
            key = "displayColor(vertex)" if mat.uses_vertex_color else \
                "displayColor(" + ", ".join(f"{c:.9g}" for c in d["value"]) + ")"
        self.materials.setdefault(key, mat)
        return key

    def material_for(self, prim: Usd.Prim, bound_from: Usd.Prim | None = None) -> MaterialSpec | None:
        mat = UsdShade.MaterialBindingAPI(bound_from or prim).ComputeBoundMaterial()[0]
        if not mat:
            return None
        m = self.translator.translate(mat)
        if m is not None:
            report = self.ctx.report
            if m.name not in report.materials:
                report.materials.append(m.name)
        return m

    # --- the walk -------------------------------------------------------------------------------

    def walk(self, root: Usd.Prim, into: list, origin: Usd.Prim | None = None, proxies: bool = False) -> None:
        """Read ``root``'s subtree into ``into`` (the scene's items, or a shape group's shapes when
        ``origin`` gives the prototype root its transforms are relative to)."""
        ctx = self.ctx
        pred = Usd.TraverseInstanceProxies(Usd.PrimDefaultPredicate) if proxies else Usd.PrimDefaultPredicate
        it = iter(Usd.PrimRange(root, pred))
        for prim in it:
            if prim.IsPseudoRoot():
                continue
            kind = prim.GetTypeName()
            if kind in SKIPPED or not is_rendered(ctx, prim):
                it.PruneChildren()
                continue
            if prim.IsInstance() and origin is None:
                self.instance(prim)
                it.PruneChildren()
                continue
            if prim.IsA(UsdGeom.PointInstancer):
                if origin is None:
                    self.point_instancer(prim)
                else:
                    ctx.warn("instancer", prim, "nested PointInstancer inside a prototype is skipped")
                it.PruneChildren()
                continue
            if prim.IsA(UsdGeom.Camera):
                if origin is None:
                    self.cameras.append(prim)
                continue
            if prim.IsA(UsdLux.BoundableLightBase) or prim.IsA(UsdLux.NonboundableLightBase):
                if origin is None:
                    self.light(prim)
                elif not prim.IsInstanceProxy():
                    ctx.warn("light", prim, "lights inside PointInstancer prototypes are skipped")
                continue
            if prim.IsA(UsdGeom.Points) or prim.IsA(UsdGeom.BasisCurves):
                n = len(into)
                (curves.read_points if prim.IsA(UsdGeom.Points) else curves.read_curves)(self, prim, into, origin)
                self.flag(prim, into[n:], origin)
                it.PruneChildren()
                continue
            if kind in UNSUPPORTED or prim.IsA(UsdGeom.Curves):
                ctx.warn("unsupported", prim, f"{kind or 'typeless'} prims are not supported; skipped")
                it.PruneChildren()
                continue
            if prim.IsA(UsdGeom.Mesh) or kind in IMPLICIT:
                try:
                    n = len(into)
                    self.gprim(prim, into, origin)
                    self.flag(prim, into[n:], origin)
                except (ValueError, TypeError, IndexError, RuntimeError) as e:  # malformed data: skip the prim
                    ctx.warn("gprim", prim, f"cannot be translated ({type(e).__name__}: {str(e)[:160]}); skipped")
            elif prim.IsA(UsdGeom.Gprim):
                ctx.warn("unsupported", prim, f"{kind} prims are not supported; skipped")

    def flag(self, prim: Usd.Prim, items: list, origin: Usd.Prim | None) -> None:
        """Record the visibility flags of ``prim`` for the scene items it became. Inside a prototype
        (``origin``) the instance's flags apply to all of it, so flags of its own are reported."""
        flags = self.vis.settings(prim)
        if origin is not None:
            if flags != self.vis.settings(origin) and items:
                self.ctx.warn("visibility", prim, "visibility flags inside an instance prototype are not supported; "
                                                  "the instance's own flags apply to it all")
            return
        if flags:
            self.visibility.update((item.name, flags) for item in items)

    def gprim(self, prim: Usd.Prim, into: list, origin: Usd.Prim | None) -> None:
        ctx = self.ctx
        matrix_ = ctx.world(prim) if origin is None else ctx.relative(prim, origin)
        if not np.isfinite(matrix_).all() or abs(np.linalg.det(matrix_[:3, :3])) < 1e-300:
            ctx.warn("xform", prim, "transform is singular or not finite; skipped")
            return
        double_sided = bool(UsdGeom.Gprim(prim).GetDoubleSidedAttr().Get())
        mat = self.material_for(prim)
        emissive_light = prim.HasAPI(UsdLux.LightAPI) or prim.HasAPI(UsdLux.MeshLightAPI)
        kind = prim.GetTypeName()
        path = str(prim.GetPath())
        if kind == "Sphere":
            d = geo.sphere_dict(ctx, prim, matrix_)
            if d is not None:
                m = mat or self._display(prim, None, False)
                r = d["radius"]
                emitter = self._emission(prim, m, 4 * np.pi * r * r, origin, emissive_light)
                into.append(SphereSpec(self.name(path), path, tuple(d["center"]), r, self.material_key(m),
                                       double_sided, emitter))
                ctx.report.meshes.append(f"{path} (analytic sphere)")
                return
            ctx.warn("sphere", prim, "non-uniformly scaled Sphere is tessellated")
        if prim.IsA(UsdGeom.Mesh):
            uv = mat.uv_set if mat is not None else "st"
            arrays = geo.mesh_arrays(ctx, prim, uv)
            if arrays is None:
                return
            parts_arrays = [arrays]
        else:
            parts_arrays = geo.implicit_arrays(ctx, prim)
            color = geo.color_primvar(ctx, prim)
            for a in parts_arrays:
                if color is not None and (color.interpolation == "constant" or len(color.values) == 1):
                    a.color = geo.Primvar(color.values[:1], "constant")
                elif color is not None and color.interpolation == "uniform" and len(color.values) == len(a.counts):
                    a.color = color
        subsets = geo.material_subsets(prim) if prim.IsA(UsdGeom.Mesh) else []
        for a in parts_arrays:
            if subsets:
                covered = np.unique(np.concatenate([f for f, _ in subsets]))
                rest = np.setdiff1d(np.arange(len(a.counts)), covered)
                groups = [f for f, _ in subsets] + [rest]
                mats = [self.material_for(s) or mat for _, s in subsets] + [mat]
            else:
                groups, mats = None, [mat]
            parts = geo.triangulate(ctx, prim, a, matrix_, groups)
            for tm, m in zip(parts, mats, strict=True):
                if tm is None:
                    continue
                m = m or self._display(prim, a.color, tm.colors is not None and len(np.unique(tm.colors, axis=0)) > 1)
                if not m.uses_vertex_color:
                    tm.colors = None if m.name != "displayColor" else tm.colors
                emitter = self._emission(prim, m, _area(tm) if emissive_light else 0.0, origin, emissive_light)
                into.append(MeshSpec(self.name(path), path, tm.positions, tm.faces, tm.normals, tm.texcoords,
                                     tm.colors, self.material_key(m), double_sided, emitter))
                ctx.report.meshes.append(f"{path} ({len(tm.faces)} triangles)")

    def _display(self, prim, color: geo.Primvar | None, per_vertex: bool) -> MaterialSpec:
        if color is None:
            color = geo.color_primvar(self.ctx, prim)
        c = tuple(float(x) for x in color.values[0][:3]) if color is not None and not per_vertex else None
        return display_color_material(c, per_vertex)

    def _emission(self, prim, m: MaterialSpec, area: float, origin, emissive_light: bool) -> dict | None:
        """The area emitter of a gprim (its MeshLightAPI, else its material's emission), or ``None``;
        ``area``: the mesh's surface area (read only for a MeshLightAPI)."""
        radiance = None
        if emissive_light:
            self.usdlux_lights += 1
            radiance = lights.mesh_light_radiance(self.ctx, prim, area)
            self.ctx.report.lights.append(f"{prim.GetPath()} (mesh light)")
        elif m.emission is not None:
            radiance = m.emission
        if radiance is None:
            return None
        if origin is not None:
            self.ctx.warn("emission", prim, "emission inside an instance prototype is not supported; dropped")
            return None
        if not emissive_light:
            self.ctx.report.lights.append(f"{prim.GetPath()} (emissive material {m.name})")
        return {"type": "area", "radiance": radiance}

    def light(self, prim: Usd.Prim) -> None:
        ctx = self.ctx
        self.usdlux_lights += 1
        try:
            translated = lights.translate_light(ctx, prim)
        except (ValueError, TypeError, IndexError, RuntimeError) as e:  # malformed data: skip the light
            ctx.warn("light", prim, f"cannot be translated ({type(e).__name__}: {str(e)[:160]}); skipped")
            return
        for kind, d in translated:
            name = self.name(str(prim.GetPath()))
            if kind == "environment":
                if self.environment is not None:
                    ctx.warn("light", prim, f"a second dome light is ignored (Mitsuba has one environment; "
                                            f"{self.environment} is used)")
                    continue
                self.environment = str(prim.GetPath())
            self.items.append(LightSpec(name, str(prim.GetPath()), kind, d))
            ctx.report.lights.append(f"{prim.GetPath()} ({prim.GetTypeName()} -> {d['type']})")

    def instance(self, prim: Usd.Prim) -> None:
        key = instancing.instance_key(prim)
        if key not in self.groups:
            shapes: list = []
            self.walk(prim, shapes, origin=prim, proxies=True)
            gid = self.name("group_" + key[0])
            self.groups[key] = gid if shapes else None
            if shapes:
                self.items.append(ShapeGroupSpec(gid, key[0], shapes))
        self._lights_in(prim)
        gid = self.groups[key]
        if gid is None:
            return
        path = str(prim.GetPath())
        self.items.append(InstanceSpec(self.name(path), path, gid, matrix(self.ctx.world(prim))))
        self.flag(prim, self.items[-1:], None)
        self.ctx.report.instances.append(f"{path} -> {key[0]}")

    def _lights_in(self, prim: Usd.Prim) -> None:
        it = iter(Usd.PrimRange(prim, Usd.TraverseInstanceProxies(Usd.PrimDefaultPredicate)))
        for p in it:
            if not is_rendered(self.ctx, p):
                it.PruneChildren()
            elif p.IsA(UsdLux.BoundableLightBase) or p.IsA(UsdLux.NonboundableLightBase):
                self.light(p)

    def point_instancer(self, prim: Usd.Prim) -> None:
        protos, proto_of, matrices = instancing.point_instances(self.ctx, prim)
        gids, groups = {}, []
        for j, proto in enumerate(protos):
            if not proto:
                continue
            shapes: list = []
            self.walk(proto, shapes, origin=proto, proxies=True)
            if shapes:
                gids[j] = self.name(f"group_{proto.GetPath()}")
                groups.append(ShapeGroupSpec(gids[j], str(proto.GetPath()), shapes))
        drawn = np.isin(proto_of, list(gids))
        if len(proto_of) and not drawn.any():
            self.ctx.warn("instancer", prim, "no prototype of this PointInstancer has geometry to render "
                                             "(prototypes must be defined prims, all their ancestors too); skipped")
        proto_of, matrices = proto_of[drawn], matrices[drawn]
        names = self.names_for(str(prim.GetPath()), len(proto_of))
        self.items.append(PointInstancerSpec(str(prim.GetPath()), groups, names,
                                             [gids[j] for j in proto_of.tolist()], matrices))
        flags = self.vis.settings(prim)
        if flags:
            self.visibility.update((name, flags) for name in names)
        self.ctx.report.instances.append(f"{prim.GetPath()} (PointInstancer: {len(proto_of)} instances of "
                                         f"{len(gids)} prototypes)")

    def names_for(self, base: str, n: int) -> list[str]:
        """``n`` unique names ``base_0`` .. ``base_{n-1}`` (one :meth:`name` call each only on a clash)."""
        stem = re.sub(r"[^A-Za-z0-9_]", "_", base).strip("_") or "prim"
        names = [f"{stem}_{i}" for i in range(n)]
        if self.names.isdisjoint(names):
            self.names.update(names)
            return names
        return [self.name(f"{base}_{i}") for i in range(n)]


def read(path, *, frame=None, camera=None, resolution=None) -> StageSpec:
    """Read a USD file into a :class:`~.specs.StageSpec` (no Mitsuba needed).

    A user mistake (not a USD file, a camera that does not exist, a bad ``whitted:*`` value) is a
    :class:`UsdSceneError` naming the file (and the prim); everything else is a warning in the
    spec's report.
    """
    path = Path(path)
    if not path.is_file():
        raise UsdSceneError(path, "no such file")
    stage = open_stage(path)
    report = Report(str(path))
    ctx = make_context(path, stage, frame, report)
    r = _Reader(ctx)
    r.walk(stage.GetPseudoRoot(), r.items)
    report.cameras = [str(c.GetPath()) for c in r.cameras]
    settings = cam.render_settings(ctx)
    if resolution is None:
        resolution = cam.settings_resolution(settings)
    spp = _spp(ctx, settings)
    integrator = _integrator_settings(ctx, settings)
    cam_path = camera or cam.settings_camera(settings)
    cam_prim = None
    if cam_path is not None:
        prim = stage.GetPrimAtPath(cam_path) if _valid_path(cam_path) else None
        if not prim or not prim.IsA(UsdGeom.Camera):
            known = ", ".join(report.cameras) or "none"
            raise UsdSceneError(path, f"no camera prim at {cam_path} (cameras: {known})")
        sensor, cam_prim = cam.camera_spec(ctx, prim, resolution), prim
    elif r.cameras:
        sensor, cam_prim = cam.camera_spec(ctx, r.cameras[0], resolution), r.cameras[0]
    else:
        sensor = cam.default_camera(ctx, _framing_bounds(ctx, stage, r.items), resolution)
        report.note("the stage has no camera: a default perspective camera frames the stage's bounds")
    if _wants_default_light(ctx, settings, r):
        r.items.append(LightSpec("default_light", None, "environment",
                                 {"type": "constant", "radiance": rgb((1.0, 1.0, 1.0))}))
        emissive = " (emissive materials do not count)" if report.lights else ""
        report.note(f"the stage has no UsdLux light{emissive}: a white dome of radiance 1 lights it")
    follows = cam_prim is not None and sensor.projection != "equirectangular"  # a Python sensor: no to_world param
    motion = read_motion(ctx, sensor.shutter, r.items, cam_prim,
                         lambda p: m.uv_set if (m := r.material_for(p)) is not None else "st",
                         (lambda c: np.asarray(cam.camera_spec(c, cam_prim, resolution).to_world)) if follows else None)
    report.flush()
    return StageSpec(
        file=str(path), up_axis=ctx.up_axis, meters_per_unit=ctx.meters_per_unit,
        time=None if ctx.time.IsDefault() else float(ctx.time.GetValue()), cameras=list(report.cameras),
        camera=sensor, items=r.items, materials=r.materials, integrator=integrator, spp=spp, report=report,
        motion=motion, visibility=r.visibility)


def _wants_default_light(ctx: Context, settings: Usd.Prim | None, r: _Reader) -> bool:
    """The default light: only on a stage with no UsdLux light, and never when the render settings
    prim says ``whitted:defaultLight = false`` (the Blender add-on's writer, for a scene without
    lights and with a black world). A value that is not a bool is a :class:`UsdSceneError`."""
    if r.usdlux_lights:
        return False
    attr = settings.GetAttribute("whitted:defaultLight") if settings is not None else None
    if not attr or not attr.HasAuthoredValue():
        return True
    value = attr.Get()
    if not isinstance(value, (bool, np.bool_)):
        raise UsdSceneError(ctx.path, f"whitted:defaultLight must be a bool, got {value!r}", str(settings.GetPath()))
    if not value:
        ctx.report.note(f"whitted:defaultLight = false on {settings.GetPath()}: no default light")
    return bool(value)


def _area(tm) -> float:
    """Surface area of a triangle mesh (a normalized MeshLightAPI divides by it; 0.17 s for 786k triangles,
    so only computed for mesh lights)."""
    e1 = tm.positions[tm.faces[:, 1]] - tm.positions[tm.faces[:, 0]]
    e2 = tm.positions[tm.faces[:, 2]] - tm.positions[tm.faces[:, 0]]
    return float(np.linalg.norm(np.cross(e1, e2), axis=1).sum() / 2)


def _framing_bounds(ctx: Context, stage: Usd.Stage, items: list) -> Gf.Range3d:
    """What a default camera frames (scene units): the authored extents (which also cover instances),
    united with the geometry actually read (an extent can be zero or stale: usd-wg's zero_extent.usda)."""
    bbox = UsdGeom.BBoxCache(ctx.time, [UsdGeom.Tokens.default_, UsdGeom.Tokens.render], True)
    bounds = bbox.ComputeWorldBound(stage.GetPseudoRoot()).ComputeAlignedRange()
    inv = 1.0 / ctx.meters_per_unit
    for item in items:
        if isinstance(item, MeshSpec) and len(item.positions):
            lo, hi = item.positions.min(axis=0) * inv, item.positions.max(axis=0) * inv
        elif isinstance(item, SphereSpec):
            c, r = np.asarray(item.center) * inv, item.radius * inv
            lo, hi = c - r, c + r
        else:
            continue
        bounds.UnionWith(Gf.Range3d(Gf.Vec3d(*map(float, lo)), Gf.Vec3d(*map(float, hi))))
    return bounds


def _valid_path(p: str) -> bool:
    from pxr import Sdf

    return Sdf.Path.IsValidPathString(p) and Sdf.Path(p).IsAbsolutePath()


class _Settings:
    """The project settings authored on a stage: ``whitted:NAME`` on the render settings prim, else
    in the root layer's ``customLayerData = {dictionary whitted = {...}}``. Calling it looks one up
    (the authored value or ``None``) and remembers where it was found."""

    def __init__(self, ctx: Context, prim: Usd.Prim | None):
        self.ctx, self.prim = ctx, prim
        data = ctx.stage.GetRootLayer().customLayerData.get("whitted", {})
        self.data = data if hasattr(data, "get") else {}
        self.last: str | None = None
        self.where: dict[str, str] = {}

    def __call__(self, name: str):
        self.last = name
        if self.prim is not None:
            attr = self.prim.GetAttribute(f"whitted:{name}")
            if attr and attr.HasAuthoredValue():
                self.where[name] = str(self.prim.GetPath())
                return attr.Get()
        value = self.data.get(name)
        if value is not None:
            self.where[name] = "customLayerData"
        return value

    def error(self, name: str, message: str) -> UsdSceneError:
        """A bad value of ``name``: the error names the file and the prim (or the layer data)."""
        where = self.where.get(name, "customLayerData")
        if where == "customLayerData":
            return UsdSceneError(self.ctx.path, f"customLayerData whitted: {message}")
        return UsdSceneError(self.ctx.path, message, where)


def _integrator_settings(ctx: Context, prim: Usd.Prim | None) -> dict:
    """The stage's integrator settings (:func:`whitted_plugin.settings.from_usd`, coerced); a bad value
    is a :class:`UsdSceneError` naming the file and where the value is authored."""
    lookup = _Settings(ctx, prim)
    try:
        return from_usd(lookup)
    except SettingError as e:
        raise lookup.error(lookup.last, str(e)) from None


def _spp(ctx: Context, prim: Usd.Prim | None) -> int:
    """``whitted:spp``, the sampler's sample count (a reader setting, not the integrator's)."""
    lookup = _Settings(ctx, prim)
    value = lookup("spp")
    if value is None:
        return DEFAULT_SPP
    number = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)
    if not (number and np.isfinite(value) and float(value) == int(value) and int(value) >= 1):
        raise lookup.error("spp", f"'spp' must be an integer >= 1, got {value!r}")
    return int(value)
