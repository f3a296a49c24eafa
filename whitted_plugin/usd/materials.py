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

Textures are decoded by OpenImageIO (:mod:`.images`) and baked in linear values into a
:class:`~.specs.TextureSpec`: colour space (sRGB, raw, auto = what the file says), channel selection
(r, g, b, a, rgb), scale, bias and the value transforms (a cut-out threshold, the normal-map
encoding) are applied once, here. USD's st origin is the image's lower-left corner and Mitsuba's uv
origin its top-left, so every texture's ``to_uv`` flips v after the ``UsdTransform2d`` of its st
input. The result is plain data (:class:`~.specs.MaterialSpec`): :mod:`.build` makes the BSDFs.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from pxr import Sdf, Usd, UsdShade

from .images import ImageError, read_rgba
from .specs import ImageSpec, MaterialSpec, TextureSpec, VertexColorSpec, matrix
from .stage import Context

GREY = (0.18, 0.18, 0.18)  # UsdPreviewSurface's diffuseColor fallback
MIRROR_ROUGHNESS = 0.3  # no mirror ray at or above this roughness
WHITTED_ATTRS = ("diffuse", "specular", "exponent", "eta", "reflectivity", "transmittance", "fresnel")
WRAP = {"repeat": "repeat", "mirror": "mirror", "clamp": "clamp", "black": "clamp", "useMetadata": "repeat"}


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


def display_color_material(color, per_vertex: bool) -> MaterialSpec:
    """The material of an unbound gprim: its displayColor (constant or per vertex), else grey."""
    if per_vertex:
        return MaterialSpec("displayColor", {"type": "whitted_bsdf", "diffuse_reflectance": VertexColorSpec(),
                                             "specular_reflectance": rgb(0.0)}, uses_vertex_color=True)
    c = color if color is not None else GREY
    return MaterialSpec("displayColor", {"type": "whitted_bsdf", "diffuse_reflectance": rgb(c),
                                         "specular_reflectance": rgb(0.0)})


