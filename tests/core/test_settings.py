"""The settings schema: one description feeding the plugin, the CLI, USD, the docs; and the two render
paths (``render()`` and ``sample()``) behaving as Mitsuba's wrappers expect."""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import mitsuba as mi
import numpy as np
import pytest

import whitted_plugin
from whitted_plugin import settings

ROOT = Path(__file__).resolve().parents[2]


def test_readme_table_is_the_generated_one():
    assert settings.readme_section() in (ROOT / "README.md").read_text()
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "update_readme.py"), "--check"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def test_plugin_docstring_table_lists_every_setting_with_its_default():
    cls = whitted_plugin.register()["integrator"]
    for s in settings.SETTINGS:
        assert f" * - {s.name}\n" in cls.__doc__
        assert f"(Default: {s.to_text(s.default)})" in cls.__doc__


@pytest.mark.parametrize("props, words", [
    ({"max_depht": 3}, ["unknown parameter", "'max_depht'"]),
    ({"max_depth": 0}, ["'max_depth'", ">= 1", "got 0"]),
    ({"shading": "glossy"}, ["'shading'", "physical, classic"]),
    ({"aovs": "depth,speed"}, ["'aovs'", "unknown AOV", "'speed'"]),
    ({"memory_budget": -1.0}, ["'memory_budget'", "> 0"]),
    ({"aa_max_level": 40}, ["'aa_max_level'", "<= 12"]),
])
def test_the_plugin_refuses_unknown_names_and_bad_values_by_name(props, words):
    with pytest.raises(RuntimeError) as e:
        mi.load_dict({"type": "whitted", **props})
    for w in words:
        assert w in str(e.value)


def test_every_setting_reaches_the_integrator_from_a_dict_and_from_xml():
    values = {"max_depth": 3, "shading": "classic", "ambient": (0.1, 0.2, 0.3), "shadows": "transmissive",
              "area_samples": 4, "hide_emitters": True, "min_weight": 0.01, "aovs": ("depth", "rays"), "aa": "jitter",
              "aa_grid": 2, "aa_threshold": (0.5, 0.5, 0.5), "aa_max_level": 2, "memory_budget": 64.0}
    values["time_samples"] = 4
    values["schedule"] = "wavefront"
    values["glossy_depth"], values["glossy_samples"] = 1, 9
    values.update(hide_camera=("ball", "floor"), hide_reflection=("ball",), hide_transmission=("glass",),
                  hide_shadow=("a b",), holdout=("c",))
    assert set(values) == set(settings.BY_NAME)  # the test covers every setting
    integ = mi.load_dict({"type": "whitted", **settings.to_mitsuba(values)})
    for name, v in values.items():
        got = getattr(integ.config, name)
        assert got == pytest.approx(v) if isinstance(v, (float, tuple)) and name != "aovs" else got == v, name
    xml = ('<integrator version="3.0.0" type="whitted"><integer name="max_depth" value="3"/>'
           '<rgb name="ambient" value="0.1, 0.2, 0.3"/><string name="aovs" value="depth,rays"/>'
           '<boolean name="hide_emitters" value="true"/><float name="memory_budget" value="64"/></integrator>')
    c = mi.load_string(xml).config
    assert (c.max_depth, c.aovs, c.hide_emitters, c.memory_budget) == (3, ("depth", "rays"), True, 64.0)
    assert c.ambient == pytest.approx((0.1, 0.2, 0.3))


def test_every_cli_flag_parses_to_the_setting_it_names():
    parser = argparse.ArgumentParser()
    settings.add_arguments(parser)
    flags = [s for s in settings.SETTINGS if s.cli]
    assert {s.name for s in flags} == set(settings.BY_NAME)
    args = parser.parse_args(["--max-depth", "5", "--memory-budget", "2G", "--aov", "normal,depth",
                              "--aa-threshold", "0.1", "--no-hide-emitters", "--ambient", "0.1,0.2,0.3"])
    assert settings.from_args(args) == {"max_depth": 5, "memory_budget": 2048.0, "aovs": ("normal", "depth"),
                                        "aa_threshold": (0.1, 0.1, 0.1), "hide_emitters": False,
                                        "ambient": (0.1, 0.2, 0.3)}


