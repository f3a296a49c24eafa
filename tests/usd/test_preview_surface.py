"""``UsdPreviewSurface`` read as Cycles reads it (a Principled BSDF: diffuse base under a GGX dielectric
layer), and the project's ``whitted:*`` parameters keeping their meaning."""

from __future__ import annotations

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

from whitted_plugin import usd
from whitted_plugin.usd.materials import layer_albedo, principled_bsdf


def _albedo(bsdf: mi.BSDF, mu: np.ndarray, n: int = 192) -> np.ndarray:
    """Mitsuba's own directional albedo int f cos dw_o of ``bsdf`` for incidence cosines ``mu``: midpoint
    quadrature of ``eval`` over the hemisphere in (cos, phi), n x n points per cosine."""
    c = (np.arange(n) + 0.5) / n
    mu_i, z, phi = (a.ravel() for a in np.meshgrid(mu, c, 2 * np.pi * c, indexing="ij"))
    r = np.sqrt(1 - z * z)
    si = dr.zeros(mi.SurfaceInteraction3f, mu_i.size)
    si.wi = mi.Vector3f(mi.Float(np.sqrt(1 - mu_i * mu_i)), 0.0, mi.Float(mu_i))
    si.sh_frame = mi.Frame3f(mi.Vector3f(0, 0, 1))
    f = bsdf.eval(mi.BSDFContext(), si, mi.Vector3f(mi.Float(r * np.cos(phi)), mi.Float(r * np.sin(phi)),
                                                      mi.Float(z)))
    return (f.numpy()[0] if f.numpy().ndim > 1 else f.numpy()).reshape(len(mu), n * n).mean(axis=1) * 2 * np.pi


@pytest.mark.parametrize("alpha", [0.09, 0.25, 0.64])  # the reference's grid resolves these lobes
def test_layer_albedo_is_the_hemispherical_average_of_mitsubas_own_dielectric_lobe(alpha):
    lobe = mi.load_dict({"type": "roughconductor", "distribution": "ggx", "alpha": alpha, "eta": 1.5, "k": 0.0,
                         "sample_visible": False})
    mu = (np.arange(16) + 0.5) / 16
    reference = float(2 * np.mean(_albedo(lobe, mu) * mu))
    assert layer_albedo(alpha, 1.5) == pytest.approx(reference, rel=0.02)


def test_smooth_layer_albedo_is_the_hemispherical_fresnel_average():
    # 2 int F(mu) mu dmu for eta 1.5: 0.0918 (the complement of the diffuse transmittance 0.908).
    assert layer_albedo(0.0, 1.5) == pytest.approx(0.0918, abs=5e-4)


def test_white_principled_surface_conserves_energy_as_cycles_layering_does():
    """Base 1 under the layer: the diffuse gets 1 - E, the layer E (E its average albedo), so the
    directional albedo is 1 - E + E(mu): 1 on average, within the spread of E(mu) at any angle."""
    bsdf = mi.load_dict(principled_bsdf({"type": "rgb", "value": [1.0, 1.0, 1.0]}, 0.0, 0.5, 1.5))
    albedo = _albedo(bsdf, np.array([0.95, 0.7, 0.5, 0.3]))
    assert np.all(np.abs(albedo - 1.0) < 0.05), albedo
    mu = (np.arange(16) + 0.5) / 16
    assert 2 * np.mean(_albedo(bsdf, mu) * mu) == pytest.approx(1.0, abs=0.01)


SURFACE = """
def Material "m"
{{
    token outputs:surface.connect = </m/s.outputs:surface>
    {material_attrs}
    def Shader "s"
    {{
        uniform token info:id = "UsdPreviewSurface"
        color3f inputs:diffuseColor = (0.5, 0.4, 0.3)
        {inputs}
        token outputs:surface
    }}
}}
def Sphere "ball" (prepend apiSchemas = ["MaterialBindingAPI"])
{{
    rel material:binding = </m>
}}
"""


def _bsdf(write_usda, inputs="", material_attrs="") -> dict:
    spec = usd.read(write_usda("m.usda", SURFACE.format(inputs=inputs, material_attrs=material_attrs)))
    assert spec.report.warnings == [] or all(w.kind == "default-light" for w in spec.report.warnings)
    return spec.materials["/m"].bsdf


def test_preview_surface_is_a_diffuse_base_under_a_dielectric_layer(write_usda):
    bsdf = _bsdf(write_usda, "float inputs:roughness = 0.5\n        float inputs:ior = 1.5")
    assert bsdf["type"] == "blendbsdf" and bsdf["weight"] == pytest.approx(layer_albedo(0.25, 1.5))
    assert bsdf["bsdf_0"]["type"] == "diffuse"
    assert bsdf["bsdf_0"]["reflectance"]["value"] == pytest.approx([0.5, 0.4, 0.3])
    lobe = bsdf["bsdf_1"]
    assert lobe["type"] == "roughconductor" and lobe["alpha"] == pytest.approx(0.25)
    assert lobe["eta"] == pytest.approx(1.5) and lobe["k"] == 0.0
    assert lobe["specular_reflectance"] == pytest.approx(1 / bsdf["weight"])


def test_blenders_specular_input_scales_f0_as_its_specular_ior_level(write_usda):
    # Blender writes its Specular IOR Level as inputs:specular; 0 leaves the bare diffuse base.
    assert _bsdf(write_usda, "float inputs:specular = 0")["type"] == "diffuse"
    level1 = _bsdf(write_usda, "float inputs:specular = 1\n        float inputs:roughness = 0")
    f0 = 2 * ((1.5 - 1) / (1.5 + 1)) ** 2
    eta = level1["bsdf_1"]["eta"]
    assert ((eta - 1) / (eta + 1)) ** 2 == pytest.approx(f0) and level1["bsdf_1"]["type"] == "conductor"


def test_metallic_preview_surface_is_a_conductor_of_its_base_colour(write_usda):
    bsdf = _bsdf(write_usda, "float inputs:metallic = 1\n        float inputs:roughness = 0.4")
    assert bsdf["type"] == "roughconductor" and bsdf["alpha"] == pytest.approx(0.16)
    assert bsdf["specular_reflectance"]["value"] == pytest.approx([0.5, 0.4, 0.3])


def test_whitted_attributes_keep_their_meaning(write_usda):
    bsdf = _bsdf(write_usda, material_attrs="color3f whitted:reflectivity = (0.3, 0.3, 0.3)\n"
                                            "    float whitted:exponent = 50\n    bool whitted:fresnel = 0")
    assert bsdf["type"] == "whitted_bsdf"
    assert bsdf["reflectivity"]["value"] == pytest.approx([0.3, 0.3, 0.3]) and bsdf["exponent"] == 50.0
    assert bsdf["fresnel"] is False
    assert bsdf["diffuse_reflectance"]["value"] == pytest.approx([0.5, 0.4, 0.3])


def test_whitted_glossy_attribute_makes_the_phong_lobe_spawn_glossy_rays(write_usda):
    from whitted_plugin.integrators.glossy import spawns_glossy

    bsdf = _bsdf(write_usda, material_attrs="bool whitted:glossy = 1")
    assert bsdf["type"] == "whitted_bsdf" and bsdf["glossy_reflection"] is True
    assert spawns_glossy(mi.load_dict(bsdf))
    assert "glossy_reflection" not in _bsdf(write_usda, material_attrs="bool whitted:fresnel = 0")
