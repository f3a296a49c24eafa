"""Instances flattened into world space: how the builder represents instancers that Mitsuba's
``instance`` shapes cannot carry.

Every Mitsuba ``instance`` is a target of the symbolic call that computes a surface interaction, so
the kernel, its compile time and its run time grow with the number of instances (measured on the
2-core machine, 640x480, 1 spp, a cube prototype: 200 instances 14.6 s, 800 instances 60 s for the
first frame), while the same triangles in one mesh render in a fraction of a second and Embree's BVH
keeps their cost logarithmic. Analytic spheres as separate shapes are cheap up to a few thousand
(one code path for all of them) and grow linearly beyond (7,000: 1.4 s, 30,000: 8.5 s a frame).

Merged meshes cost Embree build time per triangle instead (about 1 to 3 us here): 4 copies of a
160,000-triangle prototype took 8.5 s merged and 1.9 s as instances. So a prototype (a
:class:`~.specs.ShapeGroupSpec`) with ``k`` instances becomes, by :func:`plan`:

* ``"flatten"`` when it is small (at most :data:`SMALL_PROTOTYPE` triangles, or all copies at most
  :data:`SMALL_TOTAL`) and its copies fit :data:`MERGED_TRIANGLES`: every mesh of the prototype is
  transformed by all ``k`` matrices at once (numpy) into one world-space mesh with the prototype
  mesh's material; every analytic sphere becomes ``k`` world spheres while the scene has had at
  most :data:`ANALYTIC_SPHERES` of them and every copy's transform is a similarity, else one merged
  tessellated sphere mesh (:func:`sphere_segments`: as fine as :data:`SPHERE_TRIANGLES` allows);
* ``"instances"`` (Mitsuba ``shapegroup`` and ``instance``) otherwise: few copies of a big
  prototype, or copies too many to hold in memory.

Nothing here needs Mitsuba or pxr: the functions take and return numpy arrays.
"""

from __future__ import annotations

import math

import numpy as np

from .specs import MeshSpec, ShapeGroupSpec, SphereSpec

MERGED_TRIANGLES = 8_000_000  # at most this many triangles of one prototype's flattened copies
SMALL_PROTOTYPE = 4_096  # triangles: a prototype this small is flattened at any count (within the above)
SMALL_TOTAL = 500_000  # triangles: copies this few are flattened whatever the prototype's size
ANALYTIC_SPHERES = 10_000  # world spheres a scene may get from instances; beyond: tessellated and merged
SPHERE_TRIANGLES = 2_000_000  # what the tessellated copies of one sphere aim at
MIN_SEGMENTS, MAX_SEGMENTS = 8, 48  # tessellated spheres: segments around (48: geometry.SEGMENTS)