def test_usd_values_are_coerced_and_bad_ones_named():
    authored = {"max_depth": 4, "ambient": (0.5, 0.5, 0.5), "aovs": "depth", "hide_emitters": 1}
    assert settings.from_usd(authored.get) == {"max_depth": 4, "ambient": (0.5, 0.5, 0.5), "aovs": ("depth",),
                                              "hide_emitters": True}
    with pytest.raises(settings.SettingError, match="'area_samples'"):
        settings.from_usd({"area_samples": 0}.get)
    assert {settings.usd_type(s) for s in settings.SETTINGS} <= {"Int", "Float", "Bool", "String", "Color3f"}


def _area_lit_scene(integrator: dict) -> mi.Scene:
    return mi.load_dict({
        "type": "scene", "integrator": integrator,
        "sensor": {"type": "perspective", "fov": 40,
                   "to_world": mi.ScalarTransform4f().look_at(origin=[0, 2, -4], target=[0, 0, 0], up=[0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": 24, "height": 24, "rfilter": {"type": "box"}},
                   "sampler": {"type": "independent", "sample_count": 4}},
        "floor": {"type": "rectangle", "to_world": mi.ScalarTransform4f().rotate([1, 0, 0], -90).scale(4),
                  "bsdf": {"type": "diffuse"}},
        "ball": {"type": "sphere", "radius": 0.5, "center": [0, 0.5, 0], "bsdf": {"type": "diffuse"}},
        "lamp": {"type": "rectangle", "to_world": mi.ScalarTransform4f().translate([0, 3, 0]).rotate([1, 0, 0], 90),
                 "emitter": {"type": "area", "radiance": 2.0}},
    })


def test_render_takes_the_seed_as_an_int_or_a_uint32():
    scene = _area_lit_scene({"type": "whitted", "area_samples": 1})
    a = np.array(mi.render(scene, seed=3))
    b = np.array(mi.render(scene, seed=mi.UInt32(3)))
    c = np.array(scene.integrator().render(scene, seed=mi.UInt32(3)))
    d = np.array(mi.render(scene, seed=4))
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(a, c)
    assert not np.array_equal(a, d)  # one stratum per light: the seed moves the shadow samples


def test_sample_honours_the_sampler_inside_mitsubas_wrappers():
    """Mitsuba's ``aov`` and ``moment`` integrators call ``sample()``: a new seed is a new image, the same
    seed the same image, and the mean over seeds converges to ``render()``'s estimate."""
    inner = {"type": "whitted", "area_samples": 1}
    wrapped = _area_lit_scene({"type": "aov", "aovs": "dd:depth", "integrator": inner})
    a0, a0b, a1 = (np.array(mi.render(wrapped, seed=s)) for s in (0, 0, 1))
    np.testing.assert_array_equal(a0, a0b)
    assert not np.array_equal(a0[..., :3], a1[..., :3])
    moment = _area_lit_scene({"type": "moment", "integrator": inner})
    m0, m1 = (np.array(mi.render(moment, seed=s)) for s in (0, 1))
    assert not np.array_equal(m0, m1)
    # Both paths estimate the same image: averaged over many seeds they agree within their noise.
    direct = _area_lit_scene(inner)
    n = 16
    mean_sample = sum(np.array(mi.render(wrapped, seed=s, spp=16))[..., :3] for s in range(n)) / n
    mean_render = sum(np.array(mi.render(direct, seed=s, spp=16)) for s in range(n)) / n
    assert abs(mean_sample.mean() - mean_render.mean()) < 0.01 * mean_render.mean()

