"""MaterialX shaders (standard_surface, OpenPBR, UsdPreviewSurface as a MaterialX node) rendered against
the equivalent UsdPreviewSurface: the same picture, textures from MaterialX image nodes included."""

from __future__ import annotations

import mitsuba as mi
import numpy as np
import OpenImageIO as oiio
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdShade

from whitted_plugin import usd
from whitted_plugin.usd import materialx

N = 24
SPP = 4
RED, GREEN = (0.7, 0.1, 0.1), (0.1, 0.6, 0.2)
# name -> (base colour or "texture", metallic, roughness): a textured dielectric, a glossy one, a metal
MATERIALS = {"tex": ("texture", 0.0, 0.5), "glossy": ((0.2, 0.3, 0.6), 0.0, 0.35), "gold": ((0.9, 0.6, 0.2), 1.0, 0.4)}
T = Sdf.ValueTypeNames


def _texture(path) -> None:
    """8-bit sRGB, 2 x 1: red on the left, green on the right."""
    def srgb(c):
        return [round(255 * (12.92 * x if x <= 0.0031308 else 1.055 * x ** (1 / 2.4) - 0.055)) for x in c]

    pixels = np.array([[srgb(RED), srgb(GREEN)]], dtype=np.uint8)
    out = oiio.ImageOutput.create(str(path))
    out.open(str(path), oiio.ImageSpec(2, 1, 3, oiio.UINT8))
    out.write_image(pixels)
    out.close()


def _shader(stage, path: str, node_id: str, output: str, out_type=T.Token) -> tuple[UsdShade.Shader, UsdShade.Output]:
    s = UsdShade.Shader.Define(stage, path)
    s.CreateIdAttr(node_id)
    return s, s.CreateOutput(output, out_type)


def _image(stage, path: str, flavour: str, tex_file: str) -> UsdShade.Output:
    """A texture node reading st: UsdUVTexture (preview) or a MaterialX image node inside a nodegraph."""
    if flavour == "preview":
        reader, st = _shader(stage, f"{path}_st", "UsdPrimvarReader_float2", "result", T.Float2)
        reader.CreateInput("varname", T.Token).Set("st")
        tex, rgb = _shader(stage, path, "UsdUVTexture", "rgb", T.Float3)
        tex.CreateInput("file", T.Asset).Set(tex_file)
        tex.CreateInput("st", T.Float2).ConnectToSource(st)
        tex.CreateInput("wrapS", T.Token).Set("clamp")
        tex.CreateInput("wrapT", T.Token).Set("clamp")
        return rgb
    graph = UsdShade.NodeGraph.Define(stage, path)
    coords, st = _shader(stage, f"{path}/st", "ND_geompropvalue_vector2", "out", T.Float2)
    coords.CreateInput("geomprop", T.String).Set("st")
    image, out = _shader(stage, f"{path}/image", "ND_image_color3", "out", T.Color3f)
    file_input = image.CreateInput("file", T.Asset)
    file_input.Set(tex_file)
    file_input.GetAttr().SetColorSpace("srgb_texture")
    image.CreateInput("texcoord", T.Float2).ConnectToSource(st)
    image.CreateInput("uaddressmode", T.String).Set("clamp")
    image.CreateInput("vaddressmode", T.String).Set("clamp")
    graph_out = graph.CreateOutput("base_color", T.Color3f)
    graph_out.ConnectToSource(out)
    return graph_out


