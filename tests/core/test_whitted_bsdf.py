"""The whitted_bsdf surface: its lobes against closed forms, its sampling against its pdf (chi^2),
and its delta weights against the dielectric Fresnel equations and Mitsuba's own dielectric."""

from __future__ import annotations

import math

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest
from mitsuba.chi2 import BSDFAdapter, ChiSquareTest, SphericalDomain


def bsdf(**params):
    return mi.load_dict({"type": "whitted_bsdf", **params})


def local_si(wi, n=1):
    si = dr.zeros(mi.SurfaceInteraction3f, n)
    si.wi = mi.Vector3f(wi)
    si.sh_frame = mi.Frame3f(mi.Vector3f(0, 0, 1))
    si.n = mi.Vector3f(0, 0, 1)
    return si


def direction(theta_deg, phi_deg=0.0):
    t, p = math.radians(theta_deg), math.radians(phi_deg)
    return [math.sin(t) * math.cos(p), math.sin(t) * math.sin(p), math.cos(t)]


def sample_lobe(b, flag, wi, mode=mi.TransportMode.Radiance):
    ctx = mi.BSDFContext(mode, +flag)
    bs, w = b.sample(ctx, local_si(wi), mi.Float(0.5), mi.Point2f(0.5, 0.5))
    return bs, np.array(w).ravel()


def test_eval_is_lambert_plus_normalised_blinn_phong():
    c_r, c_p, p = 0.6, 0.3, 20.0
    b = bsdf(diffuse_reflectance=c_r, specular_reflectance=c_p, exponent=p)
    wi, wo = direction(30, 0), direction(50, 180)
    h = np.array(wi) + np.array(wo)
    h /= np.linalg.norm(h)
    expected = (c_r / math.pi + c_p * (p + 8) / (8 * math.pi) * h[2] ** p) * wo[2]
    value = b.eval(mi.BSDFContext(), local_si(wi), mi.Vector3f(wo))
    np.testing.assert_allclose(np.array(value).ravel(), expected, rtol=1e-5)


def test_default_highlight_colour_is_one_minus_the_largest_diffuse_component():
    b = bsdf(diffuse_reflectance=[0.7, 0.2, 0.1])
    c_p = b.eval_attribute_3("specular_reflectance", local_si([0, 0, 1]))
    np.testing.assert_allclose(np.array(c_p).ravel(), [0.3, 0.3, 0.3], rtol=1e-6)


def test_back_side_receives_no_diffuse_or_highlight():
    b = bsdf(diffuse_reflectance=0.8)
    value = b.eval(mi.BSDFContext(), local_si(direction(120)), mi.Vector3f(direction(150)))
    assert dr.all(value == 0)


def test_diffuse_albedo_integrates_to_the_diffuse_reflectance():
    # Independent check: integrate eval over the hemisphere with uniform directions (no BSDF sampling).
    b = bsdf(diffuse_reflectance=0.8, specular_reflectance=0.0)
    n = 200_000
    u = mi.Point2f(dr.linspace(mi.Float, 0, 1, n, False) + 0.5 / n, mi.Float(np.random.default_rng(1).random(n)))
    wo = mi.warp.square_to_uniform_hemisphere(u)
    value = b.eval(mi.BSDFContext(), local_si(direction(40), n), wo)
    albedo = dr.mean(value.x)[0] * 2 * math.pi
    assert albedo == pytest.approx(0.8, rel=5e-3)


@pytest.mark.parametrize("wi_theta", [0.0, 35.0, 70.0])
@pytest.mark.parametrize("exponent", [4.0, 60.0])
def test_sampling_matches_pdf_chi2(wi_theta, exponent):
    sample_func, pdf_func = BSDFAdapter(
        "whitted_bsdf", {"type": "whitted_bsdf", "diffuse_reflectance": 0.4, "specular_reflectance": 0.5,
                         "exponent": exponent}, wi=direction(wi_theta))
    chi2 = ChiSquareTest(domain=SphericalDomain(), sample_func=sample_func, pdf_func=pdf_func,
                         sample_dim=3, res=101, ires=16)
    assert chi2.run(), chi2.messages


