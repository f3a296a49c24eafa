"""The seed's surface model as a complete Mitsuba BSDF (``whitted``)."""

from __future__ import annotations

import drjit as dr
import mitsuba as mi

from .. import optics
from ..props import Param, read_param


def define() -> type:
    """Define the BSDF class for the active Mitsuba variant (plugin classes are per variant)."""

    class WhittedBSDF(mi.BSDF):
        r"""
        Whitted surface (:monosp:`whitted_bsdf`)
        ----------------------------------------

        .. pluginparameters::

         * - diffuse_reflectance
           - |spectrum| or |texture|
           - Diffuse colour :math:`c_r`. (Default: 0.5)
         * - specular_reflectance
           - |spectrum| or |texture|
           - Highlight colour :math:`c_p`. (Default: :math:`1 - \max(c_r)`, the seed's rule that keeps a
             lit, ambient-free surface below one)
         * - exponent
           - |float|
           - Phong exponent :math:`p` of the highlight :math:`\max(0, h \cdot n)^p`. (Default: 32)
         * - reflectivity
           - |spectrum| or |texture|
           - :math:`k_s`, weight of the perfect mirror ray. (Default: 0)
         * - transmittance
           - |spectrum| or |texture|
           - :math:`k_t`, weight of the refracted ray (Snell's law). (Default: 0)
         * - eta
           - |float|
           - Relative index of refraction, interior over exterior. (Default: 1.5)
         * - fresnel
           - |bool|
           - ``false``: :math:`k_s` and :math:`k_t` are constant weights; under total internal
             reflection the transmitted weight joins the reflected one (:math:`k_s + k_t`).
             ``true``: the weights are :math:`k_s F` and :math:`k_t (1 - F)` with the exact
             unpolarised dielectric Fresnel reflectance :math:`F` (1 under total internal reflection).
             (Default: false)

        The seed's model is :math:`c = c_r c_a + \sum_i S_i (c_r c_l \max(0, n\cdot l) + c_l c_p
        \max(0, h\cdot n)^p) + k_s\,\mathrm{trace}(r) + k_t\,\mathrm{trace}(t)`. As a Mitsuba BSDF
        (rendered by ``path``, ``direct`` and ``whitted`` with ``shading = "physical"``) the smooth
        part is the energy-conserving pair of a Lambertian lobe :math:`c_r / \pi` and a normalised
        Blinn-Phong lobe :math:`c_p (p + 8) / (8 \pi) \max(0, h\cdot n)^p`; the mirror and refraction
        lobes are Dirac deltas. The ``whitted`` integrator in ``shading = "classic"`` mode reads
        :math:`c_r`, :math:`c_p` and :math:`p` through ``eval_attribute`` and applies the seed's
        formula without the :math:`1/\pi`. Refracted radiance carries the :math:`\eta^{-2}` factor of
        radiance transport, as Mitsuba's ``dielectric`` does, so closed objects neither gain nor lose.
        The diffuse and highlight lobes are one-sided (front side); the delta lobes act on both sides.
        """

        def __init__(self, props: mi.Properties):
            super().__init__(props)
            self.c_r = read_param(props, "diffuse_reflectance", 0.5)
            self.c_p = read_param(props, "specular_reflectance", None)
            if self.c_p is None and not self.c_r.is_spatially_varying():
                # The seed's rule c_p = 1 - max(c_r), fixed once for a constant c_r.
                c_r = self.c_r.eval(dr.zeros(mi.SurfaceInteraction3f, 1))
                self.c_p = Param(max(0.0, 1.0 - float(dr.max(c_r)[0])))
            self.k_s = read_param(props, "reflectivity", 0.0)
            self.k_t = read_param(props, "transmittance", 0.0)
            self.exponent = float(props.get("exponent", 32.0))
            self.eta = float(props.get("eta", 1.5))
            self.fresnel = bool(props.get("fresnel", False))
            if self.exponent < 0:
                raise ValueError(f"whitted: 'exponent' must be >= 0, got {self.exponent}")
            if self.eta <= 0:
                raise ValueError(f"whitted: 'eta' must be > 0, got {self.eta}")
            self._set_components()

        def _set_components(self) -> None:
            F = mi.BSDFFlags
            lobes = [("diffuse", F.DiffuseReflection | F.FrontSide)]
            if self.c_p is None or self.c_p.mean() > 0:
                lobes.append(("glossy", F.GlossyReflection | F.FrontSide))
            if self.k_s.mean() > 0 or (self.k_t.mean() > 0 and not self.fresnel):
                # In constant mode the mirror lobe also carries k_t under total internal reflection.
                lobes.append(("mirror", F.DeltaReflection | F.FrontSide | F.BackSide))
            if self.k_t.mean() > 0:
                lobes.append(("refraction", F.DeltaTransmission | F.FrontSide | F.BackSide | F.NonSymmetric))
            self.lobe_index = {name: i for i, (name, _) in enumerate(lobes)}
            self.m_components = [flags for _, flags in lobes]
            flags = 0
            for _, f in lobes:
                flags |= f
            self.m_flags = flags

        # -- the lobes at an interaction -------------------------------------------------------

        def _enabled(self, ctx: mi.BSDFContext, name: str, flag) -> bool:
            i = self.lobe_index.get(name)
            return i is not None and ctx.is_enabled(flag, i)

        def _highlight_colour(self, si, active):
            if self.c_p is not None:
                return self.c_p.eval(si, active)
            return mi.Color3f(1.0 - dr.max(self.c_r.eval(si, active)))  # c_r is a texture

        def _delta_weights(self, si, active):
            """Mirror weight R, refraction weight T and the relative index n_i/n_t at the interaction."""
            cos_i = mi.Frame3f.cos_theta(si.wi)
            eta_rel = dr.select(cos_i > 0, 1.0 / self.eta, self.eta)
            tir = 1.0 - dr.square(eta_rel) * (1.0 - dr.square(cos_i)) < 0.0
            k_s = self.k_s.eval(si, active)
            k_t = self.k_t.eval(si, active)
            if self.fresnel:
                f = optics.fresnel_dielectric(cos_i, eta_rel)
                R, T = k_s * f, k_t * (1.0 - f)
            else:
                R = dr.select(tir, k_s + k_t, k_s)
                T = dr.select(tir, 0.0, k_t)
            return R, T, eta_rel

        def _smooth(self, ctx, si, wo, active):
            """Value (with the cosine) and the two smooth lobes' unnormalised selection weights."""
            cos_i = mi.Frame3f.cos_theta(si.wi)
            cos_o = mi.Frame3f.cos_theta(wo)
            front = active & (cos_i > 0) & (cos_o > 0)
            value = mi.Color3f(0.0)
            if self._enabled(ctx, "diffuse", mi.BSDFFlags.DiffuseReflection):
                value += self.c_r.eval(si, front) * dr.inv_pi
            if self._enabled(ctx, "glossy", mi.BSDFFlags.GlossyReflection):
                h = dr.normalize(si.wi + wo)
                lobe = (self.exponent + 8.0) / (8.0 * dr.pi) * dr.power(dr.maximum(h.z, 0.0), self.exponent)
                value += self._highlight_colour(si, front) * lobe
            return dr.select(front, value * cos_o, 0.0)

        def _smooth_probs(self, ctx, si, active):
            """Selection weights of the diffuse and highlight lobes (luminance, front side only)."""
            front = active & (mi.Frame3f.cos_theta(si.wi) > 0)
            w_d = mi.Float(0.0)
            w_g = mi.Float(0.0)
            if self._enabled(ctx, "diffuse", mi.BSDFFlags.DiffuseReflection):
                w_d = dr.select(front, mi.luminance(self.c_r.eval(si, front)), 0.0)
            if self._enabled(ctx, "glossy", mi.BSDFFlags.GlossyReflection):
                w_g = dr.select(front, mi.luminance(self._highlight_colour(si, front)), 0.0)
            return w_d, w_g

        def _phong_pdf(self, si, wo):
            h = dr.normalize(si.wi + wo)
            cos_h = dr.maximum(h.z, 0.0)
            pdf_h = (self.exponent + 1.0) * dr.inv_two_pi * dr.power(cos_h, self.exponent)
            return dr.select(dr.dot(si.wi, h) > 0, pdf_h / (4.0 * dr.abs(dr.dot(si.wi, h))), 0.0)

        def _smooth_pdf(self, si, wo, w_d, w_g):
            total = w_d + w_g
            cos_o = mi.Frame3f.cos_theta(wo)
            pdf = w_d * dr.maximum(cos_o, 0.0) * dr.inv_pi + w_g * self._phong_pdf(si, wo)
            ok = (total > 0) & (cos_o > 0) & (mi.Frame3f.cos_theta(si.wi) > 0)
            return dr.select(ok, pdf / dr.maximum(total, 1e-20), 0.0)

        def _lobe_probs(self, ctx, si, active):
            w_d, w_g = self._smooth_probs(ctx, si, active)
            w_r = mi.Float(0.0)
            w_t = mi.Float(0.0)
            R = T = mi.Color3f(0.0)
            eta_rel = mi.Float(1.0)
            mirror = self._enabled(ctx, "mirror", mi.BSDFFlags.DeltaReflection)
            refraction = self._enabled(ctx, "refraction", mi.BSDFFlags.DeltaTransmission)
            if mirror or refraction:  # (only then: Fresnel and the k textures cost time)
                R, T, eta_rel = self._delta_weights(si, active)
                w_r = mi.luminance(R) if mirror else w_r
                w_t = mi.luminance(T) if refraction else w_t
            total = w_d + w_g + w_r + w_t
            inv = dr.select(total > 0, dr.rcp(total), 0.0)
            return (w_d, w_g), (w_r * inv, w_t * inv, (w_d + w_g) * inv), (R, T, eta_rel)

        # -- the Mitsuba BSDF interface --------------------------------------------------------

        def sample(self, ctx, si, sample1, sample2, active=True):
            (w_d, w_g), (p_r, p_t, p_s), (R, T, eta_rel) = self._lobe_probs(ctx, si, active)
            bs = dr.zeros(mi.BSDFSample3f)
            cos_i = mi.Frame3f.cos_theta(si.wi)

            pick_r = active & (sample1 < p_r)
            pick_t = active & ~pick_r & (sample1 < p_r + p_t)
            pick_s = active & ~pick_r & ~pick_t & (p_s > 0)

            pick_d = mi.Bool(False)
            wo_s, pdf_s, val_s = mi.Vector3f(0.0), mi.Float(0.0), mi.Color3f(0.0)
            if self._enabled(ctx, "diffuse", mi.BSDFFlags.DiffuseReflection) or self._enabled(
                    ctx, "glossy", mi.BSDFFlags.GlossyReflection):
                # Smooth part: pick diffuse or highlight with the rescaled sample1, then a direction.
                u = dr.clip((sample1 - p_r - p_t) / dr.maximum(p_s, 1e-20), 0.0, 1.0)
                q_d = w_d / dr.maximum(w_d + w_g, 1e-20)
                pick_d = u < q_d
                wo_d = mi.warp.square_to_cosine_hemisphere(sample2)
                cos_h = dr.power(sample2.x, 1.0 / (self.exponent + 1.0))
                sin_h = dr.safe_sqrt(1.0 - cos_h * cos_h)
                s, c = dr.sincos(dr.two_pi * sample2.y)
                h = mi.Vector3f(sin_h * c, sin_h * s, cos_h)
                wo_g = 2.0 * dr.dot(si.wi, h) * h - si.wi
                wo_s = dr.select(pick_d, wo_d, wo_g)
                pdf_s = p_s * self._smooth_pdf(si, wo_s, w_d, w_g)
                val_s = self._smooth(ctx, si, wo_s, pick_s)
            pick_s &= pdf_s > 0

            # Delta lobes: mirror and Snell refraction (local frame, normal on the incident side).
            wo_r = mi.Vector3f(-si.wi.x, -si.wi.y, si.wi.z)
            wo_t = mi.Vector3f(0.0)
            if self._enabled(ctx, "refraction", mi.BSDFFlags.DeltaTransmission):
                wo_t, _ = optics.refract(-si.wi, mi.Vector3f(0.0, 0.0, dr.sign(cos_i)), eta_rel)
            factor = dr.square(eta_rel) if ctx.mode == mi.TransportMode.Radiance else 1.0

            bs.wo = dr.select(pick_r, wo_r, dr.select(pick_t, wo_t, wo_s))
            bs.pdf = dr.select(pick_r, p_r, dr.select(pick_t, p_t, dr.select(pick_s, pdf_s, 0.0)))
            bs.eta = dr.select(pick_t, dr.rcp(eta_rel), 1.0)
            bs.sampled_type = dr.select(
                pick_r, mi.UInt32(+mi.BSDFFlags.DeltaReflection),
                dr.select(pick_t, mi.UInt32(+mi.BSDFFlags.DeltaTransmission),
                          dr.select(pick_d, mi.UInt32(+mi.BSDFFlags.DiffuseReflection),
                                    mi.UInt32(+mi.BSDFFlags.GlossyReflection))))
            comp = self.lobe_index
            bs.sampled_component = dr.select(
                pick_r, mi.UInt32(comp.get("mirror", 0)),
                dr.select(pick_t, mi.UInt32(comp.get("refraction", 0)),
                          dr.select(pick_d, mi.UInt32(0), mi.UInt32(comp.get("glossy", 0)))))
            weight = dr.select(
                pick_r, R / dr.maximum(p_r, 1e-20),
                dr.select(pick_t, T * factor / dr.maximum(p_t, 1e-20),
                          dr.select(pick_s, val_s / dr.maximum(pdf_s, 1e-20), 0.0)))
            valid = pick_r | pick_t | pick_s
            return bs, dr.select(valid, weight, 0.0)

        def eval(self, ctx, si, wo, active=True):
            return self._smooth(ctx, si, wo, active)

        def pdf(self, ctx, si, wo, active=True):
            (w_d, w_g), (_, _, p_s), _ = self._lobe_probs(ctx, si, active)
            return dr.select(active, p_s * self._smooth_pdf(si, wo, w_d, w_g), 0.0)

        def eval_pdf(self, ctx, si, wo, active=True):
            return self.eval(ctx, si, wo, active), self.pdf(ctx, si, wo, active)

        def eval_diffuse_reflectance(self, si, active=True):
            return self.c_r.eval(si, active)

        def has_attribute(self, name, active=True):
            return name in ("diffuse_reflectance", "specular_reflectance", "exponent",
                            "reflectivity", "transmittance", "eta")

        def eval_attribute_1(self, name, si, active=True):
            if name == "exponent":
                return mi.Float(self.exponent)
            if name == "eta":
                return mi.Float(self.eta)
            return mi.Float(0.0)

        def eval_attribute_3(self, name, si, active=True):
            if name == "diffuse_reflectance":
                return self.c_r.eval(si, active)
            if name == "specular_reflectance":
                return self._highlight_colour(si, active)
            if name == "reflectivity":
                return self.k_s.eval(si, active)
            if name == "transmittance":
                return self.k_t.eval(si, active)
            return mi.Color3f(0.0)

        def traverse(self, callback):
            self.c_r.traverse(callback, "diffuse_reflectance")
            if self.c_p is not None:
                self.c_p.traverse(callback, "specular_reflectance")
            self.k_s.traverse(callback, "reflectivity")
            self.k_t.traverse(callback, "transmittance")

        def to_string(self):
            return (f"WhittedBSDF[exponent={self.exponent}, eta={self.eta}, fresnel={self.fresnel}, "
                    f"components={list(self.lobe_index)}]")

    return WhittedBSDF
