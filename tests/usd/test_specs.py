"""The reader's plain specs and the one builder: no variant to read, values that print, compare and
key caches, and a dictionary Mitsuba loads."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
BOX = ROOT / "usd_scenes" / "cornell_box.usda"
CORPUS = ROOT / "tests" / "data" / "usd-corpus"
TEXTURED = CORPUS / "openusd" / "pxr" / "usdImaging" / "usdImagingGL" / "testenv" / "testUsdImagingGLPreviewSurface" / \
    "testPreviewSurfaceTextureOpacity.usda"
INSTANCED = ROOT / "usd_scenes" / "instanced_spheres.usda"
CUTOUT = CORPUS / "openusd" / "pxr" / "usdImaging" / "usdImagingGL" / "testenv" / "testUsdImagingGLPreviewSurface" / \
    "textureCutout.png"

# Runs with ``whitted_plugin`` as a bare namespace, so that its ``__init__`` (which sets a Mitsuba
# variant) does not run: what is imported afterwards is what the code under test imports itself.
BARE = f"""
import json, sys, types
pkg = types.ModuleType("whitted_plugin")
pkg.__path__ = [{str(ROOT / "whitted_plugin")!r}]
sys.modules["whitted_plugin"] = pkg
"""


def _bare(code: str) -> dict:
    r = subprocess.run([sys.executable, "-c", BARE + code], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])


def test_reading_needs_no_variant():
    out = _bare(f"""
from whitted_plugin import usd
spec = usd.read({str(TEXTURED)!r}, resolution=(16, 12))
text = spec.summary()
print(json.dumps({{"mitsuba": "mitsuba" in sys.modules, "drjit": "drjit" in sys.modules,
                  "meshes": len(spec.meshes), "textures": sum(len(m.textures()) for m in spec.materials.values())}}))
""")
    assert out == {"mitsuba": False, "drjit": False, "meshes": out["meshes"], "textures": out["textures"]}
    assert out["meshes"] > 0 and out["textures"] > 0


def test_info_needs_no_variant(tmp_path):
    out = _bare(f"""
import argparse, contextlib, io
from whitted_plugin.cli import info
parser = argparse.ArgumentParser()
info.add_parser(parser.add_subparsers())
args = parser.parse_args(["info", "--json", {str(BOX)!r}])
buf = io.StringIO()
with contextlib.redirect_stdout(buf):
    rc = args.run(args)
print(json.dumps({{"rc": rc, "mitsuba": "mitsuba" in sys.modules, "drjit": "drjit" in sys.modules,
                  "cameras": json.loads(buf.getvalue())["cameras"]}}))
