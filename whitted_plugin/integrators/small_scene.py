"""Small scenes intersected in the kernel: every ray tests every primitive, without Embree.

Whitted's pictures are a few spheres over a floor of two triangles. On the CPU such a scene spends
most of its ray casting on Embree's per-packet overhead and on its callbacks into Mitsuba's sphere
shape (measured on the classic scene, 512 x 512 camera rays: Embree's ``ray_intersect_preliminary``
9 ms, the same nearest hits tested here 1.5 ms; a frame spent a third of its time in Embree). Below
:data:`MAX_PRIMITIVES` primitives a bounding-volume hierarchy has nothing to cull, so the tree's
rays test them all, in the kernel that shades them:

* spheres through the shape's own ``ray_intersect_preliminary`` and ``ray_test`` (Mitsuba's code,
  reading the sphere's centre and radius as the scene holds them);
* triangles by the Moller-Trumbore test, on corner and edge vectors evaluated once per trace
  (:meth:`SmallScene.prepare`: one scalar per kernel input; gathered per lane inside the kernel
  they cost 7x the test). A barycentric tolerance of :data:`EDGE_TOLERANCE` keeps the shared edge
  of two triangles watertight (Embree's test is; the plain Moller-Trumbore test in float32 is not).

The hit found is a ``PreliminaryIntersection3f`` like Embree's (``t`` and barycentrics detached; the
shape's ``compute_surface_interaction`` differentiates the hit point itself), so the rest of the
integrator cannot tell the two apart beyond float rounding. Only scenes whose shapes are all
spheres and meshes outside instances qualify, and only on the LLVM backend (on CUDA, OptiX
intersects spheres in hardware-accelerated traversal; not measured here). Everything else, and
Mitsuba's own integrators, use the scene's acceleration structure as before.
"""

from __future__ import annotations

from typing import ClassVar

import drjit as dr
import mitsuba as mi

MAX_PRIMITIVES = 12  # spheres plus triangles; beyond this Embree is faster (docs/architecture.md)
EDGE_TOLERANCE = 1e-6  # barycentric slack at triangle edges (a crack-free seam between triangles)