def sphere_triangles(segments: int) -> int:
    """Triangles of :func:`sphere_mesh` with ``segments`` around the axis."""
    return 2 * segments * (segments // 2 - 1)


def sphere_segments(copies: int) -> int:
    """The finest tessellation (even segments, at most :data:`MAX_SEGMENTS`) whose ``copies`` fit
    :data:`SPHERE_TRIANGLES`, but never coarser than :data:`MIN_SEGMENTS`."""
    n = MAX_SEGMENTS
    while n > MIN_SEGMENTS and copies * sphere_triangles(n) > SPHERE_TRIANGLES:
        n -= 2
    return n


def plan(group: ShapeGroupSpec, copies: int) -> str:
    """``"flatten"`` or ``"instances"`` for ``copies`` instances of ``group`` (see the module).

    Spheres count as tessellated at :func:`sphere_segments` (the analytic ones cost less)."""
    per_copy = sum(s.triangles if isinstance(s, MeshSpec) else sphere_triangles(sphere_segments(copies))
                   for s in group.shapes)
    total = copies * per_copy
    small = per_copy <= SMALL_PROTOTYPE or total <= SMALL_TOTAL
    return "flatten" if copies <= 1 or (small and total <= MERGED_TRIANGLES) else "instances"


def cofactors(linear: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Determinants (k,) and cofactor matrices (k, 3, 3) of ``linear`` (k, 3, 3): the cofactor matrix
    is det times the inverse transpose, so it maps normals (numpy's batched ``det`` and ``inv`` are
    twenty times slower on many small matrices)."""
    r0, r1, r2 = linear[:, 0], linear[:, 1], linear[:, 2]
    cof = np.stack([np.cross(r1, r2), np.cross(r2, r0), np.cross(r0, r1)], axis=1)
    return np.einsum("ki,ki->k", r0, cof[:, 0]), cof


def similarity(linear: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per matrix of ``linear`` (k, 3, 3): the uniform scale (cube root of |det|) and whether the
    matrix is that scale times a rotation or reflection (as :func:`.stage.uniform_scale`)."""
    scale = np.abs(cofactors(linear)[0]) ** (1.0 / 3.0)
    ok = (scale > 0) & np.isfinite(scale)
    q = linear / np.where(ok, scale, 1.0)[:, None, None]
    gram = np.einsum("kji,kjl->kil", q, q, optimize=True)
    ok &= np.all(np.abs(gram - np.eye(3)) <= 1e-4 + 1e-5, axis=(1, 2))
    return scale, ok


def mesh_copies(mesh: MeshSpec, matrices: np.ndarray) -> dict[str, np.ndarray | None]:
    """The arrays of one mesh holding ``mesh`` transformed by each of ``matrices`` (k, 4, 4).

    Positions by the matrices, normals by their inverse transposes (renormalised), texture
    coordinates and colours repeated; a mirroring matrix reverses its copy's winding.
    """
    k, v = len(matrices), len(mesh.positions)
    linear, offset = matrices[:, :3, :3], matrices[:, :3, 3]
    positions = np.einsum("kij,vj->kvi", linear, mesh.positions.astype(np.float64), optimize=True)
    positions += offset[:, None, :]
    faces = mesh.faces.astype(np.int64)[None] + (np.arange(k, dtype=np.int64) * v)[:, None, None]
    det, cof = cofactors(linear)
    mirrored = det < 0
    faces[mirrored] = faces[mirrored][:, :, [0, 2, 1]]
    normals = None
    if mesh.normals is not None:  # the inverse transpose is cof / det: keep the sign of det
        normals = np.einsum("kij,vj->kvi", cof * np.sign(det)[:, None, None], mesh.normals.astype(np.float64),
                            optimize=True)
        length = np.linalg.norm(normals, axis=2, keepdims=True)
        normals = (normals / np.where(length > 0, length, 1.0)).reshape(-1, 3)

    def repeated(a):
        return None if a is None else np.broadcast_to(a[None], (k, *a.shape)).reshape(-1, a.shape[1])

    return {"positions": positions.reshape(-1, 3), "faces": faces.reshape(-1, 3), "normals": normals,
            "texcoords": repeated(mesh.texcoords), "colors": repeated(mesh.colors)}


def sphere_mesh(center, radius: float, segments: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A UV sphere (positions, faces, normals) with ``segments`` around Z and ``segments / 2`` bands,
    counter-clockwise seen from outside."""
    n, rings = segments, segments // 2
    theta = np.linspace(0.0, math.pi, rings + 1)[1:-1]  # polar angles of the inner rings
    phi = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
    ring = np.stack([np.outer(np.sin(theta), np.cos(phi)), np.outer(np.sin(theta), np.sin(phi)),
                     np.repeat(np.cos(theta)[:, None], n, axis=1)], axis=2).reshape(-1, 3)
    unit = np.concatenate([[[0.0, 0.0, 1.0]], ring, [[0.0, 0.0, -1.0]]])
    j = np.arange(n)
    jn = (j + 1) % n
    top = np.stack([np.zeros(n, np.int64), 1 + j, 1 + jn], axis=1)
    bands = []
    for i in range(rings - 2):
        a, b = 1 + i * n, 1 + (i + 1) * n
        bands += [np.stack([a + j, b + j, b + jn], axis=1), np.stack([a + j, b + jn, a + jn], axis=1)]
    last, south = 1 + (rings - 2) * n, len(unit) - 1
    bottom = np.stack([last + j, np.full(n, south), last + jn], axis=1)
    faces = np.concatenate([top, *bands, bottom])
    return np.asarray(center, np.float64) + radius * unit, faces, unit


def sphere_copies(sphere: SphereSpec, matrices: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World centres (k, 3) and radii (k,) of ``sphere`` under each matrix, and which matrices are
    similarities (only those keep an analytic sphere)."""
    scale, ok = similarity(matrices[:, :3, :3])
    centers = np.einsum("kij,j->ki", matrices[:, :3, :3], np.asarray(sphere.center, np.float64)) + matrices[:, :3, 3]
    return centers, abs(sphere.radius) * scale, ok
