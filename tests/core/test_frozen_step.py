"""The per-depth step replayed from its recording (dr.freeze) against the step traced anew, and the
shadow rays that test before they follow segments against the loop that follows every one."""

from __future__ import annotations

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

from whitted_plugin.bench.common import classic_scene
from whitted_plugin.integrators import lights

AOVS = "depth,normal,albedo,rays,shape_index"


def render_both(scene: mi.Scene) -> tuple[np.ndarray, np.ndarray]:
    """The scene rendered with the frozen step and with the plain one (same seed)."""
    wavefront = scene.integrator().wavefront
    out = []
    for frozen in (True, False):
        wavefront.freeze = frozen
        out.append(np.array(mi.render(scene, seed=3)))
    wavefront.freeze = True
    return out[0], out[1]


def test_the_frozen_step_renders_bit_identical_images_at_every_width_it_replays():
    # Recorded on the first frame's widths, replayed at other sizes (each depth's queue differs too),
    # with the other scene alive (a virtual call traces the BSDFs of both).
    scenes = [classic_scene((res, res), aovs=AOVS) for res in (12, 20)]
    for scene, res in zip(scenes, (12, 20), strict=True):
        frozen, plain = render_both(scene)
        assert frozen.shape == (res, res, 3 + 9)  # RGB and the AOVs
        assert not scene.integrator().wavefront._unfrozen  # recorded, not traced anew after a failed recording
        assert np.array_equal(frozen, plain)


def test_the_frozen_step_follows_parameter_updates_of_python_and_mitsuba_objects():
    scene = classic_scene((16, 16))
    params = mi.traverse(scene)
    names = list(params.keys())
    before, _ = render_both(scene)
    for key, value in (("reflectivity", mi.Color3f(0.2, 0.5, 0.1)),  # a constant of the Python BSDF
                       ("color0.value", mi.Color3f(0.1, 0.9, 0.1)),  # a texture it holds
                       ("intensity", mi.Color3f(30.0, 10.0, 10.0))):  # a Mitsuba emitter
        params[next(k for k in names if key in k)] = value
        params.update()
        frozen, plain = render_both(scene)
        assert not np.array_equal(plain, before)
        assert np.array_equal(frozen, plain)
        before = plain


def _every_segment(self, scene, lobes, ray, ds, active):
    """The reference: every shadow ray follows its segments with ray_intersect from the first one on."""
    T, rays, segment = mi.Color3f(1.0), mi.UInt32(0), mi.UInt32(0)

    def body(ray, T, rays, segment, active):
        si = scene.ray_intersect(ray, mi.RayFlags.All, False, active)
        rays += dr.select(active, 1, 0)
        hit = active & si.is_valid()
        bsdf = si.bsdf(ray)
        t = dr.zeros(mi.Color3f, dr.width(hit))
        for lobe in lobes.lobes(si, bsdf, mi.TransportMode.Importance, lights.TRANSMISSION, hit):
            t += dr.select(lobe.valid, lobe.weight, 0.0)
        t += bsdf.eval_null_transmission(si, hit)
        T = dr.select(hit, T * t, T)
        segment += 1
        active = hit & (dr.max(T) > 0)
        T = dr.select(active & (segment >= self.max_segments), 0.0, T)
        active &= segment < self.max_segments
        return dr.select(active, si.spawn_ray_to(ds.p), ray), T, rays, segment, active

    _, T, rays, _, _ = dr.while_loop((ray, T, rays, segment, mi.Bool(active)), lambda *s: s[-1], body)
    return dr.select(active, T, 0.0), rays


def test_shadows_tested_first_equal_every_segment_followed_with_their_ray_counts(monkeypatch):
    scene = classic_scene((24, 24), aovs="rays")  # transmissive shadows through the glass sphere
    scene.integrator().wavefront.freeze = False
    tested_first = np.array(mi.render(scene, seed=1))
    monkeypatch.setattr(lights.Lighting, "_transmittance", _every_segment)
    followed = np.array(mi.render(scene, seed=1))
    assert followed[..., :3].max() > 0
    assert np.array_equal(tested_first, followed)  # colour and the rays channel


def test_adaptive_is_deterministic_and_deeper_splits_need_more_contrast():
    scene = classic_scene((24, 24), aa="adaptive")  # the default threshold (0.25, 0.2, 0.4) and max level 3
    first = np.array(mi.render(scene, seed=2))
    refined = list(scene.integrator().stats.refined)
    assert np.array_equal(np.array(mi.render(scene, seed=2)), first)
    # Contrast (max - min) / (max + min) of non-negative values is at most 1, and the threshold at
    # level 2 is 3^2 = 9 times the default's: nothing is split there, while levels 0 and 1 split edges.
    assert refined[0] > 0 and refined[1] > 0 and refined[2] == 0