def test_sample_weight_is_eval_over_pdf_for_smooth_lobes():
    b = bsdf(diffuse_reflectance=0.5, specular_reflectance=0.4, exponent=16.0)
    n = 4096
    rng = np.random.default_rng(3)
    si = local_si(direction(25, 10), n)
    ctx = mi.BSDFContext()
    bs, w = b.sample(ctx, si, mi.Float(rng.random(n)), mi.Point2f(rng.random(n), rng.random(n)))
    ok = bs.pdf > 0
    f, pdf = b.eval_pdf(ctx, si, bs.wo)
    np.testing.assert_allclose(np.array(dr.select(ok, w.x, 0)), np.array(dr.select(ok, f.x / pdf, 0)), rtol=2e-4)
    np.testing.assert_allclose(np.array(dr.select(ok, bs.pdf, 0)), np.array(dr.select(ok, pdf, 0)), rtol=2e-4)


def test_constant_mode_mirror_and_refraction_weights():
    b = bsdf(diffuse_reflectance=0.0, reflectivity=0.3, transmittance=0.6, eta=1.5)
    wi = direction(40)
    bs, w = sample_lobe(b, mi.BSDFFlags.DeltaReflection, wi)
    np.testing.assert_allclose(w, 0.3, rtol=1e-6)
    np.testing.assert_allclose(np.array(bs.wo).ravel(), [-wi[0], -wi[1], wi[2]], atol=1e-6)
    bs, w = sample_lobe(b, mi.BSDFFlags.DeltaTransmission, wi, mi.TransportMode.Importance)
    np.testing.assert_allclose(w, 0.6, rtol=1e-6)
    # Snell: sin(theta_t) = sin(40) / 1.5, going down into the surface
    sin_t = math.sin(math.radians(40)) / 1.5
    np.testing.assert_allclose(np.array(bs.wo).ravel(), [-sin_t, 0, -math.sqrt(1 - sin_t**2)], atol=1e-6)
    assert bs.eta[0] == pytest.approx(1.5)
    # Radiance transport carries (n_i / n_t)^2 = 1 / 1.5^2 on the way in.
    _, w = sample_lobe(b, mi.BSDFFlags.DeltaTransmission, wi)
    np.testing.assert_allclose(w, 0.6 / 1.5**2, rtol=1e-6)


def test_constant_mode_total_internal_reflection_moves_transmission_into_reflection():
    b = bsdf(diffuse_reflectance=0.0, reflectivity=0.3, transmittance=0.6, eta=1.5)
    wi = direction(180 - 50)  # inside the glass, 50 deg > critical angle 41.8 deg
    _, w_r = sample_lobe(b, mi.BSDFFlags.DeltaReflection, wi)
    _, w_t = sample_lobe(b, mi.BSDFFlags.DeltaTransmission, wi)
    np.testing.assert_allclose(w_r, 0.9, rtol=1e-6)
    assert np.all(w_t == 0)


@pytest.mark.parametrize("theta", [0.0, 30.0, 60.0, 85.0, 150.0, 135.0])
def test_fresnel_mode_equals_mitsubas_dielectric(theta):
    ours = bsdf(diffuse_reflectance=0.0, specular_reflectance=0.0, reflectivity=1.0, transmittance=1.0,
                eta=1.5, fresnel=True)
    theirs = mi.load_dict({"type": "dielectric", "int_ior": 1.5, "ext_ior": 1.0})
    wi = direction(theta)
    for flag in (mi.BSDFFlags.DeltaReflection, mi.BSDFFlags.DeltaTransmission):
        bs_o, w_o = sample_lobe(ours, flag, wi)
        bs_t, w_t = sample_lobe(theirs, flag, wi)
        np.testing.assert_allclose(w_o, w_t, rtol=1e-5, atol=1e-7)
        if w_t.max() > 0:
            np.testing.assert_allclose(np.array(bs_o.wo).ravel(), np.array(bs_t.wo).ravel(), atol=1e-6)
            assert bs_o.eta[0] == pytest.approx(bs_t.eta[0], rel=1e-6)


def test_flags_list_only_the_lobes_that_are_present():
    assert not mi.has_flag(bsdf(reflectivity=0.0).flags(), mi.BSDFFlags.Delta)
    assert mi.has_flag(bsdf(reflectivity=0.5).flags(), mi.BSDFFlags.DeltaReflection)
    assert mi.has_flag(bsdf(transmittance=0.5).flags(), mi.BSDFFlags.DeltaTransmission)
    assert not mi.has_flag(bsdf(diffuse_reflectance=1.0).flags(), mi.BSDFFlags.Glossy)


def test_bad_parameters_are_rejected_with_the_parameter_name():
    with pytest.raises(RuntimeError, match="exponent"):
        bsdf(exponent=-1.0)
    with pytest.raises(RuntimeError, match="eta"):
        bsdf(eta=0.0)
