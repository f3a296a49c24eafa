"""Local illumination: one shadow ray per light (stratified samples on area lights), summed over all lights.

Whitted sums the contribution of every light at every shaded point; there is no random light
choice. The emitters are flattened into a table of shadow samples (one entry for a delta light,
``n`` stratified entries for an area light or an environment) and a symbolic loop walks the
table, so the kernel's size does not grow with the number of lights.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import drjit as dr
import mitsuba as mi

from ..sampling.random import hash_2d
from . import direct_calls
from .glossy import GLOSSY, Glossy
from .lobes import SEED, TRANSMISSION, SceneLobes

# Up to this many lights, each light's code is inlined with direct calls; more go through one loop
# over the table with virtual calls, so that the kernel does not grow with the number of lights.
INLINE_LIGHTS = 8
# Emitters whose sampling evaluates arrays eagerly (Mitsuba's timed_sunsky averages its sky over the
# time window with jit_var_schedule), which a symbolic loop forbids: their strata run as an evaluated loop.
EAGER_EMITTERS = {"TimedSunskyEmitter"}

# A light's term at or below this radiance is taken as zero, and casts no shadow ray: far below what
# any film can show (a half float's smallest value is 6e-8), and far above the denormal floats that
# Dr.Jit's worker threads flush to zero while the calling thread keeps them. Tested against 0, a
# term of denormal size would decide a shadow ray differently with the Dr.Jit thread count.
NEGLIGIBLE = 1e-20


def _seed_attributes(bsdf: mi.BSDF, si: mi.SurfaceInteraction3f, active: mi.Bool):
    """The seed model's highlight colour and exponent of one BSDF: both from one dispatch."""
    return (bsdf.eval_attribute_3("specular_reflectance", si, active),
            bsdf.eval_attribute_1("exponent", si, active))


def _seed_colours(bsdf: mi.BSDF, si: mi.SurfaceInteraction3f, active: mi.Bool):
    """One BSDF's diffuse colour c_r and the seed model's (c_p, p)."""
    return bsdf.eval_diffuse_reflectance(si, active), _seed_attributes(bsdf, si, active)


@dataclass
class LightTable:
    """Shadow-sample table: for entry k, the emitter, its stratum and the side of its strata grid.

    ``groups`` lists, per light, (emitter, first entry, side of its strata grid); ``emitters`` holds
    every emitter of the scene it was built for (so that their identities key a cache safely);
    ``key`` is that cache key, set by whoever caches the table; ``buffer``, the last occluders per
    entry (:mod:`.light_buffer`), set by the integrator where its ``light_buffer`` attribute is on.
    """

    emitter: mi.UInt32
    stratum: mi.UInt32
    side: mi.UInt32
    count: int
    groups: list
    emitters: list
    key: tuple = ()
    buffer: object = None  # the shadow cache (:class:`.light_buffer.LightBuffer`), or None

    @property
    def eager(self) -> bool:
        """Whether some light samples eagerly (:data:`EAGER_EMITTERS`): its code runs evaluated."""
        return any(e.class_name() in EAGER_EMITTERS for e, _, _ in self.groups)


def build_light_table(scene_emitters: list, area_samples: int, include_environment: bool) -> LightTable:
    """Flatten a scene's emitters (``scene.emitters()``, in order) into shadow-sample entries."""
    side = max(1, math.ceil(math.sqrt(area_samples)))
    emitters, strata, sides, groups = [], [], [], []
    for i, emitter in enumerate(scene_emitters):
        infinite = mi.has_flag(emitter.flags(), mi.EmitterFlags.Infinite)
        delta = mi.has_flag(emitter.flags(), mi.EmitterFlags.Delta)
        if infinite and not delta and not include_environment:
            continue
        n = 1 if delta else side
        groups.append((emitter, len(emitters), n))
        for j in range(n * n):
            emitters.append(i)
            strata.append(j)
            sides.append(n)
    return LightTable(mi.UInt32(emitters), mi.UInt32(strata), mi.UInt32(sides), len(emitters), groups,
                      list(scene_emitters))


