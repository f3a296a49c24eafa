"""The seed's surface model as a complete Mitsuba BSDF (``whitted``)."""

from __future__ import annotations

import drjit as dr
import mitsuba as mi

from .. import optics
from ..props import Param, ScalarParam, read_param
from ..untraversed import Holder, held

# The Python state of the BSDF, kept out of Dr.Jit's traversal (see whitted_plugin.untraversed).
_HELD = ("c_r", "c_p", "c_p_derived", "k_s", "k_t", "exponent", "eta", "fresnel", "glossy_reflection", "lobe_index")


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
           - |exposed|, |differentiable|
         * - specular_reflectance
           - |spectrum| or |texture|
           - Highlight colour :math:`c_p`. (Default: :math:`1 - \max(c_r)`, the seed's rule that keeps a
             lit, ambient-free surface below one, per interaction for a textured :math:`c_r`)
           - |exposed|, |differentiable|
         * - exponent
           - |float|
           - Phong exponent :math:`p` of the highlight :math:`\max(0, h \cdot n)^p`. (Default: 32)
           - |exposed|, |differentiable|
         * - reflectivity
           - |spectrum| or |texture|
           - :math:`k_s`, weight of the perfect mirror ray. (Default: 0)
           - |exposed|, |differentiable|
         * - transmittance
           - |spectrum| or |texture|
           - :math:`k_t`, weight of the refracted ray (Snell's law). (Default: 0)
           - |exposed|, |differentiable|
         * - eta
           - |float|
           - Relative index of refraction, interior over exterior. (Default: 1.5)
           - |exposed|, |differentiable|
         * - fresnel
           - |bool|
           - ``false``: :math:`k_s` and :math:`k_t` are constant weights; under total internal
             reflection the transmitted weight joins the reflected one (:math:`k_s + k_t`).
             ``true``: the weights are :math:`k_s F` and :math:`k_t (1 - F)` with the exact
             unpolarised dielectric Fresnel reflectance :math:`F` (1 under total internal reflection).
             (Default: false)
         * - glossy_reflection
           - |bool|
           - ``false``: the Phong lobe is the seed's highlight of the lights (shadow rays only).
             ``true``: the ``whitted`` integrator treats it as a glossy lobe, as it does a
             ``roughconductor``: its first ``glossy_depth`` hits spawn rays importance-sampled from
             the normalised Blinn-Phong lobe, combined with the shadow rays by MIS. The BSDF's own
             values are the same either way. (Default: false)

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

        ``mi.traverse`` names a constant by its parameter's name (``diffuse_reflectance``, a
        ``Color3f``; ``exponent``, a ``Float``) and a texture's own parameters below it
        (``diffuse_reflectance.data``); ``fresnel`` is not exposed. Without ``specular_reflectance``
        and with a constant :math:`c_r`, the exposed ``specular_reflectance`` follows
        :math:`1 - \max(c_r)` through updates until it is set itself. The lobe flags are
        conservative: a textured parameter keeps its lobe even where it is zero. Lobe selection and
        ``pdf`` are detached (they only choose); along a mirror or refracted direction ``eval``
        carries the delta lobe's derivative for ``prb`` (see ``_delta_gradients``).
        """

        c_r, c_p, c_p_derived, k_s, k_t, exponent, eta, fresnel, glossy_reflection, lobe_index = (
            held(name) for name in _HELD)

        def __init__(self, props: mi.Properties):
            super().__init__(props)
            self._held = Holder()
            self.c_r = read_param(props, "diffuse_reflectance", 0.5)
            self.c_p = read_param(props, "specular_reflectance", None)
            # Without a specular_reflectance, c_p follows the seed's rule 1 - max(c_r) wherever c_r
            # changes (per interaction for a texture). For a constant c_r the derived value is also
            # kept as a constant, exposed as 'specular_reflectance.value': setting it fixes c_p.
            self.c_p_derived = self.c_p is None
            if self.c_p_derived and self.c_r.texture is None:
                self.c_p = Param(self._derived_c_p(), "specular_reflectance")
            self.k_s = read_param(props, "reflectivity", 0.0)
            self.k_t = read_param(props, "transmittance", 0.0)
            self.exponent = ScalarParam(props.get("exponent", 32.0), "exponent")
            self.eta = ScalarParam(props.get("eta", 1.5), "eta")
            self.fresnel = bool(props.get("fresnel", False))
            self.glossy_reflection = bool(props.get("glossy_reflection", False))  # read by integrators/glossy.py
            self._check()
            self._set_components()
            self._keep_arrays()

        def _keep_arrays(self) -> None:
            # What a frozen caller's recording must find as inputs, the only traversed attribute: the
            # textures and the values that the kernels read (tracked ones; enabling derivatives on one
            # without params.update() makes the recording fail, and the caller trace plainly); and
            # what it keys its recordings by (literals()).
            params = (self.c_r, self.c_p, self.k_s, self.k_t, self.exponent, self.eta)
            self._arrays = [a for p in params if p is not None for a in p.kernel_arrays()]
            self._held.literals = self._literals()
            self._held.tracked = self._tracked()

        def _derived_c_p(self) -> float:
            return max(0.0, 1.0 - self.c_r.max())

        def _check(self) -> None:
            if self.exponent.constant < 0:
                raise ValueError(f"whitted: 'exponent' must be >= 0, got {self.exponent.constant}")
            if self.eta.constant <= 0:
                raise ValueError(f"whitted: 'eta' must be > 0, got {self.eta.constant}")

        def _set_components(self) -> None:
            # Flags are conservative: a textured parameter keeps its lobe (it may be positive somewhere).
            F = mi.BSDFFlags
            lobes = [("diffuse", F.DiffuseReflection | F.FrontSide)]
            if self.c_p is None or self.c_p.may_be_positive():
                lobes.append(("glossy", F.GlossyReflection | F.FrontSide))
            k_s, k_t = self.k_s.may_be_positive(), self.k_t.may_be_positive()
            if k_s or (k_t and not self.fresnel):
                # In constant mode the mirror lobe also carries k_t under total internal reflection.
                lobes.append(("mirror", F.DeltaReflection | F.FrontSide | F.BackSide))
            if k_t:
                lobes.append(("refraction", F.DeltaTransmission | F.FrontSide | F.BackSide | F.NonSymmetric))
            self.lobe_index = {name: i for i, (name, _) in enumerate(lobes)}
            self.m_components = [flags for _, flags in lobes]
            flags = 0
            for _, f in lobes:
                flags |= f
            self.m_flags = flags

        def traverse(self, callback):
            self.c_r.traverse(callback)
            if self.c_p is not None:
                self.c_p.traverse(callback)
            self.k_s.traverse(callback)
            self.k_t.traverse(callback)
            self.exponent.traverse(callback)
            self.eta.traverse(callback)

        def literals(self) -> tuple:
            """The Python values that its kernels hold as constants (the constant parameters, the lobes,
            the options): a frozen caller (the integrator's replayed step) keys its recordings by them,
            since ``params.update()`` changes them without changing any traversed array's layout. A
            parameter with derivatives enabled is a variable in the kernels: its value keys nothing, so
            that an optimisation step replays the recordings. Kept since the last change or the last
            change of which parameters are tracked (the caller asks at every depth of the tree)."""
            if self._held.tracked != self._tracked():
                self._keep_arrays()
            return self._held.literals

        def _tracked(self) -> tuple:
            return tuple(p is not None and p.tracked() for p in (self.c_r, self.c_p, self.k_s, self.k_t,
                                                                  self.exponent, self.eta))

        def _literals(self) -> tuple:
            colours = tuple(None if p is None else p.literal() for p in (self.c_r, self.c_p, self.k_s, self.k_t))
            return (colours, self.exponent.literal(), self.eta.literal(), self.fresnel, self.c_p_derived,
                    tuple(int(f) for f in self.m_components))

        def parameters_changed(self, keys=()):
            keys = list(keys)
            c_r_changed = self.c_r.changed(keys)
            if self.c_p is not None and self.c_p.changed(keys):
                self.c_p_derived = False  # set explicitly: no longer follows c_r
            elif self.c_p_derived and c_r_changed and self.c_p is not None:
                self.c_p.set_constant(self._derived_c_p())
            for param in (self.k_s, self.k_t, self.exponent, self.eta):
                param.changed(keys)
            self._check()
            self._set_components()
            self._keep_arrays()

        # -- the lobes at an interaction -------------------------------------------------------

        def _enabled(self, ctx: mi.BSDFContext, name: str, flag) -> bool:
            i = self.lobe_index.get(name)
            return i is not None and ctx.is_enabled(flag, i)

        def _highlight_colour(self, si, active):
            if self.c_p_derived and (self.c_p is None or self.c_r.grad_enabled()):
                # The seed's rule per interaction: c_r is a texture, or its derivatives are tracked.
                return mi.Color3f(dr.maximum(0.0, 1.0 - dr.max(self.c_r.eval(si, active))))
            return self.c_p.eval(si, active)

        def _delta_weights(self, si, active):
            """Mirror weight R, refraction weight T and the relative index n_i/n_t at the interaction."""
            eta = self.eta.eval(si)
            cos_i = mi.Frame3f.cos_theta(si.wi)
            eta_rel = dr.select(cos_i > 0, 1.0 / eta, eta)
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

        def _glossy_power(self, cos_h, p):
            if isinstance(p, float):
                return dr.power(cos_h, p)
            # A differentiable exponent: d/dp x^p = x^p log x, kept finite at x = 0.
            return dr.select(cos_h > 0, dr.power(cos_h, p), 0.0)

        def _smooth(self, ctx, si, wo, active):
            """Value (with the cosine) and the two smooth lobes' unnormalised selection weights."""
            cos_i = mi.Frame3f.cos_theta(si.wi)
            cos_o = mi.Frame3f.cos_theta(wo)
            front = active & (cos_i > 0) & (cos_o > 0)
            value = mi.Color3f(0.0)
            if self._enabled(ctx, "diffuse", mi.BSDFFlags.DiffuseReflection):
                value += self.c_r.eval(si, front) * dr.inv_pi
            if self._enabled(ctx, "glossy", mi.BSDFFlags.GlossyReflection):
                p = self.exponent.eval(si)
                h = dr.normalize(si.wi + wo)
                lobe = (p + 8.0) / (8.0 * dr.pi) * self._glossy_power(dr.maximum(h.z, 0.0), p)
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

        def _phong_pdf(self, si, wo, p):
            h = dr.normalize(si.wi + wo)
            cos_h = dr.maximum(h.z, 0.0)
            pdf_h = (p + 1.0) * dr.inv_two_pi * dr.power(cos_h, p)
            return dr.select(dr.dot(si.wi, h) > 0, pdf_h / (4.0 * dr.abs(dr.dot(si.wi, h))), 0.0)

        def _smooth_pdf(self, si, wo, w_d, w_g, p):
            total = w_d + w_g
            cos_o = mi.Frame3f.cos_theta(wo)
            pdf = w_d * dr.maximum(cos_o, 0.0) * dr.inv_pi + w_g * self._phong_pdf(si, wo, p)
            ok = (total > 0) & (cos_o > 0) & (mi.Frame3f.cos_theta(si.wi) > 0)
            return dr.select(ok, pdf / dr.maximum(total, 1e-20), 0.0)

        def _lobe_probs(self, ctx, si, active):
            """Lobe selection: the smooth lobes' weights (w_d, w_g), the probabilities of the mirror,
            the refraction and the smooth part, and the delta weights (R, T, eta_rel).

            The selection weights only choose, they do not weight: they are detached, so that the
            derivative of a sample's weight f / pdf is f' / pdf (Mitsuba's convention: ``dielectric``
            detaches its selection probability; prb replays samples detached)."""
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
            w_d, w_g, w_r, w_t = dr.detach(w_d), dr.detach(w_g), dr.detach(w_r), dr.detach(w_t)
            total = w_d + w_g + w_r + w_t
            inv = dr.select(total > 0, dr.rcp(total), 0.0)
            return (w_d, w_g), (w_r * inv, w_t * inv, (w_d + w_g) * inv), (R, T, eta_rel)

        # -- the Mitsuba BSDF interface --------------------------------------------------------

        def sample(self, ctx, si, sample1, sample2, active=True):
            (w_d, w_g), (p_r, p_t, p_s), (R, T, eta_rel) = self._lobe_probs(ctx, si, active)
            bs = dr.zeros(mi.BSDFSample3f)
            cos_i = mi.Frame3f.cos_theta(si.wi)
            p = self.exponent.eval(si)
            p_det = dr.detach(p) if not isinstance(p, float) else p

            pick_r = active & (sample1 < p_r)
            pick_t = active & ~pick_r & (sample1 < p_r + p_t)
            pick_s = active & ~pick_r & ~pick_t & (p_s > 0)

            pick_d = mi.Bool(False)
            wo_s, pdf_s, val_s = mi.Vector3f(0.0), mi.Float(0.0), mi.Color3f(0.0)
            if self._enabled(ctx, "diffuse", mi.BSDFFlags.DiffuseReflection) or self._enabled(
                    ctx, "glossy", mi.BSDFFlags.GlossyReflection):
                # Smooth part: pick diffuse or highlight with the rescaled sample1, then a direction.
                # Only the value is differentiated: the direction and its pdf are detached.
                u = dr.clip((sample1 - p_r - p_t) / dr.maximum(p_s, 1e-20), 0.0, 1.0)
                q_d = w_d / dr.maximum(w_d + w_g, 1e-20)
                pick_d = u < q_d
                wo_d = mi.warp.square_to_cosine_hemisphere(sample2)
                cos_h = dr.power(sample2.x, 1.0 / (p_det + 1.0))
                sin_h = dr.safe_sqrt(1.0 - cos_h * cos_h)
                s, c = dr.sincos(dr.two_pi * sample2.y)
                h = mi.Vector3f(sin_h * c, sin_h * s, cos_h)
                wo_g = 2.0 * dr.dot(si.wi, h) * h - si.wi
                wo_s = dr.detach(dr.select(pick_d, wo_d, wo_g))
                pdf_s = dr.detach(p_s * self._smooth_pdf(si, wo_s, w_d, w_g, p_det))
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
            value = self._smooth(ctx, si, wo, active)
            if self.m_flags & mi.BSDFFlags.Delta:
                value = self._delta_gradients(ctx, si, wo, value, active)
            return value

        def _delta_gradients(self, ctx, si, wo, value, active):
            """Derivatives of the delta lobes for Mitsuba's AD integrators (``prb``, ``prb_basic``).

            They replay a sampled direction ``wo`` and differentiate ``L * relative_grad(eval(wo))``:
            they assume that ``eval`` at ``wo`` is the sampled lobe's value. Along a mirror or
            refracted direction (a delta lobe, and a null set for the smooth lobes) that would be the
            smooth lobes' value: the derivatives of c_r, c_p and p there would be wrong and those of
            k_s, k_t and eta missing. There, the value keeps its primal (or 1e-30 where it is 0: no
            image can show it) and takes the relative derivative of the delta weight instead.
            Only when derivatives are tracked: primal kernels are unchanged.
            """
            mirror = self._enabled(ctx, "mirror", mi.BSDFFlags.DeltaReflection)
            refraction = self._enabled(ctx, "refraction", mi.BSDFFlags.DeltaTransmission)
            if not (mirror or refraction):
                return value
            R, T, eta_rel = self._delta_weights(si, active)
            if ctx.mode == mi.TransportMode.Radiance:
                T = T * dr.square(eta_rel)
            if not (dr.grad_enabled(value) or dr.grad_enabled(R) or dr.grad_enabled(T)):
                return value
            wi = dr.detach(si.wi)
            d = dr.normalize(dr.detach(wo))
            base = dr.detach(dr.select(value == 0, 1e-30, value))

            def with_relative_grad(w):
                w_det = dr.detach(w)
                return dr.replace_grad(base, dr.select(w_det != 0, base * w * dr.rcp(w_det), 0.0))

            near = 1.0 - 1e-6  # about 1.4 mrad: far above the round-off of a replayed direction
            if mirror:
                hit = active & (dr.dot(d, mi.Vector3f(-wi.x, -wi.y, wi.z)) > near)
                value = dr.select(hit, with_relative_grad(R), value)
            if refraction:
                cos_i = mi.Frame3f.cos_theta(wi)
                t, tir = optics.refract(-wi, mi.Vector3f(0.0, 0.0, dr.sign(cos_i)), dr.detach(eta_rel))
                hit = active & ~tir & (dr.dot(d, t) > near)
                value = dr.select(hit, with_relative_grad(T), value)
            return value

        def pdf(self, ctx, si, wo, active=True):
            # A sampling density: detached, like the selection probabilities it is made of.
            (w_d, w_g), (_, _, p_s), _ = self._lobe_probs(ctx, si, active)
            p = self.exponent.eval(si)
            p = dr.detach(p) if not isinstance(p, float) else p
            return dr.detach(dr.select(active, p_s * self._smooth_pdf(si, wo, w_d, w_g, p), 0.0))

        def eval_pdf(self, ctx, si, wo, active=True):
            return self.eval(ctx, si, wo, active), self.pdf(ctx, si, wo, active)

        def eval_diffuse_reflectance(self, si, active=True):
            return self.c_r.eval(si, active)

        def has_attribute(self, name, active=True):
            return name in ("diffuse_reflectance", "specular_reflectance", "exponent",
                            "reflectivity", "transmittance", "eta")

        def eval_attribute_1(self, name, si, active=True):
            if name == "exponent":
                return mi.Float(self.exponent.eval(si))
            if name == "eta":
                return mi.Float(self.eta.eval(si))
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

        def to_string(self):
            return (f"WhittedBSDF[exponent={self.exponent.constant}, eta={self.eta.constant}, "
                    f"fresnel={self.fresnel}, components={list(self.lobe_index)}]")

    return WhittedBSDF