class MaterialTranslator:
    """Translates ``UsdShade.Material`` prims, caching materials, textures and decoded images."""

    def __init__(self, ctx: Context):
        self.ctx = ctx
        self.cache: dict[str, MaterialSpec | None] = {}
        self.textures: dict[tuple, tuple | None] = {}  # (prim, output, transform) -> (value, mean)
        self.images: dict[tuple, np.ndarray | None] = {}  # (file, linearize) -> RGBA float32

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
        return tex[1]

    def _colour(self, shader, name: str, default):
        """A colour input: an rgb dictionary, a :class:`TextureSpec` or a :class:`VertexColorSpec`."""
        src = self._source(shader, name)
        if src is None:
            return rgb(default)
        if src[0] == "value":
            return rgb(src[1])
        tex = self.texture(src[1], src[2])
        return rgb(default) if tex is None else tex[0]

    # --- textures -------------------------------------------------------------------------------

    def texture(self, shader: UsdShade.Shader, output: str, transform: tuple = ()) -> tuple | None:
        """A ``UsdUVTexture`` output (or a primvar reader) as (value, mean): the value a
        :class:`TextureSpec` (or a :class:`VertexColorSpec`, or an rgb dictionary for a primvar
        reader's fallback), the mean what a scalar input connected to it uses.

        ``transform`` maps the baked values (linear, channels last) before they are stored:
        ``("threshold", t)`` (1 where the first channel is >= t, else 0) or ``("encode_normal",)``
        (USD's [-1, 1] tangent-space normals to Mitsuba's 0..1 encoding). It is part of the texture's
        key, so equal transforms share a texture.
        """
        prim = shader.GetPrim()
        sid = shader.GetIdAttr().Get() if shader.GetIdAttr() else None
        if sid and str(sid).startswith("UsdPrimvarReader"):
            name = self._value(shader, "varname", "")
            if str(name) == "displayColor":
                vc = VertexColorSpec()
                return vc, vc.mean
            self.ctx.warn("primvar-reader", prim, f"primvar reader of '{name}' is not supported; fallback used")
            fb = self._value(shader, "fallback", None)
            return None if fb is None else (rgb(fb), float(np.mean(fb)))
        if sid != "UsdUVTexture":
            self.ctx.warn("shader", prim, f"shader id '{sid}' is not supported; its output is ignored")
            return None
        key = (str(prim.GetPath()), output, tuple(transform))
        if key in self.textures:
            return self.textures[key]
        fallback = np.array(self._value(shader, "fallback", (0.0, 0.0, 0.0, 1.0)), dtype=np.float64)
        fallback = np.resize(fallback, 4) if fallback.size < 4 else fallback[:4]
        scale = np.resize(np.array(self._value(shader, "scale", (1, 1, 1, 1)), dtype=np.float64), 4)
        bias = np.resize(np.array(self._value(shader, "bias", (0, 0, 0, 0)), dtype=np.float64), 4)
        file, space, pixels = self._load_image(shader)
        # A missing texture is its fallback value; a present one gets scale and bias.
        pixels = fallback.reshape(1, 1, 4) if pixels is None else pixels * scale + bias
        channel = {"r": [0], "g": [1], "b": [2], "a": [3], "rgb": [0, 1, 2]}.get(output, [0, 1, 2])
        data = pixels[..., channel]
        data = apply_transform(data, transform)
        data = np.ascontiguousarray(data.astype(np.float32))
        wrap_s = str(self._value(shader, "wrapS", "useMetadata"))
        wrap_t = str(self._value(shader, "wrapT", "useMetadata"))
        if "black" in (wrap_s, wrap_t):
            self.ctx.warn("wrap", prim, "wrap mode 'black' is approximated by 'clamp'")
        if wrap_s != wrap_t:
            self.ctx.warn("wrap", prim, f"wrapS '{wrap_s}' and wrapT '{wrap_t}' differ; wrapS is used")
        nearest = str(prim.GetAttribute("whitted:filter").Get() or "") == "nearest" \
            if prim.HasAttribute("whitted:filter") else False
        mean = float(data.mean())
        source = ("texture", file, space if file else None, tuple(channel), _floats(fallback) if not file else None,
                  _floats(scale) if file else None, _floats(bias) if file else None, tuple(transform))
        image = ImageSpec(source, data if data.shape[2] in (1, 3) else data[..., :1])
        tex = TextureSpec(str(prim.GetPath()), image, WRAP.get(wrap_s, "repeat"),
                          "nearest" if nearest else "bilinear", matrix(self._st_transform(shader)), mean)
        self.textures[key] = (tex, mean)
        return self.textures[key]

    def _load_image(self, shader: UsdShade.Shader) -> tuple[str | None, str, np.ndarray | None]:
        """(resolved file, colour space, pixels as linear RGBA float64), the pixels ``None`` (with a
        warning) when the file is missing or unreadable."""
        prim = shader.GetPrim()
        src = self._source(shader, "file")
        asset = src[1] if src and src[0] == "value" else None
        space = str(self._value(shader, "sourceColorSpace", "auto"))
        if not isinstance(asset, Sdf.AssetPath) or not asset.path:
            self.ctx.warn("texture", prim, "texture has no file; using its fallback")
            return None, space, None
        path = asset.resolvedPath or ""
        if not path or not Path(path).is_file():
            self.ctx.warn("texture", prim, f"texture file '{asset.path}' not found; using its fallback")
            return None, space, None
        if "<UDIM>" in asset.path:
            self.ctx.warn("texture", prim, "UDIM textures are not supported; using its fallback")
            return None, space, None
        # Decoded to linear for "sRGB" and "auto" when the file is sRGB-encoded (Mitsuba's rule: 8- and
        # 16-bit formats are, float formats are not); "raw" (or anything else) keeps the file's values.
        linearize = space in ("sRGB", "auto")
        key = (path, linearize)
        if key not in self.images:
            try:
                self.images[key] = read_rgba(path, linearize)[0]
            except (ImageError, OSError, RuntimeError) as e:  # any decoder failure means "unreadable"
                self.ctx.warn("texture", prim, f"texture '{asset.path}' cannot be read "
                                               f"({str(e).splitlines()[-1][:120] if str(e) else type(e).__name__});"
                                               " using its fallback")
                self.images[key] = None
        pixels = self.images[key]
        if pixels is None:
            return None, space, None
        return path, space, np.array(pixels, dtype=np.float64)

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

    def translate(self, material: UsdShade.Material) -> MaterialSpec | None:
        """The material, or ``None`` (with a warning) when it has no UsdPreviewSurface."""
        key = str(material.GetPath())
        if key not in self.cache:
            self.cache[key] = self._translate(material)
        return self.cache[key]

    def _translate(self, material: UsdShade.Material) -> MaterialSpec | None:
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

    def preview_surface(self, material_prim: Usd.Prim, shader: UsdShade.Shader) -> MaterialSpec:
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
            k = bsdf["reflectivity"]["value"] if _is_rgb(bsdf["reflectivity"]) else [s] * 3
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
        invalid = _check_whitted_bsdf(bsdf)
        if invalid:
            self.ctx.warn("material", material_prim, f"cannot be built ({invalid}); grey used")

        # Normal map, then cut-out, around the surface model.
        normal = self._source(shader, "normal")
        if normal is not None and normal[0] == "texture":
            tex = self.texture(normal[1], "rgb", transform=("encode_normal",))
            if tex is not None:
                bsdf = {"type": "normalmap", "normalmap": tex[0], "bsdf": bsdf}
        if threshold > 0:
            src = self._source(shader, "opacity")
            if src is not None and src[0] == "texture":
                tex = self.texture(src[1], src[2], transform=("threshold", threshold))
                mask = tex[0] if tex is not None else rgb(1.0)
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
                if tex is not None and tex[1] > 0:
                    emission = tex[0]
        uses_vc = isinstance(base, VertexColorSpec)
        return MaterialSpec(str(material_prim.GetPath()), bsdf, emission, self.uv_set(shader), transmissive, uses_vc,
                            whitted, invalid)

    def _whitted_overrides(self, material_prim: Usd.Prim, shader: UsdShade.Shader) -> dict:
        out = {}
        for prim in (material_prim, shader.GetPrim()):
            for name in WHITTED_ATTRS:
                for full in (f"whitted:{name}", f"inputs:whitted:{name}"):
                    attr = prim.GetAttribute(full)
                    if attr and attr.HasAuthoredValue():
                        out[name] = _plain(attr.Get(self.ctx.time))
        return out


