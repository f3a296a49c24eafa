"""whitted_bsdf's parameters: textures on every spectrum parameter, every parameter in
``mi.traverse`` and changed by ``params.update()`` as the closed forms say, and its derivatives
under Mitsuba's ``prb`` against central finite differences."""

from __future__ import annotations

import math

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

SPECTRA = ("diffuse_reflectance", "specular_reflectance", "reflectivity", "transmittance")


def bsdf(**params):
    return mi.load_dict({"type": "whitted_bsdf", **params})


def tex(rgb, size=1):
    data = np.tile(np.array(rgb, dtype=np.float32), (size, size, 1))
    return {"type": "bitmap", "bitmap": mi.Bitmap(data), "raw": True, "filter_type": "nearest"}


def local_si(wi, n=1):
    si = dr.zeros(mi.SurfaceInteraction3f, n)
    si.wi = mi.Vector3f(wi)
    si.sh_frame = mi.Frame3f(mi.Vector3f(0, 0, 1))
    si.n = mi.Vector3f(0, 0, 1)
    si.uv = mi.Point2f(0.5, 0.5)
    return si


def direction(theta_deg):
    t = math.radians(theta_deg)
    return [math.sin(t), 0.0, math.cos(t)]


def lobe(b, flag, wi, mode=mi.TransportMode.Radiance):
    bs, w = b.sample(mi.BSDFContext(mode, +flag), local_si(wi), mi.Float(0.5), mi.Point2f(0.5, 0.5))
    return bs, np.array(w).ravel()


# -- textures ------------------------------------------------------------------------------------

def test_a_texture_on_every_spectrum_parameter_loads_and_evaluates():
    # Before: a texture on specular_reflectance, reflectivity or transmittance failed at load
    # (TypeError: float() argument must be ... not 'Float', from Param.mean()).
    values = {"diffuse_reflectance": [0.6, 0.4, 0.2], "specular_reflectance": [0.3, 0.2, 0.1],
              "reflectivity": [0.25, 0.25, 0.25], "transmittance": [0.5, 0.5, 0.5]}
    b = bsdf(**{k: tex(v) for k, v in values.items()}, exponent=10.0)
    si = local_si(direction(30))
    for k, v in values.items():
        np.testing.assert_allclose(np.array(b.eval_attribute_3(k, si)).ravel(), v, rtol=1e-6)
    np.testing.assert_allclose(np.array(b.eval_diffuse_reflectance(si)).ravel(), values["diffuse_reflectance"])
    _, w = lobe(b, mi.BSDFFlags.DeltaReflection, direction(30))
    np.testing.assert_allclose(w, 0.25, rtol=1e-6)
    _, w = lobe(b, mi.BSDFFlags.DeltaTransmission, direction(30), mi.TransportMode.Importance)
    np.testing.assert_allclose(w, 0.5, rtol=1e-6)
    wo = mi.Vector3f(direction(-50))
    h = np.array(direction(30)) + np.array(direction(-50))
    h /= np.linalg.norm(h)
    expected = (np.array(values["diffuse_reflectance"]) / math.pi
                + np.array(values["specular_reflectance"]) * 18 / (8 * math.pi) * h[2] ** 10) * wo.z[0]
    np.testing.assert_allclose(np.array(b.eval(mi.BSDFContext(), si, wo)).ravel(), expected, rtol=1e-5)


def test_flags_are_conservative_for_textures():
    # A texture that is zero everywhere still means "may have that lobe".
    b = bsdf(specular_reflectance=tex([0, 0, 0]), reflectivity=tex([0, 0, 0]), transmittance=tex([0, 0, 0]))
    for flag in (mi.BSDFFlags.GlossyReflection, mi.BSDFFlags.DeltaReflection, mi.BSDFFlags.DeltaTransmission):
        assert mi.has_flag(b.flags(), flag)


def test_default_highlight_follows_a_textured_diffuse_colour():
    b = bsdf(diffuse_reflectance=tex([0.7, 0.2, 0.1]))
    c_p = b.eval_attribute_3("specular_reflectance", local_si([0, 0, 1]))
    np.testing.assert_allclose(np.array(c_p).ravel(), 0.3, rtol=1e-6)


# -- traversal -----------------------------------------------------------------------------------

