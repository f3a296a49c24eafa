"""Glossy and translucent rays (``glossy_depth``, ``glossy_samples``) against Mitsuba's ``path``."""

from __future__ import annotations

import mitsuba as mi
import numpy as np
import pytest

from whitted_plugin import reference
from whitted_plugin.integrators.glossy import GLOSSY, HONOURS_TYPES, spawns_glossy

from .reference_scenes import sidak_z_test


def rough_scene(integrator: dict, wrap: bool = False, res=(30, 12)) -> mi.Scene:
    """:func:`whitted_plugin.reference.glossy_scene` (rough conductor, dielectric and plastic; point,
    area and environment light) with ``integrator``; ``wrap``: the BSDFs in the glossy wrapper (for path)."""
    scene = reference.with_integrator(reference.glossy_scene(*res), integrator)
    return mi.load_dict(reference.whittedize(scene, glossy=True) if wrap else scene)


def moments(scene: mi.Scene, nested: dict, spp: int, seed: int):
    img = np.array(mi.render(scene, spp=spp, seed=seed, integrator=mi.load_dict({"type": "moment", "nested": nested})))
    mean = img[..., 3:6]
    return mean, np.maximum(img[..., 6:9] - mean**2, 0.0)


def test_glossy_rays_match_path_on_rough_conductor_dielectric_and_plastic():
    """Whitted's glossy rays (MIS with the shadow rays) against path with the wrapper sampling the same
    lobes (glossy_depth >= max_depth: every hit of both samples its glossy lobes); both are noisy,
    so the Z-test uses both variances."""
    D, spp_w, spp_p = 3, 160, 4096
    whitted = {"type": "whitted", "max_depth": D, "glossy_depth": D, "glossy_samples": 4}
    path = {"type": "path", "max_depth": D + 1, "rr_depth": 100}
    mw, vw = moments(rough_scene(whitted), whitted, spp_w, seed=3)
    mp, vp = moments(rough_scene(path, wrap=True), path, spp_p, seed=1)
    rel_mean = abs(mw.mean() - mp.mean()) / mp.mean()
    assert rel_mean < 5e-3, f"mean differs by {rel_mean:.3%}"
    # sidak_z_test's z = |mean - ref| sqrt(spp / var): with var = vp + vw spp_p / spp_w it is the two-sample z;
    # the last term stands for float rounding (1e-5 of the mean), where both see the sky alone (variance ~0).
    var = vp + vw * (spp_p / spp_w) + spp_p * (1e-5 * mp) ** 2
    # path reaches a light through the dielectric's inner glossy bounces as a rare event: pixel-channels
    # where it has fewer than 30 contributing samples are not Z-tested (sidak_z_test's min_hits).
    passed, p, n, _ = sidak_z_test(mp, var, mw, spp_p, min_hits=30.0)
    assert n > 0.5 * mp.size
    assert passed, f"per-pixel Z-test failed: Sidak-corrected p = {p:.3g} over {n} pixel-channels"


def test_rough_metal_reflects_the_scene_only_with_glossy_rays():
    """Without glossy rays the rough metal shows only the highlights of the lights; with them it
    reflects the lit floor (and the other spheres), so it is brighter and no longer black elsewhere."""
    def render(depth):
        scene = rough_scene({"type": "whitted", "max_depth": 3, "glossy_depth": depth})
        return np.array(mi.render(scene, spp=4, seed=0))[..., :3]
    off, on = render(0), render(2)
    metal = np.s_[3:, 20:]  # the conductor's third of the frame, below the horizon
    assert on[metal].mean() > 1.2 * off[metal].mean()


def test_same_seed_gives_the_same_image_bit_for_bit_and_another_seed_another():
    scene = rough_scene({"type": "whitted", "max_depth": 3, "glossy_depth": 2}, res=(12, 6))
    a, b, c = (np.array(mi.render(scene, spp=2, seed=s)) for s in (5, 5, 6))
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_glossy_depth_defaults_to_on_in_physical_and_off_in_classic():
    def render(**kw):
        return np.array(mi.render(rough_scene({"type": "whitted", "max_depth": 3, **kw}, res=(12, 6)), spp=1))
    assert np.array_equal(render(shading="classic"), render(shading="classic", glossy_depth=0))
    assert np.array_equal(render(), render(glossy_depth=2))
    assert not np.array_equal(render(), render(glossy_depth=0))


