"""Lights: UsdLux to Mitsuba emitters, in the units of the UsdLux clarification proposal, with
the conventions the DCCs' files rely on where the proposal gives them no power.

Emitted radiance is L = intensity x 2^exposure x color (x the blackbody colour when
``enableColorTemperature``); with ``normalize`` on, area lights divide L by their world-space
area. ``SphereLight`` with ``treatAsPoint`` (or radius 0) becomes a ``point`` light, a ``spot``
when ``ShapingAPI`` narrows its cone: normalized, of the sphere's flux pi I 2^E, so I 2^E / 4 W/sr;
not normalized, of radiant intensity L W/sr, as Arnold and Houdini read a point light (Maya writes
``treatAsPoint = 1``, radius 0, no normalize, for which the sphere's L pi r^2 would be nothing).
A ``DistantLight``'s L is the irradiance of a surface facing it, normalized or not (Arnold and
Blender's importer; the proposal's unnormalized sun disk of radiance L would give 7e-5 L).
Files from Blender's own exporter (root layer ``doc`` "Blender v...") are read as Blender reads
them back, which is what Cycles renders: without ``normalize`` (Blender 3.x) intensity is watts /
100, read as the normalized light of those watts (intensity 100 I / pi); a sun with ``normalize``
(Blender 4 and later) carries strength / 4, read as irradiance 4 I; the 6500 K colour temperature
the exporter enables on every light is ignored. A light that comes out with no power is not built: a
warning names it. Lights emit along their local -Z. Attribute names without the ``inputs:``
prefix (files written before UsdLux 21.05) are read when the prefixed one is not authored.
"""

from __future__ import annotations

import math

import numpy as np
from pxr import Sdf, Usd, UsdLux

from .images import ImageError, read_rgba
from .materials import rgb
from .specs import ImageSpec, Matrix, matrix
from .stage import Context, rigid, uniform_scale

LIGHT_TYPES = ("SphereLight", "DistantLight", "RectLight", "DiskLight", "CylinderLight", "DomeLight",
               "DomeLight_1")
TURN_Z_TO_MINUS_Z = np.diag([1.0, -1.0, -1.0, 1.0])  # Mitsuba shapes emit along +Z, USD lights along -Z


def light_input(prim: Usd.Prim, name: str, time, default=None):
    """``inputs:name``, else the legacy ``name``, else the schema fallback, else ``default``."""
    attr = prim.GetAttribute(f"inputs:{name}")
    if attr and attr.HasAuthoredValue():
        return attr.Get(time)
    legacy = prim.GetAttribute(name)
    if legacy and legacy.HasAuthoredValue():
        return legacy.Get(time)
    if attr and attr.HasValue():
        return attr.Get(time)
    return default


def radiance(ctx: Context, prim: Usd.Prim) -> np.ndarray:
    """L = intensity 2^exposure color (colour temperature applied when enabled), before normalize."""
    t = ctx.time
    intensity = float(light_input(prim, "intensity", t, 1.0))
    exposure = float(light_input(prim, "exposure", t, 0.0))
    color = np.array(light_input(prim, "color", t, (1.0, 1.0, 1.0)), dtype=np.float64)
    if bool(light_input(prim, "enableColorTemperature", t, False)):
        kelvin = float(light_input(prim, "colorTemperature", t, 6500.0))
        # Blender's exporter enables 6500 K on every light, and its importer (Cycles) ignores it.
        if not (kelvin == 6500.0 and written_by_blender(ctx)):
            color = color * np.array(UsdLux.BlackbodyTemperatureAsRgb(kelvin))
    return intensity * 2.0 ** exposure * color


def _normalize(prim, ctx) -> bool:
    return bool(light_input(prim, "normalize", ctx.time, False))


BLENDER_WATTS = 100.0 / math.pi  # Blender < 4 wrote watts / 100; normalized intensity is watts / pi
BLENDER_SUN = 4.0  # Blender >= 4 writes a sun's strength (its irradiance) / 4; its importer multiplies by 4


def written_by_blender(ctx: Context) -> bool:
    """Whether Blender's own USD exporter wrote the stage (its root layer's ``doc`` is "Blender v...")."""
    return (ctx.stage.GetRootLayer().documentation or "").startswith("Blender v")


