"""MaterialX shaders in USD (what Houdini, Maya and Omniverse write): node ids, input names and defaults.

A MaterialX material in USD is a ``UsdShade`` network whose shaders carry MaterialX node-definition
ids (``ND_standard_surface_surfaceshader``, ``ND_image_color3``, ...) and are bound through the
material's ``outputs:mtlx:surface``. :mod:`.materials` reads such a network with the same machinery
as a ``UsdPreviewSurface`` one; this module says what the MaterialX names mean:

* :func:`defaults`: the inputs' default values, read from the node definitions of the ``MaterialX``
  package's standard libraries (loaded once, on the first MaterialX shader met), never hard-coded.
* :data:`SURFACES`: per surface shader, which inputs are the Principled model's base weight and
  colour, metalness, specular roughness, IOR and weight, transmission and emission; and which inputs
  switch on a lobe the model does not have (:data:`UNMODELLED`, warned once each).
* :func:`image_inputs`: the inputs of an image node under the names of ``UsdUVTexture``;
  :func:`pass_through` the constant and dot nodes whose output is one of their inputs.
"""

from __future__ import annotations

from functools import cache, lru_cache

PREVIEW_SURFACE = "ND_UsdPreviewSurface_surfaceshader"  # UsdPreviewSurface's own inputs, as MaterialX
STANDARD_SURFACE = "ND_standard_surface_surfaceshader"
OPEN_PBR = "ND_open_pbr_surface_surfaceshader"

# role -> input name of each surface shader (emission: radiance = weight x colour).
SURFACES: dict[str, dict[str, str]] = {
    STANDARD_SURFACE: {"base_weight": "base", "base_color": "base_color", "metalness": "metalness",
                       "roughness": "specular_roughness", "ior": "specular_IOR", "specular": "specular",
                       "transmission": "transmission", "emission": "emission", "emission_color": "emission_color",
                       "opacity": "opacity"},
    OPEN_PBR: {"base_weight": "base_weight", "base_color": "base_color", "metalness": "base_metalness",
               "roughness": "specular_roughness", "ior": "specular_ior", "specular": "specular_weight",
               "transmission": "transmission_weight", "emission": "emission_luminance",
               "emission_color": "emission_color", "opacity": "geometry_opacity"},
}
# Weights of lobes the model has no place for: a non-zero value is warned (the rest renders).
UNMODELLED: dict[str, tuple[str, ...]] = {
    STANDARD_SURFACE: ("coat", "sheen", "subsurface", "thin_film_thickness", "diffuse_roughness"),
    OPEN_PBR: ("coat_weight", "fuzz_weight", "subsurface_weight", "thin_film_weight", "base_diffuse_roughness"),
}

# Image nodes: MaterialX's own (``ND_image_<type>``, ``ND_tiledimage_<type>`` without its tiling)
# and UsdUVTexture as a MaterialX node (``ND_UsdUVTexture_23``, the same input names as USD's).
IMAGE_INPUTS = {"st": "texcoord", "wrapS": "uaddressmode", "wrapT": "vaddressmode", "fallback": "default",
                "filter": "filtertype"}
WRAP = {"periodic": "repeat", "clamp": "clamp", "mirror": "mirror", "constant": "clamp", "black": "clamp"}
# MaterialX colour-space names of a file input: the sRGB transfer, or values used as they are.
SRGB_SPACES = {"srgb_texture", "sRGB", "srgb", "srgb_displayp3", "g22_rec709"}
TEXCOORD_READERS = {"ND_texcoord_vector2": None, "ND_geompropvalue_vector2": "geomprop",
                    "ND_UsdPrimvarReader_vector2": "varname"}


def is_image(node_id: str) -> bool:
    """A MaterialX image node (``ND_image_*``, ``ND_tiledimage_*``)."""
    return node_id.startswith(("ND_image_", "ND_tiledimage_"))


def is_usd_texture(node_id: str) -> bool:
    """UsdUVTexture itself or as a MaterialX node."""
    return node_id == "UsdUVTexture" or node_id.startswith("ND_UsdUVTexture")


def image_inputs(node_id: str) -> dict[str, str]:
    """The input names of a texture node, keyed by UsdUVTexture's names."""
    return IMAGE_INPUTS if is_image(node_id) else {k: k for k in IMAGE_INPUTS}


def image_channels(node_id: str) -> list[int]:
    """The channels an image node's ``out`` returns: ``ND_image_float`` one, colours and vectors three."""
    return [0] if node_id.endswith("_float") else [0, 1, 2]


def pass_through(node_id: str) -> str | None:
    """The input whose value a node outputs unchanged (constant and dot nodes), else ``None``."""
    if node_id.startswith("ND_constant_"):
        return "value"
    if node_id.startswith("ND_dot_"):
        return "in"
    return None


def colour_space(token: str, node_id: str) -> str:
    """A file input's ``colorSpace`` as :mod:`.materials` names it: ``sRGB``, ``raw``, or ``auto``
    (unset on a colour image: what the file says, as for ``UsdUVTexture``; unset on a float or vector
    image: raw data)."""
    if token:
        return "sRGB" if token in SRGB_SPACES else "raw"
    return "auto" if "_color" in node_id or is_usd_texture(node_id) else "raw"


@lru_cache(maxsize=1)
def _library():
    import MaterialX as mx

    doc = mx.createDocument()
    mx.loadLibraries(mx.getDefaultDataLibraryFolders(), mx.getDefaultDataSearchPath(), doc)
    return doc


@cache
def defaults(node_id: str) -> dict:
    """The default value of each input of node definition ``node_id`` (plain Python: floats, tuples,
    bools, strings), from the ``MaterialX`` package's libraries; inputs without a value are left out.
    Empty for an id the libraries do not define."""
    nodedef = _library().getNodeDef(node_id)
    if nodedef is None:
        return {}
    out = {}
    for inp in nodedef.getActiveInputs():
        value = inp.getValue()
        if value is None or value == "":
            continue
        out[inp.getName()] = tuple(value.asTuple()) if hasattr(value, "asTuple") else value
    return out