def _frame(n: int):
    import drjit as dr

    si = dr.zeros(mi.SurfaceInteraction3f, n)
    si.sh_frame = mi.Frame3f(mi.Vector3f(0, 0, 1))
    si.n = mi.Vector3f(0, 0, 1)
    si.wi = dr.normalize(mi.Vector3f(0.3, 0.1, 0.9))
    si.uv = mi.Point2f(0.5)
    return si


def _glossy_only(bsdf: mi.BSDF, n: int = 256) -> bool:
    """Whether a glossy-only context samples only glossy lobes and evaluates only those."""
    rng = mi.PCG32(n)
    si = _frame(n)
    ctx = mi.BSDFContext(mi.TransportMode.Radiance, GLOSSY)
    bs, _ = bsdf.sample(ctx, si, rng.next_float32(), mi.Point2f(rng.next_float32(), rng.next_float32()))
    sampled = np.broadcast_to(np.array(bs.sampled_type), (n,))[np.broadcast_to(np.array(bs.pdf), (n,)) > 0]
    rest = mi.BSDFContext(mi.TransportMode.Radiance, int(mi.BSDFFlags.All) & ~GLOSSY)
    f_all, f_g, f_rest = (np.array(bsdf.eval(c, si, bs.wo)) for c in (mi.BSDFContext(), ctx, rest))
    return bool(np.all(sampled & GLOSSY) and np.allclose(f_all, f_g + f_rest, rtol=1e-5, atol=1e-6))


@pytest.mark.parametrize("bsdf", [
    {"type": "roughconductor"}, {"type": "roughdielectric"}, {"type": "roughplastic"},
    {"type": "twosided", "bsdf": {"type": "roughconductor"}},
    {"type": "blendbsdf", "weight": 0.5, "bsdf_0": {"type": "diffuse"}, "bsdf_1": {"type": "roughconductor"}},
])
def test_the_bsdfs_that_spawn_glossy_rays_sample_and_evaluate_their_glossy_lobes_alone(bsdf):
    b = mi.load_dict(bsdf)
    assert b.class_name() in HONOURS_TYPES and spawns_glossy(b)
    assert _glossy_only(b)


def test_principled_ignores_the_lobe_types_so_it_spawns_glossy_rays_only_at_the_top_of_a_bsdf():
    """A glossy-only context still samples and evaluates principled's diffuse lobe: at the top of a
    shape's BSDF its glossy part is the whole less its diffuse part (integrators/principled.py);
    inside a composite, which would hand it the restricted context, it spawns none, and the note says so."""
    from whitted_plugin.integrators.glossy import Glossy, notes

    b = mi.load_dict({"type": "principled", "roughness": 0.3, "spec_trans": 0.5})
    assert not _glossy_only(b)
    assert spawns_glossy(b)
    blend = mi.load_dict({"type": "blendbsdf", "id": "coated", "weight": 0.5, "bsdf_0": {"type": "diffuse"},
                          "bsdf_1": {"type": "principled"}})
    assert not spawns_glossy(blend)
    note = notes([blend], Glossy(2, 4, 3, False))[0]
    assert note.startswith("BlendBSDF around Principled (coated): glossy lobes are lit by shadow rays only")


def _phong(glossy_reflection: bool = True, **kw) -> mi.BSDF:
    return mi.load_dict({"type": "whitted_bsdf", "diffuse_reflectance": 0.3, "specular_reflectance": 0.5,
                         "exponent": 30.0, "reflectivity": 0.3, "glossy_reflection": glossy_reflection, **kw})