def _blender_legacy(ctx: Context, prim: Usd.Prim) -> bool:
    """Whether ``prim`` is a light Blender wrote before it authored ``normalize`` (Blender 3.x)."""
    authored = any(prim.GetAttribute(n).HasAuthoredValue() for n in ("inputs:normalize", "normalize"))
    return written_by_blender(ctx) and not authored


def _note_once(ctx: Context, message: str) -> None:
    if message not in ctx.report.notes:
        ctx.report.note(message)


def _power(kind: str, d: dict) -> np.ndarray | None:
    """The spectrum that carries a built emitter's power, or ``None`` where there is none to check."""
    if kind == "shape":
        d = d.get("emitter", {})
    if d.get("type") == "envmap" and getattr(d.get("bitmap"), "pixels", None) is not None:
        # A textured dome carries its power in its (already scaled) pixels: an all-black one has none
        # (Blender writes its world as a dome of intensity 0 with a texture), and Mitsuba's envmap
        # sampling would divide by its zero integral.
        pixels = np.asarray(d["bitmap"].pixels, dtype=np.float64)
        return pixels.reshape(-1, pixels.shape[-1])[:, :3].max(axis=0) if pixels.size else np.zeros(3)
    for key in ("intensity", "irradiance", "radiance"):
        if isinstance(d.get(key), dict) and "value" in d[key]:
            return np.asarray(d[key]["value"], dtype=np.float64)
    return None


def _spectrum(v: np.ndarray) -> dict:
    return rgb([float(c) for c in v])


def _transform(m: np.ndarray) -> Matrix:
    return matrix(m)


def is_light(prim: Usd.Prim) -> bool:
    return prim.GetTypeName() in LIGHT_TYPES or (prim.HasAPI(UsdLux.LightAPI) and prim.IsA(UsdLux.BoundableLightBase)) \
        or prim.IsA(UsdLux.NonboundableLightBase) or prim.IsA(UsdLux.BoundableLightBase)


def translate_light(ctx: Context, prim: Usd.Prim) -> list[tuple[str, dict]]:
    """Mitsuba emitters (or emissive shapes) for a UsdLux light prim, as (kind, plain dictionary):
    kind "emitter", "shape" or "environment" (see :class:`~.specs.LightSpec`). A light of zero (or
    not finite) power is dropped with a warning naming it."""
    out = []
    for kind, d in _translate(ctx, prim):
        power = _power(kind, d)
        if power is not None and not (np.all(np.isfinite(power)) and np.any(power > 0)):
            what = "no power" if np.all(np.isfinite(power)) else "a power that is not finite"
            ctx.warn("light", prim, f"{prim.GetTypeName()} has {what} (intensity x 2^exposure x color = "
                                    f"{_triple(radiance(ctx, prim))}); not built")
            continue
        out.append((kind, d))
    return out


def _triple(v: np.ndarray) -> str:
    return "(" + ", ".join(f"{float(c):.4g}" for c in v) + ")"


