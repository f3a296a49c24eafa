"""Derivatives of ``whitted`` through ``mi.render(scene, params)``: against central finite differences
on the same deterministic samples (the tree has no randomness of its own, so a finite difference
of two renders with the gradient's seed is its exact counterpart, up to float32 round-off and the
visibility changes the replay does not differentiate), against Mitsuba's ``prb`` and
``direct_projective`` on a diffuse box, and forward mode against reverse mode.

The scenes keep shadow edges and silhouettes fixed under the parameter moved (the light sits behind
the spheres, with nothing behind them to receive their shadows), so the finite differences see no
visibility change. Each case states its relative error in the assertion's tolerance.
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

T = mi.ScalarTransform4f
RES = (32, 24)
SEED = 3  # the gradient phase's seed; the finite differences render with it


def whitted_bsdf(**params) -> dict:
    return {"type": "whitted_bsdf", **params}


def scene(objects: dict, integrator: dict | None = None, spp: int = 1) -> mi.Scene:
    """Camera looking at the origin from the front; ``objects`` added as given."""
    return mi.load_dict({
        "type": "scene",
        "integrator": integrator or {"type": "whitted", "max_depth": 6},
        "sensor": {"type": "perspective", "fov": 40, "to_world": T().look_at([0, 0.5, -4], [0, 0, 0], [0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": RES[0], "height": RES[1], "pixel_format": "rgb",
                            "rfilter": {"type": "box"}},
                   "sampler": {"type": "independent", "sample_count": spp}},
        **objects})


# A back wall lit by a point light between it and the spheres: the spheres' shadows fall towards the
# camera, onto nothing, so moving the light, the index or the colours moves no visible edge.
WALL = {"type": "rectangle", "to_world": T().translate([0, 0, 2.5]).rotate([0, 1, 0], 180).scale(4),
        "bsdf": whitted_bsdf(diffuse_reflectance=[0.7, 0.5, 0.3])}
LIGHT = {"type": "point", "position": [0.4, 1.2, 1.6], "intensity": {"type": "rgb", "value": [6.0, 5.0, 4.0]}}
GLASS = {"type": "sphere", "center": [-0.5, 0, 0], "radius": 0.7,
         "bsdf": whitted_bsdf(diffuse_reflectance=0.0, specular_reflectance=0.0, reflectivity=1.0,
                              transmittance=[0.9, 0.8, 0.7], eta=1.4, fresnel=True)}
MIRROR = {"type": "sphere", "center": [0.9, -0.2, 0.3], "radius": 0.5,
          "bsdf": whitted_bsdf(diffuse_reflectance=[0.2, 0.3, 0.2], reflectivity=[0.7, 0.6, 0.5])}


def weights() -> mi.TensorXf:
    """Fixed random pixel weights: the loss is sum(image * W), so every pixel's derivative counts."""
    rng = np.random.default_rng(0)
    return mi.TensorXf(rng.uniform(0.0, 1.0, (RES[1], RES[0], 3)).astype(np.float32))


def loss(image, W):
    return dr.sum(image * W, axis=None)


def gradient(sc: mi.Scene, key: str, W, spp: int = 1):
    """Reverse mode: d loss / d params[key], through mi.render and dr.backward."""
    params = mi.traverse(sc)
    # A variable of its own: some plugins (an envmap's ``data``) hand out a new array at each lookup.
    x = type(params[key])(params[key])
    dr.enable_grad(x)
    params[key] = x
    params.update()
    image = mi.render(sc, params, seed=SEED + 1, seed_grad=SEED, spp=spp)
    dr.backward(loss(image, W))
    g = dr.grad(x)
    params[key] = dr.detach(x)
    params.update()
    return g


def inner(a, b) -> float:
    if isinstance(a, mi.TensorXf):
        return float(dr.sum(a * b, axis=None).array[0])
    return float(np.sum(np.array(a * b)))


