"""Materials: ``UsdPreviewSurface``, MaterialX surfaces (and their texture nodes) to Mitsuba BSDFs.

Mapping (documented in docs/usd.md, "Materials as Cycles reads them"):

* An opaque metallic-workflow ``UsdPreviewSurface`` without ``whitted:*`` parameters is read as
  Cycles reads it (Blender's USD importer makes it a Principled BSDF): :func:`principled_bsdf`, a
  ``diffuse`` base under a GGX dielectric layer of F0 from ``ior`` (scaled by Blender's non-standard
  ``inputs:specular``, its Specular IOR Level, when authored), the base scaled by one minus the
  layer's albedo; metals are conductors of their base colour. ``clearcoat`` is warned and left out.
* MaterialX ``ND_standard_surface_surfaceshader`` and ``ND_open_pbr_surface_surfaceshader`` are the
  same model (:mod:`.materialx` names their inputs and reads their defaults from the ``MaterialX``
  package); ``ND_UsdPreviewSurface_surfaceshader`` is a ``UsdPreviewSurface``. Image nodes
  (``ND_image_*``, ``ND_UsdUVTexture_23``) are textures; constant and dot nodes are looked through.
* Otherwise (``whitted:*`` authored, the specular workflow, ``opacity < 1`` as transmission) the
  seed's ``whitted_bsdf``: ``diffuse_reflectance`` = diffuseColor x (1 - metallic) x opacity,
  highlight colour = specularColor (specular workflow) or mix(F0(ior), diffuseColor, metallic),
  highlight exponent p = 2 / alpha^2 - 2 with alpha = roughness^2 (the Blinn-Phong exponent whose
  lobe matches a Beckmann/GGX lobe of that roughness, Walter et al. 2007), clamped to [1, 10000];
  mirror rays of weight s = clamp(1 - roughness / 0.3, 0, 1): metals (metallic >= 0.5) and the
  specular workflow reflect s x their specular colour, dielectrics s x Fresnel(ior)
  (``fresnel = true``); clearcoat adds clearcoat x s(clearcoatRoughness). ``opacity < 1`` with
  ``opacityThreshold = 0`` is transmission: k_t = 1 - opacity, eta = ior, Fresnel on.
* Project parameters: attributes ``whitted:diffuse``, ``whitted:specular`` (color3f),
  ``whitted:exponent``, ``whitted:eta`` (float), ``whitted:reflectivity``, ``whitted:transmittance``
  (color3f or float), ``whitted:fresnel`` (bool) on the Material prim or its surface shader
  override the values derived above, so an author can ask for Whitted's exact k_s, k_t, eta, p;
  ``whitted:glossy`` (bool) is ``whitted_bsdf``'s ``glossy_reflection`` (the Phong lobe spawns glossy
  rays, docs/glossy.md).
  ``whitted:filter = "nearest"`` on a ``UsdUVTexture`` selects nearest-texel lookups.
* Around either model: ``opacityThreshold > 0`` is a cut-out (Mitsuba ``mask``, opacity >=
  threshold), ``normal`` maps wrap the BSDF in Mitsuba's ``normalmap``, ``emissiveColor`` makes the
  surface an area emitter of that radiance; ``doubleSided`` opaque gprims get ``twosided``.

Textures are decoded by OpenImageIO (:mod:`.images`) and baked in linear values into a
:class:`~.specs.TextureSpec`: colour space (sRGB, raw, auto = what the file says), channel selection
(r, g, b, a, rgb), scale, bias and the value transforms (a cut-out threshold, the normal-map
encoding) are applied once, here. USD's st origin is the image's lower-left corner and Mitsuba's uv
origin its top-left, so every texture's ``to_uv`` flips v after the ``UsdTransform2d`` of its st
input. The result is plain data (:class:`~.specs.MaterialSpec`): :mod:`.build` makes the BSDFs.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from pxr import Sdf, Usd, UsdShade

from . import materialx
from .images import ImageError, asset_exists, read_rgba
from .specs import ImageSpec, MaterialSpec, TextureSpec, VertexColorSpec, matrix
from .stage import Context

GREY = (0.18, 0.18, 0.18)  # UsdPreviewSurface's diffuseColor fallback
MIRROR_ROUGHNESS = 0.3  # no mirror ray at or above this roughness
SURFACE_IDS = ("UsdPreviewSurface", materialx.PREVIEW_SURFACE, *materialx.SURFACES)  # the surfaces read
WHITTED_ATTRS = ("diffuse", "specular", "exponent", "eta", "reflectivity", "transmittance", "fresnel", "glossy")
WRAP = {"repeat": "repeat", "mirror": "mirror", "clamp": "clamp", "black": "clamp", "useMetadata": "repeat",
        **materialx.WRAP}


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

    def _source(self, shader: UsdShade.Shader, name: str, seen: int = 0):
        """('value', v), ('texture', shader, output) or None for an unauthored input (MaterialX
        constant and dot nodes are looked through)."""
        inp = shader.GetInput(name)
        if not inp:
            return None
        attrs = inp.GetValueProducingAttributes()
        if not attrs:
            return None
        attr = attrs[0]
        if UsdShade.Output.IsOutput(attr):
            src = UsdShade.Shader(attr.GetPrim())
            through = materialx.pass_through(str(src.GetIdAttr().Get() or ""))
            if through is not None and seen < 8:  # a constant or dot node: its input's source
                return self._source(src, through, seen + 1)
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
        sid = str(sid or "")
        if not (materialx.is_usd_texture(sid) or materialx.is_image(sid)):
            self.ctx.warn("shader", prim, f"shader id '{sid}' is not supported; its output is ignored")
            return None
        key = (str(prim.GetPath()), output, tuple(transform))
        if key in self.textures:
            return self.textures[key]
        names = materialx.image_inputs(sid)
        fallback = np.array(self._value(shader, names["fallback"], (0.0, 0.0, 0.0, 1.0)), dtype=np.float64)
        fallback = np.resize(fallback, 4) if fallback.size < 4 else fallback[:4]
        scale = np.resize(np.array(self._value(shader, "scale", (1, 1, 1, 1)), dtype=np.float64), 4)
        bias = np.resize(np.array(self._value(shader, "bias", (0, 0, 0, 0)), dtype=np.float64), 4)
        file, space, pixels = self._load_image(shader, sid)
        # A missing texture is its fallback value; a present one gets scale and bias.
        pixels = fallback.reshape(1, 1, 4) if pixels is None else pixels * scale + bias
        channel = materialx.image_channels(sid) if materialx.is_image(sid) else \
            {"r": [0], "g": [1], "b": [2], "a": [3], "rgb": [0, 1, 2]}.get(output, [0, 1, 2])
        data = pixels[..., channel]
        data = apply_transform(data, transform)
        data = np.ascontiguousarray(data.astype(np.float32))
        wrap_s = str(self._value(shader, names["wrapS"], "useMetadata"))
        wrap_t = str(self._value(shader, names["wrapT"], "useMetadata"))
        for mode in {"black", "constant"} & {wrap_s, wrap_t}:
            self.ctx.warn("wrap", prim, f"wrap mode '{mode}' is approximated by 'clamp'")
        if wrap_s != wrap_t:
            self.ctx.warn("wrap", prim, f"wrapS '{wrap_s}' and wrapT '{wrap_t}' differ; wrapS is used")
        nearest = str(prim.GetAttribute("whitted:filter").Get() or "") == "nearest" \
            if prim.HasAttribute("whitted:filter") else str(self._value(shader, names["filter"], "")) == "closest"
        mean = float(data.mean())
        source = ("texture", file, space if file else None, tuple(channel), _floats(fallback) if not file else None,
                  _floats(scale) if file else None, _floats(bias) if file else None, tuple(transform))
        image = ImageSpec(source, data if data.shape[2] in (1, 3) else data[..., :1])
        tex = TextureSpec(str(prim.GetPath()), image, WRAP.get(wrap_s, "repeat"),
                          "nearest" if nearest else "bilinear", matrix(self._st_transform(shader, names["st"])), mean)
        self.textures[key] = (tex, mean)
        return self.textures[key]

    def _load_image(self, shader: UsdShade.Shader, sid: str) -> tuple[str | None, str, np.ndarray | None]:
        """(resolved file, colour space, pixels as linear RGBA float64), the pixels ``None`` (with a
        warning) when the file is missing or unreadable. The colour space is UsdUVTexture's
        ``sourceColorSpace``, else the file input's ``colorSpace`` (MaterialX)."""
        prim = shader.GetPrim()
        src = self._source(shader, "file")
        asset = src[1] if src and src[0] == "value" else None
        file_input = shader.GetInput("file")
        space = str(self._value(shader, "sourceColorSpace", "") or materialx.colour_space(
            str(file_input.GetAttr().GetColorSpace() or "") if file_input else "", sid))
        if not isinstance(asset, Sdf.AssetPath) or not asset.path:
            self.ctx.warn("texture", prim, "texture has no file; using its fallback")
            return None, space, None
        path = asset.resolvedPath or ""
        if not asset_exists(path):  # a file, or an asset the resolver opens (inside a .usdz, say)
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

    def _st_transform(self, shader: UsdShade.Shader, st: str = "st") -> np.ndarray:
        """USD st -> Mitsuba uv: the UsdTransform2d chain of the ``st`` input, then the v flip (MaterialX
        texture coordinates have USD's origin too)."""
        m = np.eye(3)
        src = self._source(shader, st)
        seen = 0
        while src is not None and src[0] == "texture" and seen < 8:
            node = src[1]
            seen += 1
            if str(node.GetIdAttr().Get() or "") not in ("UsdTransform2d", "ND_UsdTransform2d"):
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
            node_id = str(node.GetIdAttr().Get() or "")
            if node_id == "UsdPrimvarReader_float2":
                name = self._value(node, "varname", "st")
                return str(name) if name else "st"
            if node_id in materialx.TEXCOORD_READERS:
                name_input = materialx.TEXCOORD_READERS[node_id]
                name = self._value(node, name_input, "st") if name_input else "st"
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
        # MaterialX when authored and supported, else the universal surface (a preview of it, often).
        shader = material.ComputeSurfaceSource("mtlx")[0]
        universal = material.ComputeSurfaceSource()[0]
        if shader and universal and str(shader.GetIdAttr().Get() or "") not in SURFACE_IDS:
            shader = universal
        if not shader:
            outputs = [o.GetBaseName() for o in material.GetOutputs()]
            where = " (its MaterialX output is not connected)" if any(o.startswith("mtlx:") for o in outputs) else ""
            self.ctx.warn("material", prim, f"material has no surface shader{where}; displayColor used")
            return None
        sid = str(shader.GetIdAttr().Get() or "")
        if sid in materialx.SURFACES:
            return self.materialx_surface(prim, shader, sid)
        if sid not in SURFACE_IDS:
            self.ctx.warn("material", prim, f"surface shader id '{sid}' is not supported; displayColor used")
            return None
        return self.preview_surface(prim, shader)

    def preview_surface(self, material_prim: Usd.Prim, shader: UsdShade.Shader) -> MaterialSpec:
        """The surface of a ``UsdPreviewSurface``: as Cycles reads it (:func:`principled_bsdf`) for an
        opaque metallic-workflow surface without ``whitted:*`` parameters, else the seed's model."""
        v = self._value
        whitted = self._whitted_overrides(material_prim, shader)
        opacity = float(min(max(v(shader, "opacity", 1.0), 0.0), 1.0))
        threshold = float(v(shader, "opacityThreshold", 0.0))
        if whitted or int(v(shader, "useSpecularWorkflow", 0)) == 1 or (opacity < 1.0 and threshold <= 0.0):
            return self.whitted_surface(material_prim, shader, whitted)
        if float(v(shader, "clearcoat", 0.0)) > 0:
            self.ctx.warn("clearcoat", material_prim, "clearcoat is not modelled; the surface under it is used")
        ior = float(v(shader, "ior", 1.5))
        # Blender's exporter writes its Specular IOR Level as the non-standard input 'specular'.
        level = float(v(shader, "specular", 0.5)) if shader.GetInput("specular") else 0.5
        base = self._colour(shader, "diffuseColor", GREY)
        bsdf = principled_bsdf(base, float(v(shader, "metallic", 0.0)), float(v(shader, "roughness", 0.5)),
                               ior if ior > 0 else 1.5, level)
        return self._finish(material_prim, shader, bsdf, {}, None, False, threshold, opacity,
                            isinstance(base, VertexColorSpec))

    def whitted_surface(self, material_prim: Usd.Prim, shader: UsdShade.Shader, whitted: dict) -> MaterialSpec:
        """The seed's model (``whitted_bsdf``) derived from the preview surface, ``whitted`` (the
        authored ``whitted:*`` parameters) replacing the derived values."""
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

        for name, value in whitted.items():
            key = {"diffuse": "diffuse_reflectance", "specular": "specular_reflectance",
                   "glossy": "glossy_reflection"}.get(name, name)
            if name in ("exponent", "eta"):
                bsdf[key] = float(value)
            elif name in ("fresnel", "glossy"):
                bsdf[key] = bool(value)
            else:
                bsdf[key] = rgb(value)
        if "transmittance" in whitted:
            transmissive = max(bsdf["transmittance"]["value"]) > 0
        invalid = _check_whitted_bsdf(bsdf)
        if invalid:
            self.ctx.warn("material", material_prim, f"cannot be built ({invalid}); grey used")
        return self._finish(material_prim, shader, bsdf, whitted, invalid, transmissive, threshold, opacity,
                            isinstance(base, VertexColorSpec))

    def _finish(self, material_prim: Usd.Prim, shader: UsdShade.Shader, bsdf: dict, whitted: dict,
                invalid: str | None, transmissive: bool, threshold: float, opacity: float,
                uses_vc: bool) -> MaterialSpec:
        """The material around the surface model ``bsdf``: normal map, cut-out and emission."""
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
        return MaterialSpec(str(material_prim.GetPath()), bsdf, emission, self.uv_set(shader), transmissive, uses_vc,
                            whitted, invalid)

    def materialx_surface(self, material_prim: Usd.Prim, shader: UsdShade.Shader, sid: str) -> MaterialSpec:
        """A MaterialX standard_surface or OpenPBR surface as the Principled model (:func:`principled_bsdf`):
        base colour x base weight, metalness, specular roughness, IOR and weight (as Cycles' Specular
        IOR Level: F0 scaled by the weight), transmission as a smooth dielectric blended in, emission
        weight x colour. Defaults are the MaterialX node definition's."""
        names, dflt = materialx.SURFACES[sid], materialx.defaults(sid)

        def value(role: str) -> float:
            return float(self._value(shader, names[role], dflt[names[role]]))

        def colour(role: str, weight: str):
            c = self._colour(shader, names[role], dflt[names[role]])
            return _scaled(c, value(weight))

        for name in materialx.UNMODELLED[sid]:
            if float(self._value(shader, name, dflt.get(name, 0.0))) != 0.0:
                self.ctx.warn(f"materialx:{name}", material_prim,
                              f"'{name}' is not modelled; the surface without it is used")
        opacity = self._value(shader, names["opacity"], dflt[names["opacity"]])
        if min(np.atleast_1d(np.asarray(opacity, dtype=np.float64))) < 1.0:
            self.ctx.warn("materialx:opacity", material_prim, "opacity below 1 is not modelled; the surface is opaque")
        if self._source(shader, "normal") is not None or self._source(shader, "geometry_normal") is not None:
            self.ctx.warn("materialx:normal", material_prim, "normal inputs are not supported; the geometry's used")
        base = colour("base_color", "base_weight")
        ior = value("ior")
        bsdf = principled_bsdf(base, value("metalness"), value("roughness"), ior if ior > 0 else 1.5,
                               0.5 * value("specular"))
        transmission = min(max(value("transmission"), 0.0), 1.0)
        if transmission > 0:
            glass = {"type": "dielectric", "int_ior": ior if ior > 0 else 1.5, "ext_ior": 1.0}
            bsdf = glass if transmission >= 1 else {"type": "blendbsdf", "weight": transmission, "bsdf_0": bsdf,
                                                    "bsdf_1": glass}
        emission = colour("emission_color", "emission") if value("emission") > 0 else None
        if _is_rgb(emission) and max(emission["value"]) <= 0:
            emission = None
        return MaterialSpec(str(material_prim.GetPath()), bsdf, emission, self.uv_set(shader), transmission > 0,
                            isinstance(base, VertexColorSpec))

    def _whitted_overrides(self, material_prim: Usd.Prim, shader: UsdShade.Shader) -> dict:
        out = {}
        for prim in (material_prim, shader.GetPrim()):
            for name in WHITTED_ATTRS:
                for full in (f"whitted:{name}", f"inputs:whitted:{name}"):
                    attr = prim.GetAttribute(full)
                    if attr and attr.HasAuthoredValue():
                        out[name] = _plain(attr.Get(self.ctx.time))
        return out