def test_traverse_lists_every_parameter():
    # Before: 0 keys for constant parameters.
    params = mi.traverse(bsdf(reflectivity=0.2))
    assert set(params.keys()) == set(SPECTRA) | {"exponent", "eta"}
    params = mi.traverse(bsdf(diffuse_reflectance=tex([0.5, 0.5, 0.5])))
    assert "diffuse_reflectance.data" in params
    assert "specular_reflectance" not in params  # derived per interaction from the texture


def test_update_reflectivity_changes_the_mirror_weight_and_the_flags():
    b = bsdf(diffuse_reflectance=0.5, reflectivity=0.0)
    assert not mi.has_flag(b.flags(), mi.BSDFFlags.Delta)
    params = mi.traverse(b)
    params["reflectivity"] = mi.Color3f(0.2)
    params.update()
    assert mi.has_flag(b.flags(), mi.BSDFFlags.DeltaReflection)
    _, w = lobe(b, mi.BSDFFlags.DeltaReflection, direction(40))
    np.testing.assert_allclose(w, 0.2, rtol=1e-6)
    params["reflectivity"] = mi.Color3f(0.5, 0.4, 0.3)
    params.update()
    _, w = lobe(b, mi.BSDFFlags.DeltaReflection, direction(40))
    np.testing.assert_allclose(w, [0.5, 0.4, 0.3], rtol=1e-6)


def test_update_eta_changes_the_refracted_direction_as_snell_says():
    b = bsdf(diffuse_reflectance=0.0, transmittance=1.0, eta=1.5)
    params = mi.traverse(b)
    params["eta"] = mi.Float(1.2)
    params.update()
    bs, w = lobe(b, mi.BSDFFlags.DeltaTransmission, direction(40))
    sin_t = math.sin(math.radians(40)) / 1.2
    np.testing.assert_allclose(np.array(bs.wo).ravel(), [-sin_t, 0, -math.sqrt(1 - sin_t**2)], atol=1e-6)
    np.testing.assert_allclose(w, 1 / 1.2**2, rtol=1e-6)
    assert bs.eta[0] == pytest.approx(1.2)
    params["eta"] = mi.Float(-1.0)
    with pytest.raises(ValueError, match="eta"):
        params.update()


def test_update_colours_and_exponent_change_eval_as_the_closed_form_says():
    b = bsdf(diffuse_reflectance=0.6, specular_reflectance=0.3, exponent=20.0)
    params = mi.traverse(b)
    params["diffuse_reflectance"] = mi.Color3f(0.2, 0.4, 0.1)
    params["specular_reflectance"] = mi.Color3f(0.5)
    params["exponent"] = mi.Float(7.0)
    params.update()
    wi, wo = direction(30), direction(-50)
    h = np.array(wi) + np.array(wo)
    h /= np.linalg.norm(h)
    expected = (np.array([0.2, 0.4, 0.1]) / math.pi + 0.5 * 15 / (8 * math.pi) * h[2] ** 7) * wo[2]
    value = b.eval(mi.BSDFContext(), local_si(wi), mi.Vector3f(wo))
    np.testing.assert_allclose(np.array(value).ravel(), expected, rtol=1e-5)
    assert b.eval_attribute_1("exponent", local_si(wi))[0] == pytest.approx(7.0)


def test_derived_highlight_follows_the_diffuse_colour_until_it_is_set():
    b = bsdf(diffuse_reflectance=[0.7, 0.2, 0.1])
    params = mi.traverse(b)
    params["diffuse_reflectance"] = mi.Color3f(0.4, 0.1, 0.1)
    params.update()
    si = local_si([0, 0, 1])
    np.testing.assert_allclose(np.array(b.eval_attribute_3("specular_reflectance", si)).ravel(), 0.6, rtol=1e-6)
    np.testing.assert_allclose(np.array(params["specular_reflectance"]).ravel(), 0.6, rtol=1e-6)
    params["specular_reflectance"] = mi.Color3f(0.1)
    params.update()
    params["diffuse_reflectance"] = mi.Color3f(0.9)
    params.update()
    np.testing.assert_allclose(np.array(b.eval_attribute_3("specular_reflectance", si)).ravel(), 0.1, rtol=1e-6)
    params["specular_reflectance"] = mi.Color3f(0.0)
    params.update()
    assert not mi.has_flag(b.flags(), mi.BSDFFlags.Glossy)