def _translate(ctx: Context, prim: Usd.Prim) -> list[tuple[str, dict]]:
    kind = prim.GetTypeName()
    t = ctx.time
    world = ctx.world(prim)
    L = radiance(ctx, prim)
    scale, similar = uniform_scale(world)
    watts = kind in ("SphereLight", "RectLight", "DiskLight", "CylinderLight") and _blender_legacy(ctx, prim)
    if watts:
        _note_once(ctx, "lights written by Blender without normalize (Blender 3.x: watts / 100) are read as "
                        "those watts, as Cycles renders them")
        L = L * BLENDER_WATTS
    normalized = watts or _normalize(prim, ctx)
    if kind == "SphereLight":
        r = float(light_input(prim, "radius", t, 0.5)) * scale
        point = bool(prim.GetAttribute("treatAsPoint").Get(t)) if prim.HasAttribute("treatAsPoint") else False
        shaped = prim.HasAPI(UsdLux.ShapingAPI) or prim.HasAttribute("inputs:shaping:cone:angle") \
            or prim.HasAttribute("shaping:cone:angle")
        cone = float(light_input(prim, "shaping:cone:angle", t, 180.0))
        # Normalized: flux pi I, and a point of flux Phi has intensity Phi / (4 pi). A point not
        # normalized: L W/sr (Arnold's and Houdini's point light). Else the sphere's L pi r^2.
        if normalized:
            intensity = L / 4.0
        elif point or r <= 0:
            intensity = L
        else:
            intensity = L * math.pi * r * r
        if shaped and cone < 90.0:
            softness = float(min(max(light_input(prim, "shaping:cone:softness", t, 0.0), 0.0), 1.0))
            frame = rigid(world) @ TURN_Z_TO_MINUS_Z
            if r > 0 and not point:
                ctx.warn("light", prim, "a shaped SphereLight renders as a point spot light (radius ignored)")
            if float(light_input(prim, "shaping:focus", t, 0.0)) != 0:
                ctx.warn("light", prim, "shaping:focus is ignored")
            return [("emitter", {
                "type": "spot", "intensity": _spectrum(intensity), "to_world": _transform(frame),
                "cutoff_angle": cone, "beam_width": max(cone * (1.0 - softness), 1e-3),
            })]
        if shaped and cone < 180.0:
            ctx.warn("light", prim, f"a cone of {cone} degrees is wider than a spot light's 90: a point light renders")
        if point or r <= 0:
            return [("emitter", {"type": "point", "intensity": _spectrum(intensity),
                                 "position": world[:3, 3].tolist()})]
        if not similar:
            ctx.warn("light", prim, "non-uniform scale on a SphereLight: its mean scale is used")
        Le = L / (4 * math.pi * r * r) if normalized else L
        return [("shape", {"type": "sphere", "center": world[:3, 3].tolist(), "radius": r,
                           "emitter": {"type": "area", "radiance": _spectrum(Le)}})]
    if kind == "DistantLight":
        E = L  # the irradiance facing it, whatever normalize and angle say (see the module docstring)
        if written_by_blender(ctx) and not _blender_legacy(ctx, prim):
            _note_once(ctx, "suns written by Blender (strength / 4) are read at 4 x intensity, as Blender reads them")
            E = L * BLENDER_SUN
        direction = -world[:3, 2]
        n = np.linalg.norm(direction)
        if not n > 0:
            ctx.warn("light", prim, "DistantLight has a degenerate transform; skipped")
            return []
        return [("emitter", {"type": "directional", "irradiance": _spectrum(E),
                             "direction": (direction / n).tolist()})]
    if kind in ("RectLight", "DiskLight", "CylinderLight"):
        return _area_light(ctx, prim, kind, world, L, normalized)
    if kind in ("DomeLight", "DomeLight_1"):
        return _dome(ctx, prim, kind, world, L)
    ctx.warn("light", prim, f"light type '{kind}' is not supported; skipped")
    return []


def _area_light(ctx, prim, kind, world, L, normalized: bool) -> list[tuple[str, dict]]:
    t = ctx.time
    ax = [float(np.linalg.norm(world[:3, i])) for i in range(3)]
    frame = rigid(world)
    if kind == "RectLight":
        w, h = float(light_input(prim, "width", t, 1.0)), float(light_input(prim, "height", t, 1.0))
        area = w * ax[0] * h * ax[1]
        shape = {"type": "rectangle",
                 "to_world": _transform(frame @ TURN_Z_TO_MINUS_Z @ np.diag([w * ax[0] / 2, h * ax[1] / 2, 1, 1]))}
        if light_input(prim, "texture:file", t, None):
            ctx.warn("light", prim, "RectLight texture is not supported; its colour is used")
    elif kind == "DiskLight":
        r = float(light_input(prim, "radius", t, 0.5))
        area = math.pi * r * r * ax[0] * ax[1]
        shape = {"type": "disk",
                 "to_world": _transform(frame @ TURN_Z_TO_MINUS_Z @ np.diag([r * ax[0], r * ax[1], 1, 1]))}
    else:
        r, length = float(light_input(prim, "radius", t, 0.5)), float(light_input(prim, "length", t, 1.0))
        rr = r * (ax[1] + ax[2]) / 2
        ll = length * ax[0]
        area = 2 * math.pi * rr * ll
        x = frame[:3, 0]
        c = frame[:3, 3]
        shape = {"type": "cylinder", "p0": (c - x * ll / 2).tolist(), "p1": (c + x * ll / 2).tolist(), "radius": rr}
        if prim.HasAttribute("treatAsLine") and prim.GetAttribute("treatAsLine").Get():
            ctx.warn("light", prim, "treatAsLine is ignored: the cylinder renders")
    if not area > 0 or not np.isfinite(area):
        ctx.warn("light", prim, f"{kind} has zero area; skipped")
        return []
    if prim.HasAPI(UsdLux.ShapingAPI):
        ctx.warn("light", prim, f"ShapingAPI on a {kind} is ignored")
    Le = L / area if normalized else L
    shape["emitter"] = {"type": "area", "radiance": _spectrum(Le)}
    return [("shape", shape)]