def principled_bsdf(base, metallic: float, roughness: float, ior: float, level: float = 0.5) -> dict:
    """A Principled BSDF as Cycles builds it from a ``UsdPreviewSurface`` (Blender's importer), in
    Mitsuba's BSDFs.

    Cycles lays a GGX dielectric specular layer of F0 = F0(ior) x 2 ``level`` (its Specular IOR
    Level; 0.5 keeps F0(ior)) over a Lambertian ``base`` and scales the base by one minus the
    layer's albedo E. Here the sum ``(1 - E) base / pi + specular`` is a ``blendbsdf`` of weight E
    between ``diffuse(base)`` and the specular lobe scaled by 1 / E (a ``roughconductor`` of
    eta = ior, k = 0 has exactly the dielectric Fresnel), with E the layer's hemispherical average
    albedo (:func:`layer_albedo`; Cycles uses the albedo towards the viewer). The metal is a
    conductor of reflectance ``base``, blended in by ``metallic``. GGX alpha is roughness squared,
    as in Cycles. Near-smooth surfaces (roughness below :data:`MIRROR_ROUGHNESS`) blend in the
    smooth lobe by :func:`mirror_weight` and keep their mirror rays, which the rough lobe alone (lit
    by shadow rays, and glossy rays where the integrator traces them) would not show.
    """
    roughness = min(max(roughness, 0.0), 1.0)
    m = min(max(metallic, 0.0), 1.0)
    alpha = max(roughness * roughness, 1e-3)
    s = mirror_weight(roughness) if roughness > 0 else 1.0

    def lobe(params: dict) -> dict:
        smooth = {"type": "conductor", **params}
        rough = {"type": "roughconductor", "distribution": "ggx", "alpha": alpha, **params}
        if s >= 1.0:
            return smooth
        if s <= 0.0:
            return rough
        return {"type": "blendbsdf", "weight": s, "bsdf_0": rough, "bsdf_1": smooth}

    f0 = min(f0_from_ior(ior) * 2.0 * max(level, 0.0), 0.99)
    diffuse = {"type": "diffuse", "reflectance": base}
    if f0 <= 1e-6:
        dielectric = diffuse
    else:
        eta = (1.0 + math.sqrt(f0)) / (1.0 - math.sqrt(f0))
        e = layer_albedo(alpha if s < 1.0 else 0.0, eta)
        specular = lobe({"eta": eta, "k": 0.0, "specular_reflectance": 1.0 / e})
        dielectric = {"type": "blendbsdf", "weight": e, "bsdf_0": diffuse, "bsdf_1": specular}
    if m <= 0.0:
        return dielectric
    metal = lobe({"specular_reflectance": base})
    if m >= 1.0:
        return metal
    return {"type": "blendbsdf", "weight": m, "bsdf_0": dielectric, "bsdf_1": metal}


