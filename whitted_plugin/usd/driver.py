"""The driver: walks the composed stage and asks each translator for Mitsuba dictionaries.

Order of work: open the stage (units, up axis, time), walk it with the default predicate (active,
loaded, defined, not abstract), pruning invisible prims, proxy and guide purposes, materials and
render prims; gprims go to :mod:`.geometry` with their bound material from :mod:`.materials`,
lights to :mod:`.lights`, instances and point instancers to :mod:`.instancing`; then the camera
(the one asked for, else the render settings', else the first, else one framing the bounds)
and the integrator (the caller's, over the stage's ``whitted:*`` settings).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pxr import Usd, UsdGeom, UsdLux, UsdShade

from . import camera as cam
from . import geometry as geo
from . import instancing, lights
from .diagnostics import Report, UsdSceneError
from .materials import Material, MaterialTranslator, display_color_material
from .stage import Context, is_rendered, make_context, open_stage

IMPLICIT = ("Sphere", "Cube", "Cylinder", "Cylinder_1", "Cone", "Capsule", "Capsule_1", "Plane")
UNSUPPORTED = ("BasisCurves", "NurbsCurves", "HermiteCurves", "Points", "NurbsPatch", "Volume", "TetMesh",
               "OpenVDBAsset", "Field3DAsset", "GeometryLight", "PortalLight", "PluginLight")
SKIPPED = ("Material", "Shader", "NodeGraph", "RenderSettings", "RenderProduct", "RenderVar", "RenderPass",
           "GeomSubset")
INTEGRATOR_SETTINGS = {  # whitted:* attribute -> (integrator parameter, type)
    "max_depth": int, "shading": str, "ambient": "rgb", "shadows": str, "area_samples": int,
    "hide_emitters": bool, "aa": str, "aa_grid": int, "aa_threshold": "rgb", "aa_max_level": int,
    "min_weight": float,
}
DEFAULT_SPP = 4


@dataclass
class Translation:
    scene: dict
    report: Report
    context: Context


class _Builder:
    def __init__(self, ctx: Context):
        self.ctx = ctx
        self.materials = MaterialTranslator(ctx)
        self.scene: dict = {"type": "scene"}
        self.bsdfs: dict = {}
        self.groups: dict = {}
        self.names: set = set()
        self.cameras: list[Usd.Prim] = []
        self.environment = None

    # --- naming and BSDFs -----------------------------------------------------------------------

    def name(self, base: str) -> str:
        n = re.sub(r"[^A-Za-z0-9_]", "_", base).strip("_") or "prim"
        out, k = n, 1
        while out in self.names:
            k += 1
            out = f"{n}_{k}"
        self.names.add(out)
        return out

    def bsdf(self, mat: Material, double_sided: bool):
        import mitsuba as mi

        two = double_sided and not mat.transmissive
        key = (mat.name, repr(mat.bsdf) if mat.name == "displayColor" else "", two)
        if key not in self.bsdfs:
            d = {"type": "twosided", "bsdf": mat.bsdf} if two else mat.bsdf
            try:
                self.bsdfs[key] = mi.load_dict(d)
            except RuntimeError as e:
                self.ctx.warn("material", mat.name, f"cannot be built ({str(e).splitlines()[-1][:200]}); grey used")
                self.bsdfs[key] = mi.load_dict(display_color_material(None, False).bsdf)
        return self.bsdfs[key]

    def material_for(self, prim: Usd.Prim, bound_from: Usd.Prim | None = None) -> Material | None:
        mat = UsdShade.MaterialBindingAPI(bound_from or prim).ComputeBoundMaterial()[0]
        if not mat:
            return None
        m = self.materials.translate(mat)
        if m is not None:
            report = self.ctx.report
            if m.name not in report.materials:
                report.materials.append(m.name)
        return m

    # --- the walk -------------------------------------------------------------------------------

    def walk(self, root: Usd.Prim, into: dict, origin: Usd.Prim | None = None, proxies: bool = False) -> None:
        """Translate ``root``'s subtree into ``into`` (the scene, or a shape group when ``origin``
        gives the prototype root its transforms are relative to)."""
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
            if kind in UNSUPPORTED or prim.IsA(UsdGeom.Curves) or prim.IsA(UsdGeom.Points):
                ctx.warn("unsupported", prim, f"{kind or 'typeless'} prims are not supported; skipped")
                it.PruneChildren()
                continue
            if prim.IsA(UsdGeom.Mesh) or kind in IMPLICIT:
                try:
                    self.gprim(prim, into, origin)
                except (ValueError, TypeError, IndexError, RuntimeError) as e:  # malformed data: skip the prim
                    ctx.warn("gprim", prim, f"cannot be translated ({type(e).__name__}: {str(e)[:160]}); skipped")
            elif prim.IsA(UsdGeom.Gprim):
                ctx.warn("unsupported", prim, f"{kind} prims are not supported; skipped")

    def gprim(self, prim: Usd.Prim, into: dict, origin: Usd.Prim | None) -> None:
        ctx = self.ctx
        matrix = ctx.world(prim) if origin is None else ctx.relative(prim, origin)
        if not np.isfinite(matrix).all() or abs(np.linalg.det(matrix[:3, :3])) < 1e-300:
            ctx.warn("xform", prim, "transform is singular or not finite; skipped")
            return
        double_sided = bool(UsdGeom.Gprim(prim).GetDoubleSidedAttr().Get())
        mat = self.material_for(prim)
        emissive_light = prim.HasAPI(UsdLux.LightAPI) or prim.HasAPI(UsdLux.MeshLightAPI)
        kind = prim.GetTypeName()
        path = str(prim.GetPath())
        if (kind == "Sphere" and not prim.HasAPI(UsdShade.MaterialBindingAPI)) or kind == "Sphere":
            d = geo.sphere_dict(ctx, prim, matrix)
            if d is not None:
                m = mat or self._display(prim, None, False)
                d["bsdf"] = self.bsdf(m, double_sided)
                r = d["radius"]
                self._emission(prim, d, m, 4 * np.pi * r * r, origin, emissive_light)
                into[self.name(path)] = d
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
                if (color is not None and color.interpolation in ("constant",)) or (color is not None and \
                        len(color.values) == 1):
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
            parts = geo.triangulate(ctx, prim, a, matrix, groups)
            for tm, m in zip(parts, mats, strict=True):
                if tm is None:
                    continue
                m = m or self._display(prim, a.color, tm.colors is not None and len(np.unique(tm.colors, axis=0)) > 1)
                if not m.uses_vertex_color:
                    tm.colors = None if m.name != "displayColor" else tm.colors
                area = float(np.linalg.norm(np.cross(tm.positions[tm.faces[:, 1]] - tm.positions[tm.faces[:, 0]],
                                                     tm.positions[tm.faces[:, 2]] - tm.positions[tm.faces[:, 0]]),
                                            axis=1).sum() / 2)
                d = {}
                self._emission(prim, d, m, area, origin, emissive_light)
                emitter = None
                if "emitter" in d:
                    import mitsuba as mi

                    emitter = mi.load_dict(d["emitter"])
                name = self.name(path)
                into[name] = geo.to_mitsuba(name, tm, self.bsdf(m, double_sided), emitter)
                ctx.report.meshes.append(f"{path} ({len(tm.faces)} triangles)")

    def _display(self, prim, color: geo.Primvar | None, per_vertex: bool) -> Material:
        if color is None:
            color = geo.color_primvar(self.ctx, prim)
        c = tuple(float(x) for x in color.values[0][:3]) if color is not None and not per_vertex else None
        return display_color_material(c, per_vertex)

    def _emission(self, prim, d: dict, m: Material, area: float, origin, emissive_light: bool) -> None:
        radiance = None
        if emissive_light:
            radiance = lights.mesh_light_radiance(self.ctx, prim, area)
            self.ctx.report.lights.append(f"{prim.GetPath()} (mesh light)")
        elif m.emission is not None:
            radiance = m.emission
        if radiance is None:
            return
        if origin is not None:
            self.ctx.warn("emission", prim, "emission inside an instance prototype is not supported; dropped")
            return
        d["emitter"] = {"type": "area", "radiance": radiance}
        if not emissive_light:
            self.ctx.report.lights.append(f"{prim.GetPath()} (emissive material {m.name})")

    def light(self, prim: Usd.Prim) -> None:
        ctx = self.ctx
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
            self.scene[name] = d
            ctx.report.lights.append(f"{prim.GetPath()} ({prim.GetTypeName()} -> {d['type']})")

    def instance(self, prim: Usd.Prim) -> None:
        key = instancing.instance_key(prim)
        if key not in self.groups:
            group = {"type": "shapegroup"}
            self.walk(prim, group, origin=prim, proxies=True)
            gid = self.name("group_" + key[0])
            self.groups[key] = gid if len(group) > 1 else None
            if len(group) > 1:
                self.scene[gid] = group
        self._lights_in(prim)
        gid = self.groups[key]
        if gid is None:
            return
        import mitsuba as mi

        self.scene[self.name(str(prim.GetPath()))] = {
            "type": "instance", "shapegroup": {"type": "ref", "id": gid},
            "to_world": mi.ScalarTransform4f(self.ctx.world(prim).tolist())}
        self.ctx.report.instances.append(f"{prim.GetPath()} -> {key[0]}")

    def _lights_in(self, prim: Usd.Prim) -> None:
        it = iter(Usd.PrimRange(prim, Usd.TraverseInstanceProxies(Usd.PrimDefaultPredicate)))
        for p in it:
            if not is_rendered(self.ctx, p):
                it.PruneChildren()
            elif p.IsA(UsdLux.BoundableLightBase) or p.IsA(UsdLux.NonboundableLightBase):
                self.light(p)

    def point_instancer(self, prim: Usd.Prim) -> None:
        import mitsuba as mi

        protos, instances = instancing.point_instances(self.ctx, prim)
        gids = {}
        for j, proto in enumerate(protos):
            if not proto:
                continue
            group = {"type": "shapegroup"}
            self.walk(proto, group, origin=proto, proxies=True)
            if len(group) > 1:
                gids[j] = self.name(f"group_{proto.GetPath()}")
                self.scene[gids[j]] = group
        count = 0
        for j, m in instances:
            if j in gids:
                self.scene[self.name(f"{prim.GetPath()}_{count}")] = {
                    "type": "instance", "shapegroup": {"type": "ref", "id": gids[j]},
                    "to_world": mi.ScalarTransform4f(m.tolist())}
                count += 1
        self.ctx.report.instances.append(f"{prim.GetPath()} (PointInstancer: {count} instances of "
                                         f"{len(gids)} prototypes)")


def translate(path, *, frame=None, camera=None, resolution=None, integrator=None) -> Translation:
    """Translate a USD file into a Mitsuba scene dictionary and a :class:`Report`."""
    path = Path(path)
    if not path.is_file():
        raise UsdSceneError(path, "no such file")
    stage = open_stage(path)
    report = Report(str(path))
    ctx = make_context(path, stage, frame, report)
    b = _Builder(ctx)
    b.walk(stage.GetPseudoRoot(), b.scene)
    report.cameras = [str(c.GetPath()) for c in b.cameras]
    settings = cam.render_settings(ctx)
    if resolution is None:
        resolution = cam.settings_resolution(settings)
    spp = int(_setting(ctx, settings, "spp") or DEFAULT_SPP)
    cam_path = camera or cam.settings_camera(settings)
    if cam_path is not None:
        prim = stage.GetPrimAtPath(cam_path) if _valid_path(cam_path) else None
        if not prim or not prim.IsA(UsdGeom.Camera):
            known = ", ".join(report.cameras) or "none"
            raise UsdSceneError(path, f"no camera prim at {cam_path} (cameras: {known})")
        sensor = cam.sensor_dict(ctx, prim, resolution, spp)
    elif b.cameras:
        sensor = cam.sensor_dict(ctx, b.cameras[0], resolution, spp)
    else:
        bbox = UsdGeom.BBoxCache(ctx.time, [UsdGeom.Tokens.default_, UsdGeom.Tokens.render], True)
        bounds = bbox.ComputeWorldBound(stage.GetPseudoRoot()).ComputeAlignedRange()
        sensor = cam.default_sensor(ctx, bounds, resolution, spp)
        report.note("the stage has no camera: a default perspective camera frames the stage's bounds")
    if not report.lights:
        b.scene["default_light"] = {"type": "constant", "radiance": {"type": "rgb", "value": [1.0, 1.0, 1.0]}}
        report.note("the stage has no lights: a white dome of radiance 1 lights it")
    b.scene["sensor"] = sensor
    b.scene["integrator"] = _integrator(ctx, settings, integrator)
    return Translation(b.scene, report, ctx)


def _valid_path(p: str) -> bool:
    from pxr import Sdf

    return Sdf.Path.IsValidPathString(p) and Sdf.Path(p).IsAbsolutePath()


def _setting(ctx: Context, settings: Usd.Prim | None, name: str):
    """A project setting: ``whitted:name`` on the render settings prim, else in the root layer's
    ``customLayerData = {dictionary whitted = {...}}``."""
    if settings is not None:
        attr = settings.GetAttribute(f"whitted:{name}")
        if attr and attr.HasAuthoredValue():
            return attr.Get()
    data = ctx.stage.GetRootLayer().customLayerData.get("whitted", {})
    return data.get(name) if hasattr(data, "get") else None


def _integrator(ctx: Context, settings, integrator: dict | None) -> dict:
    out = dict(integrator) if integrator else {"type": "whitted"}
    if out.get("type") != "whitted":
        return out
    base = {}
    for name, kind in INTEGRATOR_SETTINGS.items():
        v = _setting(ctx, settings, name)
        if v is None:
            continue
        if kind == "rgb":
            base[name] = {"type": "rgb", "value": [float(c) for c in (v if hasattr(v, "__len__") else [v] * 3)]}
        else:
            base[name] = kind(v)
    return {"type": "whitted", **base, **{k: v for k, v in out.items() if k != "type"}}