def apply_transform(data: np.ndarray, transform: tuple) -> np.ndarray:
    """A texture's value transform (see :meth:`MaterialTranslator.texture`) on linear float64 values."""
    if not transform:
        return data
    if transform[0] == "threshold":
        return (data[..., :1] >= transform[1]).astype(np.float32)
    if transform[0] == "encode_normal":
        # USD tangent-space normals (after scale and bias, in [-1, 1]) -> Mitsuba's 0..1 encoding.
        return np.clip((data + 1.0) * 0.5, 0.0, 1.0)
    raise ValueError(f"unknown texture transform {transform!r}")


def _check_whitted_bsdf(bsdf: dict) -> str | None:
    """What ``whitted_bsdf`` would refuse in ``bsdf`` (its constructor's checks), or ``None``."""
    exponent, eta = bsdf.get("exponent", 32.0), bsdf.get("eta", 1.5)
    if exponent < 0:
        return f"whitted: 'exponent' must be >= 0, got {exponent}"
    if eta <= 0:
        return f"whitted: 'eta' must be > 0, got {eta}"
    return None


def _plain(value):
    """An authored value as plain Python (a Gf vector as a tuple of floats)."""
    if isinstance(value, (bool, int, float, str)):
        return value
    if hasattr(value, "__len__"):
        return tuple(float(c) for c in value)
    return float(value)


def _floats(a: np.ndarray) -> tuple[float, ...]:
    return tuple(float(x) for x in np.asarray(a).ravel())


def _is_rgb(value) -> bool:
    return isinstance(value, dict) and value.get("type") == "rgb"


def _mean_rgb(tex, default) -> list[float]:
    if _is_rgb(tex):
        return list(tex["value"])
    if isinstance(tex, (TextureSpec, VertexColorSpec)):
        return [tex.mean] * 3
    return list(default)


def _scaled(tex, k: float):
    """``k`` times a colour (constants are multiplied; textures are scaled; vertex colours are not)."""
    if _is_rgb(tex):
        return rgb([c * k for c in tex["value"]])
    if k == 1.0:
        return tex
    if isinstance(tex, TextureSpec):
        return tex.scaled(k)
    return tex  # mesh attributes are left unscaled
