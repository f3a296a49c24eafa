"""Blender lights to UsdLux, in the units of the UsdLux clarification proposal (docs/usd.md,
'Light units').

Cycles' units (docs/cycles.md, 'Light units') and what the proposal makes of them, on a stage in
metres:

=========  =====================================  ==================================================
Blender    Cycles                                 written
=========  =====================================  ==================================================
point      intensity P / (4 pi) W/sr              SphereLight, normalize, intensity P / pi (flux P;
                                                  as a point: radiant intensity intensity / 4)
spot       the point light's, inside the cone     the same, with ShapingAPI cone angle = spot size / 2,
                                                  softness giving the beam width of
                                                  :func:`spot_beam_width`
sun        irradiance E                           DistantLight, normalize, intensity E
area       radiance P / (pi A)                    RectLight or DiskLight, normalize, intensity P / pi,
                                                  world-space size (object scale baked in)
=========  =====================================  ==================================================

Blender's exposure and blackbody temperature are baked into intensity and colour, and colour
temperature is switched off explicitly (Blender's exporter leaves it on at 6500 K, which is not
white). With a unit scale ``s`` (metres per Blender unit) Cycles still falls off per Blender unit,
so intensities that fall off with distance are multiplied by ``s**2``.
"""

from __future__ import annotations

import math

from pxr import Gf, UsdGeom, UsdLux

from .camera import gf_matrix, without_scale


def _colour(data) -> Gf.Vec3f:
    c = [float(v) for v in data.color]
    if getattr(data, "use_temperature", False):
        c = [a * float(b) for a, b in zip(c, data.temperature_color, strict=True)]
    return Gf.Vec3f(*c)


def _common(light: UsdLux.BoundableLightBase | UsdLux.NonboundableLightBase, data, intensity: float,
            normalize: bool) -> None:
    light.CreateIntensityAttr(float(intensity) * 2.0 ** float(getattr(data, "exposure", 0.0)))
    light.CreateExposureAttr(0.0)
    light.CreateColorAttr(_colour(data))
    light.CreateNormalizeAttr(bool(normalize))
    light.CreateEnableColorTemperatureAttr(False)
    if not data.use_shadow:
        UsdLux.ShadowAPI.Apply(light.GetPrim()).CreateShadowEnableAttr(False)


def spot_beam_width(half: float, blend: float) -> float:
    """Mitsuba's ``beam_width`` (radians) for a Cycles spot of half angle ``half`` and ``blend``.

    Cycles fades its spot with ``smoothstep((cos t - cos h) / ((1 - cos h) blend))``; Mitsuba's
    ``spot`` fades linearly in angle from ``beam_width`` to ``cutoff_angle = h``. The two profiles
    cannot match pointwise; the beam width chosen makes them emit the same power:
    ``1 + (sin b - sin h) / (h - b) = (1 - cos h)(1 - blend / 2)`` (both sides are the integral of
    the profile over the cosine), solved by bisection (the left side grows with ``b``)."""
    if blend <= 0 or half <= 0:
        return half
    target = (1 - math.cos(half)) * (1 - blend / 2)
    lo, hi = 0.0, half
    for _ in range(60):
        b = (lo + hi) / 2
        power = 1 + (math.sin(b) - math.sin(half)) / (half - b)
        lo, hi = (b, hi) if power < target else (lo, b)
    return (lo + hi) / 2


def write(stage, path: str, obj, matrix, light_scale: float, warnings: list[str]) -> bool:
    """Write the light object ``obj`` at world matrix ``matrix``; False when it emits nothing."""
    data = obj.data
    if data.energy <= 0 or max(data.color) <= 0:
        return False
    xf = UsdGeom.Xform.Define(stage, path)
    xf.AddTransformOp().Set(gf_matrix(without_scale(matrix)))
    lpath = f"{path}/light"
    watts = float(data.energy)
    if data.type in ("POINT", "SPOT"):
        light = UsdLux.SphereLight.Define(stage, lpath)
        radius = float(data.shadow_soft_size)
        light.CreateRadiusAttr(radius)
        light.CreateTreatAsPointAttr(radius == 0.0)
        _common(light, data, watts / math.pi * light_scale, True)
        if data.type == "SPOT":
            shaping = UsdLux.ShapingAPI.Apply(light.GetPrim())
            half = float(data.spot_size) / 2
            shaping.CreateShapingConeAngleAttr(math.degrees(half))
            blend = min(max(float(data.spot_blend), 0.0), 1.0)
            beam = spot_beam_width(half, blend)
            shaping.CreateShapingConeSoftnessAttr(1.0 - beam / half if half > 0 else 0.0)
            if blend > 0:
                warnings.append(f"light '{obj.name}': spot blend {blend:g} (a smooth edge) is written as a "
                                f"linear edge from {math.degrees(beam):.1f} to {math.degrees(half):.1f} degrees "
                                "that emits the same power")
    elif data.type == "SUN":
        light = UsdLux.DistantLight.Define(stage, lpath)
        light.CreateAngleAttr(math.degrees(float(data.angle)))
        _common(light, data, watts, True)
    elif data.type == "AREA":
        _, _, scale = matrix.decompose()
        sx, sy = abs(float(scale.x)), abs(float(scale.y))
        width = float(data.size) * sx
        height = float(data.size if data.shape in ("SQUARE", "DISK") else data.size_y) * sy
        if width <= 0 or height <= 0:
            warnings.append(f"light '{obj.name}': skipped, its area is zero")
            return False
        if data.shape in ("DISK", "ELLIPSE"):
            light = UsdLux.DiskLight.Define(stage, lpath)
            if data.shape == "ELLIPSE" or abs(width - height) > 1e-6 * max(width, height):
                warnings.append(f"light '{obj.name}': an elliptic area light is written as a disk of equal area")
            light.CreateRadiusAttr(math.sqrt(width * height) / 2)
        else:
            light = UsdLux.RectLight.Define(stage, lpath)
            light.CreateWidthAttr(width)
            light.CreateHeightAttr(height)
        if data.normalize:
            _common(light, data, watts / math.pi * light_scale, True)
        else:  # Blender's power is then per square unit: the radiance is P / pi
            _common(light, data, watts / math.pi, False)
        if float(data.spread) < math.pi - 1e-4:
            warnings.append(f"light '{obj.name}': spread {math.degrees(data.spread):.0f} degrees is written as 180")
    else:
        warnings.append(f"light '{obj.name}': type {data.type} is not supported")
        stage.RemovePrim(path)
        return False
    for factor in ("diffuse_factor", "specular_factor"):
        if abs(float(getattr(data, factor, 1.0)) - 1.0) > 1e-6:
            warnings.append(f"light '{obj.name}': {factor.replace('_', ' ')} is ignored")
    return True
