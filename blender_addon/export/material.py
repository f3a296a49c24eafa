"""Blender materials to ``UsdPreviewSurface`` plus the exact Whitted parameters.

The shader node tree is read from the active material output (``All`` or ``Cycles``) back to its
BSDF. Each material is written twice over, in one prim: as a ``UsdPreviewSurface`` for any USD
consumer, and as ``whitted:*`` attributes that say exactly what the ``whitted_bsdf`` should be,
since ``UsdPreviewSurface`` cannot say it (it has no transmission colour, no mirror without
metal). The mapping, with ``r`` the roughness and ``alpha = r^2``:

====================  ==================================================================
Node                  Whitted parameters
====================  ==================================================================
Principled BSDF       diffuse = base (1 - metallic)(1 - transmission)(1 - 2 F0); transmission > 0:
                      glass (transmittance = base x transmission, reflectivity 1, exact
                      Fresnel with the IOR); metallic: reflectivity = base when
                      r <= 0.1, else a highlight of colour base; dielectric: mirror
                      reflection weighted by Fresnel when r <= 0.1, else a highlight of
                      colour F0 = ((ior - 1)/(ior + 1))^2 x 2 x specular level;
                      alpha < 1 without transmission: straight-through (eta 1) weight 1 - alpha
Glass BSDF            reflectivity = transmittance = colour, exact Fresnel, eta = IOR
Refraction BSDF       transmittance = colour, eta = IOR
Glossy BSDF           metal: reflectivity = colour (r <= 0.1) or a highlight of that colour
Diffuse BSDF          diffuse = colour
Emission              emission = colour x strength
Transparent BSDF      transmittance = colour, eta 1
====================  ==================================================================

The highlight exponent is Walter et al.'s Beckmann-to-Blinn-Phong equivalence
``p = 2 / alpha^2 - 2`` (30 at roughness 0.5), clamped to [1, 10000]. The material's Whitted panel
(``material.whitted``), when switched on, overrides reflectivity, transmittance, IOR and exponent.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

from pxr import Sdf, UsdShade

MIRROR_ROUGHNESS = 0.1
DEFAULT_GREY = (0.8, 0.8, 0.8)  # what Blender renders for a slot with no material


@dataclass
class WhittedParams:
    diffuse: tuple = DEFAULT_GREY
    specular: tuple = (0.0, 0.0, 0.0)  # highlight colour
    exponent: float = 32.0
    reflectivity: tuple = (0.0, 0.0, 0.0)
    transmittance: tuple = (0.0, 0.0, 0.0)
    eta: float = 1.5
    fresnel: bool = False
    glossy: bool = False  # whitted_bsdf's glossy_reflection: the Phong lobe spawns glossy rays
    emission: tuple = (0.0, 0.0, 0.0)
    # For the UsdPreviewSurface written beside them:
    metallic: float = 0.0
    roughness: float = 0.5
    opacity: float = 1.0
    texture: str | None = None  # base colour image file
    texture_raw: bool = False
    notes: list[str] = field(default_factory=list)


def exponent_from_roughness(r: float) -> float:
    alpha = max(float(r), 1e-3) ** 2
    return min(max(2.0 / alpha**2 - 2.0, 1.0), 10000.0)


def _rgb(v) -> tuple:
    return tuple(float(c) for c in list(v)[:3])


def _scale(c, k) -> tuple:
    return tuple(float(x) * float(k) for x in c)


def _mul(a, b) -> tuple:
    return tuple(float(x) * float(y) for x, y in zip(a, b, strict=True))


def _source(socket):
    """The node feeding ``socket`` (through reroutes), or None."""
    while socket.is_linked:
        link = socket.links[0]
        if not link.is_valid or link.is_muted:
            return None
        node = link.from_node
        if node.type == "REROUTE":
            socket = node.inputs[0]
            continue
        return node
    return None


def _surface_node(tree):
    outputs = [n for n in tree.nodes if n.type == "OUTPUT_MATERIAL" and n.target in ("ALL", "CYCLES")]
    active = [n for n in outputs if n.is_active_output] or outputs
    if not active:
        return None
    return _source(active[0].inputs["Surface"])


class _Inputs:
    """Reads node inputs: a constant, or (for colours) an image texture's file."""

    def __init__(self, node, params: WhittedParams):
        self.node, self.params = node, params

    def value(self, name: str, default=0.0) -> float:
        sock = self.node.inputs.get(name)
        if sock is None:
            return default
        if _source(sock) is not None:
            self.params.notes.append(f"'{self.node.name}': linked input '{name}' is read as its own value")
        return float(sock.default_value)

    def colour(self, name: str, default=(0.8, 0.8, 0.8), texture: bool = False) -> tuple:
        sock = self.node.inputs.get(name)
        if sock is None:
            return default
        src = _source(sock)
        if src is not None:
            if texture and src.type == "TEX_IMAGE" and src.image is not None and src.image.filepath:
                import bpy

                img = src.image
                vector = _source(src.inputs["Vector"])
                if vector is not None:
                    self.params.notes.append(f"'{src.name}': the {vector.bl_label} node on its Vector input is "
                                             "ignored (the render UV map is used)")
                self.params.texture = bpy.path.abspath(img.filepath, library=img.library)
                self.params.texture_raw = img.colorspace_settings.name in ("Non-Color", "Raw")
                return (1.0, 1.0, 1.0)
            self.params.notes.append(f"'{self.node.name}': linked input '{name}' is read as its own value")
        return _rgb(sock.default_value)


