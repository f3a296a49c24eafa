"""The depth-first tree loop (schedule ``loop``) against the breadth-first wavefront: the same image bit
for bit and the same ray counts, and the wavefront taken where the loop cannot trace the trees."""

from __future__ import annotations

import logging

import mitsuba as mi
import numpy as np

from whitted_plugin.bench.common import ROOT, classic_scene
from whitted_plugin.integrators.tree_loop import TreeLoop
from whitted_plugin.scene_io import LoadOptions, load_scene


def both(scene: mi.Scene, seed: int = 2) -> tuple[np.ndarray, np.ndarray, int, int]:
    """The scene rendered by each schedule (same seed): the images and the rays each cast."""
    integrator = scene.integrator()
    out = []
    for schedule in ("wavefront", "loop"):
        integrator.tree.schedule = schedule
        image = np.array(mi.render(scene, seed=seed))
        out.append((image, integrator.stats.rays))
    integrator.tree.schedule = "auto"
    (wavefront, rays_w), (loop, rays_l) = out
    return wavefront, loop, rays_w, rays_l


def takes_the_loop(scene: mi.Scene) -> bool:
    integrator = scene.integrator()
    ray = mi.Ray3f(mi.Point3f(0.0), mi.Vector3f(0, 0, 1))
    return isinstance(integrator.tree.tracer(integrator.light_table(scene), integrator.scene_lobes(scene), ray),
                      TreeLoop)


def assert_same(scene: mi.Scene) -> None:
    assert takes_the_loop(scene)
    wavefront, loop, rays_w, rays_l = both(scene)
    assert rays_l == rays_w > 0
    assert np.array_equal(loop, wavefront)  # bit-identical (NaN-free images)


def usd_scene(name: str, res: int, **integrator) -> mi.Scene:
    return load_scene(ROOT / "usd_scenes" / name, LoadOptions(resolution=(res, res), integrator=integrator))


def test_the_loop_renders_the_classic_scene_and_its_aovs_bit_identical_to_the_wavefront():
    assert_same(classic_scene((24, 24), aovs="depth,normal,rays,shape_index"))


def test_the_loop_renders_glass_with_total_internal_reflection_bit_identical():
    assert_same(usd_scene("refraction_tir.usda", 24, shadows="transmissive"))


def veiled_scene(integrator: dict, res: int = 20, extra: dict | None = None) -> mi.Scene:
    """A floor, a glass and a rough metal sphere behind a half-opaque mask over a mirror (a cut-out:
    the null lobe's pass-through children), lit by a point light and a rectangular area light."""
    look = mi.ScalarTransform4f().look_at(origin=[0, 1.5, -4.5], target=[0, 0.7, 0], up=[0, 1, 0])
    return mi.load_dict({
        "type": "scene", "integrator": {"type": "whitted", **integrator},
        "sensor": {"type": "perspective", "fov": 45, "to_world": look,
                   "film": {"type": "hdrfilm", "width": res, "height": res, "rfilter": {"type": "box"}}},
        "floor": {"type": "rectangle", "to_world": mi.ScalarTransform4f().rotate([1, 0, 0], -90).scale(4),
                  "bsdf": {"type": "diffuse", "reflectance": {"type": "checkerboard"}}},
        "glass": {"type": "sphere", "center": [-0.7, 0.8, -0.3], "radius": 0.8, "bsdf": {"type": "dielectric"}},
        "rough": {"type": "sphere", "center": [0.9, 0.9, 1.0], "radius": 0.9,
                  "bsdf": {"type": "roughconductor", "alpha": 0.2}},
        "veil": {"type": "rectangle", "to_world": mi.ScalarTransform4f().translate([0.6, 0.9, -2.0]).scale(0.6),
                 "bsdf": {"type": "mask", "opacity": 0.5, "material": {"type": "conductor"}}},
        "point": {"type": "point", "position": [1.5, 4.0, -2.0], "intensity": 25.0},
        "lamp": {"type": "rectangle", "emitter": {"type": "area", "radiance": 4.0},
                 "to_world": mi.ScalarTransform4f().translate([-1.0, 3.0, 0.0]).rotate([1, 0, 0], 90)},
        **(extra or {}),
    })


def test_the_loop_renders_cut_outs_area_lights_hidden_shapes_and_glossy_rays_bit_identical():
    # Reflection rays do not see the glass (each ray carries its kind on the loop's stack); the rough
    # sphere spawns glossy rays at depths 0 and 1, so the walk begins with depth 1's step.
    scene = veiled_scene({"glossy_depth": 2, "glossy_samples": 4, "area_samples": 4, "max_depth": 6,
                          "hide_reflection": "glass"})
    assert scene.integrator().tree.root_depth() == 1
    assert_same(scene)


def test_the_wavefront_traces_what_the_loop_cannot_and_the_loop_schedule_says_so_once(caplog):
    for integrator, reason in (({"max_depth": -1}, "a stack of"), ({"max_depth": 1}, "no depth past")):
        assert not takes_the_loop(veiled_scene({"glossy_depth": 0, **integrator}, res=4)), reason
    scene = veiled_scene({"glossy_depth": 0, "area_samples": 1, "schedule": "loop", "holdout": "glass"}, res=6)
    with caplog.at_level(logging.INFO, logger="whitted_plugin"):
        first = np.array(mi.render(scene, seed=1))
        mi.render(scene, seed=1)
    said = [r.getMessage() for r in caplog.records if "falls back to the wavefront" in r.getMessage()]
    assert len(said) == 1 and "holdouts" in said[0]
    assert not takes_the_loop(scene)
    scene.integrator().tree.schedule = "wavefront"
    assert np.array_equal(first, np.array(mi.render(scene, seed=1)))


def test_rough_surfaces_without_delta_lobes_fit_their_glossy_rays_on_the_stack():
    # No mirror, glass or cut-out: every pending child is a glossy ray of the walk's first step.
    rough = {"glass": {"type": "sphere", "center": [-0.7, 0.8, -0.3], "radius": 0.8,
                       "bsdf": {"type": "roughdielectric", "alpha": 0.3}},
             "veil": {"type": "sphere", "radius": 0.01, "bsdf": {"type": "diffuse"}}}
    scene = veiled_scene({"glossy_depth": 2, "glossy_samples": 4, "area_samples": 1, "max_depth": 5}, res=12,
                         extra=rough)
    integrator = scene.integrator()
    assert integrator.tree.capacity(integrator.scene_lobes(scene)) >= integrator.wavefront.lighting.glossy.count - 1
    assert_same(scene)
