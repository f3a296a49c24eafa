"""Triangle meshes made in code for the triangle-count scaling (item 4), and their scene.

The scene is the classic one's layout (checkerboard floor, sky, one point light, classic shading)
with its glass sphere replaced by a glass UV sphere of N triangles, written to a PLY file and
loaded as Mitsuba's ``ply`` shape, so Embree builds its BVH over all N triangles.
"""

from __future__ import annotations

import math
from pathlib import Path

import mitsuba as mi
import numpy as np


def uv_sphere(triangles: int, center=(0.55, 0.95, 0.6), radius: float = 0.95):
    """A UV sphere of about ``triangles`` triangles (exactly 4 k^2): pole fans and quad rings,
    outward winding and smooth normals. Returns (positions (V, 3), faces (F, 3), normals (V, 3))."""
    k = max(2, round(math.sqrt(triangles / 4)))
    rings, seg = k, 2 * k  # rings - 1 vertex rings between the poles, seg vertices each
    theta = np.arange(1, rings) * (math.pi / rings)
    phi = np.arange(seg) * (2 * math.pi / seg)
    st, ct = np.sin(theta)[:, None], np.cos(theta)[:, None]
    ring = np.stack([st * np.cos(phi), np.broadcast_to(ct, (rings - 1, seg)), st * np.sin(phi)], -1).reshape(-1, 3)
    normals = np.concatenate([[[0, 1, 0]], ring, [[0, -1, 0]]]).astype(np.float64)
    south = len(normals) - 1
    j = np.arange(seg)
    jn = (j + 1) % seg
    top = np.stack([np.zeros(seg, int), 1 + jn, 1 + j], -1)
    r = np.arange(rings - 2)[:, None]
    a, b = 1 + r * seg + j, 1 + r * seg + jn
    c, d = a + seg, b + seg
    quads = np.concatenate([np.stack([a, b, d], -1).reshape(-1, 3), np.stack([a, d, c], -1).reshape(-1, 3)])
    last = 1 + (rings - 2) * seg
    bottom = np.stack([np.full(seg, south), last + j, last + jn], -1)
    faces = np.concatenate([top, quads, bottom])
    positions = normals * radius + np.asarray(center, float)
    # Orient every face outwards (the dielectric needs consistent geometric normals).
    p0, p1, p2 = (positions[faces[:, i]] for i in range(3))
    outward = np.einsum("ij,ij->i", np.cross(p1 - p0, p2 - p0), p0 + p1 + p2 - 3 * np.asarray(center)) > 0
    faces[~outward] = faces[~outward][:, [0, 2, 1]]
    return positions.astype(np.float32), faces.astype(np.uint32), normals.astype(np.float32)


def write_ply(path: Path, positions: np.ndarray, faces: np.ndarray, normals: np.ndarray) -> None:
    """Write the mesh as a binary PLY through Mitsuba's own writer."""
    mesh = mi.Mesh("bench_sphere", len(positions), len(faces), has_vertex_normals=True)
    params = mi.traverse(mesh)
    params["vertex_positions"] = mi.Float(positions.ravel())
    params["vertex_normals"] = mi.Float(normals.ravel())
    params["faces"] = mi.UInt32(faces.ravel())
    params.update()
    mesh.write_ply(str(path))


def mesh_scene(ply: Path, resolution: int, spp: int) -> dict:
    """The classic layout with the glass sphere replaced by the mesh in ``ply``."""
    checker = {"type": "checkerboard", "color0": {"type": "rgb", "value": [0.85, 0.08, 0.05]},
               "color1": {"type": "rgb", "value": [0.95, 0.85, 0.1]},
               "to_uv": mi.ScalarTransform4f().scale([10, 10, 1])}
    return {
        "type": "scene",
        "integrator": {"type": "whitted", "max_depth": 8, "shading": "classic", "ambient": [0.12, 0.12, 0.14],
                       "shadows": "transmissive"},
        "sensor": {"type": "perspective", "fov": 38,
                   "to_world": mi.ScalarTransform4f().look_at(origin=[0, 1.7, -5.5], target=[-0.25, 0.95, 2],
                                                              up=[0, 1, 0]),
                   "sampler": {"type": "independent", "sample_count": spp},
                   "film": {"type": "hdrfilm", "width": resolution, "height": resolution, "rfilter": {"type": "box"}}},
        "sky": {"type": "constant", "radiance": {"type": "rgb", "value": [0.25, 0.45, 0.95]}},
        "lamp": {"type": "point", "position": [3, 7, -3], "intensity": {"type": "rgb", "value": [75, 75, 75]}},
        "floor": {"type": "rectangle",
                  "to_world": mi.ScalarTransform4f().translate([0, 0, 3]).rotate([1, 0, 0], -90).scale(5),
                  "bsdf": {"type": "whitted_bsdf", "diffuse_reflectance": checker,
                           "specular_reflectance": {"type": "rgb", "value": [0, 0, 0]}}},
        "ball": {"type": "ply", "filename": str(ply),
                 "bsdf": {"type": "whitted_bsdf", "diffuse_reflectance": {"type": "rgb", "value": [0, 0, 0]},
                          "specular_reflectance": {"type": "rgb", "value": [0.9, 0.9, 0.9]}, "exponent": 300.0,
                          "reflectivity": {"type": "rgb", "value": [1, 1, 1]},
                          "transmittance": {"type": "rgb", "value": [0.95, 0.95, 0.95]}, "eta": 1.5,
                          "fresnel": True}},
    }