def derive(mat) -> WhittedParams:
    """The Whitted parameters of a Blender material (None: Blender's default grey)."""
    if mat is None:
        return WhittedParams()
    p = WhittedParams()
    tree = mat.node_tree if getattr(mat, "use_nodes", True) else None
    node = _surface_node(tree) if tree is not None else None
    while node is not None and node.type in ("MIX_SHADER", "ADD_SHADER"):
        # Take the stronger of the two shaders (a mix cannot be written as one Whitted surface).
        first, second = (1, 2) if node.type == "MIX_SHADER" else (0, 1)
        fac = float(node.inputs[0].default_value) if node.type == "MIX_SHADER" else 0.0
        p.notes.append(f"'{node.name}': a shader mix is written as its stronger shader")
        a, b = _source(node.inputs[first]), _source(node.inputs[second])
        node = (b if fac > 0.5 else a) or a or b
    if node is None:
        if tree is None:
            p.diffuse = _rgb(mat.diffuse_color)
            p.metallic, p.roughness = float(mat.metallic), float(mat.roughness)
        else:
            p.diffuse = (0.0, 0.0, 0.0)  # a material output with nothing linked renders black
        return _override(mat, p)
    get = _Inputs(node, p)
    kind = node.type
    normal = node.inputs.get("Normal")
    bump = _source(normal) if normal is not None else None
    if bump is not None:
        p.notes.append(f"'{node.name}': the {bump.bl_label} node on its Normal input is ignored")
    if kind == "BSDF_PRINCIPLED":
        base = get.colour("Base Color", texture=True)
        m = min(max(get.value("Metallic"), 0.0), 1.0)
        t = min(max(get.value("Transmission Weight"), 0.0), 1.0)
        r = min(max(get.value("Roughness", 0.5), 0.0), 1.0)
        ior = max(get.value("IOR", 1.5), 1e-3)
        level = max(get.value("Specular IOR Level", 0.5), 0.0)
        tint = get.colour("Specular Tint", (1.0, 1.0, 1.0))
        alpha = min(max(get.value("Alpha", 1.0), 0.0), 1.0)
        p.metallic, p.roughness, p.eta = m, r, ior
        f0 = ((ior - 1) / (ior + 1)) ** 2 * 2 * level
        # Cycles lays the specular layer over the diffuse base and takes the layer's albedo
        # (about 2 F0 at the usual viewing angles, for a rough layer) from the diffuse.
        p.diffuse = _scale(base, (1 - m) * (1 - t) * max(0.0, 1 - 2 * min(f0, 0.5)))
        smooth = r <= MIRROR_ROUGHNESS
        p.exponent = exponent_from_roughness(r)
        if t > 0 and m < 1:
            p.transmittance = _scale(base, t * (1 - m))
            p.reflectivity = (1.0, 1.0, 1.0)
            p.fresnel = True
            p.opacity = 1 - t
        elif m >= 0.5:
            if smooth:
                p.reflectivity = _scale(base, m)
            else:
                p.specular = _scale(base, m)
        elif smooth:
            p.reflectivity = _scale(tint, 2 * level)
            p.fresnel = True
        else:
            p.specular = _scale(tint, f0)
        if alpha < 1 and t == 0:
            p.diffuse = _scale(p.diffuse, alpha)
            p.specular = _scale(p.specular, alpha)
            p.reflectivity = _scale(p.reflectivity, alpha)
            p.transmittance = (1 - alpha,) * 3
            p.eta, p.fresnel, p.opacity = 1.0, False, alpha
        strength = get.value("Emission Strength", 0.0)
        if strength > 0:
            p.emission = _scale(get.colour("Emission Color", (1.0, 1.0, 1.0)), strength)
        for lobe in ("Coat Weight", "Sheen Weight", "Subsurface Weight"):
            if get.value(lobe, 0.0) > 0:
                p.notes.append(f"'{node.name}': {lobe.split()[0].lower()} is ignored")
    elif kind == "BSDF_GLASS":
        c = get.colour("Color", (1.0, 1.0, 1.0))
        p.diffuse, p.reflectivity, p.transmittance = (0.0,) * 3, c, c
        p.eta, p.fresnel, p.roughness, p.opacity = max(get.value("IOR", 1.45), 1e-3), True, 0.0, 0.0
    elif kind == "BSDF_REFRACTION":
        c = get.colour("Color", (1.0, 1.0, 1.0))
        p.diffuse, p.transmittance, p.opacity = (0.0,) * 3, c, 0.0
        p.eta = max(get.value("IOR", 1.45), 1e-3)
    elif kind in ("BSDF_GLOSSY", "BSDF_ANISOTROPIC"):
        c = get.colour("Color", (0.8, 0.8, 0.8), texture=True)
        r = get.value("Roughness", 0.5)
        p.diffuse, p.metallic, p.roughness = (0.0,) * 3, 1.0, r
        if r <= MIRROR_ROUGHNESS:
            p.reflectivity = c
        else:
            p.specular, p.exponent = c, exponent_from_roughness(r)
    elif kind == "BSDF_DIFFUSE":
        p.diffuse = get.colour("Color", (0.8, 0.8, 0.8), texture=True)
        p.roughness = 1.0
    elif kind == "EMISSION":
        p.diffuse = (0.0,) * 3
        p.emission = _scale(get.colour("Color", (1.0, 1.0, 1.0)), get.value("Strength", 1.0))
    elif kind == "BSDF_TRANSPARENT":
        p.diffuse, p.transmittance, p.eta, p.opacity = (0.0,) * 3, get.colour("Color", (1.0,) * 3), 1.0, 0.0
    else:
        p.notes.append(f"'{node.name}': a {node.bl_label} node is written as a grey diffuse surface")
    return _override(mat, p)


