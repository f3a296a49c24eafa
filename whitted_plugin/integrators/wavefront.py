"""The recursive ray tree, traced breadth-first as a queue of live rays.

Whitted's ``trace()`` recursion splits at every surface that both reflects and transmits. Traced
as plain Python recursion in a symbolic kernel, every lane would run every branch of the 2^depth
tree. Here the tree is walked one depth at a time instead: the queue holds only the rays that are
alive (non-zero weight), each step intersects them, adds their local illumination to their
sample's slot, and replaces them by their reflected, refracted and pass-through children,
compacted with ``dr.compress``. The code of one step is the same at every depth, so Dr.Jit's kernel
cache makes the compile time independent of ``max_depth`` after the first two depths.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import drjit as dr
import mitsuba as mi

from .lights import Lighting, LightTable


@dataclass
class TraceResult:
    """Per-sample output of one wavefront: radiance, alpha, first-hit AOVs, and rays cast."""

    L: mi.Color3f
    valid: mi.Bool
    depth: mi.Float
    normal: mi.Vector3f
    albedo: mi.Color3f
    rays: mi.UInt32


def _append(parts):
    """Concatenate (index, state) pairs: gather each state at its compressed indices, one after another."""
    sizes = [dr.width(idx) for idx, _ in parts]
    total = sum(sizes)
    out = None
    offset = 0
    for (idx, state), size in zip(parts, sizes, strict=True):
        if out is None:
            out = dr.zeros(type(state), total)
        if size:
            dr.scatter(out, dr.gather(type(state), state, idx), dr.arange(mi.UInt32, size) + offset)
        offset += size
    dr.eval(out)  # the scatters leave `out` dirty: it must be evaluated before the next kernel reads it
    return out


class _Queue:
    """Live rays: origin, direction, throughput and the slot of the sample they belong to."""

    def __init__(self, o=None, d=None, beta=None, slot=None):
        self.o, self.d, self.beta, self.slot = o, d, beta, slot


@functools.cache
def _queue_type(variant: str) -> type:
    """The queue struct with the array types of ``variant`` (Dr.Jit needs them spelled out)."""
    fields = {"o": mi.Point3f, "d": mi.Vector3f, "beta": mi.Color3f, "slot": mi.UInt32}
    return type(f"Queue_{variant}", (_Queue,), {"DRJIT_STRUCT": fields})


class Wavefront:
    """Traces the Whitted ray tree of a batch of primary rays."""

    def __init__(self, max_depth: int, lighting: Lighting, ambient, hide_emitters: bool):
        self.max_depth = max_depth
        self.lighting = lighting
        self.ambient = mi.Color3f(ambient)
        self.has_ambient = any(float(c) > 0 for c in ambient)
        self.hide_emitters = hide_emitters

    def trace(self, scene: mi.Scene, table: LightTable, ray: mi.Ray3f, seed: int, progress=None) -> TraceResult:
        n = dr.width(ray)
        seed = dr.opaque(mi.UInt32, seed)
        L = dr.zeros(mi.Color3f, n)
        rays = dr.zeros(mi.UInt32, n)
        Queue = _queue_type(mi.variant())
        queue = Queue(ray.o, ray.d, dr.full(mi.Color3f, 1.0, n), dr.arange(mi.UInt32, n))
        result = None
        for depth in range(self.max_depth):
            first = depth == 0
            ray_d = mi.Ray3f(queue.o, queue.d, dr.inf, ray.time if first else 0.0, ray.wavelengths)
            si = scene.ray_intersect(ray_d, mi.RayFlags.All, first)
            hit = si.is_valid()
            bsdf = si.bsdf(ray_d)

            # Emission seen along the ray: area lights on hit, the environment on escape.
            contrib = dr.zeros(mi.Color3f, dr.width(si))
            if not (first and self.hide_emitters):
                contrib += si.emitter(scene).eval(si)
            local, shadow_rays = self.lighting.direct(
                scene, table, si, bsdf, queue.slot, seed, dr.opaque(mi.UInt32, depth), hit)
            contrib += local
            if self.has_ambient:
                contrib += self.ambient * bsdf.eval_diffuse_reflectance(si, hit)
            contrib *= queue.beta
            cast = shadow_rays + 1

            if first:
                L = contrib
                rays = cast
                result = TraceResult(
                    L=None, valid=hit | (scene.environment() is not None),
                    depth=dr.select(hit, si.t, 0.0),
                    normal=dr.select(hit, si.sh_frame.n, 0.0),
                    albedo=bsdf.eval_diffuse_reflectance(si, hit), rays=None)
            else:
                dr.scatter_add(L, contrib, queue.slot)
                dr.scatter_add(rays, cast, queue.slot)

            if depth + 1 == self.max_depth:
                if progress is not None:
                    dr.eval(L, rays)
                    progress(depth, 0)
                break
            children = self._children(si, bsdf, ray_d, queue, hit, Queue)
            dr.eval(L, rays, [c for _, c in children], [m for m, _ in children],
                    result.depth, result.normal, result.albedo, result.valid)
            parts = [(dr.compress(m), c) for m, c in children]
            if all(dr.width(idx) == 0 for idx, _ in parts):
                if progress is not None:
                    progress(self.max_depth - 1, 0)
                break
            queue = _append(parts)
            if progress is not None:
                progress(depth, dr.width(queue.slot))
            del si, bsdf, children, parts

        dr.eval(L, rays)  # run the last depth's scatters before anyone reads the sums
        result.L = L
        result.rays = rays
        return result

    def _children(self, si, bsdf, ray, queue, hit, Queue):
        """The mirror, refracted and pass-through rays of each hit, with their live masks."""
        children = []
        for flag in (mi.BSDFFlags.DeltaReflection, mi.BSDFFlags.DeltaTransmission):
            ctx = mi.BSDFContext(mi.TransportMode.Radiance, +flag)
            active = hit & mi.has_flag(bsdf.flags(), flag)
            bs, w = bsdf.sample(ctx, si, 0.5, mi.Point2f(0.5), active)
            beta = queue.beta * w
            live = active & (bs.pdf > 0) & (dr.max(beta) > 0)
            child = Queue(si.spawn_ray(si.to_world(bs.wo)).o, si.to_world(bs.wo), beta, queue.slot)
            children.append((live, child))
        # Null (cut-out) surfaces: the ray goes on unchanged, weighted by the null transmission.
        active = hit & mi.has_flag(bsdf.flags(), mi.BSDFFlags.Null)
        beta = queue.beta * bsdf.eval_null_transmission(si, active)
        live = active & (dr.max(beta) > 0)
        children.append((live, Queue(si.spawn_ray(ray.d).o, ray.d, beta, queue.slot)))
        return children