# -- derivatives ---------------------------------------------------------------------------------

def test_lobe_selection_is_detached_from_the_sample_weight():
    # The mirror lobe's weight k_s / P(mirror) does not depend on c_r: P only chooses.
    b = bsdf(diffuse_reflectance=0.4, specular_reflectance=0.0, reflectivity=0.5)
    params = mi.traverse(b)
    dr.enable_grad(params["diffuse_reflectance"])
    params.update()
    si = local_si(direction(30))
    bs, w = b.sample(mi.BSDFContext(), si, mi.Float(0.01), mi.Point2f(0.5, 0.5))  # picks the mirror
    assert mi.has_flag(bs.sampled_type, mi.BSDFFlags.DeltaReflection)[0]
    dr.backward(w.x, flags=dr.ADFlag.Default | dr.ADFlag.AllowNoGrad)
    assert dr.grad(params["diffuse_reflectance"]).x[0] == 0
    # A diffuse sample's weight is f / pdf with pdf detached: d/dc_r = (cos/pi) / pdf.
    dr.set_grad(params["diffuse_reflectance"], 0)
    bs, w = b.sample(mi.BSDFContext(), si, mi.Float(0.9), mi.Point2f(0.3, 0.6))
    assert mi.has_flag(bs.sampled_type, mi.BSDFFlags.DiffuseReflection)[0]
    dr.backward(w.x)
    expected = bs.wo.z[0] / math.pi / bs.pdf[0]
    assert dr.grad(params["diffuse_reflectance"]).x[0] == pytest.approx(expected, rel=1e-5)