def _material(stage, name: str, flavour: str, tex_file: str) -> UsdShade.Material:
    colour, metallic, roughness = MATERIALS[name]
    mat = UsdShade.Material.Define(stage, f"/Looks/{name}")
    base = _image(stage, f"/Looks/{name}/tex", flavour, tex_file) if colour == "texture" else None
    if flavour == "preview":
        s, out = _shader(stage, f"/Looks/{name}/surface", "UsdPreviewSurface", "surface")
        names = {"base_color": "diffuseColor", "metalness": "metallic", "roughness": "roughness"}
        mat.CreateSurfaceOutput().ConnectToSource(out)
    else:
        node_id = {"standard_surface": materialx.STANDARD_SURFACE, "open_pbr": materialx.OPEN_PBR,
                   "mtlx_preview": materialx.PREVIEW_SURFACE}[flavour]
        s, out = _shader(stage, f"/Looks/{name}/surface", node_id, "out")
        names = {k: materialx.SURFACES[node_id][k] for k in ("base_color", "metalness", "roughness")} \
            if node_id in materialx.SURFACES else {"base_color": "diffuseColor", "metalness": "metallic",
                                                   "roughness": "roughness"}
        mat.CreateSurfaceOutput("mtlx").ConnectToSource(out)
        # Roughness through a MaterialX constant node.
        const, value = _shader(stage, f"/Looks/{name}/rough", "ND_constant_float", "out", T.Float)
        const.CreateInput("value", T.Float).Set(roughness)
        s.CreateInput(names["roughness"], T.Float).ConnectToSource(value)
    if flavour == "preview":
        s.CreateInput(names["roughness"], T.Float).Set(roughness)
    if base is not None:
        s.CreateInput(names["base_color"], T.Color3f).ConnectToSource(base)
    else:
        s.CreateInput(names["base_color"], T.Color3f).Set(Gf.Vec3f(*colour))
    s.CreateInput(names["metalness"], T.Float).Set(metallic)
    return mat


def _stage(path, flavour: str, tex_file: str):
    """A textured quad behind two spheres (glossy, gold), a distant light and a point light, seen head on."""
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    cam = UsdGeom.Camera.Define(stage, "/cam")
    cam.AddTranslateOp().Set(Gf.Vec3d(0, 0, 6))
    cam.CreateFocalLengthAttr(35.0)
    quad = UsdGeom.Mesh.Define(stage, "/quad")
    quad.CreatePointsAttr([(-2, -2, -1), (2, -2, -1), (2, 2, -1), (-2, 2, -1)])
    quad.CreateFaceVertexCountsAttr([4])
    quad.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    quad.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    UsdGeom.PrimvarsAPI(quad).CreatePrimvar("st", T.TexCoord2fArray, UsdGeom.Tokens.vertex).Set(
        [(0, 0), (1, 0), (1, 1), (0, 1)])
    for name, x in (("glossy", -0.9), ("gold", 0.9)):
        ball = UsdGeom.Sphere.Define(stage, f"/{name}")
        ball.CreateRadiusAttr(0.7)
        ball.AddTranslateOp().Set(Gf.Vec3d(x, 0, 0.5))
        UsdShade.MaterialBindingAPI.Apply(ball.GetPrim()).Bind(_material(stage, name, flavour, tex_file))
    UsdShade.MaterialBindingAPI.Apply(quad.GetPrim()).Bind(_material(stage, "tex", flavour, tex_file))
    sun = UsdLux.DistantLight.Define(stage, "/sun")
    sun.CreateIntensityAttr(2.0)
    sun.AddRotateXYZOp().Set(Gf.Vec3f(-20, 25, 0))
    lamp = UsdLux.SphereLight.Define(stage, "/lamp")
    lamp.CreateIntensityAttr(30.0)
    lamp.CreateRadiusAttr(0.05)
    lamp.AddTranslateOp().Set(Gf.Vec3d(1.5, 2, 3))
    stage.GetRootLayer().Save()
    return path


def _render(path) -> np.ndarray:
    scene = usd.load_scene(path, resolution=(N, N), integrator={"type": "whitted", "aa": "grid", "aa_grid": 2})
    return np.array(mi.render(scene, spp=SPP))[..., :3]


@pytest.fixture(scope="module")
def renders(tmp_path_factory):
    """flavour -> (spec, image), each stage written and rendered once."""
    d = tmp_path_factory.mktemp("mtlx")
    _texture(d / "rg.png")
    cache = {}

    def get(flavour):
        if flavour not in cache:
            path = _stage(d / f"{flavour}.usda", flavour, "rg.png")
            cache[flavour] = (usd.read(path), _render(path))
        return cache[flavour]

    return get