""")
    assert out == {"rc": 0, "mitsuba": False, "drjit": False, "cameras": ["/World/Camera"]}


@pytest.mark.parametrize("path", [BOX, TEXTURED, INSTANCED], ids=lambda p: p.name)
def test_specs_of_one_file_compare_equal_and_print(path):
    from whitted_plugin import usd

    a, b = usd.read(path, resolution=(32, 24)), usd.read(path, resolution=(32, 24))
    assert a == b
    assert a.summary() == b.summary() and str(a).startswith(str(path))
    assert all(x == y for x, y in zip(a.items, b.items, strict=True))
    assert usd.read(path, resolution=(32, 25)) != a  # the camera differs
    for mesh in a.meshes:  # arrays are the spec's: read-only
        assert not mesh.positions.flags.writeable


def test_spec_json_round_trips_without_arrays():
    from whitted_plugin import usd

    spec = usd.read(TEXTURED)
    data = spec.to_json()
    text = json.dumps(data)
    assert json.loads(text) == data
    assert len(text) < 100_000  # shapes and digests, not pixels or vertices
    kinds = {next(iter(item)) for item in data["items"]}
    assert "mesh" in kinds
    textures = [m for m in data["materials"].values() if "texture" in json.dumps(m["bsdf"])]
    assert textures


def test_builder_dict_loads_with_film_sampler_and_integrator():
    import mitsuba as mi

    import whitted_plugin  # noqa: F401  (sets the variant)
    from whitted_plugin import usd

    d = usd.scene_dict(BOX, resolution=(20, 10), integrator={"type": "whitted", "max_depth": 3},
                       film={"pixel_format": "rgba", "sample_border": False, "crop_offset_x": 4, "crop_width": 8},
                       sampler={"type": "independent", "sample_count": 2})
    assert d["integrator"]["max_depth"] == 3 and d["integrator"]["shading"] == "physical"  # the stage's setting
    scene = mi.load_dict(d)
    sensor = scene.sensors()[0]
    assert tuple(sensor.film().size()) == (20, 10) and tuple(sensor.film().crop_size()) == (8, 10)
    assert sensor.sampler().sample_count() == 2
    image = mi.render(scene, spp=1).numpy()
    assert image.shape == (10, 8, 4) and np.isfinite(image).all()


TWO_CUTOUTS = f"""
def Camera "cam" {{
    double3 xformOp:translate = (0, 0, 5)
    uniform token[] xformOpOrder = ["xformOp:translate"]
}}
def Mesh "a" (prepend apiSchemas = ["MaterialBindingAPI"]) {{
    int[] faceVertexCounts = [4]
    int[] faceVertexIndices = [0, 1, 2, 3]
    point3f[] points = [(-2, -1, 0), (0, -1, 0), (0, 1, 0), (-2, 1, 0)]
    texCoord2f[] primvars:st = [(0, 0), (1, 0), (1, 1), (0, 1)] (interpolation = "vertex")
    rel material:binding = </m1>
}}
def Mesh "b" (prepend apiSchemas = ["MaterialBindingAPI"]) {{
    int[] faceVertexCounts = [4]
    int[] faceVertexIndices = [0, 1, 2, 3]
    point3f[] points = [(0, -1, 0), (2, -1, 0), (2, 1, 0), (0, 1, 0)]
    texCoord2f[] primvars:st = [(0, 0), (1, 0), (1, 1), (0, 1)] (interpolation = "vertex")
    rel material:binding = </m2>
}}
def Shader "tex" {{
    uniform token info:id = "UsdUVTexture"
    asset inputs:file = @{CUTOUT}@
    float outputs:a
    float3 outputs:rgb
}}
def Material "m1" {{
    token outputs:surface.connect = </m1/s.outputs:surface>
    def Shader "s" {{
        uniform token info:id = "UsdPreviewSurface"
        color3f inputs:diffuseColor = (0.8, 0.2, 0.2)
        float inputs:opacity.connect = </tex.outputs:a>
        float inputs:opacityThreshold = 0.5
        token outputs:surface
    }}
}}
def Material "m2" {{
    token outputs:surface.connect = </m2/s.outputs:surface>
    def Shader "s" {{
        uniform token info:id = "UsdPreviewSurface"
        color3f inputs:diffuseColor = (0.2, 0.2, 0.8)
        float inputs:opacity.connect = </tex.outputs:a>
        float inputs:opacityThreshold = %s
        token outputs:surface
    }}
}}
"""


@pytest.mark.parametrize("threshold,textures", [("0.5", 1), ("0.25", 2)])
def test_texture_cache_is_keyed_by_value(write_usda, threshold, textures):
    """Two materials cutting out with the same texture and the same threshold share one texture."""
    import mitsuba as mi

    import whitted_plugin  # noqa: F401
    from whitted_plugin import usd
    from whitted_plugin.usd.build import Builder

    spec = usd.read(write_usda("cutouts.usda", TWO_CUTOUTS % threshold), resolution=(16, 8))
    a, b = spec.materials["/m1"].bsdf["opacity"], spec.materials["/m2"].bsdf["opacity"]
    assert a.image.source[-1] == ("threshold", 0.5)
    assert (a == b) == (textures == 1) and (a.key == b.key) == (textures == 1)
    builder = Builder(spec)
    d = builder.scene_dict()
    assert len(builder.textures) == textures and builder.hits["texture"] == 2 - textures
    assert len(builder.bsdfs) == 2
    image = mi.render(mi.load_dict(d), spp=1).numpy()
    assert np.isfinite(image).all()


def _whitted(*args):
    return subprocess.run([sys.executable, "-m", "whitted_plugin.cli.main", *map(str, args)],
                          capture_output=True, text=True, timeout=300, cwd=ROOT)


def test_info_json_lists_cameras_and_lights():
    r = _whitted("info", "--json", BOX)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["cameras"] == ["/World/Camera"] and out["camera"]["prim"] == "/World/Camera"
    assert [(li["prim"], li["type"]) for li in out["lights"]] == [("/World/CeilingLight", "rectangle")]
    assert out["upAxis"] == "Y" and out["metersPerUnit"] == 1.0 and out["time"] is None
    assert out["integrator"] == {"max_depth": 10, "shading": "physical"} and out["spp"] == 4
    assert len(out["meshes"]) == 7 and {"name": "/World/Floor", "triangles": 2}.items() <= out["meshes"][0].items()
    assert out["warnings"] == [] and len(out["materials"]) == 5 and out["resolution"] == [256, 256]


def test_info_on_a_bad_setting_is_one_line(write_usda):
    path = write_usda("bad.usda", """
