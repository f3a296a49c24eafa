"""The glossy part of Mitsuba's ``principled``: the whole BSDF minus its diffuse part.

Mitsuba 3.9's ``principled`` samples and evaluates every lobe whatever the context's lobe types
(measured in tests/core/test_glossy.py), so its specular reflection, clearcoat and specular
transmission cannot be asked for alone. Its value is a plain sum of lobes, though, and the diffuse
ones (Disney diffuse with retro-reflection, the ``flatness`` fake subsurface, ``sheen``) depend only
on its parameters: :func:`diffuse_part` evaluates them from its own textures (found through
``traverse``), as ``principled.cpp``'s ``eval`` does (Mitsuba 3.9.1). The glossy part is then
``f - f_d``.

Glossy rays at a ``principled`` hit are drawn by its own ``sample`` (every lobe) and weighted
``(f - f_d) cos / p``, ``p`` the whole BSDF's pdf: an unbiased estimate of the glossy part's
reflected light (a direction drawn by the diffuse lobe counts with the glossy value it has there),
and ``p`` is the density the MIS weights use on both sides. Only a ``principled`` at the top of a
shape's BSDF qualifies: inside a composite the composite hands it a restricted context it ignores.
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi

from .lobes import children

CLASS = "Principled"


def is_principled(bsdf: mi.BSDF) -> bool:
    """Whether ``bsdf`` is Mitsuba's ``principled`` (not ``principledthin``)."""
    return bsdf.class_name() == CLASS


def _schlick_weight(cos):
    m = dr.clip(1.0 - cos, 0.0, 1.0)
    return dr.square(dr.square(m)) * m


def diffuse_part(bsdf: mi.BSDF, si: mi.SurfaceInteraction3f, wo: mi.Vector3f, active: mi.Bool) -> mi.Color3f:
    """The diffuse, retro-reflection, fake-subsurface and sheen terms of ``principled`` ``bsdf`` at
    ``wo`` (local), cosine included, as its ``eval`` sums them (absent parameters are its default
    0-valued textures, which give the same terms)."""
    t = children(bsdf)
    cos_i, cos_o = mi.Frame3f.cos_theta(si.wi), mi.Frame3f.cos_theta(wo)
    active = active & (cos_i != 0.0)
    metallic = t["metallic"].eval_1(si, active)
    spec_trans = t["spec_trans"].eval_1(si, active)
    roughness = t["roughness"].eval_1(si, active)
    flatness = t["flatness"].eval_1(si, active)
    sheen = t["sheen"].eval_1(si, active)
    sheen_tint = t["sheen_tint"].eval_1(si, active)
    base = t["base_color"].eval(si, active)
    brdf = (1.0 - metallic) * (1.0 - spec_trans)
    reflect, front = cos_i * cos_o > 0.0, cos_i > 0.0
    wh = dr.normalize(si.wi + wo)
    wh = dr.mulsign(wh, mi.Frame3f.cos_theta(wh))
    f_o, f_i = _schlick_weight(dr.abs(cos_o)), _schlick_weight(dr.abs(cos_i))
    f_diff = (1.0 - 0.5 * f_i) * (1.0 - 0.5 * f_o)
    cos_d = dr.dot(wh, wo)
    rr = 2.0 * roughness * dr.square(cos_d)
    f_retro = rr * (f_o + f_i + f_o * f_i * (rr - 1.0))
    fss = dr.lerp(1.0, rr / 2.0, f_o) * dr.lerp(1.0, rr / 2.0, f_i)
    f_ss = 1.25 * (fss * (1.0 / (dr.abs(cos_o) + dr.abs(cos_i)) - 0.5) + 0.5)
    diffuse = active & (brdf > 0.0) & reflect & front
    value = dr.select(diffuse, brdf * dr.abs(cos_o) * base * dr.inv_pi * dr.lerp(f_diff + f_retro, f_ss, flatness),
                      0.0)
    lum = mi.luminance(base)
    c_sheen = dr.lerp(1.0, dr.select(lum > 0.0, base / lum, 1.0), sheen_tint)
    sheen_on = active & (sheen > 0.0) & reflect & (1.0 - metallic > 0.0) & front
    f_d = _schlick_weight(dr.abs(cos_d))
    return value + dr.select(sheen_on, sheen * (1.0 - metallic) * f_d * c_sheen * dr.abs(cos_o), 0.0)


def glossy_value(instances: list, rid: mi.UInt32, f: mi.Color3f, si, wo, active: mi.Bool) -> mi.Color3f:
    """``f`` (a BSDF's whole value at ``wo``) less the diffuse part where the lane's BSDF is one of
    ``instances`` ((registry id, principled) pairs): the glossy part there, ``f`` elsewhere."""
    for i, b in instances:
        lanes = active & (rid == i)
        f = dr.select(lanes, dr.maximum(f - diffuse_part(b, si, wo, lanes), 0.0), f)
    return f


def diffuse_free(bsdf: mi.BSDF) -> bool:
    """Whether ``principled`` ``bsdf`` has no diffuse part anywhere: ``metallic`` 1, or ``spec_trans``
    1 without ``sheen`` (constant parameters; textures count as possibly diffuse)."""
    t = children(bsdf)

    def constant(name: str, value: float) -> bool:
        tex = t[name]
        return tex.max() == value and tex.mean() == value

    return constant("metallic", 1.0) or (constant("spec_trans", 1.0) and constant("sheen", 0.0))