def _scene(floor_bsdf, res=32):
    return mi.load_dict({
        "type": "scene",
        "sensor": {"type": "perspective", "fov": 45,
                   "to_world": mi.ScalarTransform4f().look_at([0, 2.0, -4.0], [0, 0.3, 0], [0, 1, 0]),
                   "sampler": {"type": "independent"},
                   "film": {"type": "hdrfilm", "width": res, "height": res, "rfilter": {"type": "box"},
                            "pixel_format": "rgb"}},
        "floor": {"type": "rectangle", "to_world": mi.ScalarTransform4f().rotate([1, 0, 0], -90).scale(4),
                  "bsdf": floor_bsdf},
        "ball": {"type": "sphere", "center": [0, 0.7, 0.5], "radius": 0.7,
                 "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.8, 0.3, 0.2]}}},
        "light": {"type": "point", "position": [1.5, 3.0, -1.5], "intensity": {"type": "rgb", "value": 12.0}},
    })


def prb_and_fd(floor_bsdf, key, eps, spp=64):
    """d mean(image) / d params[key] summed over its channels: prb, and central differences (same seed)."""
    scene = _scene(floor_bsdf)
    params = mi.traverse(scene)
    integrator = mi.load_dict({"type": "prb", "max_depth": 3})
    x0 = np.array(params[key].numpy(), dtype=np.float32)
    dr.enable_grad(params[key])
    params.update()
    dr.backward(dr.mean(mi.render(scene, params, integrator=integrator, spp=spp, seed=1), axis=None))
    grad = float(np.sum(dr.grad(params[key]).numpy()))
    means = []
    for sign in (1, -1):
        params[key] = type(params[key])(x0 + sign * eps)
        params.update()
        with dr.suspend_grad():
            image = mi.render(scene, params, integrator=integrator, spp=spp, seed=1)
        means.append(float(dr.mean(image, axis=None).numpy().ravel()[0]))
    return grad, (means[0] - means[1]) / (2 * eps)


MIRROR_FLOOR = {"type": "whitted_bsdf", "diffuse_reflectance": [0.15, 0.15, 0.15], "specular_reflectance": 0.2,
                "exponent": 20.0, "reflectivity": 0.8}


@pytest.mark.parametrize("floor, key, eps, rtol", [
    # Measured (32 x 32, 64 spp), prb against central differences: c_r +0.35 %, c_p -0.12 %,
    # p -1.1 %, k_s of a pure mirror +0.57 %, eta (Fresnel mirror) +0.55 %. Before: constants could
    # not be differentiated at all (not in mi.traverse; prb raised "not attached" for k_s).
    (MIRROR_FLOOR, "floor.bsdf.diffuse_reflectance", 1e-2, 0.01),
    (MIRROR_FLOOR, "floor.bsdf.specular_reflectance", 1e-2, 0.01),
    (MIRROR_FLOOR, "floor.bsdf.exponent", 0.5, 0.02),
    # Only a mirror lobe: its selection never changes as k_s moves.
    # (With smooth lobes beside it, same-seed differences also count lobe choices flipping as k_s
    # moves: measured +9 %, +5 %, +3 % at 64, 512, 2048 spp, converging on prb's value.)
    ({"type": "whitted_bsdf", "diffuse_reflectance": 0.0, "specular_reflectance": 0.0, "reflectivity": 0.8},
     "floor.bsdf.reflectivity", 1e-2, 0.015),
    # eta through the Fresnel weight of a mirror (prb does not see the refracted direction turn).
    ({"type": "whitted_bsdf", "diffuse_reflectance": 0.0, "specular_reflectance": 0.0, "reflectivity": 1.0,
      "fresnel": True, "eta": 1.5}, "floor.bsdf.eta", 1e-2, 0.015),
])
def test_prb_gradients_match_finite_differences(floor, key, eps, rtol):
    grad, fd = prb_and_fd(floor, key, eps)
    print(f"{key}: prb {grad:.6g}, finite differences {fd:.6g}, relative error {grad / fd - 1:+.4f}")
    assert grad == pytest.approx(fd, rel=rtol)


def test_prb_gradient_of_a_textured_diffuse_colour_matches_finite_differences():
    floor = dict(MIRROR_FLOOR, diffuse_reflectance=tex([0.15, 0.15, 0.15]), specular_reflectance=0.0)
    grad, fd = prb_and_fd(floor, "floor.bsdf.diffuse_reflectance.data", 1e-2)
    print(f"textured c_r: prb {grad:.6g}, finite differences {fd:.6g}, relative error {grad / fd - 1:+.4f}")
    # Measured: -0.25 %; before: +10.5 % (prb's mirror samples took dc_r of the smooth lobes' eval).
    assert grad == pytest.approx(fd, rel=0.01)


def _mirror_ball_scene(reflectivity: float, transmittance: float = 0.0) -> mi.Scene:
    return mi.load_dict({
        "type": "scene", "integrator": {"type": "whitted", "max_depth": 4},
        "sensor": {"type": "perspective", "to_world": mi.ScalarTransform4f().look_at([0, 0, 4], [0, 0, 0], [0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": 24, "height": 24, "rfilter": {"type": "box"}}},
        "ball": {"type": "sphere", "bsdf": {"type": "whitted_bsdf", "diffuse_reflectance": 0.2,
                                            "reflectivity": reflectivity, "transmittance": transmittance}},
        "floor": {"type": "rectangle", "to_world": mi.ScalarTransform4f().translate([0, 0, -2]).scale(5),
                  "bsdf": {"type": "diffuse"}},
        "light": {"type": "point", "position": [1, 2, 3], "intensity": 20.0},
        "env": {"type": "constant", "radiance": 0.5}})


def test_an_update_that_adds_or_removes_a_lobe_renders_as_a_freshly_loaded_scene():
    # The integrator caches what the scene's surfaces spawn (their delta lobes): a reflectivity or a
    # transmittance set from 0 adds a mirror or a refraction lobe, which a stale cache missed (the
    # updated ball rendered without its reflection, 0.4 off). The reference is the scene loaded anew.
    scene = _mirror_ball_scene(0.0)
    mi.render(scene, seed=0)
    params = mi.traverse(scene)
    for reflectivity, transmittance in ((0.8, 0.0), (0.3, 0.6), (0.0, 0.0)):
        params["ball.bsdf.reflectivity"] = mi.Color3f(reflectivity)
        params["ball.bsdf.transmittance"] = mi.Color3f(transmittance)
        params.update()
        updated = np.array(mi.render(scene, seed=0))
        fresh = np.array(mi.render(_mirror_ball_scene(reflectivity, transmittance), seed=0))
        assert np.array_equal(updated, fresh), (reflectivity, transmittance)