def Sphere "ball" {}
def "Render" {
    def RenderSettings "settings" {
        int whitted:max_depth = 0
    }
}
""")
    for args in (("info", path), ("info", "--json", path)):
        r = _whitted(*args)
        assert r.returncode == 2, r.stderr
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and not r.stdout, r.stderr
        assert str(path) in lines[0] and "/Render/settings" in lines[0] and "'max_depth'" in lines[0], lines[0]


@pytest.mark.parametrize("path", [CORPUS / "hdmitsuba" / "test_assets" / "materials" / "textures" / "normalmap.png",
                                  CORPUS / "hdmitsuba" / "test_assets" / "lights" / "textures" / "envmap.png",
                                  ROOT / "usd_scenes" / "textures" / "checker_red_yellow.exr",
                                  CUTOUT], ids=lambda p: p.name)
def test_texture_decode_matches_mitsuba(path):
    """OpenImageIO decodes as Mitsuba's Bitmap does: the same colour-space rule, alpha untouched;
    EXR bit for bit, 8-bit within a few float32 ulps (Mitsuba approximates the sRGB curve)."""
    import mitsuba as mi

    import whitted_plugin  # noqa: F401
    from whitted_plugin.usd.images import read_rgba

    bmp = mi.Bitmap(str(path))
    for linearize in (True, False):
        ref = np.array(bmp.convert(mi.Bitmap.PixelFormat.RGBA, mi.Struct.Type.Float32,
                                   srgb_gamma=False if linearize else bmp.srgb_gamma()))
        mine, encoded = read_rgba(path, linearize)
        assert encoded == bmp.srgb_gamma()
        assert mine.shape == ref.shape and mine.dtype == np.float32
        assert np.abs(mine - ref).max() <= (0.0 if path.suffix == ".exr" else 1e-6)


def test_the_default_camera_frames_the_geometry_when_the_authored_extent_is_zero():
    """usd-wg's zero_extent.usda authors extent [(0,0,0), (0,0,0)] on a 1-unit cube (metersPerUnit 0.01):
    framing the extent put the camera inside the cube with a far clip of nanometres (a black image)."""
    from whitted_plugin import usd

    spec = usd.read(CORPUS / "usd-wg/test_assets/schemaTests/usdGeom/extent/zero_extent.usda")
    origin, target, _ = (np.array(v) for v in spec.camera.look_at)
    distance = np.linalg.norm(origin - target)
    assert distance > 0.0087  # outside the cube's bounding sphere (radius sqrt(3)/2 cm)
    assert spec.camera.far_clip > distance + 0.0087
