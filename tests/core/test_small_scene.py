"""The small-scene tracer (:mod:`whitted_plugin.integrators.small_scene`): its hits are Embree's,
the seam of two triangles has no crack, it serves only the scenes it can, and a frame follows
geometry moved between renders as a freshly loaded scene renders it through Embree."""

from __future__ import annotations

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

from whitted_plugin.bench.common import classic_scene
from whitted_plugin.integrators import small_scene


def random_rays(scene: mi.Scene, n: int, seed: int, segment: bool) -> mi.Ray3f:
    """``n`` rays from random points of the scene's bounding box, in random directions; ``segment``:
    shadow-style rays (an unnormalised direction spanning a segment, ``maxt`` just under 1)."""
    rng = np.random.default_rng(seed)
    box = scene.bbox()
    lo, hi = np.array(box.min), np.array(box.max)
    o = rng.uniform(lo, hi, (n, 3))
    if segment:
        d, maxt = rng.uniform(lo, hi, (n, 3)) - o, np.full(n, 1.0 - 1e-4)
    else:
        d = rng.normal(size=(n, 3))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        maxt = np.where(rng.uniform(size=n) < 0.5, np.inf, rng.uniform(0.1, 8.0, n))
    return mi.Ray3f(mi.Point3f(*o.T.astype(np.float32)), mi.Vector3f(*d.T.astype(np.float32)),
                    mi.Float(maxt.astype(np.float32)))


@pytest.mark.parametrize("segment", [False, True])
def test_nearest_and_any_hits_are_embrees_on_random_rays(segment):
    scene = classic_scene((8, 8))
    tracer = small_scene.build(scene)
    assert tracer is not None and tracer.primitives == 4  # two spheres, the floor's two triangles
    tracer.prepare()
    rays = random_rays(scene, 20000, 3, segment)
    ref, pi = scene.ray_intersect_preliminary(rays), tracer.ray_intersect_preliminary(rays)
    valid_ref, valid = np.array(ref.is_valid()), np.array(pi.is_valid())
    both = valid_ref & valid
    assert valid_ref.sum() > 4000
    assert (valid_ref != valid).sum() <= 2  # grazing rays may round either way
    t_ref, t = np.array(ref.t)[both], np.array(pi.t)[both]
    assert np.all(np.abs(t - t_ref) <= 1e-4 * np.maximum(t_ref, 1.0))
    same_shape = np.array(dr.reinterpret_array(mi.UInt32, ref.shape) == dr.reinterpret_array(mi.UInt32, pi.shape))
    assert np.all(same_shape[both])
    assert np.array_equal(np.array(ref.prim_index)[both], np.array(pi.prim_index)[both])
    assert (np.array(scene.ray_test(rays)) != np.array(tracer.ray_test(rays))).sum() <= 2
    si_ref, si = scene.ray_intersect(rays), tracer.ray_intersect(rays)
    assert np.allclose(np.array(si.n)[:, both], np.array(si_ref.n)[:, both], atol=1e-5)
    assert np.allclose(np.array(si.uv)[:, both], np.array(si_ref.uv)[:, both], atol=1e-3)


def test_rays_through_the_shared_edge_of_two_triangles_all_hit():
    scene = mi.load_dict({"type": "scene", "floor": {"type": "rectangle"}})
    tracer = small_scene.build(scene)
    tracer.prepare()
    # The edge the rectangle's two triangles share, hit at random points from random points above it
    # (without the tolerance, 9 % of these rays fell through the seam).
    mesh = scene.shapes()[0]
    faces = np.array(mesh.faces_buffer()).reshape(-1, 3)
    a, b = (np.array(mesh.vertex_positions_buffer()).reshape(-1, 3)[i] for i in sorted(set(faces[0]) & set(faces[1])))
    rng = np.random.default_rng(5)
    n = 50000
    target = a + rng.uniform(0.001, 0.999, (n, 1)) * (b - a)
    origin = target + rng.uniform(-2, 2, (n, 3)) * [1, 1, 0] + [0, 0, 1.5]
    d = target - origin
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    rays = mi.Ray3f(mi.Point3f(*origin.T.astype(np.float32)), mi.Vector3f(*d.T.astype(np.float32)))
    assert dr.all(tracer.ray_intersect_preliminary(rays).is_valid())
    assert dr.all(tracer.ray_test(rays))