class Lighting:
    """Sums ``S_i * (light i's contribution)`` at a set of surface interactions."""

    def __init__(self, shading: str, shadows: str, max_segments: int, glossy: Glossy | None = None):
        self.classic = shading == "classic"
        self.transmissive = shadows == "transmissive"
        self.max_segments = max_segments
        self.glossy = glossy if glossy is not None and glossy.depth > 0 else None  # the glossy rays, if any

    def seed_colours(self, table: LightTable, lobes: SceneLobes, bsdf: mi.BSDFPtr, si: mi.SurfaceInteraction3f,
                     hit: mi.Bool):
        """``(c_r, (c_p, p))`` at the hits, from one dispatch, where :meth:`direct` looks up the seed model's
        colours (classic shading, some light, some BSDF with the model: pass them to it as ``c_r`` and
        ``seed_terms``); None elsewhere."""
        tables = lobes.tables
        if not self.classic or table.count == 0 or tables is None or tables.seed is False:
            return None
        return direct_calls.dispatch(bsdf, lobes.bsdfs, _seed_colours, si, hit)

    def direct(self, scene: mi.Scene, table: LightTable, lobes: SceneLobes, si: mi.SurfaceInteraction3f,
               bsdf: mi.BSDFPtr, slot: mi.UInt32, seed: mi.UInt32, depth: mi.UInt32, active: mi.Bool,
               c_r: mi.Color3f | None = None, queue=None, level: int = 0, seed_terms=None):
        """Light reflected towards ``si.wi`` by the smooth lobes; returns (radiance, shadow rays cast).

        ``lobes``: the scene's delta lobes (transmissive shadows pass through them); ``c_r``, the
        diffuse colour at ``si``, saves a lookup when the caller has it (classic shading), as
        ``seed_terms``, the seed model's ``(c_p, p)`` (:meth:`seed_colours`), does.
        With glossy rays (:mod:`.glossy`), ``queue`` (the rays that found ``si``) and ``level``
        (their depth in the tree) give the MIS weights: the glossy part of the BSDF at hits that
        spawn glossy rays, and a correction ``(w_b - 1) L_e`` of the emission a glossy ray found.
        """
        L = dr.zeros(mi.Color3f, dr.width(si))
        rays = dr.zeros(mi.UInt32, dr.width(si))
        glossy, mis = self.glossy if queue is not None else None, None
        if glossy is not None:
            n_area = max((side * side for _, _, side in table.groups), default=1)
            if glossy.receives(level):
                L_e = si.emitter(scene).eval(si)
                w_b = glossy.emission_weight(scene, si, queue.ref, queue.pdf, n_area, mi.Bool(True), table.eager)
                L += (w_b - 1.0) * L_e
            if glossy.at(level) and not self.classic:
                mis = glossy.spawning(lobes.bsdfs, bsdf, active, queue.beta)
        if table.count == 0:
            return L, rays
        ctx = mi.BSDFContext()
        ctx_glossy = mi.BSDFContext(mi.TransportMode.Radiance, GLOSSY)
        # What the scene's BSDFs answer per instance comes from its tables (lobes.Surfaces) where it
        # can: the flags and whether the BSDF has the seed's model, without a virtual call each.
        tables = lobes.tables
        flags = bsdf.flags() if tables is None else tables.at(bsdf, active)
        active = active & mi.has_flag(flags, mi.BSDFFlags.Smooth)
        # Where every BSDF of the scene has the seed's model, its formula replaces bsdf.eval (not called);
        # where none has, the attributes are not looked up.
        seed_everywhere = tables is not None and tables.seed is True
        seed_somewhere = tables is None or tables.seed is not False
        if self.classic and seed_somewhere:
            c_r = direct_calls.diffuse_reflectance(bsdf, lobes.bsdfs, si, active) if c_r is None else c_r
            if seed_terms is None:
                c_p, p = direct_calls.dispatch(bsdf, lobes.bsdfs, _seed_attributes, si, active)
            else:
                c_p, p = seed_terms
            if tables is None:
                seed_model = active & bsdf.has_attribute("exponent", active)
            else:
                seed_model = active & ((flags & SEED) != 0)
        def light(emitter, k, j, side, L, rays):
            """One shadow sample: stratum j of a side x side grid on ``emitter``, table entry k."""
            u = hash_2d(slot, seed, depth, k)
            inv = dr.rcp(mi.Float(side))
            sample = mi.Point2f((mi.Float(j % side) + u.x) * inv, (mi.Float(j // side) + u.y) * inv)
            ds, c_l = emitter.sample_direction(si, sample, active)
            c_l *= dr.square(inv)  # average over the light's strata
            wo = si.to_local(ds.d)
            f = None if self.classic and seed_everywhere else direct_calls.bsdf_eval(
                bsdf, lobes.bsdfs, ctx, si, wo, active)
            if mis is not None:  # the glossy part, MIS-weighted against the glossy rays
                f_g, p_g = bsdf.eval_pdf(ctx_glossy, si, wo, active & mis)
                f_g = glossy.glossy_value(bsdf, f_g, si, wo, active & mis)  # principled: less its diffuse part
                w_l = glossy.light_weight(ds.pdf, p_g, mi.Float(side * side), ds.delta)
                f = dr.select(active & mis, dr.maximum(f - (1.0 - w_l) * f_g, 0.0), f)
            if self.classic and seed_somewhere:
                # The seed's model for the whitted BSDF; other BSDFs keep their shape without the 1/pi.
                h = dr.normalize(wo + si.wi)
                front = (mi.Frame3f.cos_theta(si.wi) > 0) & (wo.z > 0)
                seed_f = c_r * dr.maximum(wo.z, 0.0) + c_p * dr.power(dr.maximum(h.z, 0.0), p)
                # (where every BSDF has the model, a lane without it is inactive: its light adds 0 either way)
                f = dr.select(seed_model, dr.select(front, seed_f, 0.0), 0.0 if f is None else dr.pi * f)
            elif self.classic:
                f = dr.pi * f
            value = f * c_l
            lit = active & (ds.pdf > 0) & (dr.max(value) > NEGLIGIBLE)
            shadow, n = self.visibility(scene, lobes, si, ds, lit, table.buffer, k, level == 0)
            # Where the shadow ray is blocked the light adds nothing, even from an infinite emitter (0 x inf).
            return L + dr.select(lit & (shadow > 0), value * shadow, 0.0), rays + n

        # Under the adjoint replay (:mod:`.adjoint`) an area light's strata are unrolled (measured: 3x faster
        # backward than an evaluated loop on the Cornell box) and the loop over many lights runs
        # evaluated (Dr.Jit 1.5 leaks a symbolic variable from its virtual calls in reverse mode); its
        # iteration count is the table's, so a recorded adjoint step replays it exactly.
        tracked = dr.grad_enabled(si.p)
        if len(table.groups) <= INLINE_LIGHTS:
            # Few lights: each one's code inline, called directly (no virtual call).
            for emitter, first, side in table.groups:
                if side == 1 or tracked:  # (under the replay: the strata unrolled, one kernel, plain AD)
                    for j in range(side * side):
                        L, rays = light(emitter, mi.UInt32(first + j), mi.UInt32(j), mi.UInt32(side), L, rays)
                    continue
                j = mi.UInt32(0)
                j, L, rays = dr.while_loop(
                    (j, L, rays), lambda j, L, rays, n=side * side: j < n,
                    lambda j, L, rays, e=emitter, f=first, s=side: (j + 1, *light(e, j + f, j, mi.UInt32(s), L, rays)),
                    labels=("j", "L", "rays"), label="whitted_area_light",
                    mode="evaluated" if emitter.class_name() in EAGER_EMITTERS else None)
            return L, rays

        emitters = scene.emitters_dr()

        def body(k, L, rays):
            emitter = dr.gather(mi.EmitterPtr, emitters, dr.gather(mi.UInt32, table.emitter, k, active), active)
            j = dr.gather(mi.UInt32, table.stratum, k, active)
            side = dr.maximum(dr.gather(mi.UInt32, table.side, k, active), 1)  # masked lanes read 0
            return k + 1, *light(emitter, k, j, side, L, rays)

        eager = table.eager
        _, L, rays = dr.while_loop((mi.UInt32(0), L, rays), lambda k, L, rays: k < table.count, body,
                                   labels=("k", "L", "rays"), label="whitted_lights",
                                   mode="evaluated" if eager or tracked else None)
        return L, rays

    def visibility(self, scene, lobes, si, ds, active, buffer=None, k=None, eye: bool = False):
        """Shadow factor S in [0, 1] (per channel when shadows are transmissive), and rays cast; an
        opaque shadow ray asks ``buffer`` (:mod:`.light_buffer`, table entry ``k``, ``eye``: at the eye
        rays' hits) where given, the same answer found through its cached occluder first."""
        ray = si.spawn_ray_to(ds.p)
        if not self.transmissive:
            vis, tracer = lobes.visibility, lobes.intersector(scene)
            if vis is not None and vis.shadow:  # shapes that cast no shadow are passed through
                blocked, n = vis.occluded(tracer, ray, active)
                return dr.select(blocked, 0.0, mi.Color3f(1.0)), n
            if buffer is None or dr.grad_enabled(ray):
                blocked = tracer.ray_test(ray, active)
            else:
                blocked = buffer.blocked(tracer, si, ds, ray, k, active, eye)
            return dr.select(blocked, 0.0, mi.Color3f(1.0)), mi.UInt32(dr.select(active, 1, 0))
        return self._transmittance(scene, lobes, ray, ds, active)

    def _transmittance(self, scene, lobes, ray, ds, active):
        """Follow the shadow ray through transmissive surfaces, multiplying their transmittance.

        The ray is not bent (Whitted's approximation): each crossing is weighted by the surface's
        straight-through transmittance, the sum of its delta transmission lobes in importance mode
        (no radiance scaling; exact for composites, see :mod:`.lobes`) plus any null (cut-out)
        transmission.

        Most shadow rays end at their first segment, unblocked or at an opaque occluder: an
        any-hit ``ray_test`` settles the unblocked ones, and only the blocked ones follow the
        segments (the first again, with ``ray_intersect``, to find what blocks it). ``rays`` counts
        the segments, as the loop alone did.
        """
        T = mi.Color3f(1.0)
        rays = mi.UInt32(0)
        segment = mi.UInt32(0)
        target = ds.p
        # Under the adjoint replay the loop stays symbolic, bounded for reverse mode (an evaluated loop
        # reads its condition back: a recorded replay would repeat the recorded number of segments), and
        # carries its mask as an integer (Dr.Jit 1.5's LLVM backend miscompiles a mask in the state
        # that a reverse-mode loop stores: "defined with type '<16 x i8>' but expected '<16 x i1>'").
        tracked = dr.grad_enabled(ray)
        tracer = lobes.intersector(scene)

        def cond(ray, T, rays, segment, active):
            return active != 0 if tracked else active

        def body(ray, T, rays, segment, active):
            active = active != 0 if tracked else active
            si = tracer.ray_intersect(ray, mi.RayFlags.All, False, active)
            rays += dr.select(active, 1, 0)
            hit = active & si.is_valid()
            bsdf = si.bsdf(ray)
            t = dr.zeros(mi.Color3f, dr.width(hit))
            for lobe in lobes.lobes(si, bsdf, mi.TransportMode.Importance, TRANSMISSION, hit):
                t += dr.select(lobe.valid, lobe.weight, 0.0)
            if lobes.null:  # (no surface of the scene has a null lobe: its transmission is 0, not looked up)
                t += bsdf.eval_null_transmission(si, hit)
            if lobes.visibility is not None and lobes.visibility.shadow:  # casts no shadow: passes unattenuated
                t = dr.select(lobes.visibility.shadow_passes(si, hit), 1.0, t)
            T = dr.select(hit, T * t, T)
            segment += 1
            active = hit & (dr.max(T) > 0)
            T = dr.select(active & (segment >= self.max_segments), 0.0, T)
            active &= segment < self.max_segments
            ray = dr.select(active, si.spawn_ray_to(target), ray)
            return ray, T, rays, segment, dr.select(active, mi.UInt32(1), 0) if tracked else active

        blocked = tracer.ray_test(ray, active)
        alive = dr.select(blocked, mi.UInt32(1), 0) if tracked else mi.Bool(blocked)
        _, T, rays, _, _ = dr.while_loop((ray, T, rays, segment, alive), cond, body,
                                         label="whitted_transmissive_shadow",
                                         max_iterations=self.max_segments if tracked else None)
        return dr.select(active, T, 0.0), dr.select(active & ~blocked, 1, rays)