def _override(mat, p: WhittedParams) -> WhittedParams:
    settings = getattr(mat, "whitted", None)
    if settings is None or not settings.use_override:
        return p
    return replace(p, reflectivity=_rgb(settings.reflectivity), transmittance=_rgb(settings.transmittance),
                   eta=float(settings.ior), exponent=float(settings.exponent), fresnel=bool(settings.fresnel),
                   glossy=bool(settings.glossy_reflection),
                   specular=p.specular if max(p.specular) > 0 else (0.04,) * 3)


class MaterialWriter:
    """Writes each Blender material once, under ``root``, and hands out the USD material."""

    def __init__(self, stage, root: str, names):
        self.stage, self.root, self.names = stage, root, names
        self._done: dict[str, UsdShade.Material] = {}
        self._params: dict[str, WhittedParams] = {}
        self.notes: list[str] = []

    @property
    def count(self) -> int:
        return len(self._done)

    def params(self, mat) -> WhittedParams:
        key = mat.name_full if mat is not None else ""
        if key not in self._params:
            self._params[key] = derive(mat)
            label = mat.name if mat is not None else "(none)"
            self.notes += [f"material '{label}': {n}" for n in self._params[key].notes]
        return self._params[key]

    def is_transmissive(self, mat) -> bool:
        return max(self.params(mat).transmittance) > 0

    def get(self, mat) -> UsdShade.Material:
        key = mat.name_full if mat is not None else ""
        if key not in self._done:
            name = self.names.clean(mat.name) if mat is not None else "_default"
            path = self.names.unique(f"{self.root}/{name}")
            self._done[key] = write_material(self.stage, path, self.params(mat))
        return self._done[key]