def test_the_frozen_step_keeps_each_glossy_depth_apart():
    # Physical shading: the eye rays' and the first bounce's hits spawn glossy rays (glossy_depth 2),
    # deeper ones do not; each phase is a recording of its own, replayed where it belongs (the
    # second depth's recording replayed at the third would spawn glossy rays there).
    T = mi.ScalarTransform4f
    scene = mi.load_dict({
        "type": "scene", "integrator": {"type": "whitted", "max_depth": 5, "glossy_depth": 2, "aovs": "rays"},
        "sensor": {"type": "perspective", "film": {"type": "hdrfilm", "width": 24, "height": 24,
                                                    "rfilter": {"type": "box"}}},
        "glass": {"type": "sphere", "center": [0, 0, 4], "bsdf": {"type": "dielectric"}},
        "ball": {"type": "sphere", "center": [1.2, 0, 5], "bsdf": {"type": "roughconductor", "alpha": 0.2}},
        "wall": {"type": "rectangle", "to_world": T().translate([0, 0, 8]).rotate([0, 1, 0], 180).scale(5),
                 "bsdf": {"type": "whitted_bsdf", "diffuse_reflectance": {"type": "checkerboard"},
                          "transmittance": 0.3}},
        "light": {"type": "point", "position": [0, 3, 0], "intensity": 10.0},
        "area": {"type": "rectangle", "to_world": T().translate([0, 3, 4]).rotate([1, 0, 0], 90),
                 "emitter": {"type": "area", "radiance": 2.0}},
        "sky": {"type": "constant", "radiance": 0.3},
    })
    wavefront = scene.integrator().wavefront
    out = []
    for frozen in (True, False):
        wavefront.freeze = frozen
        out.append(np.array(mi.render(scene, seed=5, spp=2)))
    assert out[0][..., :3].max() > 0
    assert np.array_equal(out[0], out[1])


def moving_scene(schedule: str) -> mi.Scene:
    """A cube (its vertices) and a glass sphere (its transform) moving during the shutter, 4 time strata.
    A box filter: a splatting filter's atomic adds make the image vary in the last bits from run to run."""
    from whitted_plugin.integrators.motion import Motion, Track, attach

    T = mi.ScalarTransform4f
    scene = mi.load_dict({
        "type": "scene", "integrator": {"type": "whitted", "time_samples": 4, "schedule": schedule, "aovs": AOVS},
        "sensor": {"type": "perspective", "film": {"type": "hdrfilm", "width": 24, "height": 16,
                                                    "rfilter": {"type": "box"}},
                   "to_world": T().look_at([0, 0, 6], [0, 0, 0], [0, 1, 0])},
        "cube": {"type": "cube", "to_world": T().translate([0, -1, 0]).scale(0.6)},
        "ball": {"type": "sphere", "radius": 0.5,
                 "bsdf": {"type": "whitted_bsdf", "reflectivity": 0.2, "transmittance": 0.7, "eta": 1.5}},
        "wall": {"type": "rectangle", "to_world": T().translate([0, 0, -2]).scale(5)},
        "light": {"type": "point", "position": [1.0, 2.0, 5.0], "intensity": 40.0},
    })
    v0 = np.array(mi.traverse(scene)["cube.vertex_positions"]).reshape(-1, 3)
    ball = [np.array(T().translate([x, 0.5, 0]).matrix) for x in (-1.0, 1.2)]
    attach(scene, Motion([Track("cube.vertex_positions", [0, 1], [v0, v0 + np.array([2.0, 0.0, 0.0])]),
                          Track("ball.to_world", [0, 1], ball)]))
    return scene


@pytest.mark.parametrize("schedule", ["wavefront", "loop"])
def test_moving_frames_replay_the_recorded_step_bit_identical_to_the_plain_step(schedule):
    """Time strata move the scene between the frame's batches (params.update() per stratum); each replays
    the recorded kernels against its own state. The vertices come from NumPy arrays: mapped as they are,
    a recording baked their address into the shapes' call data and its replays read the previous
    stratum's vertices (foreign_memory.owned copies them into Dr.Jit's memory)."""
    scene = moving_scene(schedule)
    wavefront = scene.integrator().wavefront
    dr.set_flag(dr.JitFlag.KernelHistory, True)  # (on from the start: the flags key the recordings)
    try:
        for _ in range(2):  # the first records; the second records again what its literals made opaque
            mi.render(scene, seed=3)
        dr.kernel_history()
        frozen = np.array(mi.render(scene, seed=3))
        modes = [e["recording_mode"] for e in dr.kernel_history() if e["type"] == dr.KernelType.JIT]
    finally:
        dr.set_flag(dr.JitFlag.KernelHistory, False)
    wavefront.freeze = False
    plain = np.array(mi.render(scene, seed=3))
    assert modes.count(dr.KernelRecordingMode.Replayed) >= 4 and dr.KernelRecordingMode.Recorded not in modes
    assert plain[..., :3].max() > 0
    assert np.array_equal(frozen, plain)