@pytest.mark.parametrize("flavour", ["standard_surface", "open_pbr", "mtlx_preview"])
def test_materialx_surface_renders_as_the_equivalent_preview_surface(renders, flavour):
    _, reference = renders("preview")
    spec, image = renders(flavour)
    assert spec.report.warnings == [], [str(w) for w in spec.report.warnings]
    # Grid antialiasing is deterministic: the same surfaces give the same pixels, to float rounding.
    assert np.abs(image - reference).max() <= 1e-5 * reference.max()
    assert reference[N // 2, :, :].max() > 0.05  # lit: both spheres and the quad contribute


def test_materialx_image_node_texture_is_used(renders):
    spec, image = renders("standard_surface")
    tex = spec.materials["/Looks/tex"].textures()
    assert len(tex) == 1 and tex[0].image.source[1].endswith("rg.png")
    # sRGB decoded to the linear values written, origin at the lower left like USD's st.
    assert np.allclose(tex[0].image.pixels.reshape(-1, 3), [RED, GREEN], atol=4e-3)
    corner = image[2:5, :, :]  # the top rows: only the quad
    left, right = corner[:, 1:4].mean(axis=(0, 1)), corner[:, -4:-1].mean(axis=(0, 1))
    assert left[0] > 3 * left[1] and right[1] > 3 * right[0], (left, right)


def test_materialx_defaults_come_from_the_materialx_library():
    d = materialx.defaults(materialx.STANDARD_SURFACE)
    assert d["base"] == pytest.approx(1.0) and d["specular_roughness"] == pytest.approx(0.2)
    assert materialx.defaults(materialx.OPEN_PBR)["specular_roughness"] == pytest.approx(0.3)


def test_materialx_lobes_the_model_lacks_are_warned_by_name_and_the_rest_renders(tmp_path):
    stage = Usd.Stage.CreateNew(str(tmp_path / "coat.usda"))
    mat = UsdShade.Material.Define(stage, "/Looks/coated")
    s, out = _shader(stage, "/Looks/coated/surface", materialx.STANDARD_SURFACE, "out")
    s.CreateInput("coat", T.Float).Set(1.0)
    s.CreateInput("opacity", T.Color3f).Set(Gf.Vec3f(0.5, 0.5, 0.5))
    s.CreateInput("metalness", T.Float).Set(1.0)
    mat.CreateSurfaceOutput("mtlx").ConnectToSource(out)
    ball = UsdGeom.Sphere.Define(stage, "/ball")
    UsdShade.MaterialBindingAPI.Apply(ball.GetPrim()).Bind(mat)
    stage.GetRootLayer().Save()
    spec = usd.read(tmp_path / "coat.usda")
    warned = {(w.kind, w.prim) for w in spec.report.warnings}
    assert {("materialx:coat", "/Looks/coated"), ("materialx:opacity", "/Looks/coated")} <= warned
    # The metal under the coat, with MaterialX's defaults: base_color 0.8, specular_roughness 0.2 (a
    # near-smooth lobe: the rough one blended with the mirror by 1 - 0.2 / 0.3).
    bsdf = spec.materials["/Looks/coated"].bsdf
    rough, smooth = bsdf["bsdf_0"], bsdf["bsdf_1"]
    assert bsdf["type"] == "blendbsdf" and bsdf["weight"] == pytest.approx(1 - 0.2 / 0.3)
    assert rough["type"] == "roughconductor" and rough["alpha"] == pytest.approx(0.2 ** 2)
    assert smooth["type"] == "conductor"
    assert rough["specular_reflectance"]["value"] == pytest.approx([0.8, 0.8, 0.8])


def test_an_unsupported_materialx_surface_gives_way_to_the_universal_preview_surface(tmp_path):
    stage = Usd.Stage.CreateNew(str(tmp_path / "both.usda"))
    mat = UsdShade.Material.Define(stage, "/Looks/both")
    _, gltf = _shader(stage, "/Looks/both/gltf", "ND_gltf_pbr_surfaceshader", "out")
    mat.CreateSurfaceOutput("mtlx").ConnectToSource(gltf)
    preview, out = _shader(stage, "/Looks/both/preview", "UsdPreviewSurface", "surface")
    preview.CreateInput("diffuseColor", T.Color3f).Set(Gf.Vec3f(*RED))
    preview.CreateInput("specular", T.Float).Set(0.0)  # Blender's Specular IOR Level 0: the bare base
    mat.CreateSurfaceOutput().ConnectToSource(out)
    UsdShade.MaterialBindingAPI.Apply(UsdGeom.Sphere.Define(stage, "/ball").GetPrim()).Bind(mat)
    stage.GetRootLayer().Save()
    spec = usd.read(tmp_path / "both.usda")
    assert not [w for w in spec.report.warnings if w.prim.startswith("/Looks")]
    bsdf = spec.materials["/Looks/both"].bsdf
    assert bsdf["type"] == "diffuse" and bsdf["reflectance"]["value"] == pytest.approx(RED)
