"""Ray optics of a perfect interface: mirror reflection, Snell refraction and exact Fresnel.

The functions take Dr.Jit arrays of any variant (or plain floats in scalar variants) and follow the
seed's conventions: ``d`` is the incident direction (travelling *towards* the surface), ``n`` the
unit normal on the side the ray comes from (``dot(d, n) < 0``), and ``eta`` the relative index
``n_i / n_t`` (incident side over transmitted side).
"""

from __future__ import annotations

import drjit as dr


def reflect(d, n):
    """Mirror direction ``r = d - 2 (d . n) n`` (angle of reflection = angle of incidence)."""
    return d - 2.0 * dr.dot(d, n) * n


def refract(d, n, eta):
    """Snell refraction ``t = eta (d - n (d.n)) - n sqrt(1 - eta^2 (1 - (d.n)^2))``.

    Returns ``(t, tir)``: the unit transmitted direction, and a mask that is true where the term
    under the square root is negative, i.e. total internal reflection (``t`` is then zero).
    """
    cos_i = dr.dot(d, n)
    k = 1.0 - eta * eta * (1.0 - cos_i * cos_i)
    tir = k < 0.0
    t = eta * (d - n * cos_i) - n * dr.safe_sqrt(k)
    return dr.select(tir, 0.0 * t, t), tir


def fresnel_dielectric(cos_i, eta):
    """Unpolarised Fresnel reflectance of a smooth dielectric interface.

    ``cos_i`` is the cosine of the angle of incidence (positive) and ``eta`` the relative index
    ``n_i / n_t``. Returns 1 under total internal reflection. The transmittance is ``1 - F``.
    """
    cos_i = dr.clip(dr.abs(cos_i), 0.0, 1.0)
    sin2_t = eta * eta * (1.0 - cos_i * cos_i)
    cos_t = dr.safe_sqrt(1.0 - sin2_t)
    # Amplitude ratios for s and p polarisation, written with n_t / n_i = 1 / eta.
    r_s = (eta * cos_i - cos_t) / (eta * cos_i + cos_t)
    r_p = (cos_i - eta * cos_t) / (cos_i + eta * cos_t)
    f = 0.5 * (r_s * r_s + r_p * r_p)
    return dr.select(sin2_t >= 1.0, 1.0, f)