def test_a_recording_replays_mesh_vertices_set_through_owned_as_the_traced_call_computes_them():
    """foreign_memory.owned: vertices updated between replays of a recorded ray query (dr.freeze) give the hit
    points the same query traced anew gives. (Set as NumPy-mapped arrays instead, Dr.Jit 1.5 bakes the
    recording's address into the shapes' call data: docs/architecture.md has the reproducer.)"""
    from whitted_plugin.integrators.foreign_memory import owned

    scene = mi.load_dict({"type": "scene", "cube": {"type": "cube"}})
    params = mi.traverse(scene)
    v0 = np.array(params["cube.vertex_positions"]).reshape(-1, 3)
    ray = mi.Ray3f(mi.Point3f(dr.linspace(mi.Float, -3, 3, 64), 0.1, 6), mi.Vector3f(0, 0, -1))

    def hit_x(scene, ray):
        return scene.ray_intersect(ray).p.x

    frozen = dr.freeze(hit_x)
    for k in range(4):
        params["cube.vertex_positions"] = owned(mi.Float((v0 + np.array([0.5 * k, 0, 0])).astype(np.float32).ravel()))
        params.update()
        assert np.array_equal(np.array(frozen(scene, ray)), np.array(hit_x(scene, ray)))
    assert frozen.n_recordings <= 2


@pytest.mark.parametrize("schedule", ["loop", "wavefront"])
def test_mesh_vertices_set_from_numpy_before_each_frame_render_as_a_freshly_loaded_scene(schedule):
    """A user's ``params[...] = mi.Float(numpy_array)`` maps the NumPy memory, whose address a recording
    bakes in: replays showed another frame's vertices (0.03 off in 2 of 6 frames, silently). The
    recordings are keyed by such buffers' addresses (foreign_memory.ForeignKey). Reference: the same
    vertices given to a scene loaded anew, from a Python list (memory Dr.Jit allocates)."""

    def cube_scene() -> mi.Scene:
        return mi.load_dict({
            "type": "scene", "integrator": {"type": "whitted", "schedule": schedule},
            "sensor": {"type": "perspective",
                       "to_world": mi.ScalarTransform4f().look_at([0, 1, -5], [0, 0, 0], [0, 1, 0]),
                       "film": {"type": "hdrfilm", "width": 24, "height": 24, "rfilter": {"type": "box"}}},
            "cube": {"type": "cube", "to_world": mi.ScalarTransform4f().scale(0.7)},
            "floor": {"type": "rectangle",
                      "to_world": mi.ScalarTransform4f().translate([0, -0.7, 0]).rotate([1, 0, 0], -90).scale(4)},
            "light": {"type": "point", "position": [1, 3, -2], "intensity": 20.0}})

    scene = cube_scene()
    params = mi.traverse(scene)
    v0 = np.array(params["cube.vertex_positions"]).reshape(-1, 3)
    for k in range(6):
        v = (v0 + np.array([0.3 * (k % 3), 0, 0])).astype(np.float32).ravel()
        params["cube.vertex_positions"] = mi.Float(v)
        params.update()
        image = np.array(mi.render(scene, spp=1, seed=0))
        fresh = cube_scene()
        fresh_params = mi.traverse(fresh)
        fresh_params["cube.vertex_positions"] = mi.Float(v.tolist())
        fresh_params.update()
        assert np.array_equal(image, np.array(mi.render(fresh, spp=1, seed=0))), k


def test_a_textured_area_light_is_recorded_and_replays_as_the_plain_step():
    """Mitsuba's bitmap builds its texel distribution on its first sample_position: built inside the
    recording from texels it did not take as inputs, the recording failed and every depth was traced
    anew. The wavefront has the emitters build it first (wavefront._build_sampling_tables)."""
    from pathlib import Path

    from whitted_plugin.scene_io import LoadOptions, load_scene

    lights = Path(__file__).parents[1] / "data" / "usd-corpus" / "hdmitsuba" / "test_assets" / "lights"
    path = lights / "textured_light.usda"
    scene = load_scene(path, LoadOptions(resolution=(16, 12)))
    frozen, plain = render_both(scene)
    assert not scene.integrator().wavefront._unfrozen  # recorded, not traced anew after a failed recording
    assert frozen[..., :3].max() > 0
    assert np.array_equal(frozen, plain)


def test_a_constant_with_derivatives_enabled_is_an_input_of_the_recording():
    """whitted_bsdf gives the recording only what its kernels read: textures, and the constants that
    an optimisation tracks (used as variables in the primal too); an untracked constant is baked."""
    scene = classic_scene((12, 12))
    params = mi.traverse(scene)
    glass = next(k for k, v in params.items() if k.endswith(".transmittance") and np.array(v).max() > 0)
    key = glass.replace(".transmittance", ".eta")  # the glass sphere's
    opt = mi.ad.Adam(lr=0.01)
    opt[key] = params[key]
    params.update(opt)
    frozen, plain = render_both(scene)
    assert not scene.integrator().wavefront._unfrozen  # recorded with the tracked eta as an input
    assert np.array_equal(frozen, plain)
    opt[key] = mi.Float(1.7)  # an optimisation step: the replay reads the new value
    params.update(opt)
    frozen_after, plain_after = render_both(scene)
    assert not np.array_equal(plain_after, plain)
    assert np.array_equal(frozen_after, plain_after)