def dielectric_fresnel(cos_i: np.ndarray, eta: float) -> np.ndarray:
    """Unpolarised Fresnel reflectance of light arriving from outside (cosines >= 0), in numpy for the
    reader (:func:`whitted_plugin.optics.fresnel_dielectric` is the Dr.Jit one the integrator uses)."""
    sin_t2 = (1.0 - cos_i * cos_i) / (eta * eta)
    cos_t = np.sqrt(np.maximum(1.0 - sin_t2, 0.0))
    rs = (cos_i - eta * cos_t) / (cos_i + eta * cos_t)
    rp = (eta * cos_i - cos_t) / (eta * cos_i + cos_t)
    return np.where(sin_t2 >= 1.0, 1.0, 0.5 * (rs * rs + rp * rp))


@lru_cache(maxsize=1024)
def layer_albedo(alpha: float, eta: float, n: int = 32) -> float:
    """Hemispherical average albedo 2 int E(mu) mu dmu of a GGX dielectric reflection lobe (Smith's
    separable shadowing, as Mitsuba's ``roughconductor``); alpha 0 is the smooth interface.

    Midpoint quadrature in mu and in the GGX normal distribution's inverse CDF (the half vector is
    drawn in proportion to D(h) cos, so the weight F G |i.h| / (mu cos_h) stays bounded for any alpha);
    n = 32 is within 0.12 % of n = 96 from alpha 0.001 to 1. Cached: materials share roughnesses.
    """
    mu = (np.arange(n) + 0.5) / n
    if alpha <= 0.0:
        return float(2.0 * np.mean(dielectric_fresnel(mu, eta) * mu))
    u = (np.arange(n) + 0.5) / n
    mu_i, u1, u2 = (a.ravel() for a in np.meshgrid(mu, u, u, indexing="ij"))
    tan2_h = alpha * alpha * u1 / (1.0 - u1)
    cos_h = 1.0 / np.sqrt(1.0 + tan2_h)
    sin_h = np.sqrt(1.0 - cos_h * cos_h)
    phi = 2.0 * math.pi * u2
    wi = np.stack([np.sqrt(1.0 - mu_i * mu_i), np.zeros_like(mu_i), mu_i], axis=-1)
    h = np.stack([sin_h * np.cos(phi), sin_h * np.sin(phi), cos_h], axis=-1)
    i_h = np.sum(wi * h, axis=-1)
    mu_o = 2.0 * i_h * cos_h - mu_i

    def g1(c):
        c = np.clip(c, 1e-6, 1.0)
        return 2.0 / (1.0 + np.sqrt(1.0 + alpha * alpha * (1.0 - c * c) / (c * c)))

    ok = (i_h > 0) & (mu_o > 0)
    w = np.where(ok, dielectric_fresnel(np.clip(i_h, 0, 1), eta) * g1(mu_i) * g1(mu_o) * np.abs(i_h)
                 / (mu_i * cos_h), 0.0)
    e_mu = w.reshape(n, n * n).mean(axis=1)
    return float(2.0 * np.mean(e_mu * mu))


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