def central_difference(sc: mi.Scene, key: str, v, W, h: float, spp: int = 1, seed: int = SEED) -> float:
    """(loss(x + h v) - loss(x - h v)) / 2h on the gradient's samples (those of ``seed``)."""
    params = mi.traverse(sc)
    x0 = type(params[key])(params[key])

    def f(x):
        params[key] = x
        params.update()
        with dr.suspend_grad():
            image = mi.render(sc, seed=seed, spp=spp)
        return float(np.sum(np.array(image, np.float64) * np.array(W, np.float64)))  # float64: no round-off

    fd = (f(x0 + h * v) - f(x0 - h * v)) / (2 * h)
    params[key] = x0
    params.update()
    return fd


def check(sc, key, v, h, rtol):
    W = weights()
    analytic = inner(gradient(sc, key, W), v)
    fd = central_difference(sc, key, v, W, h)
    assert abs(fd) > 1e-3, "the case must have a derivative to compare"
    assert analytic == pytest.approx(fd, rel=rtol), (analytic, fd)


DIRECTION = mi.Color3f(0.3, -0.5, 0.8)

# The glass sphere's shadow on a floor, seen through shadows that pass transmissive surfaces (the shadow
# ray's loop runs in every replay); the floor's edges and the shadow's stay put under the glass's colour.
SHADOWED = {"floor": {"type": "rectangle", "to_world": T().translate([0, -0.7, 0]).rotate([1, 0, 0], -90).scale(3),
                      "bsdf": whitted_bsdf(diffuse_reflectance=[0.6, 0.5, 0.4])},
            "glass": GLASS, "light": {**LIGHT, "position": [-0.2, 2.5, 0.2]}}
TRANSMISSIVE = {"type": "whitted", "max_depth": 6, "shadows": "transmissive"}


def test_glass_sphere_eta_matches_finite_differences():
    # The index moves the refracted rays (their hits, lighting and subtrees): measured rel. error 4e-4.
    check(scene({"wall": WALL, "glass": GLASS, "light": LIGHT}), "glass.bsdf.eta", mi.Float(1.0), 1e-3, 5e-3)


def test_glass_sphere_colour_matches_finite_differences():
    check(scene({"wall": WALL, "glass": GLASS, "light": LIGHT}), "glass.bsdf.transmittance", DIRECTION, 1e-2, 2e-3)


def test_mirror_reflectivity_matches_finite_differences():
    check(scene({"wall": WALL, "glass": GLASS, "mirror": MIRROR, "light": LIGHT}), "mirror.bsdf.reflectivity",
          DIRECTION, 1e-2, 1e-3)


def test_point_light_position_and_intensity_match_finite_differences():
    sc = scene({"wall": WALL, "mirror": MIRROR, "light": LIGHT})
    check(sc, "light.position", mi.Point3f(0.3, -0.5, 0.8), 1e-3, 5e-3)
    check(sc, "light.intensity.value", DIRECTION, 0.1, 2e-3)


def test_textured_floor_texels_match_finite_differences():
    texels = np.random.default_rng(1).uniform(0.2, 0.8, (4, 4, 3)).astype(np.float32)
    floor = {"type": "rectangle", "to_world": T().translate([0, -0.7, 0]).rotate([1, 0, 0], -90).scale(3),
             "bsdf": whitted_bsdf(diffuse_reflectance={"type": "bitmap", "bitmap": mi.Bitmap(texels), "raw": True})}
    v = mi.TensorXf(np.random.default_rng(2).normal(size=(4, 4, 3)).astype(np.float32))
    # Seen directly and through the glass sphere (derivatives past depth 0).
    check(scene({"floor": floor, "glass": GLASS, "light": {**LIGHT, "position": [0.4, 2.0, -1.5]}}),
          "floor.bsdf.diffuse_reflectance.data", v, 0.05, 2e-3)


def test_mesh_vertex_positions_in_the_shading_match_finite_differences(tmp_path):
    # The back wall as a triangle mesh whose vertices move in depth: the plane tilts (its normal and the
    # lighting turn) and the hit points slide along the rays, seen directly and in the mirror. Its edges
    # stay outside the frame. Measured rel. error 2e-5.
    (tmp_path / "wall.obj").write_text("v -4 -4 2.5\nv 4 -4 2.5\nv 4 4 2.5\nv -4 4 2.5\nf 1 3 2\nf 1 4 3\n")
    wall = {"type": "obj", "filename": str(tmp_path / "wall.obj"), "face_normals": True, "bsdf": WALL["bsdf"]}
    v = mi.Float(np.array([[0, 0, 0.3], [0.1, 0, -0.2], [0, 0.2, 0.4], [-0.1, 0, 0.1]], np.float32).ravel())
    check(scene({"wall": wall, "mirror": MIRROR, "light": LIGHT}), "wall.vertex_positions", v, 1e-2, 2e-3)


