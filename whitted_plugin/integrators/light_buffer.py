"""The light buffer: the last opaque occluder per light and direction cell, tried before the scene.

Haines and Greenberg's light buffer (1986) keeps, for each light, a cube of direction cells around
it listing the objects seen through each cell. Its modern form is a *shadow cache*: per shadow
sample (an entry of the :class:`.lights.LightTable`) and per cell, the last occluder that blocked a
shadow ray through that cell, as (shape registry id, primitive index) in one 64-bit word. The next
shadow ray through the cell first tests that one primitive, a triangle or a sphere, read from the
buffer's own copy of the scene's geometry (no virtual call: measured, a ``dr.dispatch`` to the shape's
``ray_intersect_triangle`` made the classic frame 1.4x slower); only rays it does not block go
through the scene's ``ray_test``, and those it finds blocked ask the scene once more for their
closest occluder (``ray_intersect_preliminary``), which refills the cell.

A cell is keyed by the ray's geometry, not by the pixel, so one entry serves the same pixel refined
(adaptive levels), the same view again (viewport frames, animation frames with a static light),
deeper hits of the tree and neighbouring pixels: for a light at a finite position, the direction
from the light sample to the shaded point (an octahedral map); for a directional light or an
environment sample, the point's place across the scene's bounding sphere seen along the ray.

**Exact.** The key only decides which occluder is tried; the answer never depends on it. A cached
primitive that blocks *this* ray proves the shadow (the scene's ``ray_test`` would find it too),
and one that does not sends the ray to the scene as before, so the image is bit-identical. To keep
"the cached test hits" within "Embree hits", a cached hit counts only with a margin: its distance
inside the segment by 1e-4 of its length, its barycentrics inside the triangle by 1e-4, the ray not
within 1e-3 (|cos|) of the triangle's plane, nor of a sphere's tangent. The geometry tested is the
scene's as it is now: :meth:`LightBuffer.begin` copies it again whenever a shape's vertex or face
buffer (a mesh) or its bounding box (a sphere) changed, so an entry whose occluder moved away is
tested where the occluder now is, and fails. Only opaque shadows are cached (``shadows = opaque``, no
shape hidden from shadow rays): a transmissive occluder never is. Only meshes and spheres outside
instances are stored; the cells are cleared when the scene's shapes or their primitive counts
change, and an entry whose primitive lies beyond its shape's count is ignored. A shadow ray the
cached occluder settles counts as one ray (the ``rays`` AOV and ``stats.rays``), as the scene's test it
replaces did, so the counts are the same with and without the buffer.

**Double-buffered.** A trace reads the cells as the traces before it left them and writes into another
pair of arrays (:meth:`LightBuffer.begin` swaps the pairs, copying nothing): a kernel may not read an
array it scatters to, and the lanes of one kernel race for a cell (any winner is a true occluder of
some ray, and an entry is one word, so it cannot tear: only the hit rate depends on the race). A cell
the last trace did not write keeps what the one before it wrote: still a primitive of the scene,
tested like any other. The eye rays' hits read and write a pair of their own (trying the deeper hits'
cell where theirs is empty, and the reverse): the tree loop's walk scatters inside its symbolic loop,
and an array that the step before the loop had left dirty would make Dr.Jit evaluate that step in a
kernel of its own (measured: the classic frame's tree kernel split in two). So the first trace of a
still frame gains nothing; the next ones reuse.
"""

from __future__ import annotations

import math
from typing import ClassVar

import drjit as dr
import mitsuba as mi
import numpy as np

from .shape_ids import registry_id

CELLS_PER_SIDE = 1024  # cells per side of a light's map (per shadow-sample entry), before the cap below
MAX_CELLS = 1 << 20  # cells of all entries together: 8 MiB per array of 64-bit entries (four arrays)
T_MARGIN = 1e-4  # a cached hit's distance must lie this fraction of the segment inside it
UV_MARGIN = 1e-4  # ... and its barycentrics this far inside the triangle
COS_MARGIN = 1e-3  # ... and the ray this far (|cos|) from the triangle's plane / the sphere's tangent


def _cacheable(shape: mi.Shape) -> bool:
    """Whether the buffer stores ``shape`` as an occluder: meshes and spheres (the two it tests itself)."""
    return shape.is_mesh() or shape.class_name() == "Sphere"


def _prims(shape: mi.Shape) -> int:
    """Primitives of a cacheable shape (a mesh's triangles; one sphere)."""
    return shape.face_count() if shape.is_mesh() else 1


