"""The writer: the export operator's file, its units and materials, and Blender's own USD exporter."""

from __future__ import annotations

import math
from pathlib import Path

import mitsuba as mi
import numpy as np
import pytest
from blender_helpers import layer, mean_relative_error, read_exr
from pxr import Sdf, Usd, UsdGeom, UsdLux, UsdShade

from whitted_plugin import settings, usd

SIZE = (48, 36)


def _render(path, integrator=None, spp=4):
    scene = usd.load_scene(str(path), resolution=SIZE, integrator=integrator or {"type": "whitted"})
    return np.array(mi.render(scene, spp=spp))


def test_export_operator_file_renders_the_engines_image(main_job):
    out = Path(main_job["_out"])
    engine = layer(read_exr(out / "exported_engine.exr"), "Combined", "RGB")
    image = _render(out / "exported.usda", {"type": "whitted", "max_depth": 8})[..., :3]
    assert image.shape == engine.shape
    assert mean_relative_error(image, engine) < 0.03


def test_exported_file_carries_the_render_settings(main_job):
    stage = Usd.Stage.Open(str(Path(main_job["_out"]) / "exported.usda"))
    settings = stage.GetPrimAtPath("/Render/settings")
    assert tuple(settings.GetAttribute("resolution").Get()) == SIZE
    assert settings.GetAttribute("whitted:max_depth").Get() == 8
    assert settings.GetAttribute("whitted:spp").Get() == 4
    assert UsdGeom.GetStageUpAxis(stage) == "Z"
    assert settings.GetAttribute("whitted:aa").Get() == "sampler"
    assert settings.GetAttribute("whitted:aa_grid").Get() == 2


def test_exported_file_carries_every_integrator_setting_and_the_reader_reads_them(main_job):
    """Each setting the add-on has a property for is written as ``whitted:NAME`` with the schema's
    type, memory_budget and min_weight included, and the USD reader reads them back."""
    path = Path(main_job["_out"]) / "settings.usda"
    stage = Usd.Stage.Open(str(path))
    prim = stage.GetPrimAtPath("/Render/settings")
    for s in settings.SETTINGS:
        if s.blender or s.name in ("aa", "aa_grid"):
            attr = prim.GetAttribute(s.usd_name)
            assert attr and attr.HasAuthoredValue(), s.name
            assert attr.GetTypeName() == getattr(Sdf.ValueTypeNames, settings.usd_type(s)), s.name
    assert prim.GetAttribute("whitted:min_weight").Get() == pytest.approx(0.0125, rel=1e-6)  # a float
    assert prim.GetAttribute("whitted:memory_budget").Get() == 512.5
    assert prim.GetAttribute("whitted:spp").Get() == 4
    assert not prim.GetAttribute("whitted:aovs")  # the engine's passes are not the file's
    spec = usd.read(str(path))
    assert spec.integrator["min_weight"] == pytest.approx(0.0125, rel=1e-6)
    assert spec.integrator["memory_budget"] == 512.5 and spec.spp == 4
    integrator = usd.scene_dict(spec)["integrator"]
    assert integrator["type"] == "whitted"
    read = settings.make_config({k: v for k, v in integrator.items() if k != "type"})
    assert read.min_weight == pytest.approx(0.0125, rel=1e-6) and read.memory_budget == 512.5
    assert (read.shadows, read.hide_emitters, read.max_depth, read.aa) == ("transmissive", True, 8, "sampler")
    scene = usd.load_scene(str(path), resolution=SIZE)
    assert np.isfinite(np.array(mi.render(scene, spp=1))).all()


def test_a_setting_the_schema_refuses_fails_the_export_and_the_render_by_name(main_job):
    bad = main_job["bad_settings"]
    assert bad["export_error"] is not None and "'memory_budget' must be > 0" in bad["export_error"]
    assert bad["render_error"] is not None and "'memory_budget' must be > 0" in bad["render_error"]
    assert not (Path(main_job["_out"]) / "bad_settings.usda").exists()  # refused before anything is written
    assert "Traceback" not in main_job["_log"]  # a user's mistake, not a bug


def test_exported_adaptive_settings_render_the_engines_image(main_job):
    """The antialiasing settings go on /Render/settings and come back through the USD reader."""
    out = Path(main_job["_out"])
    stage = Usd.Stage.Open(str(out / "adaptive.usda"))
    settings = stage.GetPrimAtPath("/Render/settings")
    assert settings.GetAttribute("whitted:aa").Get() == "adaptive"
    assert np.allclose(settings.GetAttribute("whitted:aa_threshold").Get(), (0.1, 0.1, 0.1))
    assert settings.GetAttribute("whitted:aa_max_level").Get() == 3
    scene = usd.load_scene(str(out / "adaptive.usda"), resolution=SIZE)
    pattern = scene.integrator().pattern
    assert (pattern.name, pattern.max_level) == ("adaptive", 3) and np.allclose(pattern.threshold, 0.1)
    image = np.array(mi.render(scene))[..., :3]
    engine = layer(read_exr(out / "aa_ADAPTIVE_fine.exr"), "Combined", "RGB")
    assert mean_relative_error(image, engine) < 0.01