def test_mitsuba_bsdfs_area_light_and_environment_texels_match_finite_differences():
    # Mitsuba's own BSDFs (a dielectric, a conductor, a diffuse floor) and emitters: an area light's
    # radiance (stratified shadow samples) and an environment map's texels, seen directly and through the
    # glass and the mirror (the texels also shape the map's sampling table, so its shadow samples are
    # left out: no surface here is lit by the map). Measured rel. errors 1e-5, 5e-6, 5e-8, 5e-6, 2e-6.
    glass = {**GLASS, "bsdf": {"type": "dielectric", "int_ior": 1.4,
                               "specular_transmittance": {"type": "rgb", "value": [0.9, 0.8, 0.7]}}}
    mirror = {**MIRROR, "bsdf": {"type": "conductor", "material": "none",
                                 "specular_reflectance": {"type": "rgb", "value": [0.7, 0.6, 0.5]}}}
    floor = {"type": "rectangle", "to_world": T().translate([0, -0.7, 0]).rotate([1, 0, 0], -90).scale(8),
             "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.5, 0.4, 0.3]}}}
    area = {"type": "rectangle", "to_world": T().translate([0, 2.5, 0.5]).rotate([1, 0, 0], 90).scale(0.5),
            "emitter": {"type": "area", "radiance": {"type": "rgb", "value": [4.0, 3.0, 2.0]}}}
    lit = scene({"glass": glass, "mirror": mirror, "floor": floor, "area": area},
                {"type": "whitted", "max_depth": 6, "area_samples": 4})
    steps = {"glass.bsdf.specular_transmittance.value": 1e-2, "mirror.bsdf.specular_reflectance.value": 1e-2,
             "floor.bsdf.reflectance.value": 1e-2, "area.emitter.radiance.value": 0.1}
    W = weights()
    params = mi.traverse(lit)
    for key in steps:  # one backward for all four
        dr.enable_grad(params[key])
    params.update()
    dr.backward(loss(mi.render(lit, params, seed=SEED + 1, seed_grad=SEED), W))
    analytic = {key: inner(dr.grad(params[key]), DIRECTION) for key in steps}
    for key in steps:
        dr.disable_grad(params[key])
    params.update()
    for key, h in steps.items():
        fd = central_difference(lit, key, DIRECTION, W, h)
        assert abs(fd) > 1e-3
        assert analytic[key] == pytest.approx(fd, rel=1e-3), (key, analytic[key], fd)
    texels = np.random.default_rng(4).uniform(0.2, 1.0, (8, 16, 3)).astype(np.float32)
    seen = scene({"env": {"type": "envmap", "bitmap": mi.Bitmap(texels)}, "glass": glass, "mirror": mirror})
    v = mi.TensorXf(np.random.default_rng(5).normal(size=dr.shape(mi.traverse(seen)["env.data"])).astype(np.float32))
    check(seen, "env.data", v, 1e-2, 1e-3)


def test_forward_mode_equals_reverse_mode():
    # Dot-product test: <W, J v> from render_forward equals <J^T W, v> from render_backward (shadows through
    # transmissive surfaces: the replays' shadow loop, symbolic in reverse mode, evaluated in forward mode).
    sc = scene({"wall": WALL, "glass": GLASS, "mirror": MIRROR, "light": LIGHT}, TRANSMISSIVE)
    keys = ("glass.bsdf.eta", "mirror.bsdf.reflectivity", "light.position")
    tangents = {"glass.bsdf.eta": mi.Float(1.0), "mirror.bsdf.reflectivity": DIRECTION,
                "light.position": mi.Point3f(0.3, -0.5, 0.8)}
    W = weights()
    params = mi.traverse(sc)
    for k in keys:
        dr.enable_grad(params[k])
    params.update()
    sc.integrator().render_backward(sc, params, W, seed=SEED, spp=1)
    reverse = sum(inner(dr.grad(params[k]), tangents[k]) for k in keys)
    for k in keys:
        dr.set_grad(params[k], tangents[k])
    tangent_image = sc.integrator().render_forward(sc, params, seed=SEED, spp=1)
    forward = inner(tangent_image, W)
    assert forward == pytest.approx(reverse, rel=1e-5)


def test_diffuse_box_wall_matches_finite_differences_prb_and_direct_projective():
    # The issue's case: d mean(image) / d (red wall's reflectance) on Mitsuba's Cornell box, whose
    # only light is an area light (stratified shadow samples). Whitted is direct lighting here, as
    # prb and direct_projective are with max_depth 2. Measured: whitted [0.006847, 0.005209,
    # 0.002515], prb at 512 spp [0.006827, 0.005193, 0.002507] (0.3 %).
    box = mi.cornell_box()
    box["sensor"]["film"].update(width=24, height=24, rfilter={"type": "box"})
    box["integrator"] = {"type": "whitted", "max_depth": 2, "area_samples": 16, "aa": "grid"}
    key = "red.reflectance.value"
    sc = mi.load_dict(box)
    W = mi.TensorXf(np.full((24, 24, 3), 1.0 / (24 * 24 * 3), np.float32))  # the mean
    g = np.array(gradient(sc, key, W, spp=16)).ravel()
    fd = [central_difference(sc, key, mi.Color3f(*(float(x) for x in np.eye(3)[c])), W, 0.05, spp=16)
          for c in range(3)]
    np.testing.assert_allclose(g, fd, rtol=1e-3)
    for name in ("prb", "direct_projective"):
        ref = mi.load_dict({**box, "integrator": {"type": name, "max_depth": 2}})
        r = np.array(gradient(ref, key, W, spp=256)).ravel()
        np.testing.assert_allclose(g, r, rtol=0.015, err_msg=name)


def test_optimisation_steps_replay_recorded_kernels_with_exact_gradients():
    # Each depth's forward, sweep and adjoint steps are recorded once (dr.freeze, AD traversal included) and
    # replayed: after two Adam steps (a new colour, new seeds), a third step traces no per-depth kernel anew,
    # and its gradient matches central differences at the new value on the third step's samples.
    sc = scene(SHADOWED, TRANSMISSIVE)
    key = "glass.bsdf.transmittance"
    params = mi.traverse(sc)
    opt = mi.ad.Adam(lr=0.02)
    opt[key] = params[key]
    params.update(opt)
    W = weights()
    for step in range(3):
        dr.set_flag(dr.JitFlag.KernelHistory, True)
        dr.kernel_history()
        image = mi.render(sc, params, seed=2 * step + 10, seed_grad=2 * step + 11, spp=1)
        dr.backward(loss(image, W))
        g = mi.Color3f(dr.grad(opt[key]))
        dr.eval(g)
        modes = [e["recording_mode"] for e in dr.kernel_history() if e["type"] == dr.KernelType.JIT]
        dr.set_flag(dr.JitFlag.KernelHistory, False)
        if step < 2:
            opt.step()
            params.update(opt)
    assert dr.KernelRecordingMode.Recorded not in modes
    assert modes.count(dr.KernelRecordingMode.Replayed) >= 10  # 3 depths' steps at least, each a few kernels
    analytic = inner(g, DIRECTION)
    dr.disable_grad(params[key])
    params.update()
    fd = central_difference(sc, key, DIRECTION, W, 1e-2, seed=2 * 2 + 11)
    assert abs(fd) > 1e-3
    assert analytic == pytest.approx(fd, rel=2e-3), (analytic, fd)


def moving_glass() -> mi.Scene:
    """The glass sphere moving sideways during the shutter (3 time strata); its silhouette sweeps the
    frame but does not move with the parameters."""
    from whitted_plugin.integrators.motion import Motion, Track, attach

    def placed(x: float) -> np.ndarray:
        m = np.diag([0.7, 0.7, 0.7, 1.0])
        m[0, 3] = x
        return m

    sc = scene({"wall": WALL, "glass": GLASS, "light": LIGHT}, {"type": "whitted", "max_depth": 6, "time_samples": 3})
    attach(sc, Motion([Track("glass.to_world", [0, 1], [placed(-0.8), placed(-0.2)])]))
    return sc


def test_moving_glass_sphere_colour_and_eta_match_finite_differences_in_reverse_and_forward_mode():
    # Each time stratum's trees are replayed (reverse) or their tangents computed (forward) in that
    # stratum's scene state; the frame joins the strata by a gather (frame.FrameJob.trace). Reverse mode
    # per parameter against central differences, and forward mode along both together against the sum
    # of the differences and, as a dot-product test, against reverse mode.
    sc = moving_glass()
    W = weights()
    cases = {"glass.bsdf.transmittance": (DIRECTION, 1e-2, 2e-3), "glass.bsdf.eta": (mi.Float(1.0), 1e-3, 5e-3)}
    fd = {k: central_difference(sc, k, v, W, h) for k, (v, h, _) in cases.items()}
    params = mi.traverse(sc)
    for k in cases:
        dr.enable_grad(params[k])
    params.update()
    sc.integrator().render_backward(sc, params, W, seed=SEED, spp=1)
    reverse = {k: inner(dr.grad(params[k]), v) for k, (v, _, _) in cases.items()}
    for k, (v, _, _) in cases.items():
        dr.set_grad(params[k], v)
    forward = inner(sc.integrator().render_forward(sc, params, seed=SEED, spp=1), W)
    for k, (_, _, rtol) in cases.items():  # measured: 1.1e-5 and 6.3e-4
        assert abs(fd[k]) > 1e-3
        assert reverse[k] == pytest.approx(fd[k], rel=rtol), (k, reverse[k], fd[k])
    assert forward == pytest.approx(sum(reverse.values()), rel=1e-5)  # measured: 1.9e-7
    assert forward == pytest.approx(sum(fd.values()), rel=2e-3)  # measured: 3.9e-4


def test_the_reverse_sweep_reduces_parameter_adjoints_inside_its_kernels():
    # Dr.Jit's default on the LLVM backend replicates a small scatter-add target per thread and reduces it
    # afterwards (a memset, copies and a block reduction per parameter channel and depth: 192 block
    # reductions of one element in a classic-scene backward). The replay pre-sums per packet instead, for
    # whitted_bsdf's constants and a Mitsuba texture's alike, and leaves Dr.Jit's setting as it found it.
    checker = {"type": "checkerboard", "color0": {"type": "rgb", "value": [0.8, 0.2, 0.1]},
               "color1": {"type": "rgb", "value": [0.2, 0.3, 0.9]}}
    floor = {**SHADOWED["floor"], "bsdf": whitted_bsdf(diffuse_reflectance=checker)}
    sc = scene({**SHADOWED, "floor": floor}, TRANSMISSIVE)
    params = mi.traverse(sc)
    keys = ("glass.bsdf.transmittance", "glass.bsdf.eta", "floor.bsdf.diffuse_reflectance.color0.value")
    for key in keys:
        dr.enable_grad(params[key])
    params.update()
    integrator, threshold = sc.integrator(), dr.expand_threshold()
    grad_in = dr.full(mi.TensorXf, 1.0, (RES[1], RES[0], 3))
    for _ in range(3):  # (the third replays the recordings of the first two)
        dr.set_flag(dr.JitFlag.KernelHistory, True)
        dr.kernel_history()
        integrator.render_backward(sc, params, grad_in, seed=SEED)
        dr.eval([dr.grad(params[key]) for key in keys])
        launches = dr.kernel_history()
        dr.set_flag(dr.JitFlag.KernelHistory, False)
    assert all(np.all(np.array(dr.grad(params[key])) != 0) for key in keys)
    assert not [e for e in launches if e["type"] == dr.KernelType.BlockReduce and e["size"] <= 1]
    assert dr.expand_threshold() == threshold


def test_a_stored_preliminary_intersection_rebuilds_the_surfaces_and_their_ray_derivatives_bit_for_bit():
    # The primal sweep keeps each depth's preliminary intersection and the reverse step rebuilds the surfaces
    # from it instead of intersecting again: what Mitsuba's ray_intersect gives, values and derivatives with
    # respect to the ray (the hit point sliding along it), on a sphere, a rectangle, a mesh and misses.
    from whitted_plugin.integrators.adjoint import _prelim, _stored

    sc = mi.load_dict({"type": "scene",
                       "ball": {"type": "sphere", "center": [-0.8, 0.2, 0.5], "radius": 0.6},
                       "wall": {"type": "rectangle", "to_world": T().translate([0, 0, 2]).scale(2)},
                       "box": {"type": "cube", "to_world": T().translate([0.9, -0.3, 0.2]).rotate([1, 1, 0], 30)
                               .scale(0.4)}})
    u, v = dr.meshgrid(dr.linspace(mi.Float, -1.2, 1.2, 24), dr.linspace(mi.Float, -1.2, 1.2, 24))

    def surfaces(rebuilt: bool):
        o, d = mi.Point3f(0.1, 0.05, -3), mi.Vector3f(u, v, 3)
        dr.enable_grad(o, d)
        ray = mi.Ray3f(o, d)
        if rebuilt:
            stored = _stored(sc.ray_intersect_preliminary(dr.detach(ray), False))
            dr.eval(stored)
            si = _prelim(stored).compute_surface_interaction(ray, mi.RayFlags.All)
        else:
            si = sc.ray_intersect(ray, mi.RayFlags.All, False)
        values = [si.t, si.p, si.n, si.sh_frame.n, si.uv, si.wi, si.dp_du, mi.Float(si.is_valid())]
        dr.backward(dr.sum(dr.select(si.is_valid(), dr.sum(si.p) + dr.sum(si.sh_frame.n) + si.uv.x, 0.0)))
        return [np.array(x) for x in values] + [np.array(dr.grad(o)), np.array(dr.grad(d))]

    reference, rebuilt = surfaces(False), surfaces(True)
    assert 0 < reference[-3].sum() < reference[-3].size  # hits and misses
    for a, b in zip(reference, rebuilt, strict=True):
        assert np.array_equal(a, b, equal_nan=True)


def test_a_scene_without_shapes_gives_the_sky_radiance_gradient_of_the_pixel_count_in_both_modes():
    # No shape: every ray escapes, and the intersections the primal sweep keeps are Dr.Jit literals (once
    # a recording's output that failed to record). Each pixel sees the sky's radiance once: d sum / d L = W * H.
    sc = mi.load_dict({"type": "scene", "integrator": {"type": "whitted", "max_depth": 4},
                       "sensor": {"type": "perspective", "film": {"type": "hdrfilm", "width": 8, "height": 6,
                                                                  "rfilter": {"type": "box"}}},
                       "sky": {"type": "constant", "radiance": {"type": "rgb", "value": [0.2, 0.3, 0.4]}}})
    params = mi.traverse(sc)
    key = "sky.radiance.value"
    dr.enable_grad(params[key])
    params.update()
    for step in range(3):  # (the third replays the recordings)
        image = mi.render(sc, params, seed=step, seed_grad=step + 5)
        dr.backward(dr.sum(image, axis=None))
        assert np.allclose(np.array(dr.grad(params[key])), 48.0, rtol=1e-6)
        dr.clear_grad(params[key])
    dr.set_grad(params[key], mi.Color3f(1.0, 0.0, 0.0))
    tangent = np.array(sc.integrator().render_forward(sc, params, seed=3))
    assert np.allclose(tangent[..., 0], 1.0) and np.allclose(tangent[..., 1:3], 0.0)


def test_shapes_hidden_from_reflection_and_shadow_rays_match_finite_differences():
    # Reflection rays pass through the glass and shadow rays through the mirror (Cycles' ray visibility):
    # the index still bends the refracted rays, which the mirror sends on through the hidden glass.
    integrator = {"type": "whitted", "max_depth": 6, "hide_reflection": "glass", "hide_shadow": "mirror"}
    sc = scene({"wall": WALL, "glass": GLASS, "mirror": MIRROR, "light": LIGHT}, integrator)
    assert sc.integrator().scene_lobes(sc).visibility.skips
    check(sc, "glass.bsdf.eta", mi.Float(1.0), 1e-3, 5e-3)