def _version(shape: mi.Shape):
    """What changes when a cacheable shape's geometry does: a mesh's vertex and face buffers (a
    parameter update assigns new ones; they are compared by JIT index, and held with the version, since
    Dr.Jit reuses a released array's index), a sphere's bounding box (its centre and radius)."""
    if shape.is_mesh():
        buffers = (shape.vertex_positions_buffer(), shape.faces_buffer())
        return _Held(tuple(b.index for b in buffers), buffers)
    box = shape.bbox()
    return tuple(box.min), tuple(box.max)


class _Held:
    """A version key (compared by ``key`` alone) that keeps ``arrays`` alive with it."""

    def __init__(self, key: tuple, arrays: tuple):
        self.key, self.arrays = key, arrays

    def __eq__(self, other) -> bool:
        return isinstance(other, _Held) and self.key == other.key

    __hash__ = None


def _triangles(mesh: mi.Mesh) -> mi.Float:
    """A mesh's triangles as 9 floats each: the first vertex and the two edges from it."""
    faces, p = mesh.faces_buffer(), mesh.vertex_positions_buffer()
    lane = dr.arange(mi.UInt32, mesh.face_count())
    p0, p1, p2 = (dr.gather(mi.Point3f, p, dr.gather(mi.UInt32, faces, 3 * lane + i)) for i in range(3))
    return _interleave(p0, p1 - p0, p2 - p0)


def _interleave(*vectors) -> mi.Float:
    """Three-vectors of equal width, element i of each in turn (9 floats per element)."""
    n = dr.width(vectors[0])
    out = dr.empty(mi.Float, 9 * n)
    lane = dr.arange(mi.UInt32, n)
    for j, v in enumerate(vectors):
        for c in range(3):
            dr.scatter(out, v[c], 9 * lane + 3 * j + c)
    return out


def _inside(t, ray: mi.Ray3f):
    """Whether distance ``t`` lies inside the shadow segment by the margin (``T_MARGIN`` of it)."""
    return (t > T_MARGIN * ray.maxt) & (t < (1.0 - T_MARGIN) * ray.maxt)


def _triangle_blocks(p0, e1, e2, ray: mi.Ray3f, active: mi.Bool) -> mi.Bool:
    """Möller and Trumbore's test with the margins of the module docstring."""
    pvec = dr.cross(ray.d, e2)
    det = dr.dot(e1, pvec)
    n = dr.cross(e1, e2)
    # |det| = |d| |n| |cos|: far from the plane by COS_MARGIN (this also keeps det away from 0)
    steep = dr.square(det) > dr.square(COS_MARGIN) * dr.squared_norm(ray.d) * dr.squared_norm(n)
    inv = dr.rcp(det)
    tvec = ray.o - p0
    u = dr.dot(tvec, pvec) * inv
    qvec = dr.cross(tvec, e1)
    v = dr.dot(ray.d, qvec) * inv
    t = dr.dot(e2, qvec) * inv
    return active & steep & (u > UV_MARGIN) & (v > UV_MARGIN) & (u + v < 1.0 - UV_MARGIN) & _inside(t, ray)


def _sphere_blocks(centre, r, ray: mi.Ray3f, active: mi.Bool) -> mi.Bool:
    """Whether the segment crosses the sphere: its line within the sphere by the margin, and one of
    the two crossings inside the segment by the margin (either one blocks an any-hit test)."""
    length = dr.norm(ray.d)
    d = ray.d / length
    oc = centre - ray.o
    along = dr.dot(oc, d)
    perp = dr.squared_norm(oc) - dr.square(along)  # squared distance of the ray's line from the centre
    crossing = active & (perp < dr.square(r) * (1.0 - COS_MARGIN))
    half = dr.safe_sqrt(dr.square(r) - perp)
    near, far = (along - half) / length, (along + half) / length
    return crossing & (_inside(near, ray) | _inside(far, ray))


