"""Reflection, refraction, total internal reflection and Fresnel against hand-worked values."""

from __future__ import annotations

import math

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

from whitted_plugin import optics

S2 = math.sqrt(0.5)


def vec(x, y, z):
    return mi.Vector3f(x, y, z)


def as_np(v):
    return np.array([v.x[0], v.y[0], v.z[0]])


def test_reflect_45_degrees_mirrors_about_the_normal():
    r = optics.reflect(vec(S2, -S2, 0), vec(0, 1, 0))
    np.testing.assert_allclose(as_np(r), [S2, S2, 0], atol=1e-7)


def test_reflect_keeps_the_tangential_part_and_flips_the_normal_part():
    d = dr.normalize(vec(0.3, -0.8, 0.52))
    n = vec(0, 1, 0)
    r = as_np(optics.reflect(d, n))
    np.testing.assert_allclose(r, as_np(d) * [1, -1, 1], atol=1e-7)


def test_refract_air_to_glass_at_45_degrees_obeys_snell():
    # sin(theta_t) = sin(45) / 1.5 = 0.47140452, cos(theta_t) = 0.88191710
    t, tir = optics.refract(vec(S2, -S2, 0), vec(0, 1, 0), 1.0 / 1.5)
    assert not tir[0]
    np.testing.assert_allclose(as_np(t), [0.47140452, -0.88191710, 0], atol=1e-6)
    assert abs(dr.norm(t)[0] - 1.0) < 1e-6


def test_refract_at_normal_incidence_goes_straight_through():
    t, tir = optics.refract(vec(0, -1, 0), vec(0, 1, 0), 1 / 1.33)
    np.testing.assert_allclose(as_np(t), [0, -1, 0], atol=1e-7)
    assert not tir[0]


def test_refract_glass_to_air_at_45_degrees_is_total_internal_reflection():
    # critical angle asin(1/1.5) = 41.81 degrees < 45
    t, tir = optics.refract(vec(S2, -S2, 0), vec(0, 1, 0), 1.5)
    assert tir[0]
    np.testing.assert_allclose(as_np(t), [0, 0, 0])


def test_refract_just_below_the_critical_angle_is_not_tir():
    theta = math.asin(1 / 1.5) - 1e-3
    d = vec(math.sin(theta), -math.cos(theta), 0)
    t, tir = optics.refract(d, vec(0, 1, 0), 1.5)
    assert not tir[0]
    assert as_np(t)[0] > 0.99  # nearly grazing on exit


def test_fresnel_at_normal_incidence_is_four_percent_for_glass():
    # ((1.5 - 1) / (1.5 + 1))^2 = 0.04, the same from either side
    assert optics.fresnel_dielectric(mi.Float(1.0), 1 / 1.5)[0] == pytest.approx(0.04, abs=1e-6)
    assert optics.fresnel_dielectric(mi.Float(1.0), 1.5)[0] == pytest.approx(0.04, abs=1e-6)


def test_fresnel_at_brewster_angle_is_half_of_the_s_reflectance():
    # tan(theta_B) = 1.5: theta_B = 56.31 deg, theta_t = 33.69 deg, R_p = 0,
    # R_s = ((cos_i - 1.5 cos_t) / (cos_i + 1.5 cos_t))^2 = 0.14793, F = R_s / 2 = 0.073964
    theta_b = math.atan(1.5)
    f = optics.fresnel_dielectric(mi.Float(math.cos(theta_b)), 1 / 1.5)[0]
    assert f == pytest.approx(0.073964, abs=2e-6)


def test_fresnel_is_one_beyond_the_critical_angle_and_at_grazing_incidence():
    assert optics.fresnel_dielectric(mi.Float(math.cos(math.radians(45))), 1.5)[0] == 1.0
    assert optics.fresnel_dielectric(mi.Float(0.0), 1 / 1.5)[0] == pytest.approx(1.0, abs=1e-6)


def test_fresnel_matches_mitsuba_over_all_angles_from_both_sides():
    cos_i = dr.linspace(mi.Float, 0.001, 1.0, 1000)
    for eta in (1.5, 1.33, 2.4):
        mine = optics.fresnel_dielectric(cos_i, 1 / eta)  # entering: n_i / n_t = 1 / eta
        theirs = mi.fresnel(cos_i, mi.Float(eta))[0]
        assert dr.max(dr.abs(mine - theirs))[0] < 1e-5  # float rounding near the critical angle
        mine = optics.fresnel_dielectric(cos_i, eta)  # leaving
        theirs = mi.fresnel(-cos_i, mi.Float(eta))[0]
        assert dr.max(dr.abs(mine - theirs))[0] < 1e-5  # float rounding near the critical angle
