"""Materials: ``UsdPreviewSurface`` (and its texture nodes) to the project's surface model.

Mapping (documented in the README's USD section):

* ``whitted_bsdf`` is the target: ``diffuse_reflectance`` = diffuseColor x (1 - metallic) x opacity,
  highlight colour = specularColor (specular workflow) or mix(F0(ior), diffuseColor, metallic),
  highlight exponent p = 2 / alpha^2 - 2 with alpha = roughness^2 (the Blinn-Phong exponent whose
  lobe matches a Beckmann/GGX lobe of that roughness, Walter et al. 2007), clamped to [1, 10000].
* Mirror rays for smooth surfaces: weight s = clamp(1 - roughness / 0.3, 0, 1). Metals
  (metallic >= 0.5) and the specular workflow reflect s x their specular colour; dielectrics
  reflect s x Fresnel(ior) (``fresnel = true``); clearcoat adds clearcoat x s(clearcoatRoughness).
* ``opacity < 1`` with ``opacityThreshold = 0`` is transmission: k_t = 1 - opacity, eta = ior,
  Fresnel on. ``opacityThreshold > 0`` is a cut-out (Mitsuba ``mask``, opacity >= threshold).
* ``emissiveColor`` makes the surface an area emitter of that radiance. ``normal`` maps wrap the
  BSDF in Mitsuba's ``normalmap``. ``doubleSided`` opaque gprims get ``twosided``.
* Project parameters: attributes ``whitted:diffuse``, ``whitted:specular`` (color3f),
  ``whitted:exponent``, ``whitted:eta`` (float), ``whitted:reflectivity``, ``whitted:transmittance``
  (color3f or float), ``whitted:fresnel`` (bool) on the Material prim or its surface shader
  override the values derived above, so an author can ask for Whitted's exact k_s, k_t, eta, p.
  ``whitted:filter = "nearest"`` on a ``UsdUVTexture`` selects nearest-texel lookups.

Textures are baked into Mitsuba bitmaps in linear values: colour space (sRGB, raw, auto = what
the file says), channel selection (r, g, b, a, rgb), scale and bias are applied once at load time.
USD's st origin is the image's lower-left corner and Mitsuba's uv origin its top-left, so every
texture's ``to_uv`` flips v after the ``UsdTransform2d`` of its st input.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pxr import Sdf, Usd, UsdShade

from .stage import Context

GREY = (0.18, 0.18, 0.18)  # UsdPreviewSurface's diffuseColor fallback
MIRROR_ROUGHNESS = 0.3  # no mirror ray at or above this roughness
WHITTED_ATTRS = ("diffuse", "specular", "exponent", "eta", "reflectivity", "transmittance", "fresnel")
WRAP = {"repeat": "repeat", "mirror": "mirror", "clamp": "clamp", "black": "clamp", "useMetadata": "repeat"}


@dataclass
class Material:
    """A translated material: its BSDF dictionary and what the gprim must provide."""

    name: str
    bsdf: dict
    emission: dict | None = None  # area emitter radiance (a texture dictionary)
    uv_set: str = "st"
    transmissive: bool = False
    uses_vertex_color: bool = False
    whitted: dict = field(default_factory=dict)  # the project parameters that were authored


def exponent_from_roughness(roughness: float) -> float:
    alpha = max(roughness * roughness, 1e-4)
    return float(min(max(2.0 / (alpha * alpha) - 2.0, 1.0), 10000.0))


def mirror_weight(roughness: float) -> float:
    return float(min(max(1.0 - roughness / MIRROR_ROUGHNESS, 0.0), 1.0))


def f0_from_ior(ior: float) -> float:
    return ((ior - 1.0) / (ior + 1.0)) ** 2


def rgb(value) -> dict:
    v = [float(c) for c in value] if hasattr(value, "__len__") else [float(value)] * 3
    return {"type": "rgb", "value": v[:3]}


def display_color_material(color, per_vertex: bool) -> Material:
    """The material of an unbound gprim: its displayColor (constant or per vertex), else grey."""
    if per_vertex:
        tex = {"type": "mesh_attribute", "name": "vertex_color"}
        return Material("displayColor", {"type": "whitted_bsdf", "diffuse_reflectance": tex,
                                         "specular_reflectance": rgb(0.0)}, uses_vertex_color=True)
    c = color if color is not None else GREY
    return Material("displayColor", {"type": "whitted_bsdf", "diffuse_reflectance": rgb(c),
                                     "specular_reflectance": rgb(0.0)})


class MaterialTranslator:
    """Translates ``UsdShade.Material`` prims, caching materials and baked textures."""

    def __init__(self, ctx: Context):
        self.ctx = ctx
        self.cache: dict[str, Material | None] = {}
        self.textures: dict[tuple, dict | None] = {}

    # --- inputs ---------------------------------------------------------------------------------

    def _source(self, shader: UsdShade.Shader, name: str):
        """('value', v), ('texture', shader, output) or None for an unauthored input."""
        inp = shader.GetInput(name)
        if not inp:
            return None
        attrs = inp.GetValueProducingAttributes()
        if not attrs:
            return None
        attr = attrs[0]
        if UsdShade.Output.IsOutput(attr):
            src = UsdShade.Shader(attr.GetPrim())
            return ("texture", src, UsdShade.Output(attr).GetBaseName())
        value = attr.Get(self.ctx.time)
        return None if value is None else ("value", value)

    def _value(self, shader, name: str, default):
        src = self._source(shader, name)
        if src is None:
            return default
        if src[0] == "value":
            return src[1]
        tex = self.texture(src[1], src[2])
        if tex is None:
            return default
        self.ctx.warn(f"textured:{name}", shader.GetPrim(),
                      f"a texture on '{name}' is used through its mean value (the model takes a constant)")
        return tex["_mean"]

    def _colour(self, shader, name: str, default):
        """A colour input as a Mitsuba texture dictionary (constant or baked bitmap)."""
        src = self._source(shader, name)
        if src is None:
            return rgb(default)
        if src[0] == "value":
            return rgb(src[1])
        tex = self.texture(src[1], src[2])
        return rgb(default) if tex is None else tex

    # --- textures -------------------------------------------------------------------------------

    def texture(self, shader: UsdShade.Shader, output: str, transform=None) -> dict | None:
        """A ``UsdUVTexture`` output (or a primvar reader) as a baked Mitsuba ``bitmap`` dictionary.

        The private key ``_mean`` holds the mean value; ``transform``, when given, maps the baked
        values (numpy, linear, channels last) before the bitmap is made.
        """
        prim = shader.GetPrim()
        sid = shader.GetIdAttr().Get() if shader.GetIdAttr() else None
        if sid and str(sid).startswith("UsdPrimvarReader"):
            name = self._value(shader, "varname", "")
            if str(name) == "displayColor":
                return {"type": "mesh_attribute", "name": "vertex_color", "_mean": 0.5, "_vertex_color": True}
            self.ctx.warn("primvar-reader", prim, f"primvar reader of '{name}' is not supported; fallback used")
            fb = self._value(shader, "fallback", None)
            return None if fb is None else {**rgb(fb), "_mean": float(np.mean(fb))}
        if sid != "UsdUVTexture":
            self.ctx.warn("shader", prim, f"shader id '{sid}' is not supported; its output is ignored")
            return None
        key = (str(prim.GetPath()), output, id(transform) if transform else None)
        if key in self.textures:
            return self.textures[key]
        fallback = np.array(self._value(shader, "fallback", (0.0, 0.0, 0.0, 1.0)), dtype=np.float64)
        fallback = np.resize(fallback, 4) if fallback.size < 4 else fallback[:4]
        scale = np.resize(np.array(self._value(shader, "scale", (1, 1, 1, 1)), dtype=np.float64), 4)
        bias = np.resize(np.array(self._value(shader, "bias", (0, 0, 0, 0)), dtype=np.float64), 4)
        pixels = self._load_image(shader)
        # A missing texture is its fallback value; a present one gets scale and bias.
        pixels = fallback.reshape(1, 1, 4) if pixels is None else pixels * scale + bias
        channel = {"r": [0], "g": [1], "b": [2], "a": [3], "rgb": [0, 1, 2]}.get(output, [0, 1, 2])
        data = pixels[..., channel]
        if transform is not None:
            data = transform(data)
        import mitsuba as mi

        data = np.ascontiguousarray(data.astype(np.float32))
        wrap_s = str(self._value(shader, "wrapS", "useMetadata"))
        wrap_t = str(self._value(shader, "wrapT", "useMetadata"))
        if "black" in (wrap_s, wrap_t):
            self.ctx.warn("wrap", prim, "wrap mode 'black' is approximated by 'clamp'")
        if wrap_s != wrap_t:
            self.ctx.warn("wrap", prim, f"wrapS '{wrap_s}' and wrapT '{wrap_t}' differ; wrapS is used")
        nearest = str(prim.GetAttribute("whitted:filter").Get() or "") == "nearest" \
            if prim.HasAttribute("whitted:filter") else False
        tex = {
            "type": "bitmap",
            "bitmap": mi.Bitmap(data if data.shape[2] in (1, 3) else data[..., :1]),
            "raw": True,
            "wrap_mode": WRAP.get(wrap_s, "repeat"),
            "filter_type": "nearest" if nearest else "bilinear",
            "to_uv": mi.ScalarTransform3f(self._st_transform(shader).tolist()),
            "_mean": float(data.mean()),
        }
        self.textures[key] = tex
        return tex

    def _load_image(self, shader: UsdShade.Shader) -> np.ndarray | None:
        """The texture's pixels as linear RGBA floats, or ``None`` (with a warning) if unreadable."""
        prim = shader.GetPrim()
        src = self._source(shader, "file")
        asset = src[1] if src and src[0] == "value" else None
        if not isinstance(asset, Sdf.AssetPath) or not asset.path:
            self.ctx.warn("texture", prim, "texture has no file; using its fallback")
            return None
        path = asset.resolvedPath or ""
        if not path or not Path(path).is_file():
            self.ctx.warn("texture", prim, f"texture file '{asset.path}' not found; using its fallback")
            return None
        if "<UDIM>" in asset.path:
            self.ctx.warn("texture", prim, "UDIM textures are not supported; using its fallback")
            return None
        import mitsuba as mi

        try:
            bmp = mi.Bitmap(path)
        except Exception as e:  # any decoder failure means "unreadable"
            self.ctx.warn("texture", prim, f"texture '{asset.path}' cannot be read ({str(e).splitlines()[-1][:120]});"
                                           " using its fallback")
            return None
        space = str(self._value(shader, "sourceColorSpace", "auto"))
        linearise = space == "sRGB" or (space == "auto" and bmp.srgb_gamma())
        bmp = bmp.convert(mi.Bitmap.PixelFormat.RGBA, mi.Struct.Type.Float32, srgb_gamma=False) if linearise \
            else _as_rgba(bmp)
        arr = np.array(bmp, dtype=np.float64)
        if arr.ndim == 2:
            arr = arr[..., None]
        return arr

    def _st_transform(self, shader: UsdShade.Shader) -> np.ndarray:
        """USD st -> Mitsuba uv: the UsdTransform2d chain of the st input, then the v flip."""
        m = np.eye(3)
        src = self._source(shader, "st")
        seen = 0
        while src is not None and src[0] == "texture" and seen < 8:
            node = src[1]
            seen += 1
            if node.GetIdAttr().Get() != "UsdTransform2d":
                break
            s = np.resize(np.array(self._value(node, "scale", (1, 1)), dtype=np.float64), 2)
            rot = math.radians(float(self._value(node, "rotation", 0.0)))
            t = np.resize(np.array(self._value(node, "translation", (0, 0)), dtype=np.float64), 2)
            # UsdTransform2d: st' = R (S st) + t, R counter-clockwise.
            c, si = math.cos(rot), math.sin(rot)
            node_m = np.array([[c * s[0], -si * s[1], t[0]], [si * s[0], c * s[1], t[1]], [0, 0, 1]])
            m = m @ node_m
            src = self._source(node, "in")
        flip = np.array([[1.0, 0, 0], [0, -1, 1], [0, 0, 1]])
        return flip @ m

    def uv_set(self, shader: UsdShade.Shader) -> str:
        """The primvar name the textures of ``shader`` read (the first primvar reader found)."""
        stack, seen = [shader], set()
        while stack:
            node = stack.pop()
            if node.GetPath() in seen:
                continue
            seen.add(node.GetPath())
            if str(node.GetIdAttr().Get() or "") == "UsdPrimvarReader_float2":
                name = self._value(node, "varname", "st")
                return str(name) if name else "st"
            for inp in node.GetInputs():
                for attr in inp.GetValueProducingAttributes():
                    if UsdShade.Output.IsOutput(attr):
                        stack.append(UsdShade.Shader(attr.GetPrim()))
        return "st"

    # --- materials ------------------------------------------------------------------------------

    def translate(self, material: UsdShade.Material) -> Material | None:
        """The material, or ``None`` (with a warning) when it has no UsdPreviewSurface."""
        key = str(material.GetPath())
        if key not in self.cache:
            self.cache[key] = self._translate(material)
        return self.cache[key]

    def _translate(self, material: UsdShade.Material) -> Material | None:
        prim = material.GetPrim()
        shader = material.ComputeSurfaceSource()[0]
        if not shader:
            outputs = [o.GetBaseName() for o in material.GetOutputs()]
            if any(o.startswith("mtlx:") for o in outputs):
                self.ctx.warn("material", prim, "MaterialX-only material is not supported; displayColor used")
            else:
                self.ctx.warn("material", prim, "material has no surface shader; displayColor used")
            return None
        sid = str(shader.GetIdAttr().Get() or "")
        if sid != "UsdPreviewSurface":
            self.ctx.warn("material", prim, f"surface shader id '{sid}' is not supported; displayColor used")
            return None
        return self.preview_surface(prim, shader)

    def preview_surface(self, material_prim: Usd.Prim, shader: UsdShade.Shader) -> Material:
        v = self._value
        metallic = float(v(shader, "metallic", 0.0))
        roughness = float(min(max(v(shader, "roughness", 0.5), 0.0), 1.0))
        ior = float(v(shader, "ior", 1.5))
        ior = ior if ior > 0 else 1.5
        opacity = float(min(max(v(shader, "opacity", 1.0), 0.0), 1.0))
        threshold = float(v(shader, "opacityThreshold", 0.0))
        specular_wf = int(v(shader, "useSpecularWorkflow", 0)) == 1
        clearcoat = float(v(shader, "clearcoat", 0.0))
        coat_rough = float(v(shader, "clearcoatRoughness", 0.01))
        base = self._colour(shader, "diffuseColor", GREY)
        base_mean = _mean_rgb(base, GREY)
        s = mirror_weight(roughness)
        transmissive = opacity < 1.0 and threshold <= 0.0
        f0 = f0_from_ior(ior)

        bsdf: dict = {"type": "whitted_bsdf", "exponent": exponent_from_roughness(roughness), "eta": ior}
        if specular_wf:
            spec = self._colour(shader, "specularColor", (0.0, 0.0, 0.0))
            bsdf["diffuse_reflectance"] = base
            bsdf["specular_reflectance"] = spec
            bsdf["reflectivity"] = _scaled(spec, s)
            bsdf["fresnel"] = False
        else:
            m = min(max(metallic, 0.0), 1.0)
            bsdf["diffuse_reflectance"] = _scaled(base, 1.0 - m)
            spec_rgb = [f0 * (1 - m) + c * m for c in base_mean]
            bsdf["specular_reflectance"] = rgb(spec_rgb)
            if m >= 0.5:
                bsdf["fresnel"] = False
                bsdf["reflectivity"] = rgb([c * s for c in spec_rgb])
            else:
                bsdf["fresnel"] = True
                bsdf["reflectivity"] = rgb(s)
        if clearcoat > 0:
            coat = clearcoat * mirror_weight(coat_rough)
            k = bsdf["reflectivity"]["value"] if bsdf["reflectivity"].get("type") == "rgb" else [s] * 3
            if bsdf["fresnel"]:
                bsdf["reflectivity"] = rgb([max(c, coat) for c in k])
            else:
                bsdf["reflectivity"] = rgb([min(1.0, c + coat * f0) for c in k])
        if transmissive:
            bsdf["diffuse_reflectance"] = _scaled(bsdf["diffuse_reflectance"], opacity)
            bsdf["transmittance"] = rgb(1.0 - opacity)
            bsdf["reflectivity"] = rgb(1.0)  # glass reflects by Fresnel, however rough
            bsdf["fresnel"] = True

        whitted = self._whitted_overrides(material_prim, shader)
        for name, value in whitted.items():
            key = {"diffuse": "diffuse_reflectance", "specular": "specular_reflectance"}.get(name, name)
            if name in ("exponent", "eta"):
                bsdf[key] = float(value)
            elif name == "fresnel":
                bsdf[key] = bool(value)
            else:
                bsdf[key] = rgb(value)
        if "transmittance" in whitted:
            transmissive = max(bsdf["transmittance"]["value"]) > 0

        # Normal map, then cut-out, around the surface model.
        normal = self._source(shader, "normal")
        if normal is not None and normal[0] == "texture":
            tex = self.texture(normal[1], "rgb", transform=_encode_normal)
            if tex is not None:
                bsdf = {"type": "normalmap", "normalmap": _public(tex), "bsdf": bsdf}
        if threshold > 0:
            src = self._source(shader, "opacity")
            if src is not None and src[0] == "texture":
                tex = self.texture(src[1], src[2], transform=_Threshold(threshold))
                mask = _public(tex) if tex is not None else rgb(1.0)
            else:
                mask = rgb(1.0 if opacity >= threshold else 0.0)
            bsdf = {"type": "mask", "opacity": mask, "bsdf": bsdf}
        emission = None
        src = self._source(shader, "emissiveColor")
        if src is not None:
            if src[0] == "value" and max(float(c) for c in src[1]) > 0:
                emission = rgb(src[1])
            elif src[0] == "texture":
                tex = self.texture(src[1], src[2])
                if tex is not None and tex["_mean"] > 0:
                    emission = _public(tex)
        uses_vc = bool(base.get("_vertex_color"))
        return Material(str(material_prim.GetPath()), _strip(bsdf), emission, self.uv_set(shader),
                        transmissive, uses_vc, whitted)

    def _whitted_overrides(self, material_prim: Usd.Prim, shader: UsdShade.Shader) -> dict:
        out = {}
        for prim in (material_prim, shader.GetPrim()):
            for name in WHITTED_ATTRS:
                for full in (f"whitted:{name}", f"inputs:whitted:{name}"):
                    attr = prim.GetAttribute(full)
                    if attr and attr.HasAuthoredValue():
                        out[name] = attr.Get(self.ctx.time)
        return out


