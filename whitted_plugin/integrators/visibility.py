"""Per-ray visibility: shapes hidden from some kinds of ray, and holdouts (Cycles' object visibility).

Every ray of the tree has a *kind*, set by the bounce that made it, as Cycles sets a path's
visibility type from its last bounce: eye rays are ``CAMERA``; a mirror or glossy reflection makes
``REFLECTION`` (Cycles' Glossy); a refraction or glossy transmission makes ``TRANSMISSION``; a
pass-through (null lobe) ray keeps its parent's kind (Cycles' transparent bounce keeps the flags).
Shadow rays are their own kind. A ray that meets a shape hidden from its kind continues through it
unchanged, to the next surface it may see; a shadow ray ignores shadow-hidden occluders.

A holdout shape is a hole where the camera sees it: rays of the camera kind that hit it add
nothing, spawn nothing and take their share of the sample's alpha away: all of it at the eye ray's
hit, the throughput left after a cut-out's pass-through (:meth:`Visibility.clear`). Cycles holds out only
while the path still has a transparent background (camera rays and their transparent bounces), so
a holdout seen in a mirror or through glass renders with its material there too, and it casts
shadows.

The flags come from the integrator's ``hide_*`` and ``holdout`` settings (shape ids) and are
turned, once per scene, into a table indexed by Dr.Jit's registry id of the shape or instance hit
(:mod:`.shape_ids`, shared with the shape-index AOV). A scene that names no shape gets no table,
and the wavefront traces exactly as before.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import drjit as dr
import mitsuba as mi
import numpy as np

from .shape_ids import lookup, registry_id

log = logging.getLogger("whitted_plugin")

# Ray kinds (the queue's ``kind``), and the table's bits: bit k hides a shape from kind k.
CAMERA, REFLECTION, TRANSMISSION, SHADOW = 0, 1, 2, 3
HOLDOUT_BIT = 1 << 4
SETTING_BITS = {"hide_camera": 1 << CAMERA, "hide_reflection": 1 << REFLECTION,
                "hide_transmission": 1 << TRANSMISSION, "hide_shadow": 1 << SHADOW, "holdout": HOLDOUT_BIT}
# A ray passes at most this many hidden surfaces (a safeguard against coincident surfaces).
MAX_SKIPS = 64


@dataclass
class Visibility:
    """The per-shape flags of one scene: ``table[registry id]`` holds the bits of :data:`SETTING_BITS`.

    ``skips``: some shape is hidden from camera, reflection or transmission rays (the tree's rays
    skip it); ``shadow``: some shape casts no shadow; ``holdout``: some shape holds out.
    ``shapes`` holds the shapes (so that the registry ids stay theirs while the table lives).
    """

    table: mi.UInt32
    skips: bool
    shadow: bool
    holdout: bool
    shapes: list

    @property
    def kinds(self) -> bool:
        """Whether the tree's rays must carry their kind (something depends on it)."""
        return self.skips or self.holdout

    def _bits(self, shape, instance, active) -> mi.UInt32:
        return lookup(self.table, shape, instance, active)

    def hidden(self, shape, instance, kind, active) -> mi.Bool:
        """Where the shape hit (``shape``/``instance`` of an interaction) is hidden from rays of ``kind``."""
        return active & ((self._bits(shape, instance, active) & (mi.UInt32(1) << mi.UInt32(kind))) != 0)

    def held_out(self, si: mi.SurfaceInteraction3f, kind, active) -> mi.Bool:
        """Where a ray of ``kind`` hits a holdout shape and the camera kind makes it a hole."""
        if not self.holdout:
            return mi.Bool(False)
        return active & (kind == CAMERA) & ((self._bits(si.shape, si.instance, active) & HOLDOUT_BIT) != 0)

    def clear(self, kind, beta: mi.Color3f, hit, held, env_seen: bool) -> mi.Float:
        """Each ray's share of its sample that sees a hole: the mean of its throughput where a ray of
        the camera kind (an eye ray, or one continued through cut-outs) hits a holdout or escapes to
        a background that does not count as seen (``env_seen`` false), else 0. Summed over the tree,
        one minus it is the sample's alpha, Cycles' (a cut-out of opacity ``a`` over a holdout gives
        ``a``, where the first hit alone would give 1)."""
        through = held if env_seen else held | ~hit
        return dr.select((kind == CAMERA) & through, (beta.x + beta.y + beta.z) / 3.0, 0.0)

    def intersect(self, tracer, ray: mi.Ray3f, kind, coherent: bool):
        """The first surface along ``ray`` that rays of ``kind`` see; returns (interaction, rays cast
        beyond the first). The interaction's ``t`` is measured from ``ray.o``; the camera's far clip
        (``ray.maxt``) still applies to the whole ray. ``tracer``: the scene, or what answers its ray
        queries (:meth:`.lobes.SceneLobes.intersector`)."""
        # The skips are a visibility decision, not differentiated (as which surface a ray hits is not):
        # the loop runs on the detached ray (an AD loop would need a bound and store its whole state), and
        # the origin it finds moves with the ray as the point the same distance along it would.
        d, time, wl = dr.detach(ray.d), ray.time, ray.wavelengths

        def cond(o, maxt, t, n, active):
            return active

        def body(o, maxt, t, n, active):
            r = mi.Ray3f(o, d, maxt, time, wl)
            pi = tracer.ray_intersect_preliminary(r, coherent, active)
            skip = self.hidden(pi.shape, pi.instance, kind, active & pi.is_valid())
            si = pi.compute_surface_interaction(r, mi.RayFlags.Minimal, skip)
            nxt = si.spawn_ray(d)
            o = dr.select(skip, nxt.o, o)
            t = dr.select(skip, t + pi.t, t)
            maxt = dr.select(skip, maxt - pi.t, maxt)
            n += dr.select(skip, 1, 0)
            return o, maxt, t, n, skip & (n < MAX_SKIPS)

        o, maxt, t, n, _ = dr.while_loop((mi.Point3f(dr.detach(ray.o)), mi.Float(dr.detach(ray.maxt)),
                                          dr.zeros(mi.Float, dr.width(d)), dr.zeros(mi.UInt32, dr.width(d)),
                                          dr.full(mi.Bool, True, dr.width(d))),
                                         cond, body, label="whitted_visibility_skip")
        if dr.grad_enabled(ray):
            along = dr.dot(o - dr.detach(ray.o), d) / dr.squared_norm(d)
            o = dr.replace_grad(o, ray.o + ray.d * along)
        si = tracer.ray_intersect(mi.Ray3f(o, ray.d, maxt, time, wl), mi.RayFlags.All, coherent)
        si.t = dr.select(si.is_valid(), si.t + t, si.t)
        return si, n + dr.select(n > 0, 1, 0)  # each skip cost a preliminary test; the last trace re-traces

    def occluded(self, tracer, ray: mi.Ray3f, active) -> tuple[mi.Bool, mi.UInt32]:
        """Whether a shadow ray (``si.spawn_ray_to``) is blocked by a surface that casts shadows, and rays
        cast (``tracer``: as for :meth:`intersect`)."""
        ray = dr.detach(ray)  # (a mask: nothing to differentiate, and an AD loop would need a bound)
        target = ray.o + ray.d  # spawn_ray_to's direction spans the segment

        def cond(ray, blocked, n, active):
            return active

        def body(ray, blocked, n, active):
            pi = tracer.ray_intersect_preliminary(ray, False, active)
            n += dr.select(active, 1, 0)
            hit = active & pi.is_valid()
            skip = self.hidden(pi.shape, pi.instance, SHADOW, hit)
            blocked |= hit & ~skip
            si = pi.compute_surface_interaction(ray, mi.RayFlags.Minimal, skip)
            ray = dr.select(skip, si.spawn_ray_to(target), ray)
            return ray, blocked, n, skip & (n < MAX_SKIPS)

        _, blocked, n, _ = dr.while_loop((mi.Ray3f(ray), mi.Bool(False), mi.UInt32(0), mi.Bool(active)),
                                         cond, body, label="whitted_visibility_shadow")
        return blocked, n

    def shadow_passes(self, si: mi.SurfaceInteraction3f, hit) -> mi.Bool:
        """Where a transmissive shadow ray's hit is a shape that casts no shadow (it passes unattenuated)."""
        return self.hidden(si.shape, si.instance, SHADOW, hit)