# Blender's exporter writes perspective cameras only (docs/blender.md, 'Exporter: cameras'), so there is
# no orthographic case.
@pytest.mark.parametrize("projection", ["persp", "portrait"])
def test_writer_and_blender_exporter_give_the_same_depth(main_job, projection):
    out = Path(main_job["_out"])
    integrator = {"type": "whitted", "max_depth": 1, "aovs": "depth"}
    ours = _render(out / f"whitted_{projection}.usda", integrator, spp=1)[..., -1]
    blender = _render(out / f"blender_{projection}.usda", integrator, spp=1)[..., -1]
    hit = (ours > 0) & (blender > 0)
    assert ((ours > 0) == (blender > 0)).mean() > 0.99
    assert hit.mean() > 0.5
    assert np.median(np.abs(ours - blender)[hit]) < 1e-3
    assert np.abs(ours - blender)[hit].mean() < 0.02


def _light(stage, kind):
    for prim in stage.Traverse():
        if prim.GetTypeName() == kind:
            return prim
    raise AssertionError(f"no {kind}")


def test_light_units_follow_the_proposal(main_job):
    # The point scene's light: 1000 W -> intensity 1000/pi, normalized, treated as a point, so its
    # radiant intensity is intensity/4 = 1000/(4 pi) W/sr, Cycles' P/(4 pi).
    stage = Usd.Stage.Open(str(Path(main_job["_out"]) / "exported.usda"))
    light = UsdLux.SphereLight(_light(stage, "SphereLight"))
    assert light.GetIntensityAttr().Get() == pytest.approx(1000 / math.pi)
    assert light.GetNormalizeAttr().Get() is True
    assert light.GetTreatAsPointAttr().Get() is True
    assert light.GetEnableColorTemperatureAttr().Get() is False


_stages = []  # a prim is only valid while its stage lives


def _materials(path) -> dict:
    stage = Usd.Stage.Open(str(path))
    _stages.append(stage)
    return {p.GetName(): p for p in stage.Traverse() if p.IsA(UsdShade.Material)}


def _attr(prim, name):
    value = prim.GetAttribute(f"whitted:{name}").Get()
    return tuple(value) if hasattr(value, "__len__") else value


def test_principled_glass_is_glass_and_metal_is_a_mirror(main_job):
    mats = _materials(Path(main_job["_out"]) / "materials.usda")
    glass = next(p for n, p in mats.items() if n.startswith("glass"))
    assert _attr(glass, "transmittance") == pytest.approx((1, 1, 1))
    assert _attr(glass, "reflectivity") == pytest.approx((1, 1, 1))
    assert _attr(glass, "fresnel") is True and _attr(glass, "eta") == pytest.approx(1.5)
    assert _attr(glass, "diffuse") == pytest.approx((0, 0, 0))
    shader = UsdShade.Shader(glass.GetPrimAtPath("PreviewSurface"))
    assert shader.GetInput("opacity").Get() == pytest.approx(0.0)  # transmission, in preview-surface terms
    floor = next(p for n, p in mats.items() if n.startswith("floor"))
    assert _attr(floor, "reflectivity") == pytest.approx((0, 0, 0))
    assert _attr(floor, "specular") == pytest.approx((0, 0, 0))  # Specular IOR Level 0: pure diffuse
    mirror = _materials(Path(main_job["_out"]) / "exported.usda")
    assert all(_attr(p, "transmittance") == pytest.approx((0, 0, 0)) for p in mirror.values())


def test_glass_glossy_diffuse_emission_nodes_and_the_whitted_panel(main_job):
    mats = _materials(Path(main_job["_out"]) / "materials.usda")
    glass, glossy = mats["m_glass"], mats["m_glossy"]
    assert _attr(glass, "transmittance") == pytest.approx((0.9, 1.0, 0.9))
    assert _attr(glass, "eta") == pytest.approx(1.33) and _attr(glass, "fresnel") is True
    assert _attr(glossy, "reflectivity") == pytest.approx((0.9, 0.6, 0.2))
    assert _attr(glossy, "fresnel") is False
    assert _attr(mats["m_diffuse"], "diffuse") == pytest.approx((0.2, 0.7, 0.3))
    emission = UsdShade.Shader(mats["m_emission"].GetPrimAtPath("PreviewSurface"))
    assert tuple(emission.GetInput("emissiveColor").Get()) == pytest.approx((4, 2, 1))
    panel = mats["m_panel"]
    assert _attr(panel, "reflectivity") == pytest.approx((0.3, 0.3, 0.3))
    assert _attr(panel, "transmittance") == pytest.approx((0.6, 0.6, 0.6))
    assert _attr(panel, "eta") == pytest.approx(1.7) and _attr(panel, "exponent") == pytest.approx(64)


def test_node_materials_render(main_job):
    image = _render(Path(main_job["_out"]) / "materials.usda", {"type": "whitted"})
    assert np.isfinite(image).all() and image[..., :3].mean() > 0