def test_whitted_bsdf_spawns_glossy_rays_only_with_glossy_reflection_and_samples_its_phong_lobe_alone():
    from whitted_plugin.integrators.glossy import Glossy, notes

    assert not spawns_glossy(_phong(False))
    assert "glossy_reflection" in notes([_phong(False)], Glossy(2, 4, 3, False))[0]
    b = _phong()
    assert spawns_glossy(b) and _glossy_only(b)
    assert spawns_glossy(mi.load_dict({"type": "blendbsdf", "weight": 0.5, "bsdf_0": {"type": "diffuse"}, "bsdf_1": b}))
    # sample()'s weight is eval / pdf of the glossy-only context (the glossy rays' throughput f cos / pdf)
    rng, si = mi.PCG32(512), _frame(512)
    ctx = mi.BSDFContext(mi.TransportMode.Radiance, GLOSSY)
    bs, w = b.sample(ctx, si, rng.next_float32(), mi.Point2f(rng.next_float32(), rng.next_float32()))
    f, pdf = b.eval_pdf(ctx, si, bs.wo)
    ok = np.array(bs.pdf) > 0
    assert ok.mean() > 0.8 and np.all(np.array(bs.sampled_type)[ok] == int(mi.BSDFFlags.GlossyReflection))
    assert np.allclose(np.array(bs.pdf)[ok], np.array(pdf)[ok], rtol=1e-4)
    assert np.allclose(np.array(w)[:, ok], (np.array(f) / np.maximum(np.array(pdf), 1e-30))[:, ok], rtol=1e-4)


@pytest.mark.parametrize("exponent", [10.0, 200.0])
def test_whitted_bsdf_phong_lobe_pdf_matches_its_samples_chi2(exponent, tmp_path, monkeypatch):
    """Mitsuba's chi^2 test of sample() against pdf() under a glossy-only context (ires 16: a sharp
    lobe's cells need a fine integration of the pdf); the pdf's integral is the fraction of valid
    samples (directions below the horizon are dropped by both)."""
    import drjit as dr
    from mitsuba.chi2 import BSDFAdapter, ChiSquareTest, SphericalDomain

    monkeypatch.chdir(tmp_path)  # a rejected test writes chi2_data.py to the working directory
    d = {"type": "whitted_bsdf", "diffuse_reflectance": 0.3, "specular_reflectance": 0.5, "exponent": exponent,
         "glossy_reflection": True}
    sample, pdf = BSDFAdapter("whitted_bsdf", d, wi=dr.normalize(mi.Vector3f(0.6, 0.1, 0.79)),
                              ctx=mi.BSDFContext(mi.TransportMode.Radiance, GLOSSY))
    chi2 = ChiSquareTest(domain=SphericalDomain(), sample_func=sample, pdf_func=pdf, sample_dim=3,
                         sample_count=200_000, res=51, ires=16)
    assert chi2.run(), chi2.messages


def test_phong_glossy_rays_match_path_on_diffuse_glass_and_metal_phong():
    """whitted_bsdf with glossy_reflection (Phong over diffuse, over Fresnel glass, alone) against path
    with the glossy wrapper. max_depth 5: at 3 the Fresnel sphere's inner chains under the constant
    sky are cut one bounce apart by the two integrators (whitted 2 % darker with or without glossy
    rays; at 6 they agree); one glossy ray per hit keeps the tree small. Without glossy rays whitted
    misses what the Phong lobes reflect of the scene, and the same test sees it."""
    D, spp_w, spp_p = 5, 256, 4096
    whitted = {"type": "whitted", "max_depth": D, "glossy_depth": D, "glossy_samples": 1}
    path = {"type": "path", "max_depth": D + 1, "rr_depth": 100}
    scene = reference.glossy_scene(30, 12, reference.PHONG_BSDFS)
    mp, vp = moments(mi.load_dict(reference.whittedize(reference.with_integrator(scene, path), glossy=True)),
                     path, spp_p, seed=1)
    for depth in (D, 0):
        w = dict(whitted, glossy_depth=depth)
        mw, vw = moments(mi.load_dict(reference.with_integrator(scene, w)), w, spp_w, seed=3)
        rel_mean = (mw.mean() - mp.mean()) / mp.mean()
        var = vp + vw * (spp_p / spp_w) + spp_p * (1e-5 * mp) ** 2
        passed, p, n, _ = sidak_z_test(mp, var, mw, spp_p, min_hits=30.0)
        if depth == 0:
            assert rel_mean < -0.05 and not passed
            continue
        assert abs(rel_mean) < 5e-3, f"mean differs by {rel_mean:.3%}"
        assert n > 0.5 * mp.size
        assert passed, f"per-pixel Z-test failed: Sidak-corrected p = {p:.3g} over {n} pixel-channels"