class _Threshold:
    def __init__(self, threshold: float):
        self.threshold = threshold

    def __call__(self, data: np.ndarray) -> np.ndarray:
        return (data[..., :1] >= self.threshold).astype(np.float32)


def _encode_normal(data: np.ndarray) -> np.ndarray:
    """USD tangent-space normals (after scale and bias, in [-1, 1]) -> Mitsuba's 0..1 encoding."""
    return np.clip((data + 1.0) * 0.5, 0.0, 1.0)


def _as_rgba(bmp):
    import mitsuba as mi

    return bmp.convert(mi.Bitmap.PixelFormat.RGBA, mi.Struct.Type.Float32, srgb_gamma=bmp.srgb_gamma())


def _public(tex: dict) -> dict:
    return {k: v for k, v in tex.items() if not k.startswith("_")}


def _strip(d):
    if isinstance(d, dict):
        return {k: _strip(v) for k, v in d.items() if not k.startswith("_")}
    return d


def _mean_rgb(tex: dict, default) -> list[float]:
    if tex.get("type") == "rgb":
        return list(tex["value"])
    if "_mean" in tex:
        return [tex["_mean"]] * 3
    return list(default)


def _scaled(tex: dict, k: float) -> dict:
    """``k`` times a colour texture dictionary (constants are multiplied; bitmaps get a ``scale``)."""
    if tex.get("type") == "rgb":
        return rgb([c * k for c in tex["value"]])
    if k == 1.0:
        return tex
    out = dict(tex)
    if out.get("type") == "bitmap":
        import mitsuba as mi

        arr = np.array(out["bitmap"], dtype=np.float32) * k
        out["bitmap"] = mi.Bitmap(np.ascontiguousarray(arr))
        if "_mean" in out:
            out["_mean"] = out["_mean"] * k
        return out
    return out  # mesh attributes are left unscaled
