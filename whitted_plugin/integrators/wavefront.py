"""The recursive ray tree, traced breadth first as a queue of live rays.

Whitted's ``trace()`` recursion splits at every surface that both reflects and transmits. Traced
as plain Python recursion in a symbolic kernel, every lane would run every branch of the 2^depth
tree. Here the tree is walked one depth at a time instead: the queue holds only the rays that are
alive (non-zero weight); each step intersects them, computes their local illumination (weighted
by their throughput), and replaces them by their mirror, refracted and pass-through children,
compacted with ``dr.compress``. The code of one step is the same at every depth, so Dr.Jit's
kernel cache makes the compile time independent of ``max_depth`` after the first two depths.

The per-sample sums are then formed bottom-up, each ray adding its children's totals by
*gathering* them through the child links recorded on the way down. No atomic scatter is involved,
so the additions happen in a fixed order and the same seed gives a bit-identical image.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import drjit as dr
import mitsuba as mi
import numpy as np

from .lights import Lighting, LightTable
from .lobes import DELTA, SceneLobes


@dataclass
class TraceResult:
    """Per-sample output of one wavefront: radiance, alpha, first-hit AOVs, and rays cast."""

    L: mi.Color3f
    valid: mi.Bool
    depth: mi.Float
    normal: mi.Vector3f
    albedo: mi.Color3f
    rays: mi.UInt32
    position: mi.Point3f | None = None  # first hit, world space (0 on a miss)
    uv: mi.Vector3f | None = None  # the first hit's surface (u, v, 1); 0 on a miss (Cycles' UV pass)
    emission: mi.Color3f | None = None  # emitted radiance of the first hit (the environment excluded)
    shape_index: mi.Float | None = None  # 1 + the hit shape's (or instance's) place in scene.shapes(), 0 on a miss


class _Queue:
    """Live rays: origin, direction, throughput and the id of the sample (tree) they belong to.

    ``pdf`` and ``ref``: the glossy pdf of the ray's direction at its parent and the parent's
    position (for the MIS weight of the emission it finds, :mod:`.glossy`); pdf 0 (the default)
    for eye rays and delta children, whose emission keeps weight 1."""

    def __init__(self, o=None, d=None, beta=None, slot=None, pdf=None, ref=None):
        self.o, self.d, self.beta, self.slot = o, d, beta, slot
        if o is not None:
            pdf = dr.zeros(mi.Float, dr.width(o)) if pdf is None else pdf
            ref = o if ref is None else ref
        self.pdf, self.ref = pdf, ref


@functools.cache
def _queue_type(variant: str) -> type:
    """The queue struct with the array types of ``variant`` (Dr.Jit needs them spelled out)."""
    fields = {"o": mi.Point3f, "d": mi.Vector3f, "beta": mi.Color3f, "slot": mi.UInt32, "pdf": mi.Float,
              "ref": mi.Point3f}
    return type(f"Queue_{variant}", (_Queue,), {"DRJIT_STRUCT": fields})


@dataclass
class _Level:
    """What one depth leaves for the bottom-up sum: each ray's own contribution and child links."""

    contrib: mi.Color3f
    cast: mi.UInt32
    links: list  # (index of the child in the next level, mask of rays that have that child)


def _next_level(parts, Queue):
    """Concatenate the children of all kinds into the next queue, and link parents to them."""
    offset = 0
    links, pieces = [], []
    for live, child in parts:
        idx = dr.compress(live)
        n = dr.width(idx)
        links.append((offset + dr.prefix_sum(mi.UInt32(live)), live))
        pieces.append((idx, child, offset, n))
        offset += n
    pieces = [p for p in pieces if p[3]]
    if not pieces:
        return None, links
    if len(pieces) == 1:
        idx, child, _, _ = pieces[0]
        queue = dr.gather(Queue, child, idx)
    else:
        queue = dr.empty(Queue, offset)  # every element is written below
        for idx, child, start, n in pieces:
            dr.scatter(queue, dr.gather(Queue, child, idx), dr.arange(mi.UInt32, n) + start)
    dr.eval(queue)  # evaluate before the next kernel reads it (scatters leave it dirty)
    return queue, links