class SmallScene:
    """The nearest-hit, any-hit and full intersection queries of a small scene, with the methods
    (and arguments) of ``mi.Scene``'s, so that a call site can take either.

    ``spheres``: the scene's sphere shapes; ``meshes``: its meshes; :meth:`prepare` must run before
    each trace (outside any symbolic loop or recording), since it evaluates the triangles' corners
    from the meshes' current vertex buffers."""

    DRJIT_STRUCT: ClassVar[dict] = {"corners": list}  # what a recording of the queries takes as inputs (nothing else)

    def __init__(self, spheres: list, meshes: list):
        self.spheres = spheres
        self.meshes = meshes
        self.faces: list = []  # (mesh, face index) per triangle: made by prepare()
        self.corners: list = []  # (p0, e1, e2) per triangle, width-1 arrays: made by prepare()

    @property
    def primitives(self) -> int:
        return len(self.spheres) + sum(m.face_count() for m in self.meshes)

    def prepare(self) -> None:
        """Evaluate every triangle's first corner and edges (width-1 arrays, detached) from the
        meshes' vertex and face buffers as they are now."""
        faces, corners = [], []
        for mesh in self.meshes:
            index = mesh.faces_buffer()
            verts = dr.detach(mesh.vertex_positions_buffer())
            for f in range(mesh.face_count()):
                p = [dr.gather(mi.Point3f, verts, dr.gather(mi.UInt32, index, 3 * f + k)) for k in range(3)]
                faces.append((mesh, f))
                corners.append((p[0], p[1] - p[0], p[2] - p[0]))
        dr.eval(corners)
        self.faces, self.corners = faces, corners

    def ray_intersect_preliminary(self, ray: mi.Ray3f, coherent=False, active=True) -> mi.PreliminaryIntersection3f:
        """The nearest hit along ``ray`` (``coherent`` is ignored), as Embree reports it (from the ray
        detached: no derivative graph is built for what is detached anyway)."""
        ray = dr.detach(ray)
        n = dr.width(ray)
        pi = dr.zeros(mi.PreliminaryIntersection3f, n)
        pi.t = dr.full(mi.Float, dr.inf, n)
        active = mi.Bool(active)
        for sphere in self.spheres:
            hit = sphere.ray_intersect_preliminary(ray, 0, active)
            closer = active & hit.is_valid() & (dr.detach(hit.t) < pi.t)
            pi.t = dr.select(closer, dr.detach(hit.t), pi.t)
            pi.prim_uv = dr.select(closer, dr.detach(hit.prim_uv), pi.prim_uv)
            pi.prim_index = dr.select(closer, 0, pi.prim_index)
            pi.shape = dr.select(closer, mi.ShapePtr(sphere), pi.shape)
        for (mesh, face), (p0, e1, e2) in zip(self.faces, self.corners, strict=True):
            hit, t, u, v = _triangle(p0, e1, e2, ray, active)
            closer = hit & (t < pi.t)
            pi.t = dr.select(closer, t, pi.t)
            pi.prim_uv = dr.select(closer, mi.Point2f(u, v), pi.prim_uv)
            pi.prim_index = dr.select(closer, face, pi.prim_index)
            pi.shape = dr.select(closer, mi.ShapePtr(mesh), pi.shape)
        pi.valid = active & dr.isfinite(pi.t)
        return pi

    def ray_intersect(self, ray: mi.Ray3f, ray_flags=mi.RayFlags.All, coherent=False,
                      active=True) -> mi.SurfaceInteraction3f:
        """The nearest hit's surface interaction (as ``mi.Scene.ray_intersect``)."""
        pi = self.ray_intersect_preliminary(ray, coherent, active)
        return pi.compute_surface_interaction(ray, ray_flags, active)

    def ray_test(self, ray: mi.Ray3f, active=True) -> mi.Bool:
        """Whether anything lies along ``ray`` within ``ray.maxt`` (as ``mi.Scene.ray_test``)."""
        ray = dr.detach(ray)
        active = mi.Bool(active)
        blocked = mi.Bool(False)
        for sphere in self.spheres:
            blocked |= sphere.ray_test(ray, active & ~blocked)
        for p0, e1, e2 in self.corners:
            blocked |= _triangle(p0, e1, e2, ray, active)[0]
        return active & blocked


def _triangle(p0, e1, e2, ray: mi.Ray3f, active) -> tuple:
    """Moller-Trumbore: (hit, t, u, v) of ``ray`` against the triangle ``p0 + u e1 + v e2``."""
    pv = dr.cross(ray.d, e2)
    inv = dr.rcp(dr.dot(e1, pv))
    tv = ray.o - p0
    u = dr.dot(tv, pv) * inv
    qv = dr.cross(tv, e1)
    v = dr.dot(ray.d, qv) * inv
    t = dr.dot(e2, qv) * inv
    eps = EDGE_TOLERANCE
    hit = active & (u >= -eps) & (v >= -eps) & (u + v <= 1.0 + eps) & (t >= 0.0) & (t <= ray.maxt) & dr.isfinite(inv)
    return hit, t, u, v


def build(scene: mi.Scene) -> SmallScene | None:
    """The scene's :class:`SmallScene`, or None where Embree should intersect it: on another backend
    than LLVM, with a shape that is neither a sphere nor a mesh (an instance, a disk, a curve), or
    with more than :data:`MAX_PRIMITIVES` primitives."""
    if dr.backend_v(mi.Float) != dr.JitBackend.LLVM:
        return None
    spheres, meshes = [], []
    for shape in scene.shapes():
        if shape.is_mesh():
            meshes.append(shape)
        elif shape.class_name() == "Sphere":
            spheres.append(shape)
        else:
            return None
    small = SmallScene(spheres, meshes)
    if not small.primitives or small.primitives > MAX_PRIMITIVES:
        return None
    return small