def test_only_scenes_of_few_spheres_and_triangles_are_traced_without_embree():
    def scene(**shapes):
        return mi.load_dict({"type": "scene", **shapes})

    assert small_scene.build(scene(a={"type": "sphere"}, b={"type": "rectangle"})) is not None
    assert small_scene.build(scene(a={"type": "sphere"}, b={"type": "disk"})) is None
    assert small_scene.build(scene(a={"type": "sphere"}, b={"type": "cube"})) is None  # 1 + 12 primitives
    assert small_scene.build(scene(**{f"s{k}": {"type": "sphere", "center": [3 * k, 0, 0]}
                                      for k in range(small_scene.MAX_PRIMITIVES + 1)})) is None
    group = scene(g={"type": "shapegroup", "s": {"type": "sphere"}},
                  i={"type": "instance", "shape": {"type": "ref", "id": "g"}})
    assert small_scene.build(group) is None
    classic = classic_scene((8, 8))
    assert classic.integrator().scene_lobes(classic).tracer is not None


def moved_scene(dy: float, dx: float, small: bool) -> mi.Scene:
    """A floor (two triangles), a mirror and a glass sphere under a point light (32 x 32), its floor
    raised by ``dy`` and its mirror moved by ``dx`` through ``mi.traverse`` after a first render."""
    def bsdf(**kw):
        return {"type": "whitted_bsdf", **{k: {"type": "rgb", "value": v} if isinstance(v, list) else v
                                           for k, v in kw.items()}}
    scene = mi.load_dict({
        "type": "scene",
        "integrator": {"type": "whitted", "shading": "classic", "max_depth": 5, "shadows": "transmissive"},
        "sensor": {"type": "perspective", "fov": 45,
                   "to_world": mi.ScalarTransform4f().look_at(origin=[0, 2, -5], target=[0, 0.6, 1], up=[0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": 32, "height": 32, "rfilter": {"type": "box"}}},
        "light": {"type": "point", "position": [2, 6, -2], "intensity": 40},
        "floor": {"type": "rectangle",
                  "to_world": mi.ScalarTransform4f().translate([0, 0, 1]).rotate([1, 0, 0], -90).scale(4),
                  "bsdf": bsdf(diffuse_reflectance=[0.8, 0.3, 0.1])},
        "mirror": {"type": "sphere", "center": [-0.8, 0.9, 1.5], "radius": 0.9,
                   "bsdf": bsdf(diffuse_reflectance=[0.05, 0.05, 0.05], reflectivity=[0.8, 0.8, 0.8])},
        "glass": {"type": "sphere", "center": [0.7, 0.6, 0.2], "radius": 0.6,
                  "bsdf": bsdf(diffuse_reflectance=[0, 0, 0], transmittance=[0.9, 0.9, 0.9], eta=1.5, fresnel=True)},
    })
    scene.integrator().small_scene = small
    mi.render(scene, spp=2, seed=1)
    params = mi.traverse(scene)
    params["floor.to_world"] = mi.Transform4f().translate([0, dy, 0]) @ params["floor.to_world"]
    params["mirror.to_world"] = mi.Transform4f().translate([dx, 0, 0]) @ params["mirror.to_world"]
    params.update()
    return scene


def test_a_frame_follows_the_floor_and_a_sphere_moved_between_renders_as_embree_sees_them():
    small, embree = moved_scene(0.3, 0.4, True), moved_scene(0.3, 0.4, False)
    assert small.integrator().scene_lobes(small).tracer is not None
    assert embree.integrator().scene_lobes(embree).tracer is None
    a, b = np.array(mi.render(small, spp=2, seed=1)), np.array(mi.render(embree, spp=2, seed=1))
    still = np.array(mi.render(moved_scene(0.0, 0.0, True), spp=2, seed=1))
    assert np.abs(a - still).max() > 0.1  # the scene did move
    assert (np.abs(a - b).max(axis=2) > 1e-3).sum() <= 1
    assert np.abs(a - b).mean() < 1e-4
