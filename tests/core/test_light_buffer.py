"""The light buffer (:mod:`whitted_plugin.integrators.light_buffer`, ``WhittedIntegrator.light_buffer``):
images and ray counts bit-identical with and without it, over repeated frames (the cells filled),
adaptive levels and an occluder that moved away between frames."""

from __future__ import annotations

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

from whitted_plugin.bench.common import classic_scene
from whitted_plugin.bench.light_buffer import buffered
from whitted_plugin.integrators.shape_ids import registry_id


def frames(scene: mi.Scene, count: int = 2) -> list[tuple[np.ndarray, int]]:
    """``count`` successive renders of the same view (seed 0): images and rays cast."""
    out = []
    for _ in range(count):
        out.append((np.array(mi.render(scene, seed=0)), scene.integrator().stats.rays))
    return out


def assert_same(off: mi.Scene, on: mi.Scene, count: int = 2) -> None:
    for (a, rays_a), (b, rays_b) in zip(frames(off, count), frames(on, count), strict=True):
        assert rays_a == rays_b > 0
        assert np.array_equal(a, b)  # bit-identical, the rays AOV included


def occluder_scene(light_buffer: bool, y: float = 1.0) -> mi.Scene:
    """A floor under a mesh box (12 triangles) at height ``y`` and a diffuse sphere, one point light."""
    return buffered(mi.load_dict({
        "type": "scene",
        "integrator": {"type": "whitted", "shading": "classic", "aovs": "rays", "max_depth": 3},
        "sensor": {"type": "perspective", "fov": 50,
                   "to_world": mi.ScalarTransform4f().look_at(origin=[0, 4, -6], target=[0, 0, 0], up=[0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": 24, "height": 24, "rfilter": {"type": "box"}}},
        "light": {"type": "point", "position": [0.5, 6, 0.3], "intensity": 40},
        "floor": {"type": "rectangle", "to_world": mi.ScalarTransform4f().rotate([1, 0, 0], -90).scale(4),
                  "bsdf": {"type": "whitted_bsdf", "diffuse_reflectance": {"type": "rgb", "value": [0.8, 0.7, 0.5]}}},
        "box": {"type": "cube", "to_world": mi.ScalarTransform4f().translate([0, y, 0]).scale(0.6),
                "bsdf": {"type": "whitted_bsdf", "reflectivity": 0.3}},
        "ball": {"type": "sphere", "center": [1.6, 0.8, 0.5], "radius": 0.5, "bsdf": {"type": "whitted_bsdf"}},
    }), light_buffer)


@pytest.mark.parametrize("schedule", ["loop", "wavefront"])
def test_classic_scene_is_bit_identical_with_the_buffer_over_repeated_frames(schedule):
    kw = {"shadows": "opaque", "aovs": "rays", "schedule": schedule}
    assert_same(classic_scene((32, 32), **kw), buffered(classic_scene((32, 32), **kw)))


def test_mesh_occluder_is_bit_identical_with_the_buffer_and_its_cells_hold_the_mesh():
    on = occluder_scene(True)
    assert_same(occluder_scene(False), on)
    buffer = on.integrator().light_table(on).buffer
    cells = np.concatenate([np.array(getattr(buffer, name), dtype=np.uint64)
                            for name in ("cells", "cells_eye", "write", "write_eye")])
    box = next(s for s in on.shapes() if s.is_mesh())
    assert np.any((cells >> np.uint64(32)) == registry_id(box))  # the box's triangles were cached


def test_adaptive_levels_are_bit_identical_with_the_buffer():
    kw = {"shadows": "opaque", "aa": "adaptive", "aa_max_level": 2}
    assert_same(classic_scene((20, 20), **kw), buffered(classic_scene((20, 20), **kw)), count=1)


def test_a_stale_entry_never_shadows_after_its_occluder_moved_away():
    on = occluder_scene(True)
    frames(on, 2)  # the cells now hold the box's triangles
    params = mi.traverse(on)
    key = "box.vertex_positions"
    p = dr.unravel(mi.Point3f, params[key])
    params[key] = dr.ravel(mi.Point3f(p.x + 3.0, p.y + 2.0, p.z))  # same triangles, elsewhere
    params.update()
    moved, rays = frames(on, 1)[0]
    assert on.integrator().light_table(on).buffer.key is not None  # same shapes and counts: cells kept
    fresh = occluder_scene(False)
    params = mi.traverse(fresh)
    params[key] = dr.ravel(mi.Point3f(p.x + 3.0, p.y + 2.0, p.z))
    params.update()
    expected, rays_expected = frames(fresh, 1)[0]
    assert rays == rays_expected
    assert np.array_equal(moved, expected)