PRINCIPLED = {
    "p_plastic": {"type": "principled", "base_color": {"type": "rgb", "value": [0.2, 0.3, 0.6]}, "roughness": 0.3,
                  "sheen": 0.3},
    "p_glass": {"type": "principled", "base_color": {"type": "rgb", "value": [0.9, 0.9, 0.9]}, "roughness": 0.25,
                "spec_trans": 1.0, "eta": 1.5},
    "p_metal": {"type": "principled", "base_color": {"type": "rgb", "value": [0.9, 0.7, 0.4]}, "roughness": 0.3,
                "metallic": 1.0, "clearcoat": 0.5},
}


@pytest.mark.parametrize("params", [{}, {"roughness": 0.3, "sheen": 0.5, "sheen_tint": 0.3, "flatness": 0.4},
                                    {"roughness": 0.8, "metallic": 0.4, "sheen": 0.2, "sheen_tint": 0.5}])
def test_principled_diffuse_part_equals_mitsubas_principled_without_its_specular_lobes(params):
    """Mitsuba's own principled with specular 0 (eta 1: no Fresnel reflection, hence no metallic lobe
    either) and no clearcoat is its diffuse part. (Not with spec_trans: Mitsuba then raises specular
    to 1e-3; the glossy-rays test below covers a transmitting principled.)"""
    from whitted_plugin.integrators.principled import diffuse_part

    base = {"type": "principled", "base_color": {"type": "rgb", "value": [0.8, 0.3, 0.2]}, **params}
    n = 4096
    rng, si = mi.PCG32(n), _frame(n)
    wo = mi.warp.square_to_uniform_sphere(mi.Point2f(rng.next_float32(), rng.next_float32()))
    bare = mi.load_dict(dict(base, specular=0.0))
    want = np.array(bare.eval(mi.BSDFContext(), si, wo))
    got = np.array(diffuse_part(mi.load_dict(dict(base, clearcoat=0.7)), si, wo, mi.Bool(True)))
    assert want.max() > 0.05 and np.allclose(got, want, rtol=1e-5, atol=1e-7)


def test_principled_glossy_rays_match_path_on_plastic_glass_and_metal():
    """Principled surfaces (diffuse + specular + sheen; rough glass; metal with clearcoat) against
    path with the glossy wrapper, which samples the whole principled and weights each direction by
    its glossy part (as whitted's glossy rays do). For the diffuse-free glass and metal the wrapper
    keeps the pdf (path's MIS: the rough glass seen through is otherwise heavy-tailed); max_depth 5
    and one glossy ray per hit, as for the Phong test. Without glossy rays whitted is 26 % darker."""
    D, spp_w, spp_p = 5, 256, 8192
    whitted = {"type": "whitted", "max_depth": D, "glossy_depth": D, "glossy_samples": 1}
    path = {"type": "path", "max_depth": D + 1, "rr_depth": 100}
    scene = reference.glossy_scene(30, 12, PRINCIPLED)
    mp, vp = moments(mi.load_dict(reference.whittedize(reference.with_integrator(scene, path), glossy=True)),
                     path, spp_p, seed=1)
    mw, vw = moments(mi.load_dict(reference.with_integrator(scene, whitted)), whitted, spp_w, seed=3)
    rel_mean = (mw.mean() - mp.mean()) / mp.mean()
    rel_se = np.sqrt((vw / spp_w + vp / spp_p).sum()) / mw.size / mp.mean()
    assert abs(rel_mean) < 4 * rel_se, f"mean differs by {rel_mean:.3%} (standard error {rel_se:.3%})"
    var = vp + vw * (spp_p / spp_w) + spp_p * (1e-5 * mp) ** 2
    passed, p, n, _ = sidak_z_test(mp, var, mw, spp_p, min_hits=30.0)
    assert n > 0.5 * mp.size
    assert passed, f"per-pixel Z-test failed: Sidak-corrected p = {p:.3g} over {n} pixel-channels"
    off = dict(whitted, glossy_depth=0)
    m0, _ = moments(mi.load_dict(reference.with_integrator(scene, off)), off, 16, seed=3)
    assert m0.mean() < 0.9 * mp.mean()