WHITTED_ATTRS = {  # USD attribute -> (WhittedParams field, type)
    "whitted:diffuse": ("diffuse", Sdf.ValueTypeNames.Color3f),
    "whitted:specular": ("specular", Sdf.ValueTypeNames.Color3f),
    "whitted:exponent": ("exponent", Sdf.ValueTypeNames.Float),
    "whitted:reflectivity": ("reflectivity", Sdf.ValueTypeNames.Color3f),
    "whitted:transmittance": ("transmittance", Sdf.ValueTypeNames.Color3f),
    "whitted:eta": ("eta", Sdf.ValueTypeNames.Float),
    "whitted:fresnel": ("fresnel", Sdf.ValueTypeNames.Bool),
    "whitted:glossy": ("glossy", Sdf.ValueTypeNames.Bool),
}


def write_material(stage, path: str, p: WhittedParams) -> UsdShade.Material:
    material = UsdShade.Material.Define(stage, path)
    shader = UsdShade.Shader.Define(stage, f"{path}/PreviewSurface")
    shader.CreateIdAttr("UsdPreviewSurface")
    inp = shader.CreateInput
    diffuse = inp("diffuseColor", Sdf.ValueTypeNames.Color3f)
    base = p.diffuse if p.metallic < 0.5 else (p.reflectivity if max(p.reflectivity) > 0 else p.specular)
    diffuse.Set(base)
    inp("metallic", Sdf.ValueTypeNames.Float).Set(float(p.metallic))
    inp("roughness", Sdf.ValueTypeNames.Float).Set(float(p.roughness))
    inp("ior", Sdf.ValueTypeNames.Float).Set(float(p.eta))
    inp("opacity", Sdf.ValueTypeNames.Float).Set(float(p.opacity))
    inp("emissiveColor", Sdf.ValueTypeNames.Color3f).Set(p.emission)
    if p.texture:
        tex = UsdShade.Shader.Define(stage, f"{path}/BaseColorTexture")
        tex.CreateIdAttr("UsdUVTexture")
        tex.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(p.texture)
        tex.CreateInput("sourceColorSpace", Sdf.ValueTypeNames.Token).Set("raw" if p.texture_raw else "sRGB")
        reader = UsdShade.Shader.Define(stage, f"{path}/UVReader")
        reader.CreateIdAttr("UsdPrimvarReader_float2")
        reader.CreateInput("varname", Sdf.ValueTypeNames.String).Set("st")
        st = reader.CreateOutput("result", Sdf.ValueTypeNames.Float2)
        tex.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(st)
        rgb = tex.CreateOutput("rgb", Sdf.ValueTypeNames.Float3)
        diffuse.ConnectToSource(rgb)
    surface = shader.CreateOutput("surface", Sdf.ValueTypeNames.Token)
    material.CreateSurfaceOutput().ConnectToSource(surface)
    prim = material.GetPrim()
    for attr, (name, vtype) in WHITTED_ATTRS.items():
        if name == "diffuse" and p.texture:
            continue  # the texture gives the diffuse colour
        value = getattr(p, name)
        prim.CreateAttribute(attr, vtype).Set(tuple(value) if isinstance(value, tuple) else value)
    return material