def dome_pole(ctx: Context, prim: Usd.Prim, kind: str) -> str:
    """The axis ("Y" or "Z") the dome's latlong pole lies on before its transform, by the USD rule:
    ``poleAxis`` where authored (or a ``DomeLight_1``'s fallback "scene": the stage's up axis),
    else +Y (a ``DomeLight``'s fixed orientation, whatever the stage's up axis)."""
    attr = prim.GetAttribute("poleAxis")
    pole = str(attr.Get()) if attr and (attr.HasAuthoredValue() or kind == "DomeLight_1") else "Y"
    if pole == "scene":
        pole = ctx.up_axis
    if pole not in ("Y", "Z"):
        ctx.warn("light", prim, f"poleAxis '{pole}' is not Y or Z; the pole is +Y")
        pole = "Y"
    return pole


def _dome(ctx, prim, kind, world, L) -> list[tuple[str, dict]]:
    frame = rigid(world)
    frame[:3, 3] = 0
    if dome_pole(ctx, prim, kind) == "Z":
        # The latlong map's pole is its local +Y: turn it onto +Z (rotate +90 degrees about X).
        # Mitsuba's envmap and USD's latlong (OpenEXR's) agree otherwise: pole +Y, centre +Z, +X at u = 1/4.
        frame = frame @ np.array([[1.0, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]])
    tex = light_input(prim, "texture:file", ctx.time, None)
    fmt = str(light_input(prim, "texture:format", ctx.time, "automatic"))
    if isinstance(tex, Sdf.AssetPath) and tex.path:
        path = tex.resolvedPath
        if fmt not in ("automatic", "latlong"):
            ctx.warn("light", prim, f"dome texture format '{fmt}' is not supported; a constant dome renders")
        elif not path:
            ctx.warn("texture", prim, f"dome texture '{tex.path}' not found; a constant dome renders")
        else:
            try:
                rgba, _ = read_rgba(path, linearize=True)
            except (ImageError, OSError, RuntimeError) as e:  # an unreadable image must not stop the load
                ctx.warn("texture", prim, f"dome texture '{tex.path}' cannot be read "
                                          f"({str(e).splitlines()[-1][:120] if str(e) else type(e).__name__}); "
                                          "a constant dome renders")
            else:
                scale = L.astype(np.float32)
                image = ImageSpec(("envmap", path, tuple(float(c) for c in scale)), rgba[..., :3] * scale)
                return [("environment", {"type": "envmap", "bitmap": image, "to_world": _transform(frame)})]
    return [("environment", {"type": "constant", "radiance": _spectrum(L)})]


def mesh_light_radiance(ctx: Context, prim: Usd.Prim, area: float) -> dict | None:
    """``MeshLightAPI`` (or LightAPI on a gprim): the radiance of the area emitter it makes."""
    L = radiance(ctx, prim)
    if _normalize(prim, ctx):
        if not area > 0:
            ctx.warn("light", prim, "mesh light has zero area; skipped")
            return None
        L = L / area
    if not (np.all(np.isfinite(L)) and np.any(L > 0)):
        ctx.warn("light", prim, f"mesh light has no power (radiance {_triple(L)}); not built")
        return None
    return _spectrum(L)