class LightBuffer:
    """The cells of one light table (see the module docstring) and the geometry they are tested with.

    ``cells`` and ``cells_eye`` (read: the deeper and the eye rays' hits' cells), ``write`` and
    ``write_eye`` (written: the same, for the next trace); per shape registry id: ``prims`` (its
    primitive count, 0 where not cacheable), ``kind`` (1 mesh, 2 sphere), ``first`` (a mesh's first
    triangle in ``triangles``, 9 floats each) and ``spheres`` (centre and radius, 4 floats); ``planar``
    (per table entry: 1 where the light has no position) and ``frame`` (the scene's bounding sphere:
    centre, radius)."""

    DRJIT_STRUCT: ClassVar[dict] = {
        "cells": mi.UInt64, "cells_eye": mi.UInt64, "write": mi.UInt64, "write_eye": mi.UInt64,
        "prims": mi.UInt32, "kind": mi.UInt32, "first": mi.UInt32, "triangles": mi.Float, "spheres": mi.Float,
        "planar": mi.UInt32, "frame": mi.Float}

    def __init__(self, table):
        self.side = max(1, min(CELLS_PER_SIDE, int(math.sqrt(MAX_CELLS / max(1, table.count)))))
        self.count = max(1, table.count)
        planar = np.zeros(self.count, np.uint32)
        for emitter, first, side in table.groups:
            flags = emitter.flags()
            if mi.has_flag(flags, mi.EmitterFlags.Infinite) or mi.has_flag(flags, mi.EmitterFlags.DeltaDirection):
                planar[first:first + side * side] = 1
        self.planar = mi.UInt32(planar)
        self.key = None  # the shapes and primitive counts the cells were filled for (see begin)
        self.versions = None  # the geometry the tables were copied from (see _version)
        self.shapes = []  # the shapes of that scene, held so that their registry ids stay theirs
        self.cells = self.cells_eye = self.write = self.write_eye = None
        self.prims = self.kind = self.first = self.triangles = self.spheres = self.frame = None

    def clear(self) -> None:
        """Forget every occluder (the next :meth:`begin` starts with empty cells)."""
        self.key = None

    def begin(self, scene: mi.Scene) -> None:
        """Before a trace: the cells the last trace wrote become the ones read, and the ones it read
        the ones written; all cleared when the scene's shapes or their primitive counts changed; the
        geometry copied again when some shape's changed."""
        shapes = list(scene.shapes())
        key = tuple((id(s), _prims(s) if _cacheable(s) else 0) for s in shapes)
        if key != self.key:
            self.key, self.shapes, self.versions = key, shapes, None
            size = self.count * self.side * self.side
            self.write, self.write_eye, self.cells, self.cells_eye = (dr.opaque(mi.UInt64, 0, size) for _ in range(4))
        versions = [_version(s) if _cacheable(s) else None for s in shapes]
        if versions != self.versions:
            self.versions = versions
            self._copy_geometry(shapes)
        sphere = scene.bbox().bounding_sphere()
        self.frame = mi.Float([*sphere.center, max(float(sphere.radius), 1e-6)])
        self.cells, self.cells_eye, self.write, self.write_eye = self.write, self.write_eye, self.cells, self.cells_eye
        dr.eval(self.cells, self.cells_eye)  # (the last trace's scatters)

    def _copy_geometry(self, shapes: list) -> None:
        """The per-shape tables and the triangles of every cacheable mesh, from the shapes as they are now."""
        ids = np.array([registry_id(s) for s in shapes], np.uint32)
        size = int(ids.max(initial=0)) + 1
        prims, kind, first = (np.zeros(size, np.uint32) for _ in range(3))
        spheres = np.zeros(4 * size, np.float32)
        triangles, start = [mi.Float(np.zeros(9, np.float32))], 1  # (triangle 0: a placeholder, never tried)
        for shape, i in zip(shapes, ids, strict=True):
            if not _cacheable(shape):
                continue
            prims[i] = _prims(shape)
            if shape.is_mesh():
                kind[i], first[i] = 1, start
                triangles.append(_triangles(shape))
                start += shape.face_count()
            else:
                box = shape.bbox()
                kind[i] = 2
                spheres[4 * i:4 * i + 4] = [*box.center(), 0.5 * (box.max.x - box.min.x)]
        self.prims, self.kind, self.first = mi.UInt32(prims), mi.UInt32(kind), mi.UInt32(first)
        self.triangles, self.spheres = dr.concat(triangles), mi.Float(spheres)
        dr.eval(self.triangles)

    def cell(self, si: mi.SurfaceInteraction3f, ds: mi.DirectionSample3f, k: mi.UInt32, active: mi.Bool) -> mi.UInt32:
        """The cell of entry ``k`` that the shadow ray from ``si`` to ``ds.p`` falls in."""
        n = self.side
        # A light at a position: the direction from it to the point, on an octahedral map.
        w = si.p - ds.p
        w /= dr.maximum(dr.abs(w.x) + dr.abs(w.y) + dr.abs(w.z), 1e-30)
        fold = w.z < 0
        a = dr.select(fold, (1.0 - dr.abs(w.y)) * dr.sign(w.x), w.x)
        b = dr.select(fold, (1.0 - dr.abs(w.x)) * dr.sign(w.y), w.y)
        # No position (directional, environment): the point across the scene's bounding sphere, seen along ds.d.
        planar = dr.gather(mi.UInt32, self.planar, k, active) != 0
        centre = mi.Point3f(*(dr.gather(mi.Float, self.frame, mi.UInt32(i)) for i in range(3)))
        radius = dr.gather(mi.Float, self.frame, mi.UInt32(3))
        axes = mi.Frame3f(ds.d)
        q = (si.p - centre) / radius
        a = dr.select(planar, dr.dot(q, axes.s), a)
        b = dr.select(planar, dr.dot(q, axes.t), b)
        ia = dr.clip(mi.Int32(dr.floor((a * 0.5 + 0.5) * n)), 0, n - 1)
        ib = dr.clip(mi.Int32(dr.floor((b * 0.5 + 0.5) * n)), 0, n - 1)
        return (k * n + mi.UInt32(ib)) * n + mi.UInt32(ia)

    def blocked(self, tracer, si: mi.SurfaceInteraction3f, ds: mi.DirectionSample3f, ray: mi.Ray3f,
                k: mi.UInt32, active: mi.Bool, eye: bool = False) -> mi.Bool:
        """Whether the shadow segment ``ray`` (from ``si`` to ``ds.p``, table entry ``k``; ``eye``: at the
        eye rays' hits) is blocked: the ``ray_test`` answer of ``tracer`` (the scene, or what answers its ray
        queries: :meth:`.lobes.SceneLobes.intersector`), found through the cell's occluder first."""
        cached, found = self.test(tracer, si, ds, ray, k, active, eye)
        return cached | found

    def test(self, tracer, si: mi.SurfaceInteraction3f, ds: mi.DirectionSample3f, ray: mi.Ray3f,
             k: mi.UInt32, active: mi.Bool, eye: bool = False) -> tuple[mi.Bool, mi.Bool]:
        """:meth:`blocked` in its two parts: the rays the cached occluder blocks, and those the scene
        found blocked among the rest (the bench counts the first)."""
        index = self.cell(si, ds, k, active)
        own, other = (self.cells_eye, self.cells) if eye else (self.cells, self.cells_eye)
        entry = dr.gather(mi.UInt64, own, index, active)
        entry = dr.select(entry != 0, entry, dr.gather(mi.UInt64, other, index, active & (entry == 0)))
        rid, prim = mi.UInt32(entry >> 32), mi.UInt32(entry & 0xFFFFFFFF)
        known = active & (rid != 0) & (rid < dr.width(self.prims))
        tried = known & (prim < dr.gather(mi.UInt32, self.prims, rid, known))
        kind = dr.gather(mi.UInt32, self.kind, rid, tried)
        mesh, ball = tried & (kind == 1), tried & (kind == 2)
        t = dr.gather(mi.UInt32, self.first, rid, mesh) + prim
        p0, e1, e2 = (dr.gather(mi.Point3f, self.triangles, 3 * t + j, mesh) for j in range(3))
        sphere = dr.gather(mi.Vector4f, self.spheres, rid, ball)
        cached = (_triangle_blocks(p0, e1, e2, ray, mesh)
                  | _sphere_blocks(mi.Point3f(sphere.x, sphere.y, sphere.z), sphere.w, ray, ball))
        rest = active & ~cached
        found = rest & tracer.ray_test(ray, rest)
        # The occluder of the rays the scene found blocked, for the next trace: the closest hit is asked
        # only of them (measured: asked of every ray instead of the any-hit test, it cost 14x ray_test on
        # the classic scene, where fetching the shape and primitive dominates).
        pi = tracer.ray_intersect_preliminary(ray, False, found)
        hit = dr.reinterpret_array(mi.UInt32, pi.shape)
        keep = found & pi.is_valid() & (dr.reinterpret_array(mi.UInt32, pi.instance) == 0)
        keep &= hit < dr.width(self.prims)
        keep &= dr.gather(mi.UInt32, self.prims, hit, keep) != 0
        # Every blocked ray writes its occluder, the cached ones too: the cells written are the next
        # trace's, so an occluder not written again would be lost to it.
        word = dr.select(cached, entry, (mi.UInt64(hit) << 32) | mi.UInt64(pi.prim_index))
        dr.scatter(self.write_eye if eye else self.write, word, index, keep | cached)
        return cached, found