class Wavefront:
    """Traces the Whitted ray tree of a batch of primary rays."""

    def __init__(self, max_depth: int, lighting: Lighting, ambient, hide_emitters: bool, aovs=(),
                 min_weight: float = 0.0):
        self.max_depth = max_depth
        self.min_weight = min_weight  # rays whose throughput is at most this are not traced
        self.aovs = set(aovs)
        self.lighting = lighting
        self.ambient = mi.Color3f(ambient)
        self.has_ambient = any(float(c) > 0 for c in ambient)
        self.hide_emitters = hide_emitters
        self._index_table = None  # (shape identities, the shapes, registry id -> 1 + place): see _shape_index

    def trace(self, scene: mi.Scene, table: LightTable, lobes: SceneLobes, ray: mi.Ray3f, seed: int,
              ids: mi.UInt32 | None = None, progress=None) -> TraceResult:
        """Trace the trees of ``ray``; ``ids`` (default: the lane index) key each tree's random numbers.

        ``lobes``: the scene's delta lobes and composites (:func:`.lobes.scene_lobes`).
        ``progress(fraction)``, when given, is called after each depth.
        """
        n = dr.width(ray)
        seed = dr.opaque(mi.UInt32, seed)
        Queue = _queue_type(mi.variant())
        slot = dr.arange(mi.UInt32, n) if ids is None else mi.UInt32(ids)
        queue = Queue(ray.o, ray.d, dr.full(mi.Color3f, 1.0, n), slot)
        levels: list[_Level] = []
        first_hit = None
        for depth in range(self.max_depth):
            first = depth == 0
            last = depth + 1 == self.max_depth
            contrib, cast, parts, hit_values = self.step(scene, table, lobes, ray, queue, depth, seed, Queue, last)
            if first:
                first_hit = hit_values
            dr.eval(contrib, cast, parts, first_hit if first else None)
            queue, links = (None, []) if last else _next_level(parts, Queue)
            levels.append(_Level(contrib, cast, links))
            if progress is not None:
                progress(1.0 if queue is None else (depth + 1) / self.max_depth)
            del parts
            if queue is None:
                break

        # Bottom-up: each ray's total is its own contribution plus its children's totals.
        L, rays = levels[-1].contrib, levels[-1].cast
        for level in reversed(levels[:-1]):
            L_up, rays_up = level.contrib, level.cast
            for pos, live in level.links:
                L_up += dr.gather(mi.Color3f, L, pos, live)
                rays_up += dr.gather(mi.UInt32, rays, pos, live)
            L, rays = L_up, rays_up
            dr.eval(L, rays)
        valid, t, normal, albedo, position, uv, emission, index = first_hit
        return TraceResult(L=L, valid=valid, depth=t, normal=normal, albedo=albedo, rays=rays, position=position,
                           uv=uv, emission=emission, shape_index=index)

    def step(self, scene: mi.Scene, table: LightTable, lobes: SceneLobes, ray: mi.Ray3f, queue, depth: int, seed,
             Queue, last: bool):
        """One depth of the tree: intersect ``queue``'s rays, light the hits, spawn the children.

        Returns ``(contrib, cast, parts, first_hit)``: each ray's own contribution (weighted by its
        throughput), the rays it cast, its children as ``(live, Queue)`` pairs (none when ``last``)
        and, at depth 0, the first-hit values (alpha and the AOVs asked for). ``ray``: the eye rays
        (their far clip and time). The same code serves the adjoint replay (:mod:`.adjoint`).
        """
        first = depth == 0
        first_hit = None
        # Eye rays keep the camera's far clip (their maxt); mirror, refracted and pass-through rays have none.
        ray_d = mi.Ray3f(queue.o, queue.d, ray.maxt if first else dr.inf, ray.time if first else 0.0,
                         ray.wavelengths)
        si = scene.ray_intersect(ray_d, mi.RayFlags.All, first)
        hit = si.is_valid()
        bsdf = si.bsdf(ray_d)

        # Emission seen along the ray (area lights on a hit, the environment on escape),
        # local illumination by shadow rays, and the ambient term.
        contrib = dr.zeros(mi.Color3f, dr.width(si))
        shown = not (first and self.hide_emitters)
        emitted = si.emitter(scene).eval(si) if shown or "emission" in self.aovs else None
        if shown:
            contrib += emitted
        # The diffuse colour c_r is looked up once for the ambient term, the seed's model and the AOV.
        c_r = None
        if self.has_ambient or self.lighting.classic or (first and "albedo" in self.aovs):
            c_r = bsdf.eval_diffuse_reflectance(si, hit)
        local, shadow_rays = self.lighting.direct(
            scene, table, lobes, si, bsdf, queue.slot, seed, dr.opaque(mi.UInt32, depth), hit, c_r, queue, depth)
        contrib += local
        if self.has_ambient:
            contrib += self.ambient * c_r
        contrib *= queue.beta
        cast = shadow_rays + 1

        if first:  # alpha, and only the first-hit AOVs that were asked for
            # Mitsuba's alpha: the environment counts as seen unless emitters are hidden.
            env = scene.environment() is not None and not self.hide_emitters
            first_hit = (hit | env,
                         dr.select(hit, si.t, 0.0) if "depth" in self.aovs else None,
                         dr.select(hit, si.sh_frame.n, 0.0) if "normal" in self.aovs else None,
                         c_r if "albedo" in self.aovs else None,
                         dr.select(hit, si.p, 0.0) if "position" in self.aovs else None,
                         dr.select(hit, mi.Vector3f(si.uv.x, si.uv.y, 1.0), 0.0) if "uv" in self.aovs else None,
                         dr.select(hit, emitted, 0.0) if "emission" in self.aovs else None,
                         self._shape_index(scene, si, hit) if "shape_index" in self.aovs else None)
        parts = [] if last else self._children(si, bsdf, ray_d, queue, hit, Queue, lobes, depth, seed)
        return contrib, cast, parts, first_hit

    def _shape_index(self, scene: mi.Scene, si: mi.SurfaceInteraction3f, hit: mi.Bool) -> mi.Float:
        """1 + the place in ``scene.shapes()`` of the shape hit (of its instance, for a shape in a
        shape group), 0 on a miss: a table from Dr.Jit's registry ids (what a shape pointer holds in
        a JIT variant) to places, rebuilt when the scene's shapes change."""
        shapes = scene.shapes()
        key = tuple(id(s) for s in shapes)
        if self._index_table is None or self._index_table[0] != key:
            ids = np.array([dr.reinterpret_array(mi.UInt32, mi.ShapePtr(s)).numpy()[0] for s in shapes], np.uint32)
            table = np.zeros(int(ids.max(initial=0)) + 1, np.float32)
            table[ids] = np.arange(1, len(ids) + 1, dtype=np.float32)
            self._index_table = (key, shapes, mi.Float(table))
        table = self._index_table[2]
        inst = dr.reinterpret_array(mi.UInt32, si.instance)
        rid = dr.select(inst > 0, inst, dr.reinterpret_array(mi.UInt32, si.shape))
        return dr.select(hit, dr.gather(mi.Float, table, rid, hit & (rid < dr.width(table))), 0.0)

    def _children(self, si, bsdf, ray, queue, hit, Queue, lobes: SceneLobes, depth: int = 0, seed=None):
        """The mirror, refracted, pass-through and glossy rays of each hit, with their live masks.

        Each delta lobe (:mod:`.lobes`, exact for composites) is one child; the null (cut-out) lobe
        continues the ray unchanged, weighted by the null transmission (keeping the ray's glossy
        pdf and origin: it is the same direction from the same parent); hits at ``depth`` within
        ``glossy_depth`` add their glossy rays (:mod:`.glossy`)."""
        children = []
        for lobe in lobes.lobes(si, bsdf, mi.TransportMode.Radiance, DELTA, hit):
            beta = queue.beta * lobe.weight
            live = lobe.valid & (dr.max(beta) > self.min_weight)
            children.append((live, Queue(si.spawn_ray(lobe.wo).o, lobe.wo, beta, queue.slot)))
        glossy = self.lighting.glossy
        if glossy is not None and glossy.at(depth):
            spawn = glossy.spawning(lobes.bsdfs, bsdf, hit, queue.beta)
            for wo, beta, pdf, slot, live in glossy.children(si, bsdf, queue.beta, queue.slot, seed, depth, spawn):
                children.append((live, Queue(si.spawn_ray(wo).o, wo, beta, slot, pdf, si.p)))
        if not lobes.null:
            return children
        active = hit & mi.has_flag(bsdf.flags(), mi.BSDFFlags.Null)
        beta = queue.beta * bsdf.eval_null_transmission(si, active)
        live = active & (dr.max(beta) > self.min_weight)
        children.append((live, Queue(si.spawn_ray(ray.d).o, ray.d, beta, queue.slot, queue.pdf, queue.ref)))
        return children