def child_kind(vis: Visibility | None, si: mi.SurfaceInteraction3f, ray: mi.Ray3f, wo: mi.Vector3f, kind=None):
    """The kind of a child ray leaving ``si`` along ``wo`` (``None`` without visibility): ``REFLECTION``
    on the side the parent came from, ``TRANSMISSION`` through the surface; a child that goes on
    straight (an index-matched transmission: Blender's Alpha, written as transmission with eta 1)
    keeps the parent's ``kind`` when given, as a transparent bounce does in Cycles."""
    if vis is None or not vis.kinds:
        return None
    same_side = dr.dot(wo, si.n) * dr.dot(ray.d, si.n) < 0
    out = dr.select(same_side, mi.UInt32(REFLECTION), mi.UInt32(TRANSMISSION))
    if kind is None:
        return out
    return dr.select(dr.dot(wo, ray.d) > 1.0 - 1e-6, kind, out)


def build(scene: mi.Scene, config) -> Visibility | None:
    """The scene's visibility table from the integrator's settings (``config``); ``None`` when no
    setting names a shape. Ids that name no shape of the scene are warned about once, by name."""
    named = {name: getattr(config, name) for name in SETTING_BITS if getattr(config, name)}
    if not named:
        return None
    shapes = list(scene.shapes())
    by_id: dict[str, list] = {}
    for s in shapes:
        by_id.setdefault(s.id(), []).append(s)
    rids = {id(s): registry_id(s) for s in shapes}
    table = np.zeros(max(rids.values(), default=0) + 1, np.uint32)
    missing = []
    for name, ids in named.items():
        for sid in ids:
            if sid not in by_id:
                missing.append(f"{name} '{sid}'")
            for s in by_id.get(sid, []):
                table[rids[id(s)]] |= SETTING_BITS[name]
    if missing:
        log.warning("whitted: no shape has the id named by %s", ", ".join(missing))
    bits = int(np.bitwise_or.reduce(table)) if len(table) else 0
    ray_bits = (1 << CAMERA) | (1 << REFLECTION) | (1 << TRANSMISSION)
    return Visibility(mi.UInt32(table), bool(bits & ray_bits), bool(bits & (1 << SHADOW)), bool(bits & HOLDOUT_BIT),
                      shapes)
